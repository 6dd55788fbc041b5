// FMA peak: each thread runs independent chains acc = acc * x + y, so that the loop is bound by
// FMA throughput, not latency. Zen 4/5 and Intel's cores have 2 FMA pipes with 4-cycle latency (8
// FMAs in flight per core). AVX-512: 16 chains (of 32 zmm registers) cover that twice over. AVX2:
// 12 chains, because the chains and the two constants must all stay in the 16 ymm registers (16
// chains + x + y spilled to the stack, and the case measured the spills: 94 GFLOP/s on a machine
// where OpenBLAS's GEMM ran at 155).
// The AVX-512 and AVX2 bodies carry target attributes so that the file needs no -march flag; the
// ISA is cpu_isa()'s (M23_ISA=avx2 measures the AVX2 peak on an AVX-512 machine).
#include "benchmarks/fma_peak.h"

#include <immintrin.h>
#include <omp.h>

#include "tensor/cpu.h"
#include "tensor/error.h"

namespace m23::bench {
namespace {

constexpr int kFmaChains = 16;      // AVX-512
constexpr int kFmaChainsAvx2 = 12;  // AVX2

// x < 1 and a tiny y keep every chain at a normal, bounded value (no denormals, no infinities).
__attribute__((target("avx512f"))) float burst_avx512(int64_t iters) {
  __m512 acc[kFmaChains];
  for (int c = 0; c < kFmaChains; ++c) acc[c] = _mm512_set1_ps(1.0f + 0.001f * static_cast<float>(c));
  const __m512 x = _mm512_set1_ps(0.9999999f), y = _mm512_set1_ps(1e-7f);
  for (int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 16
    for (int c = 0; c < kFmaChains; ++c) acc[c] = _mm512_fmadd_ps(acc[c], x, y);
  }
  __m512 s = acc[0];
  for (int c = 1; c < kFmaChains; ++c) s = _mm512_add_ps(s, acc[c]);
  alignas(64) float v[16];  // not _mm512_reduce_add_ps: GCC 12's trips -Wuninitialized (PR 105593)
  _mm512_store_ps(v, s);
  float sum = 0.0f;
  for (float lane : v) sum += lane;
  return sum;
}

__attribute__((target("avx2,fma"))) float burst_avx2(int64_t iters) {
  __m256 acc[kFmaChainsAvx2];
  for (int c = 0; c < kFmaChainsAvx2; ++c) acc[c] = _mm256_set1_ps(1.0f + 0.001f * static_cast<float>(c));
  const __m256 x = _mm256_set1_ps(0.9999999f), y = _mm256_set1_ps(1e-7f);
  for (int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 12
    for (int c = 0; c < kFmaChainsAvx2; ++c) acc[c] = _mm256_fmadd_ps(acc[c], x, y);
  }
  __m256 s = acc[0];
  for (int c = 1; c < kFmaChainsAvx2; ++c) s = _mm256_add_ps(s, acc[c]);
  alignas(32) float v[8];
  _mm256_store_ps(v, s);
  return v[0] + v[1] + v[2] + v[3] + v[4] + v[5] + v[6] + v[7];
}

volatile float g_sink = 0.0f;  // keeps the chains' results alive

}  // namespace

const char* fma_peak_isa() {
  if (cpu_isa() == Isa::kGeneric) return "none";
  return isa_name(cpu_isa());
}

double fma_burst(int threads, int64_t iters) {
  M23_CHECK(threads >= 1 && iters >= 0, "fma_burst: threads={} iters={}: expected threads >= 1, iters >= 0",
            threads, iters);
  const bool avx512 = cpu_isa() == Isa::kAvx512;
  const int lanes = avx512 ? 16 : 8, chains = avx512 ? kFmaChains : kFmaChainsAvx2;
  M23_CHECK(avx512 || cpu_isa() == Isa::kAvx2,
            "fma_peak: this CPU has neither AVX-512 nor AVX2+FMA (or M23_ISA=generic)");
#pragma omp parallel num_threads(threads)
  {
    const float r = avx512 ? burst_avx512(iters) : burst_avx2(iters);
    g_sink = g_sink + r;
  }
  return 2.0 * lanes * chains * static_cast<double>(iters) * threads;
}

}  // namespace m23::bench
