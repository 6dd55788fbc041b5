#pragma once
// SMPL-22 motion (HumanML3D joints) as a BVH file that Blender and other tools import: the
// HumanML3D hierarchy with its joint names, offsets from the skeleton (raw directions × the
// clip's mean bone lengths), rotations by inverse kinematics (geometry/kinematics.h).
//
// Rotations: each frame is turned to face +z (its facing from hips and shoulders), HumanML3D's IK
// gives the shortest-arc rotation of every bone from its rest direction there, and the facing is
// turned back: so a joint's world rotation W(j) takes the rest direction of its child bone to the
// data's direction, and the pelvis turns with the facing. BVH channels hold the local rotations
// W(parent)⁻¹ · W(j) as "Zrotation Yrotation Xrotation" Euler angles (degrees, unwrapped over
// time). SMPL-22 joints are not rigid where the skeleton branches (the pelvis with the hips and
// spine1, spine3 with the collars), so those five children (left_hip, right_hip, spine1,
// left_collar, right_collar) also carry position channels; the BVH then reproduces the joints
// exactly when the bone lengths are constant over the clip; otherwise every joint that hangs from a
// fixed OFFSET (knees to feet, neck, head, shoulders to wrists) moves by the deviation of its bones
// from the offsets, summed along the chain (centimetres on triangulated joints whose bones vary by
// ~8%: fit them to one skeleton first, geometry/skeleton_fit.h, and pass its bone_lengths).
// End Sites continue the leaf bones (feet, head, wrists) by half their length.
#include <filesystem>
#include <vector>

#include "geometry/bvh.h"
#include "tensor/tensor.h"

namespace m23::geometry {

struct SmplBvhOptions {
  double fps = 20;             // frame time 1 / fps (HumanML3D's rate)
  double units_per_metre = 1;  // 100 writes centimetres
  // (22) bone lengths in metres for the OFFSETs (root ignored), e.g. SkeletonFit::bone_lengths;
  // empty = the clip's mean length per bone.
  std::vector<double> bone_lengths = {};
};

// joints (F >= 1, 22, 3), metres -> a Bvh (write it with write_bvh).
Bvh smpl22_to_bvh(const Tensor& joints, const SmplBvhOptions& options = {});

// The inverse for files of this layout (or any BVH whose joints carry the SMPL-22 names): world
// positions of the 22 named joints, (F, 22, 3), divided by units_per_metre.
Tensor bvh_to_smpl22(const Bvh& bvh, double units_per_metre = 1, std::string_view source = "<bvh>");

}  // namespace m23::geometry
