#pragma once
// The 2D "local motion with next root" of Motion-2-to-3 (../shared/SPEC.md §1) and its
// normalisation (the published code's normalize_kp_2d with not_moving=True, multiview=True).
//
// Dimension letters: V views, F frames, P points. From joints (F, 22, 3) (SMPL-22 of HumanML3D,
// root = joint 0):
//   local_motion_3d:  (F, 23, 3)  point 0 = the root (zero), points 1..21 = joint - root[t],
//                     point 22 = next_root[t] - root[t], next_root[t] = root[t+1] (last repeated)
//   local_motion_2d:  (V, F, 22, 2) the 23 points projected into cameras looking at the origin
//                     (so the cameras follow the root: it lands on the principal point),
//                     normalised, and the constant root dropped: 21 joints + the next-root point =
//                     the model's 44 channels, in the order [j1.x, j1.y, ..., j21.y, nr.x, nr.y].
#include <cstdint>
#include <vector>

#include "geometry/camera.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::geometry {

inline constexpr int kJoints = 22;       // SMPL-22
inline constexpr int kLocalPoints = 22;  // 21 local joints + the next-root point
inline constexpr int kLocalChannels = 44;
inline constexpr double kBoxScaleFactor = 1.2;  // normalize_kp_2d's scaleFactor

// joints (F, 22, 3) -> (F, 23, 3) as described above. F >= 1; throws on other shapes.
Tensor local_motion_3d(const Tensor& joints);

struct NormalizedKeypoints {
  Tensor kp;  // (V, F, P, 2) = 2 (kp - centre[f]) / box_size
  double box_size =
      0.0;        // S = 1.2 * max over frames and axes of 2 |kp - centre| in the reference view (pixels)
  Tensor centre;  // (F, 2): point 0 of the reference view, per frame (pixels)
  int ref_view = 0;
};

// kp (V, F, P, 2) pixel coordinates with point 0 = the root -> normalised as normalize_kp_2d does:
// a root-centred square box per frame of the reference view, its size the maximum over the frames
// (not_moving), times 1.2, shared by all views (the reference view's box and centre apply to every
// view). Throws on a zero-size box (all points on the root) or non-finite input.
NormalizedKeypoints normalize_kp_2d(const Tensor& kp, int ref_view);
// The reference view drawn uniformly from `gen` (one draw), as the training data do.
NormalizedKeypoints normalize_kp_2d(const Tensor& kp, Generator& gen);
// The inverse for a known box: x (..., 2) -> x * S / 2 + (cx, cy).
Tensor denormalize_kp_2d(const Tensor& x, double box_size, double cx = kPrincipal, double cy = kPrincipal);

struct LocalMotion2D {
  Tensor x;               // (V, F, 22, 2), normalised, root dropped
  double box_size = 0.0;  // S of normalize_kp_2d, pixels
  int ref_view = 0;
};

// joints (F, 22, 3) -> the local motion in each camera. The cameras' targets are ignored: each is
// re-aimed at the origin (the root), which is what "the cameras follow the root" means.
LocalMotion2D local_motion_2d(const Tensor& joints, const std::vector<Camera>& cameras, Projection projection,
                              int ref_view);
LocalMotion2D local_motion_2d(const Tensor& joints, const std::vector<Camera>& cameras, Projection projection,
                              Generator& gen);

// Cameras re-aimed at the origin (what local_motion_2d projects with).
std::vector<Camera> root_following(const std::vector<Camera>& cameras);

}  // namespace m23::geometry
