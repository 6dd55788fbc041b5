#pragma once
// torch.nn.Conv1d over time-major activations (B, T, C), with PyTorch's parameter names and layout,
// so a torch state dict loads unchanged (nn/modules/module.h): "weight" (Cout, Cin, K), "bias" (Cout).
// Composed of differentiable ops (im2col by index_select + one GEMM).
#include <cstdint>
#include <string>

#include "nn/modules/module.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

// torch.nn.Conv1d(in, out, kernel_size, stride, padding) with zero padding, applied along the time
// axis of (B, T, Cin) input: y[b, t, o] = bias[o] + sum_{c,k} weight[o, c, k] * xpad[b, t*stride + k, c]
// where xpad has `padding` zero rows on both ends. Initialised as nn.Conv1d.reset_parameters.
class Conv1d : public UnaryModule {
 public:
  Conv1d(int64_t in_channels, int64_t out_channels, int64_t kernel_size, Generator& gen, int64_t stride = 1,
         int64_t padding = 0, bool bias = true);
  // x (B, T, Cin) -> (B, T_out, Cout), T_out = (T + 2*padding - K) / stride + 1 (must be >= 1).
  Tensor forward(const Tensor& x) override;
  // The output length for input length T (throws if the input is too short).
  int64_t output_length(int64_t T) const;

  int64_t in_channels() const { return in_; }
  int64_t out_channels() const { return out_; }
  int64_t kernel_size() const { return k_; }
  int64_t stride() const { return stride_; }
  int64_t padding() const { return pad_; }
  const Tensor& weight() const { return weight_; }  // (Cout, Cin, K)
  const Tensor& bias() const { return bias_; }      // (Cout) or undefined
  std::string describe() const;                     // "Conv1d(259 -> 512, k=4, s=2, p=1)"

 private:
  int64_t in_, out_, k_, stride_, pad_;
  Tensor weight_, bias_;
};

}  // namespace m23::nn
