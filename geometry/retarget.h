#pragma once
// Retargeting an imported skeleton (its own joint names) to the SMPL-22 joints of HumanML3D, and
// HumanML3D's conventions for the result.
//
// A JointMap says, for every SMPL-22 joint (geometry/skeleton.h order), which joints of the
// source skeleton it is: one joint, or a weighted mean of several (e.g. SMPL's spine3 between the
// Bandai Chest and Neck). Maps: "bandai" (Bandai-Namco BVH, cm), "cmu" (= "hdm05": Acclaim ASF/AMC
// bone ends as read by geometry/amc.h, metres) and "smpl22" (the joints2bvh output, metres).
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/tensor.h"

namespace m23::geometry {

struct JointSource {
  std::string joint;  // a source joint name
  double weight = 1;  // the weights of one SMPL joint sum to 1
};

struct JointMap {
  std::string name;
  double metres_per_unit = 1;                     // scale of the source positions this map is meant for
  std::array<std::vector<JointSource>, 22> smpl;  // sources of each SMPL-22 joint
};

// The built-in maps by name ("bandai", "cmu", "hdm05", "smpl22"); unknown names are an error
// listing the known ones.
const JointMap& joint_map(std::string_view name);
std::vector<std::string> joint_map_names();
// The first built-in map whose source joints are all among `names`; an error naming `source` and
// the joints if none fits.
const JointMap& detect_joint_map(const std::vector<std::string>& names, std::string_view source);

// positions (F, J, 3) of a source skeleton whose joints are `names` (J) -> SMPL-22 joints
// (F, 22, 3), scaled by metres_per_unit. A map joint missing from `names` is an error naming the
// map, the joint and `source`.
Tensor map_to_smpl22(const Tensor& positions, const std::vector<std::string>& names, const JointMap& map,
                     double metres_per_unit, std::string_view source = "<positions>");

// HumanML3D's placement of a clip (its motion_representation step): y up is kept; the floor (the
// lowest y of any joint over the whole clip) moves to y = 0, frame 0's root to x = z = 0, and the
// clip turns about +y so that frame 0 faces +z (forward = y × ((r_hip − l_hip) + (r_sho − l_sho))).
// joints (F, 22, 3) -> (F, 22, 3).
Tensor to_humanml3d_convention(const Tensor& joints);

// Import in one call: map_to_smpl22 with the map's own scale, then to_humanml3d_convention.
Tensor retarget_to_smpl22(const Tensor& positions, const std::vector<std::string>& names, const JointMap& map,
                          std::string_view source = "<positions>");

}  // namespace m23::geometry
