#include "check_close.h"

#include <doctest/doctest.h>

#include <cmath>
#include <vector>

namespace m23::testing {

void expect_close(const Tensor& got, const Tensor& want, const std::string& what, double atol, double rtol) {
  REQUIRE_MESSAGE(got.defined(), what, ": undefined");
  REQUIRE_MESSAGE(want.defined(), what, ": reference undefined");
  REQUIRE_MESSAGE(got.shape() == want.shape(), what, ": shape ", got.shape().str(), " vs ",
                  want.shape().str());
  const std::vector<float> g = got.to_vector(), w = want.to_vector();
  double worst = 0;
  size_t at = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    const double excess = std::isfinite(g[i])
                              ? std::fabs(static_cast<double>(g[i]) - w[i]) - (atol + rtol * std::fabs(w[i]))
                              : INFINITY;
    if (excess > worst) {
      worst = excess;
      at = i;
    }
  }
  CHECK_MESSAGE(worst <= 0, what, ": element ", at, " is ", g.empty() ? 0.0f : g[at], ", expected ",
                w.empty() ? 0.0f : w[at], " (atol ", atol, ", rtol ", rtol, ")");
}

}  // namespace m23::testing
