#pragma once
// Would a person accept this motion as the action it was asked for? Pose tests of SMPL-22 joint
// motions for the actions a 3D model can only have learnt from 2D video (Penn Action's), and the
// gait measures of a walk (speed, step length, cadence). m23-eval --pose-test / --gait run them on
// sampled motions (.npy); experiments/REPORT.md gives the share of samples passing.
//
// Input: joints (F, 22, 3) in metres, HumanML3D convention (y up, the floor at y = 0), at `fps`,
// SMPL-22 order (eval/physics.h kSmplParents). Scale: H, the skeleton's standing height, from its
// bones, so it does not depend on the pose: the median over frames of the left leg (hip-knee-ankle)
// plus the pelvis-to-head chain (0-3-6-9-12-15) plus 0.18 m (the ankle above the sole and the
// crown above the head joint); 1.6-1.8 m for an adult. Derived per frame:
//   up          the trunk, neck (12) − pelvis (0);
//   elevation   the trunk's angle above the horizontal plane, degrees (90: upright);
//   front       cross(left, up) with left = l_shoulder (16) − r_shoulder (17): the chest's normal
//               (+z for a person standing facing +z; y < 0: face down, y > 0: face up);
//   spread      the ankles' (7, 8) horizontal distance;
//   wrists      l_wrist 20, r_wrist 21; head 15; shoulders 16, 17 (their mean height).
// A "phase" is a run of at least 2 consecutive frames in one state.
//
// The tests (each returns pass/fail and the figures it decided on):
//   jumping_jacks  open frames (both wrists above the head, spread > 0.25 H) and closed frames
//                  (both wrists below the shoulders, spread < 0.18 H) alternate: the phases
//                  contain open, closed, open in that order, and each open phase begins at most
//                  2 s after the one before (a rhythm, not one wide overhead stance and another).
//   squat          the pelvis drops by >= 0.25 H below an earlier frame and rises by >= 0.25 H
//                  after its lowest frame, where the trunk is still up (neck >= 0.15 H above the
//                  pelvis) and a foot is on the floor (an ankle below 0.15 m): not lying down.
//   pushup         the body near horizontal (ankles' midpoint -> neck less than 30° from the
//                  horizontal) and face down (front.y < −0.5·|front|) in >= 60% of frames, and the
//                  neck moves down by >= 0.06 H and up again by >= 0.06 H (about 10 cm) in those.
//   situp          the pelvis low (below 0.25 H) in >= 60% of frames, and the trunk lies (elevation
//                  < 30°, face up: front.y > 0.5·|front|), rises (elevation > 55°) and lies again,
//                  or rises, lies and rises.
//   golf_swing     the hands together (wrists closer than 0.15 H) in >= 60% of frames, the feet
//                  planted (each ankle's horizontal travel from frame 0 below 0.2 H), and the hands'
//                  midpoint goes from below the pelvis to above the shoulders and back below the
//                  pelvis (address, backswing, impact).
//   tennis_serve   a wrist reaches >= 0.25 H above the head with the other wrist >= 0.15 H lower
//                  (the hit; raising both hands is not a serve) and falls below the shoulders
//                  within 0.5 s (the swing through, faster than lowering a raised hand), and the
//                  other wrist is above the shoulders within the 2 s before the hit (the toss).
// Errors (m23::Error naming the function): joints not (F, 22, 3), F < 4, fps not finite and > 0,
// non-finite coordinates, an unknown test name (listing the known ones).
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/tensor.h"

namespace m23::eval {

enum class PoseTest : uint8_t { JumpingJacks, Squat, PushUp, SitUp, GolfSwing, TennisServe };

// "jumping_jacks", "squat", "pushup", "situp", "golf_swing", "tennis_serve" (Penn Action's action
// strings); unknown names are an error listing these.
PoseTest pose_test(std::string_view name);
const char* pose_test_name(PoseTest test);
const std::vector<std::string>& pose_test_names();

struct PoseCheck {
  bool pass = false;
  std::string figures;  // what the test measured, e.g. "open 3 phases, closed 2, sequence OCOC"
};

// The skeleton's standing height H (see above), metres.
double standing_height(const Tensor& joints);

PoseCheck check_pose(PoseTest test, const Tensor& joints, double fps);

// A walk as a gait analysis sees it. steps: the sign changes (with 0.05 m hysteresis) of which
// ankle is ahead along the direction of travel (pelvis, frame 0 -> last); speed: the pelvis's
// horizontal displacement / duration (m/s); step_length: that displacement / steps (m, 0 without
// steps); cadence: steps per minute.
struct Gait {
  double speed = 0, step_length = 0, cadence = 0;
  int64_t steps = 0;
};
Gait measure_gait(const Tensor& joints, double fps);

}  // namespace m23::eval
