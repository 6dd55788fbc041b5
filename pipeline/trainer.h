#pragma once
// The Motion-2-to-3 trainer (SPEC §6) without its command line: a denoiser and its learned text
// encoder trained on 3D clips seen through virtual cameras and/or 2D video keypoints — stage "2d"
// (MDM2D: 3D clips through one random pretraining camera each, video clips as one view with the
// confidence mask; from scratch, or fine-tuned from a 2D checkpoint: the SPEC's video stage) or
// "mv" (3D clips through V root-following cameras, MDM2DMV with the base frozen, initialised from a
// 2D checkpoint). Batch k of the run is batch k of each data stream (a pure function of the seed),
// and every random draw of a step comes from one generator that the checkpoint stores, so a
// resumed run continues bit for bit.
//
// Stage "mdm3d" is the MDM-3D baseline of SPEC §7: the 2D-variant denoiser (no cameras, no view
// attention, no root head) with 263 channels trained with the same objective, schedule, text
// dropout, optimizer and EMA on the HumanML3D 263-dim features of the 3D clips
// (pipeline/features3d.h: computed once when the trainer starts, crops of min_frames..max_frames
// feature rows at 20 fps), normalised by HumanML3D's Mean/Std of the clips' features. From
// scratch only, 3D data only.
//
// 3D and video data in one 2d run: every batch holds round(video_fraction * batch) video samples
// after batch - that many 3D samples (both at least 1). A fixed mixture in every batch rather than
// alternating steps: each step's gradient and logged loss then come from the same mixture (the
// loss curve stays comparable step to step, one bad source cannot hide in every other step), both
// sources advance at a known rate (video_fraction * batch samples per step), and each source's
// stream stays a pure function of (seed, step), so resuming is exact. The SPEC's recipe itself is
// sequential (2d on 3D, then 2d on video with lr 1e-5 from that checkpoint, then mv): two runs,
// or m23-train --stage all.
//
// The stage, its config and its model: pipeline/stage.h. Where the batches come from:
// pipeline/batch_source.h. Checkpoint (nn/checkpoint.h, one safetensors file): the denoiser under
// its published names, the text encoder under "text.", the AdamW and EMA state, the generator, and
// in the metadata the trainer config, the vocabulary and the channel statistics (JSON); reading it
// for sampling and exporting it: pipeline/trained_model.h.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "data/layout.h"
#include "diffusion/schedule.h"
#include "nn/models/denoiser.h"
#include "nn/models/text_encoder.h"
#include "nn/modules/optim.h"
#include "pipeline/stage.h"
#include "pipeline/train_step.h"
#include "pipeline/views.h"

namespace m23::pipeline {

class BatchSource;

// A data-parallel run (dist/dist.h provides the pieces; the trainer stays free of MPI): this
// process is rank `rank` of `size`, computes that shard of every batch, and sums the gradients and
// the loss over the ranks with the given functions. Every rank then takes the same AdamW step and
// EMA update. With size > 1 the dropout masks of step k on rank r come from a generator seeded by
// (seed, k, r), so a run resumes bit for bit with the same number of ranks.
struct DataParallel {
  int rank = 0, size = 1;
  std::function<void(const std::vector<Tensor>& params)> reduce_gradients;
  GradReadyFn grad_ready;
  std::function<double(double)> sum;  // a value summed over the ranks
};

class Trainer {
 public:
  // A fresh run. `init`: a 2D checkpoint whose denoiser, text encoder, vocabulary and statistics
  // are taken over — for stage "mv" its base, frozen (without `init` the whole multi-view model
  // trains from random weights: the paper's "w/o pretrain" ablation), optional for "2d" (a fine-tune,
  // e.g. on video keypoints; the statistics stay the checkpoint's). From scratch the vocabulary
  // comes from all captions and the statistics from the first stats_batches batches (3D, video or
  // mixed as the run's batches; a channel no clip has — a joint the 2D joint set lacks — gets
  // mean 0, std 1).
  Trainer(const TrainerConfig& config, TrainData data, const std::filesystem::path& init = {});
  Trainer(const TrainerConfig& config, const std::vector<data::Clip3D>& clips,
          const std::filesystem::path& init = {});
  // Continues the run saved in `checkpoint` on the same clips.
  static std::unique_ptr<Trainer> resume(const std::filesystem::path& checkpoint, TrainData data);
  static std::unique_ptr<Trainer> resume(const std::filesystem::path& checkpoint,
                                         const std::vector<data::Clip3D>& clips);
  ~Trainer();

  StepStats step();  // one optimisation step on the next batch
  // Makes this trainer one rank of a data-parallel run; the batch size must divide by dp.size.
  void set_data_parallel(DataParallel dp);
  const DataParallel& data_parallel() const { return dp_; }
  // The parameters the optimizer updates, in its order (what a gradient reducer sums).
  std::vector<Tensor> trainable() const;
  // The views of batch `index` (3D, video, or both concatenated: 3D samples first), drawing the
  // 3D clips' cameras from `gen`; for mdm3d the feature batch (B, 1, 263, F) (gen unused).
  ViewBatch batch_views(int64_t index, Generator& gen) const;
  int64_t steps_done() const { return step_; }
  // Clips (3D and video) left out as shorter than the shortest kept (TrainerConfig::min_clip_frames).
  int64_t clips_left_out() const;
  void save(const std::filesystem::path& path) const;  // atomic

  const TrainerConfig& config() const { return cfg_; }
  nn::Denoiser& model() { return *model_; }
  nn::TextEncoder& text() { return *text_; }
  const ChannelStats& stats() const { return stats_; }
  const text::Vocabulary& vocabulary() const { return vocab_; }
  const nn::EMA& ema() const { return *ema_; }

 private:
  Trainer(const TrainerConfig& config, const TrainData& data, text::Vocabulary vocab, ChannelStats stats);
  void build();
  std::unique_ptr<nn::Module> state_module() const;  // denoiser children + "text"

  TrainerConfig cfg_;
  text::Vocabulary vocab_;
  ChannelStats stats_;
  diffusion::NoiseSchedule schedule_;
  Generator init_gen_, gen_;
  std::shared_ptr<Generator> dropout_gen_;
  std::shared_ptr<nn::Denoiser> model_;
  std::shared_ptr<nn::TextEncoder> text_;
  std::unique_ptr<nn::AdamW> optim_;
  std::unique_ptr<nn::EMA> ema_;
  std::unique_ptr<BatchSource> source_;  // the stage's batches (pipeline/batch_source.h)
  int64_t step_ = 0;
  DataParallel dp_;
};

}  // namespace m23::pipeline
