// matmul (batched, broadcasting) and linear, through kernels::gemm. A transposed view is handed
// to the GEMM kernel as a transpose flag, so x.t() costs nothing.
#include <omp.h>

#include "tensor/autograd.h"
#include "tensor/iter.h"
#include "tensor/kernels/gemm.h"
#include "tensor/ops.h"
#include "tensor/pointwise.h"
#include "tensor/threads.h"

namespace m23 {
namespace {

// A (rows, cols) matrix at `p` with element strides (s0, s1), as the GEMM kernel wants it:
// row-major with leading dimension ld, or (trans) column-major.
struct GemmOperand {
  const float* p = nullptr;
  int64_t ld = 1;
  bool trans = false;
  bool ok = false;
};

GemmOperand gemm_operand(const float* p, int64_t rows, int64_t cols, int64_t s0, int64_t s1) {
  GemmOperand o;
  o.p = p;
  if ((s1 == 1 || cols == 1) && (s0 >= cols || rows == 1)) {
    o.ld = std::max<int64_t>({s0, cols, 1});
    o.ok = true;
  } else if ((s0 == 1 || rows == 1) && (s1 >= rows || cols == 1)) {
    o.ld = std::max<int64_t>({s1, rows, 1});
    o.trans = true;
    o.ok = true;
  }
  return o;
}

// C (M, N, row stride ldc) = a (M, K) @ b (K, N) + beta * C, for 2-D views a and b.
void gemm_2d(const Tensor& a, const Tensor& b, float beta, float* C, int64_t ldc) {
  const int64_t M = a.shape()[0], K = a.shape()[1], N = b.shape()[1];
  Tensor ac = a, bc = b;
  GemmOperand oa = gemm_operand(a.data(), M, K, a.strides()[0], a.strides()[1]);
  if (!oa.ok) {
    ac = a.contiguous();
    oa = gemm_operand(ac.data(), M, K, K, 1);
  }
  GemmOperand ob = gemm_operand(b.data(), K, N, b.strides()[0], b.strides()[1]);
  if (!ob.ok) {
    bc = b.contiguous();
    ob = gemm_operand(bc.data(), K, N, N, 1);
  }
  kernels::gemm(oa.trans, ob.trans, M, N, K, 1.0f, oa.p, oa.ld, ob.p, ob.ld, beta, C, ldc);
}

// True if dims [0, nd-1) of t (the batch dims and the row dim) step as one row index with stride
// t.strides()[nd-2], so that t can be seen as one tall (batch*M, K) matrix.
bool rows_flatten(const Tensor& t) {
  const int nd = t.ndim();
  if (t.strides()[nd - 1] != 1 && t.shape()[nd - 1] != 1) return false;
  int64_t expect = t.strides()[nd - 2] * t.shape()[nd - 2];
  for (int i = nd - 3; i >= 0; --i) {
    if (t.shape()[i] == 1) continue;
    if (t.strides()[i] != expect) return false;
    expect *= t.shape()[i];
  }
  return true;
}

Tensor matmul_forward(const Tensor& a, const Tensor& b) {
  const int na = a.ndim(), nb = b.ndim();
  const int64_t M = a.shape()[na - 2], K = a.shape()[na - 1], N = b.shape()[nb - 1];
  M23_CHECK(b.shape()[nb - 2] == K, "matmul: inner dims differ: {} @ {}", a.shape(), b.shape());
  Shape ba, bb;
  for (int i = 0; i < na - 2; ++i) ba.push_back(a.shape()[i]);
  for (int i = 0; i < nb - 2; ++i) bb.push_back(b.shape()[i]);
  const Shape batch = broadcast_shapes(ba, bb, "matmul");
  Shape sa = batch, sb = batch, so = batch;
  sa.push_back(M), sa.push_back(K);
  sb.push_back(K), sb.push_back(N);
  so.push_back(M), so.push_back(N);
  const Tensor ae = a.detach().expand(sa), be = b.detach().expand(sb);
  Tensor out = Tensor::empty(so);
  const int64_t nbatch = batch.numel();
  if (M * N == 0 || nbatch == 0) return out;

  bool b_shared = true;  // b is the same matrix for every batch element
  for (int i = 0; i < batch.ndim(); ++i)
    if (be.strides()[i] != 0 && batch[i] != 1) b_shared = false;
  if (b_shared && nbatch > 1 && rows_flatten(ae)) {
    // One tall GEMM: (batch*M, K) @ (K, N).
    const int nd = ae.ndim();
    Tensor a2(ae.storage(), {nbatch * M, K}, {ae.strides()[nd - 2], ae.strides()[nd - 1]}, ae.offset());
    Tensor b2(be.storage(), {K, N}, {be.strides()[nd - 2], be.strides()[nd - 1]}, be.offset());
    gemm_2d(a2, b2, 0.0f, out.data(), N);
    return out;
  }
  // One GEMM per batch element; small ones run in parallel over the batch (each single-threaded:
  // nested OpenMP regions run serially), large ones use the kernel's own threads.
  const int nd = ae.ndim();
  auto run = [&](int64_t i) {
    int64_t rem = i, oa = ae.offset(), ob = be.offset();
    for (int d = batch.ndim() - 1; d >= 0; --d) {
      const int64_t c = rem % batch[d];
      rem /= batch[d];
      oa += c * ae.strides()[d];
      ob += c * be.strides()[d];
    }
    Tensor a2(ae.storage(), {M, K}, {ae.strides()[nd - 2], ae.strides()[nd - 1]}, oa);
    Tensor b2(be.storage(), {K, N}, {be.strides()[nd - 2], be.strides()[nd - 1]}, ob);
    gemm_2d(a2, b2, 0.0f, out.data() + i * M * N, N);
  };
  const bool small = M * N * K < (int64_t{1} << 21);
  if (small && nbatch > 1) {
#pragma omp parallel for schedule(static) num_threads(num_threads())
    for (int64_t i = 0; i < nbatch; ++i) run(i);
  } else {
    for (int64_t i = 0; i < nbatch; ++i) run(i);
  }
  return out;
}

struct MatmulNode final : Node {
  Saved a, b;  // a (..., M, K), b (..., K, N)
  const char* name() const override { return "matmul"; }
  void backward(const Tensor& g) override {  // g (..., M, N)
    if (needs_grad(0)) {
      const Tensor& bb = b.get("matmul");
      accumulate(0, sum_to(matmul(g, bb.transpose(-2, -1)), inputs[0].shape));
    }
    if (needs_grad(1)) {
      const Tensor& aa = a.get("matmul");
      if (aa.ndim() > 2 && inputs[1].shape.ndim() == 2) {
        // dB = sum over the batch of A_i^T G_i = A_flat^T G_flat, one GEMM.
        const int64_t K = aa.size(-1), N = g.size(-1);
        accumulate(1, matmul(aa.reshape({-1, K}).t(), g.reshape({-1, N})));
      } else {
        accumulate(1, sum_to(matmul(aa.transpose(-2, -1), g), inputs[1].shape));
      }
    }
  }
  void release() override {
    a.reset();
    b.reset();
  }
};

struct LinearNode final : Node {
  Saved x, w;  // x (R, K) rows of the input, w (N, K)
  Shape x_shape;
  const char* name() const override { return "linear"; }
  void backward(const Tensor& g) override {  // g (..., N)
    const int64_t N = g.size(-1);
    const Tensor g2 = g.reshape({-1, N});
    if (needs_grad(0)) accumulate(0, matmul(g2, w.get("linear")).reshape(x_shape));
    if (needs_grad(1)) accumulate(1, matmul(g2.t(), x.get("linear")));
    if (needs_grad(2)) accumulate(2, sum(g2, {0}));
  }
  void release() override {
    x.reset();
    w.reset();
  }
};

// linear(gelu(h), w, b) keeping only h: GELU's output (the linear's input) is recomputed in
// backward for dW. Gradients are those of the two ops in turn, computed the same way.
struct GeluLinearNode final : Node {
  Saved h, w;  // h (R, K) rows of the GELU's input; w (N, K)
  Shape h_shape;
  const char* name() const override { return "gelu_linear"; }
  void backward(const Tensor& g) override {  // g (..., N)
    const int64_t N = g.size(-1);
    const Tensor g2 = g.reshape({-1, N});
    if (needs_grad(2)) accumulate(2, sum(g2, {0}));
    const Tensor& hh = h.get("gelu_linear");
    if (needs_grad(1)) {
      const Tensor a = iter::map_unary(hh, [](float v) { return Gelu::f(v); });
      accumulate(1, matmul(g2.t(), a));
    }
    if (needs_grad(0)) {
      // d(gelu output) = g w, then times GELU' (Gelu::df, as gelu's own backward).
      const Tensor da = matmul(g2, w.get("gelu_linear"));  // (R, K)
      accumulate(0, iter::map_binary(da, hh, da.shape(), "gelu_linear", [](float gv, float hv) {
                      return gv * Gelu::df(hv);
                    }).reshape(h_shape));
    }
  }
  void release() override {
    h.reset();
    w.reset();
  }
};

}  // namespace

Tensor gelu_linear(const Tensor& h, const Tensor& w, const Tensor& b) {
  M23_CHECK(h.defined() && w.defined(), "gelu_linear: undefined operand");
  auto node = make_node<GeluLinearNode>({&h, &w, &b});
  Tensor y;
  {
    NoGradGuard ng;
    y = linear(gelu(h), w, b);  // checks the shapes
  }
  if (node) {
    const int64_t K = h.size(-1);
    if (node->needs_grad(0) || node->needs_grad(1)) node->h = h.detach().contiguous().reshape({-1, K});
    if (node->needs_grad(0)) node->w = w;
    node->h_shape = h.shape();
    attach(y, node);
  }
  return y;
}

Tensor matmul(const Tensor& a, const Tensor& b) {
  M23_CHECK(a.defined() && b.defined(), "matmul: undefined operand");
  M23_CHECK(a.ndim() >= 1 && b.ndim() >= 1, "matmul: 0-d operand ({} @ {})", a.shape(), b.shape());
  if (a.ndim() == 1) return matmul(a.unsqueeze(0), b).squeeze(-2);
  if (b.ndim() == 1) return matmul(a, b.unsqueeze(1)).squeeze(-1);
  auto node = make_node<MatmulNode>({&a, &b});
  Tensor y = matmul_forward(a, b);
  if (node) {
    if (node->needs_grad(1)) node->a = a;
    if (node->needs_grad(0)) node->b = b;
    attach(y, node);
  }
  return y;
}

Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b) {
  M23_CHECK(x.defined() && w.defined(), "linear: undefined operand");
  M23_CHECK(w.ndim() == 2, "linear: weight must be (out, in), got {}", w.shape());
  const int64_t N = w.shape()[0], K = w.shape()[1];
  M23_CHECK(x.ndim() >= 1 && x.size(-1) == K,
            "linear: input {} does not end in the weight's in-features {} ({})", x.shape(), K, w.shape());
  M23_CHECK(!b.defined() || (b.ndim() == 1 && b.shape()[0] == N), "linear: bias {} for {} out-features",
            b.defined() ? b.shape() : Shape{}, N);
  auto node = make_node<LinearNode>({&x, &w, &b});
  const Tensor x2 = x.detach().reshape({-1, K});
  const int64_t R = x2.shape()[0];
  Shape os = x.shape();
  os[os.ndim() - 1] = N;
  Tensor y = Tensor::empty(os);
  float beta = 0.0f;
  if (b.defined() && R * N > 0) {  // start from the bias rows, then C += x w^T
    const Tensor bc = b.contiguous();
    const float* bp = bc.data();
    float* yp = y.data();
#pragma omp parallel for schedule(static) if (R * N >= (1 << 15)) num_threads(num_threads())
    for (int64_t r = 0; r < R; ++r)
      for (int64_t n = 0; n < N; ++n) yp[r * N + n] = bp[n];
    beta = 1.0f;
  }
  if (R * N > 0) gemm_2d(x2, w.detach().t(), beta, y.data(), N);
  if (node) {
    if (node->needs_grad(1)) node->x = x2;
    if (node->needs_grad(0)) node->w = w;
    node->x_shape = x.shape();
    attach(y, node);
  }
  return y;
}

}  // namespace m23
