#include "pipeline/batch_source.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "data/batching.h"
#include "pipeline/features3d.h"
#include "tensor/error.h"
#include "tensor/ops.h"

namespace m23::pipeline {
namespace {

// The video stream's seed is the run's plus this, so that its crops are not drawn with the same
// Philox words as the 3D stream's.
constexpr uint64_t kVideoSeedOffset = 0x2d;

data::BatchOptions batch_options(const TrainerConfig& c) {
  data::BatchOptions o;
  o.batch_size = c.batch;
  o.min_frames = c.min_frames;
  o.min_clip_frames = c.shortest_clip();
  o.max_frames = c.max_frames;
  o.whole_clips = c.whole_clips;
  o.seed = c.seed;
  o.prefetch = 0;  // batches by index (Batcher3D::batch), so a resumed run sees the same stream
  return o;
}

// A 3D batch and a video batch as one (3D samples first), padded to the longer. The result has no
// cameras: only the multi-view stage's world noise needs them, and that stage has no video data.
ViewBatch concat_views(const ViewBatch& a, const ViewBatch& b) {
  M23_CHECK(a.x0.size(1) == b.x0.size(1), "trainer: mixing batches of {} and {} views", a.x0.size(1),
            b.x0.size(1));
  const int64_t F = std::max(a.x0.size(3), b.x0.size(3));
  ViewBatch out;
  out.x0 = concat({pad_frames(a.x0, F), pad_frames(b.x0, F)}, 0);
  out.frame_mask = concat({pad_frames(a.frame_mask, F), pad_frames(b.frame_mask, F)}, 0);
  out.loss_mask = concat({pad_frames(a.loss_mask, F), pad_frames(b.loss_mask, F)}, 0);
  out.cam = concat({a.cam, b.cam}, 0);
  for (const ViewBatch* v : {&a, &b}) {
    out.box_sizes.insert(out.box_sizes.end(), v->box_sizes.begin(), v->box_sizes.end());
    out.lengths.insert(out.lengths.end(), v->lengths.begin(), v->lengths.end());
    out.captions.insert(out.captions.end(), v->captions.begin(), v->captions.end());
    out.video.insert(out.video.end(), v->video.begin(), v->video.end());
  }
  out.projection = a.projection;
  return out;
}

// 3D clips through `views` virtual cameras each (views_from_3d).
class ClipViewSource : public BatchSource {
 public:
  ClipViewSource(const std::vector<data::Clip3D>& clips, const data::BatchOptions& o, int views)
      : batcher_(clips, o), views_(views) {
    M23_CHECK(batcher_.clips() > 0, "trainer: no 3D clip is at least {} frames long at 30 fps ({} dropped)",
              o.min_clip_frames, batcher_.dropped_short());
  }
  ViewBatch batch(int64_t index, Generator& gen) const override {
    return views_from_3d(batcher_.batch(index), views_, gen);
  }
  int64_t left_out() const override { return batcher_.dropped_short(); }

 private:
  data::Batcher3D batcher_;
  int views_;
};

// 2D video keypoints as one view, joints at or below the minimum confidence masked out.
class VideoSource : public BatchSource {
 public:
  VideoSource(const std::vector<data::Clip2D>& clips, const data::BatchOptions& o, double min_confidence)
      : batcher_(clips, o), min_confidence_(min_confidence) {
    M23_CHECK(batcher_.clips() > 0,
              "trainer: no 2D video clip is at least {} frames long at 30 fps ({} dropped)",
              o.min_clip_frames, batcher_.dropped_short());
  }
  ViewBatch batch(int64_t index, Generator&) const override {
    return views_from_2d(batcher_.batch(index), min_confidence_);
  }
  int64_t left_out() const override { return batcher_.dropped_short(); }

 private:
  data::Batcher2D batcher_;
  double min_confidence_;
};

// Both in every batch: the 3D samples first.
class MixedSource : public BatchSource {
 public:
  MixedSource(std::unique_ptr<BatchSource> clips, std::unique_ptr<BatchSource> video)
      : clips_(std::move(clips)), video_(std::move(video)) {}
  ViewBatch batch(int64_t index, Generator& gen) const override {
    const ViewBatch video = video_->batch(index, gen);
    return concat_views(clips_->batch(index, gen), video);
  }
  int64_t left_out() const override { return clips_->left_out() + video_->left_out(); }

 private:
  std::unique_ptr<BatchSource> clips_, video_;
};

// mdm3d: HumanML3D feature crops (B, 1, 263, F); no cameras.
class FeatureSource : public BatchSource {
 public:
  FeatureSource(const std::vector<data::Clip3D>& clips, const data::BatchOptions& o) : batcher_(clips, o) {
    M23_CHECK(batcher_.clips() > 0, "trainer: no 3D clip has at least {} feature rows at 20 fps ({} dropped)",
              o.min_frames, batcher_.dropped_short());
  }
  ViewBatch batch(int64_t index, Generator&) const override { return batcher_.batch(index); }
  std::optional<ChannelStats> exact_stats() const override { return batcher_.stats(); }
  int64_t left_out() const override { return batcher_.dropped_short(); }

 private:
  FeatureBatcher batcher_;
};

}  // namespace

Tensor pad_frames(const Tensor& x, int64_t F) {
  if (x.size(3) == F) return x;
  return concat({x, Tensor::zeros({x.size(0), x.size(1), x.size(2), F - x.size(3)})}, 3);
}

std::unique_ptr<BatchSource> make_batch_source(const TrainerConfig& config, const TrainData& data) {
  const bool has3 = !data.clips3d.empty(), has2 = !data.clips2d.empty();
  const int64_t n2 = std::llround(config.video_fraction * static_cast<double>(config.batch)),
                n3 = config.batch - n2;
  M23_CHECK((n3 >= 1 || !has3) && (n2 >= 1 || !has2),
            "trainer: a batch of {} with video fraction {} has {} 3D and {} video samples; with both kinds "
            "of data each needs at least one",
            config.batch, config.video_fraction, n3, n2);
  data::BatchOptions o = batch_options(config);
  std::unique_ptr<BatchSource> clips, video;
  if (config.stage == Stage::Mdm3d) {
    clips = std::make_unique<FeatureSource>(data.clips3d, o);
  } else if (has3) {
    o.batch_size = n3;
    clips = std::make_unique<ClipViewSource>(data.clips3d, o,
                                             config.stage == Stage::MultiView ? config.views : 1);
  }
  if (has2) {
    o.batch_size = n2;
    o.seed = config.seed + kVideoSeedOffset;
    video = std::make_unique<VideoSource>(data.clips2d, o, config.min_confidence);
  }
  if (clips && video) return std::make_unique<MixedSource>(std::move(clips), std::move(video));
  return clips ? std::move(clips) : std::move(video);
}

}  // namespace m23::pipeline
