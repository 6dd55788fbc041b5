#pragma once
// What every fuzz harness shares (fuzz/README.md). A harness is one libFuzzer entry point,
// LLVMFuzzerTestOneInput, that feeds its input to one of m23's parsers. The parser may refuse the
// input only with m23::Error (a clear message naming the source); anything else is a finding:
// another exception type (a library's raw exception, std::bad_alloc from an absurd size), a
// sanitizer report, or a parse that succeeds with values the parser promises not to return
// (M23_FUZZ_REQUIRE below: non-finite numbers, sizes that disagree).
//
// The same source builds two ways: with clang's -fsanitize=fuzzer (cmake --preset fuzz) as a fuzzer,
// and with fuzz/replay_main.cpp as a plain program that runs each file of a directory once: ctest
// fuzz_replay_NAME runs the committed corpus and every crasher found (fuzz/regressions/NAME) in the
// ordinary and sanitizer builds, so that a finding, once fixed, stays fixed without clang.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/error.h"

namespace m23::fuzz {

// A broken promise of a parser that accepted its input: says which and aborts (a finding).
[[noreturn]] inline void broken(const char* what, const char* file, int line) {
  std::fprintf(stderr, "fuzz: %s:%d: accepted input broke a promise: %s\n", file, line, what);
  std::abort();
}

// The input split into `n` parts at the separator line "\n%%%%\n" (the first n-1 separators; the
// last part keeps any later ones). Fewer separators give fewer parts (missing ones empty).
inline std::vector<std::string> parts(const uint8_t* data, size_t size, size_t n) {
  static constexpr std::string_view kSep = "\n%%%%\n";
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> out;
  size_t pos = 0;
  while (out.size() + 1 < n) {
    const size_t at = all.find(kSep, pos);
    if (at == std::string_view::npos) break;
    out.emplace_back(all.substr(pos, at - pos));
    pos = at + kSep.size();
  }
  out.emplace_back(all.substr(pos));
  out.resize(n);
  return out;
}

}  // namespace m23::fuzz

#define M23_FUZZ_REQUIRE(cond)                                   \
  do {                                                           \
    if (!(cond)) ::m23::fuzz::broken(#cond, __FILE__, __LINE__); \
  } while (0)

// Defines the entry point around `body` (which sees `data` and `size`): m23::Error is a clean refusal.
#define M23_FUZZ_TARGET(body)                                               \
  extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) { \
    try {                                                                   \
      body                                                                  \
    } catch (const ::m23::Error&) {                                         \
    }                                                                       \
    return 0;                                                               \
  }
