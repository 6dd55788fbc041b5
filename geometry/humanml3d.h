#pragma once
// HumanML3D's 263-dim motion feature (Guo et al. 2022; motion_representation.py process_file and
// recover_from_ric), for SMPL-22 joints in metres, y up, 20 fps (SPEC §8).
//
// joints (F, 22, 3) -> features (F − 1, 263), row t describing frame t:
//   [0]        root yaw velocity: arcsin of the y part of r(t+1)·r(t)⁻¹ (half the yaw change)
//   [1:3]      root xz velocity p0(t+1) − p0(t), rotated by r(t+1)
//   [3]        root height
//   [4:67]     joints 1..21 relative to the root in xz, rotated by r(t) (ric)
//   [67:193]   joints 1..21 local rotations in 6D (inverse kinematics with the smoothed facing)
//   [193:259]  joints 0..21 velocities p(t+1) − p(t), rotated by r(t)
//   [259:263]  foot contacts of joints 7, 10 (left), 8, 11 (right): squared displacement < 0.002
// where r(t) is the root rotation from inverse kinematics with smooth_sigma 20 and r(0) = identity.
// Before that the clip is rescaled to the reference skeleton (uniform_skeleton), put on the floor
// (minimum height over the whole clip), moved to xz = 0 at frame 0 and turned to face +z at frame 0.
//
// Kept as HumanML3D has them, because published features and statistics depend on them (SPEC §8):
//   - inverse kinematics reads the face joints [2, 1, 17, 16] with the hip pair reversed;
//   - r(0) is the identity, so row 0's yaw velocity jumps to the smoothed facing of frame 1;
//   - the facing filter pads with the edge values, so the last ~80 rows depend on where the clip ends;
//   - r(t) = qbetween(facing, +z) has w >= 0, so it changes sign where the facing passes through −z:
//     the yaw velocity of that one row has the wrong sign (HumanML3D does not qfix this path), and
//     recover_* turn the rest of the clip by twice that frame's yaw change. Clips turning less
//     than 180° away from their first frame are unaffected.
// Double precision throughout (HumanML3D mixes float32 and float64); on the reference sample this
// reproduces the published features to 8e-6 on rows 0–89 (tests/test_geometry_humanml3d.cpp).
#include <array>
#include <vector>

#include "geometry/frame_array.h"
#include "geometry/kinematics.h"
#include "tensor/tensor.h"

namespace m23::geometry {

// Column offsets of the blocks of the feature vector (22 joints).
namespace hml {
inline constexpr int kJoints = 22;
inline constexpr int kRootRotVel = 0;                  // 1
inline constexpr int kRootLinVel = 1;                  // 2 (x, z)
inline constexpr int kRootY = 3;                       // 1
inline constexpr int kRic = 4;                         // 21 × 3
inline constexpr int kRot = kRic + (kJoints - 1) * 3;  // 67: 21 × 6
inline constexpr int kVel = kRot + (kJoints - 1) * 6;  // 193: 22 × 3
inline constexpr int kFeet = kVel + kJoints * 3;       // 259: 4
inline constexpr int kDim = kFeet + 4;                 // 263
// process_file's constants.
inline constexpr double kFeetThreshold = 0.002;  // squared displacement per frame, m²
inline constexpr double kFacingSigma = 20.0;     // frames, for the 6D rotations' facing direction
inline constexpr int kLegJoints[2] = {5, 8};     // l_idx1, l_idx2: the bones whose length sets the scale
inline constexpr int kFootLeft[2] = {7, 10};
inline constexpr int kFootRight[2] = {8, 11};
// process_file's (r_hip, l_hip, r_shoulder, l_shoulder); inverse kinematics reads the same four
// indices with the hip pair the other way round (see IkOptions::face_joints).
inline constexpr std::array<int, 4> kFaceJoints = {2, 1, 17, 16};
}  // namespace hml

struct FeatureOptions {
  double feet_threshold = hml::kFeetThreshold;
  double facing_sigma = hml::kFacingSigma;
  // Rescale to these bone offsets first (HumanML3D's uniform_skeleton); empty = keep the clip's own.
  std::vector<Vec3> target_offsets = humanml3d_reference_offsets();
};

// ---- the steps of process_file (positions (F, 22, 3), double) ----
// uniform_skeleton: scale the root trajectory by the ratio of leg lengths (bones 5 and 8 at frame
// 0), then FK of the clip's own IK rotations with `target_offsets`.
Positions uniform_skeleton(const Positions& joints, const std::vector<Vec3>& target_offsets);
// Subtract the minimum y over all frames and joints.
void put_on_floor(Positions& joints);
// Move the root of frame 0 to xz = 0 and rotate about y so that frame 0 faces +z (hips and
// shoulders as process_file reads them).
void align_first_frame(Positions& joints);

// The full pipeline: joints (F, 22, 3) -> features (F − 1, 263) float32 (computed in double).
// Needs F >= 2 and finite values (m23::Error otherwise, naming the frame and joint).
Tensor joints_to_features(const Positions& joints, const FeatureOptions& options = {});
Tensor joints_to_features(const Tensor& joints, const FeatureOptions& options = {});

// recover_from_ric: features (F, 263) or (B, F, 263) -> joints (F, 22, 3) or (B, F, 22, 3), from
// the integrated root yaw and xz velocities, the root height and the ric positions.
Tensor recover_from_ric(const Tensor& features);
// recover_from_rot: the same root, then forward kinematics of the 6D rotations with bone `offsets`
// (default: the reference skeleton). features (F, 263) -> (F, 22, 3).
Tensor recover_from_rot(const Tensor& features,
                        const std::vector<Vec3>& offsets = humanml3d_reference_offsets());

}  // namespace m23::geometry
