#pragma once
// Where a training stage's batches come from (pipeline/trainer.h): batch k of a run is a pure
// function of (seed, k) and of the camera draws from the generator it is given, so a resumed run
// sees the same stream. Each stage's data is one BatchSource:
//   - 3D clips through virtual cameras (2d: one random pretraining camera; mv: V root-following);
//   - 2D video keypoints as one view with the confidence mask (2d);
//   - both in every batch, round(video_fraction * batch) video samples after the 3D ones (2d);
//   - the HumanML3D 263-dim features of the 3D clips (mdm3d; pipeline/features3d.h).
#include <cstdint>
#include <memory>
#include <optional>

#include "pipeline/stage.h"
#include "pipeline/views.h"
#include "tensor/rng.h"

namespace m23::pipeline {

class BatchSource {
 public:
  virtual ~BatchSource() = default;
  // The views of batch `index` (B, V, C, F), drawing the 3D clips' cameras from `gen` (a source
  // without cameras does not draw).
  virtual ViewBatch batch(int64_t index, Generator& gen) const = 0;
  // Channel statistics computed from all of the source's data (mdm3d: HumanML3D's Mean/Std of
  // the clips' feature rows); nullopt: the trainer estimates them from the first batches.
  virtual std::optional<ChannelStats> exact_stats() const { return std::nullopt; }
  // Clips left out as too short for the crops (data::BatchOptions::min_clip_frames): 3D and video.
  virtual int64_t left_out() const = 0;
};

// The source of a run of `config.stage` on `data`: the batch size, crop lengths, seed, views,
// video fraction (0 / 1 with one kind of data only) and minimum confidence of the config. Errors:
// a batch without room for both kinds of data, no clip long enough.
std::unique_ptr<BatchSource> make_batch_source(const TrainerConfig& config, const TrainData& data);

// x (B, V, C, F0) with zero frames appended along dim 3 up to F >= F0.
Tensor pad_frames(const Tensor& x, int64_t F);

}  // namespace m23::pipeline
