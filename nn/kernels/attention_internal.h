#pragma once
// The fused multi-head attention's node and the helpers its forward (nn/kernels/attention.cpp) and
// backward (nn/kernels/attention_backward.cpp) share. Internal to nn/kernels/.
//
// Letters: N sequences, Lq query tokens, Lk key tokens, D width, H heads, dh = D / H,
// Kc = number of unmasked keys over all sequences.
//
// Storage of the projected operands, in one of two layouts:
//   packed (self-attention with no key masked): qkv (N*Lq, 3D) = [q | k | v] with biases, from one
//                    GEMM; the keys of sequence n are its rows n*Lk .. (n+1)*Lk.
//   split (cross-attention, or self-attention with masked keys): qkv (N*Lq, D) = q with bias;
//                    kv (Kc, 2D) = [k | v] of the unmasked key rows only (gathered before the
//                    projection, so masked keys cost no FLOPs), sequence n's keys at rows
//                    start[n] .. start[n+1].
// Probabilities p: for (n, h) a (Lq, count[n]) block at offset H*Lq*start[n] + h*Lq*count[n], over
// the unmasked keys of sequence n in increasing position.
#include <cstdint>
#include <vector>

#include "tensor/autograd.h"

namespace m23::nn::detail {

// Which keys of each sequence take part (a key-padding mask turned into index lists).
struct KeyPlan {
  std::vector<int64_t> count;  // (N) unmasked keys of sequence n
  std::vector<int64_t> start;  // (N + 1) prefix sums of count
  std::vector<int64_t> index;  // (Kc) key positions, sequence by sequence, increasing
  bool full = true;            // no key is masked
  int64_t max_count = 0;
  int64_t total() const { return start.back(); }
};

// mask: (N, Lk) contiguous, nonzero = masked; or undefined (every key valid).
KeyPlan make_key_plan(const Tensor& mask, int64_t N, int64_t Lk);

struct MhaDims {
  int64_t N = 0, Lq = 0, Lk = 0, D = 0, H = 0, dh = 0;
  float scale = 1.0f;   // 1 / sqrt(dh)
  bool self = false;    // query and key/value inputs are one tensor (one gradient)
  bool packed = false;  // the packed layout (see above)
  // Attention dropout: element i of the probability block of task t = n * H + h is kept iff the
  // Philox uniform at counter drop_first + t * drop_stride + i of stream drop_seed is >= drop_p
  // (drop_stride >= Lq * max_count, a multiple of 4: every block starts on a whole Philox block).
  float drop_p = 0.0f;
  uint64_t drop_seed = 0, drop_first = 0, drop_stride = 0;
};

// pd (rows, c) := p * keep / (1 - drop_p) for the probability block of task t = n * H + h.
void dropout_probs(const MhaDims& d, int64_t task, const float* p, int64_t rows, int64_t c, float* pd);

// Pointers to the operands of one (sequence, head): q (Lq, dh) rows of stride ldq; k and v rows of
// its j-th unmasked key (j = 0 .. count-1) at k + j*ldkv and v + j*ldkv.
struct HeadOperands {
  float* q = nullptr;
  int64_t ldq = 0;
  float* k = nullptr;
  float* v = nullptr;
  int64_t ldkv = 0;
};

inline HeadOperands head_operands(const MhaDims& d, const KeyPlan& plan, float* qkv, float* kv, int64_t n,
                                  int64_t h) {
  HeadOperands o;
  const int64_t D = d.D, off = h * d.dh;
  if (d.packed) {
    o.ldq = o.ldkv = 3 * D;
    o.q = qkv + n * d.Lq * 3 * D + off;
    o.k = qkv + n * d.Lk * 3 * D + D + off;
  } else {
    o.ldq = D;
    o.q = qkv + n * d.Lq * D + off;
    o.ldkv = 2 * D;
    o.k = kv + plan.start[static_cast<size_t>(n)] * 2 * D + off;
  }
  o.v = o.k + D;
  return o;
}

inline int64_t p_offset(const MhaDims& d, const KeyPlan& plan, int64_t n, int64_t h) {
  const auto i = static_cast<size_t>(n);
  return d.H * d.Lq * plan.start[i] + h * d.Lq * plan.count[i];
}

// dst (Kc, D) := the unmasked key rows of src (N*Lk, D), sequence by sequence.
void gather_key_rows(const KeyPlan& plan, const float* src, int64_t Lk, int64_t D, float* dst);

// One node for the whole layer. Inputs: self {x, w_in, b_in, w_out, b_out};
// cross {x, memory, w_in, b_in, w_out, b_out}.
struct MhaNode final : Node {
  MhaDims d;
  KeyPlan plan;
  // xq, xkv and attn are kept only when the weight whose gradient reads them requires grad.
  Saved xq;           // (N*Lq, D) query input, contiguous (for dW_in)
  Saved xkv;          // cross: (Kc, D) unmasked memory rows (the memory itself if nothing is masked);
                      // self-attention gathers its key rows from xq again in backward
  Saved w_in, w_out;  // (3D, D), (D, D) contiguous
  Tensor qkv, kv;     // see the file comment
  Tensor p;           // probabilities
  Tensor attn;        // (N*Lq, D) the heads' outputs, input of the out-projection (for dW_out)
  const char* name() const override { return "multihead_attention"; }
  void backward(const Tensor& g) override;  // nn/kernels/attention_backward.cpp
  void release() override {
    xq.reset();
    xkv.reset();
    w_in.reset();
    w_out.reset();
    qkv = kv = p = attn = Tensor();
  }
};

}  // namespace m23::nn::detail
