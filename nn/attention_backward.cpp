// Backward of the fused multi-head attention (forward and layouts: nn/attention.cpp,
// nn/attention_internal.h). g = dL/d(out) (N, Lq, D).
//
//   db_out = colsum(g)                  dW_out (D, D) = g^T attn         dattn (N*Lq, D) = g w_out
//   per (sequence, head), unmasked keys only, in an OpenMP loop:
//     dv = p^T da      dp = da v^T      ds = p * (dp - rowsum(p * dp))
//     dq = scale ds k  dk = scale ds^T q
//     plus this block's column sums (the bias gradient), kept per sequence and added in order.
//   self:  dW_in (3D, D) = dqkv^T x     dx = dqkv w_in
//   cross: dW_in[0:D] = dq^T x, dW_in[D:3D] = dkv^T mem_c; dx = dq w_q, dmem = dkv w_kv scattered to
//          the unmasked rows (masked memory rows get zero).
#include <omp.h>

#include "nn/attention_internal.h"
#include "nn/attention_kernels.h"
#include "tensor/kernels/gemm.h"
#include "tensor/threads.h"

namespace m23::nn::detail {
namespace {

// Per (sequence, head): writes dq into dqkv (self: (N*Lq, 3D) columns of q; cross: (N*Lq, D)) and
// dk/dv into dqkv's k/v columns (self) or dkv (Kc, 2D) (cross), and adds the block's column sums to
// partial (N, 3D).
void core_backward(const MhaDims& d, const KeyPlan& plan, float* qkv, float* kv, const float* p,
                   const float* dattn, float* dqkv, float* dkv, float* partial) {
  const int threads = num_threads();
  const int64_t mc = std::max<int64_t>(plan.max_count, 1), dh = d.dh, D = d.D;
  // Per thread: dp (Lq, c); gathered k, v, dk, dv (c, dh) for non-prefix masks.
  const int64_t per = d.Lq * mc + 4 * mc * dh + 16;
  Tensor scratch = Tensor::empty({threads * per});
  const int64_t tasks = d.N * d.H;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int64_t t = 0; t < tasks; ++t) {
    const int tid = omp_get_thread_num();
    const int64_t n = t / d.H, h = t % d.H, c = plan.count[static_cast<size_t>(n)];
    float* dp = scratch.data() + tid * per;
    float *gk = dp + d.Lq * mc, *gv = gk + mc * dh, *gdk = gv + mc * dh, *gdv = gdk + mc * dh;
    const HeadOperands o = head_operands(d, plan, qkv, kv, n, h);
    // Gradient destinations of this head.
    const HeadOperands go = head_operands(d, plan, dqkv, dkv, n, h);
    float* pq = partial + n * 3 * D + h * dh;
    float *pk = pq + D, *pv = pq + 2 * D;
    if (c == 0) {  // nothing attended: zero gradients for q and (self) the k/v rows
      zero_block(go.q, d.Lq, dh, go.ldq);
      if (d.self) {
        zero_block(go.k, d.Lk, dh, go.ldkv);
        zero_block(go.v, d.Lk, dh, go.ldkv);
      }
      continue;
    }
    const float* da = dattn + n * d.Lq * D + h * dh;  // (Lq, dh), row stride D
    const float *k = o.k, *v = o.v;
    float *dk = go.k, *dv = go.v;
    int64_t ldkv = o.ldkv, lddkv = go.ldkv;
    const int64_t* idx = plan.index.data() + plan.start[static_cast<size_t>(n)];
    if (o.gather) {
      gather_rows(o.k, o.ldkv, idx, c, dh, gk);
      gather_rows(o.v, o.ldkv, idx, c, dh, gv);
      k = gk;
      v = gv;
      dk = gdk;
      dv = gdv;
      ldkv = lddkv = dh;
    }
    const float* pb = p + p_offset(d, plan, n, h);                                          // (Lq, c)
    kernels::gemm(true, false, c, dh, d.Lq, 1.0f, pb, c, da, D, 0.0f, dv, lddkv);           // dv = p^T da
    kernels::gemm(false, true, d.Lq, c, dh, 1.0f, da, D, v, ldkv, 0.0f, dp, c);             // dp = da v^T
    softmax_backward_rows(pb, dp, d.Lq, c);                                                 // ds, in dp
    kernels::gemm(false, false, d.Lq, dh, c, d.scale, dp, c, k, ldkv, 0.0f, go.q, go.ldq);  // dq
    kernels::gemm(true, false, c, dh, d.Lq, d.scale, dp, c, o.q, o.ldq, 0.0f, dk, lddkv);   // dk
    colsum_acc(go.q, d.Lq, dh, go.ldq, pq);
    colsum_acc(dk, c, dh, lddkv, pk);
    colsum_acc(dv, c, dh, lddkv, pv);
    if (d.self) {
      if (o.gather) {  // scatter to the unmasked positions, zero elsewhere
        zero_block(go.k, d.Lk, dh, go.ldkv);
        zero_block(go.v, d.Lk, dh, go.ldkv);
        for (int64_t j = 0; j < c; ++j) {
          std::memcpy(go.k + idx[j] * go.ldkv, gdk + j * dh, static_cast<size_t>(dh) * sizeof(float));
          std::memcpy(go.v + idx[j] * go.ldkv, gdv + j * dh, static_cast<size_t>(dh) * sizeof(float));
        }
      } else if (c < d.Lk) {  // a prefix: the masked positions after it get zero
        zero_block(go.k + c * go.ldkv, d.Lk - c, dh, go.ldkv);
        zero_block(go.v + c * go.ldkv, d.Lk - c, dh, go.ldkv);
      }
    }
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

  if (need_bout) {
    Tensor db = Tensor::empty({D});
    colsum(g.data(), Rq, D, D, db.data());
    accumulate(4 + o, std::move(db));
  }
  if (need_wout) {
    Tensor dw = Tensor::empty({D, D});
    kernels::gemm(true, false, D, D, Rq, 1.0f, g.data(), D, attn.data(), D, 0.0f, dw.data(), D);
    accumulate(3 + o, std::move(dw));
  }
  if (!(need_x || need_mem || need_win || need_bin)) return;

  const Tensor& wo = w_out.get(nm);
  const Tensor& wi = w_in.get(nm);
  Tensor dattn = Tensor::empty({Rq, D});
  kernels::gemm(false, false, Rq, D, D, 1.0f, g.data(), D, wo.data(), D, 0.0f, dattn.data(), D);

  Tensor dqkv = Tensor::empty({Rq, d.self ? 3 * D : D});
  Tensor dkv = d.self ? Tensor() : Tensor::empty({std::max<int64_t>(Kc, 1), 2 * D});
  Tensor partial = Tensor::zeros({N, 3 * D});
  core_backward(d, plan, qkv.data(), kv.defined() ? kv.data() : nullptr, p.data(), dattn.data(), dqkv.data(),
                dkv.defined() ? dkv.data() : nullptr, partial.data());
  dattn = Tensor();

  if (need_bin) {  // sum the per-sequence column sums in sequence order
    Tensor db = Tensor::zeros({3 * D});
    colsum_acc(partial.data(), N, 3 * D, 3 * D, db.data());
    accumulate(2 + o, std::move(db));
  }
  const Tensor& x = xq.get(nm);
  if (need_win) {
    Tensor dw = Tensor::empty({3 * D, D});
    if (d.self) {
      kernels::gemm(true, false, 3 * D, D, Rq, 1.0f, dqkv.data(), 3 * D, x.data(), D, 0.0f, dw.data(), D);
    } else {
      kernels::gemm(true, false, D, D, Rq, 1.0f, dqkv.data(), D, x.data(), D, 0.0f, dw.data(), D);
      const Tensor& mem = xkv.get(nm);
      kernels::gemm(true, false, 2 * D, D, Kc, 1.0f, dkv.data(), 2 * D, mem.data(), D, 0.0f,
                    dw.data() + D * D, D);
    }
    accumulate(1 + o, std::move(dw));
  }
  if (need_x) {
    Tensor dx = Tensor::empty({N, d.Lq, D});
    kernels::gemm(false, false, Rq, D, d.self ? 3 * D : D, 1.0f, dqkv.data(), d.self ? 3 * D : D, wi.data(),
                  D, 0.0f, dx.data(), D);
    accumulate(0, std::move(dx));
  }
  if (need_mem) {
    Tensor dmem = plan.full ? Tensor::empty({N, d.Lk, D}) : Tensor::zeros({N, d.Lk, D});
    if (plan.full) {
      kernels::gemm(false, false, Kc, D, 2 * D, 1.0f, dkv.data(), 2 * D, wi.data() + D * D, D, 0.0f,
                    dmem.data(), D);
    } else {
      Tensor dmc = Tensor::empty({std::max<int64_t>(Kc, 1), D});
      kernels::gemm(false, false, Kc, D, 2 * D, 1.0f, dkv.data(), 2 * D, wi.data() + D * D, D, 0.0f,
                    dmc.data(), D);
      float* dst = dmem.data();
      const float* src = dmc.data();
      for (int64_t n = 0; n < N; ++n)
        for (int64_t j = plan.start[static_cast<size_t>(n)]; j < plan.start[static_cast<size_t>(n + 1)]; ++j)
          std::memcpy(dst + (n * d.Lk + plan.index[static_cast<size_t>(j)]) * D, src + j * D,
                      static_cast<size_t>(D) * sizeof(float));
    }
    accumulate(1, std::move(dmem));
  }
}

}  // namespace m23::nn::detail
