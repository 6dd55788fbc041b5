// Every case of the op table (tests/op_cases.h) gradient-checked against central differences, on
// contiguous inputs and on non-contiguous views of the same values; on the views the forward must
// also give the contiguous inputs' numbers (so it never reads the padding around a strided view).
#include <doctest/doctest.h>

#include <set>

#include "tensor/autograd.h"
#include "tests/check_close.h"
#include "tests/gradcheck.h"
#include "tests/op_cases.h"

using namespace m23;
using namespace m23::testing;

TEST_CASE("op table: unique names, inputs that match their shapes, something to check") {
  std::set<std::string> names;
  for (const OpCase& c : op_cases()) {
    CAPTURE(c.name);
    CHECK(names.insert(c.name).second);
    CHECK_FALSE(c.inputs.empty());
    CHECK((c.bench_shapes.empty() || c.bench_shapes.size() == c.inputs.size()));
    bool any_grad = false;
    for (const Input& in : c.inputs) any_grad = any_grad || in.grad;
    CHECK(any_grad);
    const std::vector<Tensor> values = make_values(c);
    for (size_t i = 0; i < values.size(); ++i) CHECK(values[i].shape() == c.inputs[i].shape);
  }
  MESSAGE(op_cases().size() << " op cases");
}

TEST_CASE("op table: every op's gradients in every layout") {
  int checked = 0;
  for (const OpCase& c : op_cases()) {
    std::vector<Tensor> want;
    for (Layout layout : {Layout::kContiguous, Layout::kTransposed, Layout::kStrided}) {
      if (!c.views && layout != Layout::kContiguous) continue;
      const std::string what = c.name + " (" + layout_name(layout) + ")";
      CAPTURE(what);
      const LaidOut lo = lay_out(c, layout);
      if (layout != Layout::kContiguous) {  // the layout does make views
        bool strided = false;
        for (const Tensor& x : lo.view(lo.leaves)) strided = strided || !x.is_contiguous();
        CHECK(strided);
      }
      const GradCheckResult r = check_gradients(what, lo.fn, lo.leaves);
      CHECK_MESSAGE(r.ok, r.message);
      CHECK(r.checked > 0);
      ++checked;
      NoGradGuard ng;
      const Tensor y = lo.fn(lo.leaves);
      if (layout == Layout::kContiguous)
        want = {y};
      else
        expect_close(y, want[0], what + " forward against contiguous inputs", 1e-6, 1e-5);
    }
  }
  MESSAGE(checked << " case x layout runs");
}
