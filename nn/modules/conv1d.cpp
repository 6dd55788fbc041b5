#include "nn/modules/conv1d.h"

#include <cmath>
#include <string>
#include <vector>

#include "nn/modules/init.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"

namespace m23::nn {

// ---- Conv1d ----

Conv1d::Conv1d(int64_t in_channels, int64_t out_channels, int64_t kernel_size, Generator& gen, int64_t stride,
               int64_t padding, bool bias)
    : UnaryModule("Conv1d"),
      in_(in_channels),
      out_(out_channels),
      k_(kernel_size),
      stride_(stride),
      pad_(padding) {
  M23_CHECK(in_ > 0 && out_ > 0 && k_ > 0,
            "Conv1d: channels and kernel size must be positive, got in={} out={} k={}", in_, out_, k_);
  M23_CHECK(stride_ > 0 && pad_ >= 0,
            "Conv1d: stride must be positive and padding >= 0, got stride={} padding={}", stride_, pad_);
  weight_ = register_parameter("weight", Tensor::empty({out_, in_, k_}));
  if (bias) bias_ = register_parameter("bias", Tensor::empty({out_}));
  // nn.Conv1d.reset_parameters: kaiming_uniform_(a=sqrt(5)) = U(-1/sqrt(fan_in), 1/sqrt(fan_in)), bias alike.
  const float b = static_cast<float>(1.0 / std::sqrt(static_cast<double>(in_ * k_)));
  init::uniform_(weight_, -b, b, gen);
  if (bias) init::uniform_(bias_, -b, b, gen);
}

std::string Conv1d::describe() const {
  return fmt::format("Conv1d({} -> {}, k={}, s={}, p={}{})", in_, out_, k_, stride_, pad_,
                     bias_.defined() ? "" : ", no bias");
}

int64_t Conv1d::output_length(int64_t T) const {
  const int64_t span = T + 2 * pad_ - k_;
  M23_CHECK(span >= 0, "{}: input length {} is shorter than the kernel (with padding)", describe(), T);
  return span / stride_ + 1;
}

Tensor Conv1d::forward(const Tensor& x) {
  M23_CHECK(x.defined(), "{}: undefined input", describe());
  M23_CHECK(x.ndim() == 3 && x.size(2) == in_, "{}: input {} must be (B, T, {})", describe(), shape_str(x),
            in_);
  const int64_t B = x.size(0), T = x.size(1);
  const int64_t To = output_length(T);
  Tensor xp = x;  // (B, T + 2p, Cin)
  if (pad_ > 0) {
    const Tensor z = Tensor::zeros({B, pad_, in_});
    xp = concat({z, x, z}, 1);
  }
  // im2col: row t*K + k of `cols` is xp[:, t*stride + k], so cols (B, To, K*Cin) has the taps of output
  // t in the order (k, c); the weight (Cout, Cin, K) is permuted to (Cout, K, Cin) to match.
  std::vector<int64_t> idx(static_cast<size_t>(To * k_));
  for (int64_t t = 0; t < To; ++t)
    for (int64_t k = 0; k < k_; ++k) idx[static_cast<size_t>(t * k_ + k)] = t * stride_ + k;
  const Tensor cols = index_select(xp, 1, idx).view({B, To, k_ * in_});
  const Tensor w = weight_.permute({0, 2, 1}).reshape({out_, k_ * in_});
  return linear(cols, w, bias_);
}

}  // namespace m23::nn
