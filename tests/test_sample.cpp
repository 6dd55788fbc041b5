// pipeline/sample: an oracle model that always predicts one known clip's views makes the sampler
// end on them, and the recovery gives the clip back (also with the consistency block, and with
// DDIM); classifier-free guidance of the denoiser wrapper equals uncond + g (cond - uncond).
#include <doctest/doctest.h>

#include <cmath>

#include "diffusion/schedule.h"
#include "geometry/local_motion.h"
#include "geometry/retarget.h"
#include "geometry/skeleton_fit.h"
#include "geometry/triangulation.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "pipeline/sample.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tests/pipeline_test_util.h"

using namespace m23;
using namespace m23::pipeline;

TEST_CASE("sample_motions: an oracle's views come back as the clip") {
  const Tensor clip = m23::testing::synthetic_joints(30);
  Generator gen(3);
  const auto cams = sample_cameras(1, 4, gen);
  const geometry::LocalMotion2D lm =
      geometry::local_motion_2d(clip, cams[0], geometry::Projection::Orthographic, 0);
  Tensor x0 = Tensor::empty({1, 4, 44, 30});
  {
    const Tensor c = lm.x.permute({0, 2, 3, 1}).contiguous();  // (V, 22, 2, F)
    std::copy(c.data(), c.data() + c.numel(), x0.data());
  }
  const ChannelStats stats = ChannelStats::estimate(x0, Tensor::ones({1, 1, 1, 30}));
  const Tensor target = stats.normalize(x0);
  int calls = 0;
  const diffusion::Model oracle = [&](const Tensor& x, int64_t) {
    ++calls;
    CHECK(x.shape() == target.shape());
    return target;
  };
  const auto schedule = diffusion::make_schedule();
  SampleOptions opt;
  opt.frames = 30;
  opt.box_size = lm.box_size;
  opt.height_norm = geometry::HeightNorm::None;
  opt.floor = geometry::FloorMode::None;  // the clip is not on a floor
  const Tensor want = geometry::to_humanml3d_convention(clip);
  for (const bool cb : {false, true})
    for (const int steps : {0, 10}) {
      INFO("consistency block ", cb, " steps ", steps);
      opt.consistency_block = cb;
      opt.sampler = steps == 0 ? diffusion::SamplerOptions{}
                               : diffusion::SamplerOptions{diffusion::SamplerKind::Ddim, 10, 0};
      calls = 0;
      Generator g(1);
      const auto out = sample_motions(oracle, cams, stats, schedule, opt, g);
      REQUIRE(out.size() == 1);
      CHECK(calls == (steps == 0 ? 100 : 10));
      CHECK(m23::testing::max_abs_diff(out[0].views, lm.x) < 1e-5);
      CHECK(m23::testing::max_abs_diff(out[0].joints, want) < 1e-4);
    }
  // Height normalisation with an unknown box: a person of the neutral height, the same shape.
  opt.consistency_block = false;
  opt.sampler = {};
  opt.box_size = 0;
  opt.height_norm = geometry::HeightNorm::Frame;
  Generator g(1);
  const Tensor j = sample_motions(oracle, cams, stats, schedule, opt, g)[0].joints;
  CHECK(j.shape() == Shape{30, 22, 3});
  const double head = j.at({0, 15, 1}), foot = std::min(j.at({0, 10, 1}), j.at({0, 11, 1}));
  CHECK(head - foot > 1.2);
  CHECK(head - foot < 2.0);
  // Per frame, the bone-chain height (mean leg chain + spine to the head) is the neutral SMPL one.
  for (int64_t t = 0; t < j.size(0); ++t) {
    auto bone = [&](int a, int b) {
      double d2 = 0;
      for (int k = 0; k < 3; ++k) d2 += std::pow(double(j.at({t, a, k})) - j.at({t, b, k}), 2);
      return std::sqrt(d2);
    };
    double left = 0, right = 0, spine = 0;
    const int kl[] = {0, 1, 4, 7, 10}, kr[] = {0, 2, 5, 8, 11}, ks[] = {0, 3, 6, 9, 12, 15};
    for (int k = 0; k < 4; ++k) left += bone(kl[k], kl[k + 1]), right += bone(kr[k], kr[k + 1]);
    for (int k = 0; k < 5; ++k) spine += bone(ks[k], ks[k + 1]);
    INFO("frame ", t);
    CHECK((left + right) / 2 + spine == doctest::Approx(geometry::kNeutralHeight).epsilon(1e-4));
  }
  // Errors.
  opt.views = 1;
  opt.recover = false;
  opt.consistency_block = true;
  CHECK(m23::testing::error_of([&] {
          Generator g2(0);
          (void)sample_motions(oracle, sample_cameras(1, 1, g2), stats, schedule, opt, g2);
        }).find("at least 2 views") != std::string::npos);
}

TEST_CASE("sample_motions: one view alone, without a 3D recovery") {
  // The oracle draws view 0 of a clip by itself (m23-sample --views 1): the sample is that view,
  // its camera one pretraining camera, and no joints; asking one view for 3D is an error.
  const Tensor clip = m23::testing::synthetic_joints(24);
  Generator gen(5);
  const auto cams = sample_cameras(1, 1, gen);
  REQUIRE(cams[0].size() == 1);
  const geometry::LocalMotion2D lm =
      geometry::local_motion_2d(clip, cams[0], geometry::Projection::Orthographic, 0);
  REQUIRE(lm.x.shape() == Shape({1, 24, 22, 2}));
  Tensor x0 = Tensor::empty({1, 1, 44, 24});
  {
    const Tensor c = lm.x.permute({0, 2, 3, 1}).contiguous();
    std::copy(c.data(), c.data() + c.numel(), x0.data());
  }
  const ChannelStats stats = ChannelStats::estimate(x0, Tensor::ones({1, 1, 1, 24}));
  const Tensor target = stats.normalize(x0);
  const diffusion::Model oracle = [&](const Tensor& x, int64_t) {
    CHECK(x.shape() == target.shape());
    return target;
  };
  SampleOptions opt;
  opt.views = 1;
  opt.frames = 24;
  opt.recover = false;
  opt.sampler = diffusion::SamplerOptions{diffusion::SamplerKind::Ddim, 10, 0};
  Generator g(2);
  const auto out = sample_motions(oracle, cams, stats, diffusion::make_schedule(), opt, g);
  REQUIRE(out.size() == 1);
  CHECK(m23::testing::max_abs_diff(out[0].views, lm.x) < 1e-5);
  CHECK_FALSE(out[0].joints.defined());
  CHECK(out[0].view_disagreement == 0);
  opt.recover = true;
  CHECK(m23::testing::error_of([&] {
          Generator g2(2);
          (void)sample_motions(oracle, cams, stats, diffusion::make_schedule(), opt, g2);
        }).find("one view has no 3D recovery") != std::string::npos);
}

TEST_CASE("sample_motions: placement, then the skeleton fit, then the floor rule, once and last") {
  // A clip that rises 0.3 m over its 60 frames (the drift of a floating walk): the oracle's views.
  Tensor clip = m23::testing::synthetic_joints(60).contiguous().clone();
  for (int64_t t = 0; t < 60; ++t)
    for (int64_t j = 0; j < 22; ++j) clip.data()[(t * 22 + j) * 3 + 1] += 0.3f * float(t) / 59.0f;
  Generator gen(5);
  const auto cams = sample_cameras(1, 4, gen);
  const geometry::LocalMotion2D lm =
      geometry::local_motion_2d(clip, cams[0], geometry::Projection::Orthographic, 0);
  Tensor x0 = Tensor::empty({1, 4, 44, 60});
  {
    const Tensor c = lm.x.permute({0, 2, 3, 1}).contiguous();
    std::copy(c.data(), c.data() + c.numel(), x0.data());
  }
  const ChannelStats stats = ChannelStats::estimate(x0, Tensor::ones({1, 1, 1, 60}));
  const Tensor target = stats.normalize(x0);
  const diffusion::Model oracle = [&](const Tensor&, int64_t) { return target; };
  const auto schedule = diffusion::make_schedule();
  SampleOptions opt;
  opt.frames = 60;
  opt.box_size = lm.box_size;
  opt.height_norm = geometry::HeightNorm::None;
  opt.sampler = {diffusion::SamplerKind::Ddim, 5, 0};
  opt.skeleton_fit = geometry::SkeletonFitOptions{};
  auto draw = [&](geometry::FloorMode floor) {
    opt.floor = floor;
    Generator g(1);
    return sample_motions(oracle, cams, stats, schedule, opt, g)[0];
  };
  const Sample fitted = draw(geometry::FloorMode::None);
  const Sample floored = draw(geometry::FloorMode::Envelope);
  // Without the floor rule: the placed clip fitted, its bones one length; the fit's record kept.
  const Tensor placed = geometry::to_humanml3d_convention(clip);
  CHECK(m23::testing::max_abs_diff(fitted.joints,
                                   geometry::to_tensor(geometry::fit_skeleton(placed).joints)) < 1e-4);
  REQUIRE(floored.fit.has_value());
  CHECK(floored.fit->bone_lengths.size() == 22);
  CHECK(floored.fit->joints.frames == 0);
  // The floor rule is the last step: exactly the envelope of the fitted joints; nothing after it
  // lifts the clip again.
  CHECK(m23::testing::max_abs_diff(floored.joints, geometry::put_on_floor_envelope(fitted.joints)) < 1e-6);
  // Its lowest joint stays at the floor (the synthetic walk's own bounce of a
  // few cm aside), while without the rule it rises with the drift.
  auto lowest = [](const Tensor& j, int64_t t) {
    double lo = 1e9;
    for (int64_t k = 0; k < 22; ++k) lo = std::min(lo, double(j.at({t, k, 1})));
    return lo;
  };
  double mean_abs = 0, mean_abs_fitted = 0;
  for (int64_t t = 0; t < 60; ++t) {
    mean_abs += std::abs(lowest(floored.joints, t)) / 60;
    mean_abs_fitted += std::abs(lowest(fitted.joints, t)) / 60;
  }
  MESSAGE("mean |lowest joint| " << mean_abs << " m with the floor rule, " << mean_abs_fitted
                                 << " m without");
  CHECK(std::abs(lowest(floored.joints, 0)) < 0.01);
  CHECK(std::abs(lowest(floored.joints, 59)) < 0.02);
  CHECK(mean_abs < 0.02);
  CHECK(mean_abs_fitted > 0.1);
  CHECK(geometry::max_bone_length_range(geometry::positions_from_tensor(floored.joints)) < 1e-5);
  // Without the fit, the record is absent.
  opt.skeleton_fit.reset();
  CHECK_FALSE(draw(geometry::FloorMode::Envelope).fit.has_value());
}

TEST_CASE("denoiser_model: guidance 1 is the conditional model; g mixes cond and uncond") {
  Generator init(2);
  nn::Denoiser model(m23::testing::tiny_denoiser(16, 1, true), init);
  nn::LearnedTextEncoder text(text::Vocabulary::build({"a person jumps"}), m23::testing::tiny_text(16), init);
  // A nonzero camera embedding, so that the camera path is exercised.
  {
    NoGradGuard g;
    Tensor w = model.parameter("embed_cam.weight");
    w.copy_(randn(w.shape(), init));
  }
  Generator gen(5);
  const Tensor cam = camera_embeddings(sample_cameras(2, 3, gen));
  const Tensor x = randn({2, 3, 44, 8}, gen);
  const std::vector<std::string> caps = {"a person jumps", "jumps"};
  const Tensor cond = denoiser_model(model, text, caps, cam, 1.0)(x, 40);
  const Tensor uncond = denoiser_model(model, text, {"", ""}, cam, 1.0)(x, 40);
  // The unconditional rows: the empty text with zero cameras (the default, the published), or with
  // the cameras kept.
  const Tensor uncond0 = denoiser_model(model, text, {"", ""}, Tensor::zeros(cam.shape()), 1.0)(x, 40);
  const Tensor mixed = denoiser_model(model, text, caps, cam, 2.5)(x, 40);
  const Tensor mixed_zero = denoiser_model(model, text, caps, cam, 2.5, UncondCamera::Zero)(x, 40);
  const Tensor mixed_keep = denoiser_model(model, text, caps, cam, 2.5, UncondCamera::Keep)(x, 40);
  CHECK(m23::testing::max_abs_diff(cond, uncond) > 1e-3);
  CHECK(m23::testing::max_abs_diff(uncond, uncond0) > 1e-3);  // the camera path matters
  CHECK(m23::testing::max_abs_diff(mixed, mixed_zero) == 0);
  CHECK(m23::testing::max_abs_diff(mixed_zero, uncond0 + (cond - uncond0) * 2.5f) < 1e-4);
  CHECK(m23::testing::max_abs_diff(mixed_keep, uncond + (cond - uncond) * 2.5f) < 1e-4);
  // Guidance 1 runs the conditional rows only: the option does not apply.
  CHECK(m23::testing::max_abs_diff(denoiser_model(model, text, caps, cam, 1.0, UncondCamera::Zero)(x, 40),
                                   cond) == 0);
  CHECK(uncond_camera(uncond_camera_name(UncondCamera::Keep)) == UncondCamera::Keep);
  CHECK(m23::testing::error_of([] { (void)uncond_camera("none"); }).find("zero") != std::string::npos);
}
