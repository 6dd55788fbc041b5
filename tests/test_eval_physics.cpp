// eval/physics: the physics metrics on hand-built SMPL-22 motions with known values (a body standing,
// sliding, hovering, sunk, on a cubic trajectory, with stretched bones), pooling over clips, the
// results-table keys, and the errors on bad input.
#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "eval/physics.h"
#include "eval/report.h"
#include "tensor/error.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::eval;
using m23::testing::error_of;

namespace {

struct P {
  double x, y, z;
};

// A standing body, metres, y up: the toes (10, 11) on the floor (y = 0), the ankles 8 cm above.
constexpr std::array<P, 22> kBody = {{
    {0.0, 0.95, 0.0},    // 0 pelvis
    {0.1, 0.90, 0.0},    // 1 left hip
    {-0.1, 0.90, 0.0},   // 2 right hip
    {0.0, 1.05, 0.0},    // 3 spine 1
    {0.1, 0.50, 0.0},    // 4 left knee
    {-0.1, 0.50, 0.0},   // 5 right knee
    {0.0, 1.20, 0.0},    // 6 spine 2
    {0.1, 0.08, 0.0},    // 7 left ankle
    {-0.1, 0.08, 0.0},   // 8 right ankle
    {0.0, 1.30, 0.0},    // 9 spine 3
    {0.1, 0.0, 0.12},    // 10 left toes
    {-0.1, 0.0, 0.12},   // 11 right toes
    {0.0, 1.50, 0.0},    // 12 neck
    {0.08, 1.42, 0.0},   // 13 left collar
    {-0.08, 1.42, 0.0},  // 14 right collar
    {0.0, 1.65, 0.0},    // 15 head
    {0.18, 1.42, 0.0},   // 16 left shoulder
    {-0.18, 1.42, 0.0},  // 17 right shoulder
    {0.45, 1.42, 0.0},   // 18 left elbow
    {-0.45, 1.42, 0.0},  // 19 right elbow
    {0.70, 1.42, 0.0},   // 20 left wrist
    {-0.70, 1.42, 0.0},  // 21 right wrist
}};

// F frames of the body; joint j at frame t is f(t, j, kBody[j]).
Tensor motion(int64_t F, const std::function<P(int64_t, int, P)>& f) {
  std::vector<float> v;
  for (int64_t t = 0; t < F; ++t)
    for (int j = 0; j < 22; ++j) {
      const P p = f(t, j, kBody[static_cast<size_t>(j)]);
      v.insert(v.end(), {static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)});
    }
  return Tensor::from_vector({F, 22, 3}, v);
}

Tensor shifted(int64_t F, double dy) {
  return motion(F, [dy](int64_t, int, P p) { return P{p.x, p.y + dy, p.z}; });
}

}  // namespace

TEST_CASE("physics: a body standing still on the floor is all zeros") {
  const ClipPhysics p = clip_physics(shifted(30, 0.0), 20.0);
  CHECK(p.frames == 30);
  CHECK(p.skating == 0.0);
  CHECK(p.penetration == 0.0);
  CHECK(p.floating == 0.0);
  CHECK(p.floating_share == 0.0);
  CHECK(p.jerk == 0.0);
  CHECK(p.bone_cv < 1e-12);
  CHECK(p.bone_cv_max < 1e-12);
  CHECK(p.first_feet_height == 0.0);
}

TEST_CASE("physics: a body sliding at 1 m/s with its feet on the floor skates in every step") {
  for (double fps : {20.0, 30.0}) {
    // x = t / fps metres: 1 m/s, the feet at y = 0 (toes) and 0.08 (ankles) throughout.
    const Tensor m = motion(40, [fps](int64_t t, int, P p) {
      return P{p.x + static_cast<double>(t) / fps, p.y, p.z};
    });
    const ClipPhysics r = clip_physics(m, fps);
    CHECK(r.skating == 1.0);
    // Constant velocity: no jerk but the float32 round-off of positions up to 2.7 m (at most
    // 8 · 1.2e-7 m per third difference, times fps³ <= 27000).
    CHECK(r.jerk < 0.03);
    CHECK(r.penetration == 0.0);
    CHECK(r.floating_share == 0.0);
    CHECK(r.bone_cv < 1e-5);
    // At 0.4 m/s (below the 0.5 m/s threshold) nothing skates; lifted 6 cm no foot touches.
    const Tensor slow = motion(40, [fps](int64_t t, int, P p) {
      return P{p.x + 0.4 * static_cast<double>(t) / fps, p.y, p.z};
    });
    CHECK(clip_physics(slow, fps).skating == 0.0);
    const Tensor lifted = motion(40, [fps](int64_t t, int, P p) {
      return P{p.x + static_cast<double>(t) / fps, p.y + 0.06, p.z};
    });
    CHECK(clip_physics(lifted, fps).skating == 0.0);
  }
  // Only the steps where the body moves skate: frames 0..9 still, 10..19 sliding (9 of 19 steps).
  const Tensor half = motion(20, [](int64_t t, int, P p) {
    return P{p.x + (t < 10 ? 0.0 : static_cast<double>(t - 10) / 20.0), p.y, p.z};
  });
  CHECK(clip_physics(half, 20.0).skating == doctest::Approx(9.0 / 19.0));
}

TEST_CASE("physics: hovering at 0.3 m floats, sunk 0.1 m penetrates") {
  const ClipPhysics hover = clip_physics(shifted(25, 0.3), 20.0);
  CHECK(hover.floating_share == 1.0);
  CHECK(hover.floating == doctest::Approx(0.3));
  CHECK(hover.penetration == 0.0);
  CHECK(hover.skating == 0.0);
  CHECK(hover.first_feet_height == doctest::Approx(0.3));  // the toes, 0.3 above their floor height
  // Hovering 4 cm (below the 5 cm threshold): floating height 0.04 but no floating frames.
  const ClipPhysics low = clip_physics(shifted(25, 0.04), 20.0);
  CHECK(low.floating == doctest::Approx(0.04));
  CHECK(low.floating_share == 0.0);
  // The first frame's feet height is the lowest foot joint: with the toes lifted 0.2, the ankles
  // (0.08) are the lowest.
  const Tensor toes_up = motion(10, [](int64_t, int j, P p) {
    return P{p.x, p.y + ((j == 10 || j == 11) ? 0.2 : 0.0), p.z};
  });
  CHECK(clip_physics(toes_up, 20.0).first_feet_height == doctest::Approx(0.08));

  const ClipPhysics sunk = clip_physics(shifted(25, -0.1), 20.0);
  CHECK(sunk.penetration == doctest::Approx(0.1));
  CHECK(sunk.floating == 0.0);
  CHECK(sunk.floating_share == 0.0);
  CHECK(sunk.first_feet_height == doctest::Approx(-0.1));
}

TEST_CASE("physics: jerk of x = t^3 is 6 m/s^3 at any frame rate") {
  for (double fps : {10.0, 30.0}) {
    const Tensor m = motion(12, [fps](int64_t t, int, P p) {
      const double s = static_cast<double>(t) / fps;
      return P{p.x + s * s * s, p.y, p.z};
    });
    const ClipPhysics r = clip_physics(m, fps);
    CHECK(r.jerk == doctest::Approx(6.0).epsilon(2e-3));
    // Twice the trajectory, twice the jerk; the same along z.
    const Tensor m2 = motion(12, [fps](int64_t t, int, P p) {
      const double s = static_cast<double>(t) / fps;
      return P{p.x, p.y, p.z + 2 * s * s * s};
    });
    CHECK(clip_physics(m2, fps).jerk == doctest::Approx(12.0).epsilon(2e-3));
  }
  // One joint moving (the head, x = t^3): the mean over 22 joints.
  const Tensor head = motion(12, [](int64_t t, int j, P p) {
    const double s = static_cast<double>(t) / 10.0;
    return P{p.x + (j == 15 ? s * s * s : 0.0), p.y, p.z};
  });
  CHECK(clip_physics(head, 10.0).jerk == doctest::Approx(6.0 / 22.0).epsilon(2e-3));
}

TEST_CASE("physics: bones stretched by a known factor in half the frames") {
  // Frames 0..9 the body, 10..19 scaled by k about the pelvis: every bone's lengths are l and k·l
  // in equal numbers, std/mean = (k − 1) / (k + 1).
  const double k = 1.2;
  const Tensor scaled = motion(20, [k](int64_t t, int, P p) {
    const double s = t < 10 ? 1.0 : k;
    const P r = kBody[0];
    return P{r.x + s * (p.x - r.x), r.y + s * (p.y - r.y), r.z + s * (p.z - r.z)};
  });
  const ClipPhysics a = clip_physics(scaled, 20.0);
  CHECK(a.bone_cv == doctest::Approx((k - 1) / (k + 1)).epsilon(1e-5));
  CHECK(a.bone_cv_max == doctest::Approx((k - 1) / (k + 1)).epsilon(1e-5));
  // Only the neck-head bone stretched (the head moved up by 0.15 · 0.2): the max is that bone's
  // value, the mean 1/21 of it.
  const Tensor neck = motion(20, [k](int64_t t, int j, P p) {
    return P{p.x, p.y + (j == 15 && t >= 10 ? (k - 1) * 0.15 : 0.0), p.z};
  });
  const ClipPhysics b = clip_physics(neck, 20.0);
  CHECK(b.bone_cv_max == doctest::Approx((k - 1) / (k + 1)).epsilon(1e-5));
  CHECK(b.bone_cv == doctest::Approx((k - 1) / (k + 1) / 21.0).epsilon(1e-5));
}

TEST_CASE("physics: a set pools frames, averages clips, and maps to the results-table keys") {
  // 10 frames hovering at 0.3 (floating 0.3, share 1) and 30 standing (0, 0): pooled over 40 frames.
  const std::vector<Tensor> clips = {shifted(10, 0.3), shifted(30, 0.0)};
  const ClipPhysics s = set_physics(clips, 20.0);
  CHECK(s.frames == 40);
  CHECK(s.floating_share == doctest::Approx(10.0 / 40.0));
  CHECK(s.floating == doctest::Approx(0.3 * 10.0 / 40.0));
  CHECK(s.first_feet_height == doctest::Approx(0.15));  // a mean over clips
  // Skating is pooled over steps: 20 sliding steps of 21 frames and 19 still steps of 20.
  const Tensor slide = motion(21, [](int64_t t, int, P p) {
    return P{p.x + static_cast<double>(t) / 20.0, p.y, p.z};
  });
  const std::vector<Tensor> mixed = {slide, shifted(20, 0.0)};
  CHECK(set_physics(mixed, 20.0).skating == doctest::Approx(20.0 / 39.0));

  const auto kv = physics_metrics(s);
  REQUIRE(kv.size() == 10);
  MethodResult r;
  for (const auto& [key, value] : kv) r.add(key, value);  // every key is a known metric
  CHECK(r.values.at("floating_share") == std::vector<double>{s.floating_share});
  CHECK(r.values.at("first_feet_height") == std::vector<double>{s.first_feet_height});
  for (const auto& [key, value] : kv) {
    bool physics_table = false;
    for (const auto& info : kMetrics)
      if (info.key == key) physics_table = info.table == 1;
    CHECK_MESSAGE(physics_table, std::string(key));
  }
}

TEST_CASE("physics: bad input is a clear error naming the function") {
  CHECK(error_of([] {
          clip_physics(Tensor::zeros({10, 21, 3}), 20.0);
        }).find("clip_physics: joints must be (F, 22, 3)") != std::string::npos);
  CHECK(error_of([] {
          clip_physics(Tensor::zeros({10, 66}), 20.0);
        }).find("clip_physics: joints must be") != std::string::npos);
  CHECK(error_of([] { clip_physics(shifted(10, 0), 0.0); }).find("clip_physics: fps 0") != std::string::npos);
  CHECK(error_of([] { clip_physics(shifted(10, 0), -20.0); }).find("clip_physics: fps -20") !=
        std::string::npos);
  CHECK(error_of([] { clip_physics(shifted(3, 0), 20.0); }).find("clip_physics: 3 frames, jerk needs") !=
        std::string::npos);
  CHECK(error_of([] { clip_physics(shifted(4, 0), 20.0); }) == m23::testing::kNoError);
  Tensor nan = shifted(6, 0).contiguous();
  nan.data()[(2 * 22 + 5) * 3 + 1] = std::nanf("");
  CHECK(error_of([&] { clip_physics(nan, 20.0); }).find("clip_physics: frame 2, joint 5 is not finite") !=
        std::string::npos);
  const std::vector<Tensor> with_short = {shifted(10, 0), shifted(2, 0)};
  CHECK(error_of([&] {
          set_physics(with_short, 20.0);
        }).find("set_physics: clip 1: clip_physics: 2 frames") != std::string::npos);
  CHECK(error_of([] { set_physics(std::vector<Tensor>{}, 20.0); }).find("set_physics: no clips") !=
        std::string::npos);
  CHECK(error_of([] { aggregate_physics(std::vector<ClipPhysics>{}); }).find("aggregate_physics: no clips") !=
        std::string::npos);
}

TEST_CASE("physics: backward locomotion, walking forward 0, backward 1, sideways and standing 0") {
  // kBody faces +z (its left at +x, its toes ahead): moving at v m/s along (vx, vz) for 60 frames at 30 fps.
  auto moving = [](double vx, double vz) {
    return motion(60, [vx, vz](int64_t t, int, P p) {
      const double s = static_cast<double>(t) / 30.0;
      return P{p.x + vx * s, p.y, p.z + vz * s};
    });
  };
  const ClipPhysics fwd = clip_physics(moving(0, 1.2), 30.0);
  CHECK(fwd.moving == 50);  // the frames t with t + 10 < 60
  CHECK(fwd.backward == 0.0);
  const ClipPhysics back = clip_physics(moving(0, -1.2), 30.0);
  CHECK(back.moving == 50);
  CHECK(back.backward == 1.0);
  CHECK(clip_physics(moving(1.2, 0), 30.0).backward == 0.0);      // sideways: 90 degrees
  CHECK(clip_physics(moving(-0.5, -1.0), 30.0).backward == 1.0);  // 153 degrees
  CHECK(clip_physics(moving(-1.0, -0.5), 30.0).backward == 0.0);  // 117 degrees
  const ClipPhysics slow = clip_physics(moving(0, -0.2), 30.0);   // below 0.25 m/s
  CHECK(slow.moving == 0);
  CHECK(slow.backward == 0.0);
  // At 20 fps the window is round(20 / 3) = 7 frames.
  CHECK(clip_physics(moving(0, -1.2), 20.0).moving == 53);
  // Pooled over moving frames: 50 forward + 50 backward + a still clip = 1/2.
  const std::array<ClipPhysics, 3> set = {fwd, back, slow};
  const ClipPhysics all = aggregate_physics(set);
  CHECK(all.moving == 100);
  CHECK(all.backward == doctest::Approx(0.5));
  bool listed = false;
  for (const auto& [k, v] : physics_metrics(all)) listed |= k == "backward" && v == all.backward;
  CHECK(listed);
}

TEST_CASE("physics: a mirror-image body (left and right swapped) is counted, the body itself is not") {
  const ClipPhysics body = clip_physics(shifted(20, 0.0), 20.0);
  CHECK(body.oriented == 20);
  CHECK(body.mirrored == 0.0);
  // Left and right joints swapped (the pairs of kSmpl22 mirroring): the hips now face -z, the toes +z.
  constexpr std::array<int, 22> swap = {0,  2,  1,  3,  5,  4,  6,  8,  7,  9,  11,
                                        10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20};
  const Tensor m =
      motion(20, [&](int64_t, int j, P) { return kBody[static_cast<size_t>(swap[static_cast<size_t>(j)])]; });
  const ClipPhysics mir = clip_physics(m, 20.0);
  CHECK(mir.oriented == 20);
  CHECK(mir.mirrored == 1.0);
  // The same body turned by 180 degrees is not mirrored; pooled over frames with the first: 1/2.
  const Tensor turned = motion(20, [](int64_t, int, P p) { return P{-p.x, p.y, -p.z}; });
  CHECK(clip_physics(turned, 20.0).mirrored == 0.0);
  const std::array<ClipPhysics, 2> set = {body, mir};
  CHECK(aggregate_physics(set).mirrored == doctest::Approx(0.5));
  CHECK(aggregate_physics(set).oriented == 40);
}
