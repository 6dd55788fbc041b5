#pragma once
// Helpers every test may use (namespace m23::testing, like the rest of tests/*.h): a file's bytes,
// a temporary directory, the message of an m23::Error, exact and max-difference comparison of
// tensors, and CHECK_ERROR.
#include <doctest/doctest.h>

#include <filesystem>
#include <initializer_list>
#include <string>
#include <vector>

#include "tensor/error.h"
#include "tensor/tensor.h"

namespace m23::testing {

// The whole content of a file ("" if it cannot be read).
std::string slurp(const std::filesystem::path& p);

// A fresh directory under the system's temporary directory, removed with its content at scope exit.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }
  const std::filesystem::path& path() const { return path_; }
  // Names of the files in the directory, sorted (to spot leftover temporary files).
  std::vector<std::string> files() const;

 private:
  std::filesystem::path path_;
};

// The message of the m23::Error that f throws, or kNoError if it throws none.
inline constexpr const char* kNoError = "<no m23::Error thrown>";
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return kNoError;
}

// The same shape and bit-identical values.
inline bool same_values(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() && a.to_vector() == b.to_vector();
}

// max |a - b| over all elements of two tensors of the same shape (REQUIRE).
double max_abs_diff(const Tensor& a, const Tensor& b);

}  // namespace m23::testing

// The m23::Error message of `expr` must contain each of the given strings (typically the file or
// buffer it names, and the problem); one CHECK per string.
#define CHECK_ERROR(expr, ...)                                                       \
  do {                                                                               \
    const std::string msg_ = ::m23::testing::error_of([&] { (void)(expr); });        \
    INFO("error message: ", msg_);                                                   \
    for (const std::string& part_ : std::initializer_list<std::string>{__VA_ARGS__}) \
      CHECK(msg_.find(part_) != std::string::npos);                                  \
  } while (0)
