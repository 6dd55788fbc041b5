// How long reading a PyTorch file takes and how much memory it needs (tensor/io_torch.h), in a
// fresh process so that the peak resident size is the reader's:
//   build/release/benchmarks/bench_torch_load FILE [--select KEY] [--skip GLOBAL]...
// prints one JSON line: seconds (wall, best of --reps reads; the first read is reported too, it
// includes the page cache's cold misses when the file was not read before), the tensors' bytes, and
// the process's peak RSS growth over the reads (getrusage ru_maxrss minus the resident size before).
// benchmarks/torch_load.sh runs it beside torch.load on the same file (benchmarks/RESULTS.md).
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>

#include "tensor/error.h"
#include "tensor/io_torch.h"

namespace {

long rss_kb() {  // current resident size, from /proc/self/statm
  std::ifstream f("/proc/self/statm");
  long pages = 0, resident = 0;
  f >> pages >> resident;
  return resident * 4;
}

long peak_kb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0) {
    std::puts("usage: bench_torch_load FILE [--select KEY] [--skip GLOBAL]... [--reps N]");
    return argc < 2 ? 2 : 0;
  }
  m23::TorchReadOptions opt;
  int reps = 3;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--select")
      opt.select = argv[i + 1];
    else if (a == "--skip")
      opt.skip.push_back(argv[i + 1]);
    else if (a == "--reps")
      reps = std::max(1, std::atoi(argv[i + 1]));
    else {
      std::fprintf(stderr, "bench_torch_load: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  try {
    const long before = rss_kb();
    double best = 1e30, first = 0;
    size_t bytes = 0, tensors = 0;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      const m23::TorchFile f = m23::read_torch(argv[1], opt);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (r == 0) first = s;
      best = std::min(best, s);
      bytes = 0;
      for (const auto& t : f.tensors) bytes += t.second.nbytes();
      tensors = f.tensors.size();
    }
    const long peak = peak_kb();
    std::printf(
        "{\"file\": \"%s\", \"tensors\": %zu, \"tensor_mb\": %.1f, \"first_s\": %.4f, \"best_s\": %.4f, "
        "\"reps\": %d, \"peak_rss_growth_mb\": %.1f, \"peak_over_tensors\": %.2f}\n",
        argv[1], tensors, bytes / 1e6, first, best, reps, (peak - before) / 1024.0,
        (peak - before) * 1024.0 / static_cast<double>(bytes ? bytes : 1));
  } catch (const m23::Error& e) {
    std::fprintf(stderr, "bench_torch_load: %s\n", e.what());
    return 1;
  }
  return 0;
}
