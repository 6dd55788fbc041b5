// Fused multi-head attention: forward, shape checks and the key plan. The backward is in
// nn/attention_backward.cpp; layouts in nn/attention_internal.h.
//
// Work per call (self-attention, N*L token rows):
//   1. qkv (N*L, 3D) = x @ w_in^T: one GEMM over all rows (multithreaded inside the GEMM).
//   2. per (sequence, head), in an OpenMP loop (the GEMMs inside run on the calling thread):
//      add the biases to its q/k/v block, s = scale * q k^T over the unmasked keys only,
//      softmax, a = p v into its (L, dh) block of attn.
//   3. out (N*L, D) = attn @ w_out^T + b_out: one GEMM.
// Cross-attention projects q from x and [k | v] from the unmasked memory rows only (gathered).
//
// Probabilities are saved for backward, not recomputed flash-attention style. Measured here
// (N=32, L=197, D=512, H=4, random key lengths 120..197, 2 threads): the score GEMMs plus softmax
// that a recomputation would repeat in backward take ~4.5 ms, while writing the probabilities
// (H*L*sum(count) floats, ~16 MB) in forward and reading them back in backward costs ~1 ms of
// extra memory traffic; every (L, count) block of scores (<= 155 KB) fits in L2 either way, so
// tiling over keys would save no cache misses. Without grad the probabilities go to a per-thread
// scratch block instead.
#include "nn/attention.h"

#include <omp.h>

#include <cmath>

#include "nn/attention_internal.h"
#include "nn/attention_kernels.h"
#include "tensor/autograd.h"
#include "tensor/kernels/gemm.h"
#include "tensor/threads.h"

namespace m23::nn {
namespace detail {

KeyPlan make_key_plan(const Tensor& mask, int64_t N, int64_t Lk) {
  KeyPlan plan;
  plan.count.assign(static_cast<size_t>(N), 0);
  plan.start.assign(static_cast<size_t>(N + 1), 0);
  plan.prefix.assign(static_cast<size_t>(N), 1);
  plan.index.reserve(static_cast<size_t>(N * Lk));
  const float* m = mask.defined() ? mask.data() : nullptr;
  for (int64_t n = 0; n < N; ++n) {
    int64_t c = 0;
    for (int64_t j = 0; j < Lk; ++j) {
      if (m && m[n * Lk + j] != 0.0f) continue;
      if (j != c) plan.prefix[static_cast<size_t>(n)] = 0;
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

void gather_rows(const float* src, int64_t ld, const int64_t* index, int64_t c, int64_t dh, float* dst) {
  for (int64_t j = 0; j < c; ++j)
    std::memcpy(dst + j * dh, src + index[j] * ld, static_cast<size_t>(dh) * sizeof(float));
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

// Scratch for one thread of the per-(sequence, head) loop: scores (Lq, c) and, for a gathered
// (non-prefix) mask, the gathered k and v (c, dh).
struct Scratch {
  Tensor buf;
  int64_t per_thread = 0, s_floats = 0, kv_floats = 0;
  Scratch(int threads, int64_t s_floats_, int64_t kv_floats_)
      : per_thread(s_floats_ + 2 * kv_floats_ + 16), s_floats(s_floats_), kv_floats(kv_floats_) {
    buf = Tensor::empty({threads * per_thread});
  }
  float* s(int t) { return buf.data() + t * per_thread; }
  float* k(int t) { return s(t) + s_floats; }
  float* v(int t) { return k(t) + kv_floats; }
};

// The per-(sequence, head) part of the forward: biases, scores, softmax, weighted values.
void core_forward(const MhaDims& d, const KeyPlan& plan, float* qkv, float* kv, const float* b_in, float* p,
                  float* attn) {
  const int threads = num_threads();
  const int64_t mc = plan.max_count, dh = d.dh, D = d.D;
  const bool any_gather = d.self && [&] {
    for (uint8_t f : plan.prefix)
      if (!f) return true;
    return false;
  }();
  Scratch scratch(threads, p ? 0 : d.Lq * mc, any_gather ? mc * dh : 0);
  const int64_t tasks = d.N * d.H;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int64_t t = 0; t < tasks; ++t) {
    const int tid = omp_get_thread_num();
    const int64_t n = t / d.H, h = t % d.H, c = plan.count[static_cast<size_t>(n)];
    HeadOperands o = detail::head_operands(d, plan, qkv, kv, n, h);
    // Biases of this head: q on its Lq rows, k and v on the rows this sequence's keys use.
    if (b_in) {
      detail::add_bias_block(o.q, d.Lq, dh, o.ldq, b_in + h * dh);
      const int64_t rows = d.self ? d.Lk : c;
      detail::add_bias_block(o.k, rows, dh, o.ldkv, b_in + D + h * dh);
      detail::add_bias_block(o.v, rows, dh, o.ldkv, b_in + 2 * D + h * dh);
    }
    float* a = attn + n * d.Lq * D + h * dh;
    if (c == 0) {  // every key masked: the head attends to nothing
      detail::zero_block(a, d.Lq, dh, D);
      continue;
    }
    const float *k = o.k, *v = o.v;
    int64_t ldkv = o.ldkv;
    if (o.gather) {
      const int64_t* idx = plan.index.data() + plan.start[static_cast<size_t>(n)];
      detail::gather_rows(o.k, o.ldkv, idx, c, dh, scratch.k(tid));
      detail::gather_rows(o.v, o.ldkv, idx, c, dh, scratch.v(tid));
      k = scratch.k(tid);
      v = scratch.v(tid);
      ldkv = dh;
    }
    float* s = p ? p + detail::p_offset(d, plan, n, h) : scratch.s(tid);
    kernels::gemm(false, true, d.Lq, c, dh, d.scale, o.q, o.ldq, k, ldkv, 0.0f, s, c);  // (Lq, c)
    detail::softmax_rows(s, d.Lq, c);
    kernels::gemm(false, false, d.Lq, dh, c, 1.0f, s, c, v, ldkv, 0.0f, a, D);  // (Lq, dh)
  }
}

}  // namespace

Tensor multihead_attention(const Tensor& query_in, const Tensor& kv_in, const Tensor& in_proj_weight,
                           const Tensor& in_proj_bias, const Tensor& out_proj_weight,
                           const Tensor& out_proj_bias, int64_t heads, const Tensor& key_padding_mask) {
  check_args(query_in, kv_in, in_proj_weight, in_proj_bias, out_proj_weight, out_proj_bias, heads,
             key_padding_mask);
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

  // 1. Projections.
  Tensor qkv, kv, mem;
  if (d.self) {
    qkv = Tensor::empty({Rq, 3 * D});
    kernels::gemm(false, true, Rq, 3 * D, D, 1.0f, x.data(), D, w_in.data(), D, 0.0f, qkv.data(), 3 * D);
  } else {
    qkv = Tensor::empty({Rq, D});
    kernels::gemm(false, true, Rq, D, D, 1.0f, x.data(), D, w_in.data(), D, 0.0f, qkv.data(), D);
    const Tensor m_all = kv_in.detach().contiguous();
    if (plan.full) {
      mem = m_all;
    } else {  // only the unmasked memory rows are projected
      mem = Tensor::empty({Kc, D});
      const float* src = m_all.data();
      float* dst = mem.data();
      for (int64_t n = 0; n < N; ++n) {
        const auto i = static_cast<size_t>(n);
        detail::gather_rows(src + n * d.Lk * D, D, plan.index.data() + plan.start[i], plan.count[i], D,
                            dst + plan.start[i] * D);
      }
    }
    kv = Tensor::empty({std::max<int64_t>(Kc, 1), 2 * D});
    kernels::gemm(false, true, Kc, 2 * D, D, 1.0f, mem.data(), D, w_in.data() + D * D, D, 0.0f, kv.data(),
                  2 * D);
  }

  // 2. Per (sequence, head): scores, softmax, weighted values.
  Tensor p = node ? Tensor::empty({std::max<int64_t>(d.H * d.Lq * Kc, 1)}) : Tensor();
  Tensor attn = Tensor::empty({Rq, D});
  core_forward(d, plan, qkv.data(), kv.defined() ? kv.data() : nullptr,
               b_in.defined() ? b_in.data() : nullptr, p.defined() ? p.data() : nullptr, attn.data());

  // 3. Output projection, starting from the bias rows.
  Tensor out = Tensor::empty({N, d.Lq, D});
  detail::fill_rows(out.data(), Rq, D, D, b_out.defined() ? b_out.data() : nullptr);
  kernels::gemm(false, true, Rq, D, D, 1.0f, attn.data(), D, w_out.data(), D, 1.0f, out.data(), D);

  if (node) {
    node->d = d;
    node->plan = std::move(plan);
    node->xq = x;
    if (!d.self) node->xkv = mem;
    node->w_in = w_in;
    node->w_out = w_out;
    node->qkv = std::move(qkv);
    node->kv = std::move(kv);
    node->p = std::move(p);
    node->attn = std::move(attn);
    attach(out, node);
  }
  return out;
}

}  // namespace m23::nn
