// Locomotion (walk, jog, run in every direction, circles, stop/turn transitions) and turning on
// the spot, by footstep planning (procedural.h).
//
// The body follows a path c(t) on the floor with facing ψ(t) and speed v(t); a stride phase
// φ(t) = ∫ cadence/2 dt drives the feet: the left foot is in stance while frac(φ) < β (duty
// factor), the right while frac(φ − ½) < β. Each stance plants the toe where the body will be at
// a fixed fraction ρ of the stance (ankle under the hip then, ±width/2 to the side, toes out 7°),
// so the body passes over the foot; the toe stays fixed for the whole stance, the heel rising in
// its last part (toe-off) when a swing follows. A swing carries the toe to the next stance on a
// min-jerk path with a sin² lift (zero velocity at lift-off and landing). Stances at the same spot
// (standing before a start, after a stop, before and after a turn) merge, so a standing body does
// not step. The root bobs, sways over the stance foot and twists with the stride, the arms swing
// against the legs, all scaled by how fast the body moves.
#include <algorithm>
#include <cmath>

#include "data/procedural_internal.h"
#include "tensor/error.h"

namespace m23::data::proc {
using geometry::Vec3;

namespace {

struct Gait {
  double duty = 0.6;       // β: stance fraction of a stride, per foot
  double place = 0.45;     // ρ: where in the stance the ankle is under the hip
  double clear = 0.07;     // swing toe lift, m
  double lift_skew = 1.0;  // swing lift peak at τ = 0.5^(1/skew) (run: early, heel kick)
  double toe_off = deg(30);
  double width = 0.2;
  double root_offset = 0;  // design root height relative to standing
  double bob = 0.015;      // vertical oscillation (walk: high at mid-stance; run: low)
  bool run = false;
  double sway = 0.025, twist = deg(5), roll = deg(3);
  double lean = deg(3), arm_swing = deg(20), arm_base = deg(4), elbow = deg(18);
};

double cadence(Family f, Direction d, double v) {  // steps per second
  if (f == Family::TurnAround) return 1.8;
  if (d == Direction::Left || d == Direction::Right) return f == Family::Walk ? 2.0 : 2.6;
  if (f == Family::Walk) return 1.45 + 0.35 * v;
  if (f == Family::Jog) return 2.3 + 0.17 * v;
  return 2.4 + 0.15 * v;
}

double wrap(double a) {
  while (a > kPi) a -= 2 * kPi;
  while (a < -kPi) a += 2 * kPi;
  return a;
}

// The body's path sampled on a fine grid over [t0, t0 + (n − 1) h].
struct Path {
  double t0 = 0, h = 0;
  std::vector<double> v, psi, phi, act;  // speed, facing, stride phase, activity 0..1
  std::vector<Vec3> c;
  template <class T>
  T at(const std::vector<T>& a, double t) const {
    const double x = std::clamp((t - t0) / h, 0.0, static_cast<double>(a.size() - 1));
    const auto i = std::min(static_cast<size_t>(x), a.size() - 2);
    const double w = x - static_cast<double>(i);
    return a[i] * (1 - w) + a[i + 1] * w;
  }
  // The time at which φ = target (φ increases strictly).
  double time_of_phase(double target) const {
    auto it = std::lower_bound(phi.begin(), phi.end(), target);
    if (it == phi.begin()) return t0;
    if (it == phi.end()) return t0 + h * static_cast<double>(phi.size() - 1);
    const auto i = static_cast<size_t>(it - phi.begin());
    const double w = (target - phi[i - 1]) / (phi[i] - phi[i - 1]);
    return t0 + h * (static_cast<double>(i - 1) + w);
  }
};

struct Stance {
  double on, off;  // seconds (may lie outside the clip)
  Vec3 toe;
  double yaw;
  bool swing_after = true;
};

Path make_path(const Params& p, double T, double fps, const Gait& g) {
  Path path;
  path.h = 1.0 / (4 * fps);
  path.t0 = -3;
  const auto n = static_cast<size_t>((T + 6) / path.h) + 2;
  const bool turn_spot = p.family == Family::TurnAround;
  const double vmax = turn_spot ? 0 : p.speed;
  const double t_acc = 0.5 + 0.25 * vmax;
  const double t_stop = 0.55 * T, t_dec = 0.5 + 0.3 * vmax;
  const double t_turn = 0.4 * T, dur_turn = 1.0 + 0.15 * vmax;
  double radius = 1;  // circles: set below from the distance covered
  double delta = 0;   // travel direction relative to facing
  if (p.direction == Direction::Backward) delta = kPi;
  if (p.direction == Direction::Left) delta = kPi / 2;
  if (p.direction == Direction::Right) delta = -kPi / 2;
  const double turn = deg(p.turn_deg);
  const double turn_sign = (p.side == Side::Right) ? -1.0 : 1.0;
  // From rest, the first foot lifts off at t_go (the heel rising just before), then the body speeds up.
  const double t_go = 0.25 + 0.5 * std::clamp(p.start_delay - 0.3, 0.0, 0.5);
  auto speed = [&](double t) {
    double v = vmax;
    if (p.start_standing) v *= smoothstep((t - t_go) / t_acc);
    if (p.transition == Transition::Stop) v *= 1 - smoothstep((t - t_stop) / t_dec);
    return v;
  };
  auto omega = [&](double t, double v) {
    if (p.direction == Direction::CircleLeft) return v / radius;
    if (p.direction == Direction::CircleRight) return -v / radius;
    if (p.transition == Transition::TurnLeft || p.transition == Transition::TurnRight) {
      const double x = (t - t_turn) / dur_turn;
      if (x <= 0 || x >= 1) return 0.0;
      return (p.transition == Transition::TurnLeft ? 1.0 : -1.0) * turn * 6 * x * (1 - x) / dur_turn;
    }
    return 0.0;
  };
  path.v.resize(n);
  path.psi.resize(n);
  path.phi.resize(n);
  path.act.resize(n);
  path.c.resize(n);
  const auto i0 = static_cast<size_t>(std::lround(-path.t0 / path.h));
  // Integrate forward and backward from t = 0 (ψ = 0, c = 0, φ = φ0).
  const double phi0 = turn_spot && turn_sign < 0 ? g.duty + 0.5
                      : p.start_standing         ? g.duty - t_go * cadence(p.family, p.direction, 0) / 2
                                                 : g.duty + 0.3;
  for (size_t i = 0; i < n; ++i) path.v[i] = speed(path.t0 + path.h * static_cast<double>(i));
  if (p.direction == Direction::CircleLeft || p.direction == Direction::CircleRight) {
    // The radius that turns the body by turn_deg over the clip's distance (one lap for 360), but
    // no tighter than a person would take at that speed.
    double dist = 0;
    for (size_t i = i0; i < n && path.t0 + path.h * static_cast<double>(i) <= T; ++i)
      dist += path.v[i] * path.h;
    radius = std::max(dist / std::max(turn, deg(30)), 0.5 + 0.2 * vmax);
  }
  path.psi[i0] = 0;
  path.c[i0] = Vec3::Zero();
  path.phi[i0] = phi0;
  auto step = [&](size_t from, size_t to, double sgn) {
    const double t = path.t0 + path.h * (static_cast<double>(from) + static_cast<double>(to)) / 2;
    const double v = 0.5 * (path.v[from] + path.v[to]);
    const double w = omega(t, v);
    path.psi[to] = path.psi[from] + sgn * path.h * w;
    const double mid = 0.5 * (path.psi[from] + path.psi[to]);
    path.c[to] = path.c[from] + sgn * path.h * v * forward_of(mid + delta);
    path.phi[to] = path.phi[from] + sgn * path.h * cadence(p.family, p.direction, v) / 2;
  };
  for (size_t i = i0; i + 1 < n; ++i) step(i, i + 1, 1);
  for (size_t i = i0; i > 0; --i) step(i, i - 1, -1);
  if (turn_spot) {
    const double t1 = p.start_delay, dur = 1.0 / std::max(p.tempo, 0.2);
    for (size_t i = 0; i < n; ++i) {
      const double t = path.t0 + path.h * static_cast<double>(i);
      path.psi[i] = turn_sign * turn * smoothstep((t - t1) / dur);
      path.act[i] = envelope(t, t1 - 0.2, 0.3, t1 + dur + 0.2, 0.3);
    }
  } else {
    for (size_t i = 0; i < n; ++i) path.act[i] = vmax > 0 ? std::min(1.0, path.v[i] / vmax) : 0.0;
  }
  return path;
}

// The stances of foot `side` (0 left, 1 right), merged where the foot would step on the spot.
std::vector<Stance> stances(const Path& path, const Gait& g, const Body& body, int side) {
  const double o = side == 0 ? 0.0 : 0.5;
  const double lat = (side == 0 ? 0.5 : -0.5) * g.width;
  const double out = side == 0 ? deg(7) : -deg(7);
  std::vector<Stance> all;
  const auto k0 = static_cast<int>(std::floor(path.phi.front())) - 1;
  const auto k1 = static_cast<int>(std::ceil(path.phi.back())) + 1;
  for (int k = k0; k <= k1; ++k) {
    const double a = k + o, b = k + o + g.duty;
    if (b < path.phi.front() || a > path.phi.back()) continue;
    Stance s;
    s.on = a <= path.phi.front() ? -1e9 : path.time_of_phase(a);
    s.off = b >= path.phi.back() ? 1e9 : path.time_of_phase(b);
    const double tr = path.time_of_phase(k + o + g.place * g.duty);
    const double psi = path.at(path.psi, tr);
    s.yaw = psi + out;
    const Vec3 ankle = path.at(path.c, tr) + lat * left_of(psi);
    s.toe = ankle + body.len[static_cast<size_t>(10 + side)] * std::cos(body.foot_pitch) * forward_of(s.yaw);
    all.push_back(s);
  }
  std::vector<Stance> merged;
  for (const Stance& s : all) {
    if (!merged.empty() && (merged.back().toe - s.toe).norm() < 0.015 &&
        std::abs(wrap(merged.back().yaw - s.yaw)) < deg(2)) {
      merged.back().off = s.off;
      continue;
    }
    merged.push_back(s);
  }
  merged.front().on = -1e9;
  merged.back().off = 1e9;
  merged.back().swing_after = false;
  return merged;
}

// A swing lifts the toe straight up to kLift first and puts it straight down at the end: the
// horizontal travel happens only above kLift, so the toe never moves over the floor while it is low
// enough to count as a contact (HumanML3D-style detection, height < 5 cm).
constexpr double kEdge = 0.12, kLift = 0.07;
double swing_progress(double tau) { return smoothstep((tau - kEdge) / (1 - 2 * kEdge)); }
double swing_height(double tau, double clear, double skew) {
  if (tau < kEdge) return kLift * smoothstep(tau / kEdge);
  if (tau > 1 - kEdge) return kLift * smoothstep((1 - tau) / kEdge);
  const double x = std::pow((tau - kEdge) / (1 - 2 * kEdge), 1.0 / skew);
  return kLift + (std::max(clear, kLift) - kLift) * std::sin(kPi * x);
}

// The foot of one side at time t.
LegSpec foot_at(const std::vector<Stance>& st, double t, const Gait& g, const Body& body) {
  LegSpec leg;
  size_t i = 0;
  while (i + 1 < st.size() && st[i + 1].on <= t) ++i;
  const Stance& s = st[i];
  if (t <= s.off || i + 1 >= st.size()) {  // in stance (toe fixed), heel rising before a swing
    leg.toe = s.toe;
    leg.yaw = s.yaw;
    leg.pitch = body.foot_pitch;
    leg.planted = true;
    if (s.swing_after) {
      const double len = std::min(0.35 * (s.off - std::max(s.on, s.off - 2.0)), 0.18);
      leg.pitch += g.toe_off * smoothstep((t - (s.off - len)) / len);
    }
    return leg;
  }
  const Stance& n = st[i + 1];
  const double tau = std::clamp((t - s.off) / (n.on - s.off), 0.0, 1.0);
  const double m = swing_progress(tau);
  leg.toe = s.toe + (n.toe - s.toe) * m;
  leg.toe.y() = swing_height(tau, g.clear, g.lift_skew);
  leg.yaw = s.yaw + wrap(n.yaw - s.yaw) * m;
  leg.pitch = body.foot_pitch + g.toe_off * (1 - smoothstep(tau * 1.25));
  // Near the floor (lifting and setting down) the toe must be where it is put: the root comes
  // down if the leg could not reach, as for a planted foot.
  leg.planted = tau < kEdge || tau > 1 - kEdge;
  return leg;
}

Gait gait_for(const Params& p, const Body& body) {
  Gait g;
  const double v = p.speed;
  g.width = p.stance_width;
  const bool side = p.direction == Direction::Left || p.direction == Direction::Right;
  const bool back = p.direction == Direction::Backward;
  if (p.family == Family::Walk) {
    g.arm_swing = deg(8 + 12 * v);
    g.clear = 0.05 + 0.02 * v;
  } else if (p.family == Family::Jog) {
    g.duty = 0.38, g.place = 0.5, g.clear = 0.16 + 0.03 * v, g.lift_skew = 1.5, g.toe_off = deg(35);
    g.root_offset = -0.05, g.bob = 0.035, g.run = true, g.sway = 0.012, g.twist = deg(6);
    g.lean = deg(7), g.arm_swing = deg(28), g.arm_base = deg(15), g.elbow = deg(85);
  } else if (p.family == Family::Run) {
    g.duty = 0.31, g.place = 0.5, g.clear = 0.22 + 0.04 * v, g.lift_skew = 1.8, g.toe_off = deg(40);
    g.root_offset = -0.07, g.bob = 0.045, g.run = true, g.sway = 0.008, g.twist = deg(7);
    g.lean = deg(11), g.arm_swing = deg(38), g.arm_base = deg(18), g.elbow = deg(95);
  } else {  // turning on the spot
    g.duty = 0.65, g.clear = 0.05, g.toe_off = deg(12), g.bob = 0.01, g.sway = 0.015, g.twist = 0;
    g.arm_swing = deg(5);
  }
  if (side) {
    // The feet alternate across the direction of travel: the trailing foot closes in as the
    // leading one opens, so they would cross unless width > stride/2 (stride = v · 2 / cadence).
    const double stride = v * 2 / cadence(p.family, p.direction, v);
    g.width = std::max(g.width, stride / 2 + 0.12);
    g.toe_off = deg(12), g.twist = 0, g.arm_swing = deg(6), g.lean = deg(2);
  }
  if (back) g.toe_off = deg(12), g.lean = -deg(2), g.arm_swing *= 0.6;
  (void)body;
  return g;
}

}  // namespace

std::vector<FrameSpec> gait_specs(const Params& p, const Body& body, double fps) {
  const auto F = std::max<int64_t>(2, std::llround(p.seconds * fps));
  const double T = static_cast<double>(F - 1) / fps;
  const Gait g = gait_for(p, body);
  const Path path = make_path(p, T, fps, g);
  const std::vector<Stance> st[2] = {stances(path, g, body, 0), stances(path, g, body, 1)};
  const bool back = p.direction == Direction::Backward;
  const bool side = p.direction == Direction::Left || p.direction == Direction::Right;
  std::vector<FrameSpec> out(static_cast<size_t>(F));
  for (int64_t f = 0; f < F; ++f) {
    const double t = static_cast<double>(f) / fps;
    FrameSpec& s = out[static_cast<size_t>(f)];
    const double a = path.at(path.act, t);
    const double phi = path.at(path.phi, t);
    const double ph = 2 * kPi * phi;
    const double mid = 2 * kPi * (phi - g.place * g.duty);  // 0 at the left foot's reference instant
    s.yaw = path.at(path.psi, t);
    const Vec3 c = path.at(path.c, t);
    s.root = c + g.sway * a * std::cos(mid) * left_of(s.yaw);
    const double bob = g.run ? -g.bob * std::cos(2 * mid) : g.bob * std::cos(2 * mid);
    s.root.y() = body.stand_height + a * (g.root_offset + bob);
    const double sgn = back ? -1.0 : 1.0;
    s.pelvis_twist = side ? 0.0 : -sgn * g.twist * a * std::cos(ph);
    s.twist = -1.3 * s.pelvis_twist;
    s.pelvis_roll = -g.roll * a * std::cos(mid);
    s.lean = g.lean * a + (g.run ? deg(3) * a : 0.0);
    s.pelvis_pitch = g.run ? deg(4) * a : 0.0;
    s.head_pitch = -0.7 * (s.lean + s.pelvis_pitch);
    for (int k = 0; k < 2; ++k) {
      ArmSpec& arm = s.arm[static_cast<size_t>(k)];
      const double swing = (k == 0 ? -1.0 : 1.0) * sgn * g.arm_swing * a * std::cos(ph);
      arm.flex = side ? deg(3) : g.arm_base * a + swing;
      arm.abduct = deg(9) + (side ? deg(6) * a * std::cos(ph + (k == 0 ? 0.0 : kPi)) : 0.0);
      arm.elbow = deg(12) + (g.elbow - deg(12)) * a + std::max(0.0, swing) * 0.5;
      s.leg[static_cast<size_t>(k)] = foot_at(st[k], t, g, body);
    }
  }
  return out;
}

}  // namespace m23::data::proc
