#include "apps/eval/motion_checks.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "eval/metrics.h"
#include "eval/pose_tests.h"
#include "tensor/error.h"
#include "tensor/io_common.h"
#include "tensor/io_npy.h"

namespace m23::apps {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<fs::path> motion_files(const std::vector<std::string>& inputs) {
  std::vector<fs::path> files;
  for (const std::string& in : inputs) {
    M23_CHECK(fs::exists(in), "m23-eval: --motions {}: no such file or directory", in);
    if (fs::is_directory(in)) {
      std::vector<fs::path> here;
      for (const auto& e : fs::directory_iterator(in))
        if (e.is_regular_file() && e.path().extension() == ".npy" &&
            !e.path().stem().string().ends_with(".views"))  // m23-sample's 2D views, not joints
          here.push_back(e.path());
      std::sort(here.begin(), here.end());
      M23_CHECK(!here.empty(), "m23-eval: --motions {}: a directory without .npy files", in);
      files.insert(files.end(), here.begin(), here.end());
    } else {
      files.emplace_back(in);
    }
  }
  return files;
}

double fps_of(const fs::path& npy, double given) {
  if (given > 0) return given;
  fs::path js = npy;
  js.replace_extension(".json");
  M23_CHECK(fs::is_regular_file(js), "m23-eval: {}: no frame rate (no {} beside it; give --fps)",
            npy.string(), js.filename().string());
  std::ifstream f(js);
  json j;
  try {
    j = json::parse(f);
  } catch (const std::exception& e) {
    throw Error(fmt::format("m23-eval: {}: not JSON ({})", js.string(), e.what()));
  }
  M23_CHECK(j.is_object() && j.contains("fps") && j["fps"].is_number() && j["fps"].get<double>() > 0,
            "m23-eval: {}: no positive \"fps\"", js.string());
  return j["fps"].get<double>();
}

struct MeanCI {
  double mean = 0, half = 0;
};
MeanCI mean_ci(const std::vector<double>& v) {
  MeanCI r;
  if (v.empty()) return r;
  for (double x : v) r.mean += x;
  r.mean /= static_cast<double>(v.size());
  if (v.size() < 2) return r;
  double ss = 0;
  for (double x : v) ss += (x - r.mean) * (x - r.mean);
  r.half =
      1.96 * std::sqrt(ss / static_cast<double>(v.size() - 1)) / std::sqrt(static_cast<double>(v.size()));
  return r;
}

}  // namespace

int run_motion_checks(const MotionCheckArgs& a) {
  M23_CHECK(a.gait != !a.pose_test.empty(), "m23-eval: give one of --pose-test and --gait");
  M23_CHECK(!a.motions.empty(), "m23-eval: --pose-test/--gait need --motions (.npy files or directories)");
  M23_CHECK(a.fps == 0 || (std::isfinite(a.fps) && a.fps > 0), "m23-eval: --fps {} must be > 0", a.fps);
  const std::optional<eval::PoseTest> test =
      a.gait ? std::nullopt : std::optional<eval::PoseTest>(eval::pose_test(a.pose_test));
  const std::vector<fs::path> files = motion_files(a.motions);
  json samples = json::array();
  int64_t passed = 0;
  std::vector<double> speed, step, cadence;
  for (const fs::path& f : files) {
    const double fps = fps_of(f, a.fps);
    const Tensor joints = load_npy(f);
    try {
      if (test) {
        const eval::PoseCheck c = eval::check_pose(*test, joints, fps);
        passed += c.pass;
        fmt::print("{}: {} ({})\n", f.string(), c.pass ? "pass" : "fail", c.figures);
        samples.push_back({{"file", f.string()}, {"pass", c.pass}, {"figures", c.figures}});
      } else {
        const eval::Gait g = eval::measure_gait(joints, fps);
        speed.push_back(g.speed);
        if (g.steps >= 2) step.push_back(g.step_length);  // a clip that does not step has no step length
        cadence.push_back(g.cadence);
        fmt::print("{}: speed {:.2f} m/s, {} steps, step length {:.2f} m, cadence {:.0f}/min\n", f.string(),
                   g.speed, g.steps, g.step_length, g.cadence);
        samples.push_back({{"file", f.string()},
                           {"speed", g.speed},
                           {"steps", g.steps},
                           {"step_length", g.step_length},
                           {"cadence", g.cadence}});
      }
    } catch (const Error& e) {
      throw Error(fmt::format("m23-eval: {}: {}", f.string(), e.what()));
    }
  }
  const int64_t n = static_cast<int64_t>(files.size());
  json summary = {{"motions", n}, {"samples", samples}};
  if (test) {
    const eval::Proportion p = eval::wilson_interval(passed, n);
    fmt::print("{}: {} of {} pass ({:.0f}%, 95% interval {:.0f}-{:.0f}%)\n", a.pose_test, passed, n,
               100 * p.share, 100 * p.low, 100 * p.high);
    summary["test"] = a.pose_test;
    summary["pass"] = passed;
    summary["share"] = p.share;
    summary["low"] = p.low;
    summary["high"] = p.high;
  } else {
    const MeanCI s = mean_ci(speed), l = mean_ci(step), c = mean_ci(cadence);
    fmt::print(
        "gait of {} motions: speed {:.2f} ± {:.2f} m/s, cadence {:.0f} ± {:.0f}/min, step length {:.2f} ± "
        "{:.2f} m "
        "(of the {} that step at least twice)\n",
        n, s.mean, s.half, c.mean, c.half, l.mean, l.half, step.size());
    summary["speed"] = {s.mean, s.half};
    summary["step_length"] = {l.mean, l.half};
    summary["stepping"] = step.size();
    summary["cadence"] = {c.mean, c.half};
  }
  if (!a.out.empty()) write_text_atomic(a.out, summary.dump(1) + "\n", "m23-eval");
  return 0;
}

}  // namespace m23::apps
