// pipeline/foot_contact: the feet's displacement in the views, the contact mask (checked on a 3D
// clip seen by the views' own cameras, so the layout is the views', not this file's idea of it),
// the loss against a loop and by finite differences, and train_step with and without it.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include "pipeline/foot_contact.h"
#include "pipeline/train_step.h"
#include "pipeline/views.h"
#include "tensor/ops.h"
#include "tests/gradcheck.h"
#include "tests/pipeline_test_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

// A figure gliding along +x at 3 cm per frame (0.9 m/s at 30 fps) whose left ankle and left foot
// (SMPL 7, 10) stand still in the world while its right ones (8, 11) move at twice its speed.
data::Batch3D planted_left_foot(int64_t F) {
  const Tensor base = m23::testing::synthetic_joints(1);
  data::Batch3D b;
  b.joints = Tensor::zeros({1, F, 22, 3});
  for (int64_t t = 0; t < F; ++t)
    for (int64_t j = 0; j < 22; ++j)
      for (int a = 0; a < 3; ++a) {
        float v = base.data()[j * 3 + a];
        if (a == 0) {
          const float x = 0.03f * static_cast<float>(t);
          v += j == 7 || j == 10 ? 0.f : j == 8 || j == 11 ? 2 * x : x;
        }
        b.joints.data()[(t * 22 + j) * 3 + a] = v;
      }
  b.lengths = {F};
  b.captions = {"a person walks"};
  b.names = {"planted"};
  return b;
}

}  // namespace

TEST_CASE(
    "foot contact: a foot standing still in the world is in contact in every view; moving, padded "
    "and video frames are not") {
  const int64_t F = 12;
  Generator g(3);
  ViewBatch vb = views_from_3d(planted_left_foot(F), 4, g);
  const Tensor d = foot_displacement(vb.x0);
  REQUIRE(d.shape() == Shape({1, 4, 8, F - 1}));
  // The formula against the layout by hand: point p's channels 2p, 2p + 1, the next root 42, 43.
  const Tensor x = vb.x0.contiguous();
  for (int64_t v = 0; v < 4; ++v)
    for (int k = 0; k < 4; ++k)
      for (int a = 0; a < 2; ++a)
        for (int64_t t = 0; t + 1 < F; ++t) {
          const auto at = [&](int64_t ch, int64_t f) { return x.data()[(v * 44 + ch) * F + f]; };
          const int p = kFootPoints[k];
          const float want = at(2 * p + a, t + 1) - at(2 * p + a, t) + at(42 + a, t);
          CHECK(d.data()[((v * 8) + 2 * k + a) * (F - 1) + t] == doctest::Approx(want).epsilon(1e-6));
        }
  // The planted foot does not move in any view; the moving one does.
  const auto speed_at = [&](int64_t v, int k, int64_t t) {
    return std::hypot(static_cast<double>(d.data()[(v * 8 + 2 * k) * (F - 1) + t]),
                      static_cast<double>(d.data()[(v * 8 + 2 * k + 1) * (F - 1) + t]));
  };
  double still = 0, moving = 1e9;
  for (int64_t v = 0; v < 4; ++v)
    for (int64_t t = 0; t + 1 < F; ++t) {
      for (int k : {0, 2}) still = std::max(still, speed_at(v, k, t));
      for (int k : {1, 3}) moving = std::min(moving, speed_at(v, k, t));
    }
  MESSAGE("planted foot's largest displacement ", still, ", moving foot's smallest ", moving, " box units");
  CHECK(still < 1e-5);
  // Sideways views see the gliding foot move; views along x see it only through the 5-degree elevation.
  CHECK(moving > 0);

  const Tensor m = foot_contact_mask(vb.x0, vb.loss_mask, vb.lengths, vb.video);
  REQUIRE(m.shape() == d.shape());
  for (int64_t v = 0; v < 4; ++v)
    for (int k = 0; k < 4; ++k)
      for (int64_t t = 0; t + 1 < F; ++t) {
        const float got = m.data()[(v * 8 + 2 * k) * (F - 1) + t];
        CHECK(got == m.data()[(v * 8 + 2 * k + 1) * (F - 1) + t]);  // both coordinates alike
        CHECK(got == (speed_at(v, k, t) < kFootContactSpeed ? 1.f : 0.f));
        if (k == 0 || k == 2) CHECK(got == 1.f);
      }
  CHECK(sum(m).item() < 4 * 8 * (F - 1));  // the moving foot is out of contact in some view

  // Frames at or beyond the length, a joint the loss mask leaves out, and a video sample never count.
  const Tensor shorter = foot_contact_mask(vb.x0, vb.loss_mask, {5}, vb.video);
  for (int64_t v = 0; v < 4; ++v)
    for (int64_t t = 4; t + 1 < F; ++t) CHECK(shorter.data()[(v * 8) * (F - 1) + t] == 0.f);
  CHECK(shorter.data()[0] == 1.f);
  Tensor lm = vb.loss_mask.clone();
  for (int64_t v = 0; v < 4; ++v) lm.data()[(v * 44 + 2 * 6) * F + 3] = 0.f;  // ankle x at frame 3
  const Tensor masked = foot_contact_mask(vb.x0, lm, vb.lengths, vb.video);
  CHECK(masked.data()[2] == 0.f);  // t = 2 uses frame 3
  CHECK(masked.data()[3] == 0.f);  // t = 3 too
  CHECK(masked.data()[4] == 1.f);
  CHECK(sum(foot_contact_mask(vb.x0, vb.loss_mask, vb.lengths, {1})).item() == 0.0);
  // Speed infinite: every valid entry, moving or not (the velocity form's mask).
  const Tensor every = foot_contact_mask(vb.x0, vb.loss_mask, {5}, vb.video, HUGE_VAL);
  CHECK(sum(every).item() == 4 * 8 * 4);
  CHECK_THROWS_WITH_AS(foot_contact_mask(vb.x0, vb.loss_mask, {5, 6}, {}),
                       doctest::Contains("2 lengths and 0 video flags for a batch of 1"), Error);
  CHECK_THROWS_WITH_AS(foot_displacement(Tensor::zeros({1, 1, 40, 4})), doctest::Contains("(B, V, 44, F)"),
                       Error);
}

TEST_CASE(
    "foot contact loss: the weighted sum of (d / s)^2 over contact entries, by a loop and by finite "
    "differences") {
  const int64_t B = 2, V = 2, F = 6;
  const Tensor pred = m23::testing::randn_leaf({B, V, 44, F}, 11, 0.1f);
  Tensor mask = Tensor::zeros({B, V, 8, F - 1});
  for (int64_t i = 0; i < mask.numel(); i += 3) mask.data()[i] = 1.f;
  const float scale = 0.02f;
  const std::vector<float> w = {0.9f, 0.25f};
  const Tensor d = foot_displacement(pred).contiguous();
  double se = 0, plain = 0, n = 0;
  for (int64_t i = 0; i < d.numel(); ++i) {
    const double q = d.data()[i] / scale;
    se += mask.data()[i] * w[static_cast<size_t>(i / (V * 8 * (F - 1)))] * q * q;
    plain += mask.data()[i] * q * q;
    n += mask.data()[i];
  }
  CHECK(foot_contact_loss(pred, mask, scale, w).item() == doctest::Approx(se / n).epsilon(1e-5));
  CHECK(foot_contact_loss(pred, mask, scale).item() == doctest::Approx(plain / n).epsilon(1e-5));
  CHECK(foot_contact_loss(pred, Tensor::zeros(mask.shape()), scale).item() == 0.0);
  CHECK_THROWS_WITH_AS(foot_contact_loss(pred, mask, scale, {1.f}),
                       doctest::Contains("1 weights for a batch of 2"), Error);
  // The velocity form: (d_pred - d_target) over every valid entry; zero for the target itself.
  const Tensor target = m23::testing::randn_leaf({B, V, 44, F}, 12, 0.1f).detach();
  const Tensor dt = foot_displacement(target).contiguous();
  double ve = 0;
  for (int64_t i = 0; i < d.numel(); ++i) {
    const double q = (d.data()[i] - dt.data()[i]) / scale;
    ve += mask.data()[i] * w[static_cast<size_t>(i / (V * 8 * (F - 1)))] * q * q;
  }
  CHECK(foot_contact_loss(pred, mask, scale, w, target).item() == doctest::Approx(ve / n).epsilon(1e-5));
  CHECK(foot_contact_loss(target, mask, scale, w, target).item() == 0.0);
  m23::testing::GradCheckOptions opt;
  opt.eps = 1e-3f;
  const auto rv = m23::testing::check_gradients(
      "foot_velocity_loss",
      [&](const std::vector<Tensor>& v) { return foot_contact_loss(v[0], mask, scale, w, target) * 1e-3f; },
      {pred}, opt);
  CHECK_MESSAGE(rv.ok, rv.message);
  const auto r = m23::testing::check_gradients(
      "foot_contact_loss",
      [&](const std::vector<Tensor>& v) { return foot_contact_loss(v[0], mask, scale, w) * 1e-3f; }, {pred},
      opt);
  CHECK_MESSAGE(r.ok, r.message);
  CHECK(r.checked > 0);
}

namespace {
struct FcRun {
  StepStats st;
  std::vector<std::vector<float>> grads;  // every trainable parameter's gradient before clipping
};
FcRun fc_step(const ViewBatch& vb, double weight, int shard, int shards, double velocity = 0) {
  Generator init(1);
  nn::Denoiser model(m23::testing::tiny_denoiser(32, 2, true), init);
  nn::LearnedTextEncoder text(text::Vocabulary::build({"a person walks"}), m23::testing::tiny_text(32), init);
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  const ChannelStats stats = ChannelStats::estimate(vb.x0, vb.loss_mask);
  nn::AdamW optim(trainable_parameters(model, text), nn::AdamWOptions{1e-3});
  Generator gen(9);
  TrainContext ctx{model, text, schedule, stats, optim, gen};
  FcRun r;
  ctx.reduce_gradients = [&](const std::vector<Tensor>& params) {
    for (const Tensor& p : params)
      r.grads.push_back(p.grad().defined() ? p.grad().to_vector() : std::vector<float>());
  };
  TrainStepOptions o;
  o.foot_contact = weight;
  o.foot_velocity = velocity;
  o.text_dropout = 0;
  o.camera_dropout = 0;
  o.shard = shard;
  o.shards = shards;
  r.st = train_step(ctx, vb, o);
  return r;
}
}  // namespace

TEST_CASE(
    "train_step: weight 0 is the published x0 loss alone; a weight adds the foot term; shards sum to "
    "the whole batch") {
  Generator g(4);
  data::Batch3D two = planted_left_foot(16);
  const data::Batch3D other = planted_left_foot(14);
  // A second sample, shorter, that glides the other way round (its right foot planted).
  two.joints = concat({two.joints, concat({other.joints, Tensor::zeros({1, 2, 22, 3})}, 1)}, 0);
  for (int64_t t = 0; t < 14; ++t)
    for (int j : {7, 10, 8, 11}) {
      const int src = j == 7 ? 8 : j == 10 ? 11 : j == 8 ? 7 : 10;
      for (int a = 0; a < 3; ++a)
        two.joints.data()[((16 + t) * 22 + j) * 3 + a] = other.joints.data()[(t * 22 + src) * 3 + a];
    }
  two.lengths = {16, 14};
  two.captions = {"a person walks", "a person walks"};
  two.names = {"a", "b"};
  const ViewBatch vb = views_from_3d(two, 4, g);
  const FcRun off = fc_step(vb, 0, 0, 1), on = fc_step(vb, 1, 0, 1);
  CHECK(off.st.foot_contact == 0.0);
  CHECK(on.st.foot_contact > 0.0);
  CHECK(on.st.loss == off.st.loss);  // StepStats::loss is the x0 term either way
  CHECK(on.st.grad_norm != off.st.grad_norm);
  const FcRun s0 = fc_step(vb, 1, 0, 2), s1 = fc_step(vb, 1, 1, 2);
  CHECK(s0.st.foot_contact + s1.st.foot_contact == doctest::Approx(on.st.foot_contact).epsilon(1e-5));
  CHECK(s0.st.loss + s1.st.loss == doctest::Approx(on.st.loss).epsilon(1e-5));
  REQUIRE(s0.grads.size() == on.grads.size());
  double worst = 0, largest = 0;
  for (size_t p = 0; p < on.grads.size(); ++p)
    for (size_t i = 0; i < on.grads[p].size(); ++i) {
      const double a = s0.grads[p].empty() ? 0 : s0.grads[p][i], b = s1.grads[p].empty() ? 0 : s1.grads[p][i];
      worst = std::max(worst, std::abs(a + b - on.grads[p][i]));
      largest = std::max(largest, std::abs(static_cast<double>(on.grads[p][i])));
    }
  MESSAGE("shards' gradients: largest deviation ", worst, " of ", largest);
  CHECK(largest > 0);
  CHECK(worst <= 1e-4 * largest);
  // The velocity form likewise.
  const FcRun v = fc_step(vb, 0, 0, 1, 2.0), v0 = fc_step(vb, 0, 0, 2, 2.0), v1 = fc_step(vb, 0, 1, 2, 2.0);
  CHECK(v.st.foot_contact == 0.0);
  CHECK(v.st.foot_velocity > 0.0);
  CHECK(v.st.loss == off.st.loss);
  CHECK(v.st.grad_norm != off.st.grad_norm);
  CHECK(v0.st.foot_velocity + v1.st.foot_velocity == doctest::Approx(v.st.foot_velocity).epsilon(1e-5));
}

TEST_CASE("train_step: a loss that is not finite is an error, with or without the foot terms") {
  Generator g(4);
  ViewBatch vb = views_from_3d(planted_left_foot(16), 4, g);
  vb.x0 = vb.x0.contiguous().clone();
  vb.x0.data()[5] = std::nanf("");
  for (const double w : {0.0, 1.0}) {
    Generator init(1);
    nn::Denoiser model(m23::testing::tiny_denoiser(32, 2, true), init);
    nn::LearnedTextEncoder text(text::Vocabulary::build({"a person walks"}), m23::testing::tiny_text(32),
                                init);
    const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
    Generator sg(4);
    const ChannelStats stats =
        ChannelStats::estimate(views_from_3d(planted_left_foot(16), 4, sg).x0, vb.loss_mask);
    nn::AdamW optim(trainable_parameters(model, text), nn::AdamWOptions{1e-3});
    Generator gen(9);
    TrainContext ctx{model, text, schedule, stats, optim, gen};
    TrainStepOptions o;
    o.foot_velocity = w;
    CHECK_THROWS_WITH_AS(train_step(ctx, vb, o), doctest::Contains("the loss is not finite"), Error);
  }
}
