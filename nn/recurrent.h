#pragma once
// Sequence layers over time-major activations (B, T, C): Conv1d and GRU, with PyTorch's parameter
// names and layouts, so a torch state dict loads unchanged (nn/module.h):
//   Conv1d "weight" (Cout, Cin, K), "bias" (Cout);
//   GRU "weight_ih_l0" (3H, I), "weight_hh_l0" (3H, H), "bias_ih_l0", "bias_hh_l0" (3H), and the same
//   with the suffix "_reverse" for the backward direction of a bidirectional GRU (gate rows r, z, n).
// Conv1d is composed of differentiable ops (im2col by index_select + one GEMM). The GRU precomputes
// x W_ih^T + b_ih for all steps in one GEMM and runs each direction's recurrence as one fused op
// (detail::gru_direction: one GEMM with W_hh per step, hand-written backward with one GEMM for dW_hh);
// detail::gru_direction_composed is the same recurrence from autograd ops, the reference of the tests.
#include <cstdint>
#include <span>
#include <string>

#include "nn/module.h"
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

struct GRUOutput {
  Tensor output;  // (B, T, D*H): the per-step states, forward then reverse halves; zeros at t >= length
  Tensor h_n;     // (D, B, H): each direction's final state
};

// torch.nn.GRU(input_size, hidden_size, num_layers=1, batch_first=True, bidirectional) run on a packed
// sequence (pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)) and unpacked with
// pad_packed_sequence, but with the output padded to the input's T:
//   r = sigmoid(W_ir x + b_ir + W_hr h + b_hr), z = sigmoid(W_iz x + b_iz + W_hz h + b_hz),
//   n = tanh(W_in x + b_in + r * (W_hn h + b_hn)),  h' = (1 - z) * n + z * h.
// The forward direction runs t = 0 .. length-1 from h0[0]; the reverse one t = length-1 .. 0 from
// h0[1]; h_n holds the state after each direction's last step. Lengths may come in any order.
class GRU : public Module {
 public:
  GRU(int64_t input_size, int64_t hidden_size, Generator& gen, bool bidirectional = false);
  // x (B, T, I); lengths (B), each in [1, T]; h0 (D, B, H) or undefined (zeros). D = 2 if
  // bidirectional, else 1.
  GRUOutput forward(const Tensor& x, std::span<const int64_t> lengths, const Tensor& h0 = Tensor());
  GRUOutput operator()(const Tensor& x, std::span<const int64_t> lengths, const Tensor& h0 = Tensor()) {
    return forward(x, lengths, h0);
  }

  int64_t input_size() const { return in_; }
  int64_t hidden_size() const { return hidden_; }
  bool bidirectional() const { return bidir_; }
  int num_directions() const { return bidir_ ? 2 : 1; }
  std::string describe() const;  // "GRU(512 -> 1024, bidirectional)"

 private:
  struct Direction {
    Tensor w_ih, w_hh, b_ih, b_hh;
  };
  int64_t in_, hidden_;
  bool bidir_;
  Direction dir_[2];
};

namespace detail {

// One direction of a GRU layer over a batch of unequal lengths. gx (B, T, 3H) = x W_ih^T + b_ih,
// h_init (B, H), w_hh (3H, H), b_hh (3H); lengths (B) in [1, T]. The forward direction takes steps
// t = 0 .. length-1, the reverse one t = length-1 .. 0. -> (B, T + 1, H): [:, :T] the state after
// step t (0 where t >= length), [:, T] the final state. Differentiable in all four tensors.
Tensor gru_direction(const Tensor& gx, const Tensor& h_init, const Tensor& w_hh, const Tensor& b_hh,
                     std::span<const int64_t> lengths, bool reverse);
// The same from autograd ops (masking with `where`), for tests.
Tensor gru_direction_composed(const Tensor& gx, const Tensor& h_init, const Tensor& w_hh, const Tensor& b_hh,
                              std::span<const int64_t> lengths, bool reverse);

}  // namespace detail

}  // namespace m23::nn
