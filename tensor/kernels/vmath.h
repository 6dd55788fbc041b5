#pragma once
// Branch-free fp32 exp / erf / tanh / sigmoid that GCC vectorises inside `#pragma omp simd` loops
// (glibc's expf/erff are scalar calls, which keep a loop scalar: GELU over a 6304 x 1024
// activation took ~30 ms per direction on 2 threads that way).
//
// Accuracy (tested in tests/test_vmath.cpp against the double-precision libm functions):
//   vexp      <= 2 ulp over [-87, 88]; 0 below -87.3, +inf above 88.7, NaN propagates
//   verf      <= 6e-7 absolute (Abramowitz & Stegun 7.1.26 with an accurate exp: the same scheme
//             and accuracy as PyTorch's vectorised erf) — used inside GELU, where it is added to 1
//   vtanh     <= 3 ulp; an odd polynomial below |x| = 0.625 keeps small inputs accurate
//   vsigmoid  <= 3 ulp relative for x > -80
#include <bit>
#include <cstdint>

namespace m23::vmath {

// e^x: x = n ln2 + r with |r| <= ln2/2, e^r by a degree-6 polynomial (Cephes expf
// coefficients), 2^n put into the exponent bits.
[[gnu::always_inline]] inline float vexp(float x) {
  const float xc = x > 88.3762626647949f ? 88.3762626647949f : (x < -88.0f ? -88.0f : x);
  // Round to nearest with the 1.5 * 2^23 trick (vectorises; __builtin_roundevenf does not in GCC 12).
  const float n = (xc * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
  float r = xc - n * 0.693359375f;  // ln2 split in two for an exact product with n
  r = r - n * -2.12194440e-4f;
  const float z = r * r;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * z + r + 1.0f;
  // 2^n for n in [-127, 128]: build as two halves so that n = 128 and n = -127 do not overflow.
  const int32_t ni = static_cast<int32_t>(n);
  const int32_t h = ni >> 1;
  const float s1 = std::bit_cast<float>((h + 127) << 23);
  const float s2 = std::bit_cast<float>((ni - h + 127) << 23);
  float y = p * s1 * s2;
  y = x > 88.7228391f ? __builtin_inff() : y;
  y = x < -87.3365447f ? 0.0f : y;
  return x != x ? x : y;
}

// erf(x), |error| <= 6e-7 (5.3e-7 seen where the compiler contracts differently, as at -O1).
[[gnu::always_inline]] inline float verf(float x) {
  const float ax = x < 0 ? -x : x;
  const float t = 1.0f / (1.0f + 0.3275911f * ax);
  float p = 1.061405429f;
  p = p * t - 1.453152027f;
  p = p * t + 1.421413741f;
  p = p * t - 0.284496736f;
  p = p * t + 0.254829592f;
  const float r = 1.0f - p * t * vexp(-ax * ax);
  return x < 0 ? -r : r;
}

// tanh(x): Cephes tanhf's odd polynomial for |x| < 0.625, 1 - 2 / (e^2|x| + 1) beyond.
[[gnu::always_inline]] inline float vtanh(float x) {
  const float ax = x < 0 ? -x : x;
  const float z = x * x;
  float p = -5.70498872745e-3f;
  p = p * z + 2.06390887954e-2f;
  p = p * z - 5.37397155531e-2f;
  p = p * z + 1.33314422036e-1f;
  p = p * z - 3.33332819422e-1f;
  const float small = p * z * x + x;
  const float e = vexp(2.0f * (ax > 10.0f ? 10.0f : ax));  // tanh(10) rounds to 1 in fp32
  float big = 1.0f - 2.0f / (e + 1.0f);
  big = x < 0 ? -big : big;
  return ax < 0.625f ? small : big;
}

[[gnu::always_inline]] inline float vsigmoid(float x) { return 1.0f / (1.0f + vexp(-x)); }

inline constexpr float kInvSqrt2 = 0.70710678118654752f;
inline constexpr float kInvSqrt2Pi = 0.39894228040143268f;

// GELU, erf form (PyTorch's default): x * Phi(x).
[[gnu::always_inline]] inline float vgelu(float x) { return 0.5f * x * (1.0f + verf(x * kInvSqrt2)); }
// d/dx GELU = Phi(x) + x * phi(x).
[[gnu::always_inline]] inline float vgelu_grad(float x) {
  return 0.5f * (1.0f + verf(x * kInvSqrt2)) + x * kInvSqrt2Pi * vexp(-0.5f * x * x);
}

}  // namespace m23::vmath
