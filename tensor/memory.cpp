#include "tensor/memory.h"

#include <sys/mman.h>
#include <sys/resource.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "tensor/error.h"

namespace m23::memory {
namespace {

constexpr size_t kHuge = size_t{2} << 20;           // 2 MiB: one transparent huge page
constexpr size_t kLargeBlock = size_t{1} << 20;     // from here on: mmap, huge-page aligned
constexpr size_t kLargeGranule = size_t{64} << 10;  // large blocks are 64 KiB multiples

// Bin size for a request: 64-byte multiples up to 512 B, then 8 bins per power of two (<= 12.5%
// slack) below 1 MiB; large blocks are the request rounded up to 64 KiB (< 6.25% slack at 1 MiB,
// 0.5% at 12 MiB: the whole huge pages of the old bins wasted 14% on a 12.3 MiB activation).
size_t bin_size(size_t n) {
  if (n == 0) n = 1;
  if (n <= 512) return (n + 63) / 64 * 64;
  if (n >= kLargeBlock) return (n + kLargeGranule - 1) / kLargeGranule * kLargeGranule;
  size_t p = size_t{1} << (63 - __builtin_clzll(n));
  size_t step = p / 8;
  return (n + step - 1) / step * step;
}

// A cached large block may serve a request up to 1/8 smaller than itself (best fit), so that
// shapes that vary a little from step to step (masked key counts, clip lengths) still hit. Not
// more: a 1 MiB gradient taking a cached 3 MiB block leaves the next 3 MiB request to the OS, and
// the cache grows step after step.
size_t large_fit_limit(size_t bin) { return bin + bin / 8; }

void* os_alloc(size_t bin) {
  if (bin < kLargeBlock) return std::aligned_alloc(kAlignment, bin);
  // Over-map by one huge page, then trim head and tail so the block starts on a 2 MiB boundary.
  // The 2 MiB-aligned part of the block is backed by huge pages; a tail shorter than one stays in
  // 4 KiB pages, so only what is touched is resident.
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
  std::unordered_map<size_t, std::vector<void*>> free_lists;  // small blocks, by bin
  std::multimap<size_t, void*> large_free;                    // large blocks, by size (best fit)
  std::unordered_map<void*, size_t> large_in_use;             // large block -> its size
  Stats st;
  bool caching = env_cache_enabled();

  void release_all_locked() {
    for (auto& [bin, list] : free_lists)
      for (void* p : list) os_free(p, bin);
    free_lists.clear();
    for (auto& [size, p] : large_free) os_free(p, size);
    large_free.clear();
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
  const bool large = bin >= kLargeBlock;
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  void* p = nullptr;
  size_t size = bin;  // of the block handed out
  if (large) {
    if (auto it = P.large_free.lower_bound(bin);
        it != P.large_free.end() && it->first <= large_fit_limit(bin)) {
      size = it->first;
      p = it->second;
      P.large_free.erase(it);
    }
  } else if (auto it = P.free_lists.find(bin); it != P.free_lists.end() && !it->second.empty()) {
    p = it->second.back();
    it->second.pop_back();
  }
  if (p) {
    P.st.cached -= size;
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
  if (large) P.large_in_use[p] = size;
  P.st.in_use += size;
  if (P.st.in_use > P.st.peak_in_use) P.st.peak_in_use = P.st.in_use;
  return p;
}

void deallocate(void* p, size_t nbytes) {
  if (!p) return;
  size_t size = bin_size(nbytes);
  Pool& P = pool();
  std::lock_guard<std::mutex> lock(P.mu);
  const bool large = size >= kLargeBlock;
  if (large) {
    const auto it = P.large_in_use.find(p);
    M23_CHECK(it != P.large_in_use.end(), "deallocate: {} is not a live block of {} bytes", p, nbytes);
    size = it->second;
    P.large_in_use.erase(it);
  }
  P.st.in_use -= size;
  if (P.caching) {
    if (large)
      P.large_free.emplace(size, p);
    else
      P.free_lists[size].push_back(p);
    P.st.cached += size;
  } else {
    os_free(p, size);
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
