// geometry/triangulation.h's recovery switches: height normalisation per frame vs one median
// scale per clip on views with one badly triangulated frame, and the Envelope floor rule on a
// drifting walk (back on the floor), a jump (the airborne frames stay airborne) and a clip already
// on the floor (unchanged).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "geometry/camera.h"
#include "geometry/local_motion.h"
#include "geometry/triangulation.h"
#include "tensor/rng.h"
#include "tests/test_geometry_cameras_util.h"

using namespace m23;
using namespace m23::geometry;
using m23::testing::max_abs_diff;
using m23::testing::synthetic_joints;

namespace {

// The root (joint 0) positions of joints (F, 22, 3) as (F, 3).
std::vector<Eigen::Vector3d> roots(const Tensor& j) {
  std::vector<Eigen::Vector3d> r;
  for (int64_t t = 0; t < j.size(0); ++t) r.emplace_back(j.at({t, 0, 0}), j.at({t, 0, 1}), j.at({t, 0, 2}));
  return r;
}

double max_root_diff(const Tensor& a, const Tensor& b) {
  const auto ra = roots(a), rb = roots(b);
  double d = 0;
  for (size_t t = 0; t < ra.size(); ++t) d = std::max(d, (ra[t] - rb[t]).norm());
  return d;
}

double lowest(const Tensor& j, int64_t t) {
  double lo = 1e9;
  for (int64_t k = 0; k < j.size(1); ++k) lo = std::min(lo, double(j.at({t, k, 1})));
  return lo;
}

// A walk on the floor: synthetic_joints with each frame's lowest joint put at y = 0, then raised by
// a gait-like 0..2 cm (the lowest point touches the floor half of every 1 s period).
Tensor walk_on_floor(int64_t frames) {
  Tensor j = synthetic_joints(frames).clone();
  for (int64_t t = 0; t < frames; ++t) {
    const double lift =
        0.02 * std::max(0.0, std::sin(2 * M_PI * static_cast<double>(t) / 30.0)) - lowest(j, t);
    for (int64_t k = 0; k < 22; ++k) j.set({t, k, 1}, float(j.at({t, k, 1}) + lift));
  }
  return j;
}

Tensor lift(const Tensor& j, const std::vector<double>& dy) {
  Tensor out = j.clone();
  for (int64_t t = 0; t < j.size(0); ++t)
    for (int64_t k = 0; k < 22; ++k) out.set({t, k, 1}, float(j.at({t, k, 1}) + dy[static_cast<size_t>(t)]));
  return out;
}

}  // namespace

TEST_CASE("height normalisation: frame scales each frame, clip one median scale that ignores an outlier") {
  const int64_t F = 61, bad = 30;
  const Tensor j = synthetic_joints(F);
  Generator g(5);
  const auto cams = sample_multiview_cameras(g);
  const LocalMotion2D lm = local_motion_2d(j, cams, Projection::Orthographic, 0);
  // Frame 30 badly triangulated: every joint collapsed onto the root in every view (its next-root
  // point, 21, kept): a height of about 0, so the per-frame scale is clamped to 5.
  Tensor broken = lm.x.clone();
  for (int64_t v = 0; v < 4; ++v)
    for (int64_t p = 0; p < 21; ++p) broken.set({v, bad, p, 0}, 0.f), broken.set({v, bad, p, 1}, 0.f);
  RecoverOptions none, frame, clip;
  none.box_size = frame.box_size = clip.box_size = lm.box_size;
  frame.height_norm = HeightNorm::Frame;
  clip.height_norm = HeightNorm::Clip;
  const Tensor local = local_motion_3d(recover_joints(broken, cams, Projection::Orthographic, none));
  const HeightNormalized hf = height_normalize(local, HeightNorm::Frame);
  const HeightNormalized hc = height_normalize(local, HeightNorm::Clip);
  const HeightNormalized hn = height_normalize(local, HeightNorm::None);
  CHECK(hf.scale.at({bad}) == doctest::Approx(kMaxHeightScale));
  std::vector<float> good;
  for (int64_t t = 0; t < F; ++t)
    if (t != bad) good.push_back(hf.scale.at({t}));
  std::sort(good.begin(), good.end());
  // 61 scales, one of them 5 (the largest): the median is the 31st, the 30th of the 60 good ones.
  for (int64_t t = 0; t < F; ++t) {
    CHECK(hc.scale.at({t}) == doctest::Approx(good[30]).epsilon(1e-6));
    CHECK(hn.scale.at({t}) == 1.0f);
  }
  CHECK(max_abs_diff(hn.points, local) == 0);
  CHECK(good.back() < 1.3 * good.front());
  // The recovered root: with one scale per clip the broken frame's offset is scaled as its
  // neighbours' and the trajectory is the clean one's; per frame it is multiplied by 5 / ~1.1 and
  // every later frame jumps.
  const Tensor clean_clip = recover_joints(lm.x, cams, Projection::Orthographic, clip);
  const Tensor clean_frame = recover_joints(lm.x, cams, Projection::Orthographic, frame);
  const Tensor bc = recover_joints(broken, cams, Projection::Orthographic, clip);
  CHECK(max_root_diff(bc, clean_clip) < 0.01);  // the median moves by at most one rank
  const Tensor clean_none = recover_joints(lm.x, cams, Projection::Orthographic, none);
  const double step_none = (roots(clean_none)[bad + 1] - roots(clean_none)[bad]).norm();
  CHECK((roots(bc)[bad + 1] - roots(bc)[bad]).norm() == doctest::Approx(step_none * good[30]).epsilon(1e-3));
  const Tensor bf = recover_joints(broken, cams, Projection::Orthographic, frame);
  const double jump = (roots(bf)[bad + 1] - roots(bf)[bad]).norm();
  const double clean_jump = (roots(clean_frame)[bad + 1] - roots(clean_frame)[bad]).norm();
  CHECK(jump > 3.5 * clean_jump);
  CHECK(max_root_diff(bf, clean_frame) > 0.05);
  CHECK(height_norm(height_norm_name(HeightNorm::Clip)) == HeightNorm::Clip);
  CHECK(m23::testing::error_of([] { (void)height_norm("per-frame"); }).find("clip") != std::string::npos);
}

TEST_CASE("floor envelope: a clip on the floor is unchanged, a drift is taken out, a jump stays airborne") {
  const int64_t F = 120;
  const Tensor walk = walk_on_floor(F);
  // Already on the floor: unchanged within 1 mm.
  CHECK(max_abs_diff(put_on_floor_envelope(walk), walk) < 1e-3);
  // The root height drifting up by 1 m over the clip (linearly, and a bent drift): back on the floor.
  std::vector<double> up(F), bent(F);
  for (int64_t t = 0; t < F; ++t) {
    const double u = static_cast<double>(t) / static_cast<double>(F - 1);
    up[static_cast<size_t>(t)] = u;
    bent[static_cast<size_t>(t)] = 1.6 * (1 - u) * (1 - u) - 0.3 * std::sin(3 * u);  // the shipped walk sinks
  }
  CHECK(max_abs_diff(put_on_floor_envelope(lift(walk, up)), walk) < 2e-3);
  const Tensor fixed_bent = put_on_floor_envelope(lift(walk, bent));
  // A strongly bent drift (the 1.6 m parabola) is followed everywhere, the clip's ends included.
  for (int64_t t = 0; t < F; ++t) {
    INFO("frame ", t);
    CHECK(std::abs(lowest(fixed_bent, t) - lowest(walk, t)) < 0.03);
  }
  // A jump: 0.3 s (9 frames) airborne, up to 40 cm, on top of the drift. The airborne frames stay
  // up, the others land on the floor.
  std::vector<double> jump(F, 0.0), both(F);
  for (int64_t t = 60; t < 69; ++t) {
    const double s = (static_cast<double>(t) - 59) / 10.0;
    jump[static_cast<size_t>(t)] = 1.6 * s * (1 - s);
  }
  for (int64_t t = 0; t < F; ++t)
    both[static_cast<size_t>(t)] = up[static_cast<size_t>(t)] + jump[static_cast<size_t>(t)];
  const Tensor jumped = lift(walk, jump);
  for (const Tensor& in : {jumped, lift(walk, both)}) {
    const Tensor out = put_on_floor_envelope(in);
    for (int64_t t = 0; t < F; ++t) {
      INFO("frame ", t);
      CHECK(std::abs(lowest(out, t) - lowest(jumped, t)) < 5e-3);
    }
    CHECK(lowest(out, 64) > 0.35);
  }
  // Floor values of a drift are the drift; the window's edge cases.
  const Tensor fl = floor_envelope(lift(walk, up));
  CHECK(fl.at({F - 1}) == doctest::Approx(1.0).epsilon(5e-3));
  CHECK(floor_envelope(walk.slice(0, 0, 1)).size(0) == 1);
  CHECK(max_abs_diff(put_on_floor_envelope(walk, 1), walk) < 0.021);  // a 1-frame window pins every frame
  CHECK(floor_mode(floor_mode_name(FloorMode::Envelope)) == FloorMode::Envelope);
  CHECK(m23::testing::error_of([] {
          (void)floor_envelope(Tensor::zeros({4, 22, 3}), 0);
        }).find("window") != std::string::npos);
  // recover_joints applies it after the root is integrated.
  Generator g(9);
  const auto cams = sample_multiview_cameras(g);
  const Tensor drifted = lift(walk, up);
  const LocalMotion2D lm = local_motion_2d(drifted, cams, Projection::Orthographic, 0);
  RecoverOptions ro;
  ro.box_size = lm.box_size;
  ro.floor = FloorMode::Envelope;
  const Tensor rec = recover_joints(lm.x, cams, Projection::Orthographic, ro);
  for (int64_t t = 0; t < F; t += 7) CHECK(std::abs(lowest(rec, t) - lowest(walk, t)) < 3e-3);
}
