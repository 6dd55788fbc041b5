#include "geometry/humanml3d.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "tensor/error.h"

namespace m23::geometry {
namespace {

void check_smpl22(const Positions& p, const char* op) {
  M23_CHECK(p.joints == hml::kJoints, "{}: expected {} joints per frame (SMPL-22), got {}", op, hml::kJoints,
            p.joints);
  for (int64_t f = 0; f < p.frames; ++f)
    for (int64_t j = 0; j < p.joints; ++j)
      M23_CHECK(p(f, j).allFinite(), "{}: joint {} of frame {} is not finite ({}, {}, {})", op, j, f,
                p(f, j)[0], p(f, j)[1], p(f, j)[2]);
}

// xz part of a vector (y = 0).
Vec3 xz(const Vec3& v) { return Vec3(v[0], 0.0, v[2]); }

}  // namespace

Positions uniform_skeleton(const Positions& joints, const std::vector<Vec3>& target_offsets) {
  const Skeleton& skel = smpl22();
  check_smpl22(joints, "uniform_skeleton");
  M23_CHECK(joints.frames >= 1, "uniform_skeleton: no frames");
  M23_CHECK(static_cast<int>(target_offsets.size()) == skel.num_joints(),
            "uniform_skeleton: {} target offsets for {} joints", target_offsets.size(), skel.num_joints());
  const std::vector<Vec3> src = skel.offsets_from_joints(joints.frame(0));
  // "Scale ratio as the ratio of legs": max |component| of the two leg offsets (their lengths, as
  // the raw offsets are unit axes).
  auto leg = [](const std::vector<Vec3>& o) {
    return o[hml::kLegJoints[0]].cwiseAbs().maxCoeff() + o[hml::kLegJoints[1]].cwiseAbs().maxCoeff();
  };
  const double src_leg = leg(src), tgt_leg = leg(target_offsets);
  M23_CHECK(src_leg > 0, "uniform_skeleton: the legs of frame 0 have zero length (bones {} and {})",
            hml::kLegJoints[0], hml::kLegJoints[1]);
  const double scale = tgt_leg / src_leg;
  std::vector<Vec3> root(static_cast<size_t>(joints.frames));
  for (int64_t f = 0; f < joints.frames; ++f) root[static_cast<size_t>(f)] = joints(f, 0) * scale;
  IkOptions ik;
  ik.face_joints = hml::kFaceJoints;
  const Rotations q = inverse_kinematics(joints, ik, skel);
  return forward_kinematics(q, root, target_offsets, skel);
}

void put_on_floor(Positions& joints) {
  double floor = std::numeric_limits<double>::infinity();
  for (const Vec3& p : joints.data) floor = std::min(floor, p[1]);
  if (!std::isfinite(floor)) return;
  for (Vec3& p : joints.data) p[1] -= floor;
}

void align_first_frame(Positions& joints) {
  if (joints.frames == 0) return;
  const Vec3* p0 = joints.frame(0);
  const Vec3 root_xz = xz(p0[0]);
  const auto [r_hip, l_hip, r_sdr, l_sdr] = hml::kFaceJoints;
  const Vec3 across = ((p0[r_hip] - p0[l_hip]) + (p0[r_sdr] - p0[l_sdr])).normalized();
  const Vec3 forward = Vec3::UnitY().cross(across).normalized();
  const Quat q = qbetween(forward, Vec3::UnitZ());
  for (Vec3& p : joints.data) p = qrot(q, p - root_xz);
}

Tensor joints_to_features(const Positions& input, const FeatureOptions& options) {
  check_smpl22(input, "joints_to_features");
  const int64_t F = input.frames;
  M23_CHECK(F >= 2, "joints_to_features: need at least 2 frames (features describe frame pairs), got {}", F);
  constexpr int J = hml::kJoints;

  Positions pos = options.target_offsets.empty() ? input : uniform_skeleton(input, options.target_offsets);
  put_on_floor(pos);
  align_first_frame(pos);

  // Rotations with the smoothed facing direction; r(t) = the root's.
  IkOptions ik;
  ik.face_joints = hml::kFaceJoints;
  ik.smooth_sigma = options.facing_sigma;
  ik.identity_first_root = true;
  const Rotations q = inverse_kinematics(pos, ik, smpl22());

  Tensor out = Tensor::empty({F - 1, hml::kDim});
  float* o = out.data();
  auto put = [](float* dst, const Vec3& v) {
    for (int k = 0; k < 3; ++k) dst[k] = static_cast<float>(v[k]);
  };
  for (int64_t t = 0; t + 1 < F; ++t) {
    float* row = o + t * hml::kDim;
    const Vec3* p = pos.frame(t);
    const Vec3* pn = pos.frame(t + 1);
    const Quat& r = q(t, 0);
    const Quat& rn = q(t + 1, 0);
    // Root: yaw velocity (half angle), xz velocity in the next frame's root frame, height.
    const Quat dr = qmul(rn, qinv(r));
    row[hml::kRootRotVel] = static_cast<float>(std::asin(std::clamp(dr[2], -1.0, 1.0)));
    const Vec3 v = qrot(rn, pn[0] - p[0]);
    row[hml::kRootLinVel] = static_cast<float>(v[0]);
    row[hml::kRootLinVel + 1] = static_cast<float>(v[2]);
    row[hml::kRootY] = static_cast<float>(p[0][1]);
    // Rotation-invariant positions: joints relative to the root in xz, facing +z.
    const Vec3 root_xz = xz(p[0]);
    for (int j = 1; j < J; ++j) put(row + hml::kRic + (j - 1) * 3, qrot(r, p[j] - root_xz));
    // 6D local rotations.
    for (int j = 1; j < J; ++j) {
      const Vec6 c = quat_to_cont6d(q(t, j));
      for (int k = 0; k < 6; ++k) row[hml::kRot + (j - 1) * 6 + k] = static_cast<float>(c[k]);
    }
    // Velocities in this frame's root frame.
    for (int j = 0; j < J; ++j) put(row + hml::kVel + j * 3, qrot(r, pn[j] - p[j]));
    // Foot contacts: squared displacement below the threshold.
    const int feet[4] = {hml::kFootLeft[0], hml::kFootLeft[1], hml::kFootRight[0], hml::kFootRight[1]};
    for (int k = 0; k < 4; ++k)
      row[hml::kFeet + k] = (pn[feet[k]] - p[feet[k]]).squaredNorm() < options.feet_threshold ? 1.0f : 0.0f;
  }
  return out;
}

Tensor joints_to_features(const Tensor& joints, const FeatureOptions& options) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(1) == hml::kJoints && joints.size(2) == 3,
            "joints_to_features: joints must have shape (F, 22, 3), got {}",
            joints.defined() ? joints.shape() : Shape{});
  return joints_to_features(positions_from_tensor(joints, "joints_to_features"), options);
}

namespace {

// Root rotation (yaw quaternions, (cos a, 0, sin a, 0)) and position per frame of one clip's
// features (F, 263) at `d`, as recover_root_rot_pos.
void recover_root(const float* d, int64_t F, std::vector<Quat>& rot, std::vector<Vec3>& pos) {
  rot.assign(static_cast<size_t>(F), quat_identity());
  pos.assign(static_cast<size_t>(F), Vec3::Zero());
  double ang = 0;
  Vec3 acc = Vec3::Zero();
  for (int64_t t = 0; t < F; ++t) {
    const float* row = d + t * hml::kDim;
    if (t > 0) ang += d[(t - 1) * hml::kDim + hml::kRootRotVel];
    const Quat r(std::cos(ang), 0.0, std::sin(ang), 0.0);
    rot[static_cast<size_t>(t)] = r;
    if (t > 0) {
      const float* prev = d + (t - 1) * hml::kDim;
      acc += qrot(qinv(r), Vec3(prev[hml::kRootLinVel], 0.0, prev[hml::kRootLinVel + 1]));
    }
    pos[static_cast<size_t>(t)] = Vec3(acc[0], row[hml::kRootY], acc[2]);
  }
}

void check_features(const Tensor& f, const char* op) {
  M23_CHECK(f.defined() && (f.ndim() == 2 || f.ndim() == 3) && f.size(-1) == hml::kDim,
            "{}: features must have shape (F, 263) or (B, F, 263), got {}", op,
            f.defined() ? f.shape() : Shape{});
}

}  // namespace

Tensor recover_from_ric(const Tensor& features) {
  check_features(features, "recover_from_ric");
  const Tensor c = features.detach().contiguous();
  const int64_t F = c.size(-2), B = c.ndim() == 3 ? c.size(0) : 1;
  constexpr int J = hml::kJoints;
  Tensor out = c.ndim() == 3 ? Tensor::empty({B, F, J, 3}) : Tensor::empty({F, J, 3});
  std::vector<Quat> rot;
  std::vector<Vec3> root;
  for (int64_t b = 0; b < B; ++b) {
    const float* d = c.data() + b * F * hml::kDim;
    float* o = out.data() + b * F * J * 3;
    recover_root(d, F, rot, root);
    for (int64_t t = 0; t < F; ++t) {
      const float* row = d + t * hml::kDim;
      const Quat inv = qinv(rot[static_cast<size_t>(t)]);
      const Vec3& r = root[static_cast<size_t>(t)];
      float* ot = o + t * J * 3;
      for (int k = 0; k < 3; ++k) ot[k] = static_cast<float>(r[k]);
      for (int j = 1; j < J; ++j) {
        const float* ric = row + hml::kRic + (j - 1) * 3;
        const Vec3 p = qrot(inv, Vec3(ric[0], ric[1], ric[2])) + xz(r);
        for (int k = 0; k < 3; ++k) ot[j * 3 + k] = static_cast<float>(p[k]);
      }
    }
  }
  return out;
}

Tensor recover_from_rot(const Tensor& features, const std::vector<Vec3>& offsets) {
  check_features(features, "recover_from_rot");
  M23_CHECK(features.ndim() == 2, "recover_from_rot: features must have shape (F, 263), got {}",
            features.shape());
  const Skeleton& skel = smpl22();
  M23_CHECK(static_cast<int>(offsets.size()) == skel.num_joints(),
            "recover_from_rot: {} offsets for {} joints", offsets.size(), skel.num_joints());
  const Tensor c = features.detach().contiguous();
  const int64_t F = c.size(0);
  constexpr int J = hml::kJoints;
  std::vector<Quat> rot;
  std::vector<Vec3> root;
  recover_root(c.data(), F, rot, root);
  Positions out(F, J, Vec3::Zero());
  std::vector<Mat3> local(J);
  for (int64_t t = 0; t < F; ++t) {
    const float* row = c.data() + t * hml::kDim;
    // As forward_kinematics_cont6d: matrices from the 6D values (Gram-Schmidt), root from r(t).
    local[0] = cont6d_to_matrix(quat_to_cont6d(rot[static_cast<size_t>(t)]));
    for (int j = 1; j < J; ++j) {
      Vec6 v;
      for (int k = 0; k < 6; ++k) v[k] = row[hml::kRot + (j - 1) * 6 + k];
      local[static_cast<size_t>(j)] = cont6d_to_matrix(v);
    }
    Vec3* p = out.frame(t);
    p[0] = root[static_cast<size_t>(t)];
    for (const auto& chain : skel.chains) {
      Mat3 R = local[0];
      for (size_t k = 1; k < chain.size(); ++k) {
        const int j = chain[k];
        R = R * local[static_cast<size_t>(j)];
        p[j] = R * offsets[static_cast<size_t>(j)] + p[chain[k - 1]];
      }
    }
  }
  return to_tensor(out);
}

}  // namespace m23::geometry
