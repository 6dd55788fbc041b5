#pragma once
// Closeness of a tensor to a reference (PyTorch fixtures, naive kernels), shared by the tests.
#include <string>

#include "tensor/tensor.h"

namespace m23::testing {

// Elementwise |got - want| <= atol + rtol * |want|; a NaN or infinity in `got` fails. One doctest
// CHECK per call, whose message names `what`, the worst element and both values; shapes must match
// (REQUIRE).
void expect_close(const Tensor& got, const Tensor& want, const std::string& what, double atol = 1e-6,
                  double rtol = 1e-5);

}  // namespace m23::testing
