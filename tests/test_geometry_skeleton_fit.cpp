// Skeleton fit (geometry/skeleton_fit.h): constant-bone input comes back unchanged; noisy joints with
// per-frame bone scaling (a procedural walk, and a Bandai-Namco walk when ../shared/data has it) come
// out with constant bones (1e-5 m), close to the input, feet on the same floor, with less jerk when
// smoothed; the BVH written from the fit reads back to the fitted joints (max < 1 cm, in fact
// ~1e-5 m) where the raw joints do not; degenerate bones give no NaN; bad input gives errors.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "data/procedural.h"
#include "geometry/bvh_smpl.h"
#include "geometry/retarget.h"
#include "geometry/skeleton.h"
#include "geometry/skeleton_fit.h"
#include "tests/skip.h"
#include "tests/test_geometry_formats_util.h"

using namespace m23;
using namespace m23::geometry;

namespace {

Positions procedural_walk() {
  data::Params p;
  p.family = data::Family::Walk;
  p.seconds = 4;
  return data::generate_motion(p, 30);
}

// Triangulation-like damage: every bone of every frame scaled by 1 + rel·N(0, 1) (children move
// with it), then every joint moved by noise·N(0, 1) per axis.
Positions damage(const Positions& in, double rel, double noise, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> N(0, 1);
  const Skeleton& sk = smpl22();
  Positions out = in;
  for (int64_t f = 0; f < in.frames; ++f) {
    for (const auto& chain : sk.chains)
      for (size_t k = 1; k < chain.size(); ++k) {
        const int j = chain[k], p = chain[k - 1];
        out(f, j) = out(f, p) + (1 + rel * N(rng)) * (in(f, j) - in(f, p));
      }
    for (int64_t j = 0; j < in.joints; ++j) out(f, j) += noise * Vec3(N(rng), N(rng), N(rng));
  }
  return out;
}

double max_diff(const Positions& a, const Positions& b) {
  REQUIRE(a.frames == b.frames);
  REQUIRE(a.joints == b.joints);
  double m = 0;
  for (size_t i = 0; i < a.data.size(); ++i) m = std::max(m, (a.data[i] - b.data[i]).norm());
  return m;
}

// Mean |third difference| over frames and joints (m / frame³).
double jerk(const Positions& p) {
  double s = 0;
  int64_t n = 0;
  for (int64_t f = 3; f < p.frames; ++f)
    for (int64_t j = 0; j < p.joints; ++j, ++n)
      s += (p(f, j) - 3 * p(f - 1, j) + 3 * p(f - 2, j) - p(f - 3, j)).norm();
  return s / static_cast<double>(n);
}

// The ground level: the median over frames of the frame's lowest joint.
double ground(const Positions& p) {
  std::vector<double> low;
  for (int64_t f = 0; f < p.frames; ++f) {
    double m = INFINITY;
    for (int64_t j = 0; j < p.joints; ++j) m = std::min(m, p(f, j).y());
    low.push_back(m);
  }
  std::sort(low.begin(), low.end());
  return low.size() % 2 ? low[low.size() / 2] : 0.5 * (low[low.size() / 2 - 1] + low[low.size() / 2]);
}

double mean_diff(const Positions& a, const Positions& b) {
  double s = 0;
  for (size_t i = 0; i < a.data.size(); ++i) s += (a.data[i] - b.data[i]).norm();
  return s / static_cast<double>(a.data.size());
}

// FK of the BVH written to disk and read back, against `joints`: max point distance.
double bvh_round_trip_error(const Positions& joints, const std::vector<double>& lengths) {
  TempDir dir;
  write_bvh(dir / "m.bvh", smpl22_to_bvh(to_tensor(joints), {.fps = 30, .bone_lengths = lengths}));
  const Positions back = positions_from_tensor(bvh_to_smpl22(read_bvh(dir / "m.bvh")));
  return max_diff(back, joints);
}

void check_fit_of_damaged(const Positions& clean, const std::string& what) {
  const Positions noisy = damage(clean, 0.05, 0.01, 3);
  const SkeletonFit fit = fit_skeleton(noisy);
  MESSAGE(what << ": input bone range " << fit.input_length_range << ", displacement mean "
               << fit.mean_displacement << " max " << fit.max_displacement << " m, feet mean "
               << fit.mean_foot_displacement << " max " << fit.max_foot_displacement);
  CHECK(fit.input_length_range > 0.1);
  CHECK(max_bone_length_range(noisy) > 0.01);
  // Constant bones, with the reported lengths.
  CHECK(max_bone_length_range(fit.joints) < 1e-5);
  const std::vector<double> l = smpl22().bone_lengths(fit.joints.frame(fit.joints.frames / 2));
  for (int j = 1; j < 22; ++j)
    CHECK(l[static_cast<size_t>(j)] ==
          doctest::Approx(fit.bone_lengths[static_cast<size_t>(j)]).epsilon(1e-9));
  // Float32 form too (the .npy): bones constant to float rounding.
  CHECK(max_bone_length_range(positions_from_tensor(to_tensor(fit.joints))) < 1e-5);
  // Close to the input, nearer the clean motion than the damaged input is; the floor kept.
  CHECK(fit.mean_displacement < 0.03);
  CHECK(fit.max_displacement < 0.15);
  CHECK(fit.mean_foot_displacement < 0.04);
  CHECK(mean_diff(fit.joints, clean) < mean_diff(noisy, clean));
  CHECK(std::abs(ground(fit.joints) - ground(noisy)) < 1e-9);
  // Feet contacts survive: the ground level of the fit is the clean motion's to 1 cm.
  CHECK(std::abs(ground(fit.joints) - ground(clean)) < 0.01);
  // The BVH is the fitted motion; the raw joints' BVH is not (the bug this module fixes).
  const double err = bvh_round_trip_error(fit.joints, fit.bone_lengths);
  const double raw_err = bvh_round_trip_error(noisy, {});
  MESSAGE(what << ": BVH round trip max error fitted " << err << " m, raw " << raw_err << " m");
  CHECK(err < 1e-3);
  CHECK(raw_err > 0.01);
}

}  // namespace

TEST_CASE("skeleton fit: constant-bone input comes back unchanged (no smoothing)") {
  const Positions walk = procedural_walk();
  REQUIRE(max_bone_length_range(walk) < 1e-6);
  for (const auto anchor : {SkeletonFitOptions::Anchor::Pelvis, SkeletonFitOptions::Anchor::Mean}) {
    INFO(anchor_name(anchor));
    const SkeletonFit fit = fit_skeleton(walk, {.smooth_sigma = 0, .symmetric = false, .anchor = anchor});
    CHECK(max_diff(fit.joints, walk) < 1e-4);
    CHECK(fit.max_displacement < 1e-4);
    CHECK(fit.input_length_range < 1e-6);
    CHECK(fit.degenerate == 0);
  }
  // Through the float32 tensor form as m23-sample uses it.
  const SkeletonFit fit = fit_skeleton(to_tensor(walk), {.smooth_sigma = 0, .symmetric = false});
  CHECK(max_diff(fit.joints, walk) < 1e-4);
}

TEST_CASE("skeleton fit: noisy procedural walk -> constant bones, close, BVH equals the fit") {
  check_fit_of_damaged(procedural_walk(), "procedural walk");
}

TEST_CASE("skeleton fit: noisy Bandai-Namco walk (shared data)") {
  const auto dir = shared_data("bandai");
  if (dir.empty()) return;
  const std::filesystem::path file = dir / "d1" / "dataset-1_walk_active_001.bvh";
  if (!std::filesystem::exists(file)) {
    m23::testing::skip(file.string() + " is absent");
    return;
  }
  const Bvh b = read_bvh(file);
  const Tensor j =
      retarget_to_smpl22(bvh_world_positions(b), b.joint_names(), joint_map("bandai"), file.string());
  check_fit_of_damaged(positions_from_tensor(j), "Bandai walk");
}

TEST_CASE("skeleton fit: temporal smoothing lowers jerk, more with a larger sigma") {
  const Positions clean = procedural_walk();
  const Positions noisy = damage(clean, 0.03, 0.01, 5);
  const double j_in = jerk(noisy), j_clean = jerk(clean);
  const double j0 = jerk(fit_skeleton(noisy, {.smooth_sigma = 0}).joints);
  const double j1 = jerk(fit_skeleton(noisy, {.smooth_sigma = 1}).joints);
  const double j2 = jerk(fit_skeleton(noisy, {.smooth_sigma = 2}).joints);
  MESSAGE("jerk (m/frame^3): clean " << j_clean << ", noisy " << j_in << ", fit sigma 0 " << j0 << ", 1 "
                                     << j1 << ", 2 " << j2);
  CHECK(j1 < 0.5 * j_in);
  CHECK(j2 < j1);
  CHECK(j0 < 1.2 * j_in);  // fixing lengths alone does not add jerk
  // Smoothing keeps the motion: the sigma 2 fit is nearer the clean walk than the noisy input is.
  CHECK(fit_skeleton(noisy, {.smooth_sigma = 2}).mean_displacement < 0.05);
}

TEST_CASE("skeleton fit: degenerate bones fall back without NaN") {
  Positions walk = procedural_walk();
  // The head collapses onto the neck in every frame, the left wrist onto the elbow in frames 10-19,
  // and frame 0 is all at one point.
  for (int64_t f = 0; f < walk.frames; ++f) walk(f, 15) = walk(f, 12);
  for (int64_t f = 10; f < 20; ++f) walk(f, 20) = walk(f, 18);
  for (int64_t j = 1; j < 22; ++j) walk(0, j) = walk(0, 0);
  const SkeletonFit fit = fit_skeleton(walk);
  for (const Vec3& v : fit.joints.data) REQUIRE(v.allFinite());
  CHECK(fit.degenerate == walk.frames + 10 + 20);
  CHECK(max_bone_length_range(fit.joints) < 1e-5);
  // The head gets the reference head length × the body scale, > 0.
  CHECK(fit.bone_lengths[15] > 0.05);
  CHECK(fit.bone_lengths[15] < 0.3);
  // The wrist keeps its direction of frame 9 in frames 10-19 (no smoothing).
  const SkeletonFit raw = fit_skeleton(walk, {.smooth_sigma = 0});
  const Vec3 d9 = (raw.joints(9, 20) - raw.joints(9, 18)).normalized();
  CHECK((raw.joints(15, 20) - raw.joints(15, 18)).normalized().dot(d9) == doctest::Approx(1));
  // One frame, all joints at one point: rest pose with reference lengths.
  Positions one(1, 22, Vec3(0, 1, 0));
  const SkeletonFit f1 = fit_skeleton(one);
  for (const Vec3& v : f1.joints.data) REQUIRE(v.allFinite());
  CHECK(f1.bone_lengths[4] == doctest::Approx(humanml3d_reference_bone_lengths()[4]).epsilon(0.05));
}

TEST_CASE("skeleton fit: errors name fit_skeleton") {
  CHECK_ERROR(fit_skeleton(Tensor::zeros({5, 21, 3})), "fit_skeleton", "(F >= 1, 22, 3)");
  CHECK_ERROR(fit_skeleton(Tensor::zeros({0, 22, 3})), "fit_skeleton", "(F >= 1, 22, 3)");
  CHECK_ERROR(fit_skeleton(Tensor::zeros({5, 22})), "fit_skeleton", "(F >= 1, 22, 3)");
  CHECK_ERROR(fit_skeleton(Tensor()), "fit_skeleton", "(F >= 1, 22, 3)");
  Positions p = procedural_walk();
  p(3, 7).x() = NAN;
  CHECK_ERROR(fit_skeleton(p), "fit_skeleton", "joint 7 of frame 3 is not finite");
  CHECK_ERROR(fit_skeleton(procedural_walk(), {.smooth_sigma = -1}), "fit_skeleton", "smooth_sigma");
  CHECK_ERROR(smpl22_to_bvh(Tensor::zeros({2, 22, 3}), {.bone_lengths = {1, 2}}), "smpl22_to_bvh",
              "bone_lengths has 2 values");
}
