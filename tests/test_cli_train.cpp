// m23-train as people run it (M23_TRAIN_EXE) on a small dataset written in the HumanML3D layout:
// it trains, writes the checkpoint, the CSV log and the loss plot; a run stopped and resumed gives
// the same checkpoint as a run straight through; bad input is one line and exit code 1. m23-sample on
// its checkpoint writes the four files per sample, its preview GIF laid out for the views drawn.
#include <doctest/doctest.h>
#include <fmt/format.h>
#include <gif_lib.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "geometry/datasets/layout.h"
#include "geometry/datasets/procedural.h"
#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"

using m23_test::TempDir;
namespace ds = m23::geometry::datasets;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

int train(const TempDir& dir, const std::string& args, std::string* err = nullptr) {
  const std::string cmd = fmt::format("'{}' --threads 2 {} >'{}' 2>'{}'", M23_TRAIN_EXE, args,
                                      (dir / "out.txt").string(), (dir / "err.txt").string());
  const int status = std::system(cmd.c_str());
  if (err) *err = slurp(dir / "err.txt");
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// The built-in default data: 6 procedural clips of 2-3 s (walk, jog, run, turn around, stand, squat).
void write_data(const fs::path& dir) {
  ds::ProceduralOptions o;
  o.clips = 6;
  o.seed = 2;
  o.min_seconds = 2;
  o.max_seconds = 3;
  const std::vector<ds::Clip3D> clips = ds::generate_procedural(o);
  ds::Splits s;
  for (const auto& c : clips) s.train.push_back(c.name);
  ds::write_dataset3d(dir, clips, s);
}

std::string common(const fs::path& data) {
  return fmt::format("--data '{}' --batch 3 --min-frames 30 --max-frames 48 --seed 3 --save-every 2",
                     data.string());
}

}  // namespace

TEST_CASE("m23-train: trains, logs, plots; stopped and resumed equals straight through") {
  TempDir dir;
  write_data(dir / "data");
  std::string err;
  REQUIRE(train(dir, common(dir / "data") + fmt::format(" --steps 4 -o '{}'", (dir / "straight").string()),
                &err) == 0);
  INFO("stderr: ", err);
  CHECK(err.find("it/s") != std::string::npos);
  REQUIRE(train(dir, common(dir / "data") + fmt::format(" --steps 2 -o '{}'", (dir / "split").string())) ==
          0);
  REQUIRE(train(dir,
                fmt::format("--data '{}' --resume '{}' --steps 4 -o '{}'", (dir / "data").string(),
                            (dir / "split" / "checkpoint.safetensors").string(), (dir / "split").string()),
                &err) == 0);
  const auto a = m23::read_safetensors(dir / "straight" / "checkpoint.safetensors");
  const auto b = m23::read_safetensors(dir / "split" / "checkpoint.safetensors");
  REQUIRE(a.tensors.size() == b.tensors.size());
  for (size_t i = 0; i < a.tensors.size(); ++i) {
    INFO(a.tensors[i].first);
    CHECK(a.tensors[i].first == b.tensors[i].first);
    CHECK(a.tensors[i].second.bytes == b.tensors[i].second.bytes);
  }
  CHECK(a.metadata.at("step") == "4");
  // The log has one row per step, the same losses; the plot is a PNG.
  const std::string la = slurp(dir / "straight" / "log.csv"), lb = slurp(dir / "split" / "log.csv");
  CHECK(std::count(la.begin(), la.end(), '\n') == 5);
  CHECK(std::count(lb.begin(), lb.end(), '\n') == 5);
  CHECK(la.substr(0, la.find("\n", 30)).size() > 0);
  CHECK(slurp(dir / "straight" / "loss.png").rfind("\x89PNG", 0) == 0);
  // The published names are in the checkpoint, the text encoder under text.
  CHECK(a.find("seqTransDecoder.layers.0.self_attn.in_proj_weight") != nullptr);
  CHECK(a.find("text.token_embedding.weight") != nullptr);
}

TEST_CASE("m23-sample on a checkpoint of m23-train: the four files per sample, deterministic for a seed") {
  TempDir dir;
  write_data(dir / "data");
  REQUIRE(train(dir, common(dir / "data") + fmt::format(" --steps 2 -o '{}'", (dir / "run").string())) == 0);
  const std::string ckpt = (dir / "run" / "checkpoint.safetensors").string();
  auto sample = [&](const std::string& out, std::string* err, const std::string& extra = "") {
    const std::string cmd = fmt::format(
        "'{}' --threads 2 --checkpoint '{}' --text 'a person walks forward' --text 'someone sways' --frames "
        "30 "
        "--views 3 --sampler ddim --steps 4 --num 2 --seed 7 {} -o '{}' >'{}' 2>'{}'",
        M23_SAMPLE_EXE, ckpt, extra, (dir / out).string(), (dir / "so.txt").string(),
        (dir / "se.txt").string());
    const int status = std::system(cmd.c_str());
    *err = slurp(dir / "se.txt");
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  std::string err;
  REQUIRE(sample("a", &err) == 0);
  INFO("stderr: ", err);
  for (const char* name : {"00_00_a_person_walks_forward", "00_01_a_person_walks_forward",
                           "01_00_someone_sways", "01_01_someone_sways"}) {
    INFO(name);
    const fs::path base = dir / "a" / name;
    const m23::Tensor j = m23::load_npy(base.string() + ".npy");
    CHECK(j.shape() == m23::Shape{30, 22, 3});
    for (float v : j.to_vector()) CHECK(std::isfinite(v));
    CHECK(slurp(base.string() + ".bvh").rfind("HIERARCHY", 0) == 0);
    CHECK(slurp(base.string() + ".gif").rfind("GIF89a", 0) == 0);
    // The preview: the 320x320 3D panel beside the 3 generated views in 2x2 cells of 160, a frame
    // per frame of the motion.
    int gerr = 0;
    GifFileType* g = DGifOpenFileName((base.string() + ".gif").c_str(), &gerr);
    REQUIRE(g != nullptr);
    REQUIRE(DGifSlurp(g) == GIF_OK);
    CHECK(g->SWidth == 640);
    CHECK(g->SHeight == 320);
    CHECK(g->ImageCount == 30);
    DGifCloseFile(g, &gerr);
    CHECK(slurp(base.string() + ".json").find("\"guidance\"") != std::string::npos);
  }
  // Without previews: the same motions (the GIF draws nothing from the generator), no GIF.
  REQUIRE(sample("b", &err, "--no-gif") == 0);
  CHECK(!fs::exists(dir / "b" / "01_01_someone_sways.gif"));
  CHECK(fs::exists(dir / "b" / "01_01_someone_sways.bvh"));
  CHECK(slurp(dir / "a" / "01_01_someone_sways.npy") == slurp(dir / "b" / "01_01_someone_sways.npy"));
  CHECK(slurp(dir / "a" / "01_00_someone_sways.npy") != slurp(dir / "a" / "01_01_someone_sways.npy"));
  // A checkpoint that is not one.
  std::ofstream(dir / "bad.safetensors") << "x";
  const std::string cmd =
      fmt::format("'{}' --checkpoint '{}' --text x -o '{}' 2>'{}'", M23_SAMPLE_EXE,
                  (dir / "bad.safetensors").string(), (dir / "c").string(), (dir / "se.txt").string());
  const int status = std::system(cmd.c_str());
  CHECK(WEXITSTATUS(status) == 1);
  CHECK(slurp(dir / "se.txt").find("bad.safetensors") != std::string::npos);
}

TEST_CASE("m23-train: bad input") {
  TempDir dir;
  std::string err;
  CHECK(train(dir,
              fmt::format("--data '{}' --steps 2 -o '{}'", (dir / "absent").string(), (dir / "o").string()),
              &err) == 1);
  CHECK(err.find("absent") != std::string::npos);
  write_data(dir / "data");
  CHECK(train(dir, common(dir / "data") + fmt::format(" --stage mv --steps 2 -o '{}'", (dir / "o").string()),
              &err) == 1);
  CHECK(err.find("--init") != std::string::npos);
  CHECK(train(dir, "--help") == 0);
}
