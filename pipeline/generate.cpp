#include "pipeline/generate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>

#include "diffusion/gaussian.h"
#include "geometry/humanml3d.h"
#include "geometry/skeleton_fit.h"
#include "pipeline/features3d.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/hash.h"
#include "tensor/ops.h"

namespace m23::pipeline {
namespace {

bool is_mdm3d(const TrainedModel& m) { return m.config.stage == Stage::Mdm3d; }

void check_requests(const std::vector<std::string>& captions, const std::vector<int64_t>& frames,
                    const char* op) {
  M23_CHECK(!captions.empty(), "{}: no captions", op);
  M23_CHECK(captions.size() == frames.size(), "{}: {} captions but {} lengths", op, captions.size(),
            frames.size());
  for (size_t i = 0; i < frames.size(); ++i)
    M23_CHECK(frames[i] >= 2 && frames[i] <= 5000, "{}: request {} ('{}'): {} frames, need 2..5000", op, i,
              captions[i], frames[i]);
}

}  // namespace

// The mdm3d denoiser as a sampler model: x_t (B, 1, 263, F) -> x0, each sample's frames >= its
// length masked, with classifier-free guidance as pipeline/sample.h denoiser_model.
diffusion::Model feature_model(nn::Denoiser& model, nn::TextEncoder& text,
                               const std::vector<std::string>& captions, const std::vector<int64_t>& lengths,
                               double guidance) {
  M23_CHECK(std::isfinite(guidance), "sample_features: guidance must be finite, got {}", guidance);
  const int64_t B = static_cast<int64_t>(captions.size());
  const bool guided = guidance != 1.0;
  std::vector<std::string> all = captions;
  std::vector<int64_t> len = lengths;
  if (guided) {
    all.insert(all.end(), captions.size(), std::string());
    len.insert(len.end(), lengths.begin(), lengths.end());
  }
  nn::TextMemory mem;
  {
    NoGradGuard g;
    mem = text.encode(all);
  }
  auto encoded = std::make_shared<nn::DenoiserText>();  // as denoiser_model: once, at the first step
  return [&model, mem, len, B, guided, guidance, encoded](const Tensor& x, int64_t t) {
    NoGradGuard g;
    M23_CHECK(x.size(0) == B, "sample_features: x has {} samples, the captions {}", x.size(0), B);
    const Tensor xin = guided ? concat({x, x}, 0) : x;
    const int64_t N = xin.size(0);
    if (encoded->views != x.size(1)) *encoded = model.encode_text(mem.tokens, mem.lengths, x.size(1));
    const std::vector<int64_t> steps(static_cast<size_t>(N), t);
    const Tensor out = model.forward(xin, steps, *encoded, len);
    if (!guided) return out;
    return diffusion::guided(out.slice(0, 0, B).contiguous(), out.slice(0, B, N).contiguous(), guidance);
  };
}

uint64_t sample_seed(uint64_t seed, std::string_view prompt, int64_t index) {
  uint64_t h = fnv1a(fmt::format("m23-sample seed {} index {} prompt ", seed, index));
  return mix64(fnv1a(prompt, h));
}

double default_guidance(const TrainedModel& model) {
  return is_mdm3d(model) ? kMdmGuidance : kReleasedGuidance;
}

double model_fps(const TrainedModel& model) { return stage_fps(model.config.stage); }

std::vector<Tensor> sample_features(const TrainedModel& model, const std::vector<std::string>& captions,
                                    const std::vector<int64_t>& frames,
                                    const diffusion::SamplerOptions& sampler, double guidance, Generator& gen,
                                    const diffusion::ProgressFn& progress) {
  M23_CHECK(is_mdm3d(model), "sample_features: a {} model; the HumanML3D features are the mdm3d stage's",
            to_string(model.config.stage));
  check_requests(captions, frames, "sample_features");
  const int64_t B = static_cast<int64_t>(captions.size()), C = kFeatureChannels;
  M23_CHECK(model.model->config().channels == C && model.stats.channels() == C,
            "sample_features: the model has {} channels and {} statistics, expected {}",
            model.model->config().channels, model.stats.channels(), C);
  const int64_t F = *std::max_element(frames.begin(), frames.end());
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  const diffusion::Model m = feature_model(*model.model, *model.text, captions, frames, guidance);
  diffusion::SamplerHooks hooks;
  hooks.progress = progress;
  const Tensor x = model.stats.denormalize(diffusion::sample(schedule, {B, 1, C, F}, m, sampler, gen, hooks));
  std::vector<Tensor> out;
  for (int64_t b = 0; b < B; ++b) {
    const int64_t L = frames[static_cast<size_t>(b)];
    // (1, 263, F) -> (L, 263)
    out.push_back(x.select(0, b).select(0, 0).slice(1, 0, L).permute({1, 0}).contiguous());
  }
  return out;
}

std::vector<GeneratedMotion> generate_motions(const TrainedModel& model,
                                              const std::vector<std::string>& captions,
                                              const std::vector<int64_t>& frames,
                                              const GenerateOptions& options,
                                              const diffusion::ProgressFn& progress) {
  check_requests(captions, frames, "generate_motions");
  M23_CHECK(options.batch >= 1, "generate_motions: batch {} must be >= 1", options.batch);
  const double guidance = options.guidance.value_or(default_guidance(model));
  const double fps = model_fps(model);
  const size_t N = captions.size();
  std::vector<GeneratedMotion> out(N);
  Generator gen(options.seed);
  const size_t chunk = static_cast<size_t>(options.batch);
  auto fitted = [&](std::vector<GeneratedMotion> motions) {  // mdm3d (2d / mv: in sample_motions)
    if (options.skeleton_fit)
      for (GeneratedMotion& m : motions)
        m.joints = geometry::to_tensor(geometry::fit_skeleton(m.joints).joints);
    return motions;
  };
  int done = 0;
  auto report = [&](size_t n) {
    done += static_cast<int>(n);
    if (progress) progress(done, static_cast<int>(N));
  };
  if (is_mdm3d(model)) {
    for (size_t i0 = 0; i0 < N; i0 += chunk) {
      const size_t i1 = std::min(N, i0 + chunk);
      const std::vector<std::string> c(captions.begin() + i0, captions.begin() + i1);
      const std::vector<int64_t> f(frames.begin() + i0, frames.begin() + i1);
      const std::vector<Tensor> feats = sample_features(model, c, f, options.sampler, guidance, gen);
      for (size_t k = 0; k < feats.size(); ++k) {
        try {
          out[i0 + k] = {geometry::recover_from_ric(feats[k]), fps};
        } catch (const Error& e) {
          throw Error(
              fmt::format("generate_motions: request {} ('{}'): {}", i0 + k, captions[i0 + k], e.what()));
        }
      }
      report(i1 - i0);
    }
    return fitted(std::move(out));
  }
  // 2d / mv: sample_motions draws one length per batch, so the requests are grouped by length (in
  // order of first appearance) and each group drawn in chunks.
  SampleOptions so;
  so.views = options.views;
  so.sampler = options.sampler;
  so.height_norm = options.height_norm;
  so.floor = options.floor;
  so.chirality = options.chirality;
  if (options.skeleton_fit) so.skeleton_fit = geometry::SkeletonFitOptions{};
  so.consistency_block = options.consistency_block || !model.model->config().multiview;
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  std::vector<int64_t> order;
  std::map<int64_t, std::vector<size_t>> groups;
  for (size_t i = 0; i < N; ++i) {
    if (!groups.count(frames[i])) order.push_back(frames[i]);
    groups[frames[i]].push_back(i);
  }
  for (int64_t F : order) {
    const std::vector<size_t>& idx = groups.at(F);
    so.frames = F;
    for (size_t i0 = 0; i0 < idx.size(); i0 += chunk) {
      const size_t i1 = std::min(idx.size(), i0 + chunk);
      std::vector<std::string> c;
      for (size_t k = i0; k < i1; ++k) c.push_back(captions[idx[k]]);
      const auto cams = sample_cameras(static_cast<int64_t>(c.size()), options.views, gen);
      const diffusion::Model m = denoiser_model(*model.model, *model.text, c, camera_embeddings(cams),
                                                guidance, options.uncond_camera);
      const std::vector<Sample> s = sample_motions(m, cams, model.stats, schedule, so, gen);
      for (size_t k = i0; k < i1; ++k) out[idx[k]] = {s[k - i0].joints, fps};
      report(i1 - i0);
    }
  }
  return out;
}

}  // namespace m23::pipeline
