// Backward of the fused multi-head attention (forward and layouts: nn/kernels/attention.cpp,
// nn/kernels/attention_internal.h). g = dL/d(out) (N, Lq, D).
//
//   db_out = colsum(g)                  dW_out (D, D) = g^T attn         dattn (N*Lq, D) = g w_out
//   per (sequence, head), unmasked keys only, in an OpenMP loop:
//     dv = p^T da      dp = da v^T      ds = p * (dp - rowsum(p * dp))
//     dq = scale ds k  dk = scale ds^T q
//     plus this block's column sums (the bias gradient), kept per sequence and added in order.
//   packed layout: dW_in (3D, D) = dqkv^T x, dx = dqkv w_in
//   split layout:  dW_in[0:D] = dq^T x, dW_in[D:3D] = dkv^T kv_rows; dx = dq w_q;
//                  d(kv input) = dkv w_kv on the unmasked rows, 0 on the masked ones (added to dx
//                  for self-attention).
#include <omp.h>

#include "nn/kernels/attention_internal.h"
#include "nn/kernels/attention_kernels.h"
#include "tensor/kernels/gemm.h"
#include "tensor/threads.h"

namespace m23::nn::detail {
namespace {

// dst (N*Lk, D): rows of the unmasked keys := (or +=, if add) the rows of src (Kc, D).
void scatter_key_rows(const KeyPlan& plan, const float* src, int64_t Lk, int64_t D, float* dst, bool add) {
  const auto N = static_cast<int64_t>(plan.count.size());
#pragma omp parallel for schedule(static) if (plan.total() * D >= kParallelFloats) num_threads(num_threads())
  for (int64_t n = 0; n < N; ++n) {
    const auto i = static_cast<size_t>(n);
    for (int64_t j = plan.start[i]; j < plan.start[i + 1]; ++j) {
      float* o = dst + (n * Lk + plan.index[static_cast<size_t>(j)]) * D;
      const float* r = src + j * D;
      if (add) {
#pragma omp simd
        for (int64_t e = 0; e < D; ++e) o[e] += r[e];
      } else {
        std::memcpy(o, r, static_cast<size_t>(D) * sizeof(float));
      }
    }
  }
}

// Per (sequence, head): writes dq into dqkv's q columns and dk/dv into dqkv's k/v columns (packed)
// or into dkv (Kc, 2D) (split), and adds the block's column sums to partial (N, 3D).
void core_backward(const MhaDims& d, const KeyPlan& plan, float* qkv, float* kv, const float* p,
                   const float* dattn, float* dqkv, float* dkv, float* partial) {
  const int threads = num_threads();
  const int64_t dh = d.dh, D = d.D, per = d.Lq * std::max<int64_t>(plan.max_count, 1) + 16;
  const bool drop = d.drop_p > 0.0f;
  // dp (Lq, c) per thread; with dropout also the dropped probabilities pd (Lq, c).
  Tensor scratch = Tensor::empty({threads * per * (drop ? 2 : 1)});
  const int64_t tasks = d.N * d.H;
  // Few (sequence, head) pairs (one long sequence, say): run them in turn, each GEMM multithreaded
  // inside. Either way every task computes the same numbers (the GEMM does not depend on threads).
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (tasks >= 2 * threads)
  for (int64_t t = 0; t < tasks; ++t) {
    const int64_t n = t / d.H, h = t % d.H, c = plan.count[static_cast<size_t>(n)];
    float* dp = scratch.data() + omp_get_thread_num() * per * (drop ? 2 : 1);
    const HeadOperands o = head_operands(d, plan, qkv, kv, n, h);
    const HeadOperands go = head_operands(d, plan, dqkv, dkv, n, h);  // where the gradients go
    float* pq = partial + n * 3 * D + h * dh;
    if (c == 0) {  // nothing attended: zero gradient for q (and there are no k/v rows)
      zero_block(go.q, d.Lq, dh, go.ldq);
      continue;
    }
    const float* da = dattn + n * d.Lq * D + h * dh;  // (Lq, dh), row stride D
    const int64_t off = p_offset(d, plan, n, h);
    const float* pb = p + off;  // (Lq, c)
    const float* w = pb;        // the probabilities that weighted the values
    if (drop) {
      float* pd = dp + per;
      dropout_probs(d, t, pb, d.Lq, c, pd);
      w = pd;
    }
    kernels::gemm(true, false, c, dh, d.Lq, 1.0f, w, c, da, D, 0.0f, go.v, go.ldkv);  // dv = pd^T da
    kernels::gemm(false, true, d.Lq, c, dh, 1.0f, da, D, o.v, o.ldkv, 0.0f, dp, c);   // d(pd) = da v^T
    if (drop) {  // d(p) = d(pd) * keep / (1 - drop_p); a dropped entry has pd == 0 (and p > 0, or
                 // p == 0, where softmax_backward multiplies by p = 0 anyway)
      const float scale = 1.0f / (1.0f - d.drop_p);
      for (int64_t i = 0; i < d.Lq * c; ++i) dp[i] = w[i] != 0.0f ? dp[i] * scale : 0.0f;
    }
    softmax_backward_rows(pb, dp, d.Lq, c);                                                     // ds, in dp
    kernels::gemm(false, false, d.Lq, dh, c, d.scale, dp, c, o.k, o.ldkv, 0.0f, go.q, go.ldq);  // dq
    kernels::gemm(true, false, c, dh, d.Lq, d.scale, dp, c, o.q, o.ldq, 0.0f, go.k, go.ldkv);   // dk
    colsum_acc(go.q, d.Lq, dh, go.ldq, pq);
    colsum_acc(go.k, c, dh, go.ldkv, pq + D);
    colsum_acc(go.v, c, dh, go.ldkv, pq + 2 * D);
  }
}

}  // namespace

void MhaNode::backward(const Tensor& g_in) {
  const Tensor g = g_in.contiguous();  // (N*Lq, D)
  const int64_t N = d.N, D = d.D, Rq = N * d.Lq, Kc = plan.total();
  const size_t o = d.self ? 0 : 1;  // parameter input indices are shifted by the memory input
  const bool need_x = needs_grad(0), need_mem = !d.self && needs_grad(1);
  const bool need_win = needs_grad(1 + o), need_bin = needs_grad(2 + o), need_wout = needs_grad(3 + o),
             need_bout = needs_grad(4 + o);
  const char* nm = name();
  M23_CHECK(!released && p.defined(),
            "{} backward: the saved state was already freed (second backward without retain_graph?)", nm);

  if (need_bout) {
    Tensor db = Tensor::empty({D});
    colsum(g.data(), Rq, D, D, db.data());
    accumulate(4 + o, std::move(db));
  }
  if (need_wout) {
    M23_CHECK(attn.defined(), "{} backward: the saved heads' outputs were already freed", nm);
    Tensor dw = Tensor::empty({D, D});
    kernels::gemm(true, false, D, D, Rq, 1.0f, g.data(), D, attn.data(), D, 0.0f, dw.data(), D);
    accumulate(3 + o, std::move(dw));
  }
  if (!(need_x || need_mem || need_win || need_bin)) return;

  const Tensor& wo = w_out.get(nm);
  const Tensor& wi = w_in.get(nm);
  Tensor dattn = Tensor::empty({Rq, D});
  kernels::gemm(false, false, Rq, D, D, 1.0f, g.data(), D, wo.data(), D, 0.0f, dattn.data(), D);

  Tensor dqkv = Tensor::empty({Rq, d.packed ? 3 * D : D});
  Tensor dkv = d.packed ? Tensor() : Tensor::empty({std::max<int64_t>(Kc, 1), 2 * D});
  Tensor partial = Tensor::zeros({N, 3 * D});
  core_backward(d, plan, qkv.data(), kv.defined() ? kv.data() : nullptr, p.data(), dattn.data(), dqkv.data(),
                dkv.defined() ? dkv.data() : nullptr, partial.data());
  dattn = Tensor();

  if (need_bin) {  // sum the per-sequence column sums in sequence order
    Tensor db = Tensor::zeros({3 * D});
    colsum_acc(partial.data(), N, 3 * D, 3 * D, db.data());
    accumulate(2 + o, std::move(db));
  }
  if (need_win) {
    const Tensor& x = xq.get(nm);
    Tensor dw = Tensor::empty({3 * D, D});
    if (d.packed) {
      kernels::gemm(true, false, 3 * D, D, Rq, 1.0f, dqkv.data(), 3 * D, x.data(), D, 0.0f, dw.data(), D);
    } else {
      kernels::gemm(true, false, D, D, Rq, 1.0f, dqkv.data(), D, x.data(), D, 0.0f, dw.data(), D);
      Tensor rows;
      if (!d.self) {
        rows = xkv.get(nm);
      } else if (plan.full) {
        rows = x;
      } else {  // self-attention's unmasked key rows, gathered from the query input again
        rows = Tensor::empty({std::max<int64_t>(Kc, 1), D});
        gather_key_rows(plan, x.data(), d.Lk, D, rows.data());
      }
      kernels::gemm(true, false, 2 * D, D, Kc, 1.0f, dkv.data(), 2 * D, rows.data(), D, 0.0f,
                    dw.data() + D * D, D);
    }
    accumulate(1 + o, std::move(dw));
  }
  if (d.packed) {
    if (need_x) {
      Tensor dx = Tensor::empty({N, d.Lq, D});
      kernels::gemm(false, false, Rq, D, 3 * D, 1.0f, dqkv.data(), 3 * D, wi.data(), D, 0.0f, dx.data(), D);
      accumulate(0, std::move(dx));
    }
    return;
  }
  // Split layout. The gradient of the key/value input, on its unmasked rows.
  const bool need_kv_rows = d.self ? need_x : need_mem;
  Tensor dkv_in;
  if (need_kv_rows) {
    const int64_t Rk = N * d.Lk;
    if (plan.full) {
      dkv_in = Tensor::empty({N, d.Lk, D});
      kernels::gemm(false, false, Rk, D, 2 * D, 1.0f, dkv.data(), 2 * D, wi.data() + D * D, D, 0.0f,
                    dkv_in.data(), D);
    } else {
      Tensor dc = Tensor::empty({std::max<int64_t>(Kc, 1), D});
      kernels::gemm(false, false, Kc, D, 2 * D, 1.0f, dkv.data(), 2 * D, wi.data() + D * D, D, 0.0f,
                    dc.data(), D);
      dkv_in = d.self ? dc : Tensor::zeros({N, d.Lk, D});
      if (!d.self) scatter_key_rows(plan, dc.data(), d.Lk, D, dkv_in.data(), false);
    }
  }
  if (need_x) {
    Tensor dx = Tensor::empty({N, d.Lq, D});
    kernels::gemm(false, false, Rq, D, D, 1.0f, dqkv.data(), D, wi.data(), D, 0.0f, dx.data(), D);
    if (d.self) scatter_key_rows(plan, dkv_in.data(), d.Lk, D, dx.data(), true);  // dx += k/v part
    accumulate(0, std::move(dx));
  }
  if (need_mem) accumulate(1, std::move(dkv_in));
}

}  // namespace m23::nn::detail
