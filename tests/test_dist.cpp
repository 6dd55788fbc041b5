// The pieces of data-parallel training that one process can check (dist/dist.h): the backward
// pass's grad-ready hook (each leaf once, when its gradient is final, in a fixed order) and the
// gradient reducer in a world of one (the buckets carry every gradient out and back unchanged,
// reached or not). The runs over several ranks are test_cli_mpi's (mpirun).
#include <doctest/doctest.h>

#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "dist/dist.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/rng.h"

using namespace m23;

namespace {

Tensor leaf(const Shape& s, Generator& g) {
  Tensor t = randn(s, g);
  t.requires_grad_(true);
  return t;
}

}  // namespace

TEST_CASE("grad-ready hook: every leaf once, after its last contribution, the same order every time") {
  Generator g(5);
  Tensor w1 = leaf({4, 3}, g), w2 = leaf({3, 2}, g), b = leaf({2}, g), x = randn({5, 4}, g);
  const auto run = [&](std::vector<const AutogradMeta*>* order,
                       std::map<const AutogradMeta*, std::vector<float>>* at) {
    w1.zero_grad();
    w2.zero_grad();
    b.zero_grad();
    // w1 is used twice (two contributions), b three times: the hook must wait for all of them.
    Tensor h = add(matmul(x, w1), matmul(x, w1));
    Tensor y = add(matmul(h, w2), b);
    Tensor loss = sum(mul(add(y, b), add(y, b)));
    loss = add(loss, sum(b));
    GradReadyScope scope([&](const AutogradMeta& m) {
      order->push_back(&m);
      (*at)[&m] = m.grad.defined() ? m.grad.contiguous().to_vector() : std::vector<float>{};
    });
    loss.backward();
  };
  std::vector<const AutogradMeta*> order, again;
  std::map<const AutogradMeta*, std::vector<float>> at, at2;
  run(&order, &at);
  REQUIRE(order.size() == 3);  // each leaf once; x does not require grad
  for (const Tensor* p : {&w1, &w2, &b}) {
    INFO("leaf of shape ", p->shape().str());
    REQUIRE(at.count(p->meta().get()) == 1);
    CHECK(at.at(p->meta().get()) == p->grad().contiguous().to_vector());  // final when announced
  }
  run(&again, &at2);
  CHECK(again == order);
  // Without a scope nothing is called (and nothing breaks).
  w1.zero_grad();
  sum(matmul(x, w1)).backward();
  CHECK(w1.grad().defined());
}

TEST_CASE("GradientReducer in a world of one: gradients out and back unchanged, unreached ones zero") {
  dist::World& world = dist::World::get();
  REQUIRE(world.size() == 1);
  Generator g(9);
  std::vector<Tensor> params;
  for (int k = 0; k < 7; ++k) params.push_back(leaf({static_cast<int64_t>(10 + 30 * k)}, g));
  // Buckets of ~400 bytes: several, each with a few parameters.
  dist::ReduceOptions o;
  o.bucket_bytes = 400;
  dist::GradientReducer r(world, params, o);
  CHECK(r.stats().buckets >= 3);
  for (int step = 0; step < 2; ++step) {
    Tensor loss;
    for (int k = 1; k < 7; ++k) {  // the first parameter (in the last bucket) is never reached
      const Tensor term = sum(mul(params[static_cast<size_t>(k)], params[static_cast<size_t>(k)]));
      loss = loss.defined() ? add(loss, term) : term;
    }
    for (Tensor& p : params) p.zero_grad();
    {
      GradReadyScope scope(r.hook());
      loss.backward();
    }
    std::vector<std::vector<float>> want(7);
    for (int k = 1; k < 7; ++k)
      want[static_cast<size_t>(k)] = params[static_cast<size_t>(k)].grad().contiguous().to_vector();
    r.finish();
    for (int k = 1; k < 7; ++k)
      CHECK(params[static_cast<size_t>(k)].grad().to_vector() == want[static_cast<size_t>(k)]);
    const std::vector<float> zero(static_cast<size_t>(params[0].numel()), 0.f);
    CHECK(params[0].grad().to_vector() == zero);
  }
  CHECK(r.stats().steps == 2);
  CHECK(r.stats().launched_early > 0);  // buckets went out before backward ended
  CHECK(world.sum(2.5) == 2.5);
  CHECK(world.gather_bytes("abc") == std::vector<std::string>{"abc"});
}

TEST_CASE("launcher_processes: what mpirun or srun says it started, from the environment") {
  const char* vars[] = {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"};
  std::vector<std::string> saved;
  for (const char* v : vars) {
    const char* e = std::getenv(v);
    saved.push_back(e ? e : "");
    unsetenv(v);
  }
  CHECK(dist::launcher_processes() == 1);
  setenv("PMI_SIZE", "4", 1);
  CHECK(dist::launcher_processes() == 4);
  setenv("PMI_SIZE", "x4", 1);
  CHECK(dist::launcher_processes() == 1);
  unsetenv("PMI_SIZE");
  setenv("SLURM_STEP_NUM_TASKS", "2", 1);
  CHECK(dist::launcher_processes() == 2);
  unsetenv("SLURM_STEP_NUM_TASKS");
  if (!dist::built_with_mpi()) {  // the asan build: mpirun of an m23 without MPI is refused
    setenv("OMPI_COMM_WORLD_SIZE", "2", 1);
    int argc = 1;
    char name[] = "test_dist";
    char* argv_[] = {name, nullptr};
    char** argv = argv_;
    std::string msg;
    try {
      dist::World::init(&argc, &argv);
    } catch (const Error& e) {
      msg = e.what();
    }
    CHECK(msg.find("started as one of 2 processes (mpirun / srun), but this m23 was built without MPI") !=
          std::string::npos);
    unsetenv("OMPI_COMM_WORLD_SIZE");
  }
  for (size_t i = 0; i < saved.size(); ++i)
    if (!saved[i].empty()) setenv(vars[i], saved[i].c_str(), 1);
}
