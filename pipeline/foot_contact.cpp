#include "pipeline/foot_contact.h"

#include <cmath>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::pipeline {

namespace {
void check_layout(const Tensor& x, const char* what) {
  M23_CHECK(x.defined() && x.ndim() == 4 && x.size(2) == kChannels && x.size(3) >= 2,
            "foot contact: {} must be (B, V, {}, F) with F >= 2, got {}", what, kChannels,
            x.defined() ? shape_str(x) : std::string("undefined"));
}
}  // namespace

Tensor foot_displacement(const Tensor& x) {
  check_layout(x, "x");
  const int64_t F = x.size(3);
  const Tensor root = x.slice(2, 2 * 21, 2 * 22).slice(3, 0, F - 1);
  std::vector<Tensor> feet;
  for (const int p : kFootPoints) {
    const Tensor q = x.slice(2, 2 * p, 2 * p + 2);
    feet.push_back(q.slice(3, 1, F) - q.slice(3, 0, F - 1) + root);
  }
  return concat(feet, 2);
}

Tensor foot_contact_mask(const Tensor& x0, const Tensor& loss_mask, const std::vector<int64_t>& lengths,
                         const std::vector<uint8_t>& video, double speed) {
  check_layout(x0, "x0");
  M23_CHECK(loss_mask.shape() == x0.shape(), "foot contact: the loss mask {} is not x0's shape {}",
            shape_str(loss_mask), shape_str(x0));
  const int64_t B = x0.size(0), V = x0.size(1), F = x0.size(3);
  M23_CHECK(
      static_cast<int64_t>(lengths.size()) == B && (video.empty() || static_cast<int64_t>(video.size()) == B),
      "foot contact: {} lengths and {} video flags for a batch of {}", lengths.size(), video.size(), B);
  M23_CHECK(speed > 0, "foot contact: the contact speed must be > 0, got {}", speed);
  const Tensor d = foot_displacement(x0).contiguous();
  const Tensor m = loss_mask.contiguous();
  Tensor out = Tensor::zeros({B, V, 8, F - 1});
  const float *dd = d.data(), *mm = m.data();
  float* o = out.data();
  const bool every = std::isinf(speed);
  const float s2 = every ? 0.f : static_cast<float>(speed * speed);
  for (int64_t b = 0; b < B; ++b) {
    if (!video.empty() && video[static_cast<size_t>(b)]) continue;
    const int64_t T = std::min(lengths[static_cast<size_t>(b)], F) - 1;
    for (int64_t v = 0; v < V; ++v) {
      const float* mbv = mm + (b * V + v) * kChannels * F;
      const float* dbv = dd + (b * V + v) * 8 * (F - 1);
      float* obv = o + (b * V + v) * 8 * (F - 1);
      for (int k = 0; k < 4; ++k) {
        const int p = kFootPoints[k];
        const auto kept = [&](int ch, int64_t f) { return mbv[ch * F + f] != 0.f; };
        for (int64_t t = 0; t < T; ++t) {
          if (!kept(2 * p, t) || !kept(2 * p + 1, t) || !kept(2 * p, t + 1) || !kept(2 * p + 1, t + 1) ||
              !kept(42, t) || !kept(43, t))
            continue;
          const float dx = dbv[(2 * k) * (F - 1) + t], dy = dbv[(2 * k + 1) * (F - 1) + t];
          if (!every && dx * dx + dy * dy >= s2) continue;
          obv[(2 * k) * (F - 1) + t] = 1.f;
          obv[(2 * k + 1) * (F - 1) + t] = 1.f;
        }
      }
    }
  }
  return out;
}

Tensor foot_contact_loss(const Tensor& pred, const Tensor& mask, float scale,
                         const std::vector<float>& weights, const Tensor& target) {
  check_layout(pred, "pred");
  const int64_t B = pred.size(0);
  M23_CHECK(mask.shape() == Shape({B, pred.size(1), 8, pred.size(3) - 1}),
            "foot contact: the mask {} does not fit pred {}", shape_str(mask), shape_str(pred));
  M23_CHECK(std::isfinite(scale) && scale > 0, "foot contact: the scale must be > 0, got {}", scale);
  M23_CHECK(weights.empty() || static_cast<int64_t>(weights.size()) == B,
            "foot contact: {} weights for a batch of {}", weights.size(), B);
  Tensor m = mask;
  if (!weights.empty()) m = mask * Tensor::from_vector({B, 1, 1, 1}, weights);
  const double n = sum(mask).item();
  M23_CHECK(!target.defined() || target.shape() == pred.shape(),
            "foot contact: the target {} is not pred's shape {}", shape_str(target), shape_str(pred));
  Tensor d = foot_displacement(pred);
  if (target.defined()) {
    Tensor dt;
    {
      NoGradGuard ng;  // the target is data
      dt = foot_displacement(target).contiguous();
    }
    d = d - dt;
  }
  d = d / scale;
  if (n == 0) return sum(square(d) * 0.f);
  return sum(square(d) * m) / static_cast<float>(n);
}

}  // namespace m23::pipeline
