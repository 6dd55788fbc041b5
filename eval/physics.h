#pragma once
// Motion as physics sees it: foot skating, ground penetration and floating, jerk, bone-length
// variation and the first frame's feet height of SMPL-22 joint motions, reported by
// m23-eval beside the HumanML3D metrics.
//
// Input: joints (F, 22, 3) float32 (any strides) in metres, HumanML3D convention (y up, the floor
// is y = 0), sampled at `fps` frames per second; all arithmetic is in double. Joints follow the
// SMPL-22 order (kSmplParents); the feet are joints 7, 8 (ankles) and 10, 11 (toes).
//
// Per clip, with y_j(t) the height of joint j at frame t and m(t) = min_j y_j(t) the lowest joint:
//   skating          share of the F − 1 steps t -> t+1 in which some foot joint is in contact
//                    (y <= contact_height = 0.05 m at both t and t+1; below the floor counts) and
//                    slides: its horizontal (xz) speed |xz(t+1) − xz(t)|·fps > skate_speed
//                    = 0.5 m/s. Dimensionless, in [0, 1].
//   penetration      mean over frames of max(0, −m(t)): how far the lowest joint is below the
//                    floor, m.
//   floating         mean over frames of max(0, m(t)): how far the lowest joint is above the
//                    floor, m (penetration + floating = mean |m(t)|).
//   floating_share   share of frames with m(t) > float_height = 0.05 m. Dimensionless.
//   jerk             mean over joints and the F − 3 frames t of ‖x(t+3) − 3x(t+2) + 3x(t+1) − x(t)‖
//                    · fps³ (the third finite difference), m/s³. x = t³ (t in s) gives exactly 6.
//   bone_cv          per bone (the 21 parent-child pairs of kSmplParents) the coefficient of
//                    variation std/mean of its length over the clip (population std; a bone of
//                    length 0 in every frame counts as 0); the mean over the 21 bones.
//   bone_cv_max      the largest of the 21.
//   first_feet_height  min over the feet joints of y at frame 0, m (negative: below the floor).
//   backward         share of the moving frames in which the body travels backwards: frame t
//                    moves when the pelvis's horizontal speed over the next w = round(fps / 3)
//                    frames, |xz(t+w) − xz(t)|·fps / w, exceeds moving_speed = 0.25 m/s; it goes
//                    backwards when that displacement is more than 120° (cos < −0.5) from the
//                    body's facing, HumanML3D's forward: cross(up, (r_hip − l_hip) + (r_shoulder −
//                    l_shoulder)) in xz. 0 for a clip that does not move (moving = 0). Real walks
//                    and runs have 0, walking backwards 1: a motion model that walks backwards
//                    when asked to walk has lost the tie between the pose and the root.
//   mirrored         share of frames whose body is a mirror image: the facing above and the feet's
//                    pointing direction, (l_toes − l_ankle) + (r_toes − r_ankle) in xz, more than
//                    120° apart (frames where either is shorter than 1 mm are not counted). A body
//                    whose left and right are swapped (what an orthographic view cannot tell from
//                    the same body seen from behind) has its hips facing back while its toes point
//                    ahead; real motion has 0.
// Over a set of clips (aggregate_physics): skating, penetration, floating, floating_share, jerk,
// backward and mirrored are pooled over all frames (steps, frames, joint-frames, moving frames,
// counted frames) of all clips, so long clips weigh more;
// bone_cv and first_feet_height are means over clips, bone_cv_max the max over clips.
//
// Errors (m23::Error naming the function): joints not (F, 22, 3), F < 4 (jerk needs four frames),
// fps not finite and > 0, non-finite coordinates (naming the frame and joint), an empty set.
#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "tensor/tensor.h"

namespace m23::eval {

// The SMPL-22 kinematic tree: kSmplParents[j] is joint j's parent (−1 for the pelvis).
inline constexpr std::array<int, 22> kSmplParents = {-1, 0, 0, 0, 1,  2,  3,  4,  5,  6,  7,
                                                     8,  9, 9, 9, 12, 13, 14, 16, 17, 18, 19};
// Left ankle, right ankle, left toes, right toes.
inline constexpr std::array<int, 4> kFootJoints = {7, 8, 10, 11};

struct PhysicsOptions {
  double contact_height = 0.05;  // m: a foot joint at or below this height touches the floor
  double skate_speed = 0.5;      // m/s: a touching foot joint faster than this (xz) skates
  double float_height = 0.05;    // m: a lowest joint above this height floats
  double moving_speed = 0.25;    // m/s: a pelvis faster than this (xz, over 1/3 s) moves
};

// One clip's values (see above) and the counts that pool them over a set.
struct ClipPhysics {
  int64_t frames = 0;  // the clip's frames (aggregate_physics: all clips')
  double skating = 0, penetration = 0, floating = 0, floating_share = 0, jerk = 0;
  double bone_cv = 0, bone_cv_max = 0, first_feet_height = 0;
  double backward = 0;
  int64_t moving = 0;  // the moving frames `backward` is a share of
  double mirrored = 0;
  int64_t oriented = 0;  // the frames `mirrored` is a share of
};

// joints (F, 22, 3), F >= 4, at fps > 0.
ClipPhysics clip_physics(const Tensor& joints, double fps, const PhysicsOptions& options = {});

// The set's values (see above) from its clips' values; error on an empty set.
ClipPhysics aggregate_physics(std::span<const ClipPhysics> clips);
// clip_physics of every clip (each (F_i, 22, 3), all at `fps`), then aggregate_physics.
ClipPhysics set_physics(std::span<const Tensor> clips, double fps, const PhysicsOptions& options = {});

// The values under their results-table keys (eval/report.h kMetrics), in the table's order:
// skating, penetration, floating, floating_share, jerk, bone_cv, bone_cv_max, first_feet_height,
// backward, mirrored.
std::vector<std::pair<std::string_view, double>> physics_metrics(const ClipPhysics& p);

}  // namespace m23::eval
