// m23-sample's outputs as a user gets them (issue 13): the README quickstart's command on the shipped
// model (scripts/quickstart.sh: 3 prompts, 4 s, m23-sample's defaults: DDPM 100, guidance 1, the
// default recovery, skeleton fit and floor rule) writes motions whose first frame has its feet on
// the floor, that do not hover (at most 2% of frames with the lowest joint > 5 cm up), whose bones
// keep one length in the .npy, and whose .bvh is the same motion as the .npy. Each sample's physics
// figures (eval/physics.h) are printed.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include "eval/physics.h"
#include "geometry/bvh.h"
#include "geometry/bvh_smpl.h"
#include "tensor/io_npy.h"
#include "tests/cli.h"
#include "tests/test_io_util.h"
#include "tests/test_util.h"

using namespace m23;
namespace fs = std::filesystem;

TEST_CASE("m23-sample, the quickstart's command: feet on the floor at frame 0, one skeleton, BVH = npy") {
  m23::testing::TempDir dir;
  const m23::testing::CliRun r = m23::testing::run_cli(
      M23_SAMPLE_EXE,
      fmt::format("--text 'a person walks forward' --text 'a person waves with the right hand' "
                  "--text 'a person raises both hands' --seconds 4 --seed 1 --no-gif --threads 2 "
                  "-o '{}'",
                  (dir / "out").string()));
  INFO("stderr: ", r.err);
  REQUIRE(r.code == 0);
  int samples = 0;
  for (const auto& e : fs::directory_iterator(dir / "out")) {
    if (e.path().extension() != ".npy") continue;
    ++samples;
    const std::string name = e.path().stem().string();
    INFO(name);
    const Tensor j = load_npy(e.path());
    REQUIRE(j.shape() == Shape({120, 22, 3}));
    const eval::ClipPhysics p = eval::clip_physics(j, 30.0);
    MESSAGE(name << ": first-frame feet " << p.first_feet_height << " m, floating share " << p.floating_share
                 << ", backward " << p.backward << ", skating " << p.skating << ", penetration "
                 << p.penetration << " m, jerk " << p.jerk << " m/s^3, bone cv max " << p.bone_cv_max);
    CHECK(std::abs(p.first_feet_height) <= 0.05);
    CHECK(p.floating_share <= 0.02);
    CHECK(p.bone_cv_max < 1e-5);
    CHECK(p.penetration < 0.02);
    // The BVH's joints (our reader, forward kinematics) are the .npy's.
    const Tensor b = geometry::bvh_to_smpl22(geometry::read_bvh(dir / "out" / (name + ".bvh")));
    REQUIRE(b.size(0) == j.size(0));
    double worst = 0;
    for (int64_t f = 0; f < j.size(0); ++f)
      for (int64_t k = 0; k < 22; ++k) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) {
          const double d = double(b.at({f, k, a})) - double(j.at({f, k, a}));
          d2 += d * d;
        }
        worst = std::max(worst, std::sqrt(d2));
      }
    CHECK(worst < 0.01);
  }
  CHECK(samples == 3);
}

TEST_CASE("m23-sample --views 1: one view alone (its 2D keypoints, no 3D); --save-views") {
  m23::testing::TempDir dir;
  const std::string common =
      "--text 'a person walks forward' --frames 40 --sampler ddim --steps 10 --seed 2 --threads 2";
  const fs::path one = dir / "one";
  const m23::testing::CliRun r =
      m23::testing::run_cli(M23_SAMPLE_EXE, fmt::format("{} --views 1 -o '{}'", common, one.string()));
  INFO("stderr: ", r.err);
  REQUIRE(r.code == 0);
  const std::string name = "00_00_a_person_walks_forward";
  // Only the view, its preview and its settings: one view has no 3D motion, so no joints or BVH.
  CHECK(fs::exists(one / (name + ".views.npy")));
  CHECK(fs::exists(one / (name + ".gif")));
  CHECK(fs::exists(one / (name + ".json")));
  CHECK_FALSE(fs::exists(one / (name + ".npy")));
  CHECK_FALSE(fs::exists(one / (name + ".bvh")));
  const Tensor v = load_npy(one / (name + ".views.npy"));
  REQUIRE(v.shape() == Shape({1, 40, 22, 2}));
  double extent = 0;
  for (int64_t i = 0; i < v.numel(); ++i) {
    REQUIRE(std::isfinite(v.data()[i]));
    extent = std::max(extent, std::abs(double(v.data()[i])));
  }
  CHECK(extent > 0.05);  // a figure, not zeros (box units: a standing person spans about 1)
  CHECK(extent < 5);
  // The same seed draws the same view.
  const fs::path again = dir / "again";
  REQUIRE(m23::testing::run_cli(M23_SAMPLE_EXE,
                                fmt::format("{} --views 1 --no-gif -o '{}'", common, again.string()))
              .code == 0);
  CHECK(m23::testing::max_abs_diff(load_npy(again / (name + ".views.npy")), v) == 0);
  // Nothing to triangulate: the consistency block is refused, and nothing is written.
  const fs::path cb = dir / "cb";
  const m23::testing::CliRun e = m23::testing::run_cli(
      M23_SAMPLE_EXE, fmt::format("{} --views 1 --consistency-block -o '{}'", common, cb.string()));
  CHECK(e.code != 0);
  CHECK(e.err.find("--views 1") != std::string::npos);
  CHECK_FALSE(fs::exists(cb));
  // Nor is a step between views for one view.
  const m23::testing::CliRun st = m23::testing::run_cli(
      M23_SAMPLE_EXE, fmt::format("{} --views 1 --view-step 20 -o '{}'", common, cb.string()));
  CHECK(st.code != 0);
  CHECK(st.err.find("--view-step") != std::string::npos);
  CHECK_FALSE(fs::exists(cb));
  // --save-views with 4 views: the views beside the 3D motion, which saving them does not change.
  const fs::path four = dir / "four", plain = dir / "plain";
  REQUIRE(m23::testing::run_cli(M23_SAMPLE_EXE,
                                fmt::format("{} --save-views --no-gif -o '{}'", common, four.string()))
              .code == 0);
  REQUIRE(m23::testing::run_cli(M23_SAMPLE_EXE, fmt::format("{} --no-gif -o '{}'", common, plain.string()))
              .code == 0);
  CHECK(load_npy(four / (name + ".views.npy")).shape() == Shape({4, 40, 22, 2}));
  CHECK_FALSE(fs::exists(plain / (name + ".views.npy")));
  CHECK(m23::testing::max_abs_diff(load_npy(four / (name + ".npy")), load_npy(plain / (name + ".npy"))) == 0);
  // --view-step 90 is the published ring of 4 views given explicitly: the same motion to rounding;
  // a narrower fan draws another one, and the JSON records the step.
  const fs::path ring = dir / "ring", fan = dir / "fan";
  REQUIRE(m23::testing::run_cli(M23_SAMPLE_EXE,
                                fmt::format("{} --view-step 90 --no-gif -o '{}'", common, ring.string()))
              .code == 0);
  REQUIRE(m23::testing::run_cli(M23_SAMPLE_EXE,
                                fmt::format("{} --view-step 20 --no-gif -o '{}'", common, fan.string()))
              .code == 0);
  const Tensor pj = load_npy(plain / (name + ".npy"));
  CHECK(m23::testing::max_abs_diff(load_npy(ring / (name + ".npy")), pj) < 1e-3);
  CHECK(m23::testing::max_abs_diff(load_npy(fan / (name + ".npy")), pj) > 1e-3);
  CHECK(m23::testing::slurp(fan / (name + ".json")).find("\"view_step_deg\": 20.0") != std::string::npos);
}
