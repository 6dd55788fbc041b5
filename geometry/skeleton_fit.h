#pragma once
// Fits SMPL-22 joints (F, 22, 3) — e.g. triangulated from generated views, whose bones stretch and
// shrink from frame to frame — to ONE skeleton with fixed bone lengths: the licence-free stand-in
// for the paper's SMPLify step. Joint order, parents and axes are HumanML3D's (geometry/skeleton.h;
// y up, metres).
//
// The fit, deterministic and closed-form (no iterations):
//  1. Bone lengths, one per bone for the clip: the median over frames of |p(j) − p(parent(j))|
//     (frames where the bone is degenerate, shorter than kMinBoneLength, are left out); with
//     `symmetric`, each left/right pair (hips, knees, ankles, feet, collars, shoulders, elbows,
//     wrists) gets the mean of its two medians. A bone that is degenerate in every frame gets
//     HumanML3D's reference length (humanml3d_reference_bone_lengths) × the clip's body scale (the
//     median over the other bones of median / reference; 1 if there are none).
//  2. Bone directions per frame: the unit vector parent -> joint. Where a bone is degenerate in a
//     frame, the direction of the nearest earlier frame where it is not (else the nearest later
//     one; else the skeleton's rest direction raw_offsets) — so no NaN ever comes out.
//  3. Temporal smoothing (smooth_sigma frames, 0 = none): the unit directions are filtered over
//     time with a Gaussian (scipy's gaussian_filter1d, mode 'nearest', truncate 4, as
//     gaussian_filter_nearest) and renormalised (where they cancel, the unsmoothed direction is
//     kept); the root translation of step 4 is filtered the same way.
//  4. Forward kinematics from the root with the fixed lengths: p(j) = p(parent) + length(j) · d(j).
//     The root is placed per frame by `anchor`: Pelvis keeps the input pelvis; Mean places it so
//     that the fitted joints' centroid is the input's (the least-squares rigid translation of the
//     frame, which spreads the length changes over the body instead of pushing them all to the
//     hands and feet).
//  5. keep_floor: one vertical shift for the whole clip so that the ground level — the median over
//     frames of the frame's lowest joint (the stance foot, robust to a few outlier frames, unlike
//     the clip's minimum) — is the input's (a floor at 0 stays at 0; shorter or longer legs do not
//     push the contacts into the floor or lift them off it).
// After the fit every bone has its length in every frame to rounding (1e-12 m in double).
//
// Errors (m23::Error naming fit_skeleton): joints not (F >= 1, 22, 3), non-finite values,
// smooth_sigma negative or not finite.
#include <array>
#include <vector>

#include "geometry/frame_array.h"
#include "tensor/tensor.h"

namespace m23::geometry {

// Bones shorter than this (metres) have no direction: step 2's fallback.
inline constexpr double kMinBoneLength = 1e-6;

struct SkeletonFitOptions {
  double smooth_sigma = 1.0;  // Gaussian sigma in frames over bone directions and root; 0 = none
  // Left/right bones get one length. Off by default: the shipped model's legs differ by a few cm,
  // and averaging them moved its walk's feet by 2.7 cm on average (0.24 cm unsymmetrised).
  bool symmetric = false;
  enum class Anchor { Pelvis, Mean } anchor = Anchor::Mean;
  bool keep_floor = true;
};

const char* anchor_name(SkeletonFitOptions::Anchor a);  // "pelvis", "mean"

struct SkeletonFit {
  Positions joints;                  // (F, 22) fitted, double
  std::vector<double> bone_lengths;  // (22) metres, root 0: the BVH offsets (SmplBvhOptions)
  // |fitted − input| over all frames and joints, and over the feet (ankles and feet: 7, 8, 10, 11).
  double mean_displacement = 0, max_displacement = 0;
  double mean_foot_displacement = 0, max_foot_displacement = 0;
  // The input's bone-length variation: the largest over bones of (max − min) / median, and of
  // std / median, over the frames where the bone is not degenerate.
  double input_length_range = 0, input_length_rel_std = 0;
  int64_t degenerate = 0;  // (frame, bone) pairs that used step 2's fallback direction
};

SkeletonFit fit_skeleton(const Positions& joints, const SkeletonFitOptions& options = {});
// Tensor form: joints (F, 22, 3) float32 (fit.joints is double; to_tensor gives the float32 form).
SkeletonFit fit_skeleton(const Tensor& joints, const SkeletonFitOptions& options = {});

// The largest over bones of (max − min) over frames of the bone's length, metres: 0 when every bone
// keeps its length (a check of a fit). joints must have 22 joints per frame.
double max_bone_length_range(const Positions& joints);

}  // namespace m23::geometry
