#include "geometry/resample.h"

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

Tensor resample_length(const Tensor& x, int64_t frames) {
  M23_CHECK(x.defined() && x.ndim() >= 1, "resample: expected a tensor of shape (F, ...), got {}",
            x.defined() ? x.shape() : Shape{});
  const int64_t F = x.size(0);
  M23_CHECK(F >= 1, "resample: input has no frames (shape {})", x.shape());
  M23_CHECK(frames >= 1, "resample: {} output frames requested (need >= 1; input shape {})", frames,
            x.shape());
  const Tensor c = x.detach().contiguous();
  Shape out_shape = x.shape();
  out_shape[0] = frames;
  Tensor out = Tensor::empty(out_shape);
  const int64_t row = F > 0 ? c.numel() / F : 0;
  const float* in = c.data();
  float* o = out.data();
  // align_corners=True: output frame i samples t = i * (F - 1) / (frames - 1); one output frame -> t = 0.
  const double step = frames > 1 ? static_cast<double>(F - 1) / static_cast<double>(frames - 1) : 0.0;
  for (int64_t i = 0; i < frames; ++i) {
    const double t = step * static_cast<double>(i);
    int64_t i0 = static_cast<int64_t>(std::floor(t));
    if (i0 > F - 1) i0 = F - 1;
    const int64_t i1 = i0 < F - 1 ? i0 + 1 : i0;
    const double w1 = t - static_cast<double>(i0), w0 = 1.0 - w1;
    const float* a = in + i0 * row;
    const float* b = in + i1 * row;
    float* dst = o + i * row;
    for (int64_t k = 0; k < row; ++k) dst[k] = static_cast<float>(w0 * a[k] + w1 * b[k]);
  }
  return out;
}

Tensor resample_fps(const Tensor& x, double src_fps, double dst_fps) {
  M23_CHECK(x.defined() && x.ndim() >= 1, "resample: expected a tensor of shape (F, ...), got {}",
            x.defined() ? x.shape() : Shape{});
  const int64_t n = resampled_length(x.size(0), src_fps, dst_fps);
  M23_CHECK(n >= 1, "resample: {} frames at {} fps give no frames at {} fps", x.size(0), src_fps, dst_fps);
  return resample_length(x, n);
}

}  // namespace m23::geometry
