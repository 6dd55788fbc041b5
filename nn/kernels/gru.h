#pragma once
// The fused recurrence of one GRU direction (the kernel of nn::GRU, nn/modules/recurrent.h), with
// torch.nn.GRU's gate order r, z, n. The GRU precomputes x W_ih^T + b_ih for all steps in one GEMM;
// gru_direction then runs the recurrence as one autograd node: one GEMM with W_hh per step, and a
// hand-written backward with one GEMM for dW_hh. gru_direction_composed is the same recurrence from
// autograd ops, the reference of the tests.
//   r = sigmoid(gx_r + W_hr h + b_hr), z = sigmoid(gx_z + W_hz h + b_hz),
//   n = tanh(gx_n + r * (W_hn h + b_hn)),  h' = (1 - z) * n + z * h.
#include <cstdint>
#include <span>

#include "tensor/tensor.h"

namespace m23::nn::detail {

// One direction of a GRU layer over a batch of unequal lengths. gx (B, T, 3H) = x W_ih^T + b_ih,
// h_init (B, H), w_hh (3H, H), b_hh (3H); lengths (B) in [1, T]. The forward direction takes steps
// t = 0 .. length-1, the reverse one t = length-1 .. 0. -> (B, T + 1, H): [:, :T] the state after
// step t (0 where t >= length), [:, T] the final state. Differentiable in all four tensors.
Tensor gru_direction(const Tensor& gx, const Tensor& h_init, const Tensor& w_hh, const Tensor& b_hh,
                     std::span<const int64_t> lengths, bool reverse);
// The same from autograd ops (masking with `where`), for tests.
Tensor gru_direction_composed(const Tensor& gx, const Tensor& h_init, const Tensor& w_hh, const Tensor& b_hh,
                              std::span<const int64_t> lengths, bool reverse);

}  // namespace m23::nn::detail
