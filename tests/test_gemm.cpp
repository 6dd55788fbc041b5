// GEMM: the tuned kernels against the Eigen reference on every transpose combination, odd sizes,
// padded leading dimensions, alpha/beta, the degenerate cases, and bitwise identity across thread
// counts and across splits of C.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "tensor/cpu.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/gemm_internal.h"
#include "tensor/threads.h"

namespace {

using m23::kernels::detail::GemmArgs;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Deterministic values in [-1, 1).
void fill_uniform(std::vector<float>& v, uint32_t seed) {
  uint32_t s = seed * 2654435761u + 12345u;
  for (float& x : v) {
    s = s * 1664525u + 1013904223u;
    x = static_cast<float>(s >> 8) * (2.0f / 16777216.0f) - 1.0f;
  }
}

// A matrix of `rows` x `cols` stored with row stride ld >= cols; the padding holds NaN so that a
// kernel which reads past a row (and multiplies it by anything) shows up as NaN in C.
struct Mat {
  int64_t rows, cols, ld;
  std::vector<float> v;
  Mat(int64_t r, int64_t c, int64_t pad, uint32_t seed) : rows(r), cols(c), ld(c + pad) {
    v.assign(static_cast<size_t>(std::max<int64_t>(r * ld, 1)), kNaN);
    std::vector<float> vals(static_cast<size_t>(r * c));
    fill_uniform(vals, seed);
    for (int64_t i = 0; i < r; ++i)
      for (int64_t j = 0; j < c; ++j)
        v[static_cast<size_t>(i * ld + j)] = vals[static_cast<size_t>(i * c + j)];
  }
  float* data() { return v.data(); }
};

using BlockFn = void (*)(const GemmArgs&, int64_t, int64_t, int64_t, int64_t);

// Which implementation a check runs: the public dispatch, or one tuned kernel called directly on
// the whole of C (only where the CPU can run it).
struct Impl {
  const char* name;
  BlockFn block;  // nullptr: m23::kernels::gemm
};

std::vector<Impl> impls() {
  std::vector<Impl> out{{"dispatch", nullptr}};
  if (m23::cpu_supports(m23::Isa::kAvx512))
    out.push_back({"avx512", m23::kernels::detail::gemm_avx512_kernel().block});
  if (m23::cpu_supports(m23::Isa::kAvx2))
    out.push_back({"avx2", m23::kernels::detail::gemm_avx2_kernel().block});
  return out;
}

void call(const Impl& impl, const GemmArgs& g) {
  if (!impl.block) {
    m23::kernels::gemm(g.trans_a, g.trans_b, g.M, g.N, g.K, g.alpha, g.A, g.lda, g.B, g.ldb, g.beta, g.C,
                       g.ldc);
    return;
  }
  // The block kernels leave K == 0 and alpha == 0 to the dispatch.
  if (g.K == 0 || g.alpha == 0.0f) return;
  impl.block(g, 0, g.M, 0, g.N);
}

// Runs one product with impl and with the reference, and compares C (padding included: it must be
// untouched). |error| <= 1e-5 * K * |alpha| * max|a| * max|b| + 1e-6 * |beta| * max|c0| (fp32 sums).
void check(const Impl& impl, bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, float beta,
           int64_t pad, bool nan_c = false) {
  CAPTURE(impl.name);
  CAPTURE(ta);
  CAPTURE(tb);
  CAPTURE(M);
  CAPTURE(N);
  CAPTURE(K);
  CAPTURE(alpha);
  CAPTURE(beta);
  CAPTURE(pad);
  if (impl.block && (K == 0 || alpha == 0.0f)) return;  // the dispatch's job, checked there
  Mat a(ta ? K : M, ta ? M : K, pad, 1), b(tb ? N : K, tb ? K : N, pad, 2), c(M, N, pad, 3);
  if (nan_c)
    for (int64_t i = 0; i < M; ++i)
      for (int64_t j = 0; j < N; ++j) c.v[static_cast<size_t>(i * c.ld + j)] = kNaN;
  Mat ref = c;
  GemmArgs g{ta, tb, M, N, K, alpha, a.data(), a.ld, b.data(), b.ld, beta, c.data(), c.ld};
  call(impl, g);
  m23::kernels::gemm_reference(ta, tb, M, N, K, alpha, a.data(), a.ld, b.data(), b.ld, beta, ref.data(),
                               ref.ld);
  const double tol = 1e-5 * static_cast<double>(K) * std::fabs(alpha) + 1e-6 * std::fabs(beta) + 1e-7;
  int64_t bad = 0;
  for (int64_t i = 0; i < M; ++i) {
    for (int64_t j = 0; j < c.ld; ++j) {
      const float x = c.v[static_cast<size_t>(i * c.ld + j)], r = ref.v[static_cast<size_t>(i * c.ld + j)];
      if (j >= N) {
        bad += !std::isnan(x);                  // padding: untouched NaN (Mat fills padding with NaN)
      } else if (!(std::fabs(x - r) <= tol)) {  // also catches NaN
        if (bad < 3) MESSAGE("C(" << i << "," << j << ") = " << x << ", reference " << r);
        ++bad;
      }
    }
  }
  CHECK(bad == 0);
}

}  // namespace

TEST_CASE("gemm: the dispatch names its kernel; which kernels this machine tests") {
  const std::string name = m23::kernels::gemm_kernel_name();
  CHECK((name == "avx512" || name == "avx2" || name == "eigen"));
  const char* forced = std::getenv("M23_GEMM");
  if (!forced || !*forced) forced = std::getenv("M23_ISA");
  if (forced && std::string(forced) == "generic") forced = "eigen";
  if (m23::cpu_supports(m23::Isa::kAvx512) && !forced) CHECK(name == "avx512");
  if (forced) CHECK(name == std::string(forced));
  // Every tuned kernel the CPU can run is tested below, called directly (the AVX2 one on AVX-512
  // machines too), besides the dispatch; ctest also runs this file with M23_ISA=avx2
  // (test_gemm_forced_avx2), so that the dispatch itself takes the AVX2 path there.
  std::string tested, untested;
  for (const Impl& impl : impls()) tested += std::string(tested.empty() ? "" : ", ") + impl.name;
  for (const char* k : {"avx512", "avx2"}) {
    bool have = false;
    for (const Impl& impl : impls()) have = have || std::string(impl.name) == k;
    if (!have) untested += std::string(untested.empty() ? "" : ", ") + k;
  }
  MESSAGE("gemm kernels tested on this machine: " << tested << " (the dispatch runs " << name
                                                  << "); not tested here (the CPU lacks them): "
                                                  << (untested.empty() ? std::string("none") : untested));
}

TEST_CASE("gemm: odd sizes, all transpose combinations, against the reference") {
  const int64_t sizes[] = {1, 2, 3, 7, 13, 31, 33, 47, 65, 129, 200};
  const int64_t depths[] = {1, 7, 33, 129, 200};
  for (const Impl& impl : impls())
    for (int t = 0; t < 4; ++t)
      for (int64_t M : sizes)
        for (int64_t N : sizes)
          for (int64_t K : depths) check(impl, t & 1, t & 2, M, N, K, 1.0f, 0.0f, 0);
}

TEST_CASE("gemm: deep K (several K blocks), padded leading dimensions, alpha and beta") {
  for (const Impl& impl : impls())
    for (int t = 0; t < 4; ++t) {
      for (float beta : {0.0f, 1.0f, 0.5f}) {
        check(impl, t & 1, t & 2, 47, 65, 600, -0.75f, beta, 5);
        check(impl, t & 1, t & 2, 29, 35, 257, 2.0f, beta, 3);
        check(impl, t & 1, t & 2, 15, 33, 513, 1.0f, beta, 1);
      }
      check(impl, t & 1, t & 2, 33, 47, 300, 1.0f, 0.0f, 2, /*nan_c=*/true);  // beta 0: C is not read
      check(impl, t & 1, t & 2, 1, 1, 1, 3.0f, 0.0f, 0, /*nan_c=*/true);
    }
}

TEST_CASE("gemm: degenerate sizes") {
  const Impl dispatch{"dispatch", nullptr};
  for (int t = 0; t < 4; ++t) {
    for (float beta : {0.0f, 1.0f, 0.5f}) {
      check(dispatch, t & 1, t & 2, 7, 13, 0, 1.0f, beta, 2);  // K = 0: C = beta * C
      check(dispatch, t & 1, t & 2, 7, 13, 5, 0.0f, beta, 2);  // alpha = 0: C = beta * C
    }
    check(dispatch, t & 1, t & 2, 7, 13, 0, 1.0f, 0.0f, 1, /*nan_c=*/true);  // K = 0, beta = 0 on NaN
    check(dispatch, t & 1, t & 2, 0, 13, 5, 1.0f, 0.5f, 0);
    check(dispatch, t & 1, t & 2, 7, 0, 5, 1.0f, 0.5f, 0);
  }
  // M = 0 or N = 0 must not touch anything, even through null pointers.
  m23::kernels::gemm(false, false, 0, 5, 5, 1.0f, nullptr, 5, nullptr, 5, 0.0f, nullptr, 5);
  m23::kernels::gemm(false, false, 5, 0, 5, 1.0f, nullptr, 5, nullptr, 0, 0.0f, nullptr, 0);
}

TEST_CASE("gemm: 1 and 2 threads give bitwise the same C") {
  // Sizes that are split across threads (M*N*K well above the threading threshold), one for each
  // way of splitting: static rectangles (short C, or deep K) and row chunks handed out on demand
  // (tall C); K spans several K blocks in each.
  struct Size {
    int64_t M, N, K;
  };
  const int saved = m23::num_threads();
  for (const Size sz : {Size{301, 257, 600}, Size{1401, 67, 520}, Size{90, 64, 2000}}) {
    const int64_t M = sz.M, N = sz.N, K = sz.K;
    for (int t = 0; t < 4; ++t) {
      const bool ta = t & 1, tb = t & 2;
      CAPTURE(M);
      CAPTURE(ta);
      CAPTURE(tb);
      Mat a(ta ? K : M, ta ? M : K, 0, 11), b(tb ? N : K, tb ? K : N, 0, 12);
      Mat c1(M, N, 0, 13), c2 = c1;
      m23::set_num_threads(1);
      m23::kernels::gemm(ta, tb, M, N, K, 0.5f, a.data(), a.ld, b.data(), b.ld, 0.25f, c1.data(), c1.ld);
      m23::set_num_threads(2);
      m23::kernels::gemm(ta, tb, M, N, K, 0.5f, a.data(), a.ld, b.data(), b.ld, 0.25f, c2.data(), c2.ld);
      CHECK(std::memcmp(c1.data(), c2.data(), c1.v.size() * sizeof(float)) == 0);
    }
  }
  m23::set_num_threads(saved);
}

TEST_CASE("gemm: a tuned kernel gives bitwise the same C for any split of C into blocks") {
  // What makes thread-count independence hold: an element's value may not depend on which block
  // it falls in, nor where in a register tile (edges use masks, not a different code path).
  const int64_t M = 75, N = 101, K = 300;
  for (const Impl& impl : impls()) {
    if (!impl.block) continue;
    CAPTURE(impl.name);
    for (int t = 0; t < 4; ++t) {
      const bool ta = t & 1, tb = t & 2;
      Mat a(ta ? K : M, ta ? M : K, 0, 21), b(tb ? N : K, tb ? K : N, 0, 22);
      Mat whole(M, N, 0, 23), parts = whole;
      GemmArgs g{ta, tb, M, N, K, 1.5f, a.data(), a.ld, b.data(), b.ld, 0.5f, whole.data(), whole.ld};
      impl.block(g, 0, M, 0, N);
      g.C = parts.data();
      const int64_t ms[] = {0, 5, 37, M}, ns[] = {0, 17, 64, N};
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) impl.block(g, ms[i], ms[i + 1], ns[j], ns[j + 1]);
      CHECK(std::memcmp(whole.data(), parts.data(), whole.v.size() * sizeof(float)) == 0);
    }
  }
}

TEST_CASE("cpu: M23_ISA's values, and a clear error for one the CPU lacks") {
  CHECK(m23::parse_isa("generic", "M23_ISA") == m23::Isa::kGeneric);
  CHECK_THROWS_WITH(m23::parse_isa("avx3", "M23_ISA"),
                    doctest::Contains("M23_ISA='avx3': expected avx512, avx2"));
  for (const m23::Isa isa : {m23::Isa::kAvx2, m23::Isa::kAvx512}) {
    const std::string name = m23::isa_name(isa);
    if (m23::cpu_supports(isa))
      CHECK(m23::parse_isa(name, "M23_ISA") == isa);
    else
      CHECK_THROWS_WITH(m23::parse_isa(name, "M23_ISA"), doctest::Contains("this CPU has no"));
  }
  // The ISA in use is one the CPU has, and the GEMM kernel follows it unless M23_GEMM says otherwise.
  CHECK(m23::cpu_supports(m23::cpu_isa()));
  const char* gemm_forced = std::getenv("M23_GEMM");
  if (!gemm_forced || !*gemm_forced) {
    const std::string want = m23::cpu_isa() == m23::Isa::kGeneric ? "eigen" : m23::isa_name(m23::cpu_isa());
    CHECK(m23::kernels::gemm_kernel_name() == want);
  }
  MESSAGE("cpu vector flags: " << m23::cpu_vector_flags()
                               << "; in use: " << std::string(m23::isa_name(m23::cpu_isa())));
}

TEST_CASE("gemm: the AVX2 and AVX-512 kernels give bitwise the same C") {
  // Both sum every element over k in the same order (the same K blocks, one FMA per k, the same
  // epilogue), so switching ISA (M23_ISA) does not change a result.
  if (!m23::cpu_supports(m23::Isa::kAvx512) || !m23::cpu_supports(m23::Isa::kAvx2)) {
    MESSAGE("skipped: this CPU lacks AVX-512 or AVX2");
    return;
  }
  const auto& k512 = m23::kernels::detail::gemm_avx512_kernel();
  const auto& k2 = m23::kernels::detail::gemm_avx2_kernel();
  for (int t = 0; t < 4; ++t)
    for (const int64_t K : {1, 37, 512, 513, 1300}) {
      const bool ta = t & 1, tb = t & 2;
      const int64_t M = 45, N = 70;
      CAPTURE(ta);
      CAPTURE(tb);
      CAPTURE(K);
      Mat a(ta ? K : M, ta ? M : K, 1, 21), b(tb ? N : K, tb ? K : N, 2, 22), c1(M, N, 0, 23), c2 = c1;
      GemmArgs g{ta, tb, M, N, K, 0.75f, a.data(), a.ld, b.data(), b.ld, 0.5f, c1.data(), c1.ld};
      k512.block(g, 0, M, 0, N);
      g.C = c2.data();
      k2.block(g, 0, M, 0, N);
      CHECK(std::memcmp(c1.v.data(), c2.v.data(), c1.v.size() * sizeof(float)) == 0);
    }
}
