#include "eval/physics.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "geometry/triangulation.h"
#include "tensor/error.h"

namespace m23::eval {

namespace {

constexpr int kJ = 22;

struct Vec {
  double x = 0, y = 0, z = 0;
};

double norm(const Vec& v) { return std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z); }

// The clip as doubles, p[t * 22 + j], after the checks.
std::vector<Vec> read_joints(const Tensor& joints, double fps, const char* where) {
  M23_CHECK(joints.defined(), "{}: an undefined tensor", where);
  M23_CHECK(joints.ndim() == 3 && joints.size(1) == kJ && joints.size(2) == 3,
            "{}: joints must be (F, 22, 3), got {}", where, joints.shape());
  M23_CHECK(std::isfinite(fps) && fps > 0, "{}: fps {} must be finite and > 0", where, fps);
  const int64_t F = joints.size(0);
  M23_CHECK(F >= 4, "{}: {} frames, jerk needs at least 4", where, F);
  const Tensor c = joints.contiguous();
  const float* d = c.data();
  std::vector<Vec> p(static_cast<size_t>(F * kJ));
  for (int64_t t = 0; t < F; ++t)
    for (int j = 0; j < kJ; ++j) {
      const float* q = d + (t * kJ + j) * 3;
      M23_CHECK(std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2]),
                "{}: frame {}, joint {} is not finite ({}, {}, {})", where, t, j, q[0], q[1], q[2]);
      p[static_cast<size_t>(t * kJ + j)] = {q[0], q[1], q[2]};
    }
  return p;
}

}  // namespace

ClipPhysics clip_physics(const Tensor& joints, double fps, const PhysicsOptions& o) {
  const std::vector<Vec> p = read_joints(joints, fps, "clip_physics");
  M23_CHECK(o.contact_height >= 0 && o.skate_speed >= 0 && o.float_height >= 0,
            "clip_physics: thresholds must be >= 0 (contact {}, speed {}, float {})", o.contact_height,
            o.skate_speed, o.float_height);
  const int64_t F = joints.size(0);
  auto at = [&](int64_t t, int j) -> const Vec& { return p[static_cast<size_t>(t * kJ + j)]; };
  ClipPhysics r;
  r.frames = F;

  // Skating: steps t -> t+1.
  int64_t skating = 0;
  for (int64_t t = 0; t + 1 < F; ++t) {
    bool skates = false;
    for (int j : kFootJoints) {
      const Vec &a = at(t, j), &b = at(t + 1, j);
      if (a.y > o.contact_height || b.y > o.contact_height) continue;
      const double speed = std::hypot(b.x - a.x, b.z - a.z) * fps;
      if (speed > o.skate_speed) skates = true;
    }
    skating += skates ? 1 : 0;
  }
  r.skating = static_cast<double>(skating) / static_cast<double>(F - 1);

  // The lowest joint of every frame.
  double pen = 0, flo = 0;
  int64_t floating = 0;
  for (int64_t t = 0; t < F; ++t) {
    double m = std::numeric_limits<double>::infinity();
    for (int j = 0; j < kJ; ++j) m = std::min(m, at(t, j).y);
    pen += std::max(0.0, -m);
    flo += std::max(0.0, m);
    floating += m > o.float_height ? 1 : 0;
  }
  r.penetration = pen / static_cast<double>(F);
  r.floating = flo / static_cast<double>(F);
  r.floating_share = static_cast<double>(floating) / static_cast<double>(F);

  // Jerk: the third difference, times fps³.
  double jerk = 0;
  for (int64_t t = 0; t + 3 < F; ++t)
    for (int j = 0; j < kJ; ++j) {
      const Vec &a = at(t, j), &b = at(t + 1, j), &c = at(t + 2, j), &d = at(t + 3, j);
      jerk +=
          norm({d.x - 3 * c.x + 3 * b.x - a.x, d.y - 3 * c.y + 3 * b.y - a.y, d.z - 3 * c.z + 3 * b.z - a.z});
    }
  r.jerk = jerk * fps * fps * fps / static_cast<double>((F - 3) * kJ);

  // Bone lengths: coefficient of variation per bone.
  double cv_sum = 0;
  std::vector<double> len(static_cast<size_t>(F));
  for (int j = 1; j < kJ; ++j) {
    const int parent = kSmplParents[static_cast<size_t>(j)];
    double mean = 0;
    for (int64_t t = 0; t < F; ++t) {
      const Vec &a = at(t, j), &b = at(t, parent);
      len[static_cast<size_t>(t)] = norm({a.x - b.x, a.y - b.y, a.z - b.z});
      mean += len[static_cast<size_t>(t)];
    }
    mean /= static_cast<double>(F);
    double var = 0;
    for (double l : len) var += (l - mean) * (l - mean);
    var /= static_cast<double>(F);
    const double cv = mean > 0 ? std::sqrt(var) / mean : 0.0;
    cv_sum += cv;
    r.bone_cv_max = std::max(r.bone_cv_max, cv);
  }
  r.bone_cv = cv_sum / (kJ - 1);

  r.first_feet_height = std::numeric_limits<double>::infinity();
  for (int j : kFootJoints) r.first_feet_height = std::min(r.first_feet_height, at(0, j).y);

  // The body's facing at t in xz, HumanML3D's cross((0, 1, 0), across).
  auto facing = [&](int64_t t) {
    const Vec &lh = at(t, 1), &rh = at(t, 2), &ls = at(t, 16), &rs = at(t, 17);
    const double ax = (rh.x - lh.x) + (rs.x - ls.x), az = (rh.z - lh.z) + (rs.z - ls.z);
    return std::pair<double, double>{az, -ax};
  };
  // Backward locomotion: the pelvis's displacement over w frames against the facing at t.
  const int64_t w = std::max<int64_t>(1, std::llround(fps / 3.0));
  int64_t backward = 0;
  for (int64_t t = 0; t + w < F; ++t) {
    const double dx = at(t + w, 0).x - at(t, 0).x, dz = at(t + w, 0).z - at(t, 0).z;
    const double d = std::hypot(dx, dz);
    if (d * fps / static_cast<double>(w) <= o.moving_speed) continue;
    const auto [fx, fz] = facing(t);
    const double fn = std::hypot(fx, fz);
    if (fn == 0) continue;
    ++r.moving;
    backward += (fx * dx + fz * dz) / (fn * d) < -0.5 ? 1 : 0;
  }
  r.backward = r.moving > 0 ? static_cast<double>(backward) / static_cast<double>(r.moving) : 0.0;

  // Mirror-image bodies: the facing of the hips and shoulders against the feet's direction (the
  // measure the chirality rule of geometry/triangulation.h acts on).
  const geometry::MirroredFrames m = geometry::mirrored_frames(joints);
  r.oriented = m.oriented;
  r.mirrored = m.share();
  return r;
}

ClipPhysics aggregate_physics(std::span<const ClipPhysics> clips) {
  M23_CHECK(!clips.empty(), "aggregate_physics: no clips");
  ClipPhysics r;
  double steps = 0, frames = 0, jerk_terms = 0, backward = 0, mirrored = 0;
  for (const ClipPhysics& c : clips) {
    M23_CHECK(c.frames >= 4, "aggregate_physics: a clip of {} frames (clip_physics needs at least 4)",
              c.frames);
    const auto F = static_cast<double>(c.frames);
    r.frames += c.frames;
    r.skating += c.skating * (F - 1);
    steps += F - 1;
    r.penetration += c.penetration * F;
    r.floating += c.floating * F;
    r.floating_share += c.floating_share * F;
    frames += F;
    r.jerk += c.jerk * (F - 3);
    jerk_terms += F - 3;
    r.bone_cv += c.bone_cv;
    r.bone_cv_max = std::max(r.bone_cv_max, c.bone_cv_max);
    r.first_feet_height += c.first_feet_height;
    backward += c.backward * static_cast<double>(c.moving);
    r.moving += c.moving;
    mirrored += c.mirrored * static_cast<double>(c.oriented);
    r.oriented += c.oriented;
  }
  r.mirrored = r.oriented > 0 ? mirrored / static_cast<double>(r.oriented) : 0.0;
  r.backward = r.moving > 0 ? backward / static_cast<double>(r.moving) : 0.0;
  const auto n = static_cast<double>(clips.size());
  r.skating /= steps;
  r.penetration /= frames;
  r.floating /= frames;
  r.floating_share /= frames;
  r.jerk /= jerk_terms;
  r.bone_cv /= n;
  r.first_feet_height /= n;
  return r;
}

ClipPhysics set_physics(std::span<const Tensor> clips, double fps, const PhysicsOptions& options) {
  M23_CHECK(!clips.empty(), "set_physics: no clips");
  std::vector<ClipPhysics> each;
  each.reserve(clips.size());
  for (size_t i = 0; i < clips.size(); ++i) {
    try {
      each.push_back(clip_physics(clips[i], fps, options));
    } catch (const Error& e) {
      throw Error(fmt::format("set_physics: clip {}: {}", i, e.what()));
    }
  }
  return aggregate_physics(each);
}

std::vector<std::pair<std::string_view, double>> physics_metrics(const ClipPhysics& p) {
  return {{"skating", p.skating},
          {"penetration", p.penetration},
          {"floating", p.floating},
          {"floating_share", p.floating_share},
          {"jerk", p.jerk},
          {"bone_cv", p.bone_cv},
          {"bone_cv_max", p.bone_cv_max},
          {"first_feet_height", p.first_feet_height},
          {"backward", p.backward},
          {"mirrored", p.mirrored}};
}

}  // namespace m23::eval
