// Tensor core: creation, views, element access, in-place rules, the autograd engine, the caching
// allocator, the RNG and thread-count independence.
#include <doctest/doctest.h>

#include <cmath>

#include "tensor/autograd.h"
#include "tensor/memory.h"
#include "tensor/ops.h"
#include "tensor/rng.h"
#include "tensor/threads.h"

using namespace m23;

namespace {
// Restores the thread count at scope exit.
struct ThreadScope {
  int prev = num_threads();
  explicit ThreadScope(int n) { set_num_threads(n); }
  ~ThreadScope() { set_num_threads(prev); }
};

bool bitwise_equal(const Tensor& a, const Tensor& b) {
  const auto va = a.to_vector(), vb = b.to_vector();
  return a.shape() == b.shape() && std::memcmp(va.data(), vb.data(), va.size() * sizeof(float)) == 0;
}
}  // namespace

TEST_CASE("creation and element access") {
  const Tensor z = Tensor::zeros({2, 3});
  CHECK(z.shape() == Shape{2, 3});
  CHECK(z.numel() == 6);
  CHECK(z.is_contiguous());
  CHECK(z.at({1, 2}) == 0.0f);
  CHECK(Tensor::ones({4}).at({3}) == 1.0f);
  CHECK(Tensor::full({2}, 2.5f).at({1}) == 2.5f);
  const Tensor r = Tensor::arange(5);
  CHECK(r.to_vector() == std::vector<float>{0, 1, 2, 3, 4});
  CHECK(Tensor::arange(1.0f, 2.0f, 0.25f).numel() == 4);
  CHECK(Tensor::scalar(3.0f).item() == 3.0f);
  CHECK(Tensor::scalar(3.0f).ndim() == 0);
  const Tensor v = Tensor::from_vector({2, 2}, {1, 2, 3, 4});
  CHECK(v.at({1, 0}) == 3.0f);
  CHECK(v.at({-1, -1}) == 4.0f);
  CHECK_THROWS_WITH_AS(v.at({2, 0}), doctest::Contains("out of range"), Error);
  CHECK_THROWS_AS(Tensor::from_vector({3}, {1, 2}), Error);
  CHECK_THROWS_AS(v.item(), Error);
  CHECK(reinterpret_cast<uintptr_t>(Tensor::empty({17}).data()) % 64 == 0);
  CHECK_THROWS_AS(Tensor::zeros({1, 1, 1, 1, 1, 1, 1}), Error);  // more than 6 dims
}

TEST_CASE("to_string") {
  CHECK(to_string(Tensor::arange(6).view({2, 3})) == "Tensor(2, 3) [[0, 1, 2], [3, 4, 5]]");
  CHECK(to_string(Tensor::arange(10), 3) == "Tensor(10) [0, 1, 2, ..., 9]");
  CHECK(to_string(Tensor::scalar(2.5f)) == "Tensor() 2.5");
  Tensor x = Tensor::ones({2});
  x.requires_grad_();
  CHECK(to_string(x) == "Tensor(2) [1, 1], requires_grad");
  CHECK(to_string(x * 2.0f) == "Tensor(2) [2, 2], grad_fn=mul_scalar");
  CHECK(to_string(Tensor()) == "Tensor(undefined)");
}

TEST_CASE("views share storage and have the right strides") {
  const Tensor x = Tensor::arange(24).view({2, 3, 4});
  const Tensor t = x.transpose(0, 2);
  CHECK(t.shape() == Shape{4, 3, 2});
  CHECK(!t.is_contiguous());
  CHECK(t.at({3, 1, 1}) == x.at({1, 1, 3}));
  CHECK(t.storage() == x.storage());
  const Tensor p = x.permute({1, 2, 0});
  CHECK(p.at({2, 3, 1}) == x.at({1, 2, 3}));
  const Tensor s = x.slice(2, 1, 4, 2);  // x[:, :, 1:4:2]
  CHECK(s.shape() == Shape{2, 3, 2});
  CHECK(s.at({1, 2, 1}) == x.at({1, 2, 3}));
  CHECK(x.slice(1, -2, 100).shape() == Shape{2, 2, 4});
  CHECK(x.select(0, 1).at({0, 0}) == 12.0f);
  const Tensor e = Tensor::arange(3).view({3, 1}).expand({2, 3, 4});
  CHECK(e.strides()[0] == 0);
  CHECK(e.at({1, 2, 3}) == 2.0f);
  CHECK(x.view({6, -1}).shape() == Shape{6, 4});
  CHECK_THROWS_WITH_AS(t.view({24}), doctest::Contains("not contiguous"), Error);
  CHECK(t.reshape({24}).at({1}) == x.at({1, 0, 0}));  // reshape copies
  CHECK(x.unsqueeze(1).shape() == Shape{2, 1, 3, 4});
  CHECK(x.unsqueeze(-1).shape() == Shape{2, 3, 4, 1});
  CHECK(x.unsqueeze(1).squeeze(1).shape() == x.shape());
  const Tensor c = t.contiguous();
  CHECK(c.is_contiguous());
  CHECK(c.to_vector() == t.to_vector());
  CHECK_THROWS_AS(x.permute({0, 0, 1}), Error);
  CHECK_THROWS_AS(x.view({5, 5}), Error);
  CHECK_THROWS_AS(x.expand({2, 5, 4}), Error);
}

TEST_CASE("in-place ops and their guards") {
  Tensor x = Tensor::zeros({2, 3});
  x.slice(1, 1, 3).fill_(5.0f);
  CHECK(x.to_vector() == std::vector<float>{0, 5, 5, 0, 5, 5});
  x.add_(Tensor::ones({3}), 2.0f);
  CHECK(x.at({1, 0}) == 2.0f);
  x.mul_(0.5f);
  CHECK(x.at({0, 1}) == 3.5f);
  Tensor y = Tensor::zeros({3, 2});
  y.copy_(x.t());
  CHECK(y.at({2, 1}) == x.at({1, 2}));
  // Overlapping source and destination (a transposed view of itself) is handled.
  Tensor sq = Tensor::arange(4).view({2, 2}).contiguous();
  sq.copy_(sq.t());
  CHECK(sq.to_vector() == std::vector<float>{0, 2, 1, 3});
  Tensor w = Tensor::ones({2});
  w.requires_grad_();
  CHECK_THROWS_WITH_AS(w.fill_(0.0f), doctest::Contains("requires grad"), Error);
  {
    NoGradGuard ng;
    w.fill_(3.0f);  // optimizer-style update
  }
  CHECK(w.at({0}) == 3.0f);
  CHECK_THROWS_WITH_AS(Tensor::ones({1}).expand({3}).fill_(1.0f), doctest::Contains("expanded"), Error);
}

TEST_CASE("autograd: accumulation, leaves, no-grad, errors") {
  Tensor a = Tensor::from_vector({3}, {1, 2, 3});
  a.requires_grad_();
  Tensor b = Tensor::from_vector({3}, {4, 5, 6});
  CHECK(a.is_leaf());
  CHECK(a.requires_grad());
  CHECK(!b.requires_grad());
  // a used twice: gradients add up.
  Tensor y = sum(a * b + a * a);
  CHECK(!y.is_leaf());
  y.backward();
  CHECK(a.grad().to_vector() == std::vector<float>{6, 9, 12});
  CHECK(!b.grad().defined());
  // A second graph accumulates into the same .grad.
  sum(a).backward();
  CHECK(a.grad().to_vector() == std::vector<float>{7, 10, 13});
  a.zero_grad();
  CHECK(!a.grad().defined());

  SUBCASE("two leaves fed by the same gradient get separate buffers") {
    Tensor p = Tensor::ones({2}), q = Tensor::ones({2});
    p.requires_grad_();
    q.requires_grad_();
    sum(p + q).backward();
    CHECK(p.grad().storage() != q.grad().storage());
    NoGradGuard ng;
    p.grad().mul_(10.0f);
    CHECK(q.grad().at({0}) == 1.0f);
  }
  SUBCASE("no-grad guard records nothing") {
    NoGradGuard ng;
    Tensor z = a * 2.0f;
    CHECK(!z.requires_grad());
    CHECK(z.is_leaf());
  }
  SUBCASE("backward on a non-scalar needs a seed") {
    Tensor z = a * 2.0f;
    CHECK_THROWS_WITH_AS(z.backward(), doctest::Contains("seed"), Error);
    z.backward(Tensor::from_vector({3}, {1, 0, 2}));
    CHECK(a.grad().to_vector() == std::vector<float>{2, 0, 4});
    CHECK_THROWS_WITH_AS(z.backward(Tensor::ones({2})), doctest::Contains("shape"), Error);
  }
  SUBCASE("a second backward over a freed graph is an error; retain_graph allows it") {
    Tensor z = sum(exp(a));
    z.backward();
    CHECK_THROWS_WITH_AS(z.backward(), doctest::Contains("already freed"), Error);
    a.zero_grad();
    Tensor z2 = sum(exp(a));
    z2.backward(Tensor::scalar(1.0f), /*retain_graph=*/true);
    z2.backward();
    CHECK(a.grad().at({0}) == doctest::Approx(2.0 * std::exp(1.0)));
  }
  SUBCASE("backward on something that needs no grad is an error") {
    CHECK_THROWS_WITH_AS(sum(b).backward(), doctest::Contains("does not require grad"), Error);
  }
  SUBCASE("a saved tensor modified in place is detected") {
    Tensor x = Tensor::from_vector({2}, {1, 2});
    Tensor w = Tensor::from_vector({2}, {3, 4});
    w.requires_grad_();
    Tensor z = sum(x * w);  // saves x for dw
    x.fill_(0.0f);
    CHECK_THROWS_WITH_AS(z.backward(), doctest::Contains("modified in place"), Error);
  }
  SUBCASE("requires_grad_ only on leaves") {
    Tensor z = a * 2.0f;
    CHECK_THROWS_AS(z.requires_grad_(), Error);
    Tensor d = z.detach();
    CHECK(!d.requires_grad());
    CHECK(d.storage() == z.storage());
  }
  SUBCASE("backward through views writes into the right elements") {
    Tensor m = Tensor::zeros({2, 3});
    m.requires_grad_();
    Tensor v = m.t().slice(0, 1, 3).select(1, 1);  // m[1, 1:3]
    sum(v * Tensor::from_vector({2}, {10, 20})).backward();
    CHECK(m.grad().to_vector() == std::vector<float>{0, 0, 0, 0, 10, 20});
  }
  SUBCASE("unused branches and deep chains") {
    Tensor x = Tensor::ones({4});
    x.requires_grad_();
    Tensor h = x;
    for (int i = 0; i < 5000; ++i) h = h * 1.0001f;  // deep graph: no recursion in the engine
    Tensor unused = exp(x);
    sum(h).backward();
    CHECK(x.grad().at({0}) == doctest::Approx(std::pow(1.0001, 5000)).epsilon(1e-3));
  }
  SUBCASE("a very deep graph is freed without recursion") {
    Tensor x = Tensor::ones({1});
    x.requires_grad_();
    {
      Tensor h = x;
      for (int i = 0; i < 300000; ++i) h = h + 1.0f;
    }  // the whole chain is destroyed here
    CHECK(x.requires_grad());
  }
}

TEST_CASE("the caching allocator reuses freed blocks") {
  if (!memory::caching_enabled()) {
    MESSAGE("skipped: allocator cache disabled in this build (sanitizer) or by M23_ALLOC_CACHE=0");
    return;
  }
  { Tensor warm = Tensor::empty({1 << 20}); }  // 4 MiB, then cached
  const auto before = memory::stats();
  for (int i = 0; i < 10; ++i) {
    Tensor t = Tensor::empty({1 << 20});
    t.fill_(1.0f);
  }
  const auto after = memory::stats();
  CHECK(after.os_allocs == before.os_allocs);
  CHECK(after.hits >= before.hits + 10);
  CHECK(after.in_use == before.in_use);
}

TEST_CASE("the caching allocator: large blocks in 64 KiB steps, best fit within 1/8") {
  if (!memory::caching_enabled()) {
    MESSAGE("skipped: allocator cache disabled in this build (sanitizer) or by M23_ALLOC_CACHE=0");
    return;
  }
  memory::empty_cache();
  const size_t act = size_t{6304} * 512 * sizeof(float);  // one (6304, 512) activation, 12.3 MiB
  const size_t base = memory::stats().in_use;
  {
    Tensor a = Tensor::empty({6304, 512});
    const size_t block = memory::stats().in_use - base;
    CHECK(block >= act);
    CHECK(block < act + 65536);  // not rounded up to whole 2 MiB pages (14 MiB)
  }
  const auto before = memory::stats();
  {
    Tensor b = Tensor::empty({6000, 512});  // 5% smaller: served by the cached block
    CHECK(memory::stats().os_allocs == before.os_allocs);
    CHECK(memory::stats().in_use - base >= act);  // counted as the whole block it took
  }
  CHECK(memory::stats().in_use == base);
  {
    Tensor c = Tensor::empty({3000, 512});  // half the size: a block of its own
    CHECK(memory::stats().os_allocs == before.os_allocs + 1);
  }
  CHECK(memory::stats().in_use == base);
}

TEST_CASE("philox matches the Random123 known-answer vectors") {
  CHECK(philox4x32({0, 0, 0, 0}, 0) ==
        std::array<uint32_t, 4>{0x6627e8d5u, 0xe169c58du, 0xbc57ac4cu, 0x9b00dbd8u});
  CHECK(philox4x32({0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu}, 0xffffffffffffffffull) ==
        std::array<uint32_t, 4>{0x408f276du, 0x41c83b0eu, 0xa20bc7c6u, 0x6d5451fdu});
  CHECK(philox4x32({0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u}, 0x299f31d0a4093822ull) ==
        std::array<uint32_t, 4>{0xd16cfe09u, 0x94fdccebu, 0x5001e420u, 0x24126ea1u});
}

TEST_CASE("random tensors: moments, reproducibility, thread-count independence") {
  Generator g1(42);
  const Tensor n = randn({200000}, g1);
  const double m = mean(n).item();
  const double var = mean(square(n - static_cast<float>(m))).item();
  CHECK(std::fabs(m) < 0.01);
  CHECK(std::fabs(var - 1.0) < 0.02);
  const Tensor u = rand({200000}, g1);
  CHECK(std::fabs(mean(u).item() - 0.5) < 0.005);
  CHECK(max(u).item() < 1.0f);
  Tensor a, b;
  {
    ThreadScope t(1);
    Generator g(7);
    a = randn({100003}, g);
  }
  {
    ThreadScope t(2);
    Generator g(7);
    b = randn({100003}, g);
  }
  CHECK(bitwise_equal(a, b));
  Generator g2(7);
  const Tensor c1 = randn({10}, g2), c2 = randn({10}, g2);
  CHECK(!bitwise_equal(c1, c2));  // the stream advances
  // dropout masks too
  Tensor x = Tensor::ones({50001});
  Tensor d1, d2;
  {
    ThreadScope t(1);
    Generator g(3);
    d1 = dropout(x, 0.25f, true, g);
  }
  {
    ThreadScope t(2);
    Generator g(3);
    d2 = dropout(x, 0.25f, true, g);
  }
  CHECK(bitwise_equal(d1, d2));
  const double kept = mean(gt(d1, 0.0f)).item();
  CHECK(std::fabs(kept - 0.75) < 0.01);
  CHECK(max(d1).item() == doctest::Approx(1.0 / 0.75));
}

TEST_CASE("results are bitwise identical for 1 and 2 threads") {
  Generator g(5);
  const Tensor x = randn({300, 257}, g), w = randn({129, 257}, g), bias = randn({129}, g);
  const Tensor ln_w = randn({257}, g), ln_b = randn({257}, g);
  auto run = [&](int threads) {
    ThreadScope t(threads);
    Tensor xl = x.clone();
    xl.requires_grad_();
    Tensor wl = w.clone();
    wl.requires_grad_();
    Tensor h = layer_norm(xl, ln_w, ln_b);
    Tensor y = gelu(linear(h, wl, bias));
    Tensor s = softmax(y, -1);
    Tensor loss = sum(s * y) + mean(sum(y, {0}));
    loss.backward();
    return std::vector<Tensor>{y, loss, xl.grad(), wl.grad()};
  };
  const auto r1 = run(1), r2 = run(2);
  for (size_t i = 0; i < r1.size(); ++i) CHECK_MESSAGE(bitwise_equal(r1[i], r2[i]), "result ", i, " differs");
}

TEST_CASE("op results against direct computation") {
  const Tensor a = Tensor::from_vector({2, 3}, {1, -2, 3, -4, 5, -6});
  CHECK(sum(a).item() == -3.0f);
  CHECK(sum(a, {0}).to_vector() == std::vector<float>{-3, 3, -3});
  CHECK(sum(a, {1}, true).shape() == Shape{2, 1});
  CHECK(max(a, {1}).to_vector() == std::vector<float>{3, 5});
  CHECK(max(a, {0}).to_vector() == std::vector<float>{1, 5, 3});
  CHECK(mean(a, {0, 1}).item() == -0.5f);
  CHECK(relu(a).to_vector() == std::vector<float>{1, 0, 3, 0, 5, 0});
  CHECK(gelu(Tensor::scalar(1.0f)).item() == doctest::Approx(0.8413447460685429));
  CHECK(silu(Tensor::scalar(1.0f)).item() == doctest::Approx(0.7310585786300049));
  const Tensor sm = softmax(Tensor::from_vector({3}, {1, 2, 3}));
  CHECK(sm.at({2}) == doctest::Approx(0.6652409557748219));
  const Tensor allmasked = softmax(Tensor::full({2}, -INFINITY));
  CHECK(allmasked.to_vector() == std::vector<float>{0, 0});  // no NaN
  const Tensor mm = matmul(a, a.t());
  CHECK(mm.to_vector() == std::vector<float>{14, -32, -32, 77});
  const Tensor c = concat({a, a * 2.0f}, 0);
  CHECK(c.shape() == Shape{4, 3});
  CHECK(c.at({3, 2}) == -12.0f);
  const Tensor st = stack({a, a}, 2);
  CHECK(st.shape() == Shape{2, 3, 2});
  const std::vector<int64_t> idx{1, 1, 0};
  CHECK(index_select(a, 0, idx).at({1, 2}) == -6.0f);
  CHECK_THROWS_WITH_AS(index_select(a, 0, std::vector<int64_t>{2}), doctest::Contains("out of range"), Error);
  const std::vector<int64_t> gi{2, 0};
  CHECK(gather(a, 1, {2, 1}, gi).to_vector() == std::vector<float>{3, -4});
  const Tensor mask = Tensor::from_vector({2, 1}, {1, 0});
  CHECK(masked_fill(a, mask, 9.0f).to_vector() == std::vector<float>{9, 9, 9, -4, 5, -6});
  CHECK(masked_mse(a, Tensor::zeros({2, 3}), mask).item() == doctest::Approx(14.0 / 3.0));
  CHECK(masked_mse(a, Tensor::zeros({2, 3}), Tensor::zeros({2, 1})).item() == 0.0f);
  CHECK_THROWS_WITH_AS(add(a, Tensor::ones({4})), doctest::Contains("do not broadcast"), Error);
  CHECK_THROWS_WITH_AS(matmul(a, a), doctest::Contains("inner dims"), Error);
  const Tensor ln = layer_norm(Tensor::from_vector({1, 4}, {1, 2, 3, 4}), Tensor(), Tensor(), 0.0f);
  CHECK(ln.at({0, 0}) == doctest::Approx(-1.3416407865));
  CHECK(pow(Tensor::scalar(2.0f), Tensor::scalar(10.0f)).item() == 1024.0f);
}

TEST_CASE("thread count from M23_THREADS or set_num_threads") {
  const int prev = num_threads();
  set_num_threads(1);
  CHECK(num_threads() == 1);
  CHECK_THROWS_AS(set_num_threads(0), Error);
  set_num_threads(prev);
}
