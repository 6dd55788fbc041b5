// The body model of the procedural generator: bone lengths, rest directions, two-bone IK, the
// root-height envelope that keeps planted legs in reach, and spec -> joints (procedural.h).
#include <algorithm>
#include <cmath>
#include <limits>

#include "data/procedural_internal.h"
#include "geometry/skeleton.h"
#include "tensor/error.h"
#include "tensor/rng.h"

namespace m23::data::proc {
using geometry::humanml3d_reference_bone_lengths;
using geometry::Mat3;
using geometry::Positions;
using geometry::Quat;
using geometry::quat_about_y;
using geometry::Vec3;

// ---- random stream ----
double Rng::uniform() {
  const uint64_t k = counter_++;
  const auto w = philox4x32({static_cast<uint32_t>(k), static_cast<uint32_t>(k >> 32),
                             static_cast<uint32_t>(stream_), static_cast<uint32_t>(stream_ >> 32)},
                            seed_);
  const uint64_t bits = (static_cast<uint64_t>(w[0]) << 21) | (w[1] >> 11);  // 53 bits
  return static_cast<double>(bits) * 0x1.0p-53;
}

int Rng::integer(int lo, int hi) {
  const int v = lo + static_cast<int>(uniform() * (hi - lo + 1));
  return std::min(v, hi);
}

// ---- small helpers ----
double smoothstep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}
double minjerk(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * x * (10 + x * (-15 + 6 * x));
}
double envelope(double t, double t0, double rise, double t1, double fall) {
  if (t <= t0 || t >= t1) return 0;
  return std::min(smoothstep((t - t0) / std::max(rise, 1e-9)), smoothstep((t1 - t) / std::max(fall, 1e-9)));
}
Quat yaw_quat(double yaw) { return quat_about_y(yaw); }
Vec3 forward_of(double yaw) { return {std::sin(yaw), 0, std::cos(yaw)}; }
Vec3 left_of(double yaw) { return {std::cos(yaw), 0, -std::sin(yaw)}; }

namespace {

Mat3 rot_x(double a) { return Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix(); }
Mat3 rot_y(double a) { return Eigen::AngleAxisd(a, Vec3::UnitY()).toRotationMatrix(); }
Mat3 rot_z(double a) { return Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix(); }

// Anatomical rest directions (body frame, left side; the right side mirrors x), unit after
// normalising. Chosen to resemble SMPL's mean skeleton standing upright; the lengths are
// HumanML3D's reference ones, so only these directions are ours.
const Vec3 kHip = Vec3(0.58, -0.80, -0.15).normalized();      // pelvis -> hip
const Vec3 kSpine1 = Vec3(0, 0.96, -0.28).normalized();       // pelvis -> spine1
const Vec3 kSpine2 = Vec3(0, 0.98, 0.18).normalized();        // spine1 -> spine2
const Vec3 kSpine3 = Vec3(0, 1.0, 0.05).normalized();         // spine2 -> spine3
const Vec3 kNeck = Vec3(0, 0.99, -0.12).normalized();         // spine3 -> neck
const Vec3 kHead = Vec3(0, 0.87, 0.50).normalized();          // neck -> head
const Vec3 kCollar = Vec3(0.53, 0.84, -0.10).normalized();    // spine3 -> collar
const Vec3 kShoulder = Vec3(0.93, 0.34, -0.14).normalized();  // collar -> shoulder
// The reach of a planted leg hip -> ankle, as a fraction of thigh + shin: a knee never quite
// straight (about 6° of flexion), so the IK stays well conditioned.
constexpr double kReach = 0.9985;

Vec3 mirror(const Vec3& v, int side) { return side == 0 ? v : Vec3(-v.x(), v.y(), v.z()); }

// The pelvis rotation of a spec.
Mat3 pelvis_rot(const FrameSpec& s) {
  return rot_y(s.yaw + s.pelvis_twist) * rot_x(s.pelvis_pitch) * rot_z(-s.pelvis_roll);
}

// Two-bone IK: from `a`, a middle joint at l1 and an end at l2 toward `target`, bending toward
// `pole`. Returns (middle, end); the end is the target moved into reach along the a->target line,
// so |middle − a| = l1 and |end − middle| = l2 exactly (law of cosines).
std::pair<Vec3, Vec3> two_bone(const Vec3& a, const Vec3& target, double l1, double l2, const Vec3& pole) {
  Vec3 d = target - a;
  double dist = d.norm();
  Vec3 u = dist > 1e-9 ? Vec3(d / dist) : Vec3(0, -1, 0);
  dist = std::clamp(dist, std::abs(l1 - l2) + 1e-4, (l1 + l2) * 0.9995);
  const Vec3 end = a + dist * u;
  const double c = std::clamp((l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist), -1.0, 1.0);
  Vec3 v = pole - pole.dot(u) * u;
  if (v.norm() < 1e-6) {
    v = u.cross(Vec3(1, 0, 0));
    if (v.norm() < 1e-6) v = u.cross(Vec3(0, 0, 1));
  }
  v.normalize();
  const Vec3 mid = a + l1 * (c * u + std::sqrt(std::max(0.0, 1 - c * c)) * v);
  return {mid, end};
}

}  // namespace

Vec3 ankle_of(const LegSpec& leg, const Body& body, int side) {
  const double l = body.len[static_cast<size_t>(10 + side)];
  const Vec3 f = forward_of(leg.yaw);
  return leg.toe - l * (std::cos(leg.pitch) * f - std::sin(leg.pitch) * Vec3(0, 1, 0));
}

double max_root_height(const FrameSpec& s, const Body& body) {
  const Mat3 rp = pelvis_rot(s);
  double best = std::numeric_limits<double>::infinity();
  for (int side = 0; side < 2; ++side) {
    const LegSpec& leg = s.leg[static_cast<size_t>(side)];
    if (!leg.planted) continue;
    const Vec3 hip_rel = rp * (body.len[static_cast<size_t>(1 + side)] * mirror(kHip, side));
    const Vec3 a = ankle_of(leg, body, side);
    const double dx = s.root.x() + hip_rel.x() - a.x(), dz = s.root.z() + hip_rel.z() - a.z();
    const double r =
        kReach * (body.len[static_cast<size_t>(4 + side)] + body.len[static_cast<size_t>(7 + side)]);
    const double h2 = r * r - dx * dx - dz * dz;
    const double hip_y = a.y() + (h2 > 0 ? std::sqrt(h2) : 0.0);
    best = std::min(best, hip_y - hip_rel.y());
  }
  return best;
}

Body::Body(double scale) {
  len = humanml3d_reference_bone_lengths();
  for (double& l : len) l *= scale;
  foot_pitch = deg(25);
  ankle_height = len[10] * std::sin(foot_pitch);
  leg = len[4] + len[7];
  arm = len[18] + len[20];
  FrameSpec s = standing_spec(*this, 0.2);
  s.root.y() = 10;
  stand_height = max_root_height(s, *this) - 0.012 * scale;  // soft knees
}

FrameSpec standing_spec(const Body& body, double width) {
  FrameSpec s;
  s.root = Vec3(0, body.stand_height > 0 ? body.stand_height : 0.9, 0);
  for (int side = 0; side < 2; ++side) {
    LegSpec& leg = s.leg[static_cast<size_t>(side)];
    leg.yaw = side == 0 ? deg(7) : -deg(7);
    leg.pitch = body.foot_pitch;
    const Vec3 ankle_ground((side == 0 ? 0.5 : -0.5) * width, 0, -0.01);
    leg.toe =
        ankle_ground + body.len[static_cast<size_t>(10 + side)] * std::cos(leg.pitch) * forward_of(leg.yaw);
    leg.planted = true;
  }
  return s;
}

namespace {

// Places every joint of one spec (root height already final). out: 22 joints.
void place(const FrameSpec& s, const Body& b, Vec3* out) {
  const auto& L = b.len;
  const Mat3 rp = pelvis_rot(s);
  out[0] = s.root;
  out[1] = s.root + rp * (L[1] * kHip);
  out[2] = s.root + rp * (L[2] * mirror(kHip, 1));
  const double w[3] = {0.3, 0.65, 1.0};
  auto spine = [&](double k) -> Mat3 {
    return rp * rot_y(s.twist * k) * rot_x(s.lean * k) * rot_z(-s.bend * k);
  };
  const Mat3 r1 = spine(w[0]), r2 = spine(w[1]), r3 = spine(w[2]);
  out[3] = out[0] + r1 * (L[3] * kSpine1);
  out[6] = out[3] + r2 * (L[6] * kSpine2);
  out[9] = out[6] + r3 * (L[9] * kSpine3);
  const Mat3 rn = r3 * rot_y(0.4 * s.head_yaw) * rot_x(0.4 * s.head_pitch);
  const Mat3 rh = r3 * rot_y(s.head_yaw) * rot_x(s.head_pitch);
  out[12] = out[9] + rn * (L[12] * kNeck);
  out[15] = out[12] + rh * (L[15] * kHead);
  // Arms: collar, shoulder, elbow, wrist.
  for (int side = 0; side < 2; ++side) {
    const ArmSpec& a = s.arm[static_cast<size_t>(side)];
    const int collar = 13 + side, shoulder = 16 + side, elbow = 18 + side, wrist = 20 + side;
    const auto sz = static_cast<size_t>(side);
    (void)sz;
    out[collar] = out[9] + r3 * (L[static_cast<size_t>(collar)] * mirror(kCollar, side));
    out[shoulder] = out[collar] + r3 * (L[static_cast<size_t>(shoulder)] * mirror(kShoulder, side));
    const double lu = L[static_cast<size_t>(elbow)], lf = L[static_cast<size_t>(wrist)];
    if (a.ik) {
      const Vec3 target = out[shoulder] + r3 * mirror(a.target, side);
      const auto [e, wr] = two_bone(out[shoulder], target, lu, lf, r3 * mirror(a.pole, side));
      out[elbow] = e;
      out[wrist] = wr;
    } else {
      const double sa = std::sin(a.abduct), ca = std::cos(a.abduct);
      const Vec3 v(sa, -ca * std::cos(a.flex), ca * std::sin(a.flex));
      const Vec3 u = r3 * mirror(v.normalized(), side);
      out[elbow] = out[shoulder] + lu * u;
      Vec3 bend = r3 * mirror(a.bend, side);
      bend -= bend.dot(u) * u;
      if (bend.norm() < 1e-6) bend = r3 * Vec3(0, 0, 1) - (r3 * Vec3(0, 0, 1)).dot(u) * u;
      if (bend.norm() < 1e-6) bend = r3 * Vec3(0, 1, 0) - (r3 * Vec3(0, 1, 0)).dot(u) * u;
      bend.normalize();
      out[wrist] = out[elbow] + lf * (std::cos(a.elbow) * u + std::sin(a.elbow) * bend);
    }
  }
  // Legs: hip -> knee -> ankle by IK, toe from the ankle by the foot's yaw and pitch.
  for (int side = 0; side < 2; ++side) {
    const LegSpec& leg = s.leg[static_cast<size_t>(side)];
    const int hip = 1 + side, knee = 4 + side, ankle = 7 + side, toe = 10 + side;
    const Vec3 f = forward_of(leg.yaw);
    // The knee points along the foot, a little outward (knees track over the toes).
    const Vec3 pole = f + 0.15 * (side == 0 ? 1.0 : -1.0) * left_of(leg.yaw) + Vec3(0, 0.05, 0);
    const auto [k, an] = two_bone(out[hip], ankle_of(leg, b, side), L[static_cast<size_t>(knee)],
                                  L[static_cast<size_t>(ankle)], pole);
    out[knee] = k;
    out[ankle] = an;
    out[toe] =
        an + L[static_cast<size_t>(toe)] * (std::cos(leg.pitch) * f - std::sin(leg.pitch) * Vec3(0, 1, 0));
  }
}

}  // namespace

Positions build_motion(std::vector<FrameSpec> specs, const Body& body) {
  const auto F = static_cast<int64_t>(specs.size());
  M23_CHECK(F >= 2, "procedural: a clip needs at least 2 frames, got {}", F);
  // How far each frame's root must come down for its planted legs to reach.
  std::vector<double> drop(static_cast<size_t>(F));
  for (int64_t f = 0; f < F; ++f) {
    const auto& s = specs[static_cast<size_t>(f)];
    drop[static_cast<size_t>(f)] = std::max(0.0, s.root.y() - max_root_height(s, body));
  }
  // A smooth envelope above it: a running maximum over ±4 frames, Gaussian-smoothed (σ 2 frames),
  // then never below the frame's own need — so the root dips smoothly instead of kinking.
  const int k = 4;
  std::vector<double> wmax(drop.size()), smooth(drop.size());
  for (int64_t f = 0; f < F; ++f) {
    double m = 0;
    for (int64_t g = std::max<int64_t>(0, f - k); g <= std::min(F - 1, f + k); ++g)
      m = std::max(m, drop[static_cast<size_t>(g)]);
    wmax[static_cast<size_t>(f)] = m;
  }
  const double sigma = 2.0;
  for (int64_t f = 0; f < F; ++f) {
    double sw = 0, sv = 0;
    for (int64_t d = -8; d <= 8; ++d) {
      const int64_t g = std::clamp<int64_t>(f + d, 0, F - 1);
      const double wgt = std::exp(-0.5 * static_cast<double>(d * d) / (sigma * sigma));
      sw += wgt;
      sv += wgt * wmax[static_cast<size_t>(g)];
    }
    smooth[static_cast<size_t>(f)] = std::max(drop[static_cast<size_t>(f)], sv / sw);
  }
  Positions out(F, 22, Vec3::Zero());
  for (int64_t f = 0; f < F; ++f) {
    FrameSpec& s = specs[static_cast<size_t>(f)];
    s.root.y() -= smooth[static_cast<size_t>(f)];
    place(s, body, out.frame(f));
  }
  return out;
}

}  // namespace m23::data::proc
