// pipeline/train_step: a tiny 2D denoiser with a learned text encoder visibly learns a small set of
// clips (the loss falls), training is deterministic for a seed, the multi-view stage moves only
// the unfrozen parameters, and the gradient hook sees every trainable parameter.
#include <doctest/doctest.h>

#include <cmath>
#include <numeric>

#include "diffusion/schedule.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "nn/modules/optim.h"
#include "pipeline/train_step.h"
#include "pipeline/views.h"
#include "tests/pipeline_test_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

// Four clips of up to 24 frames, two captions.
data::Batch3D batch() {
  return m23::testing::synthetic_batch(
      {24, 24, 20, 24}, {0, 10, 20, 30},
      {"a person walks", "a person sways", "a person walks", "a person sways"});
}

struct Rig {
  nn::DenoiserConfig cfg;
  Generator init{1};
  std::unique_ptr<nn::Denoiser> model;
  std::unique_ptr<nn::LearnedTextEncoder> text;
  diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  ChannelStats stats;
  std::unique_ptr<nn::AdamW> optim;
  Generator gen{9};
  explicit Rig(bool mv, const ViewBatch& vb) {
    cfg.dim = 32;
    cfg.heads = 2;
    cfg.ff = 64;
    cfg.layers = 2;
    cfg.text_dim = 32;
    cfg.dropout = 0;
    cfg.multiview = mv;
    model = std::make_unique<nn::Denoiser>(cfg, init);
    nn::TextEncoderConfig tc;
    tc.dim = 32;
    tc.heads = 2;
    tc.ff = 64;
    tc.layers = 1;
    tc.dropout = 0;
    text = std::make_unique<nn::LearnedTextEncoder>(
        text::Vocabulary::build({"a person walks", "a person sways"}), tc, init);
    stats = ChannelStats::estimate(vb.x0, vb.loss_mask);
  }
  void make_optim() {
    optim = std::make_unique<nn::AdamW>(trainable_parameters(*model, *text), nn::AdamWOptions{1e-3});
  }
  StepStats step(const ViewBatch& vb) {
    TrainContext ctx{*model, *text, schedule, stats, *optim, gen};
    return train_step(ctx, vb);
  }
};

double mean_of(const std::vector<double>& v, size_t a, size_t b) {
  return std::accumulate(v.begin() + static_cast<long>(a), v.begin() + static_cast<long>(b), 0.0) /
         static_cast<double>(b - a);
}

}  // namespace

TEST_CASE("train_step: a tiny 2D model learns; the same seed gives the same losses") {
  Generator g(4);
  const ViewBatch vb = views_from_3d(batch(), 1, g);
  std::vector<double> losses[2];
  for (int run = 0; run < 2; ++run) {
    Rig rig(false, vb);
    rig.make_optim();
    for (int i = 0; i < (run == 0 ? 150 : 10); ++i) losses[run].push_back(rig.step(vb).loss);
  }
  CHECK(std::vector<double>(losses[0].begin(), losses[0].begin() + 10) == losses[1]);
  const double first = mean_of(losses[0], 0, 20), last = mean_of(losses[0], 130, 150);
  MESSAGE("loss: first 20 steps ", first, ", last 20 ", last);
  CHECK(last < 0.6 * first);
}

TEST_CASE(
    "train_step: the multi-view stage moves only mv_*, embed_cam and root_process; the hook sees them") {
  Generator g(5);
  const ViewBatch vb = views_from_3d(batch(), 4, g);
  Rig rig(true, vb);
  rig.model->freeze_base();
  rig.text->set_trainable(false);
  rig.make_optim();
  std::vector<std::pair<std::string, std::vector<float>>> before;
  for (const auto& [n, p] : rig.model->named_parameters()) before.emplace_back(n, p.to_vector());
  size_t hooked = 0;
  TrainContext ctx{*rig.model, *rig.text, rig.schedule, rig.stats, *rig.optim, rig.gen};
  ctx.reduce_gradients = [&](const std::vector<Tensor>& params) {
    hooked = params.size();
    for (const Tensor& p : params) CHECK(p.grad().defined());
  };
  for (int i = 0; i < 3; ++i) (void)train_step(ctx, vb);
  CHECK(hooked == rig.model->named_trainable_parameters().size());
  size_t k = 0;
  for (const auto& [n, p] : rig.model->named_parameters()) {
    const bool trains = n.find(".mv_") != std::string::npos || n.rfind("embed_cam.", 0) == 0 ||
                        n.rfind("root_process.", 0) == 0;
    INFO(n);
    CHECK((p.to_vector() != before[k].second) == trains);
    ++k;
  }
}

TEST_CASE("train_step: with fixed steps and noise the loss is the masked x0 MSE computed here; grad_norm") {
  Generator g(4);
  const ViewBatch vb = views_from_3d(batch(), 1, g);
  Rig rig(false, vb);
  rig.make_optim();
  const int64_t B = vb.x0.size(0), V = vb.x0.size(1), C = vb.x0.size(2), F = vb.x0.size(3);
  TrainStepOptions o;
  o.text_dropout = 0;
  o.steps = {0, 30, 70, 99};
  Generator ng(77);
  o.noise = randn(vb.x0.shape(), ng);
  // Independently: normalise with the statistics, noise at abar_t, the model's prediction with the
  // weights before the step, the squared error to the clean (normalised) x0 over the mask.
  const std::vector<float> x = vb.x0.to_vector(), n = o.noise.to_vector(), mask = vb.loss_mask.to_vector();
  const std::vector<float> mean = rig.stats.mean.to_vector(), sd = rig.stats.std.to_vector();
  std::vector<float> x0n(x.size()), xt(x.size());
  for (int64_t b = 0; b < B; ++b) {
    const double ab = rig.schedule.alpha_bars[static_cast<size_t>(o.steps[static_cast<size_t>(b)])];
    for (int64_t v = 0; v < V; ++v)
      for (int64_t c = 0; c < C; ++c)
        for (int64_t f = 0; f < F; ++f) {
          const size_t i = static_cast<size_t>(((b * V + v) * C + c) * F + f);
          x0n[i] = (x[i] - mean[static_cast<size_t>(c)]) / sd[static_cast<size_t>(c)];
          xt[i] = static_cast<float>(std::sqrt(ab) * x0n[i] + std::sqrt(1 - ab) * n[i]);
        }
  }
  double want = 0;
  {
    const nn::TextMemory mem = rig.text->encode(vb.captions);
    const Tensor pred = rig.model->forward(Tensor::from_vector(vb.x0.shape(), xt), o.steps, mem.tokens,
                                           mem.lengths, vb.lengths, Tensor());
    const std::vector<float> p = pred.to_vector();
    double se = 0, count = 0;
    for (size_t i = 0; i < p.size(); ++i) {
      se += mask[i] * (static_cast<double>(p[i]) - x0n[i]) * (static_cast<double>(p[i]) - x0n[i]);
      count += mask[i];
    }
    REQUIRE(count > 0);
    want = se / count;
  }
  double hooked_norm = 0;
  TrainContext ctx{*rig.model, *rig.text, rig.schedule, rig.stats, *rig.optim, rig.gen};
  ctx.reduce_gradients = [&](const std::vector<Tensor>& params) {
    double ss = 0;
    for (const Tensor& p : params)
      for (float v : p.grad().to_vector()) ss += static_cast<double>(v) * v;
    hooked_norm = std::sqrt(ss);
  };
  const StepStats st = train_step(ctx, vb, o);
  CHECK(st.loss == doctest::Approx(want).epsilon(1e-5));
  CHECK(st.grad_norm == doctest::Approx(hooked_norm).epsilon(1e-5));
  CHECK(st.grad_norm > 0);
  CHECK(st.captions_dropped == 0);
  // The same fixed draws give the same loss whatever the generator holds.
  Rig again(false, vb);
  again.make_optim();
  again.gen = Generator(12345);
  CHECK(again.step(vb).loss != doctest::Approx(want).epsilon(1e-3));  // drawn: another loss
  Rig fixed(false, vb);
  fixed.make_optim();
  fixed.gen = Generator(12345);
  TrainContext fctx{*fixed.model, *fixed.text, fixed.schedule, fixed.stats, *fixed.optim, fixed.gen};
  CHECK(train_step(fctx, vb, o).loss == doctest::Approx(want).epsilon(1e-5));
}

TEST_CASE("train_step: the caption and camera dropout rates are the SPEC's 10%") {
  Generator g(8);
  const ViewBatch vb = views_from_3d(batch(), 4, g);
  Rig rig(true, vb);
  rig.model->freeze_base();
  rig.text->set_trainable(false);
  rig.make_optim();
  int64_t captions = 0, cameras = 0;
  const int steps = 100;
  for (int i = 0; i < steps; ++i) {
    const StepStats st = rig.step(vb);
    captions += st.captions_dropped;
    cameras += st.cameras_dropped;
  }
  // Binomial(400, 0.1): 40 +- 6; Binomial(1600, 0.1): 160 +- 12 (bounds at 3 standard deviations).
  MESSAGE("dropped ", captions, " of 400 captions, ", cameras, " of 1600 cameras");
  CHECK(captions >= 22);
  CHECK(captions <= 58);
  CHECK(cameras >= 124);
  CHECK(cameras <= 196);
  TrainStepOptions all;
  all.text_dropout = 1;
  all.camera_dropout = 1;
  TrainContext ctx{*rig.model, *rig.text, rig.schedule, rig.stats, *rig.optim, rig.gen};
  const StepStats st = train_step(ctx, vb, all);
  CHECK(st.captions_dropped == 4);
  CHECK(st.cameras_dropped == 16);
}

TEST_CASE("train_step: errors") {
  Generator g(6);
  ViewBatch vb = views_from_3d(batch(), 4, g);
  Rig rig(true, vb);
  rig.make_optim();
  vb.cameras.clear();  // video data have no cameras: no world noise
  CHECK(m23::testing::error_of([&] { (void)rig.step(vb); }).find("world noise") != std::string::npos);
}

TEST_CASE("train_step: a video sample's entries that do not count do not reach the denoiser either") {
  // Sample 1 as a video sample with joints masked out in some frames (as views_from_2d masks joints
  // below the confidence threshold, which it puts on the pelvis): whatever those entries hold, the
  // loss and the gradients are the same, because they enter the input as the channel mean. Not so
  // for a 3D sample, whose every entry is its motion.
  Generator g(4);
  ViewBatch vb = views_from_3d(batch(), 1, g);
  const int64_t B = vb.x0.size(0), C = vb.x0.size(2), F = vb.x0.size(3);
  vb.video.assign(static_cast<size_t>(B), 0);
  vb.video[1] = 1;
  Tensor mask = vb.loss_mask.contiguous().clone();
  for (int64_t c = 4; c < 12; ++c)  // points 2..5 (spine, knees) in frames 3..14
    for (int64_t f = 3; f < 15; ++f) mask.data()[((1 * 1 + 0) * C + c) * F + f] = 0.f;
  vb.loss_mask = mask;
  ViewBatch garbage = vb;
  garbage.x0 = vb.x0.contiguous().clone();
  for (int64_t i = 0; i < C * F; ++i)
    if (mask.data()[1 * C * F + i] == 0.f) garbage.x0.data()[1 * C * F + i] += 3.f;  // far off the motion
  TrainStepOptions o;
  o.text_dropout = 0;
  o.camera_dropout = 0;
  o.steps = {5, 40, 60, 99};
  Generator ng(7);
  o.noise = randn(vb.x0.shape(), ng);
  const auto run = [&](const ViewBatch& b, std::vector<float>* grads) {
    Rig rig(false, vb);  // the same statistics for both
    rig.make_optim();
    TrainContext ctx{*rig.model, *rig.text, rig.schedule, rig.stats, *rig.optim, rig.gen};
    ctx.reduce_gradients = [&](const std::vector<Tensor>& params) {
      grads->clear();
      for (const Tensor& p : params)
        for (float v : p.grad().to_vector()) grads->push_back(v);
    };
    return train_step(ctx, b, o).loss;
  };
  std::vector<float> ga, gb;
  const double la = run(vb, &ga), lb = run(garbage, &gb);
  CHECK(la == lb);
  REQUIRE(ga.size() == gb.size());
  CHECK(ga == gb);
  // The same entries of a 3D sample are its motion: they change the input, so the loss.
  ViewBatch as3d = garbage;
  as3d.video[1] = 0;
  std::vector<float> gc;
  CHECK(run(as3d, &gc) != doctest::Approx(la).epsilon(1e-6));
}
