// HumanML3D's 263-dim features (geometry/humanml3d.h): synthetic motions whose features are known
// by hand (standing, walking straight, turning), features then recovery returning the positions,
// shape and value errors, and the reference sample ../shared/data/humanml3d_sample (clip 012314):
// recover(new_joint_vecs) == new_joints, features(new_joints) == new_joint_vecs[:169] on rows 0-89.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "geometry/humanml3d.h"
#include "geometry/kinematics.h"
#include "geometry/skeleton.h"
#include "tensor/error.h"
#include "tensor/io_npy.h"
#include "tests/skip.h"

using namespace m23;
using namespace m23::geometry;

namespace {

constexpr double kPi = 3.14159265358979323846;

const std::filesystem::path kSample = std::filesystem::path(M23_SHARED_DIR) / "data" / "humanml3d_sample";

Quat rot_x(double a) { return Quat(std::cos(a / 2), std::sin(a / 2), 0, 0); }

// A walking skeleton with the reference bone lengths: the root advances `speed` m per frame along
// its facing direction, which turns by `yaw_rate` rad per frame (counter-clockwise seen from +y);
// thighs, knees and upper arms swing about x. Frame 0 faces +z at xz = 0; the floor is at y = 0.
Positions walking(int64_t frames, double speed, double yaw_rate, double swing = 0.4) {
  Rotations q(frames, 22, quat_identity());
  std::vector<Vec3> root(static_cast<size_t>(frames));
  Vec3 xz = Vec3::Zero();
  for (int64_t t = 0; t < frames; ++t) {
    const double yaw = yaw_rate * static_cast<double>(t), phase = 0.25 * static_cast<double>(t);
    q(t, 0) = quat_about_y(yaw);
    q(t, 4) = rot_x(-swing * std::sin(phase));  // left thigh
    q(t, 5) = rot_x(swing * std::sin(phase));   // right thigh
    q(t, 7) = rot_x(0.3 * (1 + std::sin(phase)));
    q(t, 8) = rot_x(0.3 * (1 - std::sin(phase)));
    q(t, 18) = rot_x(0.3 * std::sin(phase));
    q(t, 19) = rot_x(-0.3 * std::sin(phase));
    root[static_cast<size_t>(t)] = xz + Vec3(0, 0.9 + 0.02 * std::cos(2 * phase), 0);
    xz += speed * Vec3(std::sin(yaw), 0, std::cos(yaw));
  }
  Positions p = forward_kinematics(q, root, humanml3d_reference_offsets());
  put_on_floor(p);
  return p;
}

double max_abs_diff(const Tensor& a, const Tensor& b, int64_t* at = nullptr) {
  REQUIRE(a.shape() == b.shape());
  const auto x = a.to_vector(), y = b.to_vector();
  double worst = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const double d = std::abs(static_cast<double>(x[i]) - y[i]);
    if (!(d <= worst)) {
      worst = d;
      if (at) *at = static_cast<int64_t>(i);
    }
  }
  return worst;
}

}  // namespace

TEST_CASE("humanml3d: layout constants") {
  CHECK(hml::kRic == 4);
  CHECK(hml::kRot == 67);
  CHECK(hml::kVel == 193);
  CHECK(hml::kFeet == 259);
  CHECK(hml::kDim == 263);
}

TEST_CASE("humanml3d: a skeleton standing still") {
  const int64_t F = 6;
  Rotations q(F, 22, quat_identity());
  std::vector<Vec3> root(F, Vec3(0, 1.0, 0));
  Positions p = forward_kinematics(q, root, humanml3d_reference_offsets());
  const Tensor feat = joints_to_features(p);
  REQUIRE(feat.shape() == Shape{F - 1, 263});
  put_on_floor(p);
  for (int64_t t = 0; t < F - 1; ++t) {
    for (int k = 0; k < 3; ++k) CHECK(feat.at({t, k}) == 0.0f);
    CHECK(feat.at({t, 3}) == doctest::Approx(p(0, 0)[1]).epsilon(1e-6));  // root height above the floor
    for (int j = 1; j < 22; ++j)
      for (int k = 0; k < 3; ++k)
        CHECK(feat.at({t, hml::kRic + (j - 1) * 3 + k}) ==
              doctest::Approx(p(0, j)[k] - (k == 1 ? 0.0 : p(0, 0)[k])));
    const float ident[6] = {1, 0, 0, 0, 1, 0};
    for (int j = 1; j < 22; ++j)
      for (int k = 0; k < 6; ++k)
        CHECK(feat.at({t, hml::kRot + (j - 1) * 6 + k}) == doctest::Approx(ident[k]));
    for (int k = 0; k < 66; ++k) CHECK(feat.at({t, hml::kVel + k}) == 0.0f);
    for (int k = 0; k < 4; ++k) CHECK(feat.at({t, hml::kFeet + k}) == 1.0f);
  }
}

TEST_CASE("humanml3d: walking straight ahead — velocities, rotations and contacts by hand") {
  const int64_t F = 40;
  const double v = 0.05;
  const Positions p = walking(F, v, 0.0);
  const Tensor feat = joints_to_features(p);
  REQUIRE(feat.shape() == Shape{F - 1, 263});
  for (int64_t t = 0; t < F - 1; ++t) {
    CHECK(std::abs(feat.at({t, 0})) < 1e-7);  // no turning
    CHECK(std::abs(feat.at({t, 1})) < 1e-7);
    CHECK(feat.at({t, 2}) == doctest::Approx(v).epsilon(1e-6));  // forward = +z
    CHECK(feat.at({t, 3}) == doctest::Approx(p(t, 0)[1]).epsilon(1e-6));
    // The left thigh (joint 4) turned by a about x: 6D = (1, 0, 0, 0, cos a, sin a).
    const double a = -0.4 * std::sin(0.25 * static_cast<double>(t));
    const double six[6] = {1, 0, 0, 0, std::cos(a), std::sin(a)};
    for (int k = 0; k < 6; ++k)
      CHECK(feat.at({t, hml::kRot + 3 * 6 + k}) == doctest::Approx(six[k]).epsilon(1e-6));
    // Velocities: joint displacement (facing +z: unrotated).
    for (int j = 0; j < 22; ++j)
      for (int k = 0; k < 3; ++k)
        CHECK(feat.at({t, hml::kVel + j * 3 + k}) ==
              doctest::Approx(p(t + 1, j)[k] - p(t, j)[k]).epsilon(1e-5).scale(1e-3));
    // Contacts: the feet always move faster than sqrt(0.002) = 4.5 cm/frame? Compare with the rule.
    const int feet[4] = {7, 10, 8, 11};
    for (int k = 0; k < 4; ++k) {
      const bool c = (p(t + 1, feet[k]) - p(t, feet[k])).squaredNorm() < 0.002;
      CHECK(feat.at({t, hml::kFeet + k}) == (c ? 1.0f : 0.0f));
    }
  }
  // With thresholds around the displacement, the contacts flip.
  FeatureOptions none;
  none.feet_threshold = 0.0;
  const Tensor f0 = joints_to_features(p, none);
  for (int64_t t = 0; t < F - 1; ++t)
    for (int k = 0; k < 4; ++k) CHECK(f0.at({t, hml::kFeet + k}) == 0.0f);
}

TEST_CASE(
    "humanml3d: turning — yaw velocity is minus half the turn rate; features then recovery return the "
    "joints") {
  // A turn of 2 rad in all: HumanML3D's root quaternion changes sign where the facing passes
  // through −z relative to frame 0, which breaks the yaw velocity there (see humanml3d.h).
  const int64_t F = 200;
  const double w = 0.01;  // rad per frame, counter-clockwise
  const Positions p = walking(F, 0.04, w);
  const Tensor joints = to_tensor(p);
  const Tensor feat = joints_to_features(joints);
  REQUIRE(feat.shape() == Shape{F - 1, 263});
  // Inside the clip (the 161-frame smoothing window fully inside) the facing is exact.
  for (int64_t t = 80; t + 1 < F - 80; ++t) CHECK(feat.at({t, 0}) == doctest::Approx(-w / 2).epsilon(1e-4));
  // Row 0 jumps from the identity (frame 0 forced) to the smoothed facing of frame 1.
  const Tensor rec = recover_from_ric(feat);
  REQUIRE(rec.shape() == Shape{F - 1, 22, 3});
  int64_t at = 0;
  const double err = max_abs_diff(rec, joints.slice(0, 0, F - 1), &at);
  CHECK_MESSAGE(err < 2e-5, "recover(features) vs joints: max error ", err, " at flat index ", at);
  // 6D rotations + FK give them back too.
  const double err_rot = max_abs_diff(recover_from_rot(feat), joints.slice(0, 0, F - 1));
  CHECK_MESSAGE(err_rot < 2e-5, "recover_from_rot(features) vs joints: max error ", err_rot);
  // Batched recovery equals the unbatched one.
  const Tensor two = recover_from_ric(feat.unsqueeze(0).expand({2, F - 1, 263}));
  REQUIRE(two.shape() == Shape{2, F - 1, 22, 3});
  CHECK(max_abs_diff(two.select(0, 1), rec) == 0.0);
}

TEST_CASE("humanml3d: any placement, size and heading give the same features (up to float rounding)") {
  const int64_t F = 30;
  const Positions p = walking(F, 0.05, 0.01);
  // Turned by 1 rad, moved, lifted and scaled by 1.3: uniform_skeleton, floor and alignment undo it.
  Positions q = p;
  const Quat turn = quat_about_y(1.0);
  for (Vec3& v : q.data) v = 1.3 * qrot(turn, v) + Vec3(2.0, 0.5, -3.0);
  const Tensor a = joints_to_features(p), b = joints_to_features(q);
  const double err = max_abs_diff(a, b);
  CHECK_MESSAGE(err < 1e-5, "features of the moved clip differ by ", err);
}

TEST_CASE("humanml3d: errors name what is wrong") {
  CHECK_THROWS_WITH_AS(joints_to_features(Tensor::zeros({10, 21, 3})),
                       doctest::Contains("joints must have shape (F, 22, 3), got (10, 21, 3)"), Error);
  CHECK_THROWS_WITH_AS(joints_to_features(to_tensor(walking(1, 0.05, 0))),
                       doctest::Contains("at least 2 frames"), Error);
  Tensor bad = to_tensor(walking(5, 0.05, 0));
  bad.set({3, 7, 1}, std::numeric_limits<float>::quiet_NaN());
  CHECK_THROWS_WITH_AS(joints_to_features(bad), doctest::Contains("joint 7 of frame 3 is not finite"), Error);
  CHECK_THROWS_WITH_AS(recover_from_ric(Tensor::zeros({10, 262})),
                       doctest::Contains("features must have shape (F, 263) or (B, F, 263), got (10, 262)"),
                       Error);
  CHECK_THROWS_AS(uniform_skeleton(walking(3, 0.05, 0), {}), Error);
}

TEST_CASE(
    "humanml3d: the reference sample 012314 (recovery 1e-5, features 1e-4 on rows 0-89, the tail's drift "
    "explained)") {
  const auto joints_path = kSample / "new_joints" / "012314.npy";
  const auto vecs_path = kSample / "new_joint_vecs" / "012314.npy";
  if (!std::filesystem::exists(joints_path) || !std::filesystem::exists(vecs_path)) {
    m23::testing::skip(kSample.string() + " is absent (../shared/data)");
    return;
  }
  const Tensor joints = load_npy(joints_path), vecs = load_npy(vecs_path);
  REQUIRE(joints.shape() == Shape{170, 22, 3});
  REQUIRE(vecs.shape() == Shape{170, 263});

  // Bone lengths of the sample are the reference skeleton's.
  const Positions p = positions_from_tensor(joints);
  const auto len = smpl22().bone_lengths(p.frame(0));
  for (int j = 1; j < 22; ++j)
    CHECK(len[static_cast<size_t>(j)] ==
          doctest::Approx(humanml3d_reference_bone_lengths()[static_cast<size_t>(j)]).epsilon(1e-5));

  int64_t at = 0;
  const double rec_err = max_abs_diff(recover_from_ric(vecs), joints, &at);
  CHECK_MESSAGE(rec_err < 1e-5, "recover_from_ric(new_joint_vecs) vs new_joints: max error ", rec_err, " at ",
                at);
  const double rot_err = max_abs_diff(recover_from_rot(vecs), joints);
  CHECK_MESSAGE(rot_err < 1e-4, "recover_from_rot(new_joint_vecs) vs new_joints: max error ", rot_err);
  MESSAGE("recover_from_ric error ", rec_err, ", recover_from_rot error ", rot_err);

  const Tensor feat = joints_to_features(joints);
  REQUIRE(feat.shape() == Shape{169, 263});
  const double head = max_abs_diff(feat.slice(0, 0, 90), vecs.slice(0, 0, 90), &at);
  CHECK_MESSAGE(head < 1e-4, "features(new_joints) vs new_joint_vecs, rows 0-89: max error ", head,
                " at row ", at / 263, " column ", at % 263);
  // Per block, for the record: the root rotation velocity of row 0 is large (frame 0 forced to the
  // identity), and the end drifts (the Gaussian facing filter sees a clip one frame shorter).
  CHECK(std::abs(vecs.at({0, 0})) > 0.05f);
  CHECK(feat.at({0, 0}) == doctest::Approx(vecs.at({0, 0})).epsilon(1e-4));
  const double tail = max_abs_diff(feat.slice(0, 90, 169), vecs.slice(0, 90, 169));
  MESSAGE("features vs new_joint_vecs: rows 0-89 max error ", head, ", rows 90-168 ", tail);

  // Why the tail drifts. HumanML3D made new_joint_vecs from a clip of 171 frames and new_joints back
  // from those 170 rows, so features(new_joints) lacks the clip's last frame. The facing direction is
  // smoothed by a Gaussian (sigma 20, truncated at 4 sigma: 80 frames each side, 'nearest' at the
  // ends), so every row whose window reaches the missing frame moves, and no other row does.
  const int radius = static_cast<int>(4 * hml::kFacingSigma + 0.5);
  auto first_row_off = [](const Tensor& a, const Tensor& b, int64_t rows, double tol) {  // first row > tol
    for (int64_t t = 0; t < rows; ++t)
      if (max_abs_diff(a.slice(0, t, t + 1), b.slice(0, t, t + 1)) > tol) return t;
    return rows;
  };
  // The same experiment on m23's own features: drop the last of the 170 frames. Rows that do not
  // see the dropped frame are bit-identical; the first that does is 169 - 1 - 80 (a row's velocities
  // use the next frame).
  const Tensor shorter = joints_to_features(joints.slice(0, 0, 169));
  REQUIRE(shorter.shape() == Shape{168, 263});
  const int64_t own_off = first_row_off(shorter, feat.slice(0, 0, 168), 168, 0.0);
  CHECK(own_off == 169 - 1 - radius);
  const double own_tail = max_abs_diff(shorter.slice(0, own_off, 168), feat.slice(0, own_off, 168));
  // In the published case the missing frame is 170: rows 0..own_off do not see it, and match to
  // float rounding; the rows after drift by as much as dropping a frame moves m23's own features.
  const int64_t untouched = own_off + 1;
  const double before = max_abs_diff(feat.slice(0, 0, untouched), vecs.slice(0, 0, untouched));
  MESSAGE("rows 0-", untouched - 1, " (window off the missing frame): ", before, "; after: published ", tail,
          ", m23 with one frame dropped ", own_tail);
  CHECK(before < 2e-5);
  CHECK(tail > 10 * before);
  CHECK(tail < 3 * own_tail);
  CHECK(own_tail < 3 * tail);
  // Columns that do not depend on the facing agree on every row: the root height.
  CHECK(max_abs_diff(feat.slice(0, 0, 169).slice(1, 3, 4), vecs.slice(0, 0, 169).slice(1, 3, 4)) < 1e-5);
  // The drift is the missing frame's weight in the window: it grows towards the end.
  const double near = max_abs_diff(feat.slice(0, untouched, 130), vecs.slice(0, untouched, 130));
  const double far = max_abs_diff(feat.slice(0, 130, 169), vecs.slice(0, 130, 169));
  MESSAGE("tail error rows ", untouched, "-129: ", near, ", rows 130-168: ", far);
  CHECK(near < far);
  CHECK(tail < 0.03);  // measured 0.0132
  // Contacts agree everywhere.
  for (int64_t t = 0; t < 169; ++t)
    for (int k = 0; k < 4; ++k) CHECK(feat.at({t, hml::kFeet + k}) == vecs.at({t, hml::kFeet + k}));
}
