// pipeline/trainer: a run resumed from its checkpoint continues bit for bit (parameters, EMA,
// losses); the multi-view stage starts from a 2D checkpoint and trains only its new parts (or, from
// scratch, everything); bad
// configurations and checkpoints are refused.
#include <doctest/doctest.h>

#include "data/procedural.h"
#include "nn/models/word_vectors.h"
#include "pipeline/trained_model.h"
#include "pipeline/trainer.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"

using namespace m23;
using namespace m23::pipeline;

namespace {

std::vector<data::Clip3D> clips() { return m23::testing::procedural_clips(6, 4); }

TrainerConfig config() { return m23::testing::tiny_trainer_config(); }

}  // namespace

TEST_CASE("Trainer: resuming from a checkpoint continues bit for bit") {
  const auto data = clips();
  m23::testing::TempDir dir;
  Trainer straight(config(), data);
  std::vector<double> losses;
  for (int i = 0; i < 4; ++i) losses.push_back(straight.step().loss);
  Trainer first(config(), data);
  for (int i = 0; i < 2; ++i) CHECK(first.step().loss == losses[static_cast<size_t>(i)]);
  first.save(dir / "half.safetensors");
  const auto resumed = Trainer::resume(dir / "half.safetensors", data);
  CHECK(resumed->steps_done() == 2);
  CHECK(resumed->vocabulary() == straight.vocabulary());
  CHECK(resumed->stats().std.to_vector() == straight.stats().std.to_vector());
  for (int i = 2; i < 4; ++i) CHECK(resumed->step().loss == losses[static_cast<size_t>(i)]);
  CHECK(m23::testing::parameter_values(resumed->model()) == m23::testing::parameter_values(straight.model()));
  CHECK(m23::testing::parameter_values(resumed->text()) == m23::testing::parameter_values(straight.text()));
  for (const auto& [n, t] : straight.ema().shadow()) {
    INFO(n);
    CHECK(resumed->ema().shadow().at(n).to_vector() == t.to_vector());
  }
}

TEST_CASE(
    "Trainer: the mv stage starts from the 2D checkpoint and trains only mv_*, embed_cam, root_process") {
  const auto data = clips();
  m23::testing::TempDir dir;
  Trainer base(config(), data);
  (void)base.step();
  base.save(dir / "2d.safetensors");
  TrainerConfig mc = config();
  mc.stage = Stage::MultiView;
  mc.views = 3;
  mc.init_ema = false;  // the raw weights, compared below (the EMA start: test_trainer_switches)
  // No weight decay: AdamW's decay would move a parameter whose gradient is missing (all zero), so
  // below only a real gradient moves a parameter.
  mc.weight_decay = 0;
  Trainer mv(mc, data, dir / "2d.safetensors");
  const auto before = m23::testing::parameter_values(mv.model());
  const auto base_params = m23::testing::parameter_values(base.model());
  int64_t taken = 0;
  for (const auto& [n, v] : before)
    if (base_params.count(n)) {
      CHECK(v == base_params.at(n));  // taken over from the 2D model
      ++taken;
    }
  // Every 2D parameter has its namesake in the mv model (a renamed one would not be compared),
  // and the mv model adds only the mv parts.
  CHECK(taken == static_cast<int64_t>(base_params.size()));
  for (const auto& [n, v] : before)
    if (!base_params.count(n)) {
      INFO(n);
      CHECK((n.find(".mv_") != std::string::npos || n.rfind("embed_cam.", 0) == 0 ||
             n.rfind("root_process.", 0) == 0));
    }
  for (int i = 0; i < 2; ++i) (void)mv.step();
  for (const auto& [n, v] : m23::testing::parameter_values(mv.model())) {
    const bool trains = n.find(".mv_") != std::string::npos || n.rfind("embed_cam.", 0) == 0 ||
                        n.rfind("root_process.", 0) == 0;
    INFO(n);
    CHECK((v != before.at(n)) == trains);
  }
  mv.save(dir / "mv.safetensors");
  CHECK(Trainer::resume(dir / "mv.safetensors", data)->steps_done() == 2);
}

TEST_CASE("Trainer: the mv stage from scratch (w/o pretrain) trains every parameter, also after a resume") {
  const auto data = clips();
  m23::testing::TempDir dir;
  TrainerConfig mc = config();
  mc.stage = Stage::MultiView;
  mc.views = 3;
  mc.weight_decay = 0;  // so that only a gradient moves a parameter (decay moves them all)
  Trainer mv(mc, data);
  CHECK(mv.model().num_parameters(true) == mv.model().num_parameters());
  CHECK(mv.text().num_parameters(true) == mv.text().num_parameters());
  const auto before = m23::testing::parameter_values(mv.model());
  const auto text_before = m23::testing::parameter_values(mv.text());
  for (int i = 0; i < 2; ++i) (void)mv.step();
  mv.save(dir / "mv.safetensors");
  // Every parameter of the denoiser and of the text encoder has a gradient and moves.
  int64_t changed = 0;
  for (const auto& [n, v] : m23::testing::parameter_values(mv.model())) {
    INFO(n);
    CHECK(v != before.at(n));
    changed += v != before.at(n);
  }
  CHECK(changed == static_cast<int64_t>(before.size()));
  for (const auto& [n, v] : m23::testing::parameter_values(mv.text())) {
    INFO("text ", n);
    CHECK(v != text_before.at(n));
  }
  const auto r = Trainer::resume(dir / "mv.safetensors", data);
  CHECK(r->model().num_parameters(true) == r->model().num_parameters());
  CHECK(r->step().loss == mv.step().loss);
  // Loaded for sampling with its EMA (which covers every parameter) and exported.
  const TrainedModel tm = load_trained(dir / "mv.safetensors");
  CHECK(tm.model->config().multiview);
  export_trained(dir / "mv.safetensors", dir / "mv_export.safetensors");
  CHECK(load_trained(dir / "mv_export.safetensors").step == 2);
}

TEST_CASE("Trainer: fixed word vectors under a learned projection; resumed and loaded for sampling") {
  const auto data = clips();
  m23::testing::TempDir dir;
  TrainerConfig c = config();
  c.word_vectors = (std::filesystem::path(M23_FIXTURES_DIR) / "text" / "glove_sample.txt").string();
  Trainer t(c, data);
  CHECK(t.text().type_name() == "GloveTextEncoder");
  const double l0 = t.step().loss;
  CHECK(std::isfinite(l0));
  t.save(dir / "g.safetensors");
  const auto r = Trainer::resume(dir / "g.safetensors", data);
  CHECK(r->config().word_vectors == c.word_vectors);
  CHECK(m23::testing::parameter_values(r->text()) == m23::testing::parameter_values(t.text()));
  CHECK(r->step().loss == t.step().loss);  // the resumed run continues as the first
  const TrainedModel tm = load_trained(dir / "g.safetensors");
  CHECK(tm.text->type_name() == "GloveTextEncoder");
  // The fixed vectors are the file's, untrained (so the EMA's equal them too).
  const auto* ge = dynamic_cast<const nn::GloveTextEncoder*>(tm.text.get());
  const auto* gt = dynamic_cast<const nn::GloveTextEncoder*>(&t.text());
  REQUIRE(ge != nullptr);
  REQUIRE(gt != nullptr);
  CHECK(ge->fixed_vectors().to_vector() == gt->fixed_vectors().to_vector());
  CHECK(ge->covered_words() == gt->covered_words());
  CHECK(ge->covered_words() > 0);
  c.word_vectors = (dir / "absent.txt").string();
  CHECK(m23::testing::error_of([&] { Trainer bad(c, data); }).find("absent.txt") != std::string::npos);
}

TEST_CASE("Trainer: errors") {
  const auto data = clips();
  TrainerConfig c = config();
  c.model = "huge";
  CHECK(m23::testing::error_of([&] { Trainer t(c, data); }).find("huge") != std::string::npos);
  c = config();
  c.min_frames = 500;
  c.max_frames = 600;
  c.min_clip_frames = 500;  // (with the default 16 these clips would train whole)
  CHECK(m23::testing::error_of([&] { Trainer t(c, data); }).find("no clip") != std::string::npos);
  m23::testing::TempDir dir;
  std::ofstream(dir / "bad.safetensors") << "not a checkpoint";
  CHECK(m23::testing::error_of([&] {
          (void)Trainer::resume(dir / "bad.safetensors", data);
        }).find("bad.safetensors") != std::string::npos);
}

TEST_CASE("Stage: one name table; an unknown name lists the known ones; the trainer's stages") {
  for (const std::string& name : stage_names()) CHECK(to_string(parse_stage(name)) == name);
  CHECK(stage_names() == std::vector<std::string>{"2d", "mv", "all", "mdm3d", "evaluator"});
  const std::string e = m23::testing::error_of([] { (void)parse_stage("3d"); });
  CHECK(e.find("'3d'") != std::string::npos);
  CHECK(e.find("2d, mv, all, mdm3d, evaluator") != std::string::npos);
  CHECK(trains_denoiser(Stage::Mdm3d));
  CHECK(!trains_denoiser(Stage::All));
  TrainerConfig c = config();
  c.stage = Stage::Evaluator;
  CHECK(m23::testing::error_of([&] { Trainer t(c, clips()); }).find("evaluator") != std::string::npos);
}
