#include "tensor/threads.h"

#include <omp.h>

#include <cstdlib>

#include "tensor/error.h"

namespace m23 {
namespace {

int initial_threads() {
  if (const char* e = std::getenv("M23_THREADS")) {
    char* end = nullptr;
    const long n = std::strtol(e, &end, 10);
    M23_CHECK(end != e && *end == '\0' && n >= 1 && n <= 1024,
              "M23_THREADS='{}': expected an integer in [1, 1024]", e);
    omp_set_num_threads(static_cast<int>(n));
    return static_cast<int>(n);
  }
  return omp_get_max_threads();
}

int& current() {
  static int n = initial_threads();
  return n;
}

}  // namespace

int num_threads() { return current(); }

void set_num_threads(int n) {
  M23_CHECK(n >= 1 && n <= 1024, "thread count {}: expected an integer in [1, 1024]", n);
  current() = n;
  omp_set_num_threads(n);
}

}  // namespace m23
