// Jumps, hops and jumping jacks: alternating ground contacts and ballistic flights (procedural.h).
//
// A clip is a sequence of contacts k = 0..n with flights between them. In a contact the feet that
// touch the ground have their toes planted on that contact's spots (the heels coming down after
// a toe-first landing and rising again for the push-off); the root comes down from the take-off
// height h_to to a crouch and back up (cubic Hermite pieces matching the flight's vertical
// velocity ±v0), so the root's height and velocity are continuous. A flight is ballistic: the
// root rises H = v0²/2g with g = 9.81 and lands after 2·v0/g at h_to again, moving in a straight
// line over the floor; the feet follow the root up and tuck, and land on the next contact's
// spots. h_to is the highest root at which every planted leg, on its toes, reaches its ankle at
// every take-off and landing, so no contact needs the root lowered (no kink at take-off).
#include <algorithm>
#include <cmath>

#include "data/procedural_internal.h"

namespace m23::data::proc {
using geometry::Vec3;

namespace {

// Cubic Hermite from (p0, v0) to (p1, v1) over a duration T, at s in [0, 1].
double herm(double p0, double v0, double p1, double v1, double T, double s) {
  s = std::clamp(s, 0.0, 1.0);
  const double s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * T * v0 + (-2 * s3 + 3 * s2) * p1 +
         (s3 - s2) * T * v1;
}
Vec3 herm(const Vec3& p0, const Vec3& v0, const Vec3& p1, const Vec3& v1, double T, double s) {
  return {herm(p0.x(), v0.x(), p1.x(), v1.x(), T, s), 0, herm(p0.z(), v0.z(), p1.z(), v1.z(), T, s)};
}

struct Contact {
  double land = 0, low = 0, to = 0;  // landing, lowest point, take-off times (first: land = −∞)
  std::array<LegSpec, 2> feet;       // toes on the ground in this contact (planted flags)
  Vec3 centre{0, 0, 0};              // root over the floor in mid-contact
  Vec3 land_xz{0, 0, 0}, to_xz{0, 0, 0};
  double arms = 0;  // jumping jacks: 0 arms down, 1 overhead
};

}  // namespace

std::vector<FrameSpec> ballistic_specs(const Params& p, const Body& body, double fps) {
  const auto F = std::max<int64_t>(2, std::llround(p.seconds * fps));
  const double amp = std::clamp(p.amplitude, 0.0, 1.0);
  const bool jump = p.family == Family::Jump, hop = p.family == Family::Hop;
  const bool jacks = p.family == Family::JumpingJacks;
  const int stance = p.side == Side::Left ? 0 : 1;  // hop: the leg hopped on
  const FrameSpec base = standing_spec(body, p.stance_width);
  const double H = jump ? 0.14 + 0.22 * amp : hop ? 0.05 + 0.06 * amp : 0.05 + 0.05 * amp;
  const double v0 = std::sqrt(2 * kG * H), Tf = 2 * v0 / kG;
  const double dip = jump ? 0.13 + 0.1 * amp : hop ? 0.07 : 0.05;
  const double toe_pitch = body.foot_pitch + (jump ? deg(40) : deg(30));
  const double rest_pitch = body.foot_pitch + (jump ? 0.0 : hop ? deg(10) : deg(15));
  const double h_low = body.stand_height - dip;
  const double t_abs = jump ? 0.22 : 0.12, t_rec = 0.6, t_dip = jump ? 0.4 : 0.25;
  const int flights = jacks ? 2 * p.reps : p.reps;
  const double lambda = 0.2;
  const double t0 = p.start_delay + (hop ? 0.5 : 0.0);  // hop: first lift the free leg

  // The contacts: spots, centres and times.
  std::vector<Contact> cs(static_cast<size_t>(flights + 1));
  for (int k = 0; k <= flights; ++k) {
    Contact& c = cs[static_cast<size_t>(k)];
    c.feet = base.leg;
    const Vec3 adv(0, 0, (jump || hop ? p.distance : 0.0) * k);
    if (jacks) {
      const bool wide = k % 2 == 1;
      const double w = wide ? 0.5 + 0.15 * amp : p.stance_width;
      for (int s = 0; s < 2; ++s) {
        LegSpec& l = c.feet[static_cast<size_t>(s)];
        const double x = (s == 0 ? 0.5 : -0.5) * w;
        l.yaw = (s == 0 ? 1.0 : -1.0) * deg(wide ? 14 : 7);
        l.toe = Vec3(x, 0, -0.01) +
                body.len[static_cast<size_t>(10 + s)] * std::cos(body.foot_pitch) * forward_of(l.yaw);
      }
      c.arms = wide ? 1.0 : 0.0;
    }
    for (auto& l : c.feet) l.toe += adv;
    if (hop) c.feet[static_cast<size_t>(1 - stance)].planted = false;
    c.centre = adv;
    if (hop) c.centre.x() += 0.85 * (ankle_of(base.leg[static_cast<size_t>(stance)], body, stance).x());
  }
  // Root over the floor at take-off and landing, pulled ahead of / behind the centre on forward jumps.
  for (int k = 0; k <= flights; ++k) {
    Contact& c = cs[static_cast<size_t>(k)];
    c.land_xz =
        c.centre - (k > 0 ? Vec3(lambda * (c.centre - cs[static_cast<size_t>(k - 1)].centre)) : Vec3::Zero());
    c.to_xz = c.centre + (k < flights ? Vec3(lambda * (cs[static_cast<size_t>(k + 1)].centre - c.centre))
                                      : Vec3::Zero());
  }
  // Take-off height: every planted leg on its toes reaches at each take-off and landing.
  double h_to = 1e9;
  for (const Contact& c : cs)
    for (const Vec3& xz : {c.land_xz, c.to_xz}) {
      FrameSpec s = base;
      s.root = Vec3(xz.x(), 10, xz.z());
      s.leg = c.feet;
      for (auto& l : s.leg) l.pitch = toe_pitch;
      h_to = std::min(h_to, max_root_height(s, body) - 0.004);
    }
  const double t_push = std::clamp(2 * (h_to - h_low) / v0, 0.12, 0.35);
  // Times.
  for (int k = 0; k <= flights; ++k) {
    Contact& c = cs[static_cast<size_t>(k)];
    if (k == 0) {
      c.land = -1e9;
      c.low = t0 + t_dip;
    } else {
      c.land = cs[static_cast<size_t>(k - 1)].to + Tf;
      c.low = c.land + t_abs;
    }
    c.to = k < flights ? c.low + t_push : 1e9;
  }

  std::vector<FrameSpec> out(static_cast<size_t>(F), base);
  for (int64_t f = 0; f < F; ++f) {
    const double t = static_cast<double>(f) / fps;
    FrameSpec& s = out[static_cast<size_t>(f)];
    int k = 0;
    while (k < flights && t >= cs[static_cast<size_t>(k)].to) ++k;  // the contact at or after t
    const Contact& c = cs[static_cast<size_t>(k)];
    double air = 0;  // 1 in flight, for the arms
    double arms = c.arms;
    if (k > 0 && t < c.land) {  // flight from contact k − 1 to k
      const Contact& a = cs[static_cast<size_t>(k - 1)];
      const double tau = (t - a.to) / Tf, dt = t - a.to;
      const Vec3 xz = a.to_xz + (c.land_xz - a.to_xz) * tau;
      s.root = Vec3(xz.x(), h_to + v0 * dt - 0.5 * kG * dt * dt, xz.z());
      const double rise = s.root.y() - h_to;
      const double tuck = (jump ? 0.1 + 0.1 * amp : 0.03) * std::pow(std::sin(kPi * tau), 2);
      for (int side = 0; side < 2; ++side) {
        const auto i = static_cast<size_t>(side);
        LegSpec& l = s.leg[i];
        const LegSpec& la = a.feet[i];
        const LegSpec& lc = c.feet[i];
        const double m = smoothstep((tau - 0.12) / 0.76);  // sideways only once off the floor
        l.toe = la.toe + (lc.toe - la.toe) * m;
        l.toe.y() = rise + tuck;
        l.yaw = la.yaw + (lc.yaw - la.yaw) * m;
        l.pitch = toe_pitch + deg(10) * std::sin(kPi * tau);
        l.planted = false;
      }
      air = 1;
      arms = a.arms + (c.arms - a.arms) * smoothstep(tau);
    } else {  // contact k
      s.leg = c.feet;
      Vec3 xz;
      const bool last = k == flights;
      const Vec3 u_in = k > 0 ? Vec3((c.land_xz - cs[static_cast<size_t>(k - 1)].to_xz) / Tf) : Vec3::Zero();
      const Vec3 u_out = !last ? Vec3((cs[static_cast<size_t>(k + 1)].land_xz - c.to_xz) / Tf) : Vec3::Zero();
      double pitch = rest_pitch;
      if (k == 0) {
        // Standing, the dip, the push.
        if (t < t0) {
          xz = c.centre;
          s.root.y() = body.stand_height;
          pitch = body.foot_pitch;
        } else if (t < c.low) {
          const double x = (t - t0) / t_dip;
          xz = c.centre;
          s.root.y() = herm(body.stand_height, 0, h_low, 0, t_dip, x);
          pitch = body.foot_pitch + (rest_pitch - body.foot_pitch) * smoothstep(x);
        } else {
          const double x = (t - c.low) / t_push;
          xz = herm(c.centre, Vec3::Zero(), c.to_xz, u_out, t_push, x);
          s.root.y() = herm(h_low, 0, h_to, v0, t_push, x);
          pitch = rest_pitch + (toe_pitch - rest_pitch) * smoothstep(x);
        }
      } else if (t < c.low) {  // landing on the toes, heels coming down
        const double x = (t - c.land) / t_abs;
        const Vec3 mid = last ? c.centre : Vec3(0.5 * (c.land_xz + c.to_xz));
        xz = herm(c.land_xz, u_in, mid, last ? Vec3::Zero() : Vec3((c.to_xz - c.land_xz) / (t_abs + t_push)),
                  t_abs, x);
        s.root.y() = herm(h_to, -v0, h_low, 0, t_abs, x);
        pitch = toe_pitch + ((last ? body.foot_pitch : rest_pitch) - toe_pitch) * smoothstep(x);
        air = 1 - smoothstep(x);
      } else if (!last) {  // push-off again
        const double x = (t - c.low) / t_push;
        const Vec3 mid = 0.5 * (c.land_xz + c.to_xz);
        xz = herm(mid, (c.to_xz - c.land_xz) / (t_abs + t_push), c.to_xz, u_out, t_push, x);
        s.root.y() = herm(h_low, 0, h_to, v0, t_push, x);
        pitch = rest_pitch + (toe_pitch - rest_pitch) * smoothstep(x);
      } else {  // recovery to standing
        const double x = (t - c.low) / t_rec;
        xz = c.centre;
        s.root.y() = herm(h_low, 0, body.stand_height, 0, t_rec, x);
        pitch = body.foot_pitch;
      }
      s.root.x() = xz.x();
      s.root.z() = xz.z();
      for (auto& l : s.leg)
        if (l.planted) l.pitch = pitch;
    }
    // Hop: the free leg raised behind, lifted before the first hop and put down after the last.
    if (hop) {
      const int fr = 1 - stance;
      const double t_end = cs.back().low + 0.3;
      const double lift = envelope(t, p.start_delay - 0.1, 0.45, t_end + 0.5, 0.45);
      const double shift = envelope(t, p.start_delay - 0.5, 0.45, t_end + 0.9, 0.45);
      // The weight moves over the stance foot before the lift and back after the free foot is down.
      if ((k == 0 && t < t0) || (k == flights && t >= cs.back().low)) s.root.x() = shift * c.centre.x();
      const LegSpec& rest = cs[static_cast<size_t>(k)].feet[static_cast<size_t>(fr)];
      LegSpec& l = s.leg[static_cast<size_t>(fr)];
      if (lift > 0) {
        const Vec3 raised = Vec3(s.root.x(), 0, s.root.z()) + Vec3(fr == 0 ? 0.1 : -0.1, 0.0, -0.25) +
                            Vec3(0, std::max(0.0, s.root.y() - body.stand_height) + 0.3, 0);
        // Up first, then back (no scuffing over the floor).
        const double wv = std::min(1.0, lift / 0.3), wh = smoothstep((lift - 0.2) / 0.8);
        l.toe = rest.toe + Vec3((raised - rest.toe).x() * wh, (raised - rest.toe).y() * wv,
                                (raised - rest.toe).z() * wh);
        l.pitch = body.foot_pitch + deg(25) * lift;
        l.yaw = rest.yaw;
        l.planted = false;
      } else {
        l = rest;
        l.planted = true;
        l.pitch = body.foot_pitch;
      }
      for (auto& a : s.arm)
        a.abduct = deg(10 + 20 * lift), a.elbow = deg(15 + 55 * lift), a.flex = deg(10) * air;
    } else if (jacks) {
      for (auto& a : s.arm) a.abduct = deg(8) + deg(157) * arms, a.elbow = deg(12);
    } else {
      const double crouch = std::clamp((body.stand_height - s.root.y()) / dip, 0.0, 1.0);
      const double up = std::max(air, 0.0);
      for (auto& a : s.arm) {
        a.flex = -deg(35) * crouch * (1 - up) + deg(90 + 60 * amp) * up;
        a.elbow = deg(15 + 20 * crouch);
      }
      s.lean = deg(18) * crouch + (p.distance > 0 ? deg(8) : 0.0);
      s.head_pitch = -0.6 * s.lean;
    }
  }
  return out;
}

}  // namespace m23::data::proc
