#pragma once
// Training batches from dataset clips: random crops of random length at 30 fps, padding masks,
// optional left/right mirroring, one caption drawn per clip, prepared by background threads.
//
// Sampling (pure function of the seed and the batch index, so the same seed gives bit-identical
// batches whatever the thread count or prefetch depth):
//   - the clips form an endless stream of epochs; epoch e visits every clip once in a random order
//     (Fisher-Yates driven by Philox(seed, e)); batch b holds stream samples b·B … b·B + B − 1;
//   - sample k draws four Philox words from (seed, k): the crop length L uniform in
//     [min(min_frames, F), min(max_frames, F)] (whole_clips: L = min(max_frames, F)) (F = the clip's
//     frames at 30 fps; a clip shorter than min_frames is taken whole), the start uniform in [0, F − L],
//     mirroring with probability mirror_probability, and one of the clip's whole-clip captions (start = end =
//     0; captions with a start/end are ignored — run expand_subclips first); a clip without one gets the
//     caption "".
// 3D clips are linearly resampled from their fps to 30 fps with F' = int(F · 30 / fps)
// (geometry/resample.h; 20 fps -> int(1.5 F), SPEC §1) before cropping; 2D clips likewise from
// their fps. Clips shorter than min_clip_frames (default: min_frames) at 30 fps are left out
// (counted in dropped_short()); those of min_clip_frames..min_frames frames train whole.
//
// Mirroring: x -> −x (3D: the HumanML3D frame's x; 2D: image x, about x = 0 — the next stage
// centres on the root) with the SMPL-22 left/right joints swapped and the caption's left/right
// words swapped (mirror.h).
#include <array>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "data/layout.h"
#include "tensor/tensor.h"

namespace m23::data {

template <class T>
class Prefetcher;

struct BatchOptions {
  int64_t batch_size = 32;
  int64_t min_frames = 40, max_frames = 300;  // crop lengths at 30 fps
  // The shortest clip kept (0: min_frames). Clips of min_clip_frames..min_frames frames are used
  // whole: short videos (Penn Action's jumping jacks last 18-42 frames) are not lost.
  int64_t min_clip_frames = 0;
  // Whole clips instead of random-length crops (the published recipe: whole clips padded to 300
  // frames): the length is min(max_frames, F) and only a clip longer than max_frames is cropped,
  // at a random start. The Philox words drawn per sample are the same either way.
  bool whole_clips = false;
  double mirror_probability = 0.5;
  uint64_t seed = 0;
  // next(): `threads` background workers keep up to `prefetch` batches ready; prefetch 0 makes
  // each batch in next() on the caller's thread (threads is then unused).
  int threads = 1;
  int prefetch = 2;
};

inline constexpr double kBatchFps = 30;

struct Batch3D {
  int64_t index = 0;             // batch number in the stream
  Tensor joints;                 // (B, Fmax, 22, 3) f32 at 30 fps, metres; zero beyond each length
  std::vector<int64_t> lengths;  // (B) frames, Fmax = the largest
  Tensor mask;                   // (B, Fmax) 1 for frames < length, else 0
  std::vector<std::string> captions, names;  // (B)
  std::vector<int64_t> starts;               // (B) first frame of the crop at 30 fps
  std::vector<uint8_t> mirrored;             // (B) 1 if mirrored
};

struct Batch2D {
  int64_t index = 0;
  Tensor keypoints;   // (B, Fmax, 22, 2) f32, SMPL-22 order (to_smpl22); zero beyond each length
  Tensor confidence;  // (B, Fmax, 22); 0 for joints the set lacks and beyond each length
  std::vector<int64_t> lengths;
  Tensor mask;  // (B, Fmax)
  std::vector<std::string> captions, names;
  std::vector<int64_t> starts;
  std::vector<uint8_t> mirrored;
  std::array<bool, 22> present{};  // joints the dataset's joint set has (geometry/keypoints.h)
};

// What sample k of the stream is, in clip terms (shared by the 3D and 2D batchers; exposed for tests).
struct SamplePlan {
  int64_t clip = 0;               // index into the batcher's clips
  int64_t start = 0, length = 0;  // at 30 fps
  bool mirror = false;
  int64_t caption = -1;  // index into the clip's whole-clip captions, -1 = none
};

class Sampler {
 public:
  // frames: each clip's length at 30 fps (all >= options.min_frames); captions: each clip's number
  // of whole-clip captions.
  Sampler(std::vector<int64_t> frames, std::vector<int64_t> captions, const BatchOptions& options);
  SamplePlan plan(int64_t sample) const;

 private:
  int64_t clip_of(int64_t sample) const;
  std::vector<int64_t> frames_, captions_;
  BatchOptions options_;
  mutable std::mutex mutex_;
  mutable std::vector<std::pair<int64_t, std::vector<int64_t>>> perms_;  // a few recent epochs
};

class Batcher3D {
 public:
  // Copies what it needs from the clips (joints as float32 at their own fps, captions).
  Batcher3D(const std::vector<Clip3D>& clips, const BatchOptions& options);
  ~Batcher3D();
  Batcher3D(const Batcher3D&) = delete;
  Batcher3D& operator=(const Batcher3D&) = delete;

  // Batch `index` of the stream (thread-safe; the same for a seed whatever else happened).
  Batch3D batch(int64_t index) const;
  // Batches 0, 1, 2, ... (prefetched by the background workers when options.prefetch > 0).
  Batch3D next();

  int64_t clips() const { return static_cast<int64_t>(clips_.size()); }
  int64_t dropped_short() const { return dropped_short_; }

 private:
  struct Item {
    std::string name;
    Tensor joints;  // (F, 22, 3) at fps
    double fps;
    std::vector<std::string> captions;  // whole-clip captions
  };
  std::vector<Item> clips_;
  int64_t dropped_short_ = 0;
  BatchOptions options_;
  std::unique_ptr<Sampler> sampler_;
  std::unique_ptr<Prefetcher<Batch3D>> prefetch_;
  int64_t next_ = 0;
};

class Batcher2D {
 public:
  // Maps each clip to SMPL-22 (to_smpl22) up front; all clips must share one joint set.
  Batcher2D(const std::vector<Clip2D>& clips, const BatchOptions& options);
  ~Batcher2D();
  Batcher2D(const Batcher2D&) = delete;
  Batcher2D& operator=(const Batcher2D&) = delete;

  Batch2D batch(int64_t index) const;
  Batch2D next();

  int64_t clips() const { return static_cast<int64_t>(clips_.size()); }
  int64_t dropped_short() const { return dropped_short_; }

 private:
  struct Item {
    std::string name;
    Tensor xy, confidence;  // (F, 22, 2), (F, 22) at fps
    double fps;
    std::vector<std::string> captions;
  };
  std::vector<Item> clips_;
  std::array<bool, 22> present_{};
  int64_t dropped_short_ = 0;
  BatchOptions options_;
  std::unique_ptr<Sampler> sampler_;
  std::unique_ptr<Prefetcher<Batch2D>> prefetch_;
  int64_t next_ = 0;
};

}  // namespace m23::data
