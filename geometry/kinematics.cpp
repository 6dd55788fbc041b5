#include "geometry/kinematics.h"

#include <algorithm>
#include <cmath>

#include "tensor/error.h"

namespace m23::geometry {
namespace {

void check_joint(const Skeleton& s, int j, const char* what) {
  M23_CHECK(j >= 0 && j < s.num_joints(), "{}: joint index {} outside the skeleton's {} joints", what, j,
            s.num_joints());
}

}  // namespace

void gaussian_filter_nearest(std::vector<Vec3>& x, double sigma, double truncate) {
  if (!(sigma > 0) || x.empty()) return;
  const int r = static_cast<int>(truncate * sigma + 0.5);
  std::vector<double> w(static_cast<size_t>(2 * r + 1));
  double sum = 0;
  for (int k = -r; k <= r; ++k)
    sum += w[static_cast<size_t>(k + r)] = std::exp(-0.5 / (sigma * sigma) * k * k);
  for (double& v : w) v /= sum;
  const int64_t n = static_cast<int64_t>(x.size());
  std::vector<Vec3> out(x.size(), Vec3::Zero());
  for (int64_t i = 0; i < n; ++i) {
    Vec3 acc = Vec3::Zero();
    for (int k = -r; k <= r; ++k)
      acc += w[static_cast<size_t>(k + r)] * x[static_cast<size_t>(std::clamp<int64_t>(i + k, 0, n - 1))];
    out[static_cast<size_t>(i)] = acc;
  }
  x = std::move(out);
}

std::vector<Vec3> facing_directions(const Positions& joints, const std::array<int, 4>& face, double sigma) {
  for (int j : face)
    M23_CHECK(j >= 0 && j < joints.joints, "facing_directions: face joint {} outside the {} joints", j,
              joints.joints);
  std::vector<Vec3> fwd(static_cast<size_t>(joints.frames));
  for (int64_t f = 0; f < joints.frames; ++f) {
    const Vec3* p = joints.frame(f);
    const Vec3 across = ((p[face[1]] - p[face[0]]) + (p[face[2]] - p[face[3]])).normalized();
    fwd[static_cast<size_t>(f)] = Vec3::UnitY().cross(across);  // not normalised before smoothing
  }
  gaussian_filter_nearest(fwd, sigma);
  for (Vec3& v : fwd) v.normalize();
  return fwd;
}

Rotations inverse_kinematics(const Positions& joints, const IkOptions& options, const Skeleton& skeleton) {
  M23_CHECK(joints.joints == skeleton.num_joints(),
            "inverse_kinematics: {} joints per frame, the skeleton has {}", joints.joints,
            skeleton.num_joints());
  for (int j : options.face_joints) check_joint(skeleton, j, "inverse_kinematics: face joints");
  const std::vector<Vec3> fwd = facing_directions(joints, options.face_joints, options.smooth_sigma);
  Rotations q(joints.frames, joints.joints, quat_identity());
  for (int64_t f = 0; f < joints.frames; ++f) {
    const Quat root = (f == 0 && options.identity_first_root)
                          ? quat_identity()
                          : qbetween(fwd[static_cast<size_t>(f)], Vec3::UnitZ());
    const Vec3* p = joints.frame(f);
    Quat* out = q.frame(f);
    out[0] = root;
    for (const auto& chain : skeleton.chains) {
      Quat R = root;
      for (size_t k = 0; k + 1 < chain.size(); ++k) {
        const int a = chain[k], b = chain[k + 1];
        const Vec3 v = (p[b] - p[a]).normalized();
        const Quat rot_u_v = qbetween(skeleton.raw_offsets[static_cast<size_t>(b)], v);
        const Quat local = qmul(qinv(R), rot_u_v);
        out[b] = local;
        R = qmul(R, local);
      }
    }
  }
  return q;
}

Positions forward_kinematics(const Rotations& local, const std::vector<Vec3>& root,
                             const std::vector<Vec3>& offsets, const Skeleton& skeleton) {
  M23_CHECK(local.joints == skeleton.num_joints(),
            "forward_kinematics: {} rotations per frame, the skeleton has {}", local.joints,
            skeleton.num_joints());
  M23_CHECK(static_cast<int64_t>(root.size()) == local.frames,
            "forward_kinematics: {} root positions for {} frames", root.size(), local.frames);
  M23_CHECK(static_cast<int>(offsets.size()) == skeleton.num_joints(),
            "forward_kinematics: {} offsets for {} joints", offsets.size(), skeleton.num_joints());
  Positions out(local.frames, local.joints, Vec3::Zero());
  for (int64_t f = 0; f < local.frames; ++f) {
    const Quat* q = local.frame(f);
    Vec3* p = out.frame(f);
    p[0] = root[static_cast<size_t>(f)];
    for (const auto& chain : skeleton.chains) {
      Quat R = q[0];
      for (size_t k = 1; k < chain.size(); ++k) {
        const int j = chain[k];
        R = qmul(R, q[j]);
        p[j] = qrot(R, offsets[static_cast<size_t>(j)]) + p[chain[k - 1]];
      }
    }
  }
  return out;
}

Tensor inverse_kinematics(const Tensor& joints, const IkOptions& options, const Skeleton& skeleton) {
  return to_tensor(
      inverse_kinematics(positions_from_tensor(joints, "inverse_kinematics: joints"), options, skeleton));
}

Tensor forward_kinematics(const Tensor& local, const Tensor& root, const Tensor& offsets,
                          const Skeleton& skeleton) {
  const Rotations q = rotations_from_tensor(local, "forward_kinematics: local");
  M23_CHECK(root.defined() && root.ndim() == 2 && root.size(0) == q.frames && root.size(1) == 3,
            "forward_kinematics: root must have shape ({}, 3), got {}", q.frames,
            root.defined() ? root.shape() : Shape{});
  M23_CHECK(offsets.defined() && offsets.ndim() == 2 && offsets.size(1) == 3,
            "forward_kinematics: offsets must have shape (J, 3), got {}",
            offsets.defined() ? offsets.shape() : Shape{});
  const Tensor r = root.detach().contiguous(), o = offsets.detach().contiguous();
  std::vector<Vec3> rv(static_cast<size_t>(q.frames)), ov(static_cast<size_t>(o.size(0)));
  for (size_t i = 0; i < rv.size(); ++i)
    rv[i] = Vec3(r.data()[3 * i], r.data()[3 * i + 1], r.data()[3 * i + 2]);
  for (size_t i = 0; i < ov.size(); ++i)
    ov[i] = Vec3(o.data()[3 * i], o.data()[3 * i + 1], o.data()[3 * i + 2]);
  return to_tensor(forward_kinematics(q, rv, ov, skeleton));
}

}  // namespace m23::geometry
