// m23-train --stage evaluator and m23-eval as people run them (M23_TRAIN_EXE, M23_EVAL_EXE) on a
// small procedural dataset: the evaluator trains and validates; m23-eval collects methods into one
// results table (JSON + Markdown), replaces a method of the same name, merges files; bad commands are
// one line, exit code 1, and leave an existing results file as it was.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "data/layout.h"
#include "data/procedural.h"
#include "pipeline/evaluation.h"
#include "pipeline/evaluator.h"
#include "pipeline/generate.h"
#include "pipeline/trained_model.h"
#include "tests/cli.h"
#include "tests/test_io_util.h"

using m23::testing::slurp;
using m23::testing::TempDir;

namespace {

// `EXE --threads 2 ARGS`: its exit code; its stderr and stdout in *err and *out if given.
int run(const char* exe, const std::string& args, std::string* err = nullptr, std::string* out = nullptr) {
  const m23::testing::CliRun r = m23::testing::run_cli(exe, "--threads 2 " + args);
  if (err) *err = r.err;
  if (out) *out = r.out;
  return r.code;
}

// 40 procedural clips of 2-3 s: 30 train, 10 test (one caption each is drawn per replication).
void write_data(const fs::path& dir) {
  data::ProceduralOptions o;
  o.clips = 40;
  o.seed = 4;
  o.min_seconds = 2;
  o.max_seconds = 3;
  const std::vector<data::Clip3D> clips = data::generate_procedural(o);
  data::Splits s;
  for (size_t i = 0; i < clips.size(); ++i) (i < 30 ? s.train : s.test).push_back(clips[i].name);
  data::write_dataset3d(dir, clips, s);
}

}  // namespace

TEST_CASE(
    "m23-eval: the evaluator stage, real and model rows in one table, errors leave files as they were") {
  TempDir dir;
  const fs::path data = dir / "data";
  write_data(data);
  std::string err, out;
  // --help of both tools.
  CHECK(run(M23_EVAL_EXE, "--help", &err, &out) == 0);
  CHECK(out.find("--evaluator") != std::string::npos);
  CHECK(out.find("--replications") != std::string::npos);

  // The evaluator: tiny, 40 steps, batch 8.
  const fs::path ev = dir / "ev";
  REQUIRE(run(M23_TRAIN_EXE,
              fmt::format("--data '{}' --stage evaluator --evaluator-size tiny --batch 8 --min-frames 24 "
                          "--max-frames 60 --lr 3e-3 --steps 40 --save-every 20 --seed 1 -o '{}'",
                          data.string(), ev.string()),
              &err) == 0);
  REQUIRE(fs::is_regular_file(ev / "evaluator.safetensors"));
  CHECK(fs::is_regular_file(ev / "loss.png"));
  const std::string log = slurp(ev / "log.csv");
  CHECK(log.rfind("step,loss,loss_pos,loss_neg,batch_top1", 0) == 0);
  CHECK(std::count(log.begin(), log.end(), '\n') == 41);
  // It does not resume: a second run into the same directory is refused, the file unchanged.
  const std::string ckpt = slurp(ev / "evaluator.safetensors");
  CHECK(run(M23_TRAIN_EXE,
            fmt::format("--data '{}' --stage evaluator --evaluator-size tiny --steps 2 -o '{}'",
                        data.string(), ev.string()),
            &err) == 1);
  CHECK(err.find("does not resume") != std::string::npos);
  CHECK(slurp(ev / "evaluator.safetensors") == ckpt);
  CHECK(run(M23_TRAIN_EXE,
            fmt::format("--data '{}' --stage evaluator --init x --steps 2 -o '{}'", data.string(),
                        (dir / "ev2").string()),
            &err) == 1);
  CHECK(err.find("--init does not apply to --stage evaluator") != std::string::npos);

  // A tiny 2d model to evaluate (MAS: 2 views with the consistency block).
  const fs::path run2d = dir / "run2d";
  REQUIRE(run(M23_TRAIN_EXE,
              fmt::format("--data '{}' --stage 2d --batch 3 --min-frames 30 --max-frames 48 --steps 2 "
                          "--save-every 2 --seed 3 -o '{}'",
                          data.string(), run2d.string()),
              &err) == 0);

  const fs::path table = dir / "table.json", md = dir / "table.md";
  const std::string base = fmt::format(
      "--evaluator '{}' --data '{}' --split test --replications 2 --diversity-times 5 --seed 1 -o '{}' "
      "--markdown '{}'",
      (ev / "evaluator.safetensors").string(), data.string(), table.string(), md.string());
  // 10 test items: batches of 32 are too many, so --all-captions (several captions per clip) is needed.
  CHECK(run(M23_EVAL_EXE, base + " --real", &err) == 1);
  CHECK(err.find("fewer than one R-Precision batch") != std::string::npos);
  CHECK(!fs::exists(table));
  REQUIRE(run(M23_EVAL_EXE, base + " --real --all-captions", &err, &out) == 0);
  REQUIRE(run(M23_EVAL_EXE,
              base + fmt::format(
                         " --all-captions --checkpoint '{}' --views 2 --sampler ddim --steps 3 --name MAS",
                         (run2d / "checkpoint.safetensors").string()),
              &err, &out) == 0);
  auto j = nlohmann::json::parse(slurp(table));
  REQUIRE(j["methods"].size() == 2);
  CHECK(j["methods"][0]["name"] == "Real");
  CHECK(j["methods"][1]["name"] == "MAS");
  CHECK(j["methods"][1]["metadata"]["consistency_block"] == true);
  CHECK(j["methods"][1]["metadata"]["sampler"] == "ddim 3 trailing eta 0");
  CHECK(j["methods"][1]["metadata"]["uncond_camera"] == "zero");
  CHECK(j["methods"][1]["metadata"].contains("height_norm"));
  CHECK(j["methods"][1]["metadata"].contains("floor"));
  for (const char* k :
       {"top1", "top2", "top3", "fid", "mm_dist", "diversity", "skating", "penetration", "floating",
        "floating_share", "jerk", "bone_cv", "bone_cv_max", "first_feet_height", "backward", "mirrored"})
    for (int row : {0, 1}) CHECK_MESSAGE(j["methods"][row]["metrics"][k]["values"].size() == 2, k);
  // Both rows are the library's evaluation of the same items with the same protocol, seed, model and
  // sampler (what the flags say), metric for metric and replication for replication.
  {
    auto evaluator = pipeline::Evaluator::load(ev / "evaluator.safetensors");
    const auto items =
        pipeline::evaluation_items(data::read_clips3d(data, "test"), evaluator->net().config().unit_length);
    pipeline::ProtocolOptions p;
    p.replications = 2;
    p.diversity_times = 5;
    p.seed = 1;
    p.all_captions = true;
    const pipeline::TrainedModel model = pipeline::load_trained(run2d / "checkpoint.safetensors");
    pipeline::GenerateOptions g;
    g.sampler = {diffusion::SamplerKind::Ddim, 3, 0.0};
    g.views = 2;
    const pipeline::MotionSource source = pipeline::model_source(model, g);
    const eval::MethodResult rows[2] = {pipeline::evaluate(*evaluator, items, nullptr, p, "Real"),
                                        pipeline::evaluate(*evaluator, items, &source, p, "MAS")};
    for (int row : {0, 1}) {
      CHECK(rows[row].values.size() >= 16);
      for (const auto& [key, values] : rows[row].values) {
        CAPTURE(row);
        CAPTURE(key);
        const auto& cli = j["methods"][row]["metrics"][key]["values"];
        REQUIRE(cli.size() == values.size());
        for (size_t r = 0; r < values.size(); ++r)
          CHECK(cli[r].get<double>() == doctest::Approx(values[r]).epsilon(1e-12));
      }
    }
    CHECK(rows[0].values.at("fid")[0] > 0);  // another draw of the crops: not the reference itself
  }
  const std::string mdtext = slurp(md);
  CHECK(mdtext.find("| Real |") != std::string::npos);
  CHECK(mdtext.find("| MAS |") != std::string::npos);
  CHECK(mdtext.find("| Method | Foot skating ↓ |") != std::string::npos);  // the physics table
  CHECK(out == mdtext);                                                    // the table on stdout too
  // The same name again replaces the row (deterministic: the same values).
  const std::string before = slurp(table);
  REQUIRE(run(M23_EVAL_EXE, base + " --real --all-captions", &err) == 0);
  auto j2 = nlohmann::json::parse(slurp(table));
  CHECK(j2["methods"].size() == 2);
  CHECK(j2["methods"][1]["name"] == "Real");
  CHECK(j2["methods"][1]["metrics"]["fid"]["values"] == j["methods"][0]["metrics"]["fid"]["values"]);
  // Every metric of the replaced row is what it was, and the other row is untouched.
  CHECK(j2["methods"][1]["metrics"] == j["methods"][0]["metrics"]);
  CHECK(j2["methods"][0] == j["methods"][1]);
  CHECK(slurp(table) != before);  // the row moved to the end: the file was rewritten

  // Bad commands: one line, exit 1, the table untouched.
  const std::string kept = slurp(table);
  struct Bad {
    std::string args, says;
  };
  const std::vector<Bad> bad = {
      {base + " --all-captions", "exactly one of --checkpoint and --real"},
      {base + " --all-captions --real --checkpoint x.safetensors", "exactly one of --checkpoint and --real"},
      {base + " --all-captions --checkpoint nothere.safetensors", "nothere.safetensors: no such file"},
      {fmt::format("--evaluator '{}' --data '{}' --real -o '{}'", (dir / "none.safetensors").string(),
                   data.string(), table.string()),
       "no such file"},
      {fmt::format("--evaluator '{}' --data '{}' --split nosplit --real --all-captions -o '{}'",
                   (ev / "evaluator.safetensors").string(), data.string(), table.string()),
       "nosplit"},
      {fmt::format("--evaluator '{}' --data '{}' --real --all-captions -o '{}'",
                   (run2d / "checkpoint.safetensors").string(), data.string(), table.string()),
       "not an m23 evaluator checkpoint"},
      {base + " --real --all-captions --mm-texts 2 --mm-gens 2 --mm-times 3",
       "--mm-gens 2 must be >= --mm-times 3"},
  };
  for (const auto& b : bad) {
    CAPTURE(b.args);
    CHECK(run(M23_EVAL_EXE, b.args, &err) == 1);
    CHECK(err.find(b.says) != std::string::npos);
    CHECK(std::count(err.begin(), err.end(), '\n') == 1);
    CHECK(slurp(table) == kept);
  }
  // A malformed results file given with -o: an error before any work, the file as it was.
  {
    std::ofstream f(dir / "bad.json");
    f << "{\"format\": 3";
  }
  CHECK(run(M23_EVAL_EXE,
            fmt::format("--evaluator '{}' --data '{}' --split test --real --all-captions -o '{}'",
                        (ev / "evaluator.safetensors").string(), data.string(), (dir / "bad.json").string()),
            &err) == 1);
  CHECK(slurp(dir / "bad.json") == "{\"format\": 3");
  // --merge joins files.
  REQUIRE(
      run(M23_EVAL_EXE,
          fmt::format("--merge '{}' '{}' -o '{}'", table.string(), table.string(), (dir / "m.json").string()),
          &err) == 0);
  auto jm = nlohmann::json::parse(slurp(dir / "m.json"));
  CHECK(jm["methods"][0]["metrics"]["fid"]["values"].size() == 4);
}

namespace {

// The lines of one option in a CLI11 --help text (the line naming it and its continuation lines).
std::string option_help(const std::string& help, const std::string& flag) {
  std::istringstream in(help);
  std::string line, block;
  bool on = false;
  while (std::getline(in, line)) {
    if (line.rfind("  -", 0) == 0) {
      const size_t end = 2 + flag.size();
      on = line.compare(2, flag.size(), flag) == 0 &&
           (line.size() == end || line[end] == ' ' || line[end] == ',');
    } else if (line.empty() || line[0] != ' ') {
      on = false;
    }
    if (on) block += line + "\n";
  }
  return block;
}

}  // namespace

TEST_CASE("m23-sample and m23-eval: one declaration of the sampling flags, the same help and errors") {
  TempDir dir;
  std::string sample_help, eval_help, err;
  REQUIRE(run(M23_SAMPLE_EXE, "--help", &err, &sample_help) == 0);
  REQUIRE(run(M23_EVAL_EXE, "--help", &err, &eval_help) == 0);
  // The default model's licence is said where a user looks first.
  CHECK(sample_help.find("CC BY-NC 4.0") != std::string::npos);
  CHECK(sample_help.find("non-commercial use only") != std::string::npos);
  for (const char* flag :
       {"--sampler", "--steps", "--eta", "--spacing", "--guidance", "--uncond-camera", "--views",
        "--consistency-block", "--height-norm", "--floor", "--chirality", "--raw-weights"}) {
    INFO(flag);
    const std::string s = option_help(sample_help, flag);
    CHECK(!s.empty());
    CHECK(s == option_help(eval_help, flag));
  }
  // --no-ema is --raw-weights' other spelling, listed with it; --steps says which steps it counts.
  CHECK(option_help(eval_help, "--raw-weights").find("--no-ema") != std::string::npos);
  CHECK(option_help(eval_help, "--steps").find("sampling steps") != std::string::npos);

  // The same error from both: a value out of range, an unknown sampler, --steps with ddpm (either
  // spelling of the raw-weights flag accepted).
  const fs::path o = dir / "o";
  for (const std::string args : {"--steps 5000", "--sampler dpm", "--sampler ddpm --steps 25 --no-ema",
                                 "--sampler ddpm --steps 25 --raw-weights"}) {
    INFO(args);
    std::string se, ee;
    const int sr = run(M23_SAMPLE_EXE, args + fmt::format(" -o '{}'", o.string()), &se);
    const int er = run(M23_EVAL_EXE, args, &ee);
    CHECK(sr != 0);
    CHECK(sr == er);
    const auto body = [](const std::string& e, const std::string& tool) {
      return e.rfind(tool + ": error: ", 0) == 0 ? e.substr(tool.size() + 9) : e;
    };
    CHECK(!se.empty());
    CHECK(body(se, "m23-sample") == body(ee, "m23-eval"));
  }
  CHECK(!fs::exists(o));
}

TEST_CASE("m23-eval --pose-test / --gait: one line per motion, the share with its interval, JSON; errors") {
  TempDir dir;
  const fs::path data = dir / "data";
  write_data(data);
  // Procedural clips (20 fps): walks, jumps, waves; none is a squat.
  std::vector<std::string> names = data::read_split(data, "test");
  REQUIRE(names.size() >= 3);
  std::string motions;
  for (size_t i = 0; i < 3; ++i)
    motions += fmt::format(" '{}'", (data / "new_joints" / (names[i] + ".npy")).string());
  std::string err, out;
  REQUIRE(run(M23_EVAL_EXE,
              "--pose-test squat --fps 20 --motions" + motions + " -o '" + (dir / "sq.json").string() + "'",
              &err, &out) == 0);
  CHECK(out.find("squat: 0 of 3 pass (0%, 95% interval 0-56%)") != std::string::npos);
  CHECK(std::count(out.begin(), out.end(), '\n') == 4);
  const auto j = nlohmann::json::parse(slurp(dir / "sq.json"));
  CHECK(j["motions"] == 3);
  CHECK(j["pass"] == 0);
  CHECK(j["high"].get<double>() == doctest::Approx(0.5615).epsilon(1e-3));
  REQUIRE(run(M23_EVAL_EXE, "--gait --fps 20 --motions" + motions, &err, &out) == 0);
  CHECK(out.find("gait of 3 motions: speed") != std::string::npos);
  // A directory of motions with m23-sample's NAME.json beside each gives the frame rate; without it
  // the frame rate is an error naming the file.
  const fs::path one = dir / "one";
  fs::create_directories(one);
  fs::copy_file(data / "new_joints" / (names[0] + ".npy"), one / "a.npy");
  CHECK(run(M23_EVAL_EXE, "--gait --motions '" + one.string() + "'", &err) == 1);
  CHECK(err.find("a.npy: no frame rate") != std::string::npos);
  std::ofstream(one / "a.json") << "{\"fps\": 20}";
  CHECK(run(M23_EVAL_EXE, "--gait --motions '" + one.string() + "'", &err, &out) == 0);
  CHECK(out.find("gait of 1 motions") != std::string::npos);
  CHECK(run(M23_EVAL_EXE, "--pose-test cartwheel --motions '" + one.string() + "'", &err) == 1);
  CHECK(err.find("unknown test 'cartwheel'") != std::string::npos);
  CHECK(run(M23_EVAL_EXE, "--pose-test squat", &err) == 1);
  CHECK(err.find("--motions") != std::string::npos);
  CHECK(run(M23_EVAL_EXE, "--pose-test squat --gait --motions '" + one.string() + "'", &err) == 1);
  CHECK(run(M23_EVAL_EXE, "--gait --motions '" + (dir / "nothing").string() + "'", &err) == 1);
  CHECK(err.find("no such file or directory") != std::string::npos);
}

TEST_CASE("m23-eval --evaluator t2m:DIR: the published evaluator's files measure real motion") {
  TempDir dir;
  const fs::path data = dir / "data";
  write_data(data);
  const fs::path t2m = fs::path(M23_FIXTURES_DIR) / "t2m" / "published";
  const fs::path table = dir / "t2m.json";
  std::string err, out;
  const int code = run(M23_EVAL_EXE,
                       fmt::format("--evaluator 't2m:{}' --data '{}' --split test --replications 2 "
                                   "--diversity-times 5 --seed 1 --real --all-captions -o '{}'",
                                   t2m.string(), data.string(), table.string()),
                       &err, &out);
  INFO("stderr: ", err);
  REQUIRE(code == 0);
  const auto j = nlohmann::json::parse(slurp(table));
  CHECK(j.dump().find("t2m:") != std::string::npos);  // the evaluator is named in the table
  CHECK(j.dump().find("fid") != std::string::npos);
  // A directory without the files: one line naming what is missing.
  fs::create_directories(dir / "empty");
  CHECK(run(M23_EVAL_EXE,
            fmt::format("--evaluator 't2m:{}' --data '{}' --split test --real -o '{}'",
                        (dir / "empty").string(), data.string(), (dir / "x.json").string()),
            &err) == 1);
  CHECK(err.find("no finest.tar") != std::string::npos);
  CHECK(!fs::exists(dir / "x.json"));
}
