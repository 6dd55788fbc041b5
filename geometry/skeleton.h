#pragma once
// The SMPL 22-joint skeleton of HumanML3D (paramUtil.py's t2m_kinematic_chain and t2m_raw_offsets),
// joint lookup by name, and bone offsets measured from joint positions (HumanML3D's
// Skeleton.get_offsets_joints).
//
// Joint order (SPEC §1):
//    0 pelvis        1 left_hip        2 right_hip        3 spine1        4 left_knee
//    5 right_knee    6 spine2          7 left_ankle       8 right_ankle   9 spine3
//   10 left_foot    11 right_foot     12 neck            13 left_collar  14 right_collar
//   15 head         16 left_shoulder  17 right_shoulder  18 left_elbow   19 right_elbow
//   20 left_wrist   21 right_wrist
// Kinematic chains: [0,2,5,8,11] [0,1,4,7,10] [0,3,6,9,12,15] [9,14,17,19,21] [9,13,16,18,20]
// (right leg, left leg, spine, right arm, left arm). Forward and inverse kinematics walk the chains
// in this order, so a chain's first joint is always placed before the chain that starts from it.
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/rotation.h"
#include "tensor/tensor.h"

namespace m23::geometry {

struct Skeleton {
  std::vector<std::string> names;        // (J)
  std::vector<int> parents;              // (J), -1 for the root
  std::vector<std::vector<int>> chains;  // each starts at an already placed joint
  std::vector<Vec3> raw_offsets;         // (J) unit rest-pose bone directions (root: zero)

  int num_joints() const { return static_cast<int>(names.size()); }
  // Index of a joint by name; throws m23::Error naming the unknown name and the known ones.
  int index(std::string_view name) const;
  // Bone length |joint_i − joint_parent(i)| per joint of one frame (root: 0). frame is (J) positions.
  std::vector<double> bone_lengths(const Vec3* frame) const;
  // raw_offsets[i] · bone length of one frame: the offsets HumanML3D's get_offsets_joints returns.
  std::vector<Vec3> offsets_from_joints(const Vec3* frame) const;
  // raw_offsets[i] · lengths[i].
  std::vector<Vec3> offsets_from_lengths(const std::vector<double>& lengths) const;
};

inline constexpr int kSmpl22Joints = 22;

// The HumanML3D skeleton (names, parents, chains, raw offsets).
const Skeleton& smpl22();

// Bone lengths in metres of HumanML3D's target skeleton (clip 000021, frame 0), to which
// uniform_skeleton rescales every clip; index = joint (root 0). Measured on
// ../shared/data/humanml3d_sample: its joints were rescaled to these lengths and then moved only
// rigidly, so its bone lengths are them (constant over the 170 frames to 2.5e-7 std).
const std::vector<double>& humanml3d_reference_bone_lengths();
// smpl22().offsets_from_lengths(humanml3d_reference_bone_lengths()): HumanML3D's tgt_offsets.
const std::vector<Vec3>& humanml3d_reference_offsets();

// The offsets of one frame of a joints array (F, J, 3), as HumanML3D measures its target skeleton
// (tgt_skel.get_offsets_joints(joints[0])): e.g. from HumanML3D's own joints/000021.npy, for
// FeatureOptions::target_offsets.
std::vector<Vec3> offsets_from_joints(const Tensor& joints, int64_t frame = 0,
                                      const Skeleton& skeleton = smpl22());

}  // namespace m23::geometry
