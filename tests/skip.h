#pragma once
// A test that cannot run here (../shared/data, a fixture or a tool's package is missing) says
// "skipped: WHY" and passes: outside this team that is right. Under M23_REQUIRE_DATA=1 (.ci/run
// sets it) the skip is a failure instead, so that in CI a broken path cannot hide as an absent one.
#include <doctest/doctest.h>

#include <cstdlib>
#include <string>

namespace m23::testing {

inline bool data_required() {
  const char* e = std::getenv("M23_REQUIRE_DATA");
  return e != nullptr && std::string(e) == "1";
}

// Call, then return from the test case.
inline void skip(const std::string& why) {
  if (data_required())
    FAIL_CHECK("M23_REQUIRE_DATA=1, but " << why);
  else
    MESSAGE("skipped: " << why);
}

}  // namespace m23::testing
