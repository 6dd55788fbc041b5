// The shipped checkpoints (models/README.md), sampled as m23-sample samples them (per sample its
// own cameras from one seeded stream, 4 views, HumanML3D conventions: metres, y up, frame 0 at the
// origin facing +z, 30 fps); their motions do what their prompts say. Each prompt is sampled five
// times (one seeded stream); the median sample must pass, and every sample's figure is printed
// (MESSAGE) so a model that passes narrowly shows it.
//
// m23-small-bandai (m23-sample's default, trained on Bandai-Namco; the sampler's defaults: DDPM 100,
// guidance 1, the clip's height scale and the floor rule):
//   "a person walks forward"              the root goes more than 1 m forward (+z) in 4 s, at most
//                                         10% of its moving frames backwards;
//   "a person waves with the right hand"  the right wrist rises above the head;
//   "a person raises both hands"          both wrists rise above the head;
//   walks and waves stand on the floor: at most 2% of their frames hover (> 5 cm), the feet of
//   frame 0 within 5 cm of it (eval/physics.h).
// m23-small-procedural (the licence-free one, trained on the built-in procedural data; DDIM 25
// "leading", guidance 2.5 — MDM's scale, which this model follows "forward" and "jumps" much better
// with — per-frame heights, no floor rule: the settings its thresholds were measured with; the
// chirality rule, the default):
//   "a person walks forward"  the root ends more than 1 m ahead (+z) after 4 s;
//   "a person jumps"          the root rises more than 0.1 m above its height at frame 0;
//   "a person waves"          a wrist rises above the head.
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "diffusion/schedule.h"
#include "eval/physics.h"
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

const pipeline::TrainedModel& bandai() {
  static const pipeline::TrainedModel tm = pipeline::load_trained(M23_SHIPPED_CHECKPOINT);
  return tm;
}
const pipeline::TrainedModel& procedural() {
  static const pipeline::TrainedModel tm = pipeline::load_trained(M23_PROCEDURAL_CHECKPOINT);
  return tm;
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

}  // namespace

TEST_CASE(
    "shipped models: the checkpoints load; the Bandai one is m23-sample's default, its licence recorded") {
  for (const char* path : {M23_SHIPPED_CHECKPOINT, M23_PROCEDURAL_CHECKPOINT}) {
    INFO(path);
    REQUIRE(fs::exists(path));
    CHECK(fs::file_size(path) < 8u * 1024u * 1024u);  // "a few MB"
  }
  CHECK(bandai().step > 0);
  CHECK(procedural().step > 0);
  REQUIRE(bandai().config.licences.size() == 1);
  CHECK(bandai().config.licences[0].rfind("CC BY-NC 4.0", 0) == 0);
  CHECK(procedural().config.licences.empty());  // generated data, no licence
}

TEST_CASE("Bandai model: \"a person walks forward\" goes over 1 m forward in 4 s, on the floor") {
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

TEST_CASE("Bandai model: the wave raises the right wrist, \"both hands\" both, on the floor") {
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
