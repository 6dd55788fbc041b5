// The shipped checkpoint (models/, m23-sample's default, trained by m23-train on the built-in
// procedural data): sampled as m23-sample samples it (per sample its own cameras from one seeded
// stream, 4 views, DDIM 25 steps and classifier-free guidance 2.5 as the README's quickstart; 2.5 is
// MDM's scale: this small model follows "forward" and "jumps" much better with it than at the
// released run's 1.0, see models/README.md), its motions do what their prompts say in HumanML3D conventions
// (metres, y up, frame 0 at the origin facing +z, 30 fps):
//   "a person walks forward"  the root ends more than 1 m ahead (+z) after 4 s;
//   "a person jumps"          the root rises more than 0.1 m above its height at frame 0;
//   "a person waves"          a wrist rises above the head.
// Each prompt is sampled five times (one seeded stream); the median sample must pass, and every
// sample's figure is printed (MESSAGE) so a model that passes narrowly shows it.
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "diffusion/schedule.h"
#include "pipeline/sample.h"
#include "pipeline/trainer.h"
#include "tensor/rng.h"

#ifndef M23_SHIPPED_CHECKPOINT
#error "M23_SHIPPED_CHECKPOINT must name the shipped checkpoint (tests/CMakeLists.txt)"
#endif

using namespace m23;
namespace fs = std::filesystem;

namespace {

constexpr int kSamples = 5;
constexpr double kGuidance = 2.5;
constexpr int64_t kFrames = 120;  // 4 s at 30 fps

const pipeline::TrainedModel& shipped() {
  static const pipeline::TrainedModel tm = pipeline::load_trained(M23_SHIPPED_CHECKPOINT);
  return tm;
}

// kSamples motions (F, 22, 3) for the prompt, drawn as m23-sample draws them with --seed seed.
std::vector<Tensor> sample(const std::string& prompt, uint64_t seed) {
  const pipeline::TrainedModel& tm = shipped();
  pipeline::SampleOptions so;
  so.views = 4;
  so.frames = kFrames;
  so.consistency_block = !tm.model->config().multiview;
  // The settings the thresholds were measured with before issue 13's switches: diffusers' leading
  // spacing, the unconditional rows keeping the cameras, per-frame heights, no floor rule.
  so.sampler = {diffusion::SamplerKind::Ddim, 25, 0.0, diffusion::TimestepSpacing::Leading};
  so.height_norm = geometry::HeightNorm::Frame;
  so.floor = geometry::FloorMode::None;
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  Generator gen(seed);
  std::vector<Tensor> out;
  for (int k = 0; k < kSamples; ++k) {
    const auto cams = pipeline::sample_cameras(1, so.views, gen);
    const diffusion::Model model =
        pipeline::denoiser_model(*tm.model, *tm.text, {prompt}, pipeline::camera_embeddings(cams), kGuidance,
                                 pipeline::UncondCamera::Keep);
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

TEST_CASE("shipped model: the checkpoint loads and is m23-sample's default") {
  REQUIRE(fs::exists(M23_SHIPPED_CHECKPOINT));
  const pipeline::TrainedModel& tm = shipped();
  CHECK(tm.step > 0);
  CHECK(fs::file_size(M23_SHIPPED_CHECKPOINT) < 8u * 1024u * 1024u);  // "a few MB"
}

TEST_CASE("shipped model: \"a person walks forward\" moves the root forward over 1 m in 4 s") {
  std::vector<float> forward, sideways;
  for (const Tensor& j : sample("a person walks forward", 1)) {
    REQUIRE(j.size(0) == kFrames);
    forward.push_back(at(j, kFrames - 1, 0, 2) - at(j, 0, 0, 2));
    sideways.push_back(at(j, kFrames - 1, 0, 0) - at(j, 0, 0, 0));
  }
  MESSAGE("walk: forward (m) ", list(forward), "; sideways ", list(sideways));
  CHECK(median(forward) > 1.0f);
}

TEST_CASE("shipped model: \"a person jumps\" lifts the root") {
  std::vector<float> lift;
  for (const Tensor& j : sample("a person jumps", 2))
    lift.push_back(max_over(j, [&](int64_t f) { return at(j, f, 0, 1); }) - at(j, 0, 0, 1));
  MESSAGE("jump: root lift (m) ", list(lift));
  CHECK(median(lift) > 0.1f);
}

TEST_CASE("shipped model: \"a person waves\" raises a wrist above the head") {
  std::vector<float> above;  // SMPL-22: 15 head, 20 left wrist, 21 right wrist
  for (const Tensor& j : sample("a person waves", 3))
    above.push_back(
        max_over(j, [&](int64_t f) { return std::max(at(j, f, 20, 1), at(j, f, 21, 1)) - at(j, f, 15, 1); }));
  MESSAGE("wave: highest wrist above the head (m) ", list(above));
  CHECK(median(above) > 0.0f);
}
