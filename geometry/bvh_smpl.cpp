#include "geometry/bvh_smpl.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "geometry/frame_array.h"
#include "geometry/kinematics.h"
#include "geometry/retarget.h"
#include "geometry/skeleton.h"
#include "tensor/error.h"

namespace m23::geometry {
namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;

// R = Rz(a) · Ry(b) · Rx(c) -> (a, b, c) in degrees.
std::array<double, 3> euler_zyx(const Mat3& R) {
  const double s = std::clamp(-R(2, 0), -1.0, 1.0);
  const double b = std::asin(s);
  if (std::abs(s) > 1 - 1e-12) return {std::atan2(-R(0, 1), R(1, 1)) * kDeg, b * kDeg, 0.0};  // gimbal lock
  return {std::atan2(R(1, 0), R(0, 0)) * kDeg, b * kDeg, std::atan2(R(2, 1), R(2, 2)) * kDeg};
}

}  // namespace

Bvh smpl22_to_bvh(const Tensor& joints, const SmplBvhOptions& o) {
  M23_CHECK(std::isfinite(o.fps) && o.fps > 0, "smpl22_to_bvh: fps {} must be > 0", o.fps);
  M23_CHECK(std::isfinite(o.units_per_metre) && o.units_per_metre > 0,
            "smpl22_to_bvh: units_per_metre {} must be > 0", o.units_per_metre);
  const Positions P = positions_from_tensor(joints, "smpl22_to_bvh: joints");
  M23_CHECK(P.joints == 22 && P.frames >= 1, "smpl22_to_bvh: joints must be (F >= 1, 22, 3), got {}",
            joints.shape());
  for (const Vec3& v : P.data) M23_CHECK(v.allFinite(), "smpl22_to_bvh: joints are not all finite");
  const Skeleton& sk = smpl22();
  const int64_t F = P.frames;

  // Bone lengths (given, or the clip's means) -> offsets along the raw directions.
  std::vector<double> len(22, 0.0);
  if (!o.bone_lengths.empty()) {
    M23_CHECK(o.bone_lengths.size() == 22, "smpl22_to_bvh: bone_lengths has {} values, need 22",
              o.bone_lengths.size());
    for (size_t j = 1; j < 22; ++j)
      M23_CHECK(std::isfinite(o.bone_lengths[j]) && o.bone_lengths[j] >= 0,
                "smpl22_to_bvh: bone_lengths[{}] = {} must be finite and >= 0", j, o.bone_lengths[j]);
    len = o.bone_lengths;
    len[0] = 0;
  } else {
    for (int64_t f = 0; f < F; ++f) {
      const std::vector<double> l = sk.bone_lengths(P.frame(f));
      for (size_t j = 0; j < 22; ++j) len[j] += l[j] / static_cast<double>(F);
    }
  }
  // A body has bones: a skeleton whose bones are all (nearly) zero long, an all-zero array, has no
  // rotations to export.
  M23_CHECK(
      *std::max_element(len.begin() + 1, len.end()) > 1e-6,
      "smpl22_to_bvh: every bone is 0 m long (the joints all at one point, an all-zero array?): not a body");
  const std::vector<Vec3> offsets = sk.offsets_from_lengths(len);

  // Facing yaw per frame (right minus left hips and shoulders), and the joints turned to face +z.
  const std::vector<Vec3> fwd = facing_directions(P, {1, 2, 17, 16}, 0.0);
  std::vector<Quat> yaw(static_cast<size_t>(F));
  Positions canon = P;
  for (int64_t f = 0; f < F; ++f) {
    const Vec3& v = fwd[static_cast<size_t>(f)];
    yaw[static_cast<size_t>(f)] = v.allFinite() ? quat_about_y(std::atan2(v.x(), v.z())) : quat_identity();
    const Quat inv = qinv(yaw[static_cast<size_t>(f)]);
    for (int64_t j = 0; j < 22; ++j) canon(f, j) = qrot(inv, P(f, j));
  }
  IkOptions ik;
  ik.identity_first_root = false;
  const Rotations L = inverse_kinematics(canon, ik, sk);

  // Children per joint; the child whose bone sets a branching joint's rotation (spine3 -> neck;
  // the pelvis turns with the facing only).
  std::vector<std::vector<int>> children(22);
  for (int j = 1; j < 22; ++j) children[static_cast<size_t>(sk.parents[static_cast<size_t>(j)])].push_back(j);
  std::vector<int> main_child(22, -1);
  for (int j = 1; j < 22; ++j)
    if (children[static_cast<size_t>(j)].size() == 1)
      main_child[static_cast<size_t>(j)] = children[static_cast<size_t>(j)][0];
  main_child[9] = 12;
  std::vector<bool> translated(22, false);
  for (int j = 1; j < 22; ++j) {
    const int p = sk.parents[static_cast<size_t>(j)];
    translated[static_cast<size_t>(j)] = main_child[static_cast<size_t>(p)] != j;
  }

  // BVH joints depth first (children in index order), End Sites after the leaves.
  Bvh b;
  b.num_frames = F;
  b.frame_time = 1.0 / o.fps;
  std::vector<int> bvh_index(22, -1);
  const double u = o.units_per_metre;
  const auto add = [&](const auto& self, int j, int parent_bvh) -> void {
    BvhJoint bj;
    bj.name = sk.names[static_cast<size_t>(j)];
    bj.parent = parent_bvh;
    const Vec3 off = j == 0 ? Vec3(P(0, 0)) : offsets[static_cast<size_t>(j)];
    bj.offset = {off.x() * u, off.y() * u, off.z() * u};
    if (j == 0 || translated[static_cast<size_t>(j)])
      bj.channels = {BvhChannel::Xposition, BvhChannel::Yposition, BvhChannel::Zposition};
    bj.channels.insert(bj.channels.end(),
                       {BvhChannel::Zrotation, BvhChannel::Yrotation, BvhChannel::Xrotation});
    bj.first_channel = b.num_channels;
    b.num_channels += static_cast<int>(bj.channels.size());
    bvh_index[static_cast<size_t>(j)] = static_cast<int>(b.joints.size());
    b.joints.push_back(bj);
    const int me = bvh_index[static_cast<size_t>(j)];
    if (children[static_cast<size_t>(j)].empty()) {
      BvhJoint end;
      end.name = bj.name + "_End";
      end.parent = me;
      end.end_site = true;
      const Vec3 e = 0.5 * offsets[static_cast<size_t>(j)] * u;
      end.offset = {e.x(), e.y(), e.z()};
      b.joints.push_back(end);
    }
    for (int c : children[static_cast<size_t>(j)]) self(self, c, me);
  };
  add(add, 0, -1);

  // World rotations per frame, then the channel values.
  b.motion.assign(static_cast<size_t>(F) * static_cast<size_t>(b.num_channels), 0.0);
  std::vector<Mat3> W(22);
  std::vector<std::array<double, 3>> prev(22);
  for (int64_t f = 0; f < F; ++f) {
    // G(c): the shortest-arc world rotation of bone c in the canonical frame (along each chain,
    // G(c_k) = L(root) · L(c_1) ··· L(c_k)).
    std::vector<Quat> G(22, quat_identity());
    for (const auto& chain : sk.chains) {
      Quat R = L(f, 0);
      for (size_t k = 1; k < chain.size(); ++k) {
        R = qmul(R, L(f, chain[k]));
        G[static_cast<size_t>(chain[k])] = R;
      }
    }
    const Quat& Y = yaw[static_cast<size_t>(f)];
    for (int j = 0; j < 22; ++j) {
      const int c = main_child[static_cast<size_t>(j)];
      if (j == 0)
        W[0] = quat_to_matrix(Y);
      else if (c >= 0)
        W[static_cast<size_t>(j)] = quat_to_matrix(qmul(Y, G[static_cast<size_t>(c)]));
      else
        W[static_cast<size_t>(j)] = W[static_cast<size_t>(sk.parents[static_cast<size_t>(j)])];  // leaf
    }
    double* row = b.motion.data() + f * b.num_channels;
    for (int j = 0; j < 22; ++j) {
      const BvhJoint& bj = b.joints[static_cast<size_t>(bvh_index[static_cast<size_t>(j)])];
      const int p = sk.parents[static_cast<size_t>(j)];
      const Mat3 local =
          p < 0 ? W[0] : Mat3(W[static_cast<size_t>(p)].transpose() * W[static_cast<size_t>(j)]);
      int k = bj.first_channel;
      if (bj.channels.size() == 6) {
        const Vec3 t =
            p < 0 ? Vec3(P(f, 0)) : Vec3(W[static_cast<size_t>(p)].transpose() * (P(f, j) - P(f, p)));
        for (int a = 0; a < 3; ++a) row[k++] = t[a] * u;
      }
      std::array<double, 3> e = euler_zyx(local);
      if (f > 0)  // unwrap: the same rotation, the nearest angles to the previous frame's
        for (size_t a = 0; a < 3; ++a)
          e[a] += 360.0 * std::round((prev[static_cast<size_t>(j)][a] - e[a]) / 360.0);
      prev[static_cast<size_t>(j)] = e;
      for (size_t a = 0; a < 3; ++a) row[k++] = e[a];
    }
  }
  return b;
}

Tensor bvh_to_smpl22(const Bvh& bvh, double units_per_metre, std::string_view source) {
  M23_CHECK(std::isfinite(units_per_metre) && units_per_metre > 0,
            "bvh_to_smpl22: units_per_metre {} must be > 0", units_per_metre);
  return map_to_smpl22(bvh_world_positions(bvh), bvh.joint_names(), joint_map("smpl22"),
                       1.0 / units_per_metre, source);
}

}  // namespace m23::geometry
