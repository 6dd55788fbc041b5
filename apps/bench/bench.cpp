#include "apps/bench/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <utility>

#include "tensor/error.h"
#include "tensor/kernels/gemm.h"
#include "tensor/memory.h"

namespace m23::bench {

std::vector<Case>& registry() {
  static std::vector<Case> cases;
  return cases;
}

Registrar::Registrar(std::string group, std::string name, RunFn run) {
  registry().push_back({std::move(group), std::move(name), std::move(run)});
}

Result time_reps(const Options& opt, const std::function<void()>& fn) {
  for (int i = 0; i < opt.warmup; ++i) fn();
  Result r;
  r.impl = default_impl();
  r.ms.reserve(static_cast<size_t>(opt.reps));
  const uint64_t faults0 = memory::process_stats().minor_faults;
  for (int i = 0; i < opt.reps; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    const auto t1 = std::chrono::steady_clock::now();
    r.ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  const memory::ProcessStats ps = memory::process_stats();
  r.faults_per_rep = opt.reps > 0 ? static_cast<double>(ps.minor_faults - faults0) / opt.reps : 0.0;
  r.peak_rss_mib = ps.peak_rss_mib;
  return r;
}

double median(std::vector<double> v) {
  M23_CHECK(!v.empty(), "median of no values");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string default_impl() { return std::string("m23-") + kernels::gemm_kernel_name(); }

namespace {

double round_to(double x, int decimals) {
  const double s = std::pow(10.0, decimals);
  return std::round(x * s) / s;
}

}  // namespace

std::string format_record(const std::string& case_name, const Result& r, int threads) {
  M23_CHECK(!r.ms.empty(), "case {}: no timed repetitions (--reps must be >= 1)", case_name);
  nlohmann::ordered_json j;
  j["case"] = case_name;
  j["ms_med"] = round_to(median(r.ms), 3);
  j["ms_min"] = round_to(*std::min_element(r.ms.begin(), r.ms.end()), 3);
  j["ms_max"] = round_to(*std::max_element(r.ms.begin(), r.ms.end()), 3);
  j["reps"] = r.ms.size();
  j["threads"] = threads;
  j["impl"] = r.impl;
  for (const auto& [k, v] : r.extra.items()) j[k] = v;
  j["peak_rss_mib"] = round_to(r.peak_rss_mib, 1);
  j["faults_per_rep"] = round_to(r.faults_per_rep, 1);
  std::string out = "{";
  bool first = true;
  for (const auto& [k, v] : j.items()) {
    if (!first) out += ", ";
    first = false;
    out += nlohmann::json(k).dump() + ": " + v.dump();
  }
  return out + "}";
}

Buffer::Buffer(size_t n) : data_(static_cast<float*>(memory::allocate(n * sizeof(float)))), n_(n) {}

Buffer::~Buffer() { memory::deallocate(data_, n_ * sizeof(float)); }

void Buffer::fill_normal(uint64_t seed) {
  // Box-Muller on a 64-bit LCG (Knuth's MMIX constants): portable and the same on every run.
  uint64_t s = seed * 0x9E3779B97F4A7C15ull + 1;
  auto uniform = [&s] {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    return (static_cast<double>(s >> 11) + 0.5) * (1.0 / 9007199254740992.0);  // (0, 1)
  };
  for (size_t i = 0; i < n_; i += 2) {
    const double r = std::sqrt(-2.0 * std::log(uniform())), t = 6.283185307179586 * uniform();
    data_[i] = static_cast<float>(r * std::cos(t));
    if (i + 1 < n_) data_[i + 1] = static_cast<float>(r * std::sin(t));
  }
}

}  // namespace m23::bench
