#include "geometry/resample.h"

#include <algorithm>
#include <cmath>

#include "tensor/error.h"

namespace m23::geometry {

int64_t resampled_length(int64_t frames, double src_fps, double dst_fps) {
  M23_CHECK(src_fps > 0 && dst_fps > 0 && std::isfinite(src_fps) && std::isfinite(dst_fps),
            "resample: frame rates must be positive, got {} -> {}", src_fps, dst_fps);
  M23_CHECK(frames >= 0, "resample: negative frame count {}", frames);
  // Python's int(N * (1.0 * target / original)): the scale first, then the product, truncated.
  const double scale = dst_fps / src_fps;
  return static_cast<int64_t>(static_cast<double>(frames) * scale);
}

namespace {

// x (F, ...) -> (frames, ...): output frame i is x at input time time_of(i) (in frames, within
// [0, F - 1]), linear between its two neighbouring frames.
template <class TimeOf>
Tensor sample_at(const Tensor& x, int64_t frames, TimeOf time_of) {
  const int64_t F = x.size(0);
  const Tensor c = x.detach().contiguous();
  Shape out_shape = x.shape();
  out_shape[0] = frames;
  Tensor out = Tensor::empty(out_shape);
  const int64_t row = c.numel() / F;
  const float* in = c.data();
  float* o = out.data();
  for (int64_t i = 0; i < frames; ++i) {
    const double t = time_of(i);
    const int64_t i0 = std::min(static_cast<int64_t>(std::floor(t)), F - 1);
    const int64_t i1 = i0 < F - 1 ? i0 + 1 : i0;
    const double w1 = t - static_cast<double>(i0), w0 = 1.0 - w1;
    const float* a = in + i0 * row;
    const float* b = in + i1 * row;
    float* dst = o + i * row;
    for (int64_t k = 0; k < row; ++k) dst[k] = static_cast<float>(w0 * a[k] + w1 * b[k]);
  }
  return out;
}

// Input time of output frame i at ratio r = src / dst, snapped to a whole frame when it is one up to
// rounding (i · 1.5 computed as 3.0000000000000004 is frame 3, not 1e-16 of frame 4).
double sample_time(int64_t i, double r) {
  const double t = static_cast<double>(i) * r;
  const double whole = std::round(t);
  return std::abs(t - whole) <= 1e-9 * std::max(1.0, whole) ? whole : t;
}

}  // namespace

Tensor resample_length(const Tensor& x, int64_t frames) {
  M23_CHECK(x.defined() && x.ndim() >= 1, "resample: expected a tensor of shape (F, ...), got {}",
            x.defined() ? x.shape() : Shape{});
  const int64_t F = x.size(0);
  M23_CHECK(F >= 1, "resample: input has no frames (shape {})", x.shape());
  M23_CHECK(frames >= 1, "resample: {} output frames requested (need >= 1; input shape {})", frames,
            x.shape());
  // align_corners=True: output frame i samples t = i * (F - 1) / (frames - 1); one output frame -> t = 0.
  const double step = frames > 1 ? static_cast<double>(F - 1) / static_cast<double>(frames - 1) : 0.0;
  return sample_at(x, frames, [step](int64_t i) { return step * static_cast<double>(i); });
}

Tensor resample_fps(const Tensor& x, double src_fps, double dst_fps) {
  M23_CHECK(x.defined() && x.ndim() >= 1, "resample: expected a tensor of shape (F, ...), got {}",
            x.defined() ? x.shape() : Shape{});
  const int64_t n = resampled_length(x.size(0), src_fps, dst_fps);
  M23_CHECK(n >= 1, "resample: {} frames at {} fps give no frames at {} fps", x.size(0), src_fps, dst_fps);
  return resample_length(x, n);
}

int64_t rate_length(int64_t frames, double src_fps, double dst_fps) {
  M23_CHECK(src_fps > 0 && dst_fps > 0 && std::isfinite(src_fps) && std::isfinite(dst_fps),
            "resample: frame rates must be positive, got {} -> {}", src_fps, dst_fps);
  M23_CHECK(frames >= 1, "resample: {} input frames (need >= 1)", frames);
  const double r = src_fps / dst_fps;
  M23_CHECK(static_cast<double>(frames - 1) / r < 1e8,
            "resample: {} frames from {} to {} fps would be more than 1e8 frames", frames, src_fps, dst_fps);
  // The last i with i · r <= F − 1 (with sample_time's snapping, so 89 / 1.5 gives i = 59).
  int64_t n = static_cast<int64_t>(std::floor(static_cast<double>(frames - 1) / r)) + 1;
  while (n > 1 && sample_time(n - 1, r) > static_cast<double>(frames - 1)) --n;
  while (sample_time(n, r) <= static_cast<double>(frames - 1)) ++n;
  return n;
}

Tensor resample_rate(const Tensor& x, double src_fps, double dst_fps) {
  M23_CHECK(x.defined() && x.ndim() >= 1, "resample: expected a tensor of shape (F, ...), got {}",
            x.defined() ? x.shape() : Shape{});
  const int64_t F = x.size(0);
  const int64_t frames = rate_length(F, src_fps, dst_fps);
  const double r = src_fps / dst_fps;
  return sample_at(x, frames, [r](int64_t i) { return sample_time(i, r); });
}

}  // namespace m23::geometry
