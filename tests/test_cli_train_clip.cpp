// m23-train and m23-sample with CLIP's frozen text encoder (--text-encoder clip:WEIGHTS, issue 16):
// weights of CLIP's vocabulary and context but a small width (written here at random in OpenAI's
// names), CLIP's real vocabulary file (../shared/data/clip; skipped without it). The run records
// both paths, stores none of CLIP's weights, and m23-sample reads them again. And m23-sample on a
// published checkpoint (the released layout, pipeline/published.h) with CLIP given by flag.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

#include "data/layout.h"
#include "data/procedural.h"
#include "pipeline/published.h"
#include "tensor/io_common.h"
#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"
#include "tests/cli.h"
#include "tests/skip.h"
#include "tests/test_util.h"

namespace {

namespace fs = std::filesystem;
using m23::testing::run_cli;

fs::path clip_vocab() { return fs::path(M23_SHARED_DIR) / "data" / "clip" / "bpe_simple_vocab_16e6.txt.gz"; }

// CLIP's text tower, OpenAI's names: vocabulary 49,408, context 77, width 64 (1 head), 1 layer,
// projection 32; values from a fixed linear congruential sequence in [-0.1, 0.1) (LayerNorm
// weights near 1).
void write_clip(const fs::path& path) {
  uint64_t state = 12345;
  const auto fill = [&](m23::Shape shape, float center) {
    m23::Tensor t = m23::Tensor::zeros(shape);
    for (int64_t i = 0; i < t.numel(); ++i) {
      state = state * 6364136223846793005ULL + 1442695040888963407ULL;
      t.data()[i] = center + (static_cast<float>(state >> 40) / static_cast<float>(1 << 24) - 0.5f) * 0.2f;
    }
    return t;
  };
  const int64_t W = 64;
  std::map<std::string, m23::Tensor> sd;
  sd["token_embedding.weight"] = fill({49408, W}, 0);
  sd["positional_embedding"] = fill({77, W}, 0);
  const std::string b = "transformer.resblocks.0.";
  for (const char* ln : {"ln_1", "ln_2"}) {
    sd[b + ln + ".weight"] = fill({W}, 1);
    sd[b + ln + ".bias"] = fill({W}, 0);
  }
  sd[b + "attn.in_proj_weight"] = fill({3 * W, W}, 0);
  sd[b + "attn.in_proj_bias"] = fill({3 * W}, 0);
  sd[b + "attn.out_proj.weight"] = fill({W, W}, 0);
  sd[b + "attn.out_proj.bias"] = fill({W}, 0);
  sd[b + "mlp.c_fc.weight"] = fill({4 * W, W}, 0);
  sd[b + "mlp.c_fc.bias"] = fill({4 * W}, 0);
  sd[b + "mlp.c_proj.weight"] = fill({W, 4 * W}, 0);
  sd[b + "mlp.c_proj.bias"] = fill({W}, 0);
  sd["ln_final.weight"] = fill({W}, 1);
  sd["ln_final.bias"] = fill({W}, 0);
  sd["text_projection"] = fill({W, 32}, 0);
  m23::save_safetensors(path, sd);
}

void write_data(const fs::path& dir) {
  m23::data::ProceduralOptions o;
  o.clips = 6;
  o.seed = 2;
  o.min_seconds = 2;
  o.max_seconds = 3;
  const std::vector<m23::data::Clip3D> clips = m23::data::generate_procedural(o);
  m23::data::Splits s;
  for (const auto& c : clips) s.train.push_back(c.name);
  m23::data::write_dataset3d(dir, clips, s);
}

}  // namespace

TEST_CASE("m23-train --text-encoder clip: trains on CLIP's features; m23-sample reads the weights again") {
  if (!fs::exists(clip_vocab())) return m23::testing::skip("no " + clip_vocab().string());
  m23::testing::TempDir dir;
  write_data(dir / "data");
  write_clip(dir / "clip.safetensors");
  const std::string base = fmt::format(
      "--threads 2 --data '{}' --batch 3 --min-frames 30 --max-frames 48 --seed 3 --steps 2 --clip-vocab "
      "'{}'",
      (dir / "data").string(), clip_vocab().string());
  for (const char* kind : {"clip", "clip-pooled"}) {
    INFO(kind);
    const fs::path run = dir / kind;
    const m23::testing::CliRun t =
        run_cli(M23_TRAIN_EXE, fmt::format("{} --text-encoder {}:'{}' -o '{}'", base, kind,
                                           (dir / "clip.safetensors").string(), run.string()));
    INFO("stderr: ", t.err);
    REQUIRE(t.code == 0);
    std::map<std::string, std::string> meta;
    const auto tensors = m23::load_safetensors(run / "checkpoint.safetensors", &meta);
    for (const auto& [name, v] : tensors) CHECK(name.find("token_embedding") == std::string::npos);
    const nlohmann::json cfg = nlohmann::json::parse(meta.at("config")).at("trainer");
    CHECK(cfg.at("text_encoder") ==
          fmt::format("{}:{}", kind, fs::absolute(dir / "clip.safetensors").lexically_normal().string()));
    CHECK(cfg.at("clip_vocab") == fs::absolute(clip_vocab()).lexically_normal().string());
    const m23::testing::CliRun s =
        run_cli(M23_SAMPLE_EXE, fmt::format("--threads 2 --checkpoint '{}' --text 'a person walks forward' "
                                            "--frames 30 --sampler ddim --steps 3 --seed 1 -o '{}'",
                                            (run / "checkpoint.safetensors").string(), (dir / "s").string()));
    INFO("sample stderr: ", s.err);
    CHECK(s.code == 0);
    // The weights moved: the checkpoint's path no longer works, --text-encoder says where they are now.
    if (std::string(kind) == "clip") {
      fs::rename(dir / "clip.safetensors", dir / "moved.safetensors");
      const std::string args = fmt::format(
          "--threads 2 --checkpoint '{}' --text 'a person walks forward' --frames 30 "
          "--sampler ddim --steps 3 --seed 1",
          (run / "checkpoint.safetensors").string());
      const m23::testing::CliRun gone =
          run_cli(M23_SAMPLE_EXE, args + fmt::format(" -o '{}'", (dir / "s2").string()));
      CHECK(gone.code == 1);
      CHECK(gone.err.find("clip.safetensors") != std::string::npos);
      const m23::testing::CliRun moved = run_cli(
          M23_SAMPLE_EXE, args + fmt::format(" --text-encoder clip:'{}' -o '{}'",
                                             (dir / "moved.safetensors").string(), (dir / "s3").string()));
      INFO("moved stderr: ", moved.err);
      CHECK(moved.code == 0);
      const m23::testing::CliRun other = run_cli(
          M23_SAMPLE_EXE, args + fmt::format(" --text-encoder clip-pooled:'{}' -o '{}'",
                                             (dir / "moved.safetensors").string(), (dir / "s4").string()));
      CHECK(other.code == 1);
      CHECK(other.err.find("not a clip-pooled text encoder") != std::string::npos);
      fs::rename(dir / "moved.safetensors", dir / "clip.safetensors");
    }
  }
  // Refusals: no vocabulary, a weights file that is not there, an unknown kind.
  const std::string data = fmt::format("--threads 2 --data '{}' --steps 1", (dir / "data").string());
  m23::testing::CliRun r =
      run_cli(M23_TRAIN_EXE, fmt::format("{} --text-encoder clip:'{}' -o '{}'", data,
                                         (dir / "clip.safetensors").string(), (dir / "x").string()));
  CHECK(r.code == 1);
  CHECK(r.err.find("--clip-vocab") != std::string::npos);
  r = run_cli(M23_TRAIN_EXE,
              fmt::format("{} --text-encoder clip:'{}' --clip-vocab '{}' -o '{}'", data,
                          (dir / "none.pt").string(), clip_vocab().string(), (dir / "x").string()));
  CHECK(r.code == 1);
  CHECK(r.err.find("none.pt") != std::string::npos);
  r = run_cli(M23_TRAIN_EXE,
              fmt::format("{} --text-encoder clipz:'{}' --clip-vocab '{}' -o '{}'", data,
                          (dir / "clip.safetensors").string(), clip_vocab().string(), (dir / "x").string()));
  CHECK(r.code == 1);
  CHECK(r.err.find("write clip:WEIGHTS") != std::string::npos);
  CHECK(!fs::exists(dir / "x" / "checkpoint.safetensors"));
}

TEST_CASE("m23-sample on a published checkpoint (the released layout): CLIP and vocabulary by flag") {
  if (!fs::exists(clip_vocab())) return m23::testing::skip("no " + clip_vocab().string());
  m23::testing::TempDir dir;
  write_clip(dir / "clip.safetensors");
  // The fixture's released checkpoint (tests/fixtures/published), its text projection widened to this
  // CLIP's 64 features, written as m23-data convert writes a state dict.
  const fs::path ckpt = fs::path(M23_FIXTURES_DIR) / "published" / "released_mv.ckpt";
  const m23::pipeline::PublishedState st = m23::pipeline::read_published_state(ckpt);
  m23::SafeTensorsFile f;
  for (const auto& [k, a] : st.tensors) {
    if (k == "embed_text.weight") {
      std::vector<float> v(static_cast<size_t>(a.shape[0]) * 64);
      for (size_t i = 0; i < v.size(); ++i) v[i] = 0.05f * std::sin(0.37f * static_cast<float>(i));
      f.add("pipeline.denoisermv." + k, m23::HostArray::from_values(m23::Shape({a.shape[0], 64}), v));
    } else {
      f.add("pipeline.denoisermv." + k, a);
    }
  }
  const fs::path state = dir / "released.safetensors";
  m23::write_safetensors(state, f);
  const std::string base = fmt::format(
      "--threads 2 --checkpoint '{}' --text 'a person walks forward' "
      "--frames 30 --seed 4 --no-gif",
      state.string());
  const m23::testing::CliRun s =
      run_cli(M23_SAMPLE_EXE, fmt::format("{} --text-encoder clip:'{}' --clip-vocab '{}' -o '{}'", base,
                                          (dir / "clip.safetensors").string(), clip_vocab().string(),
                                          (dir / "out").string()));
  INFO("stderr: ", s.err);
  REQUIRE(s.code == 0);
  CHECK(s.err.find("denoiser under 'pipeline.denoisermv.'") != std::string::npos);
  CHECK(s.err.find("heads from SPEC's default") !=
        std::string::npos);  // a state dict has no hyper-parameters
  const m23::Tensor joints = m23::load_npy(dir / "out" / "00_00_a_person_walks_forward.npy");
  CHECK(joints.shape() == m23::Shape({30, 22, 3}));
  for (float v : joints.to_vector()) REQUIRE(std::isfinite(v));
  const nlohmann::json js = nlohmann::json::parse(
      m23::read_text_file_bounded(dir / "out" / "00_00_a_person_walks_forward.json", "test"));
  CHECK(js.at("stage") == "mv");
  CHECK(js.at("sampler") == "ddpm");
  CHECK(js.at("guidance") == 1.0);
  CHECK(js.at("data_licences").at(0).get<std::string>().find("published weights") != std::string::npos);
  // A prompt longer than CLIP's context is read cut, and said so.
  std::string lng = "a person";
  for (int i = 0; i < 40; ++i) lng += " walks and turns";
  const m23::testing::CliRun cut = run_cli(
      M23_SAMPLE_EXE,
      fmt::format(
          "--threads 2 --checkpoint '{}' --text '{}' --frames 30 --seed 4 --no-gif --sampler ddim --steps 2 "
          "--text-encoder clip:'{}' --clip-vocab '{}' -o '{}'",
          state.string(), lng, (dir / "clip.safetensors").string(), clip_vocab().string(),
          (dir / "cut").string()));
  INFO("cut stderr: ", cut.err);
  CHECK(cut.code == 0);
  CHECK(cut.err.find("warning: prompt 1: 124 CLIP tokens, more than its context of 77") != std::string::npos);
  // The same seed gives the same motion; CLIP is required, the pooled feature refused.
  const m23::testing::CliRun again =
      run_cli(M23_SAMPLE_EXE, fmt::format("{} --text-encoder clip:'{}' --clip-vocab '{}' -o '{}'", base,
                                          (dir / "clip.safetensors").string(), clip_vocab().string(),
                                          (dir / "again").string()));
  REQUIRE(again.code == 0);
  CHECK(m23::load_npy(dir / "again" / "00_00_a_person_walks_forward.npy").to_vector() == joints.to_vector());
  const m23::testing::CliRun no_clip =
      run_cli(M23_SAMPLE_EXE, fmt::format("{} -o '{}'", base, (dir / "x").string()));
  CHECK(no_clip.code == 1);
  CHECK(no_clip.err.find("holds no CLIP weights") != std::string::npos);
  CHECK(!fs::exists(dir / "x"));
  const m23::testing::CliRun pooled =
      run_cli(M23_SAMPLE_EXE,
              fmt::format("{} --text-encoder clip-pooled:'{}' --clip-vocab '{}' -o '{}'", base,
                          (dir / "clip.safetensors").string(), clip_vocab().string(), (dir / "x").string()));
  CHECK(pooled.code == 1);
  CHECK(pooled.err.find("token features") != std::string::npos);
}
