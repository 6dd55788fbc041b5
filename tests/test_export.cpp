// pipeline::export_trained: the weights-only file samples exactly as its checkpoint does (the EMA
// weights, or the raw ones), is a fraction of its size, and is refused where optimizer state is
// needed (resume, a second export).
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>

#include "data/procedural.h"
#include "pipeline/trained_model.h"
#include "pipeline/trainer.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/rng.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

std::vector<data::Clip3D> export_clips() { return m23::testing::procedural_clips(4, 9); }

TrainerConfig export_config(Stage stage) {
  TrainerConfig c = m23::testing::tiny_trainer_config();
  c.stage = stage;
  c.views = 3;
  c.batch = 2;
  c.max_frames = 40;
  c.stats_batches = 1;
  c.seed = 11;
  return c;
}

// The denoiser's x0 for fixed inputs: the same weights give the same numbers.
std::vector<float> predict(const TrainedModel& tm, int views) {
  NoGradGuard ng;
  Generator g(3);
  const int64_t F = 32;
  const Tensor x = randn({1, views, 44, F}, g);
  const nn::TextMemory text = tm.text->encode({"a person walks forward"});
  const Tensor cam = tm.model->config().multiview ? randn({1, views, 5}, g) : Tensor();
  const std::vector<int64_t> t = {7}, length = {F};
  return tm.model->forward(x, t, text.tokens, text.lengths, length, cam).to_vector();
}

}  // namespace

TEST_CASE("export_trained: the exported weights sample as the checkpoint does, in a smaller file") {
  const auto data = export_clips();
  m23::testing::TempDir dir;
  Trainer t2(export_config(Stage::TwoD), data);
  for (int i = 0; i < 3; ++i) (void)t2.step();
  t2.save(dir / "2d.safetensors");
  export_trained(dir / "2d.safetensors", dir / "2d-ema.safetensors");
  export_trained(dir / "2d.safetensors", dir / "2d-raw.safetensors", /*ema=*/false);

  const TrainedModel full_ema = load_trained(dir / "2d.safetensors", true);
  const TrainedModel full_raw = load_trained(dir / "2d.safetensors", false);
  const TrainedModel ex_ema = load_trained(dir / "2d-ema.safetensors");
  const TrainedModel ex_raw = load_trained(dir / "2d-raw.safetensors", /*ema ignored*/ true);
  CHECK(ex_ema.step == 3);
  CHECK(ex_ema.config.to_json() == full_ema.config.to_json());
  CHECK(ex_ema.stats.mean.to_vector() == full_ema.stats.mean.to_vector());
  CHECK(predict(ex_ema, 1) == predict(full_ema, 1));
  CHECK(predict(ex_raw, 1) == predict(full_raw, 1));
  CHECK(predict(ex_ema, 1) != predict(ex_raw, 1));  // the EMA after 3 steps is not the raw weights

  // Weights only: no AdamW moments, no EMA copy.
  const auto full_size = std::filesystem::file_size(dir / "2d.safetensors");
  const auto ex_size = std::filesystem::file_size(dir / "2d-ema.safetensors");
  CHECK(ex_size * 3 < full_size);

  // An mv checkpoint exports too (its frozen base included).
  Trainer tm(export_config(Stage::MultiView), data, dir / "2d.safetensors");
  (void)tm.step();
  tm.save(dir / "mv.safetensors");
  export_trained(dir / "mv.safetensors", dir / "mv-ema.safetensors");
  CHECK(predict(load_trained(dir / "mv-ema.safetensors"), 3) ==
        predict(load_trained(dir / "mv.safetensors"), 3));
  // ... and an exported 2D model can start an mv stage (its weights are all the init needs).
  // It is the EMA of the 2D run, so it starts the mv stage as the full checkpoint does with
  // init_ema (the same base weights, the same first step).
  Trainer from_export(export_config(Stage::MultiView), data, dir / "2d-ema.safetensors");
  TrainerConfig ema_init = export_config(Stage::MultiView);
  ema_init.init_ema = true;
  Trainer from_full(ema_init, data, dir / "2d.safetensors");
  CHECK(m23::testing::parameter_values(from_export.model()) ==
        m23::testing::parameter_values(from_full.model()));
  CHECK(m23::testing::parameter_values(from_export.text()) ==
        m23::testing::parameter_values(from_full.text()));
  const double l = from_export.step().loss;
  CHECK(std::isfinite(l));
  CHECK(l == from_full.step().loss);
}

TEST_CASE("export_trained: exported files cannot be resumed or exported again; bad paths are errors") {
  const auto data = export_clips();
  m23::testing::TempDir dir;
  Trainer t2(export_config(Stage::TwoD), data);
  (void)t2.step();
  t2.save(dir / "2d.safetensors");
  export_trained(dir / "2d.safetensors", dir / "ex.safetensors");
  CHECK_THROWS_WITH_AS(Trainer::resume(dir / "ex.safetensors", data), doctest::Contains("cannot be resumed"),
                       Error);
  CHECK_THROWS_WITH_AS(export_trained(dir / "ex.safetensors", dir / "ex2.safetensors"),
                       doctest::Contains("already an exported model"), Error);
  CHECK_FALSE(std::filesystem::exists(dir / "ex2.safetensors"));
  CHECK_THROWS_AS(export_trained(dir / "missing.safetensors", dir / "ex3.safetensors"), Error);
  CHECK_FALSE(std::filesystem::exists(dir / "ex3.safetensors"));
}
