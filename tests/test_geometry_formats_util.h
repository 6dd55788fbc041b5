#pragma once
// Helpers of the geometry format tests: the shared data folder (optional), point comparisons.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "tensor/tensor.h"
#include "tests/skip.h"
#include "tests/test_io_util.h"

namespace m23::testing {

// ../shared/data/<sub>, or an empty path (with a MESSAGE "skipped: ...") when it is absent.
inline std::filesystem::path shared_data(const std::string& sub) {
  const std::filesystem::path p = std::filesystem::path(M23_SHARED_DIR) / "data" / sub;
  if (!std::filesystem::exists(p)) {
    m23::testing::skip(p.string() + " is absent");
    return {};
  }
  return p;
}

// Point (f, j) of an (F, J, 3) tensor.
inline std::array<double, 3> point(const m23::Tensor& t, int64_t f, int64_t j) {
  return {t.at({f, j, 0}), t.at({f, j, 1}), t.at({f, j, 2})};
}

inline double distance(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                   (a[2] - b[2]) * (a[2] - b[2]));
}

}  // namespace m23::testing
