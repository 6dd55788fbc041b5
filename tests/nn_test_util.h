#pragma once
// Helpers shared by the nn core tests (test_nn_*.cpp): fixtures from tests/fixtures/nn (made by
// gen_nn_fixtures.py), closeness checks, and error-message checks.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "tensor/error.h"
#include "tensor/tensor.h"
#include "tests/check_close.h"
#include "tests/fixture.h"

namespace m23_nn_test {

// Tensor `key` of the nn fixture case `c` (tests/fixtures/nn/<c>.safetensors).
inline m23::Tensor fixture(const std::string& c, const std::string& key) {
  return m23::testing::Fixture("nn", c)(key);
}

inline std::vector<int64_t> fixture_int(const std::string& c, const std::string& key) {
  return m23::testing::Fixture("nn", c).ints(key);
}

// |got - want| <= atol + rtol * |want| elementwise (tests/check_close.h).
inline void expect_close(const m23::Tensor& got, const m23::Tensor& want, const std::string& what,
                         double atol = 1e-6, double rtol = 1e-5) {
  m23::testing::expect_close(got, want, what, atol, rtol);
}

inline bool equal(const m23::Tensor& a, const m23::Tensor& b) {
  return a.shape() == b.shape() && a.to_vector() == b.to_vector();
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const m23::Error& e) {
    return e.what();
  }
  return "<no m23::Error thrown>";
}

}  // namespace m23_nn_test

// The m23::Error message of `expr` must contain each of the given strings.
#define CHECK_NN_ERROR(expr, ...)                                                                \
  do {                                                                                           \
    const std::string msg_ = ::m23_nn_test::error_of([&] { (void)(expr); });                     \
    INFO("error message: ", msg_);                                                               \
    for (const std::string& part_ : {__VA_ARGS__}) CHECK(msg_.find(part_) != std::string::npos); \
  } while (0)
