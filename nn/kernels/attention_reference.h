#pragma once
// Naive references for the fused attention kernels, composed from the tensor library's primitive
// differentiable ops (linear, reshape/permute, matmul, masked_fill, softmax). Slow and memory-hungry
// (one node per op, every intermediate kept); the tests compare nn/kernels/attention.h and
// nn/kernels/view_attention.h against them, outputs and every gradient.
#include <cstdint>

#include "tensor/tensor.h"

namespace m23::nn::reference {

// Same contract as nn::multihead_attention (nn/kernels/attention.h), including "a query whose keys are all
// masked attends to nothing" (softmax of an all -inf row is 0 in the tensor library).
// query_in (N, Lq, D), kv_in (N, Lk, D), key_padding_mask (N, Lk) nonzero = ignore, or undefined.
Tensor multihead_attention(const Tensor& query_in, const Tensor& kv_in, const Tensor& in_proj_weight,
                           const Tensor& in_proj_bias, const Tensor& out_proj_weight,
                           const Tensor& out_proj_bias, int64_t heads,
                           const Tensor& key_padding_mask = Tensor());

// Same contract as nn::view_attention: x (B, V, L, D) -> (B, V, L, D), attention over the V axis.
Tensor view_attention(const Tensor& x, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                      const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads);

}  // namespace m23::nn::reference
