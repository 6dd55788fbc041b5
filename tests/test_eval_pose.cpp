// eval/pose_tests: each action's pose test on hand-built SMPL-22 motions that do the action (pass)
// and on near misses that lack one defining part (fail): half a movement, the wrong side up, the
// wrong speed, a walk, standing still; on real Bandai-Namco motions none of which is one of these
// actions (every test must fail on them: the false-positive rate); the gait measures on a walk of
// known speed and cadence; and the errors.
#include <doctest/doctest.h>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

#include "data/import_bandai.h"
#include "data/layout.h"
#include "eval/pose_tests.h"
#include "tensor/error.h"
#include "tests/skip.h"
#include "tests/test_datasets_util.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::eval;
using m23::testing::error_of;
using V3 = Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kFps = 30;

// A person standing with the arms hanging, facing +z, the body's left at +x, toes on the floor.
std::array<V3, 22> standing() {
  return {V3(0.0, 0.95, 0.0),  V3(0.1, 0.90, 0.0),   V3(-0.1, 0.90, 0.0),  V3(0.0, 1.05, 0.0),
          V3(0.1, 0.50, 0.0),  V3(-0.1, 0.50, 0.0),  V3(0.0, 1.20, 0.0),   V3(0.1, 0.08, 0.0),
          V3(-0.1, 0.08, 0.0), V3(0.0, 1.30, 0.0),   V3(0.1, 0.0, 0.12),   V3(-0.1, 0.0, 0.12),
          V3(0.0, 1.50, 0.0),  V3(0.08, 1.42, 0.0),  V3(-0.08, 1.42, 0.0), V3(0.0, 1.65, 0.0),
          V3(0.18, 1.42, 0.0), V3(-0.18, 1.42, 0.0), V3(0.20, 1.14, 0.0),  V3(-0.20, 1.14, 0.0),
          V3(0.21, 0.88, 0.0), V3(-0.21, 0.88, 0.0)};
}
using Pose = std::array<V3, 22>;

Tensor motion(int64_t frames, const std::function<Pose(double)>& pose_at) {
  std::vector<float> v;
  for (int64_t t = 0; t < frames; ++t) {
    const Pose p = pose_at(static_cast<double>(t) / kFps);
    for (const V3& j : p)
      for (int k = 0; k < 3; ++k) v.push_back(static_cast<float>(j[k]));
  }
  return Tensor::from_vector({frames, 22, 3}, v);
}

// Rotates the joints `which` of p about the axis through `pivot`.
void rotate(Pose& p, const std::vector<int>& which, const V3& pivot, const V3& axis, double angle) {
  const Eigen::AngleAxisd r(angle, axis.normalized());
  for (int j : which) p[static_cast<size_t>(j)] = pivot + r * (p[static_cast<size_t>(j)] - pivot);
}
void rotate_all(Pose& p, const V3& pivot, const V3& axis, double angle) {
  std::vector<int> all(22);
  for (int j = 0; j < 22; ++j) all[static_cast<size_t>(j)] = j;
  rotate(p, all, pivot, axis, angle);
}
const std::vector<int> kLeftArm = {18, 20}, kRightArm = {19, 21}, kLeftLeg = {4, 7, 10},
                       kRightLeg = {5, 8, 11};
const std::vector<int> kUpper = {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};

bool passes(PoseTest t, const Tensor& m) { return check_pose(t, m, kFps).pass; }

// Jumping jacks at `rate` jacks per second: the arms swing out and up (to arm_deg from hanging),
// the legs out (leg_deg each), the whole body bouncing 5 cm; `jacks` of them.
Tensor jacks(double jacks_n, double arm_deg = 170, double leg_deg = 20, double rate = 1.0) {
  const auto frames = static_cast<int64_t>(std::lround(jacks_n / rate * kFps)) + 1;
  return motion(frames, [=](double s) {
    Pose p = standing();
    const double open = 0.5 * (1 - std::cos(2 * kPi * rate * s));
    rotate(p, kLeftArm, p[16], V3::UnitZ(), arm_deg * kPi / 180 * open);
    rotate(p, kRightArm, p[17], V3::UnitZ(), -arm_deg * kPi / 180 * open);
    rotate(p, kLeftLeg, p[1], V3::UnitZ(), leg_deg * kPi / 180 * open);
    rotate(p, kRightLeg, p[2], V3::UnitZ(), -leg_deg * kPi / 180 * open);
    for (V3& j : p) j.y() += 0.05 * std::sin(2 * kPi * rate * s);
    return p;
  });
}

// Squats to `depth` metres (the upper body moves down, the knees forward), `reps` of them in 2 s each;
// `lying`: the body first laid on its back.
Tensor squats(double depth, double reps = 2) {
  return motion(static_cast<int64_t>(reps * 2 * kFps) + 1, [=](double s) {
    Pose p = standing();
    const double d = depth * 0.5 * (1 - std::cos(kPi * s));
    for (int j : kUpper) p[static_cast<size_t>(j)].y() -= d;
    for (int j : {0, 1, 2}) p[static_cast<size_t>(j)] += V3(0, -d, -0.3 * d);
    for (int j : {4, 5}) p[static_cast<size_t>(j)] += V3(0, -0.3 * d, 0.5 * d);
    return p;
  });
}

// Lying face down (the body turned about the ankles' axis), the body raised from 5° to 20° and
// lowered, `reps` times in 1.5 s each; face_up lays it on its back instead.
Tensor pushups(double reps = 3, bool face_up = false, double high_deg = 20) {
  return motion(static_cast<int64_t>(reps * 1.5 * kFps) + 1, [=](double s) {
    Pose p = standing();
    const V3 ankles = 0.5 * (p[7] + p[8]);
    const double lift = (5 + (high_deg - 5) * 0.5 * (1 - std::cos(2 * kPi * s / 1.5))) * kPi / 180;
    // +90° about +x takes the head to +z and the chest (+z) to −y: face down.
    rotate_all(p, ankles, V3::UnitX(), face_up ? -(kPi / 2 - lift) : kPi / 2 - lift);
    return p;
  });
}

// Lying on the back, the trunk raised about the pelvis to peak_deg and lowered, in 2 s each.
Tensor situps(double reps = 2, double peak_deg = 75, bool face_down = false) {
  return motion(static_cast<int64_t>(reps * 2 * kFps) + 1, [=](double s) {
    Pose p = standing();
    rotate_all(p, V3(0, 0.08, 0), V3::UnitX(), face_down ? kPi / 2 : -kPi / 2);  // lying
    for (V3& j : p) j.y() += 0.02;
    const double up = peak_deg * kPi / 180 * 0.5 * (1 - std::cos(kPi * s));
    rotate(p, kUpper, p[0], V3::UnitX(), face_down ? -up : up);
    return p;
  });
}

// A golf swing: the hands together in front of the body, from address (below the pelvis) up to
// the top of the backswing (above the shoulders), down through impact and up to the finish.
// `apart`: the hands this far apart; `walk`: the body travelling forward at 1 m/s.
Tensor golf(double apart = 0.0, double walk = 0.0) {
  return motion(static_cast<int64_t>(3 * kFps) + 1, [=](double s) {
    Pose p = standing();
    // the hands' height: 0.75 (address) -> 1.75 (top, s = 1) -> 0.75 (impact, s = 1.6) -> 1.6 (finish)
    const double h = s < 1     ? 0.75 + 1.0 * s
                     : s < 1.6 ? 1.75 - (s - 1) / 0.6
                               : 0.75 + 0.85 * std::min(1.0, (s - 1.6) / 0.8);
    const double side = s < 1     ? -0.5 * s
                        : s < 1.6 ? -0.5 + (s - 1) / 0.6 * 0.5
                                  : 0.5 * std::min(1.0, (s - 1.6) / 0.8);
    p[20] = V3(side + apart / 2, h, 0.35);
    p[21] = V3(side - apart / 2, h, 0.35);
    p[18] = 0.5 * (p[16] + p[20]);
    p[19] = 0.5 * (p[17] + p[21]);
    for (V3& j : p) j.z() += walk * s;
    return p;
  });
}

// A serve: the left hand tosses (above the shoulders at 0.5-1.3 s), the right wrist reaches
// reach m above the head at 1.5 s and comes down below the shoulders in `down` s.
Tensor serve(double reach = 0.45, double down = 0.3, bool toss = true) {
  return motion(static_cast<int64_t>(3 * kFps) + 1, [=](double s) {
    Pose p = standing();
    if (toss && s > 0.5 && s < 1.3) p[20] = V3(0.2, 1.9, 0.1);
    const double head = p[15].y();
    double y = 0.88;
    if (s >= 0.8 && s <= 1.5) y = 0.88 + (head + reach - 0.88) * (s - 0.8) / 0.7;
    if (s > 1.5) y = std::max(0.88, head + reach - (head + reach - 1.3) * (s - 1.5) / down);
    p[21] = V3(-0.25, y, 0.1);
    p[19] = 0.5 * (p[17] + p[21]);
    return p;
  });
}

Tensor walk(double seconds = 4) {
  return geometry::to_tensor(m23::testing::walking_clip(static_cast<int64_t>(seconds * kFps), kFps, 0.0));
}
Tensor still(double seconds = 3) {
  return motion(static_cast<int64_t>(seconds * kFps), [](double) { return standing(); });
}

}  // namespace

TEST_CASE("the standing height comes from the bones, whatever the pose") {
  const double h = standing_height(still());
  // leg 0.4 + 0.42 = 0.82 (left hip 0.9 -> knee 0.5 -> ankle 0.08), spine 0.1 + 0.15 + 0.1 + 0.2 + 0.15 =
  // 0.70, + 0.18.
  CHECK(h == doctest::Approx(0.82 + 0.70 + 0.18).epsilon(1e-6));
  CHECK(standing_height(pushups()) == doctest::Approx(h).epsilon(1e-6));  // lying: the same bones
}

TEST_CASE("jumping jacks: open and closed alternate; half a jack, arms only or legs only fail") {
  CHECK(passes(PoseTest::JumpingJacks, jacks(3)));
  CHECK(passes(PoseTest::JumpingJacks, jacks(2)));
  CHECK_FALSE(passes(PoseTest::JumpingJacks, jacks(1)));          // open once: one jack, not alternating
  CHECK_FALSE(passes(PoseTest::JumpingJacks, jacks(3, 170, 3)));  // the legs stay together
  CHECK_FALSE(passes(PoseTest::JumpingJacks, jacks(3, 60, 20)));  // the arms only to the side
  CHECK_FALSE(passes(PoseTest::JumpingJacks, walk()));
  CHECK_FALSE(passes(PoseTest::JumpingJacks, still()));
  const PoseCheck c = check_pose(PoseTest::JumpingJacks, jacks(3), kFps);
  CHECK(c.figures.find("OCOC") != std::string::npos);
}

TEST_CASE("squat: the pelvis goes down a quarter of the height and up again, the trunk up") {
  CHECK(passes(PoseTest::Squat, squats(0.55)));
  CHECK_FALSE(passes(PoseTest::Squat, squats(0.30)));       // 0.3 m is 18% of 1.7 m
  CHECK_FALSE(passes(PoseTest::Squat, squats(0.55, 0.5)));  // down only, not up again
  CHECK_FALSE(passes(PoseTest::Squat, situps()));           // lying: the pelvis is low, the trunk is not up
  CHECK_FALSE(passes(PoseTest::Squat, walk()));
}

TEST_CASE("push-up: horizontal, face down, the chest moving; face up, standing or too little fail") {
  CHECK(passes(PoseTest::PushUp, pushups()));
  CHECK_FALSE(passes(PoseTest::PushUp, pushups(3, true)));      // on the back
  CHECK_FALSE(passes(PoseTest::PushUp, pushups(3, false, 6)));  // hardly moving: 5° -> 6°
  CHECK_FALSE(passes(PoseTest::PushUp, still()));
  CHECK_FALSE(passes(PoseTest::PushUp, walk()));
}

TEST_CASE("sit-up: lying on the back, the trunk up and down again") {
  CHECK(passes(PoseTest::SitUp, situps()));
  CHECK_FALSE(passes(PoseTest::SitUp, situps(0.5)));          // rises once and stays
  CHECK_FALSE(passes(PoseTest::SitUp, situps(2, 40)));        // never sits up
  CHECK_FALSE(passes(PoseTest::SitUp, situps(2, 75, true)));  // face down: not lying on the back
  CHECK_FALSE(passes(PoseTest::SitUp, still()));
  CHECK_FALSE(passes(PoseTest::SitUp, squats(0.55)));
}

TEST_CASE("golf swing: the hands together, low-high-low, the feet planted") {
  CHECK(passes(PoseTest::GolfSwing, golf()));
  CHECK_FALSE(passes(PoseTest::GolfSwing, golf(0.5)));       // the hands apart
  CHECK_FALSE(passes(PoseTest::GolfSwing, golf(0.0, 1.0)));  // walking
  CHECK_FALSE(passes(PoseTest::GolfSwing, still()));         // hands together? no: 0.42 m apart
  CHECK_FALSE(passes(PoseTest::GolfSwing, jacks(3)));
}

TEST_CASE("tennis serve: the toss, the hit high above the head and a fast swing through") {
  CHECK(passes(PoseTest::TennisServe, serve()));
  CHECK_FALSE(passes(PoseTest::TennisServe, serve(0.45, 1.2)));         // lowered slowly: a raised hand
  CHECK_FALSE(passes(PoseTest::TennisServe, serve(0.45, 0.3, false)));  // no toss
  CHECK_FALSE(passes(PoseTest::TennisServe, serve(0.15)));              // not high enough
  CHECK_FALSE(passes(PoseTest::TennisServe, jacks(3)));  // both wrists high, but lowered with the other
  CHECK_FALSE(passes(PoseTest::TennisServe, walk()));
}

TEST_CASE("the tests do not depend on the frame rate they are given, only on time") {
  // The thresholds are in seconds: a serve whose swing through takes 0.3 s at 30 fps passes; the same
  // frames read at 10 fps take 0.9 s, slower than the 0.5 s allowed, and fail.
  const Tensor j = jacks(3);
  CHECK(check_pose(PoseTest::JumpingJacks, j, kFps).pass);
  const Tensor s = serve(0.45, 0.3);
  CHECK(check_pose(PoseTest::TennisServe, s, kFps).pass);
  CHECK_FALSE(check_pose(PoseTest::TennisServe, s, 10).pass);
}

TEST_CASE("no real Bandai-Namco motion passes any of the tests (none of them is one of these actions)") {
  const std::filesystem::path root = std::filesystem::path(M23_SHARED_DIR) / "data" / "bandai";
  if (!std::filesystem::is_regular_file(root / "clips.tsv")) {
    m23::testing::skip((root / "clips.tsv").string() + " not found");
    return;
  }
  // Every other take of clips.tsv (all contents and styles of both datasets: walks, runs, turns,
  // raised and waving hands, bows, kicks, dances).
  data::BandaiImportOptions o;
  {
    std::ifstream f(root / "clips.tsv");
    std::string line;
    std::getline(f, line);
    for (int64_t k = 0; std::getline(f, line); ++k)
      if (k % 2 == 0)
        o.only.push_back(std::filesystem::path(line.substr(0, line.find('\t'))).stem().string());
  }
  const data::Imported3D d = data::import_bandai(root, o);
  int64_t checked = 0;
  for (const auto& c : d.clips) {
    const Tensor j = geometry::to_tensor(c.joints);
    if (j.size(0) < 4) continue;
    for (const auto& name : pose_test_names()) {
      const PoseCheck r = check_pose(pose_test(name), j, c.fps);
      INFO(c.name << " " << name << ": " << r.figures);
      CHECK_FALSE(r.pass);
    }
    ++checked;
  }
  MESSAGE(checked << " Bandai-Namco clips x " << pose_test_names().size() << " tests");
  CHECK(checked > 700);
}

TEST_CASE("gait: speed, steps and cadence of a walk of known pace") {
  // walking_clip: 0.4 m/s straight ahead, the legs swinging with sin(5 t): a step every π/5 s.
  const Gait g = measure_gait(walk(6), kFps);
  CHECK(g.speed == doctest::Approx(0.4).epsilon(0.01));
  const double expected_steps = 6.0 / (kPi / 5);  // 9.5 in 6 s
  CHECK(std::abs(static_cast<double>(g.steps) - expected_steps) <= 1.0);
  CHECK(g.cadence == doctest::Approx(60.0 / (kPi / 5)).epsilon(0.12));
  CHECK(g.step_length == doctest::Approx(0.4 * kPi / 5).epsilon(0.12));
  const Gait s = measure_gait(still(), kFps);
  CHECK(s.speed == 0);
  CHECK(s.steps == 0);
  CHECK(s.step_length == 0);
}

TEST_CASE("bad input is an error naming what is wrong") {
  CHECK(error_of([] { pose_test("cartwheel"); }).find("known: jumping_jacks") != std::string::npos);
  CHECK(error_of([] {
          check_pose(PoseTest::Squat, Tensor::zeros({10, 21, 3}), kFps);
        }).find("(F, 22, 3)") != std::string::npos);
  CHECK(error_of([] { check_pose(PoseTest::Squat, still(), 0); }).find("fps") != std::string::npos);
  CHECK(error_of([] {
          check_pose(PoseTest::Squat, Tensor::zeros({3, 22, 3}), kFps);
        }).find("3 frames") != std::string::npos);
  Tensor bad = still();
  bad.data()[5 * 66 + 3 * 3 + 1] = std::nanf("");
  CHECK(error_of([&] { measure_gait(bad, kFps); }).find("frame 5, joint 3") != std::string::npos);
  CHECK(std::string(pose_test_name(PoseTest::GolfSwing)) == "golf_swing");
}
