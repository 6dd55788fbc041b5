// m23-sample's outputs as a user gets them (issue 13): the README quickstart's command on the shipped
// model (scripts/quickstart.sh: 3 prompts, 4 s, m23-sample's defaults: DDPM 100, guidance 1, the
// default recovery, skeleton fit and floor rule) writes motions whose first frame has its feet on
// the floor, that do not hover (at most 2% of frames with the lowest joint > 5 cm up), whose bones
// keep one length in the .npy, and whose .bvh is the same motion as the .npy. Each sample's physics
// figures (eval/physics.h) are printed.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "eval/physics.h"
#include "geometry/bvh.h"
#include "geometry/bvh_smpl.h"
#include "tensor/io_npy.h"
#include "tests/cli.h"
#include "tests/test_io_util.h"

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
