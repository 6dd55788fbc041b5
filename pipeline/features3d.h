#pragma once
// The MDM-3D baseline's data (SPEC §7: "the same transformer trained directly on 3D features",
// MDM on HumanML3D): each 3D clip as its HumanML3D 263-dim feature rows at 20 fps
// (geometry/humanml3d.h joints_to_features of the clip's joints, resampled to 20 fps first when the
// clip has another rate), computed once; random crops of min_frames..max_frames feature rows
// (MDM: up to 196), one whole-clip caption per sample, in the layout of the other stages' batches
// with one view: x0 (B, 1, 263, F), the frame mask as loss mask. No mirroring (HumanML3D mirrors
// in its data: the M-prefixed clips). The stream is a pure function of (seed, batch index), as the
// other batchers' (data/batching.h Sampler), so a resumed run sees the same batches.
#include <cstdint>
#include <memory>
#include <vector>

#include "data/batching.h"
#include "data/layout.h"
#include "geometry/humanml3d.h"
#include "pipeline/views.h"

namespace m23::pipeline {

inline constexpr int kFeatureChannels = geometry::hml::kDim;  // 263
inline constexpr double kFeatureFps = 20;                     // HumanML3D's rate

class FeatureBatcher {
 public:
  // options: batch_size, min_frames/max_frames (feature rows at 20 fps), seed; mirroring and
  // prefetching are not used. A clip with fewer than min_frames feature rows is left out
  // (dropped_short). Errors name the clip whose features cannot be computed.
  FeatureBatcher(const std::vector<data::Clip3D>& clips, const data::BatchOptions& options);
  ~FeatureBatcher();

  // Batch `index`: x0 (B, 1, 263, F) raw (unnormalised) features, zero beyond each length;
  // frame_mask (B, 1, 1, F); loss_mask (B, 1, 263, F) = the frame mask; lengths, captions. No
  // cameras (cam undefined).
  ViewBatch batch(int64_t index) const;

  // HumanML3D's Mean/Std (data/layout.h feature_mean_std: per-channel mean, std
  // averaged within each feature block) over every feature row of the kept clips.
  ChannelStats stats() const;

  int64_t clips() const { return static_cast<int64_t>(features_.size()); }
  int64_t dropped_short() const { return dropped_short_; }
  const std::vector<Tensor>& features() const { return features_; }  // (F_i - 1, 263) each, kept clips

 private:
  std::vector<Tensor> features_;
  std::vector<std::vector<std::string>> captions_;  // whole-clip captions of each kept clip
  int64_t dropped_short_ = 0;
  data::BatchOptions options_;
  std::unique_ptr<data::Sampler> sampler_;
};

// The features of one clip: its joints at 20 fps (resampled when clip.fps != 20) -> (F - 1, 263).
Tensor clip_features(const data::Clip3D& clip);

}  // namespace m23::pipeline
