#pragma once
// View attention: multi-head self-attention across the V views of every (sample, token) of a
// multi-view batch — the multi-view denoiser's mv_attn (../shared/SPEC.md §3). The same maths and
// parameters as torch.nn.MultiheadAttention applied to sequences of length V (no mask), as the peer
// does with x.permute(2, 0, 1, 3).reshape(V, L*B, D), but on m23's (B, V, L, D) layout directly and
// as one fused autograd node: two large GEMMs over all B*V*L rows (in- and out-projection) around
// a V x V attention kernel specialised for small V.
//
// Letters: B samples, V views, L tokens, D width, H heads, dh = D / H.
#include <cstdint>

#include "nn/kernels/attention.h"
#include "tensor/tensor.h"

namespace m23::nn {

// out (B, V, L, D): for every (b, l), multi-head attention over the V rows x[b, :, l, :].
//   x (B, V, L, D) any strides (copied to contiguous if needed), 1 <= V <= 16.
//   in_proj_weight (3D, D), in_proj_bias (3D) or undefined, out_proj_weight (D, D),
//   out_proj_bias (D) or undefined; heads divides D.
// Threads: the result is bitwise the same for any thread count.
Tensor view_attention(const Tensor& x, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                      const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads);

// The same attention with dropout on the V x V attention probabilities (torch's
// MultiheadAttention(dropout=p) in training, as the published mv_attn): computed as
// multihead_attention (nn/kernels/attention.h) on the (B*L, V, D) rearrangement of x, so the masks and the
// scaling are exactly that kernel's. With dropout.p = 0 it equals view_attention (up to rounding);
// the training path of ViewAttention when its dropout is on.
Tensor view_attention_dropout(const Tensor& x, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                              const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads,
                              const AttentionDropout& dropout);

}  // namespace m23::nn
