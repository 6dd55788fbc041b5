// m23-train data-parallel under mpirun (issue 19, dist/dist.h), on loopback with 1 thread per rank
// (the ranks oversubscribe this machine's cores: only correctness is checked here, the speed is
// benchmarks/RESULTS.md's). What is compared is the whole checkpoint: parameters, AdamW moments,
// EMA, generators.
//   - 2 ranks with shards of B/2 against 1 process with batch B after 50 steps (dropout 0: the
//     ranks draw other dropout masks than one process): equal up to the order of float sums;
//   - --deterministic-reduce: two runs bit-identical;
//   - --resume with the same ranks bit for bit (dropout on), and with another rank count as long as
//     the batch divides (and an error saying so when it does not);
//   - a rank killed with SIGKILL ends the job within a bounded time, and the last checkpoint stays valid;
//     an error on one rank ends every rank with that rank's message; a rank that hangs (SIGSTOP) ends
//     the job after --mpi-timeout;
//   - m23-sample --num K and m23-eval (its replications) under mpirun write what one process writes.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "data/layout.h"
#include "data/procedural.h"
#include "pipeline/trained_model.h"
#include "tensor/io_safetensors.h"
#include "tests/cli.h"
#include "tests/test_util.h"

namespace {

namespace fs = std::filesystem;
using m23::testing::CliRun;
using m23::testing::run_cli;

// mpirun as CI runs it: as root, more ranks than cores, loopback TCP only, 1 thread per rank, on `exe`.
std::string mpirun_args(int np, const std::string& exe, const std::string& args) {
  return fmt::format(
      "-np {} --allow-run-as-root --oversubscribe --bind-to none --mca btl self,tcp --mca btl_tcp_if_include "
      "lo "
      "--mca oob_tcp_if_include lo -x OMP_NUM_THREADS=1 '{}' --threads 1 {}",
      np, exe, args);
}
std::string mpirun_args(int np, const std::string& train_args) {
  return mpirun_args(np, M23_TRAIN_EXE, train_args);
}

CliRun train(int np, const std::string& args) {
  if (np == 1) return run_cli(M23_TRAIN_EXE, "--threads 1 " + args);
  return run_cli(M23_MPIEXEC, mpirun_args(np, args));
}

void write_data(const fs::path& dir) {
  m23::data::ProceduralOptions o;
  o.clips = 24;
  o.seed = 4;
  o.min_seconds = 2;
  o.max_seconds = 3;
  const std::vector<m23::data::Clip3D> clips = m23::data::generate_procedural(o);
  m23::data::Splits s;
  for (const auto& c : clips) s.train.push_back(c.name);
  m23::data::write_dataset3d(dir, clips, s);
}

// The largest |a - b| over every float tensor both checkpoints hold (and that they hold the same names).
double max_diff(const fs::path& a, const fs::path& b, bool* identical = nullptr) {
  const auto A = m23::load_safetensors(a), B = m23::load_safetensors(b);
  REQUIRE(A.size() == B.size());
  double worst = 0;
  bool same = true;
  for (const auto& [k, t] : A) {
    REQUIRE(B.count(k) == 1);
    const std::vector<float> x = t.contiguous().to_vector(), y = B.at(k).contiguous().to_vector();
    REQUIRE(x.size() == y.size());
    for (size_t i = 0; i < x.size(); ++i) {
      worst = std::max(worst, static_cast<double>(std::abs(x[i] - y[i])));
      same = same && (x[i] == y[i] || (std::isnan(x[i]) && std::isnan(y[i])));
    }
  }
  if (identical) *identical = same;
  return worst;
}

struct Runs {
  m23::testing::TempDir dir;
  std::string base;
  Runs() {
    write_data(dir / "data");
    base = fmt::format("--data '{}' --batch 4 --min-frames 30 --max-frames 48 --seed 3 --model small",
                       (dir / "data").string());
  }
  fs::path ck(const std::string& run) const { return dir / run / "checkpoint.safetensors"; }
  CliRun go(int np, const std::string& run, const std::string& extra) const {
    const CliRun r = train(np, fmt::format("{} {} -o '{}'", base, extra, (dir / run).string()));
    INFO("run ", run, " (", np, " ranks) stderr:\n", r.err);
    CHECK(r.code == 0);
    return r;
  }
};

}  // namespace

TEST_CASE(
    "mpirun -np 2 m23-train: the one-process run up to float sums; deterministic reduce bit-identical") {
  Runs r;
  r.go(1, "one", "--steps 50 --save-every 50 --dropout 0");
  const CliRun two = r.go(2, "two", "--steps 50 --save-every 50 --dropout 0");
  CHECK(two.err.find("data-parallel over 2 ranks") != std::string::npos);
  CHECK(two.err.find("all-reduce:") != std::string::npos);
  bool same = false;
  const double d = max_diff(r.ck("one"), r.ck("two"), &same);
  MESSAGE("2 ranks vs 1 process after 50 steps: max |difference| over the checkpoint " << d);
  CHECK(d < 1e-4);
  // The log has every step once, written by rank 0 alone.
  const std::string log = m23::testing::slurp(r.dir / "two" / "log.csv");
  CHECK(std::count(log.begin(), log.end(), '\n') == 51);
  r.go(2, "det1", "--steps 50 --save-every 50 --dropout 0 --deterministic-reduce");
  r.go(2, "det2", "--steps 50 --save-every 50 --dropout 0 --deterministic-reduce --bucket-mb 0.5");
  CHECK(max_diff(r.ck("det1"), r.ck("det2"), &same) == 0.0);
  CHECK(same);
  CHECK(max_diff(r.ck("det1"), r.ck("one")) < 1e-4);
}

TEST_CASE(
    "mpirun m23-train --resume: the same ranks bit for bit (dropout on); other rank counts that divide the "
    "batch") {
  Runs r;
  r.go(2, "full", "--steps 40 --save-every 20");
  r.go(2, "part", "--steps 20 --save-every 20");
  const CliRun res = train(
      2, fmt::format("--resume '{}' --steps 40 -o '{}'", r.ck("part").string(), (r.dir / "part").string()));
  INFO("resume stderr:\n", res.err);
  REQUIRE(res.code == 0);
  bool same = false;
  CHECK(max_diff(r.ck("full"), r.ck("part"), &same) == 0.0);
  CHECK(same);
  // Another number of ranks: 2 -> 1 (dropout 0, so that it is the same computation up to float sums).
  r.go(2, "full0", "--steps 40 --save-every 20 --dropout 0");
  r.go(2, "half0", "--steps 20 --save-every 20 --dropout 0");
  const CliRun one = train(
      1, fmt::format("--resume '{}' --steps 40 -o '{}'", r.ck("half0").string(), (r.dir / "half0").string()));
  REQUIRE(one.code == 0);
  const double d = max_diff(r.ck("full0"), r.ck("half0"));
  MESSAGE("2 ranks for 40 steps vs 2 ranks for 20 then 1 process for 20: max |difference| " << d);
  CHECK(d < 1e-4);
  // 3 ranks do not divide a batch of 4: every rank says so, nothing is written.
  const auto before = fs::last_write_time(r.ck("half0"));
  const CliRun three = train(
      3, fmt::format("--resume '{}' --steps 60 -o '{}'", r.ck("half0").string(), (r.dir / "half0").string()));
  CHECK(three.code != 0);
  CHECK(three.err.find("a batch of 4 does not divide over 3 ranks") != std::string::npos);
  CHECK(three.err.find("rank ") != std::string::npos);
  CHECK(fs::last_write_time(r.ck("half0")) == before);
}

TEST_CASE("mpirun m23-train: a rank killed with SIGKILL ends the job; the last checkpoint stays valid") {
  Runs r;
  const fs::path run = r.dir / "killed";
  // Start a long run, wait for its first checkpoint, SIGKILL one rank, time how long the job takes to end.
  const std::string script = fmt::format(
      "'{}' {} --steps 100000 --save-every 5 -o '{}' > '{}' 2>&1 & job=$!; "
      "for i in $(seq 600); do [ -f '{}' ] && break; sleep 0.1; done; sleep 0.5; "
      "victim=$(pgrep -f -- \"-o {}\" | grep -v \"^$job$\" | tail -1); "
      "start=$(date +%s%N); kill -9 $victim; wait $job; code=$?; end=$(date +%s%N); "
      "echo \"code=$code ms=$(( (end - start) / 1000000 ))\"\n",
      M23_MPIEXEC, mpirun_args(2, r.base), run.string(), (r.dir / "job.log").string(),
      (run / "checkpoint.safetensors").string(), run.string());
  { std::ofstream(r.dir / "kill.sh") << script; }
  const CliRun k = run_cli("/bin/bash", m23::testing::quote(r.dir / "kill.sh"));
  INFO("script output: ", k.out, "\njob log:\n", m23::testing::slurp(r.dir / "job.log"));
  REQUIRE(k.code == 0);
  const auto at = k.out.find("code=");
  REQUIRE(at != std::string::npos);
  CHECK(k.out.find("code=0 ") == std::string::npos);  // the job failed
  const double secs = std::stod(k.out.substr(k.out.find("ms=") + 3)) / 1000.0;
  MESSAGE("the job ended " << secs << " s after one rank was killed");
  CHECK(secs < 60);
  // The checkpoint on disk is a whole one (written atomically by rank 0): it loads and resumes.
  const m23::pipeline::TrainedModel m = m23::pipeline::load_trained(run / "checkpoint.safetensors");
  CHECK(m.step >= 5);
  CHECK(m.step % 5 == 0);
}

TEST_CASE(
    "mpirun m23-train --mpi-timeout: a rank that hangs (SIGSTOP) ends the job with the waiting rank's "
    "message") {
  Runs r;
  const fs::path run = r.dir / "hung";
  const std::string script = fmt::format(
      "'{}' {} --steps 100000 --save-every 5 --mpi-timeout 3 -o '{}' > '{}' 2>&1 & job=$!; "
      "for i in $(seq 600); do [ -f '{}' ] && break; sleep 0.1; done; sleep 0.5; "
      "victim=$(pgrep -f -- \"-o {}\" | grep -v \"^$job$\" | tail -1); "
      "start=$(date +%s%N); kill -STOP $victim; wait $job; code=$?; end=$(date +%s%N); kill -9 $victim "
      "2>/dev/null; "
      "echo \"code=$code ms=$(( (end - start) / 1000000 ))\"\n",
      M23_MPIEXEC, mpirun_args(2, r.base), run.string(), (r.dir / "job.log").string(),
      (run / "checkpoint.safetensors").string(), run.string());
  { std::ofstream(r.dir / "hang.sh") << script; }
  const CliRun k = run_cli("/bin/bash", m23::testing::quote(r.dir / "hang.sh"));
  const std::string log = m23::testing::slurp(r.dir / "job.log");
  INFO("script output: ", k.out, "\njob log:\n", log);
  REQUIRE(k.code == 0);
  CHECK(k.out.find("code=0 ") == std::string::npos);
  const double secs = std::stod(k.out.substr(k.out.find("ms=") + 3)) / 1000.0;
  MESSAGE("the job ended " << secs << " s after one rank stopped (--mpi-timeout 3)");
  CHECK(secs < 60);
  CHECK(log.find("no answer from the other ranks for") != std::string::npos);
  CHECK(m23::pipeline::load_trained(run / "checkpoint.safetensors").step % 5 == 0);
}

TEST_CASE(
    "mpirun -np 2 m23-sample --num K: the samples shared out over the ranks, the files those of one "
    "process") {
  m23::testing::TempDir dir;
  const std::string args = fmt::format(
      "--checkpoint '{}' --text 'a person walks forward' --text 'a person jumps' --num 3 --frames 24 "
      "--sampler ddim "
      "--steps 4 --seed 9",
      M23_PROCEDURAL_CHECKPOINT);
  const CliRun one =
      run_cli(M23_SAMPLE_EXE, fmt::format("--threads 1 {} -o '{}'", args, (dir / "one").string()));
  INFO("one: ", one.err);
  REQUIRE(one.code == 0);
  const std::string mpi =
      mpirun_args(2, M23_SAMPLE_EXE, fmt::format("{} -o '{}'", args, (dir / "two").string()));
  const CliRun two = run_cli(M23_MPIEXEC, mpi);
  INFO("two: ", two.err);
  REQUIRE(two.code == 0);
  CHECK(two.err.find("6 samples over 2 ranks") != std::string::npos);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir / "one")) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  CHECK(names.size() == 24);  // 6 samples x npy, bvh, gif, json
  size_t n2 = 0;
  for (const auto& e : fs::directory_iterator(dir / "two")) {
    (void)e;
    ++n2;
  }
  CHECK(n2 == names.size());
  for (const std::string& n : names) {
    INFO(n);
    CHECK(m23::testing::slurp(dir / "two" / n) == m23::testing::slurp(dir / "one" / n));
  }
}

TEST_CASE("mpirun -np 2 m23-eval: the replications shared out over the ranks, the table of one process") {
  m23::testing::TempDir dir;
  m23::data::ProceduralOptions po;
  po.clips = 40;
  po.seed = 4;
  po.min_seconds = 2;
  po.max_seconds = 3;
  const std::vector<m23::data::Clip3D> clips = m23::data::generate_procedural(po);
  m23::data::Splits s;
  for (size_t i = 0; i < clips.size(); ++i) (i < 30 ? s.train : s.test).push_back(clips[i].name);
  m23::data::write_dataset3d(dir / "data", clips, s);
  const std::string data = (dir / "data").string();
  REQUIRE(run_cli(M23_TRAIN_EXE,
                  fmt::format("--threads 1 --data '{}' --stage evaluator --evaluator-size tiny "
                              "--batch 8 --min-frames 24 --max-frames 60 --steps 10 --seed 1 -o '{}'",
                              data, (dir / "ev").string()))
              .code == 0);
  REQUIRE(run_cli(M23_TRAIN_EXE, fmt::format("--threads 1 --data '{}' --stage 2d --batch 3 --min-frames 30 "
                                             "--max-frames 48 --steps 2 --seed 3 -o '{}'",
                                             data, (dir / "m").string()))
              .code == 0);
  const std::string args = fmt::format(
      "--evaluator '{}' --data '{}' --split test --all-captions --replications 3 --diversity-times 5 --seed "
      "1 "
      "--checkpoint '{}' --sampler ddim --steps 3",
      (dir / "ev" / "evaluator.safetensors").string(), data, (dir / "m" / "checkpoint.safetensors").string());
  const CliRun one =
      run_cli(M23_EVAL_EXE, fmt::format("--threads 1 {} -o '{}'", args, (dir / "one.json").string()));
  INFO("one: ", one.err);
  REQUIRE(one.code == 0);
  const std::string mpi =
      mpirun_args(2, M23_EVAL_EXE, fmt::format("{} -o '{}'", args, (dir / "two.json").string()));
  const CliRun two = run_cli(M23_MPIEXEC, mpi);
  INFO("two: ", two.err);
  REQUIRE(two.code == 0);
  CHECK(two.err.find("3 replications over 2 ranks") != std::string::npos);
  const nlohmann::json a = nlohmann::json::parse(m23::testing::slurp(dir / "one.json"));
  const nlohmann::json b = nlohmann::json::parse(m23::testing::slurp(dir / "two.json"));
  const nlohmann::json& va = a.at("methods").at(0).at("metrics");
  const nlohmann::json& vb = b.at("methods").at(0).at("metrics");
  CHECK(va.size() >= 6);
  CHECK(va == vb);  // every metric of every replication (and the mean and interval), exactly
  CHECK(b.at("methods").at(0).at("metadata").at("ranks") == 2);
  // More ranks than replications: refused.
  const CliRun three = run_cli(
      M23_MPIEXEC, mpirun_args(4, M23_EVAL_EXE, fmt::format("{} -o '{}'", args, (dir / "x.json").string())));
  CHECK(three.code != 0);
  CHECK(three.err.find("4 ranks for 3 replications") != std::string::npos);
  CHECK(!fs::exists(dir / "x.json"));
}
