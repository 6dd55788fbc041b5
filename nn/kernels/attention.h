#pragma once
// Fused multi-head attention with torch.nn.MultiheadAttention's semantics and parameter layout,
// batch-first. One autograd node covers the whole layer:
//   in-projection -> scores -> key-padding mask -> softmax -> weighted values -> out-projection,
// with a hand-written backward that produces the gradients of the query input, the key/value input
// (memory) and all four parameters. The naive composition of primitive ops that it must equal is
// nn/kernels/attention_reference.h; attention across the views of a multi-view batch is
// nn/kernels/view_attention.h.
//
// Letters: N sequences, Lq query tokens, Lk key tokens, D model width, H heads, dh = D / H.
#include <cstdint>
#include <memory>

#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::nn {

// out (N, Lq, D) = MultiheadAttention(query = query_in, key = value = kv_in):
//   [q | k | v] = [query_in | kv_in | kv_in] @ in_proj_weight^T + in_proj_bias, split in rows 0..D,
//   D..2D, 2D..3D of in_proj_weight; per head h (columns h*dh .. (h+1)*dh):
//   a_h = softmax(q_h k_h^T / sqrt(dh), masked keys excluded) v_h; out = a @ out_proj_weight^T +
//   out_proj_bias.
//   query_in (N, Lq, D), kv_in (N, Lk, D): any strides (copied to contiguous if needed).
//   in_proj_weight (3D, D), in_proj_bias (3D) or undefined, out_proj_weight (D, D),
//   out_proj_bias (D) or undefined; heads divides D.
//   key_padding_mask (N, Lk) fp32, nonzero = ignore that key (PyTorch's bool True), or undefined.
// Self-attention is detected when query_in and kv_in are the same tensor (same data and the same
// autograd identity): then q, k and v come from one (N*L, D) x (D, 3D) product. For cross-attention
// only the unmasked memory rows are projected (masked keys contribute nothing to the output, and
// get zero gradient).
// A query whose keys are all masked attends to nothing: its a_h is 0 (so out = out_proj_bias),
// where PyTorch gives NaN.
// Memory: with grad, the node keeps the projected q/k/v, the probabilities (H*Lq*Kc floats, Kc the
// unmasked keys over all sequences) and the heads' outputs (N*Lq*D).
// Threads: the result is bitwise the same for any thread count.
//
// Attention dropout (torch's MultiheadAttention(dropout=p) in training): each probability is kept
// with probability 1 - p and scaled by 1 / (1 - p) before it weights the values; the softmax itself
// (and its backward) sees the undropped probabilities. The masks come from `dropout_gen` (Philox:
// the same for a seed whatever the thread count), which is required when dropout_p > 0.
struct AttentionDropout {
  float p = 0.0f;            // in [0, 1); 0 = none
  Generator* gen = nullptr;  // required when p > 0
};
Tensor multihead_attention(const Tensor& query_in, const Tensor& kv_in, const Tensor& in_proj_weight,
                           const Tensor& in_proj_bias, const Tensor& out_proj_weight,
                           const Tensor& out_proj_bias, int64_t heads,
                           const Tensor& key_padding_mask = Tensor(), const AttentionDropout& dropout = {});

// The key/value side of a cross-attention whose memory does not change between calls (sampling:
// the text memory is the same at every denoising step): the unmasked memory rows projected to
// keys and values, biases added, once. multihead_attention(query_in, project_memory(kv_in, w_in,
// b_in, heads, mask), w_in, b_in, ...) is bitwise multihead_attention(query_in, kv_in, w_in, b_in,
// ..., mask), without grad. Valid while the in-projection's values do not change (it is checked
// to be the same tensor, not the same values). Cheap to copy (shared).
class AttentionMemory {
 public:
  AttentionMemory() = default;
  int64_t sequences() const;  // N
  int64_t keys() const;       // Lk

  struct Impl;

 private:
  explicit AttentionMemory(std::shared_ptr<const Impl> impl);
  std::shared_ptr<const Impl> impl_;
  friend AttentionMemory project_memory(const Tensor&, const Tensor&, const Tensor&, int64_t, const Tensor&);
  friend Tensor multihead_attention(const Tensor&, const AttentionMemory&, const Tensor&, const Tensor&,
                                    const Tensor&, const Tensor&, int64_t);
};
// kv_in (N, Lk, D), key_padding_mask (N, Lk) or undefined: as multihead_attention's.
AttentionMemory project_memory(const Tensor& kv_in, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                               int64_t heads, const Tensor& key_padding_mask = Tensor());
// Inference only (an error with grad enabled): query_in (N, Lq, D) with N = memory.sequences().
Tensor multihead_attention(const Tensor& query_in, const AttentionMemory& memory,
                           const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                           const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads);

}  // namespace m23::nn
