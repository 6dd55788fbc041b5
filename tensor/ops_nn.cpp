// Fused row-wise ops: softmax, log_softmax, layer_norm; dropout; masked MSE.
// Rows are the last dim of a contiguous (R, D) view; threads split rows; per-column sums (layer
// norm's dweight/dbias) are taken over fixed blocks of rows and the blocks added in order, so the
// result does not depend on the thread count.
#include <omp.h>

#include <cmath>

#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/kernels/softmax.h"
#include "tensor/kernels/vmath.h"
#include "tensor/ops.h"
#include "tensor/rng.h"
#include "tensor/threads.h"

namespace m23 {
namespace {

constexpr int64_t kRowBlock = 64;  // rows per partial sum of dweight/dbias

bool parallel_rows(int64_t R, int64_t D) { return R > 1 && R * D >= iter::kParallelGrain; }

// ---- softmax / log_softmax over the last dim ----

// y (R, D) = softmax or log_softmax of x (R, D) (tensor/kernels/softmax.h). A row of all -inf gives
// 0 (softmax) or -inf (log_softmax) rather than NaN.
void softmax_rows(const float* x, float* y, int64_t R, int64_t D, bool log_out) {
#pragma omp parallel for schedule(static) if (parallel_rows(R, D)) num_threads(num_threads())
  for (int64_t r = 0; r < R; ++r) {
    if (log_out)
      kernels::log_softmax_row(x + r * D, y + r * D, D);
    else
      kernels::softmax_row(x + r * D, y + r * D, D);
  }
}

struct SoftmaxNode final : Node {
  Saved y;  // (R, D) output
  bool log_out = false;
  const char* name() const override { return log_out ? "log_softmax" : "softmax"; }
  void backward(const Tensor& g_in) override {
    const Tensor& yy = y.get(name());
    const Tensor g = g_in.contiguous();
    const int64_t D = yy.size(-1), R = yy.numel() / std::max<int64_t>(D, 1);
    Tensor gx = Tensor::empty(yy.shape());
    const float *gp = g.data(), *yp = yy.data();
    float* o = gx.data();
    const bool lo = log_out;
#pragma omp parallel for schedule(static) if (parallel_rows(R, D)) num_threads(num_threads())
    for (int64_t r = 0; r < R; ++r) {
      const float *gr = gp + r * D, *yr = yp + r * D;
      float* orow = o + r * D;
      float s = 0.0f;
      if (lo) {  // dx = g - softmax * sum(g)
        for (int64_t i = 0; i < D; ++i) s += gr[i];
        for (int64_t i = 0; i < D; ++i) orow[i] = gr[i] - vmath::vexp(yr[i]) * s;
      } else {  // dx = y * (g - sum(g * y))
        for (int64_t i = 0; i < D; ++i) s += gr[i] * yr[i];
        for (int64_t i = 0; i < D; ++i) orow[i] = yr[i] * (gr[i] - s);
      }
    }
    accumulate(0, std::move(gx));
  }
  void release() override { y.reset(); }
};

Tensor softmax_impl(const Tensor& x, int dim, bool log_out) {
  const char* op = log_out ? "log_softmax" : "softmax";
  M23_CHECK(x.defined(), "{}: undefined tensor", op);
  if (x.ndim() == 0) return softmax_impl(x.reshape({1}), 0, log_out).reshape({});
  dim = normalize_dim(dim, x.ndim(), op);
  if (dim != x.ndim() - 1)  // work on the last dim; the transposes are differentiable views
    return softmax_impl(x.transpose(dim, -1), -1, log_out).transpose(dim, -1);
  auto node = make_node<SoftmaxNode>({&x});
  const Tensor xc = x.detach().contiguous();
  Tensor y = Tensor::empty(x.shape());
  const int64_t D = x.size(-1), R = D ? x.numel() / D : 0;
  softmax_rows(xc.data(), y.data(), R, D, log_out);
  if (node) {
    node->y = y;
    node->log_out = log_out;
    attach(y, node);
  }
  return y;
}

// ---- layer_norm over the last dim ----

// Saves either its input x with the rows' mean and rstd, or (from_output) its output y with rstd,
// the weight and the bias: xhat = (y - b) / w. The output is what the next op keeps anyway in a
// post-norm Transformer (the next layer's input), so the second form keeps no buffer of its own.
// It is used when every |w_i| > 0 and |b_i| <= kMaxBiasRatio |w_i| (then y's rounding error,
// relative to xhat, stays within kMaxBiasRatio ulps).
constexpr float kMaxBiasRatio = 64.0f;

struct LayerNormNode final : Node {
  Saved x, w;         // x (R, D) input rows (unless from_output); w (D) or undefined
  Saved y, b;         // from_output: y (R, D) output rows; b (D) or undefined
  Tensor mean, rstd;  // (R); mean unless from_output
  bool from_output = false;
  const char* name() const override { return "layer_norm"; }
  void backward(const Tensor& g_in) override {
    const Tensor& src = from_output ? y.get("layer_norm") : x.get("layer_norm");
    const Tensor g = g_in.contiguous();
    const int64_t D = src.size(-1), R = src.numel() / std::max<int64_t>(D, 1);
    const bool has_w = w.defined();
    const Tensor wc = has_w ? w.get("layer_norm").contiguous() : Tensor();
    const Tensor bc = from_output && b.defined() ? b.get("layer_norm").contiguous() : Tensor();
    const float *sp = src.data(), *gp = g.data(), *rp = rstd.data();
    const float* mp = from_output ? nullptr : mean.data();
    const float* wp = has_w ? wc.data() : nullptr;
    const float* bp = bc.defined() ? bc.data() : nullptr;
    // xhat = a_i * src + c_i (per column) from the output, or (src - mean) * rstd (per row).
    Tensor inv_w = from_output && has_w ? Tensor::empty({D}) : Tensor();
    float* iw = inv_w.defined() ? inv_w.data() : nullptr;
    for (int64_t i = 0; iw && i < D; ++i) iw[i] = 1.0f / wp[i];
    const bool out_mode = from_output;
    auto xhat = [sp, mp, rp, iw, bp, D, out_mode](int64_t r, float* out) {
      const float* sr = sp + r * D;
      if (out_mode) {
        for (int64_t i = 0; i < D; ++i) out[i] = (sr[i] - (bp ? bp[i] : 0.0f)) * (iw ? iw[i] : 1.0f);
      } else {
        const float mu = mp[r], rs = rp[r];
        for (int64_t i = 0; i < D; ++i) out[i] = (sr[i] - mu) * rs;
      }
    };
    const bool need_x = needs_grad(0), need_wb = needs_grad(1) || needs_grad(2);
    Tensor gx = need_x ? Tensor::empty(src.shape()) : Tensor();
    float* gxp = need_x ? gx.data() : nullptr;
    const int64_t nblk = (R + kRowBlock - 1) / kRowBlock;
    // Per-block partial sums of g * xhat (dweight) and g (dbias).
    // From the caching allocator, not std::vector: at 6304 rows these are 200 KiB each, which glibc
    // would mmap and page-fault afresh on every backward.
    Tensor pw_t = need_wb ? Tensor::zeros({nblk, D}) : Tensor(),
           pb_t = need_wb ? Tensor::zeros({nblk, D}) : Tensor();
    float *pw = need_wb ? pw_t.data() : nullptr, *pb = need_wb ? pb_t.data() : nullptr;
    const int threads = num_threads();
    Tensor scratch = Tensor::empty({threads * D});
#pragma omp parallel for schedule(static) if (parallel_rows(R, D)) num_threads(threads)
    for (int64_t blk = 0; blk < nblk; ++blk) {
      float* xh = scratch.data() + omp_get_thread_num() * D;
      float* pwb = need_wb ? pw + blk * D : nullptr;
      float* pbb = need_wb ? pb + blk * D : nullptr;
      for (int64_t r = blk * kRowBlock; r < std::min(R, (blk + 1) * kRowBlock); ++r) {
        const float* gr = gp + r * D;
        const float rs = rp[r];
        xhat(r, xh);
        if (need_wb)
          for (int64_t i = 0; i < D; ++i) {
            pwb[i] += gr[i] * xh[i];
            pbb[i] += gr[i];
          }
        if (need_x) {
          // dxhat = g * w; dx = rstd * (dxhat - mean(dxhat) - xhat * mean(dxhat * xhat))
          float s1 = 0.0f, s2 = 0.0f;
#pragma omp simd reduction(+ : s1, s2)
          for (int64_t i = 0; i < D; ++i) {
            const float dxh = gr[i] * (wp ? wp[i] : 1.0f);
            s1 += dxh;
            s2 += dxh * xh[i];
          }
          s1 /= static_cast<float>(D);
          s2 /= static_cast<float>(D);
          float* o = gxp + r * D;
          for (int64_t i = 0; i < D; ++i) o[i] = rs * (gr[i] * (wp ? wp[i] : 1.0f) - s1 - xh[i] * s2);
        }
      }
    }
    if (need_x) accumulate(0, gx.view(inputs[0].shape));
    if (need_wb) {
      Tensor gw = Tensor::zeros({D}), gb = Tensor::zeros({D});
      float *gwp = gw.data(), *gbp = gb.data();
      for (int64_t blk = 0; blk < nblk; ++blk)
        for (int64_t i = 0; i < D; ++i) {
          gwp[i] += pw[blk * D + i];
          gbp[i] += pb[blk * D + i];
        }
      accumulate(1, std::move(gw));
      accumulate(2, std::move(gb));
    }
  }
  void release() override {
    x.reset();
    w.reset();
    y.reset();
    b.reset();
    mean = rstd = Tensor();
  }
};

// Mean and 1/sqrt(var + eps) of one row x (D): two passes (no cancellation for rows with a large
// mean), each a plain left-to-right float sum.
void row_stats(const float* xr, int64_t D, float eps, float* mu_out, float* rs_out) {
  float s = 0.0f;
  for (int64_t i = 0; i < D; ++i) s += xr[i];
  const float mu = s / static_cast<float>(D);
  float v = 0.0f;
  for (int64_t i = 0; i < D; ++i) v += (xr[i] - mu) * (xr[i] - mu);
  *mu_out = mu;
  *rs_out = 1.0f / std::sqrt(v / static_cast<float>(D) + eps);
}

constexpr int64_t kStatRows = 8;

// row_stats of kStatRows consecutive rows (row stride D), the same numbers: every row's sums in
// the same order, the rows' chains interleaved.
void row_stats_group(const float* x, int64_t D, float eps, float* mu_out, float* rs_out) {
  float s[kStatRows] = {}, mu[kStatRows], v[kStatRows] = {};
  for (int64_t i = 0; i < D; ++i)
    for (int64_t k = 0; k < kStatRows; ++k) s[k] += x[k * D + i];
  for (int64_t k = 0; k < kStatRows; ++k) mu[k] = s[k] / static_cast<float>(D);
  for (int64_t i = 0; i < D; ++i)
    for (int64_t k = 0; k < kStatRows; ++k) v[k] += (x[k * D + i] - mu[k]) * (x[k * D + i] - mu[k]);
  for (int64_t k = 0; k < kStatRows; ++k) {
    mu_out[k] = mu[k];
    rs_out[k] = 1.0f / std::sqrt(v[k] / static_cast<float>(D) + eps);
  }
}

// Whether layer_norm can save its output instead of its input (see LayerNormNode).
bool layer_norm_invertible(const float* w, const float* b, int64_t D) {
  if (!w) return true;
  for (int64_t i = 0; i < D; ++i) {
    const float aw = std::fabs(w[i]);
    if (!(aw > 0.0f) || !std::isfinite(aw)) return false;
    if (b && !(std::fabs(b[i]) <= kMaxBiasRatio * aw)) return false;
  }
  return true;
}

// ---- dropout ----

struct DropoutNode final : Node {
  uint64_t seed = 0, first = 0;
  float p = 0.0f;
  const char* name() const override { return "dropout"; }
  void backward(const Tensor& g_in) override {
    const Tensor g = g_in.contiguous();
    Tensor gx = Tensor::empty(g.shape());
    const int64_t n = g.numel();
    fill_uniform(gx.data(), n, seed, first);  // the forward's mask, regenerated
    const float keep = 1.0f / (1.0f - p), pp = p;
    float* o = gx.data();
    const float* gp = g.data();
#pragma omp parallel for simd schedule(static) if (n >= iter::kParallelGrain) num_threads(num_threads())
    for (int64_t i = 0; i < n; ++i) o[i] = o[i] >= pp ? gp[i] * keep : 0.0f;
    accumulate(0, std::move(gx));
  }
};

// ---- masked MSE ----

struct MaskedMseNode final : Node {
  Saved pred, target, mask;
  float denom = 1.0f;
  const char* name() const override { return "masked_mse"; }
  void backward(const Tensor& g) override {
    const float scale = 2.0f * g.item() / denom;
    const Tensor& p = pred.get("masked_mse");
    const Tensor& t = target.get("masked_mse");
    Tensor d = mask.defined() ? iter::map_ternary(p, t, mask.get("masked_mse"), p.shape(), "masked_mse",
                                                  [scale](float a, float b, float m) {
                                                    return m != 0.0f ? scale * (a - b) : 0.0f;
                                                  })
                              : iter::map_binary(p, t, p.shape(), "masked_mse",
                                                 [scale](float a, float b) { return scale * (a - b); });
    if (needs_grad(1)) accumulate(1, neg(d));
    if (needs_grad(0)) accumulate(0, std::move(d));
  }
  void release() override {
    pred.reset();
    target.reset();
    mask.reset();
  }
};

}  // namespace

Tensor softmax(const Tensor& x, int dim) { return softmax_impl(x, dim, false); }
Tensor log_softmax(const Tensor& x, int dim) { return softmax_impl(x, dim, true); }

Tensor layer_norm(const Tensor& x, const Tensor& weight, const Tensor& bias, float eps) {
  M23_CHECK(x.defined() && x.ndim() >= 1, "layer_norm: input must have at least one dim");
  const int64_t D = x.size(-1);
  M23_CHECK(!weight.defined() || (weight.ndim() == 1 && weight.shape()[0] == D),
            "layer_norm: weight {} for rows of {}", weight.defined() ? weight.shape() : Shape{}, D);
  M23_CHECK(!bias.defined() || (bias.ndim() == 1 && bias.shape()[0] == D),
            "layer_norm: bias {} for rows of {}", bias.defined() ? bias.shape() : Shape{}, D);
  M23_CHECK(D > 0, "layer_norm: empty rows in shape {}", x.shape());
  auto node = make_node<LayerNormNode>({&x, &weight, &bias});
  const Tensor xc = x.detach().contiguous();
  const int64_t R = x.numel() / D;
  Tensor y = Tensor::empty(x.shape()), mean = Tensor::empty({R}), rstd = Tensor::empty({R});
  const Tensor wc = weight.defined() ? weight.contiguous() : Tensor();
  const Tensor bc = bias.defined() ? bias.contiguous() : Tensor();
  const float *xp = xc.data(), *wp = wc.defined() ? wc.data() : nullptr,
              *bp = bc.defined() ? bc.data() : nullptr;
  float *yp = y.data(), *mp = mean.data(), *rp = rstd.data();
  // Rows in groups of kStatRows: the sums of a group run as independent chains side by side (one
  // float add chain per row is latency-bound), each in the order of the plain loop.
  const int64_t groups = (R + kStatRows - 1) / kStatRows;
#pragma omp parallel for schedule(static) if (parallel_rows(R, D)) num_threads(num_threads())
  for (int64_t gi = 0; gi < groups; ++gi) {
    const int64_t r0 = gi * kStatRows, nr = std::min(kStatRows, R - r0);
    if (nr == kStatRows)
      row_stats_group(xp + r0 * D, D, eps, mp + r0, rp + r0);
    else
      for (int64_t r = r0; r < r0 + nr; ++r) row_stats(xp + r * D, D, eps, mp + r, rp + r);
    for (int64_t r = r0; r < r0 + nr; ++r) {
      const float *xr = xp + r * D, mu = mp[r], rs = rp[r];
      float* yr = yp + r * D;
      for (int64_t i = 0; i < D; ++i) {
        const float xh = (xr[i] - mu) * rs;
        yr[i] = xh * (wp ? wp[i] : 1.0f) + (bp ? bp[i] : 0.0f);
      }
    }
  }
  if (node) {
    node->from_output = layer_norm_invertible(wp, bp, D);
    if (node->from_output) {
      node->y = y;
      if (bias.defined()) node->b = bias;
    } else {
      node->x = xc;
      node->mean = mean;
    }
    if (weight.defined()) node->w = weight;
    node->rstd = rstd;
    attach(y, node);
  }
  return y;
}

Tensor dropout(const Tensor& x, float p, bool training, Generator& gen) {
  M23_CHECK(x.defined(), "dropout: undefined tensor");
  M23_CHECK(p >= 0.0f && p <= 1.0f, "dropout: probability {} outside [0, 1]", p);
  if (!training || p == 0.0f) return x;
  if (p == 1.0f) return mul(x, 0.0f);
  auto node = make_node<DropoutNode>({&x});
  const int64_t n = x.numel();
  const uint64_t first = gen.reserve(static_cast<uint64_t>(n));
  Tensor y = Tensor::empty(x.shape());
  fill_uniform(y.data(), n, gen.seed(), first);
  const Tensor xc = x.detach().contiguous();
  const float keep = 1.0f / (1.0f - p);
  float* yp = y.data();
  const float* xp = xc.data();
#pragma omp parallel for simd schedule(static) if (n >= iter::kParallelGrain) num_threads(num_threads())
  for (int64_t i = 0; i < n; ++i) yp[i] = yp[i] >= p ? xp[i] * keep : 0.0f;
  if (node) {
    node->seed = gen.seed();
    node->first = first;
    node->p = p;
    attach(y, node);
  }
  return y;
}

Tensor masked_mse(const Tensor& pred, const Tensor& target, const Tensor& mask) {
  M23_CHECK(pred.defined() && target.defined(), "masked_mse: undefined operand");
  M23_CHECK(pred.shape() == target.shape(), "masked_mse: prediction {} and target {} differ in shape",
            pred.shape(), target.shape());
  if (mask.defined())
    M23_CHECK(broadcast_shapes(pred.shape(), mask.shape(), "masked_mse") == pred.shape(),
              "masked_mse: mask {} does not broadcast to the prediction's shape {}", mask.shape(),
              pred.shape());
  auto node = make_node<MaskedMseNode>({&pred, &target});
  Tensor sq, m;
  {
    NoGradGuard ng;
    sq = mask.defined() ? iter::map_ternary(
                              pred, target, mask, pred.shape(), "masked_mse",
                              [](float a, float b, float w) { return w != 0.0f ? (a - b) * (a - b) : 0.0f; })
                        : iter::map_binary(pred, target, pred.shape(), "masked_mse",
                                           [](float a, float b) { return (a - b) * (a - b); });
    m = mask.defined()
            ? iter::map_unary(mask.expand(pred.shape()), [](float w) { return w != 0.0f ? 1.0f : 0.0f; })
            : Tensor();
  }
  const float denom = mask.defined() ? sum(m).item() : static_cast<float>(pred.numel());
  Tensor y = Tensor::scalar(denom > 0 ? sum(sq).item() / denom : 0.0f);
  if (node) {
    node->pred = pred;
    node->target = target;
    if (mask.defined()) node->mask = mask;
    node->denom = denom > 0 ? denom : 1.0f;
    attach(y, node);
  }
  return y;
}

}  // namespace m23
