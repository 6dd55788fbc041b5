#include "data/batching.h"

#include <algorithm>
#include <cstring>

#include "data/mirror.h"
#include "data/prefetch.h"
#include "geometry/resample.h"
#include "tensor/error.h"
#include "tensor/rng.h"

namespace m23::data {
using geometry::keypoint_set_name;
using geometry::resample_fps;
using geometry::resampled_length;
using geometry::Smpl22Keypoints;
using geometry::to_smpl22;
using geometry::to_tensor;

namespace {

// Philox stream tags, so that the permutation and the per-sample draws never share counters.
constexpr uint32_t kTagPermutation = 0x9e37e90cu;
constexpr uint32_t kTagSample = 0x5a3f1e01u;
constexpr size_t kCachedEpochs = 4;

uint32_t lo32(int64_t v) { return static_cast<uint32_t>(static_cast<uint64_t>(v)); }
uint32_t hi32(int64_t v) { return static_cast<uint32_t>(static_cast<uint64_t>(v) >> 32); }

// Uniform integer in [0, n) from a random word (n < 2^32; bias < n / 2^32, negligible here).
int64_t below(uint32_t word, int64_t n) {
  return static_cast<int64_t>((static_cast<uint64_t>(word) * static_cast<uint64_t>(n)) >> 32);
}

void check_options(const BatchOptions& o, const char* op) {
  M23_CHECK(o.batch_size >= 1, "{}: batch_size {} must be >= 1", op, o.batch_size);
  M23_CHECK(o.min_frames >= 1 && o.min_frames <= o.max_frames,
            "{}: crop lengths [{}, {}] need 1 <= min_frames <= max_frames", op, o.min_frames, o.max_frames);
  M23_CHECK(o.min_clip_frames >= 0 && o.min_clip_frames <= o.min_frames,
            "{}: min_clip_frames {} must be in [0, min_frames {}] (0: min_frames)", op, o.min_clip_frames,
            o.min_frames);
  M23_CHECK(o.mirror_probability >= 0 && o.mirror_probability <= 1,
            "{}: mirror_probability {} outside [0, 1]", op, o.mirror_probability);
  M23_CHECK(o.threads >= 1 && o.prefetch >= 0, "{}: threads {} must be >= 1 and prefetch {} >= 0", op,
            o.threads, o.prefetch);
}

// The shortest clip a batcher keeps (BatchOptions::min_clip_frames).
int64_t shortest_clip(const BatchOptions& o) {
  return o.min_clip_frames > 0 ? o.min_clip_frames : o.min_frames;
}

std::vector<std::string> whole_clip_captions(const std::vector<Caption>& captions) {
  std::vector<std::string> out;
  for (const Caption& c : captions)
    if (c.start == 0 && c.end == 0) out.push_back(c.text);
  return out;
}

// (B, Fmax) mask and the largest length.
Tensor length_mask(const std::vector<int64_t>& lengths, int64_t fmax) {
  Tensor mask = Tensor::zeros({static_cast<int64_t>(lengths.size()), fmax});
  float* m = mask.data();
  for (size_t b = 0; b < lengths.size(); ++b)
    std::fill(m + static_cast<int64_t>(b) * fmax, m + static_cast<int64_t>(b) * fmax + lengths[b], 1.0f);
  return mask;
}

// Copies frames [start, start + length) of src (F, ...) at `fps`, resampled to 30 fps first, to dst.
void copy_crop(const Tensor& src, double fps, int64_t start, int64_t length, float* dst) {
  const Tensor at30 = fps == kBatchFps ? src : resample_fps(src, fps, kBatchFps);
  const int64_t row = at30.numel() / at30.size(0);
  M23_CHECK(start >= 0 && start + length <= at30.size(0), "batcher: internal: crop [{}, {}) of {} frames",
            start, start + length, at30.size(0));
  std::memcpy(dst, at30.data() + start * row, static_cast<size_t>(length * row) * sizeof(float));
}

}  // namespace

// ---- Sampler ----

Sampler::Sampler(std::vector<int64_t> frames, std::vector<int64_t> captions, const BatchOptions& options)
    : frames_(std::move(frames)), captions_(std::move(captions)), options_(options) {
  check_options(options_, "Sampler");
  M23_CHECK(!frames_.empty(), "batcher: no clips of at least {} frames at 30 fps", shortest_clip(options_));
  M23_CHECK(frames_.size() == captions_.size(), "Sampler: {} frame counts but {} caption counts",
            frames_.size(), captions_.size());
  for (int64_t f : frames_)
    M23_CHECK(f >= shortest_clip(options_),
              "Sampler: a clip of {} frames is shorter than the shortest kept, {}", f,
              shortest_clip(options_));
}

int64_t Sampler::clip_of(int64_t sample) const {
  const int64_t n = static_cast<int64_t>(frames_.size());
  const int64_t epoch = sample / n, pos = sample % n;
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [e, perm] : perms_)
    if (e == epoch) return perm[static_cast<size_t>(pos)];
  std::vector<int64_t> perm(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) perm[static_cast<size_t>(i)] = i;
  for (int64_t i = n - 1; i > 0; --i) {
    const auto w = philox4x32({lo32(i), lo32(epoch), hi32(epoch), kTagPermutation}, options_.seed);
    std::swap(perm[static_cast<size_t>(i)], perm[static_cast<size_t>(below(w[0], i + 1))]);
  }
  const int64_t clip = perm[static_cast<size_t>(pos)];
  if (perms_.size() >= kCachedEpochs) perms_.erase(perms_.begin());
  perms_.emplace_back(epoch, std::move(perm));
  return clip;
}

SamplePlan Sampler::plan(int64_t sample) const {
  M23_CHECK(sample >= 0, "Sampler: sample index {} < 0", sample);
  SamplePlan p;
  p.clip = clip_of(sample);
  const auto w = philox4x32({lo32(sample), hi32(sample), kTagSample, 0}, options_.seed);
  const int64_t frames = frames_[static_cast<size_t>(p.clip)];
  const int64_t longest = std::min(options_.max_frames, frames);
  const int64_t lo = std::min(options_.min_frames, frames);  // a short clip: whole
  p.length = options_.whole_clips ? longest : lo + below(w[0], longest - lo + 1);
  p.start = below(w[1], frames - p.length + 1);
  p.mirror = static_cast<double>(w[2]) * 0x1p-32 < options_.mirror_probability;
  const int64_t nc = captions_[static_cast<size_t>(p.clip)];
  p.caption = nc > 0 ? below(w[3], nc) : -1;
  return p;
}

namespace {

// The plans of batch `index` (samples index * B ... index * B + B - 1) and their longest crop.
std::vector<SamplePlan> batch_plans(const Sampler& sampler, int64_t index, int64_t B, int64_t& fmax) {
  std::vector<SamplePlan> plans;
  fmax = 0;
  for (int64_t i = 0; i < B; ++i) {
    plans.push_back(sampler.plan(index * B + i));
    fmax = std::max(fmax, plans.back().length);
  }
  return plans;
}

}  // namespace

// ---- 3D ----

Batcher3D::Batcher3D(const std::vector<Clip3D>& clips, const BatchOptions& options) : options_(options) {
  check_options(options_, "Batcher3D");
  std::vector<int64_t> frames, captions;
  for (const Clip3D& c : clips) {
    M23_CHECK(c.joints.joints == 22 && c.joints.frames >= 1,
              "Batcher3D: clip '{}': joints must be (F, 22, 3)", c.name);
    M23_CHECK(c.fps > 0, "Batcher3D: clip '{}': fps {} must be > 0", c.name, c.fps);
    const int64_t f30 = resampled_length(c.joints.frames, c.fps, kBatchFps);
    if (f30 < shortest_clip(options_)) {
      ++dropped_short_;
      continue;
    }
    clips_.push_back({c.name, to_tensor(c.joints), c.fps, whole_clip_captions(c.captions)});
    frames.push_back(f30);
    captions.push_back(static_cast<int64_t>(clips_.back().captions.size()));
  }
  sampler_ = std::make_unique<Sampler>(std::move(frames), std::move(captions), options_);
}

Batcher3D::~Batcher3D() { prefetch_.reset(); }

Batch3D Batcher3D::batch(int64_t index) const {
  const int64_t B = options_.batch_size;
  int64_t fmax = 0;
  const std::vector<SamplePlan> plans = batch_plans(*sampler_, index, B, fmax);
  Batch3D out;
  out.index = index;
  out.joints = Tensor::zeros({B, fmax, 22, 3});
  for (int64_t i = 0; i < B; ++i) {
    const SamplePlan& p = plans[static_cast<size_t>(i)];
    const Item& c = clips_[static_cast<size_t>(p.clip)];
    float* dst = out.joints.data() + i * fmax * 66;
    copy_crop(c.joints, c.fps, p.start, p.length, dst);
    if (p.mirror) mirror_rows(dst, p.length, 3, true);
    std::string caption = p.caption >= 0 ? c.captions[static_cast<size_t>(p.caption)] : std::string();
    out.captions.push_back(p.mirror ? mirror_caption(caption) : caption);
    out.names.push_back(c.name);
    out.lengths.push_back(p.length);
    out.starts.push_back(p.start);
    out.mirrored.push_back(p.mirror ? 1 : 0);
  }
  out.mask = length_mask(out.lengths, fmax);
  return out;
}

Batch3D Batcher3D::next() {
  if (options_.prefetch == 0) return batch(next_++);
  if (!prefetch_)
    prefetch_ = std::make_unique<Prefetcher<Batch3D>>([this](int64_t i) { return batch(i); }, next_,
                                                      options_.threads, options_.prefetch);
  return prefetch_->next();
}

// ---- 2D ----

Batcher2D::Batcher2D(const std::vector<Clip2D>& clips, const BatchOptions& options) : options_(options) {
  check_options(options_, "Batcher2D");
  std::vector<int64_t> frames, captions;
  for (const Clip2D& c : clips) {
    M23_CHECK(c.keypoints.set == clips[0].keypoints.set, "Batcher2D: clip '{}' is {} but clip '{}' is {}",
              c.name, keypoint_set_name(c.keypoints.set), clips[0].name,
              keypoint_set_name(clips[0].keypoints.set));
    M23_CHECK(c.keypoints.fps > 0, "Batcher2D: clip '{}': fps {} must be > 0", c.name, c.keypoints.fps);
    Smpl22Keypoints s;
    try {
      s = to_smpl22(c.keypoints);
    } catch (const Error& e) {
      throw Error(fmt::format("Batcher2D: clip '{}': {}", c.name, e.what()));
    }
    present_ = s.present;
    const int64_t f30 = resampled_length(s.xy.size(0), c.keypoints.fps, kBatchFps);
    if (f30 < shortest_clip(options_)) {
      ++dropped_short_;
      continue;
    }
    clips_.push_back({c.name, s.xy, s.confidence, c.keypoints.fps, whole_clip_captions(c.captions)});
    frames.push_back(f30);
    captions.push_back(static_cast<int64_t>(clips_.back().captions.size()));
  }
  sampler_ = std::make_unique<Sampler>(std::move(frames), std::move(captions), options_);
}

Batcher2D::~Batcher2D() { prefetch_.reset(); }

Batch2D Batcher2D::batch(int64_t index) const {
  const int64_t B = options_.batch_size;
  int64_t fmax = 0;
  const std::vector<SamplePlan> plans = batch_plans(*sampler_, index, B, fmax);
  Batch2D out;
  out.index = index;
  out.present = present_;
  out.keypoints = Tensor::zeros({B, fmax, 22, 2});
  out.confidence = Tensor::zeros({B, fmax, 22});
  for (int64_t i = 0; i < B; ++i) {
    const SamplePlan& p = plans[static_cast<size_t>(i)];
    const Item& c = clips_[static_cast<size_t>(p.clip)];
    float* kp = out.keypoints.data() + i * fmax * 44;
    float* cf = out.confidence.data() + i * fmax * 22;
    copy_crop(c.xy, c.fps, p.start, p.length, kp);
    copy_crop(c.confidence, c.fps, p.start, p.length, cf);
    if (p.mirror) {
      mirror_rows(kp, p.length, 2, true);
      mirror_rows(cf, p.length, 1, false);
    }
    std::string caption = p.caption >= 0 ? c.captions[static_cast<size_t>(p.caption)] : std::string();
    out.captions.push_back(p.mirror ? mirror_caption(caption) : caption);
    out.names.push_back(c.name);
    out.lengths.push_back(p.length);
    out.starts.push_back(p.start);
    out.mirrored.push_back(p.mirror ? 1 : 0);
  }
  out.mask = length_mask(out.lengths, fmax);
  return out;
}

Batch2D Batcher2D::next() {
  if (options_.prefetch == 0) return batch(next_++);
  if (!prefetch_)
    prefetch_ = std::make_unique<Prefetcher<Batch2D>>([this](int64_t i) { return batch(i); }, next_,
                                                      options_.threads, options_.prefetch);
  return prefetch_->next();
}

}  // namespace m23::data
