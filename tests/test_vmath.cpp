// The vectorisable math of tensor/kernels/vmath.h against double-precision libm.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "tensor/kernels/vmath.h"

using namespace m23::vmath;

namespace {
// Distance in units in the last place between two finite floats of the same sign region.
double ulps(float got, double want) {
  const float w = static_cast<float>(want);
  if (got == w) return 0;
  const double ulp = std::fabs(std::nextafter(w, std::numeric_limits<float>::infinity()) - w);
  return std::fabs(static_cast<double>(got) - want) / (ulp > 0 ? ulp : 1e-45);
}

// f is a lambda, not a function pointer: the vmath functions are always_inline, which GCC cannot
// honour through a pointer (an error at -O1, the asan build).
template <class F, class G>
double max_ulps(F f, G ref, double lo, double hi, int n) {
  double worst = 0;
  for (int i = 0; i <= n; ++i) {
    const float x = static_cast<float>(lo + (hi - lo) * i / n);
    const double want = ref(static_cast<double>(x));
    if (std::fabs(want) < 1e-37) continue;  // below the normal range
    worst = std::max(worst, ulps(f(x), want));
  }
  return worst;
}
}  // namespace

TEST_CASE("vexp: <= 2 ulp, limits, NaN") {
  CHECK(max_ulps([](float x) { return vexp(x); }, [](double x) { return std::exp(x); }, -87.0, 88.0,
                 400000) <= 2.0);
  CHECK(max_ulps([](float x) { return vexp(x); }, [](double x) { return std::exp(x); }, -1.0, 1.0, 200000) <=
        2.0);
  CHECK(vexp(0.0f) == 1.0f);
  CHECK(vexp(-100.0f) == 0.0f);
  CHECK(std::isinf(vexp(100.0f)));
  CHECK(vexp(-INFINITY) == 0.0f);
  CHECK(std::isinf(vexp(INFINITY)));
  CHECK(std::isnan(vexp(NAN)));
}

TEST_CASE("verf: <= 6e-7 absolute; gelu and its derivative") {
  double worst = 0;
  for (int i = 0; i <= 200000; ++i) {
    const float x = static_cast<float>(-6.0 + 12.0 * i / 200000);
    worst = std::max(worst, std::fabs(verf(x) - std::erf(static_cast<double>(x))));
  }
  CHECK(worst <= 6e-7);  // 5.26e-7 in the asan build: -O1 contracts the polynomial differently
  double wg = 0, wd = 0;
  for (int i = 0; i <= 100000; ++i) {
    const double x = -8.0 + 16.0 * i / 100000;
    const double phi = 0.5 * (1 + std::erf(x / std::sqrt(2.0)));
    const double g = x * phi, d = phi + x * std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI);
    wg = std::max(wg, std::fabs(vgelu(static_cast<float>(x)) - g) / std::max(1.0, std::fabs(g)));
    wd = std::max(wd, std::fabs(vgelu_grad(static_cast<float>(x)) - d));
  }
  CHECK(wg <= 1e-6);
  CHECK(wd <= 1e-6);
}

TEST_CASE("vtanh and vsigmoid") {
  CHECK(max_ulps([](float x) { return vtanh(x); }, [](double x) { return std::tanh(x); }, -10.0, 10.0,
                 400000) <= 3.0);
  CHECK(max_ulps([](float x) { return vtanh(x); }, [](double x) { return std::tanh(x); }, -1e-3, 1e-3,
                 10000) <= 3.0);
  CHECK(vtanh(30.0f) == 1.0f);
  CHECK(vtanh(-30.0f) == -1.0f);
  CHECK(max_ulps([](float x) { return vsigmoid(x); }, [](double x) { return 1.0 / (1.0 + std::exp(-x)); },
                 -80.0, 30.0, 400000) <= 3.0);
}
