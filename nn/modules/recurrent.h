#pragma once
// torch.nn.GRU over time-major activations (B, T, C), with PyTorch's parameter names and layouts, so
// a torch state dict loads unchanged (nn/modules/module.h): "weight_ih_l0" (3H, I), "weight_hh_l0"
// (3H, H), "bias_ih_l0", "bias_hh_l0" (3H), and the same with the suffix "_reverse" for the backward
// direction of a bidirectional GRU (gate rows r, z, n). The GRU precomputes x W_ih^T + b_ih for all
// steps in one GEMM and runs each direction's recurrence as one fused op (nn/kernels/gru.h).
#include <cstdint>
#include <span>
#include <string>

#include "nn/modules/module.h"
#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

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

}  // namespace m23::nn
