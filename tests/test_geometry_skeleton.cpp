// geometry core: rotations (hand-computed cases, round trips, HumanML3D's conventions), the SMPL-22
// skeleton (parents, chains, lookup), forward/inverse kinematics (FK after IK reproduces the
// joints), the Gaussian facing filter, and linear resampling between frame rates.
#include <doctest/doctest.h>

#include <Eigen/Dense>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "geometry/kinematics.h"
#include "geometry/resample.h"
#include "geometry/rotation.h"
#include "geometry/skeleton.h"
#include "tensor/error.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::geometry;

namespace {

constexpr double kPi = 3.14159265358979323846;
const double kH = std::sqrt(0.5);

// Same rotation (q or −q).
double quat_distance(const Quat& a, const Quat& b) { return std::min((a - b).norm(), (a + b).norm()); }

Quat random_quat(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return qnormalize(Quat(n(rng), n(rng), n(rng), n(rng)));
}

Vec3 random_vec(std::mt19937& rng, double scale = 1.0) {
  std::normal_distribution<double> n(0.0, scale);
  return Vec3(n(rng), n(rng), n(rng));
}

// A random pose sequence of the reference skeleton: random local rotations, a wandering root.
Positions random_motion(std::mt19937& rng, int64_t frames) {
  const Skeleton& s = smpl22();
  Rotations q(frames, s.num_joints(), quat_identity());
  std::vector<Vec3> root(static_cast<size_t>(frames));
  for (int64_t f = 0; f < frames; ++f) {
    for (int j = 0; j < s.num_joints(); ++j) q(f, j) = random_quat(rng);
    root[static_cast<size_t>(f)] = random_vec(rng) + Vec3(0, 1, 0);
  }
  return forward_kinematics(q, root, humanml3d_reference_offsets(), s);
}

}  // namespace

TEST_CASE("rotation: hand-computed quaternion products, rotations and matrices") {
  const Quat qz(kH, 0, 0, kH);  // +90° about z
  const Quat qx(kH, kH, 0, 0);  // +90° about x
  // qz · qx (qx first): x -> x -> y, y -> z -> z... the 120° turn about (1,1,1) mapping x->y->z->x.
  const Quat p = qmul(qz, qx);
  CHECK((p - Quat(0.5, 0.5, 0.5, 0.5)).norm() < 1e-15);
  CHECK((qrot(p, Vec3::UnitX()) - Vec3::UnitY()).norm() < 1e-15);
  CHECK((qrot(p, Vec3::UnitY()) - Vec3::UnitZ()).norm() < 1e-15);
  // +90° about y takes +x to −z (right-handed).
  CHECK((qrot(quat_about_y(kPi / 2), Vec3::UnitX()) - Vec3(0, 0, -1)).norm() < 1e-15);
  CHECK((qmul(qz, qinv(qz)) - quat_identity()).norm() < 1e-15);

  Mat3 rz;
  rz << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  CHECK((quat_to_matrix(qz) - rz).norm() < 1e-15);
  // Non-unit quaternions give the same matrix (quaternion_to_matrix's 2/|q|²).
  CHECK((quat_to_matrix(3.0 * qz) - rz).norm() < 1e-14);
  // 6D = the first two columns.
  Vec6 c;
  c << 0, 1, 0, -1, 0, 0;
  CHECK((quat_to_cont6d(qz) - c).norm() < 1e-15);
  // Gram-Schmidt of a non-orthonormal pair.
  Vec6 skew;
  skew << 2, 0, 0, 1, 1, 0;
  CHECK((cont6d_to_matrix(skew) - Mat3::Identity()).norm() < 1e-15);
  // Axis-angle: 90° about z.
  CHECK((quat_to_axis_angle(qz) - Vec3(0, 0, kPi / 2)).norm() < 1e-15);
  CHECK(quat_distance(axis_angle_to_quat(Vec3(0, 0, kPi / 2)), qz) < 1e-15);
  CHECK((axis_angle_to_quat(Vec3::Zero()) - quat_identity()).norm() == 0.0);
}

TEST_CASE("rotation: qbetween as HumanML3D's, including opposite and zero vectors") {
  CHECK(quat_distance(qbetween(Vec3::UnitX(), Vec3::UnitY()), Quat(kH, 0, 0, kH)) < 1e-15);
  // Lengths do not matter.
  CHECK(quat_distance(qbetween(Vec3(3, 0, 0), Vec3(0, 0.5, 0)), Quat(kH, 0, 0, kH)) < 1e-15);
  CHECK((qbetween(Vec3(0, 0, 2), Vec3(0, 0, 1)) - quat_identity()).norm() < 1e-15);
  for (const Vec3& v : {Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0.3, -2, 5)}) {
    const Quat q = qbetween(v, -v);
    CHECK(std::abs(q.norm() - 1) < 1e-15);
    CHECK((qrot(q, v) + v).norm() < 1e-12 * v.norm());
  }
  CHECK((qbetween(Vec3::Zero(), Vec3::UnitX()) - quat_identity()).norm() == 0.0);
  std::mt19937 rng(7);
  for (int i = 0; i < 100; ++i) {
    const Vec3 a = random_vec(rng), b = random_vec(rng);
    CHECK((qrot(qbetween(a, b), a.normalized()) - b.normalized()).norm() < 1e-12);
  }
}

TEST_CASE("rotation: round trips quaternion / matrix / 6D / axis-angle") {
  std::mt19937 rng(3);
  for (int i = 0; i < 500; ++i) {
    const Quat q = random_quat(rng);
    const Mat3 m = quat_to_matrix(q);
    CHECK((m.transpose() * m - Mat3::Identity()).norm() < 1e-14);
    CHECK(std::abs(m.determinant() - 1) < 1e-14);
    CHECK(quat_distance(matrix_to_quat(m), q) < 1e-13);
    CHECK(quat_distance(cont6d_to_quat(quat_to_cont6d(q)), q) < 1e-13);
    CHECK((cont6d_to_matrix(matrix_to_cont6d(m)) - m).norm() < 1e-13);
    const Vec3 aa = quat_to_axis_angle(q);
    CHECK(aa.norm() <= kPi + 1e-12);
    CHECK(quat_distance(axis_angle_to_quat(aa), q) < 1e-13);
    CHECK((axis_angle_to_matrix(matrix_to_axis_angle(m)) - m).norm() < 1e-12);
    // Matrix and quaternion rotate alike.
    const Vec3 v = random_vec(rng);
    CHECK((qrot(q, v) - m * v).norm() < 1e-13);
  }
  // Tiny and near-π angles (at π itself the axis may come back negated: the same rotation).
  for (double angle : {1e-12, 1e-7, 1e-3, kPi - 1e-6, kPi}) {
    const Vec3 aa = angle * Vec3(1, -2, 0.5).normalized();
    const Vec3 back = quat_to_axis_angle(axis_angle_to_quat(aa));
    if (angle < 3)
      CHECK((back - aa).norm() < 1e-15 + 1e-12 * angle);
    else
      CHECK(std::min((back - aa).norm(), (back + aa).norm()) < 1e-9);
    CHECK(std::abs(matrix_to_axis_angle(axis_angle_to_matrix(aa)).norm() - angle) < 1e-7);
    CHECK((axis_angle_to_matrix(back) - axis_angle_to_matrix(aa)).norm() < 1e-12);
  }
}

TEST_CASE("rotation: batched tensors equal the single-rotation functions") {
  std::mt19937 rng(5);
  const int64_t F = 3, J = 4;
  std::vector<float> qa, qb, v;
  for (int64_t i = 0; i < F * J; ++i) {
    const Quat a = random_quat(rng), b = random_quat(rng);
    const Vec3 x = random_vec(rng);
    for (int k = 0; k < 4; ++k)
      qa.push_back(static_cast<float>(a[k])), qb.push_back(static_cast<float>(b[k]));
    for (int k = 0; k < 3; ++k) v.push_back(static_cast<float>(x[k]));
  }
  const Tensor A = Tensor::from_vector({F, J, 4}, qa), B = Tensor::from_vector({F, J, 4}, qb);
  const Tensor V = Tensor::from_vector({F, J, 3}, v);
  const Tensor prod = qmul(A, B), rot = qrot(A, V), six = quat_to_cont6d(A), mat = quat_to_matrix(A);
  const Tensor back = cont6d_to_quat(six), aa = quat_to_axis_angle(A), between = qbetween(V, qrot(A, V));
  CHECK(prod.shape() == Shape{F, J, 4});
  CHECK(six.shape() == Shape{F, J, 6});
  CHECK(mat.shape() == Shape{F, J, 3, 3});
  CHECK(between.shape() == Shape{F, J, 4});
  for (int64_t i = 0; i < F * J; ++i) {
    const int64_t f = i / J, j = i % J;
    const Quat a(qa[4 * i], qa[4 * i + 1], qa[4 * i + 2], qa[4 * i + 3]);
    const Quat b(qb[4 * i], qb[4 * i + 1], qb[4 * i + 2], qb[4 * i + 3]);
    const Vec3 x(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    const Quat p = qmul(a, b);
    for (int k = 0; k < 4; ++k) CHECK(prod.at({f, j, k}) == doctest::Approx(p[k]).epsilon(1e-6));
    const Vec3 r = qrot(a, x);
    for (int k = 0; k < 3; ++k) CHECK(rot.at({f, j, k}) == doctest::Approx(r[k]).epsilon(1e-6));
    const Mat3 m = quat_to_matrix(a);
    for (int r0 = 0; r0 < 3; ++r0)
      for (int c0 = 0; c0 < 3; ++c0)
        CHECK(mat.at({f, j, r0, c0}) == doctest::Approx(m(r0, c0)).epsilon(1e-6));
    Quat bq(back.at({f, j, 0}), back.at({f, j, 1}), back.at({f, j, 2}), back.at({f, j, 3}));
    CHECK(quat_distance(bq, a) < 1e-6);
    const Vec3 aav(aa.at({f, j, 0}), aa.at({f, j, 1}), aa.at({f, j, 2}));
    CHECK(quat_distance(axis_angle_to_quat(aav), a) < 1e-6);
  }
  // Matrices and rotation vectors back, on a transposed (non-contiguous) view as well.
  const Tensor m2 = matrix_to_quat(mat.transpose(-1, -2).transpose(-1, -2));
  for (int64_t i = 0; i < F * J; ++i) {
    const int64_t f = i / J, j = i % J;
    const Quat a(qa[4 * i], qa[4 * i + 1], qa[4 * i + 2], qa[4 * i + 3]);
    CHECK(quat_distance(Quat(m2.at({f, j, 0}), m2.at({f, j, 1}), m2.at({f, j, 2}), m2.at({f, j, 3})), a) <
          1e-6);
  }
  CHECK_THROWS_WITH_AS(qmul(A, V), doctest::Contains("qmul: r must have shape (..., 4)"), Error);
  CHECK_THROWS_WITH_AS(qrot(A.slice(0, 0, 2), V), doctest::Contains("leading dims differ"), Error);
  CHECK_THROWS_AS(cont6d_to_matrix(A), Error);
}

TEST_CASE("rotation: qfix makes consecutive quaternions agree in sign") {
  // Joint 0 flips at frames 1 and 3; joint 1 never does.
  const float h = static_cast<float>(kH);
  const std::vector<float> q = {1,  0, 0, 0, 1, 0, 0, 0,  //
                                -1, 0, 0, 0, 1, 0, 0, 0,  //
                                -1, 0, 0, 0, 1, 0, 0, 0,  //
                                1,  0, 0, 0, h, h, 0, 0};
  const Tensor fixed = qfix(Tensor::from_vector({4, 2, 4}, q));
  for (int64_t t = 0; t < 4; ++t) CHECK(fixed.at({t, 0, 0}) == 1.0f);
  CHECK(fixed.at({3, 1, 0}) == doctest::Approx(kH));
}

TEST_CASE("skeleton: SMPL-22 names, parents, chains, lookup") {
  const Skeleton& s = smpl22();
  REQUIRE(s.num_joints() == 22);
  const std::vector<int> parents = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19};
  CHECK(s.parents == parents);
  const std::vector<std::vector<int>> chains = {
      {0, 2, 5, 8, 11}, {0, 1, 4, 7, 10}, {0, 3, 6, 9, 12, 15}, {9, 14, 17, 19, 21}, {9, 13, 16, 18, 20}};
  CHECK(s.chains == chains);
  CHECK(s.index("pelvis") == 0);
  CHECK(s.index("left_hip") == 1);
  CHECK(s.index("right_shoulder") == 17);
  CHECK(s.index("right_wrist") == 21);
  CHECK_THROWS_WITH_AS(s.index("left_toe"),
                       doctest::Contains("unknown joint 'left_toe' (known: pelvis, left_hip"), Error);
  // Raw offsets: unit axes, left to +x, legs down, feet forward.
  for (int j = 1; j < 22; ++j) CHECK(s.raw_offsets[static_cast<size_t>(j)].norm() == 1.0);
  CHECK(s.raw_offsets[1] == Vec3(1, 0, 0));
  CHECK(s.raw_offsets[2] == Vec3(-1, 0, 0));
  CHECK(s.raw_offsets[10] == Vec3(0, 0, 1));
  CHECK(s.raw_offsets[0] == Vec3::Zero());
  // Reference offsets: raw direction × length; leg lengths ≈ 0.39 m and 0.43 m.
  const auto& off = humanml3d_reference_offsets();
  CHECK(off[5].norm() == doctest::Approx(0.39018822));
  CHECK(off[8].norm() == doctest::Approx(0.42564340));
  CHECK((off[13].normalized() - Vec3::UnitX()).norm() < 1e-15);
  // Offsets measured on a pose built from the reference offsets give them back.
  std::mt19937 rng(11);
  const Positions p = random_motion(rng, 1);
  const auto measured = s.offsets_from_joints(p.frame(0));
  for (int j = 0; j < 22; ++j)
    CHECK((measured[static_cast<size_t>(j)] - off[static_cast<size_t>(j)]).norm() < 1e-12);
  CHECK_THROWS_AS(s.offsets_from_lengths({1.0, 2.0}), Error);
  // The same from a (F, J, 3) tensor, any frame.
  const Positions two = random_motion(rng, 2);
  const auto from_tensor = offsets_from_joints(to_tensor(two), 1);
  for (int j = 0; j < 22; ++j)
    CHECK((from_tensor[static_cast<size_t>(j)] - off[static_cast<size_t>(j)]).norm() < 1e-6);
  CHECK_THROWS_WITH_AS(offsets_from_joints(to_tensor(two), 2),
                       doctest::Contains("frame 2 outside the 2 frames"), Error);
  CHECK_THROWS_AS(offsets_from_joints(Tensor::zeros({2, 21, 3})), Error);
}

TEST_CASE("kinematics: FK of the rest pose, FK after IK reproduces the joints") {
  const Skeleton& s = smpl22();
  const auto& off = humanml3d_reference_offsets();
  // Rest pose: identity rotations put every joint at parent + offset, facing +z.
  Rotations rest(1, 22, quat_identity());
  const Positions p = forward_kinematics(rest, {Vec3(0, 1, 0)}, off, s);
  for (int j = 1; j < 22; ++j)
    CHECK((p(0, j) - p(0, s.parents[static_cast<size_t>(j)]) - off[static_cast<size_t>(j)]).norm() < 1e-15);
  // The rest pose faces +z, so its IK root rotation is the identity (also without the frame-0 rule).
  IkOptions no_first;
  no_first.identity_first_root = false;
  const Rotations q0 = inverse_kinematics(p, no_first, s);
  CHECK(quat_distance(q0(0, 0), quat_identity()) < 1e-12);
  for (int j = 0; j < 22; ++j) CHECK(quat_distance(q0(0, j), quat_identity()) < 1e-12);

  std::mt19937 rng(13);
  const int64_t F = 30;
  const Positions motion = random_motion(rng, F);
  for (double sigma : {0.0, 20.0}) {
    for (bool first : {true, false}) {
      IkOptions o;
      o.smooth_sigma = sigma;
      o.identity_first_root = first;
      const Rotations q = inverse_kinematics(motion, o, s);
      std::vector<Vec3> root(static_cast<size_t>(F));
      for (int64_t f = 0; f < F; ++f) root[static_cast<size_t>(f)] = motion(f, 0);
      const Positions back = forward_kinematics(q, root, off, s);
      double worst = 0;
      for (size_t i = 0; i < back.data.size(); ++i)
        worst = std::max(worst, (back.data[i] - motion.data[i]).norm());
      CHECK_MESSAGE(worst < 1e-12, "sigma ", sigma, " first ", first, ": FK(IK) error ", worst);
      // The root rotation is a yaw (no x, z parts); frame 0's is the identity when asked.
      for (int64_t f = 0; f < F; ++f) CHECK(std::abs(q(f, 0)[1]) + std::abs(q(f, 0)[3]) < 1e-12);
      if (first) CHECK((q(0, 0) - quat_identity()).norm() == 0.0);
    }
  }
  // Tensor forms agree (float32).
  const Tensor joints = to_tensor(motion);
  const Tensor q = inverse_kinematics(joints);
  Tensor root = joints.select(1, 0).contiguous();
  std::vector<float> offv;
  for (const Vec3& o : off)
    for (int k = 0; k < 3; ++k) offv.push_back(static_cast<float>(o[k]));
  const Tensor back = forward_kinematics(q, root, Tensor::from_vector({22, 3}, offv));
  REQUIRE(back.shape() == joints.shape());
  const auto a = back.to_vector(), b = joints.to_vector();
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, static_cast<double>(std::abs(a[i] - b[i])));
  CHECK(worst < 1e-5);
  CHECK_THROWS_WITH_AS(inverse_kinematics(Tensor::zeros({3, 21, 3})),
                       doctest::Contains("21 joints per frame"), Error);
  CHECK_THROWS_WITH_AS(forward_kinematics(q, root.slice(0, 0, 2), Tensor::from_vector({22, 3}, offv)),
                       doctest::Contains("root must have shape (30, 3)"), Error);
}

TEST_CASE("kinematics: the facing direction and its Gaussian smoothing (scipy's gaussian_filter1d)") {
  // An impulse gives the normalised kernel exp(-k²/2σ²) over k = -4σ..4σ.
  std::vector<Vec3> x(201, Vec3::Zero());
  x[100] = Vec3(1, 0, 0);
  gaussian_filter_nearest(x, 5.0);
  double sum = 0;
  for (int k = -20; k <= 20; ++k) sum += std::exp(-0.5 * k * k / 25.0);
  CHECK(x[100][0] == doctest::Approx(1.0 / sum).epsilon(1e-12));
  CHECK(x[103][0] == doctest::Approx(std::exp(-0.5 * 9 / 25.0) / sum).epsilon(1e-12));
  CHECK(x[120][0] > 0);
  CHECK(x[121][0] == 0.0);  // radius int(4 σ + 0.5) = 20
  // 'nearest' edges: a step at the start stays a step, constants stay constant.
  std::vector<Vec3> c(10, Vec3(1, 2, 3));
  gaussian_filter_nearest(c, 20.0);
  for (const Vec3& v : c) CHECK((v - Vec3(1, 2, 3)).norm() < 1e-12);
  std::vector<Vec3> ramp;
  for (int i = 0; i < 5; ++i) ramp.emplace_back(i, 0, 0);
  gaussian_filter_nearest(ramp, 1.0);
  // Hand value at 0: neighbours -4..4 read x[max(0, k)].
  double num = 0, den = 0;
  for (int k = -4; k <= 4; ++k) {
    const double w = std::exp(-0.5 * k * k);
    num += w * std::clamp(k, 0, 4);
    den += w;
  }
  CHECK(ramp[0][0] == doctest::Approx(num / den).epsilon(1e-12));

  // Facing of a rest pose turned by yaw θ: forward = (sin θ, 0, cos θ).
  const auto& off = humanml3d_reference_offsets();
  Rotations q(3, 22, quat_identity());
  for (int f = 0; f < 3; ++f) q(f, 0) = quat_about_y(0.3 * f);
  const Positions p = forward_kinematics(q, {Vec3(0, 1, 0), Vec3(0, 1, 0), Vec3(0, 1, 0)}, off);
  const auto fwd = facing_directions(p, {2, 1, 17, 16}, 0.0);
  for (int f = 0; f < 3; ++f)
    CHECK((fwd[static_cast<size_t>(f)] - Vec3(std::sin(0.3 * f), 0, std::cos(0.3 * f))).norm() < 1e-12);
}

TEST_CASE("resample: frame counts and linear values (align_corners=True)") {
  // 20 -> 30 fps: int(1.5 F) over HumanML3D's clip lengths.
  for (int64_t F = 40; F <= 200; ++F) CHECK(resampled_length(F, 20, 30) == (3 * F) / 2);
  CHECK(resampled_length(600, 120, 20) == 100);
  CHECK(resampled_length(601, 120, 30) == 150);
  CHECK(resampled_length(300, 30, 20) == 200);
  CHECK_THROWS_AS(resampled_length(10, 0, 20), Error);

  // (F, J, C) = (4, 2, 1): joint 0 a ramp 0..3, joint 1 constant 5 -> 6 frames.
  const Tensor x = Tensor::from_vector({4, 2, 1}, {0, 5, 1, 5, 2, 5, 3, 5});
  const Tensor y = resample_fps(x, 20, 30);
  REQUIRE(y.shape() == Shape{6, 2, 1});
  for (int64_t i = 0; i < 6; ++i) {
    CHECK(y.at({i, 0, 0}) == doctest::Approx(0.6 * static_cast<double>(i)));
    CHECK(y.at({i, 1, 0}) == 5.0f);
  }
  // First and last frames are kept exactly; downsampling 120 -> 20 picks every 6th-ish sample.
  std::vector<float> ramp;
  for (int i = 0; i < 600; ++i) ramp.push_back(static_cast<float>(i));
  const Tensor d = resample_fps(Tensor::from_vector({600, 1}, ramp), 120, 20);
  REQUIRE(d.shape() == Shape{100, 1});
  CHECK(d.at({0, 0}) == 0.0f);
  CHECK(d.at({99, 0}) == 599.0f);
  CHECK(d.at({50, 0}) == doctest::Approx(50.0 * 599.0 / 99.0));
  // One input frame is repeated; one output frame is frame 0.
  const Tensor one = resample_length(Tensor::from_vector({1, 3}, {1, 2, 3}), 4);
  for (int64_t i = 0; i < 4; ++i) CHECK(one.at({i, 2}) == 3.0f);
  CHECK(resample_length(x, 1).at({0, 1, 0}) == 5.0f);
  CHECK_THROWS_WITH_AS(resample_length(Tensor::zeros({0, 3}), 4), doctest::Contains("no frames"), Error);
  CHECK_THROWS_AS(resample_fps(Tensor::zeros({1, 3}), 30, 20), Error);  // int(0.67) = 0 frames
}

TEST_CASE("resample_rate: samples at exactly the target rate (the importers' conversion)") {
  // A ramp of the input's time in seconds: at exactly dst fps, output frame i is time i / dst.
  const auto seconds = [](int64_t F, double fps) {
    std::vector<float> v;
    for (int64_t i = 0; i < F; ++i) v.push_back(static_cast<float>(static_cast<double>(i) / fps));
    return Tensor::from_vector({F, 1}, v);
  };
  // HDM05: 166 frames at 120 fps -> every 6th frame, 28 of them (HumanML3D's data[::6]), where
  // resample_fps gives 27 frames spread over the whole span (each 6.3 source frames: 5% fast).
  const Tensor h = resample_rate(seconds(166, 120), 120, 20);
  REQUIRE(h.shape() == Shape{28, 1});
  for (int64_t i = 0; i < 28; ++i)
    CHECK(h.at({i, 0}) == static_cast<float>(static_cast<double>(6 * i) / 120.0));
  CHECK(resample_fps(seconds(166, 120), 120, 20).size(0) == 27);
  // Bandai: 30 -> 20 fps samples t = 0, 1.5, 3, ... (frames 0, between 1 and 2, 3, ...).
  for (int64_t F : {2, 3, 4, 89, 90, 91, 128}) {
    const Tensor b = resample_rate(seconds(F, 30), 30, 20);
    CHECK(b.size(0) == (2 * (F - 1)) / 3 + 1);
    for (int64_t i = 0; i < b.size(0); ++i)
      CHECK(b.at({i, 0}) == doctest::Approx(static_cast<double>(i) / 20.0).epsilon(1e-6));
  }
  // Upsampling 20 -> 30 fps, and equal rates leave the motion as it is.
  const Tensor u = resample_rate(seconds(41, 20), 20, 30);
  CHECK(u.size(0) == 61);
  for (int64_t i = 0; i < 61; ++i)
    CHECK(u.at({i, 0}) == doctest::Approx(static_cast<double>(i) / 30.0).epsilon(1e-6));
  const Tensor x = Tensor::from_vector({3, 2}, {1, 2, 3, 4, 5, 6});
  CHECK(m23::testing::same_values(resample_rate(x, 25, 25), x));
  CHECK(rate_length(1, 120, 20) == 1);
  CHECK(rate_length(7, 120, 20) == 2);  // t = 0 and 6
  CHECK(rate_length(6, 120, 20) == 1);  // t = 6 is past frame 5
  CHECK_THROWS_AS(rate_length(0, 30, 20), Error);
  CHECK_THROWS_AS(rate_length(10, 30, 0), Error);
  CHECK_THROWS_WITH_AS(rate_length(1000, 1, 1e9), doctest::Contains("more than 1e8 frames"), Error);
}
