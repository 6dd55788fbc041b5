#pragma once
// Helpers shared by the nn core tests (test_nn_*.cpp): fixtures from tests/fixtures/nn (made by
// gen_nn_fixtures.py), closeness checks, and error-message checks (CHECK_ERROR, tests/test_util.h).
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "tensor/error.h"
#include "tensor/tensor.h"
#include "tests/check_close.h"
#include "tests/fixture.h"
#include "tests/test_util.h"

namespace m23::testing {

// Tensor `key` of the nn fixture case `c` (tests/fixtures/nn/<c>.safetensors).
inline Tensor fixture(const std::string& c, const std::string& key) { return Fixture("nn", c)(key); }

inline std::vector<int64_t> fixture_int(const std::string& c, const std::string& key) {
  return Fixture("nn", c).ints(key);
}

}  // namespace m23::testing
