// The shipped checkpoints (models/README.md), sampled with m23-sample's settings (per sample its
// own cameras, 4 views, HumanML3D conventions: metres, y up, frame 0 at the origin facing +z, 30 fps;
// the five samples of a prompt drawn from one seeded stream, where m23-sample gives each sample a
// stream of its own, pipeline::sample_seed); their motions do what their prompts say. Each prompt is
// sampled five times; the median sample must pass, and every sample's figure is printed
// (MESSAGE) so a model that passes narrowly shows it.
//
// m23-small-bandai (m23-sample's default, trained on all Bandai-Namco styles in 3D and Penn Action's
// videos in 2D; the sampler's defaults: DDPM 100, guidance 1, the clip's height scale, the floor and
// chirality rules). Each prompt's figures are measured on every sample, its own test must hold for
// the median sample, and the tests of the other prompts that contradict it must fail there (a model
// that ignores the text cannot pass):
//   "a person walks forward"       the root goes 1.5-7 m forward (+z) in 4 s; the wrists stay below
//                                  the head; it turns less than 30°; no jumping jacks;
//   "a person runs forward"        faster than the walk's median;
//   "a person turns left"          the facing turns left (towards +x) by more than 45°;
//   "a person jumps"               the root rises 0.1-0.8 m above frame 0's and comes down again
//                                  (the last frame's within 0.1 m), travelling less than 1 m;
//   "a person raises both hands"   both wrists above the head in at least 10% of the frames, not
//                                  travelling 1 m (nor the wave); no jumping jacks;
//   "a person waves the right hand" the right wrist above the head, the left never;
//   "a person does jumping jacks"  eval/pose_tests.h's jumping jacks test; the walk never passes it.
// Every sample of every prompt: frame 0's feet within 5 cm of the floor, floating (frames with the
// lowest joint above 5 cm) at most 2% or 1.5x the real clips' of that content, foot skating at
// most 1.5x and jerk at most 2x the real clips' (RealPhysics below: Bandai's clips of the content;
// measured at 20 fps, as m23-eval measures), bone lengths constant (cv < 1e-3, the skeleton fit).
// M23_SHIPPED_TEST_CHECKPOINT=FILE runs these tests on another checkpoint (a candidate). m23-small-procedural
// (the licence-free one, trained on the built-in procedural data; DDIM 25 "leading", guidance 2.5 — MDM's
// scale, which this model follows "forward" and "jumps" much better with — per-frame heights, no floor rule:
// the settings its thresholds were measured with; the chirality rule, the default):
//   "a person walks forward"  the root ends more than 1 m ahead (+z) after 4 s;
//   "a person jumps"          the root rises more than 0.1 m above its height at frame 0;
//   "a person waves"          a wrist rises above the head.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "diffusion/schedule.h"
#include "eval/physics.h"
#include "eval/pose_tests.h"
#include "geometry/resample.h"
#include "pipeline/sample.h"
#include "pipeline/trained_model.h"
#include "tensor/rng.h"

#if !defined(M23_SHIPPED_CHECKPOINT) || !defined(M23_PROCEDURAL_CHECKPOINT)
#error \
    "M23_SHIPPED_CHECKPOINT and M23_PROCEDURAL_CHECKPOINT must name the shipped checkpoints (tests/CMakeLists.txt)"
#endif

using namespace m23;
namespace fs = std::filesystem;

namespace {

constexpr int kSamples = 5;
constexpr int64_t kFrames = 120;  // 4 s at 30 fps

std::string shipped_path() {
  const char* c = std::getenv("M23_SHIPPED_TEST_CHECKPOINT");
  return c && *c ? c : M23_SHIPPED_CHECKPOINT;
}
const pipeline::TrainedModel& bandai() {
  static const pipeline::TrainedModel tm = pipeline::load_trained(shipped_path());
  return tm;
}
// Issue 15's model (trained with Penn Action's videos in 2D as well: its licences name it) is held to
// the cases "Bandai model: ..."; the model shipped before it (Bandai only, 2026-12-21) to the
// earlier cases "Bandai model of 2026-12-21: ...", until it is replaced. Each set says "skipped"
// for the other model.
bool penn_model();
bool skip_unless(bool run, const char* why) {
  if (!run) MESSAGE("skipped: " << std::string(why));
  return !run;
}
const pipeline::TrainedModel& procedural() {
  static const pipeline::TrainedModel tm = pipeline::load_trained(M23_PROCEDURAL_CHECKPOINT);
  return tm;
}

bool penn_model() {
  const auto& l = bandai().config.licences;
  return std::any_of(l.begin(), l.end(),
                     [](const std::string& x) { return x.find("Penn Action") != std::string::npos; });
}

// kSamples motions (F, 22, 3) for the prompt, drawn as m23-sample draws them with --seed seed: the
// Bandai model with m23-sample's defaults, the procedural one with the settings of its thresholds.
std::vector<Tensor> sample(const pipeline::TrainedModel& tm, const std::string& prompt, uint64_t seed) {
  const bool old = &tm == &procedural();
  pipeline::SampleOptions so;
  so.views = 4;
  so.frames = kFrames;
  so.consistency_block = !tm.model->config().multiview;
  double guidance = pipeline::kReleasedGuidance;
  pipeline::UncondCamera ucam = pipeline::UncondCamera::Zero;
  if (!old && penn_model()) so.skeleton_fit = geometry::SkeletonFitOptions{};  // m23-sample's default
  if (old) {
    so.sampler = {diffusion::SamplerKind::Ddim, 25, 0.0, diffusion::TimestepSpacing::Leading};
    so.height_norm = geometry::HeightNorm::Frame;
    so.floor = geometry::FloorMode::None;
    guidance = 2.5;
    ucam = pipeline::UncondCamera::Keep;
  }
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  Generator gen(seed);
  std::vector<Tensor> out;
  for (int k = 0; k < kSamples; ++k) {
    const auto cams = pipeline::sample_cameras(1, so.views, gen);
    const diffusion::Model model = pipeline::denoiser_model(
        *tm.model, *tm.text, {prompt}, pipeline::camera_embeddings(cams), guidance, ucam);
    out.push_back(pipeline::sample_motions(model, cams, tm.stats, schedule, so, gen)[0].joints);
  }
  return out;
}

float median(std::vector<float> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::string list(const std::vector<float>& v) {
  std::string s;
  for (float x : v) s += fmt::format("{}{:.2f}", s.empty() ? "" : " ", x);
  return s;
}

float at(const Tensor& j, int64_t f, int joint, int axis) { return j.data()[(f * 22 + joint) * 3 + axis]; }

// max over frames of fn(frame)
float max_over(const Tensor& j, const std::function<float(int64_t)>& fn) {
  float m = -1e30f;
  for (int64_t f = 0; f < j.size(0); ++f) m = std::max(m, fn(f));
  return m;
}

// The real clips' physics at 20 fps, which each prompt's samples are held to: foot skating (share
// of steps), floating share (frames with the lowest joint above 5 cm) and jerk (m/s^3). kAll: every
// test clip (m23-eval --real on experiments/scarce.sh's test_all split, REPORT.md "Motion quality
// II"); the others: Bandai's clips of the prompt's content, all styles and splits (m23-eval --real
// --all-captions --replications 1 on a split of the clips whose names have the content, e.g.
// dataset-[12]_walk_*: 125 walks, 154 runs, 106 left turns, 215 both-hands raises, 92 right-hand
// waves). Real walks "skate" 0.23 by this measure and real runs float 19% of their frames (their
// flight), so one all-clip figure for every prompt would fail real motion itself. Bandai has no
// jumps and no jumping jacks in 3D: they are held to the runs' figures (a flight phase is part of
// both). Each check takes the larger of the content's and the all-clip figure, and floating at
// least the 2%.
struct RealPhysics {
  double skating, floating_share, jerk;
};
constexpr RealPhysics kAll{0.086, 0.0, 65.9}, kRealWalk{0.233, 0.0, 99.3}, kRealRun{0.164, 0.193, 250.9},
    kRealTurn{0.253, 0.0, 106.5}, kRealBothHands{0.0, 0.0, 17.4}, kRealWave{0.0, 0.0, 27.7};

// What the tests read off one sample (joints (F, 22, 3) at 30 fps; SMPL-22: 0 pelvis, 15 head,
// 20/21 left/right wrist).
struct Figures {
  double forward = 0, travel = 0, turn_deg = 0, lift = 0, land = 0;
  double right_up = 0, left_up = 0, both_up_share = 0;
  bool jacks = false;
  eval::ClipPhysics physics, as_sampled;
};

double yaw_deg(const Tensor& j, int64_t f) {
  // HumanML3D's facing: cross(up, across), across = (r_hip - l_hip) + (r_shoulder - l_shoulder).
  const double ax = at(j, f, 2, 0) - at(j, f, 1, 0) + at(j, f, 17, 0) - at(j, f, 16, 0);
  const double az = at(j, f, 2, 2) - at(j, f, 1, 2) + at(j, f, 17, 2) - at(j, f, 16, 2);
  // cross((0, 1, 0), (ax, 0, az)) = (az, 0, -ax): the facing's x and z.
  return std::atan2(az, -ax) * 180.0 / 3.141592653589793;
}

Figures figures(const Tensor& j) {
  Figures r;
  const int64_t F = j.size(0);
  r.forward = at(j, F - 1, 0, 2) - at(j, 0, 0, 2);
  r.travel = std::hypot(at(j, F - 1, 0, 0) - at(j, 0, 0, 0), r.forward);
  // Facing over the first and the last 10 frames (a yaw of +z is 0; towards +x, the left, positive).
  auto mean_yaw = [&](int64_t a, int64_t b) {
    double sx = 0, sz = 0;
    for (int64_t f = a; f < b; ++f) {
      const double y = yaw_deg(j, f) * 3.141592653589793 / 180.0;
      sx += std::sin(y), sz += std::cos(y);
    }
    return std::atan2(sx, sz) * 180.0 / 3.141592653589793;
  };
  r.turn_deg = std::remainder(mean_yaw(F - 10, F) - mean_yaw(0, 10), 360.0);
  r.lift = max_over(j, [&](int64_t f) { return at(j, f, 0, 1); }) - at(j, 0, 0, 1);
  r.land = std::abs(at(j, F - 1, 0, 1) - at(j, 0, 0, 1));
  r.right_up = max_over(j, [&](int64_t f) { return at(j, f, 21, 1) - at(j, f, 15, 1); });
  r.left_up = max_over(j, [&](int64_t f) { return at(j, f, 20, 1) - at(j, f, 15, 1); });
  int64_t both = 0;
  for (int64_t f = 0; f < F; ++f) both += std::min(at(j, f, 20, 1), at(j, f, 21, 1)) > at(j, f, 15, 1);
  r.both_up_share = static_cast<double>(both) / static_cast<double>(F);
  r.jacks = eval::check_pose(eval::PoseTest::JumpingJacks, j, 30.0).pass;
  // Skating, hovering and jerk at 20 fps, as m23-eval measures every row (the real one too); the
  // bones and frame 0 on the joints as sampled.
  r.physics = eval::clip_physics(geometry::resample_fps(j, 30.0, 20.0), 20.0);
  r.as_sampled = eval::clip_physics(j, 30.0);
  return r;
}

// The prompt's samples' figures, printed, and the checks every sample must pass.
std::vector<Figures> sampled(const std::string& prompt, uint64_t seed, const RealPhysics& real) {
  std::vector<Figures> out;
  for (const Tensor& j : sample(bandai(), prompt, seed)) {
    REQUIRE(j.size(0) == kFrames);
    out.push_back(figures(j));
  }
  std::string rows;
  for (const Figures& f : out)
    rows += fmt::format(
        "\n  forward {:.2f} travel {:.2f} turn {:.0f} lift {:.2f} land {:.2f} right {:.2f} left {:.2f} both "
        "{:.2f} "
        "jacks {} | feet0 {:.3f} hover {:.3f} skate {:.3f} jerk {:.0f} bone cv {:.1e}",
        f.forward, f.travel, f.turn_deg, f.lift, f.land, f.right_up, f.left_up, f.both_up_share,
        f.jacks ? 1 : 0, f.physics.first_feet_height, f.physics.floating_share, f.physics.skating,
        f.physics.jerk, f.physics.bone_cv_max);
  MESSAGE("\"", prompt, "\" (", kSamples, " samples, seed ", seed, "):", rows);
  const double skating = 1.5 * std::max(real.skating, kAll.skating),
               jerk = 2.0 * std::max(real.jerk, kAll.jerk),
               floating = std::max(0.02, 1.5 * real.floating_share);
  for (const Figures& f : out) {
    CHECK(std::abs(f.as_sampled.first_feet_height) <= 0.05);
    CHECK(f.physics.floating_share <= floating);
    CHECK(f.physics.skating <= skating);
    CHECK(f.physics.jerk <= jerk);
    CHECK(f.as_sampled.bone_cv_max < 1e-3);
  }
  return out;
}

double median_of(const std::vector<Figures>& v, double Figures::*m) {
  std::vector<float> x;
  for (const Figures& f : v) x.push_back(static_cast<float>(f.*m));
  return median(x);
}
int count(const std::vector<Figures>& v, const std::function<bool(const Figures&)>& p) {
  return static_cast<int>(std::count_if(v.begin(), v.end(), p));
}

}  // namespace

TEST_CASE(
    "shipped models: the checkpoints load; the Bandai one is m23-sample's default, its licences recorded") {
  for (const std::string& path : {shipped_path(), std::string(M23_PROCEDURAL_CHECKPOINT)}) {
    INFO(path);
    REQUIRE(fs::exists(path));
    CHECK(fs::file_size(path) < 8u * 1024u * 1024u);  // "a few MB"
  }
  CHECK(bandai().step > 0);
  CHECK(procedural().step > 0);
  const auto& l = bandai().config.licences;
  CHECK(std::any_of(l.begin(), l.end(),
                    [](const std::string& s) { return s.find("CC BY-NC 4.0") != std::string::npos; }));
  CHECK(std::none_of(l.begin(), l.end(),
                     [](const std::string& s) { return s.find("CC BY-SA") != std::string::npos; }));
  CHECK(procedural().config.licences.empty());  // generated data, no licence
}

TEST_CASE("Bandai model: walks, runs, turns and jumps as asked, and not otherwise") {
  if (skip_unless(penn_model(), "the shipped model predates issue 15 (no Penn Action in its licences)"))
    return;
  const auto walk = sampled("a person walks forward", 1, kRealWalk);
  const auto run = sampled("a person runs forward", 2, kRealRun);
  const auto turn = sampled("a person turns left", 3, kRealTurn);
  const auto jump = sampled("a person jumps", 4, kRealRun);
  const double walk_forward = median_of(walk, &Figures::forward);
  CHECK(walk_forward >= 1.5);
  CHECK(walk_forward <= 7.0);
  CHECK(median_of(walk, &Figures::right_up) < 0);  // the wrists stay down
  CHECK(median_of(walk, &Figures::left_up) < 0);
  CHECK(count(walk, [](const Figures& f) { return std::abs(f.turn_deg) < 30; }) >= 3);
  CHECK(count(walk, [](const Figures& f) { return f.jacks; }) == 0);
  CHECK(median_of(run, &Figures::travel) > median_of(walk, &Figures::travel));
  CHECK(median_of(turn, &Figures::turn_deg) > 45);
  const double lift = median_of(jump, &Figures::lift);
  CHECK(lift >= 0.1);
  CHECK(lift <= 0.8);
  CHECK(median_of(jump, &Figures::land) <= 0.1);
  CHECK(median_of(jump, &Figures::travel) < 1.0);  // a jump, not a walk
  CHECK(median_of(walk, &Figures::lift) < 0.1);    // a walk, not a jump
}

TEST_CASE("Bandai model: both hands, the right hand, jumping jacks, and not otherwise") {
  if (skip_unless(penn_model(), "the shipped model predates issue 15 (no Penn Action in its licences)"))
    return;
  const auto both = sampled("a person raises both hands", 5, kRealBothHands);
  const auto wave = sampled("a person waves the right hand", 6, kRealWave);
  const auto jacks = sampled("a person does jumping jacks", 7, kRealRun);
  CHECK(median_of(both, &Figures::both_up_share) >= 0.1);
  CHECK(median_of(wave, &Figures::right_up) > 0);
  CHECK(median_of(wave, &Figures::left_up) < 0);          // the right hand, not the left
  CHECK(median_of(wave, &Figures::both_up_share) < 0.1);  // not both
  CHECK(count(jacks, [](const Figures& f) { return f.jacks; }) >= 3);
  CHECK(count(both, [](const Figures& f) { return f.jacks; }) <= 1);
  CHECK(median_of(jacks, &Figures::travel) < 1.0);
  CHECK(median_of(both, &Figures::travel) < 1.0);  // the hands, not a walk
  CHECK(median_of(wave, &Figures::travel) < 1.0);
}

TEST_CASE(
    "Bandai model of 2026-12-21: \"a person walks forward\" goes over 1 m forward in 4 s, on the floor") {
  if (skip_unless(!penn_model(), "the shipped model is issue 15's: the cases above test it")) return;
  std::vector<float> travel, forward, backward, hover;
  std::vector<eval::ClipPhysics> each;
  for (const Tensor& j : sample(bandai(), "a person walks forward", 1)) {
    REQUIRE(j.size(0) == kFrames);
    const float dx = at(j, kFrames - 1, 0, 0) - at(j, 0, 0, 0),
                dz = at(j, kFrames - 1, 0, 2) - at(j, 0, 0, 2);
    travel.push_back(std::hypot(dx, dz));
    forward.push_back(dz);
    each.push_back(eval::clip_physics(j, 30.0));
    backward.push_back(static_cast<float>(each.back().backward));
    hover.push_back(static_cast<float>(each.back().floating_share));
  }
  MESSAGE("walk: travel (m) ", list(travel), "; forward (+z) ", list(forward), "; backward locomotion ",
          list(backward), "; hovering share ", list(hover));
  CHECK(median(travel) > 1.0f);
  CHECK(median(forward) > 1.0f);  // forward, the way it faces (the chirality rule)
  const eval::ClipPhysics all = eval::aggregate_physics(each);
  CHECK(all.backward <= 0.1);
  CHECK(all.floating_share <= 0.02);
  for (const auto& p : each) CHECK(std::abs(p.first_feet_height) <= 0.05);
}

TEST_CASE("Bandai model of 2026-12-21: the wave raises the right wrist, \"both hands\" both, on the floor") {
  if (skip_unless(!penn_model(), "the shipped model is issue 15's: the cases above test it")) return;
  std::vector<float> right, both, hover;  // SMPL-22: 15 head, 20 left wrist, 21 right wrist
  std::vector<eval::ClipPhysics> each;
  for (const Tensor& j : sample(bandai(), "a person waves with the right hand", 3)) {
    right.push_back(max_over(j, [&](int64_t f) { return at(j, f, 21, 1) - at(j, f, 15, 1); }));
    each.push_back(eval::clip_physics(j, 30.0));
    hover.push_back(static_cast<float>(each.back().floating_share));
  }
  for (const Tensor& j : sample(bandai(), "a person raises both hands", 4))
    both.push_back(
        max_over(j, [&](int64_t f) { return std::min(at(j, f, 20, 1), at(j, f, 21, 1)) - at(j, f, 15, 1); }));
  MESSAGE("wave: right wrist above the head (m) ", list(right), "; hovering share ", list(hover),
          "; both hands: the lower wrist above the head (m) ", list(both));
  CHECK(median(right) > 0.0f);
  CHECK(median(both) > 0.0f);
  CHECK(eval::aggregate_physics(each).floating_share <= 0.02);
  for (const auto& p : each) CHECK(std::abs(p.first_feet_height) <= 0.05);
}

TEST_CASE("procedural model: \"a person walks forward\" moves the root forward over 1 m in 4 s") {
  std::vector<float> forward, sideways;
  for (const Tensor& j : sample(procedural(), "a person walks forward", 1)) {
    REQUIRE(j.size(0) == kFrames);
    forward.push_back(at(j, kFrames - 1, 0, 2) - at(j, 0, 0, 2));
    sideways.push_back(at(j, kFrames - 1, 0, 0) - at(j, 0, 0, 0));
  }
  MESSAGE("walk: forward (m) ", list(forward), "; sideways ", list(sideways));
  CHECK(median(forward) > 1.0f);
}

TEST_CASE("procedural model: \"a person jumps\" lifts the root") {
  std::vector<float> lift;
  for (const Tensor& j : sample(procedural(), "a person jumps", 2))
    lift.push_back(max_over(j, [&](int64_t f) { return at(j, f, 0, 1); }) - at(j, 0, 0, 1));
  MESSAGE("jump: root lift (m) ", list(lift));
  CHECK(median(lift) > 0.1f);
}

TEST_CASE("procedural model: \"a person waves\" raises a wrist above the head") {
  std::vector<float> above;  // SMPL-22: 15 head, 20 left wrist, 21 right wrist
  for (const Tensor& j : sample(procedural(), "a person waves", 3))
    above.push_back(
        max_over(j, [&](int64_t f) { return std::max(at(j, f, 20, 1), at(j, f, 21, 1)) - at(j, f, 15, 1); }));
  MESSAGE("wave: highest wrist above the head (m) ", list(above));
  CHECK(median(above) > 0.0f);
}
