#pragma once
// The shape of a tensor for an error message: "(2, 3)", or "undefined" for a tensor without storage.
#include <string>

#include "tensor/tensor.h"

namespace m23 {

inline std::string shape_str(const Tensor& t) {
  return t.defined() ? t.shape().str() : std::string("undefined");
}

}  // namespace m23
