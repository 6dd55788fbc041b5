// Naive attention references (nn/kernels/attention_reference.h): every step a primitive op.
#include "nn/kernels/attention_reference.h"

#include <cmath>
#include <limits>

#include "tensor/ops.h"

namespace m23::nn::reference {
namespace {

// x (N, L, D) -> (N, H, L, dh)
Tensor split_heads(const Tensor& x, int64_t H) {
  const int64_t N = x.size(0), L = x.size(1), D = x.size(2);
  return x.reshape({N, L, H, D / H}).permute({0, 2, 1, 3});
}

Tensor slice_or_undefined(const Tensor& b, int64_t lo, int64_t hi) {
  return b.defined() ? b.slice(0, lo, hi) : Tensor();
}

}  // namespace

Tensor multihead_attention(const Tensor& query_in, const Tensor& kv_in, const Tensor& in_proj_weight,
                           const Tensor& in_proj_bias, const Tensor& out_proj_weight,
                           const Tensor& out_proj_bias, int64_t heads, const Tensor& key_padding_mask) {
  const int64_t N = query_in.size(0), Lq = query_in.size(1), D = query_in.size(2), H = heads;
  const Tensor q = linear(query_in, in_proj_weight.slice(0, 0, D), slice_or_undefined(in_proj_bias, 0, D));
  const Tensor k =
      linear(kv_in, in_proj_weight.slice(0, D, 2 * D), slice_or_undefined(in_proj_bias, D, 2 * D));
  const Tensor v =
      linear(kv_in, in_proj_weight.slice(0, 2 * D, 3 * D), slice_or_undefined(in_proj_bias, 2 * D, 3 * D));
  const float scale = 1.0f / std::sqrt(static_cast<float>(D / H));
  // s (N, H, Lq, Lk)
  Tensor s = mul(matmul(split_heads(q, H), split_heads(k, H).transpose(-2, -1)), scale);
  if (key_padding_mask.defined()) {
    const Tensor m = key_padding_mask.reshape({N, 1, 1, key_padding_mask.size(1)});
    s = masked_fill(s, m, -std::numeric_limits<float>::infinity());
  }
  const Tensor a = matmul(softmax(s, -1), split_heads(v, H));  // (N, H, Lq, dh)
  const Tensor merged = a.permute({0, 2, 1, 3}).reshape({N, Lq, D});
  return linear(merged, out_proj_weight, out_proj_bias);
}

Tensor view_attention(const Tensor& x, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                      const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads) {
  const int64_t B = x.size(0), V = x.size(1), L = x.size(2), D = x.size(3);
  // Each (b, l) is a sequence of its V views.
  const Tensor seq = x.permute({0, 2, 1, 3}).reshape({B * L, V, D});
  const Tensor y =
      multihead_attention(seq, seq, in_proj_weight, in_proj_bias, out_proj_weight, out_proj_bias, heads);
  return y.reshape({B, L, V, D}).permute({0, 2, 1, 3}).contiguous();
}

}  // namespace m23::nn::reference
