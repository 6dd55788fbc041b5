// The families with both feet on the ground (stand, squat, crouch, punch, wave, raise_arms, bow,
// clap) or one planted (kick): the feet of standing_spec stay where they are for the whole clip,
// the root, spine, head and arms move (procedural.h). Times in seconds from the clip start; each
// action begins after p.start_delay of standing and the body is back at rest at the end.
#include <algorithm>
#include <cmath>

#include "data/procedural_internal.h"

namespace m23::data::proc {
using geometry::Vec3;

namespace {

// Shoulder-relative wrist targets in the torso frame, x outward (see ArmSpec).
Vec3 hang_target(const Body& b) { return b.arm * Vec3(0.11, -0.95, 0.15); }
const Vec3 kElbowDown(0.3, -1, -0.25);

void arm_ik(ArmSpec& a, const Vec3& target, const Vec3& pole = kElbowDown) {
  a.ik = true;
  a.target = target;
  a.pole = pole;
}

// Progress of repetition-based actions: which repetition and where in it (0..1), or -1 outside.
struct Rep {
  int k = -1;
  double x = 0;
};
Rep rep_at(double t, double t0, double period, int reps) {
  if (t < t0 || t >= t0 + period * reps) return {};
  const double u = (t - t0) / period;
  const int k = std::min(reps - 1, static_cast<int>(u));
  return {k, u - k};
}

// Piecewise smoothstep through keyframes (x ascending, values of any vector type).
template <class T>
T keyed(double x, const std::vector<double>& xs, const std::vector<T>& vs) {
  if (x <= xs.front()) return vs.front();
  for (size_t i = 1; i < xs.size(); ++i)
    if (x <= xs[i]) {
      const double w = smoothstep((x - xs[i - 1]) / (xs[i] - xs[i - 1]));
      return vs[i - 1] * (1 - w) + vs[i] * w;
    }
  return vs.back();
}

bool uses(Side s, int side) { return s == Side::Both || (s == Side::Left) == (side == 0); }

}  // namespace

std::vector<FrameSpec> inplace_specs(const Params& p, const Body& body, double fps) {
  const auto F = std::max<int64_t>(2, std::llround(p.seconds * fps));
  const double T = static_cast<double>(F - 1) / fps;
  const double amp = std::clamp(p.amplitude, 0.0, 1.0);
  const double t0 = p.start_delay;
  FrameSpec base = standing_spec(body, p.stance_width);
  if (p.family == Family::Punch) {  // a boxer's stagger: left foot forward
    base.leg[0].toe.z() += 0.12;
    base.leg[1].toe.z() -= 0.12;
  }
  std::vector<FrameSpec> out(static_cast<size_t>(F), base);
  for (int64_t f = 0; f < F; ++f) {
    const double t = static_cast<double>(f) / fps;
    FrameSpec& s = out[static_cast<size_t>(f)];
    // Breathing and a slow weight shift, so a standing body is never frozen.
    s.lean = deg(1.0) * std::sin(2 * kPi * 0.25 * t);
    s.root.x() += 0.012 * std::sin(2 * kPi * 0.17 * t + 1.0);
    switch (p.family) {
      case Family::Stand: {
        s.root.x() += (0.02 + 0.03 * amp) * std::sin(2 * kPi * 0.22 * t);
        s.pelvis_roll = -deg(2) * std::sin(2 * kPi * 0.22 * t);
        if (p.variant == 1) {  // looks left, right, back
          s.head_yaw = keyed(t / T, {0, 0.2, 0.4, 0.6, 0.8, 1},
                             std::vector<double>{0, deg(55), deg(55), -deg(55), -deg(55), 0});
          s.twist = 0.25 * s.head_yaw;
        }
        break;
      }
      case Family::Squat: {
        const Rep r = rep_at(t, t0, 1 / p.tempo, p.reps);
        const double prof = r.k < 0 ? 0.0 : 0.5 * (1 - std::cos(2 * kPi * r.x));
        const double depth = 0.22 + 0.2 * amp;
        s.root.y() -= depth * prof;
        s.root.z() -= 0.45 * depth * prof;
        s.pelvis_pitch = deg(15 + 15 * amp) * prof;
        s.lean = deg(12 + 15 * amp) * prof;
        s.head_pitch = -0.6 * (s.lean + s.pelvis_pitch);
        for (auto& a : s.arm)
          a.flex = deg(85) * prof + s.lean + s.pelvis_pitch, a.elbow = deg(10);  // level in the world
        break;
      }
      case Family::Crouch: {
        const double down = 0.8, up = p.variant == 1 ? 1.0 : 0.0;
        const double prof = envelope(t, t0, down, p.variant == 1 ? T - 0.3 : 1e9, up);
        const double depth = 0.36 + 0.12 * amp;
        s.root.y() -= depth * prof;
        s.root.z() -= 0.3 * depth * prof;
        s.pelvis_pitch = deg(20) * prof;
        s.lean = deg(20 + 10 * amp) * prof;
        s.head_pitch = -0.5 * (s.lean + s.pelvis_pitch);
        for (auto& a : s.arm)
          a.flex = deg(35) * prof + s.lean + s.pelvis_pitch, a.elbow = deg(15 + 40 * prof),
          a.abduct = deg(8 + 10 * prof);
        break;
      }
      case Family::Kick: {
        const int k = p.side == Side::Left ? 0 : 1, st = 1 - k;
        const double period = 1 / p.tempo;
        const double shift = envelope(t, t0 - 0.45, 0.45, t0 + period * p.reps + 0.45, 0.45);
        s.root.x() += 0.8 * (base.leg[static_cast<size_t>(st)].toe.x() - s.root.x()) * shift;
        s.root.y() -= 0.02 * shift;
        for (auto& a : s.arm) a.abduct = deg(8 + 25 * shift), a.elbow = deg(15 + 30 * shift);
        const Rep r = rep_at(t, t0, period, p.reps);
        if (r.k >= 0) {
          const double reach = 0.45 + 0.3 * amp, height = 0.3 + 0.45 * amp;
          // Straight up off the floor first and straight down at the end (no scuffing), chamber,
          // extension, chamber.
          const std::vector<double> xs = {0, 0.1, 0.3, 0.5, 0.7, 0.9, 1};
          const Vec3 lift(0, 0.07, 0), chamber(0, 0.25 + 0.1 * amp, 0.12);
          const std::vector<Vec3> d = {Vec3::Zero(), lift, chamber,     Vec3(0, height, reach),
                                       chamber,      lift, Vec3::Zero()};
          LegSpec& leg = s.leg[static_cast<size_t>(k)];
          leg.toe += keyed(r.x, xs, d);
          const double p0 = body.foot_pitch;
          leg.pitch = keyed(
              r.x, xs, std::vector<double>{p0, p0 + deg(10), deg(45), deg(70), deg(45), p0 + deg(10), p0});
          leg.planted = r.x <= 0.0;
          const double ext = keyed(r.x, xs, std::vector<double>{0, 0.1, 0.4, 1, 0.4, 0.1, 0});
          s.lean = -deg(6 + 10 * amp) * ext;
          s.pelvis_pitch = -deg(6) * ext;
          s.head_pitch = -0.5 * (s.lean + s.pelvis_pitch);
        }
        break;
      }
      case Family::Punch: {
        const double guard = envelope(t, t0 - 0.5, 0.5, T - 0.05, 0.55);
        s.root.y() -= 0.04 * guard;
        s.lean = deg(6) * guard;
        const Vec3 guard_t = body.arm * Vec3(-0.22, 0.05, 0.42);
        const Rep r = rep_at(t, t0 + 0.1, 1 / p.tempo, p.reps);
        for (int side = 0; side < 2; ++side) {
          double ext = 0;
          const bool punching =
              r.k >= 0 && (p.side == Side::Both ? (r.k % 2 == (p.variant == 0 ? 1 : 0)) == (side == 0)
                                                : uses(p.side, side));
          if (punching) ext = r.x < 0.35 ? minjerk(r.x / 0.35) : 1 - minjerk((r.x - 0.35) / 0.45);
          const Vec3 punch_t = body.arm * Vec3(-0.3, 0.02, 0.88);
          const Vec3 rest = hang_target(body) * (1 - guard) + guard_t * guard;
          arm_ik(s.arm[static_cast<size_t>(side)], rest * (1 - ext) + punch_t * ext);
          s.twist += (side == 0 ? -1.0 : 1.0) * deg(12 + 12 * amp) * ext;
        }
        s.head_pitch = -0.5 * s.lean;
        break;
      }
      case Family::Wave: {
        const double dur = p.reps / p.tempo;
        const double up = envelope(t, t0, 0.6, t0 + 0.6 + dur + 0.6, 0.6);
        const double osc = (0.07 + 0.07 * amp) * std::sin(2 * kPi * p.tempo * (t - t0 - 0.6)) * up;
        for (int side = 0; side < 2; ++side) {
          if (!uses(p.side, side)) {
            arm_ik(s.arm[static_cast<size_t>(side)], hang_target(body));
            continue;
          }
          const Vec3 wave_t = body.arm * Vec3(0.36, 0.78, 0.1) + Vec3(osc, -std::abs(osc) * 0.3, 0);
          arm_ik(s.arm[static_cast<size_t>(side)], hang_target(body) * (1 - up) + wave_t * up,
                 Vec3(1, -0.5, -0.3));
        }
        s.head_pitch = -deg(8) * up;
        break;
      }
      case Family::RaiseArms: {
        const double hold = 1.0 + 1.5 * amp;
        const double up = envelope(t, t0, 0.8, std::min(T - 0.05, t0 + 0.8 + hold + 0.8), 0.8);
        for (int side = 0; side < 2; ++side) {
          if (!uses(p.side, side)) continue;
          ArmSpec& a = s.arm[static_cast<size_t>(side)];
          if (p.variant == 0) a.abduct = deg(8) + deg(157) * up, a.flex = deg(10) * up;
          if (p.variant == 1) a.abduct = deg(8) + deg(82) * up;
          if (p.variant == 2) a.flex = deg(90) * up;
          a.elbow = deg(15) - deg(8) * up;
        }
        s.head_pitch = p.variant == 0 ? -deg(6) * up : 0.0;
        break;
      }
      case Family::Bow: {
        const double hold = 0.5 + 0.8 * amp;
        const double prof = envelope(t, t0, 1.0, std::min(T - 0.05, t0 + 1.0 + hold + 1.0), 1.0);
        const double ang = deg(30 + 45 * amp) * prof;
        s.pelvis_pitch = 0.35 * ang;
        s.lean = 0.65 * ang;
        s.root.z() -= 0.12 * std::sin(ang);
        s.root.y() -= 0.02 * prof;
        s.head_pitch = deg(10) * prof;
        for (auto& a : s.arm) a.flex = 0.9 * ang, a.elbow = deg(10);
        break;
      }
      case Family::Clap: {
        const double dur = p.reps / p.tempo;
        const double up = envelope(t, t0, 0.5, t0 + 0.5 + dur + 0.5, 0.5);
        const double open = 0.5 * (1 - std::cos(2 * kPi * p.tempo * (t - t0 - 0.5)));  // 0 = hands together
        const double half = body.len[13] * 0.53 + body.len[16] * 0.93;  // shoulder from the midline
        const Vec3 together = p.variant == 1 ? Vec3(-half + 0.04, 0.8 * body.arm, 0.12)
                                             : Vec3(-half + 0.04, -0.35 * body.arm, 0.55 * body.arm);
        const Vec3 apart = together + Vec3(0.16 + 0.08 * amp, 0, 0);
        for (int side = 0; side < 2; ++side)
          arm_ik(s.arm[static_cast<size_t>(side)],
                 hang_target(body) * (1 - up) + (together * (1 - open) + apart * open) * up,
                 Vec3(1, -1, -0.3));
        break;
      }
      default:
        break;
    }
  }
  return out;
}

}  // namespace m23::data::proc
