#pragma once
// The caching allocator behind every tensor buffer.
//
// Why: on these machines every first touch of a 4 KiB page costs ~8 us, and glibc hands large
// blocks back to the kernel on free, so a framework that allocates per step page-faults millions
// of times. m23 keeps freed blocks in size-binned free lists and reuses them: after the first
// training or sampling step, a step allocates nothing from the OS. Blocks of >= 1 MiB are mapped
// 2 MiB-aligned with MADV_HUGEPAGE so that the first touch faults a huge page, not 512 small ones;
// they are sized in 64 KiB steps (a tail under 2 MiB stays in small pages, so an activation of
// 12.3 MiB is resident as 12.3 MiB, not as 14), and a request takes the smallest cached block that
// fits it within 1/8 of slack, so that slightly varying shapes still reuse blocks.
//
// All blocks are 64-byte aligned. Thread-safe. M23_ALLOC_CACHE=0 (or a sanitizer build) turns the
// cache off so that AddressSanitizer sees every use-after-free.
#include <cstddef>
#include <cstdint>

namespace m23::memory {

inline constexpr size_t kAlignment = 64;

// Returns at least `nbytes` bytes, 64-byte aligned (never null; throws m23::Error when out of memory).
void* allocate(size_t nbytes);
// Returns a block from allocate(); `nbytes` must be the size it was asked for.
void deallocate(void* p, size_t nbytes);

struct Stats {
  size_t in_use = 0;       // bytes handed out and not yet returned (whole blocks)
  size_t peak_in_use = 0;  // high-water mark of in_use since the last reset_peak()
  size_t cached = 0;       // bytes held in free lists
  uint64_t os_allocs = 0;  // blocks obtained from the OS (cache misses)
  uint64_t hits = 0;       // allocations served from the cache
};
Stats stats();
void reset_peak();
// Returns every cached block to the OS.
void empty_cache();
bool caching_enabled();

// Process-wide counters read from getrusage: minor page faults and peak resident set size.
struct ProcessStats {
  uint64_t minor_faults = 0;
  uint64_t major_faults = 0;
  double peak_rss_mib = 0;
};
ProcessStats process_stats();

}  // namespace m23::memory
