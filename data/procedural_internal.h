#pragma once
// Internals of the procedural generator (procedural.h): the random stream, the body model, the
// per-frame pose spec and its evaluation, and the family generators. Units: metres, seconds,
// radians (degrees only in Params). Body frame: +x left, +y up, +z forward; yaw ψ about +y turns
// +z into (sin ψ, 0, cos ψ), so a positive yaw is a turn to the subject's left.
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "data/procedural.h"
#include "geometry/frame_array.h"
#include "geometry/rotation.h"

namespace m23::data::proc {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kG = 9.81;
inline double deg(double d) { return d * kPi / 180.0; }

// The clip's Philox substream: key = seed, counter = (draw k, clip index), 53-bit uniforms.
class Rng {
 public:
  Rng(uint64_t seed, uint64_t stream) : seed_(seed), stream_(stream) {}
  double uniform();  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  int integer(int lo, int hi);  // [lo, hi] inclusive
  bool chance(double p) { return uniform() < p; }
  template <class T>
  const T& pick(const std::vector<T>& v) {
    return v[static_cast<size_t>(integer(0, static_cast<int>(v.size()) - 1))];
  }

 private:
  uint64_t seed_, stream_, counter_ = 0;
};

// Smooth ramps on [0, 1] (clamped outside).
double smoothstep(double x);  // 3x² − 2x³
double minjerk(double x);     // 10x³ − 15x⁴ + 6x⁵ (zero velocity and acceleration at both ends)
// 0 → 1 → 0 over [t0, t0 + rise, t1 − fall, t1] (smoothstep edges).
double envelope(double t, double t0, double rise, double t1, double fall);
geometry::Quat yaw_quat(double yaw);
geometry::Vec3 forward_of(double yaw);  // (sin ψ, 0, cos ψ)
geometry::Vec3 left_of(double yaw);     // (cos ψ, 0, −sin ψ)

// The clip's skeleton: bone lengths (J) and derived sizes.
struct Body {
  std::vector<double> len;  // (22) metres, reference lengths × scale
  double foot_pitch = 0;    // rest pitch of the ankle→toe bone below horizontal (flat foot), rad
  double ankle_height = 0;  // ankle above the floor with the foot flat = len[10]·sin(foot_pitch)
  double leg = 0;           // len[4] + len[7]
  double arm = 0;           // len[18] + len[20]
  double stand_height = 0;  // root height standing with flat feet at hip width (from the IK reach)
  explicit Body(double scale);
};

// An arm, in the torso (spine3) frame with x mirrored for the right arm (+x = outward): shoulder
// angles (flex forward, abduct sideways, both from hanging down) and elbow flexion, the forearm
// bending toward `bend`; or, with ik, the wrist at shoulder + `target` with the elbow toward `pole`.
struct ArmSpec {
  bool ik = false;
  double flex = 0, abduct = deg(8), elbow = deg(15);
  geometry::Vec3 bend{0, 0, 1};
  geometry::Vec3 target{0, 0, 0}, pole{0, -1, 0};
};

// A leg: the toe (SMPL's foot joint) at `toe` (world), the foot turned by `yaw` and pitched by
// `pitch` (toe-down angle of the ankle→toe bone); planted = the toe must be reached exactly (the
// root is lowered if needed), otherwise the ankle is pulled into reach.
struct LegSpec {
  geometry::Vec3 toe{0, 0, 0};
  double yaw = 0, pitch = 0;
  bool planted = true;
};

// One frame's pose. Angles in radians; lean = forward pitch of the upper spine (total over
// spine1..spine3), bend = side bend to the left, twist = upper-body yaw relative to the pelvis.
struct FrameSpec {
  geometry::Vec3 root{0, 0.9, 0};
  double yaw = 0;
  double pelvis_pitch = 0, pelvis_roll = 0, pelvis_twist = 0;
  double lean = 0, bend = 0, twist = 0;
  double head_pitch = 0, head_yaw = 0;
  std::array<ArmSpec, 2> arm;  // 0 left, 1 right
  std::array<LegSpec, 2> leg;
};

// World position of joint j of the rest hip (pelvis → hip) etc. are internal; these are the API:
// the highest root y at which every planted leg of `s` reaches its ankle (the root's xz and the
// pelvis angles as in s); +inf when no leg is planted.
double max_root_height(const FrameSpec& s, const Body& body);
// Specs (F) -> joints (F, 22, 3): the root lowered under a smooth envelope of max_root_height
// where needed, then every joint placed.
geometry::Positions build_motion(std::vector<FrameSpec> specs, const Body& body);
// A standing spec at the origin facing +z: feet at ±width/2 (toes turned out a little), root at
// the standing height, arms hanging.
FrameSpec standing_spec(const Body& body, double width);
// The ankle of leg `side` (0 left, 1 right): the toe minus that side's foot bone turned by yaw and
// pitch.
geometry::Vec3 ankle_of(const LegSpec& leg, const Body& body, int side);

// Families. Each returns F = round(seconds · fps) specs.
std::vector<FrameSpec> gait_specs(const Params& p, const Body& body, double fps);       // walk/jog/run/turn
std::vector<FrameSpec> inplace_specs(const Params& p, const Body& body, double fps);    // stand..clap
std::vector<FrameSpec> ballistic_specs(const Params& p, const Body& body, double fps);  // jump/hop/jacks

}  // namespace m23::data::proc
