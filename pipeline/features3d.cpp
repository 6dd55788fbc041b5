#include "pipeline/features3d.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>

#include "data/import_common.h"
#include "geometry/resample.h"
#include "tensor/error.h"

namespace m23::pipeline {

Tensor clip_features(const data::Clip3D& clip) {
  M23_CHECK(clip.joints.joints == 22 && clip.fps > 0,
            "mdm3d features: clip '{}': joints must be (F, 22, 3) "
            "at fps > 0, got {} joints at {} fps",
            clip.name, clip.joints.joints, clip.fps);
  try {
    if (clip.fps == kFeatureFps) return geometry::joints_to_features(clip.joints);
    const Tensor at20 = geometry::resample_rate(geometry::to_tensor(clip.joints), clip.fps, kFeatureFps);
    return geometry::joints_to_features(at20);
  } catch (const Error& e) {
    throw Error(fmt::format("mdm3d features: clip '{}': {}", clip.name, e.what()));
  }
}

FeatureBatcher::FeatureBatcher(const std::vector<data::Clip3D>& clips, const data::BatchOptions& options)
    : options_(options) {
  M23_CHECK(
      options_.batch_size >= 1 && options_.min_frames >= 1 && options_.min_frames <= options_.max_frames,
      "FeatureBatcher: batch {} and crop lengths [{}, {}] are not valid", options_.batch_size,
      options_.min_frames, options_.max_frames);
  options_.mirror_probability = 0;
  // The kept clips first (a clip too short for a crop is skipped before its features are computed:
  // F - 1 rows), then their features on the OpenMP threads (each clip's alone, so the result does
  // not depend on the thread count; an error names the first failing clip).
  std::vector<const data::Clip3D*> kept;
  for (const data::Clip3D& c : clips) {
    const int64_t rows = (c.fps == kFeatureFps || c.joints.frames < 1
                              ? c.joints.frames
                              : geometry::rate_length(c.joints.frames, c.fps, kFeatureFps)) -
                         1;
    if (rows < options_.min_frames) {
      ++dropped_short_;
      continue;
    }
    kept.push_back(&c);
  }
  features_.resize(kept.size());
  data::for_each_clip(static_cast<int64_t>(kept.size()), [&](int64_t i) {
    features_[static_cast<size_t>(i)] = clip_features(*kept[static_cast<size_t>(i)]);
  });
  std::vector<int64_t> frames, ncap;
  for (size_t i = 0; i < kept.size(); ++i) {
    std::vector<std::string> caps;
    for (const data::Caption& cap : kept[i]->captions)
      if (cap.start == 0 && cap.end == 0) caps.push_back(cap.text);
    frames.push_back(features_[i].size(0));
    ncap.push_back(static_cast<int64_t>(caps.size()));
    captions_.push_back(std::move(caps));
  }
  if (!features_.empty()) sampler_ = std::make_unique<data::Sampler>(frames, ncap, options_);
}

FeatureBatcher::~FeatureBatcher() = default;

ViewBatch FeatureBatcher::batch(int64_t index) const {
  M23_CHECK(sampler_, "FeatureBatcher: no clip is at least {} feature rows long", options_.min_frames);
  const int64_t B = options_.batch_size, C = kFeatureChannels;
  std::vector<data::SamplePlan> plans;
  int64_t F = 0;
  for (int64_t i = 0; i < B; ++i) {
    plans.push_back(sampler_->plan(index * B + i));
    F = std::max(F, plans.back().length);
  }
  ViewBatch out;
  out.x0 = Tensor::zeros({B, 1, C, F});
  out.frame_mask = Tensor::zeros({B, 1, 1, F});
  out.loss_mask = Tensor::zeros({B, 1, C, F});
  float *x = out.x0.data(), *fm = out.frame_mask.data(), *lm = out.loss_mask.data();
  for (int64_t b = 0; b < B; ++b) {
    const data::SamplePlan& p = plans[static_cast<size_t>(b)];
    const Tensor& feat = features_[static_cast<size_t>(p.clip)];  // (rows, 263)
    M23_CHECK(p.start >= 0 && p.start + p.length <= feat.size(0),
              "FeatureBatcher: internal: crop [{}, {}) of {} rows", p.start, p.start + p.length,
              feat.size(0));
    const float* src = feat.data() + p.start * C;
    for (int64_t f = 0; f < p.length; ++f) {
      for (int64_t ch = 0; ch < C; ++ch) {
        x[(b * C + ch) * F + f] = src[f * C + ch];
        lm[(b * C + ch) * F + f] = 1.f;
      }
      fm[b * F + f] = 1.f;
    }
    const auto& caps = captions_[static_cast<size_t>(p.clip)];
    out.captions.push_back(p.caption >= 0 ? caps[static_cast<size_t>(p.caption)] : std::string());
    out.lengths.push_back(p.length);
  }
  return out;
}

ChannelStats FeatureBatcher::stats() const {
  M23_CHECK(!features_.empty(), "FeatureBatcher: no clips for the feature statistics");
  const data::MeanStd ms = data::feature_mean_std(features_);
  ChannelStats s;
  s.mean = ms.mean.contiguous().clone();
  s.std = ms.std.contiguous().clone();
  return s;
}

}  // namespace m23::pipeline
