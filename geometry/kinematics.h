#pragma once
// Forward and inverse kinematics on a chain skeleton, as HumanML3D's common/skeleton.py does them.
//
// Local rotations (F, J, 4) in HumanML3D's convention: joint 0 holds the root rotation R0 (a yaw
// that turns the body's facing direction onto +z); along a chain [c0, c1, ..., cn] the global
// rotation is G(c_k) = R0 · q(c1) · ... · q(c_k) — every chain restarts from R0, also the arm
// chains that begin at spine3 — and joint c_k sits at p(c_{k-1}) + G(c_k) · offset(c_k).
// Inverse kinematics chooses q(c_k) so that G(c_k) is the shortest-arc rotation from the raw
// rest direction of bone c_k to its direction in the data (qbetween), so FK after IK with offsets
// of the data's own bone lengths reproduces the joints exactly, whatever the root rotation.
#include <array>
#include <vector>

#include "geometry/frame_array.h"
#include "geometry/skeleton.h"
#include "tensor/tensor.h"

namespace m23::geometry {

struct IkOptions {
  // The four joints that give the facing direction, read as HumanML3D's inverse_kinematics_np reads
  // them: across = (p[f1] − p[f0]) + (p[f2] − p[f3]), forward = normalize(y × across). HumanML3D
  // passes [2, 1, 17, 16] (right hip, left hip, right shoulder, left shoulder), so its hip term
  // points left and its shoulder term right: they partly cancel (SPEC §8), and we keep that.
  std::array<int, 4> face_joints = {2, 1, 17, 16};
  // Gaussian smoothing of the (unnormalised) forward vectors over time before normalising: sigma in
  // frames, 0 = none. HumanML3D's 6D rotations use 20 (scipy gaussian_filter1d, mode 'nearest',
  // truncate 4, so a radius of 80 frames).
  double smooth_sigma = 0.0;
  // HumanML3D sets frame 0's root rotation to the identity (after computing the others).
  bool identity_first_root = true;
};

// HumanML3D's face direction: (F) unit forward vectors from the `face` joints of every frame as
// IkOptions describes (sigma 0 = no smoothing).
std::vector<Vec3> facing_directions(const Positions& joints, const std::array<int, 4>& face, double sigma);

// scipy.ndimage.gaussian_filter1d(x, sigma, axis=0, mode='nearest', truncate): in place, over the
// sequence. sigma <= 0 leaves x unchanged.
void gaussian_filter_nearest(std::vector<Vec3>& x, double sigma, double truncate = 4.0);

// joints (F, J, 3) -> local rotations (F, J, 4) (HumanML3D's inverse_kinematics_np).
Rotations inverse_kinematics(const Positions& joints, const IkOptions& options = {},
                             const Skeleton& skeleton = smpl22());

// local (F, J, 4), root positions (F), bone offsets (J) -> joints (F, J, 3)
// (HumanML3D's forward_kinematics_np with do_root_R = True).
Positions forward_kinematics(const Rotations& local, const std::vector<Vec3>& root,
                             const std::vector<Vec3>& offsets, const Skeleton& skeleton = smpl22());

// Tensor forms (float32 in and out, double inside).
// joints (F, J, 3) -> (F, J, 4)
Tensor inverse_kinematics(const Tensor& joints, const IkOptions& options = {},
                          const Skeleton& skeleton = smpl22());
// local (F, J, 4), root (F, 3), offsets (J, 3) -> joints (F, J, 3)
Tensor forward_kinematics(const Tensor& local, const Tensor& root, const Tensor& offsets,
                          const Skeleton& skeleton = smpl22());

}  // namespace m23::geometry
