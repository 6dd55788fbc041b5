#include "tensor/memory.h"

#include <sys/mman.h>
#include <sys/resource.h>

#include <cstdlib>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "tensor/error.h"

namespace m23::memory {
namespace {

constexpr size_t kHuge = size_t{2} << 20;        // 2 MiB: one transparent huge page
constexpr size_t kLargeBlock = size_t{1} << 20;  // from here on: mmap, huge-page aligned

// Bin size for a request: 64-byte multiples up to 512 B, then 8 bins per power of two (<= 12.5%
// slack), and whole huge pages for large blocks.
size_t bin_size(size_t n) {
  if (n == 0) n = 1;
  if (n <= 512) return (n + 63) / 64 * 64;
  size_t p = size_t{1} << (63 - __builtin_clzll(n));
  size_t step = p / 8;
  if (n >= kLargeBlock && step < kHuge) step = kHuge;
  return (n + step - 1) / step * step;
}

void* os_alloc(size_t bin) {
  if (bin < kLargeBlock) return std::aligned_alloc(kAlignment, bin);
  // Over-map by one huge page, then trim head and tail so the block starts on a 2 MiB boundary.
  const size_t len = bin + kHuge;
  void* raw = mmap(nullptr, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) return nullptr;
  const uintptr_t start = reinterpret_cast<uintptr_t>(raw);
  const uintptr_t aligned = (start + kHuge - 1) & ~(kHuge - 1);
  if (aligned > start) munmap(raw, aligned - start);
  const uintptr_t end = start + len, used_end = aligned + bin;
  if (end > used_end) munmap(reinterpret_cast<void*>(used_end), end - used_end);
  void* p = reinterpret_cast<void*>(aligned);
  madvise(p, bin, MADV_HUGEPAGE);
  return p;
}

void os_free(void* p, size_t bin) {
  if (bin < kLargeBlock)
    std::free(p);
  else
    munmap(p, bin);
}

bool env_cache_enabled() {
#if defined(M23_ALLOCATOR_NOCACHE)
  return false;
#else
  const char* e = std::getenv("M23_ALLOC_CACHE");
  return !(e && e[0] == '0');
#endif
}

struct Pool {
  std::mutex mu;
  std::unordered_map<size_t, std::vector<void*>> free_lists;
  Stats st;
  bool caching = env_cache_enabled();

  void release_all_locked() {
    for (auto& [bin, list] : free_lists)
      for (void* p : list) os_free(p, bin);
    free_lists.clear();
    st.cached = 0;
  }
  ~Pool() { release_all_locked(); }
};

Pool& pool() {
  static Pool* p = new Pool();  // leaked on purpose: tensors in static storage may outlive main()
  return *p;
}

}  // namespace

void* allocate(size_t nbytes) {
  const size_t bin = bin_size(nbytes);
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  void* p = nullptr;
  if (auto it = P.free_lists.find(bin); it != P.free_lists.end() && !it->second.empty()) {
    p = it->second.back();
    it->second.pop_back();
    P.st.cached -= bin;
    ++P.st.hits;
  } else {
    p = os_alloc(bin);
    if (!p) {  // the cache may hold what we need in other bins
      P.release_all_locked();
      p = os_alloc(bin);
    }
    M23_CHECK(p != nullptr, "out of memory: could not allocate {:.1f} MiB ({:.1f} MiB in use)",
              bin / 1048576.0, P.st.in_use / 1048576.0);
    ++P.st.os_allocs;
  }
  P.st.in_use += bin;
  if (P.st.in_use > P.st.peak_in_use) P.st.peak_in_use = P.st.in_use;
  return p;
}

void deallocate(void* p, size_t nbytes) {
  if (!p) return;
  const size_t bin = bin_size(nbytes);
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  P.st.in_use -= bin;
  if (P.caching) {
    P.free_lists[bin].push_back(p);
    P.st.cached += bin;
  } else {
    os_free(p, bin);
  }
}

Stats stats() {
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  return P.st;
}

void reset_peak() {
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  P.st.peak_in_use = P.st.in_use;
}

void empty_cache() {
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  P.release_all_locked();
}

bool caching_enabled() { return pool().caching; }

ProcessStats process_stats() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  ProcessStats s;
  s.minor_faults = static_cast<uint64_t>(ru.ru_minflt);
  s.major_faults = static_cast<uint64_t>(ru.ru_majflt);
  s.peak_rss_mib = static_cast<double>(ru.ru_maxrss) / 1024.0;
  return s;
}

}  // namespace m23::memory
