// The MDM-3D baseline (SPEC §7; pipeline/features3d.h, the trainer's stage "mdm3d",
// pipeline/generate.h): its batches are crops of the clips' HumanML3D features with their
// statistics; training lowers the loss and resumes bit for bit; the checkpoint loads, exports and
// samples motions of the asked lengths, finite and deterministic for a seed; generate_motions
// gives every stage's motions for a list of (caption, frames); bad configurations are refused.
#include <doctest/doctest.h>

#include <cmath>
#include <numeric>

#include "data/synth2d.h"
#include "geometry/humanml3d.h"
#include "geometry/resample.h"
#include "geometry/skeleton_fit.h"
#include "pipeline/evaluation.h"
#include "pipeline/evaluator.h"
#include "pipeline/features3d.h"
#include "pipeline/generate.h"
#include "pipeline/trainer.h"
#include "tensor/rng.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

std::vector<data::Clip3D> clips() { return m23::testing::procedural_clips(6, 4); }

// A 2d model one step trained on clips(), loaded from its checkpoint as the tools load it.
TrainedModel tiny_2d_model() {
  m23::testing::TempDir dir;
  Trainer t(m23::testing::tiny_trainer_config(), clips());
  (void)t.step();
  t.save(dir / "2d.safetensors");
  return load_trained(dir / "2d.safetensors");
}

TrainerConfig mdm3d_config() {
  TrainerConfig c = m23::testing::tiny_trainer_config();
  c.stage = Stage::Mdm3d;
  return c;
}

double mean_of(const std::vector<double>& v, size_t from, size_t to) {
  return std::accumulate(v.begin() + static_cast<long>(from), v.begin() + static_cast<long>(to), 0.0) /
         static_cast<double>(to - from);
}

}  // namespace

TEST_CASE("mdm3d: batches are crops of the clips' 20 fps HumanML3D features; statistics are theirs") {
  const auto data = clips();
  // The features as the layout writer makes them: joints resampled to exactly 20 fps, joints_to_features.
  std::vector<Tensor> feats;
  for (const data::Clip3D& c : data) {
    REQUIRE(c.fps == 30);  // the procedural generator's rate: the batcher must resample
    feats.push_back(geometry::joints_to_features(
        geometry::resample_rate(geometry::to_tensor(c.joints), c.fps, kFeatureFps)));
  }
  const data::MeanStd ms = data::feature_mean_std(feats);
  Trainer t(mdm3d_config(), data);
  CHECK(t.model().config().channels == 263);
  CHECK(!t.model().config().multiview);
  CHECK(t.stats().mean.to_vector() == ms.mean.to_vector());
  CHECK(t.stats().std.to_vector() == ms.std.to_vector());
  // A channel the procedural data really moves (a ric coordinate) is not normalised away.
  CHECK(t.stats().std.data()[geometry::hml::kRic + 3] > 1e-3f);

  Generator g(0);
  const ViewBatch vb = t.batch_views(1, g);
  const int64_t B = 3, F = vb.x0.size(3);
  REQUIRE(vb.x0.shape() == Shape({B, 1, 263, F}));
  REQUIRE(vb.loss_mask.shape() == vb.x0.shape());
  REQUIRE(vb.frame_mask.shape() == Shape({B, 1, 1, F}));
  CHECK(!vb.cam.defined());
  REQUIRE(vb.lengths.size() == 3);
  CHECK(F == *std::max_element(vb.lengths.begin(), vb.lengths.end()));
  for (int64_t b = 0; b < B; ++b) {
    const int64_t L = vb.lengths[static_cast<size_t>(b)];
    CHECK(L >= 30);
    CHECK(L <= 48);
    // Sample b's rows are L consecutive rows of one clip's features; zero with a zero mask beyond.
    bool found = false;
    for (const Tensor& f : feats)
      for (int64_t s = 0; s + L <= f.size(0) && !found; ++s) {
        bool same = true;
        for (int64_t r = 0; r < L && same; ++r)
          for (int64_t ch = 0; ch < 263 && same; ++ch)
            same = vb.x0.data()[(b * 263 + ch) * F + r] == f.data()[(s + r) * 263 + ch];
        found = same;
      }
    CHECK(found);
    for (int64_t r = 0; r < F; ++r) {
      CHECK(vb.frame_mask.data()[b * F + r] == (r < L ? 1.f : 0.f));
      CHECK(vb.loss_mask.data()[(b * 263 + 100) * F + r] == (r < L ? 1.f : 0.f));
      if (r >= L) CHECK(vb.x0.data()[(b * 263 + 7) * F + r] == 0.f);
    }
  }
  // The stream is a pure function of (seed, index).
  Trainer again(mdm3d_config(), data);
  CHECK(again.batch_views(1, g).x0.to_vector() == vb.x0.to_vector());
}

TEST_CASE("mdm3d: training lowers the loss; resuming continues bit for bit") {
  const auto data = clips();
  TrainerConfig c = mdm3d_config();
  c.lr = 1e-3;
  c.dropout = 0;
  Trainer t(c, data);
  std::vector<double> losses;
  for (int i = 0; i < 40; ++i) losses.push_back(t.step().loss);
  for (double l : losses) CHECK(std::isfinite(l));
  const double first = mean_of(losses, 0, 8), last = mean_of(losses, 32, 40);
  INFO("first 8 steps ", first, ", last 8 ", last);
  CHECK(last < 0.7 * first);

  m23::testing::TempDir dir;
  Trainer straight(mdm3d_config(), data);
  std::vector<double> ref;
  for (int i = 0; i < 4; ++i) ref.push_back(straight.step().loss);
  Trainer half(mdm3d_config(), data);
  for (int i = 0; i < 2; ++i) CHECK(half.step().loss == ref[static_cast<size_t>(i)]);
  half.save(dir / "half.safetensors");
  CHECK(read_trainer_config(dir / "half.safetensors").stage == Stage::Mdm3d);
  const auto resumed = Trainer::resume(dir / "half.safetensors", data);
  CHECK(resumed->steps_done() == 2);
  CHECK(resumed->stats().mean.to_vector() == straight.stats().mean.to_vector());
  CHECK(resumed->stats().std.to_vector() == straight.stats().std.to_vector());
  for (int i = 2; i < 4; ++i) CHECK(resumed->step().loss == ref[static_cast<size_t>(i)]);
  CHECK(m23::testing::parameter_values(resumed->model()) == m23::testing::parameter_values(straight.model()));
  CHECK(m23::testing::parameter_values(resumed->text()) == m23::testing::parameter_values(straight.text()));
  for (const auto& [n, v] : straight.ema().shadow()) {
    INFO(n);
    CHECK(resumed->ema().shadow().at(n).to_vector() == v.to_vector());
  }
}

TEST_CASE("mdm3d: the checkpoint loads, exports and samples motions of the asked lengths") {
  const auto data = clips();
  m23::testing::TempDir dir;
  Trainer t(mdm3d_config(), data);
  for (int i = 0; i < 2; ++i) (void)t.step();
  t.save(dir / "m.safetensors");
  export_trained(dir / "m.safetensors", dir / "e.safetensors");
  const TrainedModel tm = load_trained(dir / "m.safetensors");
  CHECK(tm.config.stage == Stage::Mdm3d);
  CHECK(tm.step == 2);
  CHECK(tm.model->config().channels == 263);
  CHECK(tm.stats.mean.to_vector() == t.stats().mean.to_vector());
  CHECK(default_guidance(tm) == 2.5);
  CHECK(model_fps(tm) == 20);
  const TrainedModel te = load_trained(dir / "e.safetensors");
  CHECK(te.config.stage == Stage::Mdm3d);
  CHECK(m23::testing::parameter_values(*te.model) == m23::testing::parameter_values(*tm.model));

  const diffusion::SamplerOptions ddim{diffusion::SamplerKind::Ddim, 4, 0.0};
  Generator g1(7), g2(7), g3(8);
  const auto f1 = sample_features(tm, {"a person walks", "jump"}, {24, 17}, ddim, 2.5, g1);
  const auto f2 = sample_features(tm, {"a person walks", "jump"}, {24, 17}, ddim, 2.5, g2);
  const auto f3 = sample_features(tm, {"a person walks", "jump"}, {24, 17}, ddim, 2.5, g3);
  REQUIRE(f1.size() == 2);
  CHECK(f1[0].shape() == Shape({24, 263}));
  CHECK(f1[1].shape() == Shape({17, 263}));
  for (const Tensor& f : f1)
    for (float v : f.to_vector()) REQUIRE(std::isfinite(v));
  CHECK(f1[0].to_vector() == f2[0].to_vector());
  CHECK(f1[1].to_vector() == f2[1].to_vector());
  CHECK(f1[0].to_vector() != f3[0].to_vector());

  GenerateOptions o;
  o.sampler = ddim;
  o.seed = 3;
  const auto m1 = generate_motions(tm, {"walk", "wave", "jump"}, {30, 12, 30}, o);
  const auto m2 = generate_motions(te, {"walk", "wave", "jump"}, {30, 12, 30}, o);  // exported = EMA
  REQUIRE(m1.size() == 3);
  for (size_t i = 0; i < 3; ++i) {
    INFO(i);
    CHECK(m1[i].fps == 20);
    CHECK(m1[i].joints.shape() == Shape({i == 1 ? 12 : 30, 22, 3}));
    for (float v : m1[i].joints.to_vector()) REQUIRE(std::isfinite(v));
    CHECK(m1[i].joints.to_vector() == m2[i].joints.to_vector());
  }
  // recover_from_ric of the features as sample_features gives them.
  Generator g4(3);
  const auto f4 = sample_features(tm, {"walk", "wave", "jump"}, {30, 12, 30}, ddim, 2.5, g4);
  CHECK(geometry::recover_from_ric(f4[1]).to_vector() == m1[1].joints.to_vector());
  // Guidance 1 (no unconditional rows) is another motion.
  o.guidance = 1.0;
  CHECK(generate_motions(tm, {"walk"}, {30}, o)[0].joints.to_vector() != m1[0].joints.to_vector());
  CHECK(m23::testing::error_of([&] { (void)generate_motions(tm, {"walk"}, {1}, o); }).find("request 0") !=
        std::string::npos);
  CHECK(m23::testing::error_of([&] {
          (void)generate_motions(tm, {"walk", "x"}, {30}, o);
        }).find("2 captions but 1 lengths") != std::string::npos);
}

TEST_CASE("mdm3d: a mixed-length batch masks each sample's padded frames (guided and not)") {
  // sample_features pads a batch to its longest request; what the denoiser returns for a sample's
  // own frames must not depend on its padding (or on the other samples), else a motion changes with
  // whatever it is batched with.
  const auto data = clips();
  Trainer t(mdm3d_config(), data);
  for (int i = 0; i < 2; ++i) (void)t.step();
  m23::testing::TempDir dir;
  t.save(dir / "m.safetensors");
  const TrainedModel tm = load_trained(dir / "m.safetensors");
  const std::vector<int64_t> lengths = {24, 17};
  Generator g(11);
  const Tensor x = randn({2, 1, 263, 24}, g);
  auto own = [](const Tensor& y, int64_t b, int64_t L) { return y.select(0, b).slice(2, 0, L).contiguous(); };
  for (double guidance : {1.0, 2.5}) {
    INFO("guidance ", guidance);
    const diffusion::Model m =
        feature_model(*tm.model, *tm.text, {"a person walks", "jump"}, lengths, guidance);
    const Tensor y = m(x, 500);
    // Sample 1's padding (frames 17-23) replaced by large other values.
    std::vector<float> v = x.to_vector();
    for (int64_t c = 0; c < 263; ++c)
      for (int64_t f = 17; f < 24; ++f) v[static_cast<size_t>((263 + c) * 24 + f)] = 50.0f * (c % 7 - 3);
    const Tensor padded_changed = Tensor::from_vector(x.shape(), v);
    const Tensor y2 = m(padded_changed, 500);
    CHECK(max_abs_diff(own(y2, 1, 17), own(y, 1, 17)) < 1e-6);
    CHECK(max_abs_diff(own(y2, 0, 24), own(y, 0, 24)) < 1e-6);
    // A control: a change inside sample 1's own frames does change them.
    v = x.to_vector();
    for (int64_t c = 0; c < 263; ++c) v[static_cast<size_t>((263 + c) * 24 + 5)] += 1.0f;
    const Tensor y3 = m(Tensor::from_vector(x.shape(), v), 500);
    CHECK(max_abs_diff(own(y3, 1, 17), own(y, 1, 17)) > 1e-3);
    // And with every frame of sample 1 taken as its own (length 24), the padding is seen.
    const diffusion::Model full =
        feature_model(*tm.model, *tm.text, {"a person walks", "jump"}, {24, 24}, guidance);
    CHECK(max_abs_diff(own(full(padded_changed, 500), 1, 17), own(full(x, 500), 1, 17)) > 1e-3);
  }
}

TEST_CASE("generate_motions: a 2d model's motions for mixed lengths, at 30 fps, deterministic") {
  const TrainedModel tm = tiny_2d_model();
  CHECK(default_guidance(tm) == kReleasedGuidance);
  GenerateOptions o;
  o.sampler = {diffusion::SamplerKind::Ddim, 3, 0.0};
  o.views = 3;
  o.seed = 1;
  o.batch = 2;
  const auto a = generate_motions(tm, {"walk", "wave", "run", "sit"}, {20, 16, 20, 20}, o);
  const auto b = generate_motions(tm, {"walk", "wave", "run", "sit"}, {20, 16, 20, 20}, o);
  REQUIRE(a.size() == 4);
  for (size_t i = 0; i < 4; ++i) {
    INFO(i);
    CHECK(a[i].fps == 30);
    CHECK(a[i].joints.shape() == Shape({i == 1 ? 16 : 20, 22, 3}));
    for (float v : a[i].joints.to_vector()) REQUIRE(std::isfinite(v));
    CHECK(a[i].joints.to_vector() == b[i].joints.to_vector());
  }
  // With the skeleton fit: the same motions on one skeleton (constant bone lengths; the raw
  // recovery's vary).
  o.skeleton_fit = true;
  const auto f = generate_motions(tm, {"walk", "wave", "run", "sit"}, {20, 16, 20, 20}, o);
  for (size_t i = 0; i < 4; ++i) {
    INFO(i);
    CHECK(f[i].joints.shape() == a[i].joints.shape());
    CHECK(geometry::max_bone_length_range(geometry::positions_from_tensor(f[i].joints)) < 1e-5);
    CHECK(geometry::max_bone_length_range(geometry::positions_from_tensor(a[i].joints)) > 1e-4);
  }
  Generator g(0);
  CHECK(m23::testing::error_of([&] {
          (void)sample_features(tm, {"walk"}, {20}, o.sampler, 1.0, g);
        }).find("mdm3d") != std::string::npos);
}

TEST_CASE("mdm3d: errors") {
  const auto data = clips();
  m23::testing::TempDir dir;
  Trainer base(m23::testing::tiny_trainer_config(), data);
  base.save(dir / "2d.safetensors");
  CHECK(m23::testing::error_of([&] {
          Trainer t(mdm3d_config(), data, dir / "2d.safetensors");
        }).find("from scratch") != std::string::npos);
  TrainData both{data, {}};
  data::Synth2DOptions so;
  both.clips2d.push_back(data::synth2d_view(data[0], 0, so).clip);
  CHECK(m23::testing::error_of([&] { Trainer t(mdm3d_config(), both); }).find("3D clips only") !=
        std::string::npos);
  // A clip whose features cannot be computed is named (the first such, whatever the threads).
  auto broken = data;
  broken[2].joints(5, 3)[1] = std::nan("");
  broken[4].joints(1, 0)[0] = std::nan("");
  CHECK(m23::testing::error_of([&] { Trainer t(mdm3d_config(), broken); }).find(broken[2].name) !=
        std::string::npos);
  TrainerConfig c = mdm3d_config();
  c.min_frames = 100;
  c.max_frames = 196;
  CHECK(m23::testing::error_of([&] { Trainer t(c, data); }).find("feature rows") != std::string::npos);
}

TEST_CASE(
    "model_source: a 30 fps model draws ceil(1.5 (rows + 1)) frames; features and joints cropped to rows") {
  const TrainedModel tm = tiny_2d_model();
  GenerateOptions o;
  o.sampler = {diffusion::SamplerKind::Ddim, 2, 0.0};
  o.views = 2;
  const MotionSource src = model_source(tm, o);
  const std::vector<int64_t> rows = {10, 23, 7};
  const Motions m = src({"walk", "wave", "run"}, rows, 5);
  REQUIRE(m.features.size() == 3);
  REQUIRE(m.joints.size() == 3);
  // The same motions as generate_motions draws for those frame counts with that seed.
  o.seed = 5;
  const auto g = generate_motions(tm, {"walk", "wave", "run"}, {17, 36, 12}, o);  // ceil(1.5 * 11) ...
  for (size_t i = 0; i < 3; ++i) {
    INFO("request ", i, ": ", rows[i], " rows");
    CHECK(g[i].joints.size(0) == static_cast<int64_t>(std::ceil(1.5 * static_cast<double>(rows[i] + 1))));
    CHECK(m.features[i].shape() == Shape({rows[i], 263}));
    CHECK(m.joints[i].shape() == Shape({rows[i] + 1, 22, 3}));
    // The joints are the generated motion at 20 fps, cropped; the features are theirs.
    const Tensor j20 = geometry::resample_fps(g[i].joints, 30.0, 20.0);
    CHECK(m.joints[i].to_vector() == j20.slice(0, 0, rows[i] + 1).contiguous().to_vector());
    const Tensor f = evaluator_features(g[i].joints, 30.0);
    CHECK(m.features[i].to_vector() == f.slice(0, 0, rows[i]).contiguous().to_vector());
  }
}
