// GEMM cases. Group "gemm" is the peer's: C(m, n) = A(m, k) B(k, n), named gemm_{m}x{k}x{n}, the
// three products of the decoder layer on its 6304 token rows (8 samples x 4 views x 197 tokens).
// Group "gemm_t" holds the transposed products training needs (no peer counterpart):
//   gemm_nt_*  y = x W^T     Linear forward, W stored (out, in)
//   gemm_nn_*  dx = dy W     Linear backward to the input (K = out features)
//   gemm_tn_*  dW = dy^T x   Linear backward to the weight (K = 6304 rows)
// Group "gemm_ref" times the Eigen reference on the peer's shapes, for RESULTS.md.
#include <fmt/format.h>

#include <cmath>

#include "apps/bench/bench.h"
#include "tensor/kernels/gemm.h"

namespace m23::bench {
namespace {

constexpr int64_t kRows = 8 * 4 * 197;  // token rows of an attention/layer batch

struct Shape {
  bool ta, tb;
  int64_t m, k, n;
};

Result run_gemm(const Options& opt, Shape s, bool reference) {
  // op(A) is (m, k): A is (m, k) or, transposed, (k, m). op(B) is (k, n): B is (k, n) or (n, k).
  Buffer a(static_cast<size_t>(s.m * s.k)), b(static_cast<size_t>(s.k * s.n)),
      c(static_cast<size_t>(s.m * s.n));
  a.fill_normal(1);
  b.fill_normal(2);
  const int64_t lda = s.ta ? s.m : s.k, ldb = s.tb ? s.k : s.n;
  auto fn = [&] {
    if (reference)
      kernels::gemm_reference(s.ta, s.tb, s.m, s.n, s.k, 1.0f, a.data(), lda, b.data(), ldb, 0.0f, c.data(),
                              s.n);
    else
      kernels::gemm(s.ta, s.tb, s.m, s.n, s.k, 1.0f, a.data(), lda, b.data(), ldb, 0.0f, c.data(), s.n);
  };
  Result r = time_reps(opt, fn);
  if (reference) r.impl = "m23-eigen";
  const double flops = 2.0 * static_cast<double>(s.m) * static_cast<double>(s.k) * static_cast<double>(s.n);
  r.extra["gflops"] = std::round(flops / median(r.ms) / 1e6 * 10.0) / 10.0;
  return r;
}

void add(const char* group, const char* prefix, Shape s, bool reference) {
  const std::string name = fmt::format("{}{}x{}x{}", prefix, s.m, s.k, s.n);
  static_cast<void>(
      Registrar(group, name, [s, reference](const Options& o) { return run_gemm(o, s, reference); }));
}

// One registrar for the whole file: the order here is the order --list and the default run use.
[[maybe_unused]] const bool registered = [] {
  constexpr int64_t D = 512, FF = 1024, R = kRows;
  for (Shape s :
       {Shape{false, false, R, D, 3 * D}, Shape{false, false, R, D, FF}, Shape{false, false, R, FF, D}})
    add("gemm", "gemm_", s, false);
  for (Shape s :
       {Shape{false, true, R, D, 3 * D}, Shape{false, true, R, D, FF}, Shape{false, true, R, FF, D}})
    add("gemm_t", "gemm_nt_", s, false);
  add("gemm_t", "gemm_nn_", Shape{false, false, R, 3 * D, D}, false);
  for (Shape s : {Shape{true, false, 3 * D, R, D}, Shape{true, false, D, R, D}, Shape{true, false, FF, R, D}})
    add("gemm_t", "gemm_tn_", s, false);
  for (Shape s :
       {Shape{false, false, R, D, 3 * D}, Shape{false, false, R, D, FF}, Shape{false, false, R, FF, D}})
    add("gemm_ref", "gemm_ref_", s, true);
  return true;
}();

}  // namespace
}  // namespace m23::bench
