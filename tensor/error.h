#pragma once
// Errors: every failure is an m23::Error whose message says what was wrong and where (op, file,
// key, shape). apps/ catch it and exit non-zero with one line.
#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace m23 {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace m23

// M23_CHECK(cond, "fmt {}", args...): throw m23::Error with the formatted message if !cond.
#define M23_CHECK(cond, ...)                                     \
  do {                                                           \
    if (!(cond)) throw ::m23::Error(::fmt::format(__VA_ARGS__)); \
  } while (0)
