// pipeline/train_step: a tiny 2D denoiser with a learned text encoder visibly learns a small set of
// clips (the loss falls), training is deterministic for a seed, the multi-view stage moves only
// the unfrozen parameters, and the gradient hook sees every trainable parameter.
#include <doctest/doctest.h>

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

TEST_CASE("train_step: errors") {
  Generator g(6);
  ViewBatch vb = views_from_3d(batch(), 4, g);
  Rig rig(true, vb);
  rig.make_optim();
  vb.cameras.clear();  // video data have no cameras: no world noise
  CHECK(m23::testing::error_of([&] { (void)rig.step(vb); }).find("world noise") != std::string::npos);
}
