// Group "latency": what a user waits for, one whole sample as m23-sample draws it (without the text
// encoder and the file output): pipeline::denoiser_model (the text's keys and values projected
// once, the unconditional pass skipped at guidance 1, the published default) and
// pipeline::sample_motions (world noise, the sampler, triangulation and the 3D recovery) for 1
// sample x 4 views x 196 frames. Cases latency_<config>_<sampler>:
//   config   paper (8 layers x 512, ff 1024: SPEC §3) or small (4 x 128, ff 256: models/'s default)
//   sampler  ddpm100 (DDPM over all T = 100 steps: the published sampler), ddim50, ddim25 (DDIM,
//            eta 0, trailing spacing), and ddpm100_cfg (guidance 2.5: cond and uncond rows batched)
// The model's weights are random (seeded) and the text memory is a fixed random (1, 77, 512) one
// with 12 valid tokens, as CLIP's for a short caption: the arithmetic of a trained model. Extras:
// s_med (seconds per sample), steps, and abs_mean, the mean |joint coordinate| of the recovered
// motion, so that two builds can be checked to draw the same motion.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "diffusion/schedule.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "pipeline/published.h"
#include "pipeline/sample.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::bench {
namespace {

constexpr int64_t kFrames = 196, kViews = 4, kTokens = 77, kTextDim = 512;

// CLIP's shape: 77 token rows of 512, 12 valid for a caption, 2 (<sos> <eos>) for the empty one.
class FixedText : public nn::TextEncoder {
 public:
  FixedText() : nn::TextEncoder("FixedText", kTextDim, kTokens) {}
  nn::TextMemory encode(const std::vector<std::string>& captions) override {
    const auto B = static_cast<int64_t>(captions.size());
    Generator gen(17);
    nn::TextMemory m;
    m.tokens = randn({B, kTokens, kTextDim}, gen);
    for (const std::string& c : captions) m.lengths.push_back(c.empty() ? 2 : 12);
    return m;
  }
};

Result run_latency(const Options& opt, const std::string& config, diffusion::SamplerOptions sampler,
                   double guidance) {
  Generator gen(0);
  nn::DenoiserConfig cfg = nn::DenoiserConfig::preset(config, true);
  cfg.dropout = 0;  // inference: dropout is off anyway (eval), and then needs no generator
  nn::Denoiser model(cfg, gen);
  model.eval();
  FixedText text;
  Generator cams_gen(3);
  const auto cameras = pipeline::sample_cameras(1, static_cast<int>(kViews), cams_gen);
  const pipeline::ChannelStats stats = pipeline::published_channel_stats();
  pipeline::SampleOptions so;
  so.views = static_cast<int>(kViews);
  so.frames = kFrames;
  so.sampler = sampler;
  const diffusion::NoiseSchedule schedule = diffusion::make_schedule();
  Options o = opt;
  o.reps = std::max(1, std::min(opt.reps, 3));  // a sample is 25..100 forwards
  o.warmup = std::min(opt.warmup, 1);
  double abs_mean = 0;
  Result r = time_reps(o, [&] {
    // A fresh model wrapper per sample, as m23-sample makes one per prompt.
    const diffusion::Model m = pipeline::denoiser_model(model, text, {"a person walks forward"},
                                                        pipeline::camera_embeddings(cameras), guidance);
    Generator noise(1);
    const auto samples = pipeline::sample_motions(m, cameras, stats, schedule, so, noise);
    M23_CHECK(samples.size() == 1 && samples[0].joints.shape() == Shape({kFrames, 22, 3}),
              "latency: unexpected output");
    NoGradGuard ng;
    abs_mean = static_cast<double>(mean(abs(samples[0].joints)).item());
  });
  r.extra["steps"] = sampler.kind == diffusion::SamplerKind::Ddpm ? schedule.steps : sampler.steps;
  r.extra["guidance"] = guidance;
  r.extra["s_med"] = std::round(median(r.ms) / 10.0) / 100.0;
  r.extra["abs_mean"] = abs_mean;
  return r;
}

diffusion::SamplerOptions ddim(int steps) {
  diffusion::SamplerOptions s;
  s.kind = diffusion::SamplerKind::Ddim;
  s.steps = steps;
  return s;
}

[[maybe_unused]] const bool registered = [] {
  for (const std::string config : {"paper", "small"}) {
    static_cast<void>(Registrar("latency", "latency_" + config + "_ddpm100",
                                [config](const Options& o) { return run_latency(o, config, {}, 1.0); }));
    static_cast<void>(Registrar("latency", "latency_" + config + "_ddim50", [config](const Options& o) {
      return run_latency(o, config, ddim(50), 1.0);
    }));
    static_cast<void>(Registrar("latency", "latency_" + config + "_ddim25", [config](const Options& o) {
      return run_latency(o, config, ddim(25), 1.0);
    }));
    static_cast<void>(Registrar("latency", "latency_" + config + "_ddpm100_cfg",
                                [config](const Options& o) { return run_latency(o, config, {}, 2.5); }));
  }
  return true;
}();

}  // namespace
}  // namespace m23::bench
