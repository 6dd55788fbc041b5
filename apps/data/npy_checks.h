#pragma once
// Input checks shared by m23-data's subcommands: one m23::Error naming the command, the file and
// what is wrong, raised before anything is written.
#include <cmath>
#include <initializer_list>
#include <string>

#include "tensor/error.h"
#include "tensor/tensor.h"

namespace m23::data_cli {

// `t` must have the given dims; -1 matches any extent. `what` names the array ("joints").
inline void require_shape(const Tensor& t, const std::string& file, const char* cmd, const char* what,
                          std::initializer_list<int64_t> dims) {
  bool ok = t.ndim() == static_cast<int>(dims.size());
  int d = 0;
  std::string want = "(";
  for (int64_t e : dims) {
    if (ok && e >= 0 && t.size(d) != e) ok = false;
    want += (d ? ", " : "") + (e >= 0 ? std::to_string(e) : std::string(d == 0 ? "F" : "N"));
    ++d;
  }
  want += ")";
  M23_CHECK(ok, "{}: {}: expected {} of shape {}, got {}", cmd, file, what, want, t.shape());
}

// Every value finite; otherwise the error gives the first bad element's index ([frame, joint,
// coordinate] for joints) and value.
inline void require_finite(const Tensor& t, const std::string& file, const char* cmd) {
  const Tensor c = t.contiguous();
  const float* p = c.data();
  for (int64_t i = 0; i < c.numel(); ++i) {
    if (std::isfinite(p[i])) continue;
    std::string at;
    int64_t rest = i;
    for (int d = c.ndim() - 1; d >= 0; --d) {
      at = std::to_string(rest % c.size(d)) + (at.empty() ? "" : ", ") + at;
      rest /= c.size(d);
    }
    throw Error(fmt::format("{}: {}: value {} at index [{}] of an array of shape {} is not finite", cmd, file,
                            p[i], at, c.shape()));
  }
}

}  // namespace m23::data_cli
