// pipeline/trainer: the switches of the multi-view stage and of the crops (issue 13) — the frozen
// base from the 2D checkpoint's EMA or raw weights, the root head from the 2D output rows, the text
// path trainable, the learning-rate warm-up, whole clips, the view attention's dropout — and the
// checkpoint JSON of runs that predate them.
#include <doctest/doctest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "data/batching.h"
#include "nn/kernels/view_attention.h"
#include "pipeline/trained_model.h"
#include "pipeline/trainer.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

std::vector<data::Clip3D> clips() { return m23::testing::procedural_clips(6, 4); }

TrainerConfig mv_config() {
  TrainerConfig c = m23::testing::tiny_trainer_config();
  c.stage = Stage::MultiView;
  c.views = 3;
  return c;
}

// A 2D run of `steps` steps saved as DIR/2d.safetensors.
std::unique_ptr<Trainer> base_run(const std::vector<data::Clip3D>& data, const std::filesystem::path& dir,
                                  int steps = 3) {
  auto base = std::make_unique<Trainer>(m23::testing::tiny_trainer_config(), data);
  for (int i = 0; i < steps; ++i) (void)base->step();
  base->save(dir / "2d.safetensors");
  return base;
}

bool is_text_path(const std::string& n) {
  return n.rfind("embed_text.", 0) == 0 || n.find(".multihead_attn.") != std::string::npos;
}
bool is_mv_part(const std::string& n) {
  return n.find(".mv_") != std::string::npos || n.rfind("embed_cam.", 0) == 0 ||
         n.rfind("root_process.", 0) == 0;
}

}  // namespace

TEST_CASE("Trainer mv: the frozen base and text encoder come from the 2D EMA (init_ema) or the raw weights") {
  const auto data = clips();
  m23::testing::TempDir dir;
  const auto base = base_run(data, dir.path());
  const auto raw = m23::testing::parameter_values(base->model());
  const auto& shadow = base->ema().shadow();
  int64_t differ = 0;  // the EMA after 3 steps is not the raw weights
  for (const auto& [n, v] : raw) differ += shadow.at(n).to_vector() != v;
  REQUIRE(differ > 0);
  for (bool ema : {true, false}) {
    TrainerConfig c = mv_config();
    c.init_ema = ema;
    Trainer mv(c, data, dir / "2d.safetensors");
    INFO("init_ema ", ema);
    for (const auto& [n, v] : m23::testing::parameter_values(mv.model())) {
      if (!raw.count(n)) continue;
      INFO(n);
      CHECK(v == (ema ? shadow.at(n).to_vector() : raw.at(n)));
    }
    for (const auto& [n, v] : m23::testing::parameter_values(mv.text())) {
      INFO("text.", n);
      CHECK(v ==
            (ema ? shadow.at("text." + n).to_vector() : m23::testing::parameter_values(base->text()).at(n)));
    }
  }
}

TEST_CASE("Trainer mv: the root head starts as the 2D output's next-root rows (root_from_2d) or at random") {
  const auto data = clips();
  m23::testing::TempDir dir;
  (void)base_run(data, dir.path());
  for (bool from2d : {true, false}) {
    TrainerConfig c = mv_config();
    c.root_from_2d = from2d;
    c.init_ema = true;  // compared below with the 2D model as it samples (its EMA)
    Trainer mv(c, data, dir / "2d.safetensors");
    const auto p = m23::testing::parameter_values(mv.model());
    const std::vector<float>& w = p.at("output_process.poseFinal.weight");
    const std::vector<float>& b = p.at("output_process.poseFinal.bias");
    const int64_t D = mv.model().config().dim, C = mv.model().config().channels;
    const std::vector<float> w_rows(w.begin() + (C - 2) * D, w.end()), b_rows(b.begin() + (C - 2), b.end());
    INFO("root_from_2d ", from2d);
    CHECK((p.at("root_process.poseFinal.weight") == w_rows) == from2d);
    CHECK((p.at("root_process.poseFinal.bias") == b_rows) == from2d);
    if (from2d) {
      // The fresh multi-view model (zero view blocks, zero camera embedding) predicts what the 2D
      // model predicts in every channel, the next root included.
      Generator xg(9);
      Tensor x = randn({1, 3, 44, 20}, xg);
      mv.model().eval();
      mv.text().eval();
      NoGradGuard g;
      const nn::TextMemory mem = mv.text().encode({"a person walks"});
      const std::vector<int64_t> t = {7}, len = {20};
      const Tensor out = mv.model().forward(x, t, mem.tokens, mem.lengths, len, Tensor::zeros({1, 3, 5}));
      const TrainedModel tm2 = load_trained(dir / "2d.safetensors");
      const nn::TextMemory mem2 = tm2.text->encode({"a person walks"});
      const Tensor ref = tm2.model->forward(x, t, mem2.tokens, mem2.lengths, len);
      double worst = 0;
      for (int64_t i = 0; i < out.numel(); ++i)
        worst = std::max(worst, static_cast<double>(std::abs(out.data()[i] - ref.data()[i])));
      CHECK(worst < 1e-4);
    }
  }
}

TEST_CASE("Trainer mv: train_text trains the text encoder, embed_text and the cross-attention too") {
  const auto data = clips();
  m23::testing::TempDir dir;
  (void)base_run(data, dir.path());
  TrainerConfig c = mv_config();
  c.train_text = true;
  Trainer mv(c, data, dir / "2d.safetensors");
  const auto before = m23::testing::parameter_values(mv.model());
  const auto text_before = m23::testing::parameter_values(mv.text());
  for (int i = 0; i < 2; ++i) (void)mv.step();
  for (const auto& [n, v] : m23::testing::parameter_values(mv.model())) {
    INFO(n);
    CHECK((v != before.at(n)) == (is_mv_part(n) || is_text_path(n)));
  }
  for (const auto& [n, v] : m23::testing::parameter_values(mv.text())) {
    INFO("text.", n);
    CHECK(v != text_before.at(n));
  }
  // Resumed bit for bit, and loaded for sampling with an EMA over the same parameters.
  mv.save(dir / "mv.safetensors");
  const auto r = Trainer::resume(dir / "mv.safetensors", data);
  CHECK(r->config().train_text);
  CHECK(r->text().num_parameters(true) == r->text().num_parameters());
  CHECK(r->step().loss == mv.step().loss);
  CHECK(m23::testing::parameter_values(r->model()) == m23::testing::parameter_values(mv.model()));
  const TrainedModel tm = load_trained(dir / "mv.safetensors");
  CHECK(tm.model->config().multiview);
  // Without the switch the text path stays frozen.
  TrainerConfig f = mv_config();
  Trainer frozen(f, data, dir / "2d.safetensors");
  const auto fb = m23::testing::parameter_values(frozen.model());
  (void)frozen.step();
  for (const auto& [n, v] : m23::testing::parameter_values(frozen.model()))
    if (is_text_path(n)) CHECK(v == fb.at(n));
}

TEST_CASE("Trainer: the learning-rate warm-up scales the first AdamW steps and resumes exactly") {
  const auto data = clips();
  // AdamW's first update (and its weight decay) is proportional to the learning rate, so with a
  // warm-up over 10 steps the first step moves every parameter by a tenth of the full-lr step.
  TrainerConfig c = m23::testing::tiny_trainer_config();
  Trainer full(c, data);
  c.warmup_steps = 10;
  Trainer warm(c, data);
  const auto p0 = m23::testing::parameter_values(full.model());
  REQUIRE(p0 == m23::testing::parameter_values(warm.model()));
  (void)full.step();
  (void)warm.step();
  double dfull = 0, dwarm = 0;
  const auto pf = m23::testing::parameter_values(full.model()),
             pw = m23::testing::parameter_values(warm.model());
  for (const auto& [n, v] : p0)
    for (size_t i = 0; i < v.size(); ++i) {
      dfull += std::abs(pf.at(n)[i] - v[i]);
      dwarm += std::abs(pw.at(n)[i] - v[i]);
    }
  REQUIRE(dfull > 0);
  CHECK(dwarm / dfull == doctest::Approx(0.1).epsilon(0.02));
  // Resumed in the middle of the warm-up: the same losses as straight through.
  m23::testing::TempDir dir;
  Trainer straight(c, data);
  std::vector<double> losses;
  for (int i = 0; i < 5; ++i) losses.push_back(straight.step().loss);
  Trainer first(c, data);
  for (int i = 0; i < 2; ++i) (void)first.step();
  first.save(dir / "w.safetensors");
  const auto r = Trainer::resume(dir / "w.safetensors", data);
  CHECK(r->config().warmup_steps == 10);
  for (int i = 2; i < 5; ++i) CHECK(r->step().loss == losses[static_cast<size_t>(i)]);
}

TEST_CASE("Sampler: whole clips are taken whole up to max_frames, longer ones cropped at max_frames") {
  const std::vector<int64_t> frames = {40, 61, 75, 76, 120, 300}, captions = {1, 1, 1, 1, 1, 1};
  data::BatchOptions o;
  o.min_frames = 30;
  o.max_frames = 75;
  o.seed = 3;
  o.whole_clips = true;
  const data::Sampler whole(frames, captions, o);
  o.whole_clips = false;
  const data::Sampler crops(frames, captions, o);
  int64_t cropped_shorter = 0, long_starts = 0;
  for (int64_t k = 0; k < 60; ++k) {
    const data::SamplePlan w = whole.plan(k), c = crops.plan(k);
    const int64_t F = frames[static_cast<size_t>(w.clip)];
    INFO("sample ", k, ", a clip of ", F, " frames");
    CHECK(w.clip == c.clip);  // the same clip order, mirroring and captions either way
    CHECK(w.mirror == c.mirror);
    CHECK(w.length == std::min<int64_t>(F, 75));
    CHECK(w.start >= 0);
    CHECK(w.start + w.length <= F);
    if (F <= 75) CHECK(w.start == 0);
    long_starts += F > 75 && w.start > 0;
    cropped_shorter += c.length < std::min<int64_t>(F, 75);
  }
  CHECK(long_starts > 0);      // a longer clip's window starts anywhere
  CHECK(cropped_shorter > 0);  // random crops are shorter than the clip at times; whole clips never
  // The trainer passes the switch on.
  TrainerConfig tc = m23::testing::tiny_trainer_config();
  tc.whole_clips = true;
  CHECK(TrainerConfig::from_json(tc.to_json()).whole_clips);
  Trainer t(tc, clips());
  Generator g(1);
  const ViewBatch vb = t.batch_views(0, g);
  for (int64_t L : vb.lengths) CHECK(L == tc.max_frames);  // procedural clips of 2-3 s > 48 frames
}

TEST_CASE("Trainer config: the switches round-trip; a checkpoint JSON without them means the old behaviour") {
  TrainerConfig c = mv_config();
  c.init_ema = false;
  c.train_text = true;
  c.root_from_2d = false;
  c.view_dropout = 0.25f;
  c.warmup_steps = 17;
  c.whole_clips = true;
  c.min_clip_frames = 23;
  const TrainerConfig r = TrainerConfig::from_json(c.to_json());
  CHECK(r.min_clip_frames == 23);
  CHECK(!r.init_ema);
  CHECK(r.train_text);
  CHECK(!r.root_from_2d);
  CHECK(r.view_dropout == 0.25f);
  CHECK(r.warmup_steps == 17);
  CHECK(r.whole_clips);
  // The defaults, the settings measured better (experiments/REPORT.md): no view dropout, the raw
  // base, the root head at random, the text path frozen.
  const TrainerConfig d;
  CHECK(d.view_dropout == 0.0f);
  CHECK(!d.init_ema);
  CHECK(!d.root_from_2d);
  CHECK(!d.train_text);
  CHECK(d.min_clip_frames == 16);  // short videos train whole
  // The JSON of a run before the switches.
  nlohmann::json j = nlohmann::json::parse(d.to_json());
  for (const char* k : {"whole_clips", "warmup_steps", "view_dropout", "init_ema", "train_text",
                        "root_from_2d", "min_clip_frames"})
    j.erase(k);
  const TrainerConfig old = TrainerConfig::from_json(j.dump());
  CHECK(old.min_clip_frames == d.min_frames);  // every clip shorter than the crops was left out
  CHECK(!old.whole_clips);
  CHECK(old.warmup_steps == 0);
  CHECK(old.view_dropout == 0.0f);
  CHECK(!old.init_ema);
  CHECK(!old.train_text);
  CHECK(!old.root_from_2d);
  TrainerConfig bad = mv_config();
  bad.view_dropout = 1.0f;
  CHECK_THROWS_WITH_AS(TrainerConfig::from_json(bad.to_json()), doctest::Contains("view dropout"), Error);
  bad = mv_config();
  bad.warmup_steps = -1;
  CHECK_THROWS_WITH_AS(TrainerConfig::from_json(bad.to_json()), doctest::Contains("warm-up"), Error);
}

TEST_CASE("view_attention_dropout: p = 0 is the fused view attention (values and gradients); p > 0 drops") {
  Generator g(11);
  const int64_t B = 2, V = 4, L = 5, D = 8, H = 2;
  Tensor x = randn({B, V, L, D}, g).requires_grad_(true);
  Tensor w = (randn({3 * D, D}, g) * 0.3f).requires_grad_(true);
  Tensor bi = (randn({3 * D}, g) * 0.1f).requires_grad_(true);
  Tensor wo = (randn({D, D}, g) * 0.3f).requires_grad_(true);
  Tensor bo = (randn({D}, g) * 0.1f).requires_grad_(true);
  const Tensor probe = randn({B, V, L, D}, g);
  auto grads = [&](const Tensor& out) {
    for (Tensor* t : {&x, &w, &bi, &wo, &bo}) t->zero_grad();
    sum(out * probe).backward();
    std::vector<std::vector<float>> r;
    for (Tensor* t : {&x, &w, &bi, &wo, &bo}) r.push_back(t->grad().to_vector());
    return r;
  };
  const Tensor fused = nn::view_attention(x, w, bi, wo, bo, H);
  const auto gf = grads(fused);
  const Tensor viaMha = nn::view_attention_dropout(x, w, bi, wo, bo, H, {});
  const auto gm = grads(viaMha);
  double worst = 0;
  for (int64_t i = 0; i < fused.numel(); ++i)
    worst = std::max(worst, static_cast<double>(std::abs(fused.data()[i] - viaMha.data()[i])));
  CHECK(worst < 1e-5);
  for (size_t k = 0; k < gf.size(); ++k) {
    double scale = 0, err = 0;
    for (size_t i = 0; i < gf[k].size(); ++i) {
      scale = std::max(scale, static_cast<double>(std::abs(gf[k][i])));
      err = std::max(err, static_cast<double>(std::abs(gm[k][i] - gf[k][i])));
    }
    INFO("input ", k, ": largest gradient ", scale, ", largest difference ", err);
    CHECK(scale > 0);
    CHECK(err <= 1e-4 * scale + 1e-6);
  }
  // With dropout the output changes, deterministically for the generator's seed.
  Generator d1(5), d2(5);
  const Tensor a = nn::view_attention_dropout(x, w, bi, wo, bo, H, {0.5f, &d1});
  const Tensor b = nn::view_attention_dropout(x, w, bi, wo, bo, H, {0.5f, &d2});
  CHECK(a.to_vector() == b.to_vector());
  CHECK(a.to_vector() != fused.to_vector());
  // The module: dropout in training only.
  Generator init(2);
  auto dg = std::make_shared<Generator>(3);
  nn::ViewAttention m(D, H, init, 0.3f, dg);
  NoGradGuard ng;
  m.eval();
  const Tensor e1 = m.forward(x), e2 = m.forward(x);
  CHECK(e1.to_vector() == e2.to_vector());
  CHECK(e1.to_vector() == nn::view_attention(x, m.in_proj_weight(), m.in_proj_bias(), m.out_proj().weight(),
                                             m.out_proj().bias(), H)
                              .to_vector());
  m.train();
  CHECK(m.forward(x).to_vector() != e1.to_vector());
  CHECK_THROWS_WITH_AS(nn::ViewAttention(D, H, init, 0.3f, nullptr), doctest::Contains("Generator"), Error);
}
