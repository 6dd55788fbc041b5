#pragma once
// The machine's fp32 FMA peak, measured: independent FMA chains of cpu_isa()'s width (AVX-512,
// or AVX2 with M23_ISA=avx2 or on a CPU without AVX-512) on T threads. It is the
// ceiling the GEMM kernels are judged against (benchmarks/RESULTS.md). m23-bench runs it as the case
// "fma_peak".
#include <cstdint>

namespace m23::bench {

// What fma_burst() runs on: "avx512", "avx2" (no AVX-512 on this CPU, or M23_ISA=avx2) or "none".
const char* fma_peak_isa();

// Runs `iters` iterations of kFmaChains independent FMA chains on each of `threads` OpenMP threads
// and returns the fp32 flops done (2 per lane per FMA), for the caller to divide by its wall time.
// Throws m23::Error if the CPU has no FMA.
double fma_burst(int threads, int64_t iters);

}  // namespace m23::bench
