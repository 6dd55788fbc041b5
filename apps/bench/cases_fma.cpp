// The case "fma_peak": the fp32 FMA peak of `--threads` cores (benchmarks/fma_peak.h), the ceiling
// the GEMM figures are read against. One repetition is ~20 ms of FMAs on every thread.
#include <cmath>
#include <string>

#include "apps/bench/bench.h"
#include "benchmarks/fma_peak.h"

namespace m23::bench {
namespace {

// 10^7 iterations x 16 chains x 16 lanes x 2 flops = 5.1 GFLOP per thread, ~22 ms at 3.6 GHz.
constexpr int64_t kIters = 10'000'000;

Result run_fma_peak(const Options& opt) {
  double flops = 0;
  Result r = time_reps(opt, [&] { flops = fma_burst(opt.threads, kIters); });
  r.impl = std::string("m23-") + fma_peak_isa();
  r.extra["gflops"] = std::round(flops / median(r.ms) / 1e6 * 10.0) / 10.0;
  return r;
}

const Registrar kFmaPeak("fma_peak", "fma_peak", run_fma_peak);

}  // namespace
}  // namespace m23::bench
