// pipeline/trainer on 2D video keypoints: a run on video clips learns (the loss on a fixed batch
// falls), a joint with confidence 0 has no part in the loss, video and mixed runs resume bit for
// bit, a fine-tune keeps the statistics of its 2D checkpoint while a run from scratch estimates
// them from its data, the config records the data, and checkpoints without the new keys load.
#include <doctest/doctest.h>

#include <nlohmann/json.hpp>

#include "data/procedural.h"
#include "data/synth2d.h"
#include "diffusion/gaussian.h"
#include "pipeline/trained_model.h"
#include "pipeline/trainer.h"
#include "tensor/io_safetensors.h"
#include "tensor/ops.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

std::vector<data::Clip3D> clips3d(uint64_t seed = 4) { return m23::testing::procedural_clips(6, seed); }

// The 3D clips filmed by synth2d's hand-held camera with its detector errors (SMPL-22).
std::vector<data::Clip2D> clips2d(uint64_t seed = 7) {
  data::Synth2DOptions o;
  o.seed = seed;
  std::vector<data::Clip2D> out;
  for (const data::Clip3D& c : clips3d(seed)) out.push_back(data::synth2d_view(c, 0, o).clip);
  return out;
}

TrainerConfig config() {
  TrainerConfig c = m23::testing::tiny_trainer_config();
  c.dropout = 0;
  return c;
}

// The masked x0 loss of the trainer's model on `vb` at fixed steps and noise (no dropout, no
// caption dropout): a deterministic measure of the model on one batch.
double fixed_loss(Trainer& t, const ViewBatch& vb) {
  const diffusion::NoiseSchedule s = diffusion::make_schedule();
  Generator g(11);
  const Tensor x0 = t.stats().normalize(vb.x0);
  const std::vector<int64_t> steps = diffusion::sample_steps(s, x0.size(0), g);
  const Tensor x_t = diffusion::q_sample(s, x0, steps, randn(x0.shape(), g));
  const nn::TextMemory mem = t.text().encode(vb.captions);
  const Tensor pred = t.model().forward(x_t, steps, mem.tokens, mem.lengths, vb.lengths, Tensor());
  return diffusion::x0_loss(pred, x0, vb.loss_mask).item();
}

}  // namespace

TEST_CASE("Trainer on video keypoints: the loss on a fixed batch falls") {
  TrainerConfig c = config();
  c.lr = 2e-3;
  Trainer t(c, TrainData{{}, clips2d()});
  CHECK(t.config().video_fraction == 1);
  CHECK(t.config().clips2d == 6);
  CHECK(t.config().clips3d == 0);
  Generator g(1);
  const ViewBatch fixed = t.batch_views(3, g);
  // Synth2d's detector drops and down-weights joints: the mask is not all ones.
  double masked = 0, valid = 0;
  for (int64_t i = 0; i < fixed.loss_mask.numel(); ++i) masked += fixed.loss_mask.data()[i];
  for (int64_t b = 0; b < 3; ++b)
    valid += static_cast<double>(fixed.lengths[static_cast<size_t>(b)]) * kChannels;
  CHECK(masked < valid);
  const double before = fixed_loss(t, fixed);
  for (int i = 0; i < 20; ++i) CHECK(std::isfinite(t.step().loss));
  const double after = fixed_loss(t, fixed);
  INFO("before ", before, " after ", after);
  CHECK(after < 0.7 * before);
}

TEST_CASE("Trainer on video keypoints: a joint with confidence 0 has no part in the loss") {
  // Joints 20 and 21 (the wrists: the batcher's mirroring swaps left and right) with confidence 0
  // in every frame; the same data with joint 20's coordinates moved give bit-identical steps,
  // while moving a confident joint (5, left knee) changes them.
  auto data = [](int joint, float shift, bool hide20) {
    std::vector<data::Clip2D> cs = clips2d();
    for (data::Clip2D& c : cs) {
      const int64_t F = c.keypoints.xy.size(0);
      for (int64_t f = 0; f < F; ++f) {
        if (hide20)
          c.keypoints.confidence.data()[f * 22 + 20] = c.keypoints.confidence.data()[f * 22 + 21] = 0.f;
        c.keypoints.confidence.data()[f * 22 + 5] = 0.95f;
        for (int a = 0; a < 2; ++a)
          c.keypoints.xy.data()[(f * 22 + joint) * 2 + a] += shift * float(1 + f % 3);
      }
    }
    return cs;
  };
  auto losses = [&](int joint, float shift) {
    Trainer t(config(), TrainData{{}, data(joint, shift, true)});
    std::vector<double> out;
    for (int i = 0; i < 3; ++i) out.push_back(t.step().loss);
    return std::make_pair(out, m23::testing::parameter_values(t.model()));
  };
  const auto base = losses(20, 0);
  const auto hidden = losses(20, 37.5f);
  const auto seen = losses(5, 37.5f);
  CHECK(hidden.first == base.first);
  CHECK(hidden.second == base.second);  // no gradient from the hidden joint: the same updates
  CHECK(seen.first != base.first);
  // The views: the wrists' channels (local points 19, 20) are masked; they get the statistics of
  // a channel without data (mean 0, std 1).
  Trainer t(config(), TrainData{{}, data(20, 0, true)});
  Generator g(1);
  const ViewBatch vb = t.batch_views(0, g);
  const int64_t F = vb.x0.size(3);
  for (int64_t b = 0; b < vb.x0.size(0); ++b)
    for (int64_t f = 0; f < F; ++f)
      for (int64_t ch = 2 * 19; ch < 2 * 21; ++ch)
        CHECK(vb.loss_mask.data()[(b * kChannels + ch) * F + f] == 0.f);
  for (int64_t ch = 2 * 19; ch < 2 * 21; ++ch) {
    CHECK(t.stats().mean.data()[ch] == 0.f);
    CHECK(t.stats().std.data()[ch] == 1.f);
  }
  CHECK(t.stats().std.data()[2 * 4] != 1.f);  // the knee (local point 4) has data
}

TEST_CASE("Trainer: video-only and mixed runs resume bit for bit; the config records the data") {
  m23::testing::TempDir dir;
  for (const bool mixed : {false, true}) {
    INFO("mixed ", mixed);
    TrainData d{mixed ? clips3d() : std::vector<data::Clip3D>{}, clips2d()};
    TrainerConfig c = config();
    c.batch = 4;
    c.video_fraction = 0.25;
    c.data2d = "/videos";
    c.data = mixed ? "/motions" : "";
    Trainer straight(c, d);
    CHECK(straight.config().video_fraction == (mixed ? 0.25 : 1.0));
    if (mixed) {
      Generator g(1);
      const ViewBatch vb = straight.batch_views(0, g);
      CHECK(vb.x0.size(0) == 4);
      CHECK(vb.captions.size() == 4);
    }
    std::vector<double> losses;
    for (int i = 0; i < 4; ++i) losses.push_back(straight.step().loss);
    Trainer first(c, d);
    for (int i = 0; i < 2; ++i) CHECK(first.step().loss == losses[static_cast<size_t>(i)]);
    const auto path = dir / (mixed ? "mixed.safetensors" : "video.safetensors");
    first.save(path);
    const TrainerConfig rc = read_trainer_config(path);
    CHECK(rc.data2d == "/videos");
    CHECK(rc.data == c.data);
    CHECK(rc.clips2d == 6);
    CHECK(rc.clips3d == (mixed ? 6 : 0));
    CHECK(rc.data_id == straight.config().data_id);
    const auto resumed = Trainer::resume(path, d);
    for (int i = 2; i < 4; ++i) CHECK(resumed->step().loss == losses[static_cast<size_t>(i)]);
    CHECK(m23::testing::parameter_values(resumed->model()) ==
          m23::testing::parameter_values(straight.model()));
    for (const auto& [n, t] : straight.ema().shadow())
      CHECK(resumed->ema().shadow().at(n).to_vector() == t.to_vector());
    // Other clips are refused: the run would not continue as it was.
    TrainData other{d.clips3d, clips2d(8)};
    CHECK(m23::testing::error_of([&] { (void)Trainer::resume(path, other); }).find("not the ones") !=
          std::string::npos);
  }
}

TEST_CASE("Trainer: statistics from the 2D data from scratch, from the checkpoint in a fine-tune") {
  m23::testing::TempDir dir;
  Trainer pre(config(), clips3d());
  (void)pre.step();
  pre.save(dir / "2d.safetensors");
  // Fine-tune on video: the checkpoint's statistics, vocabulary and weights.
  TrainerConfig fc = config();
  fc.lr = 1e-5;
  Trainer ft(fc, TrainData{{}, clips2d()}, dir / "2d.safetensors");
  CHECK(ft.stats().mean.to_vector() == pre.stats().mean.to_vector());
  CHECK(ft.stats().std.to_vector() == pre.stats().std.to_vector());
  CHECK(ft.vocabulary() == pre.vocabulary());
  CHECK(m23::testing::parameter_values(ft.model()) == m23::testing::parameter_values(pre.model()));
  CHECK(ft.config().init.find("2d.safetensors") != std::string::npos);
  (void)ft.step();
  ft.save(dir / "video.safetensors");
  CHECK(load_trained(dir / "video.safetensors").config.clips2d == 6);
  // From scratch on video only: the masked statistics of its own first batches.
  Trainer scratch(config(), TrainData{{}, clips2d()});
  Generator g(config().seed + 3);
  const ViewBatch a = scratch.batch_views(0, g), b = scratch.batch_views(1, g);
  const int64_t F = std::max(a.x0.size(3), b.x0.size(3));
  auto pad = [&](const Tensor& x) {
    return x.size(3) == F ? x
                          : concat({x, Tensor::zeros({x.size(0), x.size(1), x.size(2), F - x.size(3)})}, 3);
  };
  const ChannelStats want = ChannelStats::estimate(concat({pad(a.x0), pad(b.x0)}, 0),
                                                   concat({pad(a.loss_mask), pad(b.loss_mask)}, 0));
  CHECK(scratch.stats().mean.to_vector() == want.mean.to_vector());
  CHECK(scratch.stats().std.to_vector() == want.std.to_vector());
  CHECK(scratch.stats().std.to_vector() != pre.stats().std.to_vector());
  // An mv checkpoint is no start for a 2D fine-tune or another mv run.
  TrainerConfig mc = config();
  mc.stage = Stage::MultiView;
  mc.views = 2;
  Trainer mv(mc, clips3d(), dir / "2d.safetensors");
  mv.save(dir / "mv.safetensors");
  CHECK(m23::testing::error_of([&] {
          Trainer t(fc, TrainData{{}, clips2d()}, dir / "mv.safetensors");
        }).find("mv checkpoint") != std::string::npos);
  CHECK(m23::testing::error_of([&] {
          Trainer t(mc, clips3d(), dir / "mv.safetensors");
        }).find("mv checkpoint") != std::string::npos);
  CHECK(m23::testing::error_of([&] {
          Trainer t(mc, TrainData{clips3d(), clips2d()}, dir / "2d.safetensors");
        }).find("3D clips only") != std::string::npos);
  TrainerConfig one = config();
  one.batch = 1;
  CHECK(m23::testing::error_of([&] {
          Trainer t(one, TrainData{clips3d(), clips2d()});
        }).find("at least one") != std::string::npos);
}

TEST_CASE("Trainer: a checkpoint without the video-data keys (the earlier trainer's) resumes and loads") {
  m23::testing::TempDir dir;
  const auto data = clips3d();
  Trainer t(config(), data);
  (void)t.step();
  t.save(dir / "new.safetensors");
  // Drop the keys this version added from the metadata, as the earlier trainer wrote it.
  SafeTensorsFile f = read_safetensors(dir / "new.safetensors");
  nlohmann::json meta = nlohmann::json::parse(f.metadata.at("config"));
  for (const char* k : {"video_fraction", "min_confidence", "data", "data2d", "split", "init", "clips3d",
                        "clips2d", "data_id"})
    meta["trainer"].erase(k);
  f.metadata["config"] = meta.dump();
  write_safetensors(dir / "old.safetensors", f);
  const TrainerConfig rc = read_trainer_config(dir / "old.safetensors");
  CHECK(rc.data_id.empty());
  CHECK(rc.video_fraction == 0);
  const auto r = Trainer::resume(dir / "old.safetensors", data);
  CHECK(r->steps_done() == 1);
  CHECK(m23::testing::parameter_values(r->model()) == m23::testing::parameter_values(t.model()));
  CHECK(load_trained(dir / "old.safetensors").step == 1);
}

TEST_CASE("views_from_2d: a crop with no confident pelvis is all zeros with a zero loss mask") {
  // Penn Action has such crops (hips hidden for a stretch): they must not stop a run.
  const std::vector<data::Clip2D> cs = clips2d();
  data::BatchOptions o;
  o.batch_size = 2;
  o.min_frames = 30;
  o.max_frames = 30;
  o.mirror_probability = 0;
  data::Batch2D b = data::Batcher2D(cs, o).batch(0);
  const int64_t F = b.keypoints.size(1);
  for (int64_t f = 0; f < F; ++f) b.confidence.data()[f * 22] = 0.f;  // sample 0's pelvis
  const ViewBatch vb = views_from_2d(b);
  double mask0 = 0, mask1 = 0, x0 = 0;
  for (int64_t i = 0; i < kChannels * F; ++i) {
    mask0 += vb.loss_mask.data()[i];
    mask1 += vb.loss_mask.data()[kChannels * F + i];
    x0 += std::abs(vb.x0.data()[i]);
  }
  CHECK(mask0 == 0);
  CHECK(x0 == 0);
  CHECK(vb.box_sizes[0] == 0);
  CHECK(mask1 > 0);
  CHECK(vb.box_sizes[1] > 0);
  // A batch of nothing but such crops: an all-zero mask (masked_mse gives loss 0), no error.
  for (int64_t f = 0; f < F; ++f) b.confidence.data()[(F + f) * 22] = 0.f;
  double all = 0;
  const ViewBatch none = views_from_2d(b);
  for (int64_t i = 0; i < none.loss_mask.numel(); ++i) all += none.loss_mask.data()[i];
  CHECK(all == 0);
}
