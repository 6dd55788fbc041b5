#include "geometry/skeleton.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "tensor/error.h"

namespace m23::geometry {

int Skeleton::index(std::string_view name) const {
  for (int i = 0; i < num_joints(); ++i)
    if (names[static_cast<size_t>(i)] == name) return i;
  throw Error(fmt::format("skeleton: unknown joint '{}' (known: {})", name, fmt::join(names, ", ")));
}

std::vector<double> Skeleton::bone_lengths(const Vec3* frame) const {
  std::vector<double> len(names.size(), 0.0);
  for (int i = 0; i < num_joints(); ++i) {
    const int p = parents[static_cast<size_t>(i)];
    if (p >= 0) len[static_cast<size_t>(i)] = (frame[i] - frame[p]).norm();
  }
  return len;
}

std::vector<Vec3> Skeleton::offsets_from_lengths(const std::vector<double>& lengths) const {
  M23_CHECK(lengths.size() == names.size(), "skeleton: {} bone lengths for {} joints", lengths.size(),
            names.size());
  std::vector<Vec3> off(names.size());
  for (size_t i = 0; i < names.size(); ++i) off[i] = raw_offsets[i] * (parents[i] >= 0 ? lengths[i] : 0.0);
  return off;
}

std::vector<Vec3> Skeleton::offsets_from_joints(const Vec3* frame) const {
  return offsets_from_lengths(bone_lengths(frame));
}

namespace {

Skeleton make_smpl22() {
  Skeleton s;
  s.names = {"pelvis",     "left_hip",    "right_hip",    "spine1",     "left_knee",     "right_knee",
             "spine2",     "left_ankle",  "right_ankle",  "spine3",     "left_foot",     "right_foot",
             "neck",       "left_collar", "right_collar", "head",       "left_shoulder", "right_shoulder",
             "left_elbow", "right_elbow", "left_wrist",   "right_wrist"};
  s.chains = {
      {0, 2, 5, 8, 11}, {0, 1, 4, 7, 10}, {0, 3, 6, 9, 12, 15}, {9, 14, 17, 19, 21}, {9, 13, 16, 18, 20}};
  // HumanML3D derives the parents from the chains.
  s.parents.assign(s.names.size(), 0);
  s.parents[0] = -1;
  for (const auto& c : s.chains)
    for (size_t k = 1; k < c.size(); ++k) s.parents[static_cast<size_t>(c[k])] = c[k - 1];
  // t2m_raw_offsets: the rest-pose direction of each bone (+x = the body's left, +y up, +z forward).
  const int raw[kSmpl22Joints][3] = {{0, 0, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, -1, 0},
                                     {0, 1, 0},  {0, -1, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, 1},  {0, 0, 1},
                                     {0, 1, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 0, 1}, {0, -1, 0}, {0, -1, 0},
                                     {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}};
  for (const auto& r : raw) s.raw_offsets.emplace_back(r[0], r[1], r[2]);
  return s;
}

}  // namespace

const Skeleton& smpl22() {
  static const Skeleton s = make_smpl22();
  return s;
}

const std::vector<double>& humanml3d_reference_bone_lengths() {
  static const std::vector<double> len = {
      0.0,        0.10307397, 0.10988336, 0.13156823, 0.39362319, 0.39018822, 0.14319022, 0.43243300,
      0.42564340, 0.05736474, 0.14338179, 0.14941905, 0.21936005, 0.13748679, 0.14338281, 0.10303921,
      0.13161396, 0.12298439, 0.25683990, 0.26309186, 0.26601182, 0.26987629};
  return len;
}

const std::vector<Vec3>& humanml3d_reference_offsets() {
  static const std::vector<Vec3> off = smpl22().offsets_from_lengths(humanml3d_reference_bone_lengths());
  return off;
}

std::vector<Vec3> offsets_from_joints(const Tensor& joints, int64_t frame, const Skeleton& skeleton) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(1) == skeleton.num_joints() &&
                joints.size(2) == 3,
            "offsets_from_joints: joints must have shape (F, {}, 3), got {}", skeleton.num_joints(),
            joints.defined() ? joints.shape() : Shape{});
  M23_CHECK(frame >= 0 && frame < joints.size(0), "offsets_from_joints: frame {} outside the {} frames",
            frame, joints.size(0));
  const Tensor f = joints.detach().select(0, frame).contiguous();
  std::vector<Vec3> p(static_cast<size_t>(skeleton.num_joints()));
  for (size_t j = 0; j < p.size(); ++j)
    p[j] = Vec3(f.data()[3 * j], f.data()[3 * j + 1], f.data()[3 * j + 2]);
  for (const Vec3& v : p)
    M23_CHECK(v.allFinite(), "offsets_from_joints: frame {} has non-finite positions", frame);
  return skeleton.offsets_from_joints(p.data());
}

}  // namespace m23::geometry
