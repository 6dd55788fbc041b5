#pragma once
// m23-bench's case registry and timing harness.
//
// A case is {group, name, run}: run sets its inputs up, times the work with time_reps() and returns
// the Result that main prints as one JSON line, in the format of ../shared/peer/torch_m23.py:
//   {"case", "ms_med", "ms_min", "ms_max", "reps", "threads", "impl", <extras>,
//    "peak_rss_mib", "faults_per_rep"}
// so that the two outputs compare line by line (benchmarks/compare_peer.sh).
//
// Cases register themselves from their own file (cases_gemm.cpp, ...) with a static Registrar; the
// files are compiled into the m23-bench executable itself (not a static library), so the
// registrars always run. A new area adds one cases_*.cpp and one line in apps/CMakeLists.txt.
#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace m23::bench {

struct Options {
  int reps = 7;
  int warmup = 2;
  int threads = 2;
};

struct Result {
  std::vector<double> ms;        // wall time of each timed repetition
  std::string impl;              // e.g. "m23-avx512"
  nlohmann::ordered_json extra;  // case-specific fields ("gflops", ...), printed after "impl"
  double faults_per_rep = 0;     // minor page faults per timed repetition
  double peak_rss_mib = 0;       // process peak resident set size after the case
};

using RunFn = std::function<Result(const Options&)>;

struct Case {
  std::string group;  // what --cases accepts for a set of cases, like the peer's "gemm"
  std::string name;   // the peer's case name where the peer has the case
  RunFn run;
};

// Every registered case, in registration order (file by file, in link order).
std::vector<Case>& registry();

struct Registrar {
  Registrar(std::string group, std::string name, RunFn run);
};

// Runs fn `warmup` times untimed, then `reps` times, each timed with steady_clock; fills ms,
// faults_per_rep and peak_rss_mib of the returned Result.
Result time_reps(const Options& opt, const std::function<void()>& fn);

// The median as Python's statistics.median computes it (mean of the middle two for even counts).
double median(std::vector<double> v);

// "m23-" + the GEMM kernel in use: the impl of every case that runs m23 code.
std::string default_impl();

// The JSON line for one case (Python json.dumps separators: ", " and ": ").
std::string format_record(const std::string& case_name, const Result& r, int threads);

// fp32 buffer from m23's caching allocator (64-byte aligned, huge pages when large), filled with
// deterministic standard-normal values, so that m23-bench needs nothing from the tensor layer.
class Buffer {
 public:
  explicit Buffer(size_t n);
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer();
  float* data() { return data_; }
  size_t size() const { return n_; }
  void fill_normal(uint64_t seed);

 private:
  float* data_ = nullptr;
  size_t n_ = 0;
};

}  // namespace m23::bench
