#pragma once
// From V views back to 3D (../shared/SPEC.md §5): triangulation, recovery of the global motion from
// the next-root offsets, height normalisation, and triangulate-then-re-project (the building block
// of the MAS consistency step, SPEC §7).
//
// Dimension letters: V views, N points (any leading shape, flattened), F frames.
//
// Orthographic cameras: per point, least squares on the 2V stacked rows r_k . X + t_k = x_k
// (k = camera x, y; x_k = (pixel - c) / f) — a 2V x 3 system solved through its 3x3 normal
// equations, not a homogeneous DLT. Perspective cameras: the DLT, rows x_k P_2 - P_k of the
// normalised image coordinates and P = [R_w2c | t]; the solution is the right singular vector of
// the smallest singular value, computed as the smallest eigenvector of A^T A by inverse iteration
// (checked, with Eigen's eigensolver as the fallback) — the same vector an SVD gives, tested
// against JacobiSVD. Both batched over points with OpenMP; the result does not depend on the
// thread count (every point is solved on its own).
//
// Confidence weights w (V, N) >= 0 multiply each view's two rows (so a view's squared residual
// counts w^2); w = 0 drops the view for that point.
//
// Errors (m23::Error, naming the problem and the point): fewer than 2 cameras; cameras that cannot
// determine a point (orthographic: parallel viewing directions, e.g. coincident cameras;
// perspective: one shared camera centre); fewer than 2 views with weight > 0 for a point; NaN or
// infinite input; a perspective solution at infinity.
#include <string_view>
#include <vector>

#include "geometry/camera.h"
#include "tensor/tensor.h"

namespace m23::geometry {

inline constexpr double kNeutralHeight = 1.6787;  // SMPL neutral, beta = 0 (the published code)
inline constexpr double kMaxHeightScale = 5.0;

// kp (V, ..., 2) pixel coordinates in `cameras` -> (..., 3) world points. weights: undefined, or
// (V, ...) matching kp without its last dim.
Tensor triangulate(const Tensor& kp, const std::vector<Camera>& cameras, Projection projection,
                   const Tensor& weights = Tensor());

// triangulate, then project_points: (V, ..., 2) -> (V, ..., 2), the views made consistent.
Tensor triangulate_reproject(const Tensor& kp, const std::vector<Camera>& cameras, Projection projection,
                             const Tensor& weights = Tensor());

// local (F, 23, 3): point 0 the root (about zero), 1..21 root-relative joints, 22 the next-root
// offset -> joints (F, 22, 3) with root[0] = origin: every point of frame t >= 1 is moved by the sum
// of the next-root offsets of frames 0..t-1 (the published code's
// localmotion_withnr_to_globalmotion), then by origin.
Tensor local_to_global(const Tensor& local, const Eigen::Vector3d& origin = Eigen::Vector3d::Zero());

// Height normalisation (SPEC §5) of the triangulated local motion, before the root is integrated:
//   Frame (the published code): per frame, height = mean of the two leg chains 0-1-4-7-10 and
//     0-2-5-8-11 plus the spine 0-3-6-9-12-15 (sums of bone lengths), scale = clamp(1.6787 /
//     (height + 1e-9), 0, 5), every point of the frame (its next-root offset too) multiplied by it.
//     A badly triangulated frame (legs folded to a point) gets a scale of up to 5, and so does its
//     next-root offset: the root jumps.
//   Clip: one scale for the whole clip, the median of the per-frame scales (the mean of the two
//     middle ones for an even count): a few bad frames do not move it, and no frame's offset is
//     blown up on its own.
//   None: the triangulated scale is kept.
enum class HeightNorm { None, Frame, Clip };
HeightNorm height_norm(std::string_view name);  // "none", "frame" or "clip"
const char* height_norm_name(HeightNorm h);

// points (F, P >= 16, 3) -> the scale per frame (F; all equal for Clip, 1 for None) and the scaled
// points.
struct HeightNormalized {
  Tensor points;  // (F, P, 3)
  Tensor scale;   // (F)
};
HeightNormalized height_normalize(const Tensor& points, HeightNorm mode = HeightNorm::Frame);

// A floor for the integrated root height, which the next-root offsets' y components let drift
// (the shipped model's walk sinks 1.6 m in 4 s):
//   None (the published code): the integrated root is kept.
//   Envelope: joints (F, 22, 3), y up. Let m(t) be the lowest joint's height of frame t. The floor
//     estimate is a slowly varying lower envelope of m: a least-squares line L(t) through m, plus
//     the morphological opening (running minimum, then running maximum, each over the frames
//     within `window` / 2 of t) of m - L, smoothed by a centred moving average over window / 4
//     frames each side (shrunk at the ends). Within window / 2 of an end, where the opening's
//     windows are cut off, it is replaced by the least-squares parabola through its next `window`
//     frames inwards, or by m - L where that is lower (clips of at least 2 windows), so a curved
//     drift is followed up to the ends; a clip that starts (ends) more than 2 cm above that floor
//     for `window` frames or more is taken as drift there and those frames are put on the floor. Every joint
//     of frame t is moved down by that floor, so the lower envelope lands on y = 0. An opening
//     keeps a linear drift exactly (the line) and removes every upward excursion narrower than the
//     window: a jump's airborne ~0.3 s stays airborne with a window of 0.5 s, while a drift is taken
//     out. Limits: motions off the floor for longer than the window (a long flight, stairs, a
//     climb) are pulled down to it; a jump within window / 2 of a clip's end tilts the end line.
enum class FloorMode { None, Envelope };
FloorMode floor_mode(std::string_view name);  // "none" or "envelope"
const char* floor_mode_name(FloorMode f);
inline constexpr int kFloorWindow = 15;  // frames: 0.5 s at the model's 30 fps, the longest airtime kept

// Chirality. A body recovered from views can come out as its mirror image — left and right swapped,
// the hips and shoulders facing back while the toes point ahead — because one orthographic view
// cannot tell a body from its mirror image seen from behind, and a 2D model that gets front and
// back wrong draws views of exactly that body. mirrored_share(joints (F, 22, 3), y up): the share of
// frames whose facing, cross(up, (r_hip − l_hip) + (r_shoulder − l_shoulder)) in xz, is more than
// 120° from the feet's direction (l_toes − l_ankle) + (r_toes − r_ankle) (frames where either is
// shorter than 1 mm are not counted; 0 when none is): eval/physics.h's `mirrored`.
// Chirality::Feet: a clip with mirrored_share > 1/2 is reflected (x -> −x in every frame), which
// makes it a proper body going where its feet point and keeps every joint's label: the views' right
// hand stays the right hand, a turn towards the body's left stays one (swapping the left/right
// labels instead would make the mirror motion: the wave of the right hand one of the left). The
// reflection is undone by no rotation, and HumanML3D's placement then turns the clip to face +z.
// None keeps the joints.
enum class Chirality { Feet, None };
Chirality chirality(std::string_view name);  // "feet" or "none"
const char* chirality_name(Chirality c);
struct MirroredFrames {
  int64_t oriented = 0;  // frames where both directions are at least 1 mm long
  int64_t mirrored = 0;  // of those, the mirror-image ones
  double share() const {
    return oriented > 0 ? static_cast<double>(mirrored) / static_cast<double>(oriented) : 0.0;
  }
};
MirroredFrames mirrored_frames(const Tensor& joints);
double mirrored_share(const Tensor& joints);  // mirrored_frames(joints).share()
// `swapped` (optional) tells whether the clip was reflected.
Tensor fix_chirality(const Tensor& joints, bool* swapped = nullptr);

// The Envelope floor of joints (F, 22, 3) -> (F) (see above), and the joints moved onto it.
Tensor floor_envelope(const Tensor& joints, int window = kFloorWindow);
Tensor put_on_floor_envelope(const Tensor& joints, int window = kFloorWindow);

// The inverse of local_motion_2d + the global recovery: x (V, F, 22, 2), normalised local motion
// with next root, in cameras that follow the root -> joints (F, 22, 3). Prepends the zero root,
// undoes the normalisation with box_size S (pixels = x S / 2 + c; S <= 0 means unknown, allowed
// for orthographic cameras only, where it is taken as 2 f so that x is read as camera x, y as the
// published sampler does — the scale then comes from height normalisation), triangulates each
// point, height-normalises as `height_norm` says (before the root is accumulated, as the published
// sampler does), then local_to_global with `origin`, then the floor rule (Envelope: the lower
// envelope at y = 0, origin's y no longer holds).
struct RecoverOptions {
  double box_size = 0.0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  HeightNorm height_norm = HeightNorm::None;
  FloorMode floor = FloorMode::None;
  int floor_window = kFloorWindow;  // frames
  Tensor weights;                   // undefined, or (V, F, 22) confidences of the 22 local points
};
Tensor recover_joints(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                      const RecoverOptions& opt = {});

// The MAS consistency block on normalised local motion: x (V, F, 22, 2) -> (V, F, 22, 2), triangulated
// with a zero root and re-projected, normalised with the same box S (S <= 0 as in recover_joints).
Tensor consistent_local_motion(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                               double box_size, const Tensor& weights = Tensor());

// How far V >= 2 views of local motion x (V, F, 22, 2) are from being views of one 3D motion: the RMS
// over views, frames and the 22 points of |consistent_local_motion(x) − x| over the RMS of |x| (the
// points' distance from the root in the views). Dimensionless: 0 (to rounding) for the views of
// one motion; Gaussian noise of 1% (4%) of the box per coordinate gives about 0.023 (0.091), one
// of 4 views taken from the same walk a second later 0.06 (tests/test_geometry_triangulation.cpp).
// Errors as consistent_local_motion's; x all zeros gives 0.
double view_disagreement(const Tensor& x, const std::vector<Camera>& cameras, Projection projection,
                         double box_size = 0.0);

}  // namespace m23::geometry
