// Fused view attention (nn/kernels/view_attention.h): forward, its node and backward.
//
// Layout: x (B, V, L, D) contiguous is a (R = B*V*L, D) matrix whose row (b*V + v)*L + l is view v of
// token (b, l). T = B*L token groups, each attending over its V rows.
//   forward:  qkv (R, 3D) = x @ w_in^T (one GEMM, no bias: the bias is added as the kernel reads)
//             per token group and head: s (V, V) = scale q k^T, p = softmax(s), a = p v -> attn (R, D)
//             out = attn @ w_out^T + b_out (one GEMM)
//   backward: db_out = colsum(g), dW_out = g^T attn, dattn = g w_out; per token group and head:
//             dv = p^T da, dp = da v^T, ds = p * (dp - rowsum(p * dp)), dq = scale ds k,
//             dk = scale ds^T q -> dqkv (R, 3D); db_in = colsum(dqkv) (per block of token groups,
//             blocks added in order); dW_in = dqkv^T x; dx = dqkv w_in.
// The attention core reads each q/k/v row once from memory into a small per-thread buffer (with the
// bias added), works on it in L1 with loops whose trip count V is a template parameter, and writes
// its output rows once: it is memory-bound (~52 MB per forward at B*L = 1576, D = 512), a few ms
// beside the two ~10 and ~3 GFLOP projections. The probabilities (T*H*V*V floats) are saved.
#include "nn/kernels/view_attention.h"

#include <omp.h>

#include <cmath>

#include "nn/kernels/attention_kernels.h"
#include "tensor/autograd.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/softmax.h"
#include "tensor/shape_str.h"
#include "tensor/threads.h"

namespace m23::nn {
namespace {

constexpr int64_t kMaxViews = 16;
constexpr int64_t kGroupBlock = 32;  // token groups per partial bias-gradient sum

struct ViewDims {
  int64_t B = 0, V = 0, L = 0, D = 0, H = 0, dh = 0;
  float scale = 1.0f;
  int64_t rows() const { return B * V * L; }
  int64_t groups() const { return B * L; }
  // Row of view v of token group t = (b, l).
  int64_t row(int64_t t, int64_t v) const { return ((t / L) * V + v) * L + t % L; }
};

// Loads head h of the V rows of group t: q, k, v (V, dh) contiguous, biases added.
template <int VT>
void load_head(const ViewDims& d, int64_t V, const float* qkv, const float* b_in, int64_t t, int64_t h,
               float* q, float* k, float* v) {
  const int64_t dh = d.dh, D = d.D, off = h * dh;
  for (int64_t i = 0; i < (VT ? VT : V); ++i) {
    const float* r = qkv + d.row(t, i) * 3 * D + off;
    float *qi = q + i * dh, *ki = k + i * dh, *vi = v + i * dh;
    if (b_in) {
      const float *bq = b_in + off, *bk = b_in + D + off, *bv = b_in + 2 * D + off;
#pragma omp simd
      for (int64_t j = 0; j < dh; ++j) {
        qi[j] = r[j] + bq[j];
        ki[j] = r[D + j] + bk[j];
        vi[j] = r[2 * D + j] + bv[j];
      }
    } else {
#pragma omp simd
      for (int64_t j = 0; j < dh; ++j) {
        qi[j] = r[j];
        ki[j] = r[D + j];
        vi[j] = r[2 * D + j];
      }
    }
  }
}

// s (V, V) = scale * q k^T for q, k (V, dh) contiguous.
template <int VT>
void scores(int64_t Vr, int64_t dh, float scale, const float* q, const float* k, float* s) {
  const int64_t V = VT ? VT : Vr;
  for (int64_t i = 0; i < V; ++i)
    for (int64_t u = 0; u < V; ++u) {
      const float *qi = q + i * dh, *ku = k + u * dh;
      float acc = 0.0f;
#pragma omp simd reduction(+ : acc)
      for (int64_t j = 0; j < dh; ++j) acc += qi[j] * ku[j];
      s[i * V + u] = acc * scale;
    }
}

// out rows i (dh, row stride ld) = sum_u w[i*V + u] * m[u] for m (V, dh) contiguous.
template <int VT>
void mix_rows(int64_t Vr, int64_t dh, const float* w, const float* m, float* out, int64_t ld) {
  const int64_t V = VT ? VT : Vr;
  for (int64_t i = 0; i < V; ++i) {
    float* o = out + i * ld;
    const float* wi = w + i * V;
#pragma omp simd
    for (int64_t j = 0; j < dh; ++j) {
      float acc = 0.0f;
      for (int64_t u = 0; u < V; ++u) acc += wi[u] * m[u * dh + j];
      o[j] = acc;
    }
  }
}

template <int VT>
void view_forward(const ViewDims& d, const float* qkv, const float* b_in, float* p, float* attn) {
  const int64_t V = VT ? VT : d.V, dh = d.dh, H = d.H, T = d.groups();
  const int threads = num_threads();
  Tensor scratch = Tensor::empty({threads * (3 * V * dh + 16)});
#pragma omp parallel num_threads(threads)
  {
    float* q = scratch.data() + omp_get_thread_num() * (3 * V * dh + 16);
    float *k = q + V * dh, *v = k + V * dh;
    float s_local[kMaxViews * kMaxViews];
#pragma omp for schedule(static, 8)
    for (int64_t t = 0; t < T; ++t)
      for (int64_t h = 0; h < H; ++h) {
        load_head<VT>(d, V, qkv, b_in, t, h, q, k, v);
        float* s = p ? p + (t * H + h) * V * V : s_local;
        scores<VT>(V, dh, d.scale, q, k, s);
        kernels::softmax_rows(s, s, V, V);
        // The V output rows of this head are rows d.row(t, i), at stride L*D apart.
        float* a = attn + d.row(t, 0) * d.D + h * dh;
        mix_rows<VT>(V, dh, s, v, a, d.L * d.D);
      }
  }
}

template <int VT>
void view_backward_core(const ViewDims& d, const float* qkv, const float* b_in, const float* p,
                        const float* dattn, float* dqkv, float* partial) {
  const int64_t V = VT ? VT : d.V, dh = d.dh, H = d.H, T = d.groups(), D = d.D;
  const int64_t blocks = (T + kGroupBlock - 1) / kGroupBlock;
  const int threads = num_threads();
  const int64_t per = 4 * V * dh + 3 * V * V + 16;
  Tensor scratch = Tensor::empty({threads * per});
#pragma omp parallel num_threads(threads)
  {
    float* q = scratch.data() + omp_get_thread_num() * per;
    float *k = q + V * dh, *v = k + V * dh, *da = v + V * dh, *pt = da + V * dh, *dp = pt + V * V,
          *dst = dp + V * V;
#pragma omp for schedule(static)
    for (int64_t blk = 0; blk < blocks; ++blk) {
      float* part = partial + blk * 3 * D;
      for (int64_t t = blk * kGroupBlock; t < std::min(T, (blk + 1) * kGroupBlock); ++t)
        for (int64_t h = 0; h < H; ++h) {
          const int64_t off = h * dh;
          load_head<VT>(d, V, qkv, b_in, t, h, q, k, v);
          for (int64_t i = 0; i < V; ++i)
            std::memcpy(da + i * dh, dattn + d.row(t, i) * D + off, static_cast<size_t>(dh) * sizeof(float));
          const float* pp = p + (t * H + h) * V * V;  // (V, V)
          for (int64_t i = 0; i < V; ++i)
            for (int64_t u = 0; u < V; ++u) pt[u * V + i] = pp[i * V + u];
          float* drow = dqkv + d.row(t, 0) * 3 * D + off;  // view i's row at + i*L*3D
          const int64_t ld = d.L * 3 * D;
          mix_rows<VT>(V, dh, pt, da, drow + 2 * D, ld);  // dv = p^T da
          scores<VT>(V, dh, 1.0f, da, v, dp);             // dp = da v^T
          for (int64_t i = 0; i < V * V; ++i) dst[i] = dp[i];
          detail::softmax_backward_rows(pp, dst, V, V);  // ds
          for (int64_t i = 0; i < V * V; ++i) dst[i] *= d.scale;
          mix_rows<VT>(V, dh, dst, k, drow, ld);  // dq = scale ds k
          for (int64_t i = 0; i < V; ++i)
            for (int64_t u = 0; u < V; ++u) dp[u * V + i] = dst[i * V + u];
          mix_rows<VT>(V, dh, dp, q, drow + D, ld);  // dk = scale ds^T q
          for (int64_t i = 0; i < V; ++i) {
            const float* r = drow + i * ld;
            detail::colsum_acc(r, 1, dh, 0, part + off);
            detail::colsum_acc(r + D, 1, dh, 0, part + D + off);
            detail::colsum_acc(r + 2 * D, 1, dh, 0, part + 2 * D + off);
          }
        }
    }
  }
}

using ForwardFn = void (*)(const ViewDims&, const float*, const float*, float*, float*);
using BackwardFn = void (*)(const ViewDims&, const float*, const float*, const float*, const float*, float*,
                            float*);

ForwardFn forward_for(int64_t V) {
  switch (V) {
    case 2:
      return view_forward<2>;
    case 3:
      return view_forward<3>;
    case 4:
      return view_forward<4>;
    case 5:
      return view_forward<5>;
    case 6:
      return view_forward<6>;
    case 8:
      return view_forward<8>;
    default:
      return view_forward<0>;
  }
}

BackwardFn backward_for(int64_t V) {
  switch (V) {
    case 2:
      return view_backward_core<2>;
    case 3:
      return view_backward_core<3>;
    case 4:
      return view_backward_core<4>;
    case 5:
      return view_backward_core<5>;
    case 6:
      return view_backward_core<6>;
    case 8:
      return view_backward_core<8>;
    default:
      return view_backward_core<0>;
  }
}

// Inputs {x, w_in, b_in, w_out, b_out}.
struct ViewAttentionNode final : Node {
  ViewDims d;
  Saved x, w_in, b_in, w_out;  // contiguous; b_in may be undefined; x only if w_in requires grad
  Tensor qkv;                  // (R, 3D) without bias
  Tensor p;                    // (T, H, V, V)
  Tensor attn;                 // (R, D), only if w_out requires grad
  const char* name() const override { return "view_attention"; }
  void release() override {
    x.reset();
    w_in.reset();
    b_in.reset();
    w_out.reset();
    qkv = p = attn = Tensor();
  }
  void backward(const Tensor& g_in) override {
    const Tensor g = g_in.contiguous();
    const int64_t D = d.D, R = d.rows();
    const char* nm = name();
    if (needs_grad(4)) {
      Tensor db = Tensor::empty({D});
      detail::colsum(g.data(), R, D, D, db.data());
      accumulate(4, std::move(db));
    }
    if (needs_grad(3)) {
      Tensor dw = Tensor::empty({D, D});
      kernels::gemm(true, false, D, D, R, 1.0f, g.data(), D, attn.data(), D, 0.0f, dw.data(), D);
      accumulate(3, std::move(dw));
    }
    if (!(needs_grad(0) || needs_grad(1) || needs_grad(2))) return;
    const Tensor& wo = w_out.get(nm);
    const Tensor& wi = w_in.get(nm);
    const Tensor bi = b_in.defined() ? b_in.get(nm) : Tensor();
    Tensor dattn = Tensor::empty({R, D});
    kernels::gemm(false, false, R, D, D, 1.0f, g.data(), D, wo.data(), D, 0.0f, dattn.data(), D);
    const int64_t blocks = (d.groups() + kGroupBlock - 1) / kGroupBlock;
    Tensor dqkv = Tensor::empty({R, 3 * D}), partial = Tensor::zeros({blocks, 3 * D});
    backward_for(d.V)(d, qkv.data(), bi.defined() ? bi.data() : nullptr, p.data(), dattn.data(), dqkv.data(),
                      partial.data());
    dattn = Tensor();
    if (needs_grad(2)) {
      Tensor db = Tensor::zeros({3 * D});
      detail::colsum_acc(partial.data(), blocks, 3 * D, 3 * D, db.data());
      accumulate(2, std::move(db));
    }
    if (needs_grad(1)) {
      Tensor dw = Tensor::empty({3 * D, D});
      kernels::gemm(true, false, 3 * D, D, R, 1.0f, dqkv.data(), 3 * D, x.get(nm).data(), D, 0.0f, dw.data(),
                    D);
      accumulate(1, std::move(dw));
    }
    if (needs_grad(0)) {
      Tensor dx = Tensor::empty({d.B, d.V, d.L, D});
      kernels::gemm(false, false, R, D, 3 * D, 1.0f, dqkv.data(), 3 * D, wi.data(), D, 0.0f, dx.data(), D);
      accumulate(0, std::move(dx));
    }
  }
};

}  // namespace

Tensor view_attention(const Tensor& x_in, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                      const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads) {
  M23_CHECK(x_in.defined() && x_in.ndim() == 4, "view_attention: input must be (B, V, L, D), got {}",
            x_in.defined() ? x_in.shape() : Shape{});
  ViewDims d;
  d.B = x_in.size(0);
  d.V = x_in.size(1);
  d.L = x_in.size(2);
  d.D = x_in.size(3);
  const int64_t D = d.D;
  M23_CHECK(d.B > 0 && d.V > 0 && d.L > 0 && D > 0, "view_attention: empty input {}", x_in.shape());
  M23_CHECK(d.V <= kMaxViews, "view_attention: {} views in input {}; at most {} are supported", d.V,
            x_in.shape(), kMaxViews);
  M23_CHECK(heads >= 1 && D % heads == 0, "view_attention: {} heads do not divide the width {}", heads, D);
  M23_CHECK(in_proj_weight.defined() && in_proj_weight.shape() == Shape({3 * D, D}),
            "view_attention: in_proj_weight must be ({}, {}), got {}", 3 * D, D,
            in_proj_weight.defined() ? in_proj_weight.shape() : Shape{});
  M23_CHECK(!in_proj_bias.defined() || in_proj_bias.shape() == Shape({3 * D}),
            "view_attention: in_proj_bias must be ({}), got {}", 3 * D, in_proj_bias.shape());
  M23_CHECK(out_proj_weight.defined() && out_proj_weight.shape() == Shape({D, D}),
            "view_attention: out_proj weight must be ({}, {}), got {}", D, D,
            out_proj_weight.defined() ? out_proj_weight.shape() : Shape{});
  M23_CHECK(!out_proj_bias.defined() || out_proj_bias.shape() == Shape({D}),
            "view_attention: out_proj bias must be ({}), got {}", D, out_proj_bias.shape());
  d.H = heads;
  d.dh = D / heads;
  d.scale = 1.0f / std::sqrt(static_cast<float>(d.dh));
  const int64_t R = d.rows();

  auto node =
      make_node<ViewAttentionNode>({&x_in, &in_proj_weight, &in_proj_bias, &out_proj_weight, &out_proj_bias});
  const Tensor x = x_in.detach().contiguous();
  const Tensor w_in = in_proj_weight.detach().contiguous(), w_out = out_proj_weight.detach().contiguous();
  const Tensor b_in = in_proj_bias.defined() ? in_proj_bias.detach().contiguous() : Tensor();
  const Tensor b_out = out_proj_bias.defined() ? out_proj_bias.detach().contiguous() : Tensor();

  Tensor qkv = Tensor::empty({R, 3 * D});
  kernels::gemm(false, true, R, 3 * D, D, 1.0f, x.data(), D, w_in.data(), D, 0.0f, qkv.data(), 3 * D);
  Tensor p = node ? Tensor::empty({d.groups() * d.H * d.V * d.V}) : Tensor();
  Tensor attn = Tensor::empty({R, D});
  forward_for(d.V)(d, qkv.data(), b_in.defined() ? b_in.data() : nullptr, p.defined() ? p.data() : nullptr,
                   attn.data());
  Tensor out = Tensor::empty({d.B, d.V, d.L, D});
  detail::fill_rows(out.data(), R, D, D, b_out.defined() ? b_out.data() : nullptr);
  kernels::gemm(false, true, R, D, D, 1.0f, attn.data(), D, w_out.data(), D, 1.0f, out.data(), D);
  if (node) {
    node->d = d;
    if (node->needs_grad(1)) node->x = x;  // only dW_in reads the input
    node->w_in = w_in;
    if (b_in.defined()) node->b_in = b_in;
    node->w_out = w_out;
    node->qkv = std::move(qkv);
    node->p = std::move(p);
    if (node->needs_grad(3)) node->attn = std::move(attn);  // only dW_out reads it
    attach(out, node);
  }
  return out;
}

Tensor view_attention_dropout(const Tensor& x, const Tensor& in_proj_weight, const Tensor& in_proj_bias,
                              const Tensor& out_proj_weight, const Tensor& out_proj_bias, int64_t heads,
                              const AttentionDropout& dropout) {
  M23_CHECK(x.defined() && x.ndim() == 4, "view_attention_dropout: x must be (B, V, L, D), got {}",
            shape_str(x));
  const int64_t B = x.size(0), V = x.size(1), L = x.size(2), D = x.size(3);
  // (B, V, L, D) -> (B, L, V, D) -> (B*L, V, D): one sequence of V views per (sample, token).
  const Tensor seq = x.permute({0, 2, 1, 3}).contiguous().reshape({B * L, V, D});
  const Tensor out = multihead_attention(seq, seq, in_proj_weight, in_proj_bias, out_proj_weight,
                                         out_proj_bias, heads, Tensor(), dropout);
  return out.reshape({B, L, V, D}).permute({0, 2, 1, 3}).contiguous();
}

}  // namespace m23::nn
