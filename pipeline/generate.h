#pragma once
// Text -> 3D joints with a trained model (pipeline/trained_model.h load_trained) for every stage, without
// the command line: what m23-sample draws, as a batch API for evaluation code.
//   - "2d" / "mv" (Motion-2-to-3): V views drawn jointly and recovered in 3D (pipeline/sample.h
//     sample_motions), at 30 fps; a 2D model's views agree only through the consistency block, so
//     it is always on for it (as m23-sample does).
//   - "mdm3d" (the MDM-3D baseline, SPEC §7): HumanML3D features (F, 263) drawn directly (padded
//     to the batch's longest, each sample's frames beyond its length masked as keys), de-normalised
//     and turned into joints by recover_from_ric, at 20 fps.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "diffusion/sampler.h"
#include "pipeline/sample.h"
#include "pipeline/trained_model.h"

namespace m23::pipeline {

inline constexpr double kMdmGuidance = 2.5;  // MDM's default guidance: the MDM-3D baseline's (SPEC §7)

struct GenerateOptions {
  diffusion::SamplerOptions sampler = {};
  std::optional<double> guidance;                   // unset: default_guidance(model)
  int views = 4;                                    // 2d / mv: views drawn jointly (2..16)
  bool consistency_block = false;                   // mv; always on for a 2d model
  UncondCamera uncond_camera = UncondCamera::Zero;  // guidance's unconditional rows (pipeline/sample.h)
  geometry::HeightNorm height_norm = SampleOptions{}.height_norm;  // 2d / mv recovery
  geometry::FloorMode floor = SampleOptions{}.floor;
  geometry::Chirality chirality = SampleOptions{}.chirality;
  // Any stage: the joints fitted to one skeleton with fixed bone lengths (geometry/skeleton_fit.h:
  // what m23-sample writes by default) instead of the raw recovery.
  bool skeleton_fit = false;
  uint64_t seed = 0;   // one generator for the whole call: noise (and cameras) in order
  int64_t batch = 32;  // samples per denoiser batch (the requests are drawn in chunks)
};

struct GeneratedMotion {
  Tensor joints;  // (F, 22, 3) HumanML3D conventions (metres, y up, floor 0, frame 0 facing +z)
  double fps = 30;
};

// The seed of sample `index` of `prompt` in an m23-sample run with --seed `seed`: its own stream,
// independent of the other prompts and samples of the run (mix64 of FNV-1a over the three).
uint64_t sample_seed(uint64_t seed, std::string_view prompt, int64_t index);

// The guidance a model samples with by default: MDM's 2.5 for mdm3d, the released 1.0 otherwise.
double default_guidance(const TrainedModel& model);
// The frame rate of a model's motions: 20 for mdm3d (HumanML3D's), 30 otherwise.
double model_fps(const TrainedModel& model);

// mdm3d: B motions as HumanML3D features, captions (B) and frames (B, feature rows at 20 fps, >= 2)
// -> (frames_b, 263) each, de-normalised, all drawn as one batch from `gen`.
std::vector<Tensor> sample_features(const TrainedModel& model, const std::vector<std::string>& captions,
                                    const std::vector<int64_t>& frames,
                                    const diffusion::SamplerOptions& sampler, double guidance, Generator& gen,
                                    const diffusion::ProgressFn& progress = {});

// The mdm3d denoiser as a sampler model (what sample_features draws with): x_t (B, 1, 263, F) -> x0
// for B captions, sample b's frames >= lengths[b] masked as keys (so nothing it returns for frames
// < lengths[b] depends on them), with classifier-free guidance as pipeline/sample.h denoiser_model.
diffusion::Model feature_model(nn::Denoiser& model, nn::TextEncoder& text,
                               const std::vector<std::string>& captions, const std::vector<int64_t>& lengths,
                               double guidance);

// Any stage: captions (N) and lengths (N, frames at model_fps) -> N motions, in request order.
// Deterministic for options.seed (and the same requests and batch size). Errors name the request.
std::vector<GeneratedMotion> generate_motions(const TrainedModel& model,
                                              const std::vector<std::string>& captions,
                                              const std::vector<int64_t>& frames,
                                              const GenerateOptions& options = {},
                                              const diffusion::ProgressFn& progress = {});

}  // namespace m23::pipeline
