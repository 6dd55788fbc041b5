#pragma once
// A procedural motion generator: synthetic but physically sane clips of 16 motion families on the
// SMPL-22 skeleton, with captions, so that the whole pipeline (training a small model, the tests)
// runs without any dataset. It is NOT motion capture: the motions are hand-designed kinematic
// models (footstep planning, analytic leg IK, ballistic flight), plausible and varied, but far
// simpler and more regular than people; a model trained on them learns the families' gross
// semantics (which way the root moves, which limb rises), not real human style.
//
// Conventions (HumanML3D's, SPEC §8): joints (F, 22, 3) in metres, y up, floor y = 0, frame 0
// facing +z with the root at xz = 0, +x the subject's left; clips generated at `fps` (30 by default;
// the layout writer resamples to HumanML3D's 20 fps). Left/right always mean the subject's own.
//
// How a clip is made (procedural_body.cpp):
//   - a body: HumanML3D's reference bone lengths (geometry/skeleton.h) times a per-clip scale
//     (0.94–1.06, constant within the clip); fixed anatomical rest directions for the torso, head,
//     collar and hip bones; every joint is its parent plus a rotation of (length · direction), so
//     every bone length is exact in every frame;
//   - a per-frame spec: root position and yaw, pelvis/spine/head angles, per arm either shoulder
//     and elbow angles or a wrist target (two-bone IK), per leg a toe target with foot yaw and
//     pitch; legs are two-bone IK from hip to ankle (the knee in the plane of the foot's forward
//     direction), the ankle placed behind the toe by the foot's pitch;
//   - planted feet are exact: the toe of a planted foot is a fixed world point (it may pivot, the
//     heel rising, but the toe does not move), and the root is lowered wherever a planted leg
//     could not otherwise reach (a smooth envelope), so nothing slides; free feet are pulled into
//     reach instead. The lowest planted joint (the toe, SMPL's foot joint) is at y = 0.
// Families (procedural_gait.cpp, procedural_inplace.cpp, procedural_jumps.cpp):
//   walk, jog, run: footstep planning along a path (forward, backward, sideways, circles to the
//     left/right; transitions: then stop, then turn left/right) with cadence growing with speed
//     (walk 1.0–1.5 m/s, jog 2–3, run 3–4.5; sideways walk 0.35–0.7, backward 0.6–1.1), stance
//     duty 0.6 / 0.38 / 0.31, toe-off heel rise, swing arcs (min-jerk), pelvis bob, sway and twist,
//     arms swinging counter to the legs;
//   turn_around (stepping in place by 180°), stand (weight shifts, looking around), squat, crouch,
//     kick (stance foot planted), punch, wave (wrist above the head), raise_arms, bow, clap:
//     both feet planted unless stated;
//   jump (in place or forward), hop (on one leg), jumping_jacks: contact/flight sequences with a
//     ballistic root (g = 9.81) and toe-first landings on the planned spots.
// Randomness: one Philox substream per clip (key = seed, counter words 2–3 = clip index), so clip
// i is the same whatever N is; all parameters are drawn from it (procedural_driver.cpp).
// Captions: 3–5 distinct phrasings per clip built from the parameters (procedural_captions.cpp).
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "data/layout.h"
#include "geometry/frame_array.h"

namespace m23::data {

enum class Family {
  Walk,
  Jog,
  Run,
  TurnAround,
  Stand,
  Squat,
  Crouch,
  Kick,
  Punch,
  Wave,
  RaiseArms,
  Bow,
  Clap,
  Jump,
  Hop,
  JumpingJacks,
};
inline constexpr int kNumFamilies = 16;

// Locomotion direction relative to the body's facing.
enum class Direction { Forward, Backward, Left, Right, CircleLeft, CircleRight };
enum class Transition { None, Stop, TurnLeft, TurnRight };
enum class Side { Left, Right, Both };

// "walk", "jog", ..., "jumping_jacks".
std::string_view family_name(Family f);
// Throws m23::Error naming the unknown name and the known ones.
Family family_from_name(std::string_view name);
std::vector<Family> all_families();
// One line per family: what it is and which parameters vary.
std::string_view family_description(Family f);

// Everything that decides one clip's motion (units: seconds, metres, m/s, Hz, degrees).
struct Params {
  Family family = Family::Walk;
  double seconds = 4;  // clip length
  double scale = 1;    // body scale (bone lengths × scale)
  // locomotion
  Direction direction = Direction::Forward;
  Transition transition = Transition::None;
  double speed = 1.2;          // m/s
  bool start_standing = true;  // walks start from rest; jog/run start in stride
  // turns, circles
  double turn_deg = 180;  // turn_around: 180; turn transitions: 90; circles: the total turn (360 = a lap)
  // in-place and jumps
  Side side = Side::Right;
  double amplitude = 0.5;     // 0..1: depth, height, lean, reach (family-specific)
  double tempo = 1;           // repetitions per second (family-specific)
  int reps = 1;               // repetitions (kicks, squats, jumps, hops, claps ...)
  double distance = 0;        // jump/hop: forward travel per jump (m)
  int variant = 0;            // family-specific sub-type (see family_description)
  double stance_width = 0.2;  // m between the toes
  double start_delay = 0.5;   // s of standing before the action
};

struct ProceduralOptions {
  int clips = 100;
  uint64_t seed = 0;
  double min_seconds = 2, max_seconds = 10;
  double fps = 30;
  std::vector<Family> families;  // empty = all, drawn in turn (clip i: families[i % size])
  int threads = 0;               // 0 = OpenMP's default
};

// A random parameter draw for clip `index` of family `f` (seconds within the options' range where
// the family allows; circles need at least 5 s when max_seconds allows).
Params draw_params(Family f, uint64_t seed, uint64_t index, const ProceduralOptions& options);

// The motion of a parameter set: joints (F, 22, 3), F = round(seconds · fps) >= 2.
geometry::Positions generate_motion(const Params& p, double fps = 30);

// 3–5 distinct captions matching p (drawn from the clip's own substream).
std::vector<Caption> make_captions(const Params& p, uint64_t seed, uint64_t index);

// name "P<index:06d>_<family>", joints at options.fps, captions.
Clip3D generate_clip(Family f, uint64_t index, const ProceduralOptions& options);

// options.clips clips, in parallel over clips (OpenMP), identical for a seed whatever the thread
// count. progress (optional) is called from the calling thread with (done, total) now and then.
std::vector<Clip3D> generate_procedural(const ProceduralOptions& options,
                                        void (*progress)(int done, int total) = nullptr);

}  // namespace m23::data
