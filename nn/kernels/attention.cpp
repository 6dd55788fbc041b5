// Fused multi-head attention: forward, shape checks and the key plan. The backward is in
// nn/kernels/attention_backward.cpp; layouts in nn/kernels/attention_internal.h.
//
// Work per call (N*Lq query rows, Kc unmasked keys):
//   1. projections, each one GEMM over all rows (multithreaded inside the GEMM):
//      self-attention without masked keys: qkv (N*L, 3D) = x @ w_in^T;
//      otherwise q (N*Lq, D) = x @ w_q^T and kv (Kc, 2D) = (unmasked key rows) @ w_kv^T, so masked
//      keys cost nothing (the peer's lengths 120..197 mask ~20% of the self-attention keys, its
//      text lengths 4..19 ~85% of the memory rows).
//   2. per (sequence, head), in an OpenMP loop (the GEMMs inside run on the calling thread):
//      add the biases to its q/k/v block, s = scale * q k^T, softmax, a = p v into its (Lq, dh)
//      block of attn.
//   3. out (N*Lq, D) = attn @ w_out^T + b_out: one GEMM.
//
// Probabilities are saved for backward, not recomputed flash-attention style. Measured here
// (N=32, L=197, D=512, H=4, key lengths 120..197, 1 thread, CPU time): the per-head score GEMMs
// plus softmax, which a recomputation would repeat in backward, take ~15 ms, while the saved
// probabilities (H*L*Kc floats, ~16 MB) take ~0.4 ms to write and ~1-2.5 ms to read back; every
// (Lq, count) block of scores (<= 155 KB) fits in L2 either way, so tiling over keys would save no
// cache misses at these lengths. Without grad the probabilities go to a per-thread scratch block.

#include "nn/kernels/attention.h"

#include <omp.h>

#include <algorithm>
#include <cmath>

#include "nn/kernels/attention_internal.h"
#include "nn/kernels/attention_kernels.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/softmax.h"
#include "tensor/rng.h"
#include "tensor/threads.h"

namespace m23::nn {
namespace detail {

KeyPlan make_key_plan(const Tensor& mask, int64_t N, int64_t Lk) {
  KeyPlan plan;
  plan.count.assign(static_cast<size_t>(N), 0);
  plan.start.assign(static_cast<size_t>(N + 1), 0);
  plan.index.reserve(static_cast<size_t>(N * Lk));
  const float* m = mask.defined() ? mask.data() : nullptr;
  for (int64_t n = 0; n < N; ++n) {
    int64_t c = 0;
    for (int64_t j = 0; j < Lk; ++j) {
      if (m && m[n * Lk + j] != 0.0f) continue;
      plan.index.push_back(j);
      ++c;
    }
    plan.count[static_cast<size_t>(n)] = c;
    plan.start[static_cast<size_t>(n + 1)] = plan.start[static_cast<size_t>(n)] + c;
    plan.max_count = std::max(plan.max_count, c);
    if (c != Lk) plan.full = false;
  }
  return plan;
}

void dropout_probs(const MhaDims& d, int64_t task, const float* p, int64_t rows, int64_t c, float* pd) {
  const float scale = 1.0f / (1.0f - d.drop_p);
  const int64_t n = rows * c;
  const uint64_t base = d.drop_first + static_cast<uint64_t>(task) * d.drop_stride;
  float u[256];
  for (int64_t i0 = 0; i0 < n; i0 += 256) {
    const int64_t m = std::min<int64_t>(256, n - i0);
    fill_uniform(u, m, d.drop_seed, base + static_cast<uint64_t>(i0));
    for (int64_t i = 0; i < m; ++i) pd[i0 + i] = u[i] >= d.drop_p ? p[i0 + i] * scale : 0.0f;
  }
}

void gather_key_rows(const KeyPlan& plan, const float* src, int64_t Lk, int64_t D, float* dst) {
  const auto N = static_cast<int64_t>(plan.count.size());
#pragma omp parallel for schedule(static) if (plan.total() * D >= kParallelFloats) num_threads(num_threads())
  for (int64_t n = 0; n < N; ++n) {
    const auto i = static_cast<size_t>(n);
    for (int64_t j = plan.start[i]; j < plan.start[i + 1]; ++j)
      std::memcpy(dst + j * D, src + (n * Lk + plan.index[static_cast<size_t>(j)]) * D,
                  static_cast<size_t>(D) * sizeof(float));
  }
}

}  // namespace detail

namespace {

using detail::HeadOperands;
using detail::KeyPlan;
using detail::MhaDims;

bool same_tensor(const Tensor& a, const Tensor& b) {
  return a.storage() == b.storage() && a.offset() == b.offset() && a.shape() == b.shape() &&
         a.strides() == b.strides() && a.meta() == b.meta();
}

void check_args(const Tensor& q, const Tensor& kv, const Tensor& w_in, const Tensor& b_in,
                const Tensor& w_out, const Tensor& b_out, int64_t H, const Tensor& mask) {
  M23_CHECK(q.defined() && kv.defined(), "multihead_attention: undefined query or key/value input");
  M23_CHECK(q.ndim() == 3, "multihead_attention: query must be (N, Lq, D), got {}", q.shape());
  M23_CHECK(kv.ndim() == 3, "multihead_attention: key/value input must be (N, Lk, D), got {}", kv.shape());
  const int64_t N = q.size(0), D = q.size(2);
  M23_CHECK(kv.size(0) == N && kv.size(2) == D,
            "multihead_attention: key/value input {} does not match query {} (same N and D expected)",
            kv.shape(), q.shape());
  M23_CHECK(N > 0 && q.size(1) > 0 && kv.size(1) > 0 && D > 0,
            "multihead_attention: empty input: query {}, key/value {}", q.shape(), kv.shape());
  M23_CHECK(H >= 1 && D % H == 0, "multihead_attention: {} heads do not divide the width {}", H, D);
  M23_CHECK(w_in.defined() && w_in.shape() == Shape({3 * D, D}),
            "multihead_attention: in_proj_weight must be ({}, {}), got {}", 3 * D, D,
            w_in.defined() ? w_in.shape() : Shape{});
  M23_CHECK(!b_in.defined() || b_in.shape() == Shape({3 * D}),
            "multihead_attention: in_proj_bias must be ({}), got {}", 3 * D, b_in.shape());
  M23_CHECK(w_out.defined() && w_out.shape() == Shape({D, D}),
            "multihead_attention: out_proj weight must be ({}, {}), got {}", D, D,
            w_out.defined() ? w_out.shape() : Shape{});
  M23_CHECK(!b_out.defined() || b_out.shape() == Shape({D}),
            "multihead_attention: out_proj bias must be ({}), got {}", D, b_out.shape());
  M23_CHECK(!mask.defined() || mask.shape() == Shape({N, kv.size(1)}),
            "multihead_attention: key_padding_mask must be (N, Lk) = ({}, {}), got {}", N, kv.size(1),
            mask.defined() ? mask.shape() : Shape{});
}

// Adds one head's key and value biases (b: its key bias; its value bias is b + D) to its c key rows.
void add_kv_bias(const HeadOperands& o, int64_t c, int64_t dh, int64_t D, const float* b) {
  detail::add_bias_block(o.k, c, dh, o.ldkv, b);
  detail::add_bias_block(o.v, c, dh, o.ldkv, b + D);
}

// The per-(sequence, head) part of the forward: biases, scores, softmax, weighted values. p is the
// saved probabilities buffer, or null (no grad): then each thread uses a scratch block. With
// dropout and a saved p, the dropped probabilities go to a scratch block (p keeps the softmax).
// b_kv: the key and value biases (in_proj_bias + D) to add to k and v, or null (no bias, or a
// projected memory whose kv already holds them: then kv is only read).
void core_forward(const MhaDims& d, const KeyPlan& plan, float* qkv, float* kv, const float* b_q,
                  const float* b_kv, float* p, float* attn) {
  const int threads = num_threads();
  const int64_t dh = d.dh, D = d.D, per = d.Lq * plan.max_count + 16;
  const bool drop = d.drop_p > 0.0f;
  Tensor scratch = (!p || drop) ? Tensor::empty({threads * per}) : Tensor();
  const int64_t tasks = d.N * d.H;
  // Few (sequence, head) pairs (one long sequence, say): run them in turn, each GEMM multithreaded
  // inside. Either way every task computes the same numbers (the GEMM does not depend on threads).
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (tasks >= 2 * threads)
  for (int64_t t = 0; t < tasks; ++t) {
    const int64_t n = t / d.H, h = t % d.H, c = plan.count[static_cast<size_t>(n)];
    const HeadOperands o = detail::head_operands(d, plan, qkv, kv, n, h);
    // This head's biases, on the rows it reads.
    if (b_q) detail::add_bias_block(o.q, d.Lq, dh, o.ldq, b_q + h * dh);
    if (b_kv) add_kv_bias(o, c, dh, D, b_kv + h * dh);
    float* a = attn + n * d.Lq * D + h * dh;
    if (c == 0) {  // every key masked: the head attends to nothing
      detail::zero_block(a, d.Lq, dh, D);
      continue;
    }
    const int64_t off = detail::p_offset(d, plan, n, h);
    float* tmp = scratch.defined() ? scratch.data() + omp_get_thread_num() * per : nullptr;
    float* s = p ? p + off : tmp;
    kernels::gemm(false, true, d.Lq, c, dh, d.scale, o.q, o.ldq, o.k, o.ldkv, 0.0f, s, c);  // (Lq, c)
    kernels::softmax_rows(s, s, d.Lq, c);
    const float* w = s;  // what weights the values
    if (drop) {
      detail::dropout_probs(d, t, s, d.Lq, c, tmp);
      w = tmp;
    }
    kernels::gemm(false, false, d.Lq, dh, c, 1.0f, w, c, o.v, o.ldkv, 0.0f, a, D);  // (Lq, dh)
  }
}

}  // namespace

Tensor multihead_attention(const Tensor& query_in, const Tensor& kv_in, const Tensor& in_proj_weight,
                           const Tensor& in_proj_bias, const Tensor& out_proj_weight,
                           const Tensor& out_proj_bias, int64_t heads, const Tensor& key_padding_mask,
                           const AttentionDropout& dropout) {
  check_args(query_in, kv_in, in_proj_weight, in_proj_bias, out_proj_weight, out_proj_bias, heads,
             key_padding_mask);
  M23_CHECK(dropout.p >= 0.0f && dropout.p < 1.0f, "multihead_attention: dropout {} not in [0, 1)",
            dropout.p);
  M23_CHECK(dropout.p == 0.0f || dropout.gen, "multihead_attention: dropout {} needs a Generator", dropout.p);
  MhaDims d;
  d.self = same_tensor(query_in, kv_in);
  d.N = query_in.size(0);
  d.Lq = query_in.size(1);
  d.Lk = kv_in.size(1);
  d.D = query_in.size(2);
  d.H = heads;
  d.dh = d.D / heads;
  d.scale = 1.0f / std::sqrt(static_cast<float>(d.dh));
  const int64_t N = d.N, D = d.D, Rq = N * d.Lq;

  std::shared_ptr<detail::MhaNode> node =
      d.self ? make_node<detail::MhaNode>(
                   {&query_in, &in_proj_weight, &in_proj_bias, &out_proj_weight, &out_proj_bias})
             : make_node<detail::MhaNode>(
                   {&query_in, &kv_in, &in_proj_weight, &in_proj_bias, &out_proj_weight, &out_proj_bias});

  const Tensor x = query_in.detach().contiguous();
  const Tensor w_in = in_proj_weight.detach().contiguous(), w_out = out_proj_weight.detach().contiguous();
  const Tensor b_in = in_proj_bias.defined() ? in_proj_bias.detach().contiguous() : Tensor();
  const Tensor b_out = out_proj_bias.defined() ? out_proj_bias.detach().contiguous() : Tensor();
  const Tensor mask = key_padding_mask.defined() ? key_padding_mask.detach().contiguous() : Tensor();
  KeyPlan plan = detail::make_key_plan(mask, N, d.Lk);
  const int64_t Kc = plan.total();
  if (dropout.p > 0.0f) {
    d.drop_p = dropout.p;
    d.drop_seed = dropout.gen->seed();
    d.drop_stride = static_cast<uint64_t>((d.Lq * plan.max_count + 3) / 4 * 4);
    d.drop_first = dropout.gen->reserve(static_cast<uint64_t>(N * d.H) * d.drop_stride);
  }

  // 1. Projections.
  d.packed = d.self && plan.full;
  Tensor qkv, kv, mem;
  if (d.packed) {
    qkv = Tensor::empty({Rq, 3 * D});
    kernels::gemm(false, true, Rq, 3 * D, D, 1.0f, x.data(), D, w_in.data(), D, 0.0f, qkv.data(), 3 * D);
  } else {
    qkv = Tensor::empty({Rq, D});
    kernels::gemm(false, true, Rq, D, D, 1.0f, x.data(), D, w_in.data(), D, 0.0f, qkv.data(), D);
    const Tensor m_all = d.self ? x : kv_in.detach().contiguous();
    if (plan.full) {
      mem = m_all;
    } else {  // only the unmasked key rows are projected
      mem = Tensor::empty({std::max<int64_t>(Kc, 1), D});
      detail::gather_key_rows(plan, m_all.data(), d.Lk, D, mem.data());
    }
    kv = Tensor::empty({std::max<int64_t>(Kc, 1), 2 * D});
    kernels::gemm(false, true, Kc, 2 * D, D, 1.0f, mem.data(), D, w_in.data() + D * D, D, 0.0f, kv.data(),
                  2 * D);
  }

  // 2. Per (sequence, head): scores, softmax, weighted values.
  Tensor p = node ? Tensor::empty({std::max<int64_t>(d.H * d.Lq * Kc, 1)}) : Tensor();
  Tensor attn = Tensor::empty({Rq, D});
  const float* bias = b_in.defined() ? b_in.data() : nullptr;
  core_forward(d, plan, qkv.data(), kv.defined() ? kv.data() : nullptr, bias, bias ? bias + D : nullptr,
               p.defined() ? p.data() : nullptr, attn.data());

  // 3. Output projection, starting from the bias rows.
  Tensor out = Tensor::empty({N, d.Lq, D});
  detail::fill_rows(out.data(), Rq, D, D, b_out.defined() ? b_out.data() : nullptr);
  kernels::gemm(false, true, Rq, D, D, 1.0f, attn.data(), D, w_out.data(), D, 1.0f, out.data(), D);

  if (node) {
    // Only what backward will read: the inputs of the projections for their weights' gradients
    // (none when the weights are frozen), the heads' outputs for dW_out; self-attention's key rows
    // are re-gathered from xq in backward rather than kept twice.
    const size_t o = d.self ? 0 : 1;
    const bool need_win = node->needs_grad(1 + o), need_wout = node->needs_grad(3 + o);
    node->d = d;
    node->plan = std::move(plan);
    if (need_win) {
      node->xq = x;
      if (!d.packed && !d.self) node->xkv = mem;
    }
    node->w_in = w_in;
    node->w_out = w_out;
    node->qkv = std::move(qkv);
    node->kv = std::move(kv);
    node->p = std::move(p);
    if (need_wout) node->attn = std::move(attn);
    attach(out, node);
  }
  return out;
}

}  // namespace m23::nn

// ---- A projected memory (sampling: the text memory is the same at every step) ----

namespace m23::nn {

struct AttentionMemory::Impl {
  detail::KeyPlan plan;
  int64_t N = 0, Lk = 0, D = 0, H = 0;
  Tensor kv;                    // (max(Kc, 1), 2D): [k | v] of the unmasked rows, biases added
  const float* w_in = nullptr;  // the in-projection it was made with (checked at use)
};

AttentionMemory::AttentionMemory(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

int64_t AttentionMemory::sequences() const { return impl_ ? impl_->N : 0; }
int64_t AttentionMemory::keys() const { return impl_ ? impl_->Lk : 0; }

AttentionMemory project_memory(const Tensor& kv_in, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                               int64_t heads, const Tensor& key_padding_mask) {
  M23_CHECK(kv_in.defined() && kv_in.ndim() == 3, "project_memory: memory must be (N, Lk, D), got {}",
            kv_in.defined() ? kv_in.shape() : Shape{});
  const int64_t N = kv_in.size(0), Lk = kv_in.size(1), D = kv_in.size(2);
  // The same checks as multihead_attention (a query of one token stands in for the real one).
  check_args(Tensor::empty({N, 1, D}), kv_in, in_proj_weight, in_proj_bias, Tensor::empty({D, D}), Tensor(),
             heads, key_padding_mask);
  NoGradGuard ng;
  auto impl = std::make_shared<AttentionMemory::Impl>();
  impl->N = N;
  impl->Lk = Lk;
  impl->D = D;
  impl->H = heads;
  impl->w_in = in_proj_weight.data();
  const Tensor mask = key_padding_mask.defined() ? key_padding_mask.contiguous() : Tensor();
  impl->plan = detail::make_key_plan(mask, N, Lk);
  const int64_t Kc = impl->plan.total();
  const Tensor m_all = kv_in.contiguous(), w_in = in_proj_weight.contiguous();
  Tensor mem = m_all;
  if (!impl->plan.full) {
    mem = Tensor::empty({std::max<int64_t>(Kc, 1), D});
    detail::gather_key_rows(impl->plan, m_all.data(), Lk, D, mem.data());
  }
  impl->kv = Tensor::empty({std::max<int64_t>(Kc, 1), 2 * D});
  kernels::gemm(false, true, Kc, 2 * D, D, 1.0f, mem.data(), D, w_in.data() + D * D, D, 0.0f, impl->kv.data(),
                2 * D);
  if (in_proj_bias.defined()) {  // as core_forward adds them: per (sequence, head) block
    const Tensor b = in_proj_bias.contiguous();
    MhaDims d;
    d.N = N;
    d.Lk = Lk;
    d.D = D;
    d.H = heads;
    d.dh = D / heads;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t h = 0; h < heads; ++h) {
        const HeadOperands o = detail::head_operands(d, impl->plan, nullptr, impl->kv.data(), n, h);
        add_kv_bias(o, impl->plan.count[static_cast<size_t>(n)], d.dh, D, b.data() + D + h * d.dh);
      }
  }
  return AttentionMemory(std::move(impl));
}

Tensor multihead_attention(const Tensor& query_in, const AttentionMemory& memory,
                           const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                           const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads) {
  M23_CHECK(memory.impl_, "multihead_attention: an empty AttentionMemory (make it with project_memory)");
  const AttentionMemory::Impl& m = *memory.impl_;
  M23_CHECK(!GradMode::enabled(), "multihead_attention: a projected memory is for inference (no grad)");
  check_args(query_in, Tensor::empty({m.N, m.Lk, m.D}), in_proj_weight, in_proj_bias, out_proj_weight,
             out_proj_bias, heads, Tensor());
  M23_CHECK(heads == m.H && in_proj_weight.data() == m.w_in,
            "multihead_attention: the memory was projected with other weights or heads ({} heads)", m.H);
  MhaDims d;
  d.N = m.N;
  d.Lq = query_in.size(1);
  d.Lk = m.Lk;
  d.D = m.D;
  d.H = heads;
  d.dh = d.D / heads;
  d.scale = 1.0f / std::sqrt(static_cast<float>(d.dh));
  const int64_t D = d.D, Rq = d.N * d.Lq;
  const Tensor x = query_in.contiguous(), w_in = in_proj_weight.contiguous(),
               w_out = out_proj_weight.contiguous();
  const Tensor b_in = in_proj_bias.defined() ? in_proj_bias.contiguous() : Tensor();
  const Tensor b_out = out_proj_bias.defined() ? out_proj_bias.contiguous() : Tensor();
  Tensor q = Tensor::empty({Rq, D});
  kernels::gemm(false, true, Rq, D, D, 1.0f, x.data(), D, w_in.data(), D, 0.0f, q.data(), D);
  Tensor attn = Tensor::empty({Rq, D});
  // kv is only read: its biases are in (b_kv null).
  core_forward(d, m.plan, q.data(), const_cast<float*>(m.kv.data()), b_in.defined() ? b_in.data() : nullptr,
               nullptr, nullptr, attn.data());
  Tensor out = Tensor::empty({d.N, d.Lq, D});
  detail::fill_rows(out.data(), Rq, D, D, b_out.defined() ? b_out.data() : nullptr);
  kernels::gemm(false, true, Rq, D, D, 1.0f, attn.data(), D, w_out.data(), D, 1.0f, out.data(), D);
  return out;
}

}  // namespace m23::nn
