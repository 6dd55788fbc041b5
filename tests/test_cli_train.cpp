// m23-train as people run it (M23_TRAIN_EXE) on a small dataset written in the HumanML3D layout:
// it trains, writes the checkpoint, the CSV log and the loss plot; a run stopped and resumed gives
// the same checkpoint as a run straight through; bad input is one line and exit code 1. m23-sample on
// its checkpoint writes the four files per sample, its preview GIF laid out for the views drawn.
#include <doctest/doctest.h>
#include <fmt/format.h>
#include <gif_lib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "data/layout.h"
#include "data/procedural.h"
#include "data/synth2d.h"
#include "geometry/bvh.h"
#include "geometry/bvh_smpl.h"
#include "geometry/frame_array.h"
#include "geometry/skeleton.h"
#include "pipeline/generate.h"
#include "pipeline/trained_model.h"
#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"
#include "tests/cli.h"
#include "tests/pipeline_test_util.h"
#include "tests/test_io_util.h"
#include "tests/test_util.h"

using m23::testing::run_cli;
using m23::testing::slurp;
using m23::testing::TempDir;

namespace {

// `m23-train --threads 2 ARGS`: its exit code; its stderr and stdout in *err and *out if given.
int train(const std::string& args, std::string* err = nullptr, std::string* out = nullptr) {
  const m23::testing::CliRun r = run_cli(M23_TRAIN_EXE, "--threads 2 " + args);
  if (err) *err = r.err;
  if (out) *out = r.out;
  return r.code;
}

// The built-in default data: 6 procedural clips of 2-3 s (walk, jog, run, turn around, stand, squat).
void write_data(const fs::path& dir) {
  data::ProceduralOptions o;
  o.clips = 6;
  o.seed = 2;
  o.min_seconds = 2;
  o.max_seconds = 3;
  const std::vector<data::Clip3D> clips = data::generate_procedural(o);
  data::Splits s;
  for (const auto& c : clips) s.train.push_back(c.name);
  data::write_dataset3d(dir, clips, s);
}

// The same kind of clips filmed by synth2d's hand-held camera (SMPL-22 keypoints with detector
// errors and confidences): a small 2D-layout dataset.
void write_data2d(const fs::path& dir) {
  data::ProceduralOptions o;
  o.clips = 5;
  o.seed = 9;
  o.min_seconds = 2;
  o.max_seconds = 3;
  data::Synth2DOptions so;
  so.seed = 1;
  std::vector<data::Clip2D> clips;
  data::Splits s;
  for (const auto& c : data::generate_procedural(o)) {
    clips.push_back(data::synth2d_view(c, 0, so).clip);
    s.train.push_back(c.name);
  }
  data::write_dataset2d(dir, clips, s);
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
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 4 -o '{}'", (dir / "straight").string()),
                &err) == 0);
  INFO("stderr: ", err);
  CHECK(err.find("it/s") != std::string::npos);
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 2 -o '{}'", (dir / "split").string())) == 0);
  REQUIRE(train(fmt::format("--data '{}' --resume '{}' --steps 4 -o '{}'", (dir / "data").string(),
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
  // Row for row the same step, loss and gradient norm (the seconds column differs).
  const auto columns = [](const std::string& log) {
    std::vector<std::string> rows;
    std::istringstream in(log);
    std::string line;
    while (std::getline(in, line)) rows.push_back(line.substr(0, line.rfind(',')));
    return rows;
  };
  CHECK(la.rfind("step,loss,grad_norm,seconds\n", 0) == 0);
  CHECK(columns(la) == columns(lb));
  {
    // A PNG of 640x360 (its IHDR), the plot with labelled axes (render/text.h's glyphs).
    const std::string png = slurp(dir / "straight" / "loss.png");
    REQUIRE(png.size() > 24);
    CHECK(png.rfind("\x89PNG", 0) == 0);
    auto be32 = [&](size_t at) {
      return (uint32_t(uint8_t(png[at])) << 24) | (uint32_t(uint8_t(png[at + 1])) << 16) |
             (uint32_t(uint8_t(png[at + 2])) << 8) | uint32_t(uint8_t(png[at + 3]));
    };
    CHECK(be32(16) == 640);
    CHECK(be32(20) == 360);
  }
  // The published names are in the checkpoint, the text encoder under text.
  CHECK(a.find("seqTransDecoder.layers.0.self_attn.in_proj_weight") != nullptr);
  CHECK(a.find("text.token_embedding.weight") != nullptr);
}

TEST_CASE("m23-sample on a checkpoint of m23-train: the four files per sample, deterministic for a seed") {
  TempDir dir;
  write_data(dir / "data");
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 2 -o '{}'", (dir / "run").string())) == 0);
  const std::string ckpt = (dir / "run" / "checkpoint.safetensors").string();
  auto sample = [&](const std::string& out, std::string* err, const std::string& extra = "") {
    const m23::testing::CliRun r = run_cli(
        M23_SAMPLE_EXE, fmt::format("--threads 2 --checkpoint '{}' --text 'a person walks forward' --text "
                                    "'someone sways' --frames 30 --views 3 --sampler ddim --steps 4 --num 2 "
                                    "--seed 7 {} -o '{}'",
                                    ckpt, extra, (dir / out).string()));
    *err = r.err;
    return r.code;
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
    // Every frame covers the canvas and draws something in the 3D panel (more than the background's
    // colours), and the figure moves: the first and last frames differ.
    if (g->ImageCount == 30) {
      for (int k = 0; k < 30; ++k) {
        INFO("frame ", k);
        const SavedImage& im = g->SavedImages[k];
        REQUIRE(im.ImageDesc.Width == 640);
        REQUIRE(im.ImageDesc.Height == 320);
        std::vector<int> seen(256, 0);
        for (int y = 0; y < 320; ++y)
          for (int x = 0; x < 320; ++x) seen[im.RasterBits[y * 640 + x]] = 1;
        CHECK(std::count(seen.begin(), seen.end(), 1) >= 3);
      }
      CHECK(std::memcmp(g->SavedImages[0].RasterBits, g->SavedImages[29].RasterBits, 640 * 320) != 0);
    }
    DGifCloseFile(g, &gerr);
    const auto js = nlohmann::json::parse(slurp(base.string() + ".json"));
    CHECK(js.at("guidance") == 1.0);
    CHECK(js.at("sampler") == "ddim");
    CHECK(js.at("steps") == 4);
    CHECK(js.at("spacing") == "trailing");
    CHECK(js.at("uncond_camera") == "zero");
    CHECK(js.at("views") == 3);
    CHECK(js.at("frames") == 30);
    CHECK(js.at("fps") == 30);
    CHECK(js.at("seed") == 7);
    CHECK(js.at("text") == (name[1] == '0' ? "a person walks forward" : "someone sways"));
    CHECK(js.at("sample") == (name[4] - '0'));
    CHECK(js.contains("height_norm"));
    CHECK(js.contains("floor"));
    // The .npy's bones are the fitted lengths the JSON records, in every frame.
    const auto lengths = js.at("skeleton_fit").at("bone_lengths_m").get<std::vector<double>>();
    REQUIRE(lengths.size() == 22);
    const m23::geometry::Positions p = m23::geometry::positions_from_tensor(j);
    double worst_bone = 0;
    for (int64_t f = 0; f < p.frames; ++f) {
      const auto len = m23::geometry::smpl22().bone_lengths(p.frame(f));
      for (size_t b = 1; b < 22; ++b) worst_bone = std::max(worst_bone, std::abs(len[b] - lengths[b]));
    }
    CHECK(worst_bone < 1e-4);
    // The BVH is the .npy's motion (our reader, forward kinematics).
    const m23::Tensor bj = m23::geometry::bvh_to_smpl22(m23::geometry::read_bvh(base.string() + ".bvh"));
    REQUIRE(bj.shape() == j.shape());
    CHECK(max_abs_diff(bj, j) < 1e-3);
  }
  // A prompt that is not UTF-8 is refused before anything is loaded or written (it used to write the
  // .npy and .bvh, then die in the JSON writer and skip the later prompts); from a file, by line.
  {
    const m23::testing::CliRun u =
        run_cli(M23_SAMPLE_EXE, fmt::format("--checkpoint '{}' --text 'a person walks' --text 'a \xc3( walk' "
                                            "--frames 12 --no-gif -o '{}'",
                                            ckpt, (dir / "utf8").string()));
    m23::testing::record_refusal("a prompt that is not UTF-8", M23_SAMPLE_EXE, "--text 'a \\xc3( walk' ...",
                                 u.err, dir.path());
    CHECK(u.code == 1);
    CHECK(u.err.find("--text 2: invalid UTF-8 at byte 2 (c3 28 20 77)") != std::string::npos);
    CHECK(!fs::exists(dir / "utf8"));
    std::ofstream(dir / "prompts.txt") << "a person walks\nsomeone \xc3\x28 jumps\n";
    const m23::testing::CliRun f =
        run_cli(M23_SAMPLE_EXE, fmt::format("--checkpoint '{}' --text-file '{}' --frames 12 --no-gif -o '{}'",
                                            ckpt, (dir / "prompts.txt").string(), (dir / "utf8").string()));
    CHECK(f.code == 1);
    CHECK(f.err.find("prompts.txt:2: invalid UTF-8 at byte 8 (c3 28 20 6a)") != std::string::npos);
    CHECK(!fs::exists(dir / "utf8"));
  }
  // Requests that cannot be met are refused before any output exists, not clamped or failed late:
  // a seed past 64 bits (was clamped to 2^64 - 1), DDIM steps past the schedule's 100 (failed after
  // loading, leaving an empty directory), frames past the model's positional table.
  for (const auto& [args, says] : std::vector<std::pair<std::string, std::string>>{
           {"--seed 18446744073709551616", "'18446744073709551616' is out of range"},
           {"--seed -1", "--seed: must be >= 0"},
           {"--sampler ddim --steps 500", "--steps 500: the models have 100 diffusion steps, so at most 100"},
           {"--frames 5000 --sampler ddim --steps 2",
            "--frames 5000: this model draws at most 4999 frames (its positional table has 5000 rows)"},
           {"--guidance nan", "--guidance: must be a finite number, got 'nan'"}}) {
    const m23::testing::CliRun r =
        run_cli(M23_SAMPLE_EXE, fmt::format("--checkpoint '{}' --text 'a person walks' --no-gif {} -o '{}'",
                                            ckpt, args, (dir / "refused").string()));
    m23::testing::record_refusal("a request that cannot be met", M23_SAMPLE_EXE, args, r.err, dir.path());
    CAPTURE(args);
    CAPTURE(r.err);
    CHECK(r.code != 0);
    CHECK(r.err.find(says) != std::string::npos);
    CHECK(!fs::exists(dir / "refused"));
  }
  // A word the model never saw is said, not silently read as <unk>; a known prompt draws no warning.
  {
    const m23::testing::CliRun u =
        run_cli(M23_SAMPLE_EXE, fmt::format("--threads 2 --checkpoint '{}' --text 'a person florps forward' "
                                            "--frames 12 --views 2 --sampler ddim --steps 2 --no-gif -o '{}'",
                                            ckpt, (dir / "unk").string()));
    CHECK(u.code == 0);
    CHECK(u.err.find("warning: prompt 1: 1 word(s) the model never saw, read as <unk>: 'florps'") !=
          std::string::npos);
    // The sample run above: "sways" is not among the procedural captions' words, "a person walks
    // forward" is all known.
    CHECK(err.find("warning: prompt 2: 1 word(s) the model never saw, read as <unk>: 'sways'") !=
          std::string::npos);
    CHECK(err.find("prompt 1:") == std::string::npos);
  }
  // Without previews: the same motions (the GIF draws nothing from the generator), no GIF.
  REQUIRE(sample("b", &err, "--no-gif") == 0);
  CHECK(!fs::exists(dir / "b" / "01_01_someone_sways.gif"));
  CHECK(fs::exists(dir / "b" / "01_01_someone_sways.bvh"));
  CHECK(slurp(dir / "a" / "01_01_someone_sways.npy") == slurp(dir / "b" / "01_01_someone_sways.npy"));
  CHECK(slurp(dir / "a" / "01_00_someone_sways.npy") != slurp(dir / "a" / "01_01_someone_sways.npy"));
  // Each sample is its own: the second prompt alone gives the same samples as beside the first,
  // and the JSON records the seed that regenerates it (pipeline::sample_seed(--seed, text, index)).
  {
    const m23::testing::CliRun alone =
        run_cli(M23_SAMPLE_EXE,
                fmt::format("--threads 2 --checkpoint '{}' --text 'someone sways' --frames 30 --views 3 "
                            "--sampler ddim --steps 4 --num 2 --seed 7 --no-gif -o '{}'",
                            ckpt, (dir / "alone").string()));
    REQUIRE(alone.code == 0);
    for (int k : {0, 1}) {
      CAPTURE(k);
      const std::string n = fmt::format("{:02d}_someone_sways", k);
      CHECK(slurp(dir / "alone" / ("00_" + n + ".npy")) == slurp(dir / "a" / ("01_" + n + ".npy")));
      const auto js = nlohmann::json::parse(slurp(dir / "alone" / ("00_" + n + ".json")));
      CHECK(js.at("sample_seed").get<uint64_t>() == m23::pipeline::sample_seed(7, "someone sways", k));
    }
    CHECK(m23::pipeline::sample_seed(7, "someone sways", 0) !=
          m23::pipeline::sample_seed(7, "someone sways", 1));
    CHECK(m23::pipeline::sample_seed(7, "someone sways", 0) !=
          m23::pipeline::sample_seed(8, "someone sways", 0));
    CHECK(m23::pipeline::sample_seed(7, "someone sways", 0) !=
          m23::pipeline::sample_seed(7, "someone sway", 0));
  }
  // A checkpoint that is not one.
  std::ofstream(dir / "bad.safetensors") << "x";
  const m23::testing::CliRun bad =
      run_cli(M23_SAMPLE_EXE, fmt::format("--checkpoint '{}' --text x -o '{}'",
                                          (dir / "bad.safetensors").string(), (dir / "c").string()));
  CHECK(bad.code == 1);
  CHECK(bad.err.find("bad.safetensors") != std::string::npos);
}

TEST_CASE("m23-train: bad input") {
  TempDir dir;
  std::string err;
  CHECK(train(fmt::format("--data '{}' --steps 2 -o '{}'", (dir / "absent").string(), (dir / "o").string()),
              &err) == 1);
  CHECK(err.find("absent") != std::string::npos);
  write_data(dir / "data");
  CHECK(train(common(dir / "data") + fmt::format(" --stage mv --steps 2 -o '{}'", (dir / "o").string()),
              &err) == 1);
  CHECK(err.find("--init") != std::string::npos);
  CHECK(train("--help") == 0);
  // A caption file that is not UTF-8 is refused when the data is read, naming the file and line,
  // before any step (it used to train the whole run and fail at the first save); no output dir.
  write_data(dir / "bad_utf8");
  const fs::path texts = dir / "bad_utf8" / "texts";
  fs::path first;  // the first by name (directory order differs between file systems)
  for (const auto& e : fs::directory_iterator(texts))
    if (first.empty() || e.path() < first) first = e.path();
  std::ofstream(first, std::ios::app) << "a person \xff walks#a/DET#0.0#0.0\n";
  CHECK(train(common(dir / "bad_utf8") + fmt::format(" --steps 2 -o '{}'", (dir / "u").string()), &err) == 1);
  m23::testing::record_refusal("a caption file that is not UTF-8", M23_TRAIN_EXE,
                               "--data DIR/bad_utf8 --steps 2 -o DIR/u", err, dir.path());
  CHECK(err.find(first.filename().string()) != std::string::npos);
  CHECK(err.find("invalid UTF-8 at byte 9 (ff 20 77 61)") != std::string::npos);
  CHECK(!fs::exists(dir / "u"));
}

namespace {

std::string common2d(const fs::path& data2d) {
  return fmt::format("--data2d '{}' --batch 3 --min-frames 30 --max-frames 48 --seed 3 --save-every 2",
                     data2d.string());
}

void check_same_tensors(const fs::path& a_path, const fs::path& b_path) {
  const auto a = m23::read_safetensors(a_path);
  const auto b = m23::read_safetensors(b_path);
  REQUIRE(a.tensors.size() == b.tensors.size());
  for (size_t i = 0; i < a.tensors.size(); ++i) {
    INFO(a.tensors[i].first);
    CHECK(a.tensors[i].first == b.tensors[i].first);
    CHECK(a.tensors[i].second.bytes == b.tensors[i].second.bytes);
  }
  CHECK(a.metadata.at("step") == b.metadata.at("step"));
}

}  // namespace

TEST_CASE("m23-train: stage 2d on video keypoints and on both; fine-tune from --init; resumed bit for bit") {
  TempDir dir;
  write_data(dir / "data");
  write_data2d(dir / "video");
  std::string err, out;
  // Video only, straight and stopped + resumed (the data directory read again from the checkpoint).
  REQUIRE(train(common2d(dir / "video") + fmt::format(" --steps 4 -o '{}'", (dir / "v1").string()), &err) ==
          0);
  INFO("stderr: ", err);
  REQUIRE(train(common2d(dir / "video") + fmt::format(" --steps 2 -o '{}'", (dir / "v2").string()), &err) ==
          0);
  REQUIRE(train(fmt::format("--resume --steps 4 -o '{}'", (dir / "v2").string()), &err, &out) == 0);
  check_same_tensors(dir / "v1" / "checkpoint.safetensors", dir / "v2" / "checkpoint.safetensors");
  CHECK(out == (dir / "v2" / "checkpoint.safetensors").string() + "\n");
  const m23::pipeline::TrainerConfig vc =
      m23::pipeline::read_trainer_config(dir / "v1" / "checkpoint.safetensors");
  CHECK(vc.data2d == fs::absolute(dir / "video").lexically_normal().string());
  CHECK(vc.data.empty());
  CHECK(vc.clips2d == 5);
  // Both sources in every batch.
  REQUIRE(train(common(dir / "data") + fmt::format(" --data2d '{}' --video-fraction 0.34 --steps 2 -o '{}'",
                                                   (dir / "video").string(), (dir / "mix").string()),
                &err) == 0);
  const m23::pipeline::TrainerConfig mc =
      m23::pipeline::read_trainer_config(dir / "mix" / "checkpoint.safetensors");
  CHECK(mc.clips3d == 6);
  CHECK(mc.clips2d == 5);
  CHECK(mc.video_fraction == doctest::Approx(0.34));
  // The SPEC's recipe in steps: 2d on 3D, then 2d on video from it (lr 1e-5 by default).
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 2 -o '{}'", (dir / "pre").string())) == 0);
  REQUIRE(train(common2d(dir / "video") + fmt::format(" --init '{}' --steps 2 -o '{}'",
                                                      (dir / "pre" / "checkpoint.safetensors").string(),
                                                      (dir / "ft").string()),
                &err) == 0);
  const m23::pipeline::TrainerConfig fc =
      m23::pipeline::read_trainer_config(dir / "ft" / "checkpoint.safetensors");
  CHECK(fc.lr == doctest::Approx(1e-5));
  CHECK(fc.init == fs::absolute(dir / "pre" / "checkpoint.safetensors").lexically_normal().string());
  const auto pre = m23::pipeline::load_trained(dir / "pre" / "checkpoint.safetensors");
  const auto ft = m23::pipeline::load_trained(dir / "ft" / "checkpoint.safetensors");
  CHECK(ft.stats.mean.to_vector() == pre.stats.mean.to_vector());
  CHECK(ft.stats.std.to_vector() == pre.stats.std.to_vector());
}

TEST_CASE("m23-train --stage all: 2d, video, mv; the mv checkpoint samples; --resume skips or continues") {
  TempDir dir;
  write_data(dir / "data");
  write_data2d(dir / "video");
  data::write_licence(dir / "data", "L3: the 3D data's licence");
  data::write_licence(dir / "video", "L2: the video data's licence");
  const fs::path out = dir / "all";
  auto all_args = [&](int steps_mv) {
    return fmt::format(
        "--data '{}' --data2d '{}' --stage all --batch 3 --min-frames 30 --max-frames 48 --seed 3 --views 3 "
        "--steps-2d 3 --steps-video 2 --steps-mv {} -o '{}'",
        (dir / "data").string(), (dir / "video").string(), steps_mv, out.string());
  };
  const std::string args = all_args(2);
  std::string err, stdout_text;
  REQUIRE(train(args, &err, &stdout_text) == 0);
  INFO("stderr: ", err);
  CHECK(stdout_text == (out / "mv" / "checkpoint.safetensors").string() + "\n");
  const char* stages[] = {"2d", "video", "mv"};
  const int64_t steps[] = {3, 2, 2};
  for (int i = 0; i < 3; ++i) {
    INFO(stages[i]);
    const fs::path run = out / stages[i];
    const m23::pipeline::TrainerConfig c = m23::pipeline::read_trainer_config(run / "checkpoint.safetensors");
    CHECK(c.stage == (i == 2 ? m23::pipeline::Stage::MultiView : m23::pipeline::Stage::TwoD));
    CHECK(m23::read_safetensors(run / "checkpoint.safetensors").metadata.at("step") ==
          std::to_string(steps[i]));
    const std::string log = slurp(run / "log.csv");
    CHECK(std::count(log.begin(), log.end(), '\n') == steps[i] + 1);
    CHECK(slurp(run / "loss.png").rfind("\x89PNG", 0) == 0);
  }
  const auto video = m23::pipeline::read_trainer_config(out / "video" / "checkpoint.safetensors");
  CHECK(video.lr == doctest::Approx(1e-5));
  CHECK(video.clips2d == 5);
  CHECK(video.clips3d == 0);
  CHECK(video.init == fs::absolute(out / "2d" / "checkpoint.safetensors").lexically_normal().string());
  const auto mvc = m23::pipeline::read_trainer_config(out / "mv" / "checkpoint.safetensors");
  CHECK(mvc.init == fs::absolute(out / "video" / "checkpoint.safetensors").lexically_normal().string());
  // The default learning rates: the SPEC's 1e-4 for 2d, 1e-3 for the mv stage on its frozen base
  // (measured better, experiments/REPORT.md).
  CHECK(mvc.lr == doctest::Approx(1e-3));
  CHECK(m23::pipeline::read_trainer_config(out / "2d" / "checkpoint.safetensors").lr ==
        doctest::Approx(1e-4));
  // The data's licences travel: each stage records its data's and its --init's.
  using Ls = std::vector<std::string>;
  CHECK(m23::pipeline::read_trainer_config(out / "2d" / "checkpoint.safetensors").licences ==
        Ls{"L3: the 3D data's licence"});
  CHECK(video.licences == Ls{"L2: the video data's licence", "L3: the 3D data's licence"});
  CHECK(mvc.licences == Ls{"L3: the 3D data's licence", "L2: the video data's licence"});
  // The mv checkpoint is a model to sample with.
  const auto tm = m23::pipeline::load_trained(out / "mv" / "checkpoint.safetensors");
  CHECK(tm.config.stage == m23::pipeline::Stage::MultiView);
  CHECK(tm.model->config().multiview);
  CHECK(tm.step == 2);
  const m23::testing::CliRun s =
      run_cli(M23_SAMPLE_EXE,
              fmt::format("--threads 2 --checkpoint '{}' --text 'a person walks forward' --frames "
                          "30 --views 3 --sampler ddim --steps 3 --seed 7 -o '{}'",
                          (out / "mv" / "checkpoint.safetensors").string(), (dir / "samples").string()));
  INFO("m23-sample: ", s.err);
  REQUIRE(s.code == 0);
  const m23::Tensor j = m23::load_npy(dir / "samples" / "00_00_a_person_walks_forward.npy");
  CHECK(j.shape() == m23::Shape{30, 22, 3});
  // m23-sample says under which licences the model's data are, and records them in the JSON.
  CHECK(s.err.find("trained on data under: L2: the video data's licence") != std::string::npos);
  const auto settings = nlohmann::json::parse(slurp(dir / "samples" / "00_00_a_person_walks_forward.json"));
  CHECK(settings.at("data_licences").get<Ls>() == mvc.licences);
  // Re-running without --resume is refused; with it, complete stages are skipped (byte-identical),
  // and a longer mv stage continues from its checkpoint.
  const std::string before2d = slurp(out / "2d" / "checkpoint.safetensors");
  const std::string beforemv = slurp(out / "mv" / "checkpoint.safetensors");
  CHECK(train(args, &err) == 1);
  CHECK(err.find("--resume") != std::string::npos);
  CHECK(slurp(out / "mv" / "checkpoint.safetensors") == beforemv);
  REQUIRE(train(args + " --resume", &err) == 0);
  CHECK(err.find("skipped") != std::string::npos);
  CHECK(slurp(out / "2d" / "checkpoint.safetensors") == before2d);
  CHECK(slurp(out / "mv" / "checkpoint.safetensors") == beforemv);
  CHECK(train(all_args(2) + " --resume --model paper", &err) == 1);  // stage 2d is small
  CHECK(err.find("--model small, not paper") != std::string::npos);
  CHECK(slurp(out / "mv" / "checkpoint.safetensors") == beforemv);
  REQUIRE(train(all_args(3) + " --resume", &err) == 0);
  CHECK(slurp(out / "2d" / "checkpoint.safetensors") == before2d);
  CHECK(m23::read_safetensors(out / "mv" / "checkpoint.safetensors").metadata.at("step") == "3");
  const std::string log = slurp(out / "mv" / "log.csv");
  CHECK(std::count(log.begin(), log.end(), '\n') == 4);
  // A partial stage (stopped at step 1 of 2) continues bit for bit.
  const fs::path out2 = dir / "all2";
  const std::string args2 = fmt::format(
      "--data '{}' --stage all --batch 3 --min-frames 30 --max-frames 48 --seed 3 --views 3 --steps-2d 3 "
      "--steps-mv 2 --save-every 1 -o '{}'",
      (dir / "data").string(), out2.string());
  REQUIRE(train(args2, &err) == 0);
  CHECK(!fs::exists(out2 / "video"));  // no video data: 2d -> mv
  CHECK(m23::pipeline::read_trainer_config(out2 / "mv" / "checkpoint.safetensors").init ==
        fs::absolute(out2 / "2d" / "checkpoint.safetensors").lexically_normal().string());
  const fs::path out3 = dir / "all3";
  fs::create_directories(out3 / "2d");
  REQUIRE(train(fmt::format("--data '{}' --batch 3 --min-frames 30 --max-frames 48 --seed 3 --steps 1 "
                            "--save-every 1 -o '{}'",
                            (dir / "data").string(), (out3 / "2d").string())) == 0);
  REQUIRE(train(fmt::format("--data '{}' --stage all --batch 3 --min-frames 30 --max-frames 48 --seed 3 "
                            "--views 3 --steps-2d 3 --steps-mv 2 --save-every 1 --resume -o '{}'",
                            (dir / "data").string(), out3.string()),
                &err) == 0);
  check_same_tensors(out2 / "2d" / "checkpoint.safetensors", out3 / "2d" / "checkpoint.safetensors");
  check_same_tensors(out2 / "mv" / "checkpoint.safetensors", out3 / "mv" / "checkpoint.safetensors");
}

TEST_CASE(
    "m23-train: a bad config or bad data is one line, exit code non-zero, the run directory untouched") {
  TempDir dir;
  write_data(dir / "data");
  write_data2d(dir / "video");
  const fs::path run = dir / "run", ckpt = run / "checkpoint.safetensors";
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 2 -o '{}'", run.string())) == 0);
  REQUIRE(train(common(dir / "data") + fmt::format(" --stage mv --views 2 --init '{}' --steps 1 -o '{}'",
                                                   ckpt.string(), (dir / "mvrun").string())) == 0);
  const std::string kept = slurp(ckpt), kept_log = slurp(run / "log.csv");
  // Bad data: NaN in a 3D clip and in a 2D clip, an empty split.
  fs::copy(dir / "data", dir / "nan3d", fs::copy_options::recursive);
  {
    const std::string name = data::read_split(dir / "data", "train").at(1);
    m23::Tensor j = m23::load_npy(dir / "nan3d" / "new_joints" / (name + ".npy"));
    j.data()[40] = NAN;
    m23::save_npy(dir / "nan3d" / "new_joints" / (name + ".npy"), j);
  }
  fs::copy(dir / "video", dir / "nan2d", fs::copy_options::recursive);
  {
    const std::string name = data::read_split(dir / "video", "train").at(0);
    m23::Tensor k = m23::load_npy(dir / "nan2d" / "keypoints2d" / (name + ".npy"));
    k.data()[7] = NAN;
    m23::save_npy(dir / "nan2d" / "keypoints2d" / (name + ".npy"), k);
  }
  std::ofstream(dir / "data" / "empty.txt") << "\n";
  std::ofstream(dir / "video" / "empty.txt") << "";
  std::ofstream(dir / "notackpt.safetensors") << "this is not a checkpoint";
  {
    const std::string k = slurp(ckpt);
    std::ofstream(dir / "truncated.safetensors", std::ios::binary) << k.substr(0, k.size() / 2);
  }
  const std::string o = fmt::format(" -o '{}'", run.string());
  const std::string d3 = common(dir / "data"), d2 = common2d(dir / "video");
  struct Case {
    std::string args, what;
  };
  const std::vector<Case> cases = {
      {d3 + " --stage 3d --steps 3", "--stage"},
      {d3 + " --stage mv --steps 3", "--init"},
      {d3 + " --stage 2d --from-scratch --steps 3", "--from-scratch is for --stage mv without --init"},
      {d3 + fmt::format(" --stage mv --init '{}' --steps 3",
                        (dir / "mvrun" / "checkpoint.safetensors").string()),
       "is a mv checkpoint"},
      {d3 + fmt::format(" --stage mv --init '{}' --steps 3", (dir / "notackpt.safetensors").string()),
       "notackpt.safetensors"},
      {d3 + fmt::format(" --stage mv --init '{}' --steps 3", (dir / "absent.safetensors").string()),
       "absent.safetensors: no such file"},
      {d2 + fmt::format(" --init '{}' --steps 3", (dir / "mvrun" / "checkpoint.safetensors").string()),
       "is a mv checkpoint"},
      {fmt::format("--resume '{}' --steps 3", (dir / "truncated.safetensors").string()),
       "truncated.safetensors"},
      {fmt::format("--resume '{}' --stage mv --steps 3", ckpt.string()), "--stage 2d, not mv"},
      {fmt::format("--resume '{}' --model paper --steps 3", ckpt.string()), "--model small, not paper"},
      {fmt::format("--resume '{}' --batch 5 --steps 3", ckpt.string()), "--batch 3, not 5"},
      {fmt::format("--resume --data '{}' --steps 3", (dir / "nan3d").string()), "nan3d"},
      {fmt::format("--data '{}' --steps 3", (dir / "absent").string()), "absent: no such directory"},
      {fmt::format("--data2d '{}' --steps 3", (dir / "absent").string()), "absent: no such directory"},
      {d3 + " --split empty --steps 3", "'empty' split has no clips"},
      {d2 + " --split empty --steps 3", "'empty' split has no clips"},
      {fmt::format("--data '{}' --steps 3", (dir / "video").string()), "give it as --data2d"},
      {fmt::format("--data2d '{}' --steps 3", (dir / "data").string()), "give it as --data"},
      {fmt::format("--data '{}' --batch 0 --steps 3", (dir / "data").string()),
       "--batch: Value 0 not in range"},
      {fmt::format("--data '{}' --min-frames 40 --max-frames 30 --steps 3", (dir / "data").string()),
       "--max-frames 30 is below --min-frames 40"},
      {fmt::format("--data '{}' --steps 3", (dir / "nan3d").string()), "is not finite"},
      {fmt::format("--data2d '{}' --steps 3", (dir / "nan2d").string()), "is not finite"},
      {d3 + fmt::format(" --data2d '{}' --stage mv --init '{}' --steps 3", (dir / "video").string(),
                        ckpt.string()),
       "3D data only"},
      {fmt::format("--data '{}' --data2d '{}' --batch 1 --steps 3", (dir / "data").string(),
                   (dir / "video").string()),
       "at least one"},
      {d2 + " --stage all --steps 3", "--stage all needs 3D data"},
  };
  for (const Case& c : cases) {
    std::string err;
    const int code = train(c.args + o, &err);
    INFO(c.args);
    INFO("stderr: ", err);
    CHECK(code != 0);
    CHECK(err.find(c.what) != std::string::npos);
    CHECK(std::count(err.begin(), err.end(), '\n') == 1);
    CHECK(slurp(ckpt) == kept);
    CHECK(slurp(run / "log.csv") == kept_log);
  }
}

TEST_CASE("m23-train --export: a weights-only file that m23-sample samples exactly as the checkpoint") {
  TempDir dir;
  write_data(dir / "data");
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 2 -o '{}'", (dir / "run").string())) == 0);
  const fs::path ckpt = dir / "run" / "checkpoint.safetensors", model = dir / "model.safetensors";
  std::string err;
  REQUIRE(train(fmt::format("--export '{}' -o '{}' --licence 'L: added' --licence 'L: added'", ckpt.string(),
                            model.string()),
                &err) == 0);
  INFO("stderr: ", err);
  // The data had no licence.txt: only the one given to --export (once) is recorded.
  CHECK(m23::pipeline::read_trainer_config(ckpt).licences.empty());
  CHECK(m23::pipeline::load_trained(model).config.licences == std::vector<std::string>{"L: added"});
  CHECK(train(common(dir / "data") + fmt::format(" --steps 1 --licence x -o '{}'", (dir / "r1").string()),
              &err) == 1);
  CHECK(err.find("--licence is for --export") != std::string::npos);
  CHECK(fs::file_size(model) * 3 < fs::file_size(ckpt));
  auto sample = [&](const fs::path& from, const std::string& out) {
    return run_cli(M23_SAMPLE_EXE,
                   fmt::format("--threads 2 --checkpoint '{}' --text 'a person walks forward' "
                               "--frames 24 --views 2 --sampler ddim --steps 3 --seed 5 --no-gif "
                               "-o '{}'",
                               from.string(), (dir / out).string()))
        .code;
  };
  REQUIRE(sample(ckpt, "a") == 0);
  REQUIRE(sample(model, "b") == 0);
  const std::string name = "00_00_a_person_walks_forward.npy";
  CHECK(slurp(dir / "a" / name) == slurp(dir / "b" / name));
  // An exported file cannot be resumed, or exported again; -o must be a .safetensors file. Each is one
  // line, exit 1, and an existing output stays as it was.
  const std::string before = slurp(model);
  CHECK(train(fmt::format("--data '{}' --resume '{}' --steps 4 -o '{}'", (dir / "data").string(),
                          model.string(), (dir / "run2").string()),
              &err) == 1);
  CHECK(err.find("cannot be resumed") != std::string::npos);
  CHECK(train(fmt::format("--export '{}' -o '{}'", model.string(), (dir / "again.safetensors").string()),
              &err) == 1);
  CHECK(err.find("already an exported model") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "again.safetensors"));
  CHECK(train(fmt::format("--export '{}' -o '{}'", ckpt.string(), (dir / "run").string()), &err) == 1);
  CHECK(err.find("must name a .safetensors file") != std::string::npos);
  CHECK(train(fmt::format("--export '{}' -o '{}'", (dir / "missing.safetensors").string(), model.string()),
              &err) == 1);
  CHECK(slurp(model) == before);
}

TEST_CASE("m23-train --stage mdm3d: trains and resumes bit for bit; m23-sample draws its 20 fps motions") {
  TempDir dir;
  write_data(dir / "data");
  const std::string args = common(dir / "data") + " --stage mdm3d";
  REQUIRE(train(args + fmt::format(" --steps 4 -o '{}'", (dir / "straight").string())) == 0);
  const fs::path ckpt = dir / "straight" / "checkpoint.safetensors";
  CHECK(m23::pipeline::read_trainer_config(ckpt).stage == m23::pipeline::Stage::Mdm3d);
  CHECK(fs::exists(dir / "straight" / "log.csv"));
  REQUIRE(train(args + fmt::format(" --steps 2 -o '{}'", (dir / "half").string())) == 0);
  REQUIRE(train(fmt::format("--resume --steps 4 -o '{}'", (dir / "half").string())) == 0);
  check_same_tensors(ckpt, dir / "half" / "checkpoint.safetensors");

  auto sample = [&](const std::string& out, const std::string& extra, std::string* err) {
    const m23::testing::CliRun r =
        run_cli(M23_SAMPLE_EXE, fmt::format("--threads 2 --checkpoint '{}' --text 'a person walks forward' "
                                            "--sampler ddim --steps 4 --seed 7 {} -o '{}'",
                                            ckpt.string(), extra, (dir / out).string()));
    *err = r.err;
    return r.code;
  };
  std::string err;
  REQUIRE(sample("a", "--frames 30", &err) == 0);
  INFO("stderr: ", err);
  const fs::path base = dir / "a" / "00_00_a_person_walks_forward";
  const m23::Tensor j = m23::load_npy(base.string() + ".npy");
  CHECK(j.shape() == m23::Shape{30, 22, 3});
  for (float v : j.to_vector()) CHECK(std::isfinite(v));
  const std::string bvh = slurp(base.string() + ".bvh");
  CHECK(bvh.rfind("HIERARCHY", 0) == 0);
  CHECK(bvh.find("Frame Time: 0.05\n") != std::string::npos);
  // The preview is the 3D panel alone (no views), a frame per frame of the motion.
  int gerr = 0;
  GifFileType* g = DGifOpenFileName((base.string() + ".gif").c_str(), &gerr);
  REQUIRE(g != nullptr);
  REQUIRE(DGifSlurp(g) == GIF_OK);
  CHECK(g->SWidth == 320);
  CHECK(g->SHeight == 320);
  CHECK(g->ImageCount == 30);
  DGifCloseFile(g, &gerr);
  const auto js = nlohmann::json::parse(slurp(base.string() + ".json"));
  CHECK(js.at("stage") == "mdm3d");
  CHECK(js.at("fps") == 20);
  CHECK(js.at("guidance") == 2.5);  // MDM's default for the baseline
  CHECK(!js.contains("views"));
  // Deterministic for the seed; --seconds counts at 20 fps; --guidance is kept.
  REQUIRE(sample("b", "--seconds 1.5 --no-gif", &err) == 0);
  CHECK(slurp(base.string() + ".npy") == slurp(dir / "b" / "00_00_a_person_walks_forward.npy"));
  REQUIRE(sample("c", "--frames 30 --guidance 1 --no-gif", &err) == 0);
  CHECK(nlohmann::json::parse(slurp(dir / "c" / "00_00_a_person_walks_forward.json")).at("guidance") == 1.0);
  CHECK(slurp(base.string() + ".npy") != slurp(dir / "c" / "00_00_a_person_walks_forward.npy"));
  // No views for a features model.
  CHECK(sample("d", "--views 3", &err) == 1);
  CHECK(err.find("mdm3d") != std::string::npos);
  CHECK(!fs::exists(dir / "d"));
}

TEST_CASE("m23-train --stage mdm3d: bad commands are one line, exit 1, nothing written") {
  TempDir dir;
  write_data(dir / "data");
  write_data2d(dir / "video");
  REQUIRE(train(common(dir / "data") + fmt::format(" --steps 1 -o '{}'", (dir / "2d").string())) == 0);
  const std::string out = fmt::format(" --stage mdm3d --steps 2 -o '{}'", (dir / "o").string());
  struct Case {
    std::string args, needle;
  };
  const std::vector<Case> cases = {
      {common(dir / "data") + out +
           fmt::format(" --init '{}'", (dir / "2d" / "checkpoint.safetensors").string()),
       "--init"},
      {common(dir / "data") + out + fmt::format(" --data2d '{}'", (dir / "video").string()), "--data2d"},
      {common2d(dir / "video") + out, "--data2d"},
  };
  for (const Case& c : cases) {
    INFO(c.args);
    std::string err;
    CHECK(train(c.args, &err) == 1);
    CHECK(err.find(c.needle) != std::string::npos);
    CHECK(std::count(err.begin(), err.end(), '\n') == 1);
    CHECK(!fs::exists(dir / "o"));
  }
  // A resumed mdm3d run keeps its stage.
  REQUIRE(train(common(dir / "data") + out) == 0);
  std::string err;
  CHECK(train(fmt::format("--resume --stage 2d --steps 3 -o '{}'", (dir / "o").string()), &err) == 1);
  CHECK(err.find("--stage") != std::string::npos);
}
