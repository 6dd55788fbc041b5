// Fused attention (nn/attention.h) and view attention (nn/view_attention.h): against the naive
// references of nn/attention_reference.h (outputs and every gradient), central differences,
// PyTorch fixtures (tests/fixtures/gen_attention_fixtures.py), 1 vs 2 threads, errors.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

#include "nn/kernels/attention.h"
#include "nn/kernels/attention_reference.h"
#include "nn/kernels/view_attention.h"
#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/ops.h"
#include "tensor/rng.h"
#include "tensor/threads.h"
#include "tests/check_close.h"
#include "tests/fixture.h"
#include "tests/gradcheck.h"

using namespace m23;
using m23::testing::check_gradients;
using m23::testing::GradCheckOptions;
using m23::testing::randn_leaf;
using TV = std::vector<Tensor>;

namespace {

struct Params {
  Tensor w_in, b_in, w_out, b_out;
  TV list() const { return {w_in, b_in, w_out, b_out}; }
};

// Weights scaled like xavier / Linear's default so that scores are O(1) and the softmax is not
// saturated; biases nonzero so that their gradients are tested.
Params make_params(int64_t D, uint64_t seed) {
  const float s = 1.0f / std::sqrt(static_cast<float>(D));
  return {randn_leaf({3 * D, D}, seed, s), randn_leaf({3 * D}, seed + 1, 0.5f),
          randn_leaf({D, D}, seed + 2, s), randn_leaf({D}, seed + 3, 0.5f)};
}

Tensor fresh_leaf(const Tensor& t) {
  if (!t.defined()) return Tensor();
  Tensor c = t.detach().clone();
  c.requires_grad_();
  return c;
}

// (N, Lk) mask from valid lengths: 1 where position >= len.
Tensor length_mask(const std::vector<int64_t>& lens, int64_t Lk) {
  const auto N = static_cast<int64_t>(lens.size());
  Tensor m = Tensor::zeros({N, Lk});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t j = lens[static_cast<size_t>(n)]; j < Lk; ++j) m.set({n, j}, 1.0f);
  return m;
}

// (N, Lk) random mask, each key masked with probability `prob`.
Tensor random_mask(int64_t N, int64_t Lk, float prob, uint64_t seed) {
  Generator g(seed);
  NoGradGuard ng;
  return lt(rand({N, Lk}, g), prob);
}

void expect_close(const Tensor& got, const Tensor& want, const std::string& what, double atol = 2e-5,
                  double rtol = 2e-4) {
  m23::testing::expect_close(got, want, what, atol, rtol);
}

bool bitwise_equal(const Tensor& a, const Tensor& b) {
  if (!a.defined() || !b.defined() || a.shape() != b.shape()) return false;
  const auto x = a.to_vector(), y = b.to_vector();
  return std::memcmp(x.data(), y.data(), x.size() * sizeof(float)) == 0;
}

// Output and the gradients of every leaf (in order) for loss = sum(out * R).
struct Run {
  Tensor out;
  TV grads;
};

using AttnFn = std::function<Tensor(const TV&)>;

// Runs f on fresh copies of `leaves`, backward of sum(f * R).
Run run(const AttnFn& f, const TV& leaves, const Tensor& R) {
  TV in;
  for (const Tensor& t : leaves) in.push_back(fresh_leaf(t));
  Run r;
  r.out = f(in);
  sum(mul(r.out, R)).backward();
  for (const Tensor& t : in) r.grads.push_back(t.defined() ? t.grad() : Tensor());
  return r;
}

const char* kNames[] = {"x", "memory", "in_proj_weight", "in_proj_bias", "out_proj_weight", "out_proj_bias"};

// Fused vs reference MHA. Self-attention when mem is undefined.
void compare_mha(int64_t N, int64_t Lq, int64_t Lk, int64_t D, int64_t H, const Tensor& mask, bool self,
                 uint64_t seed, const std::string& what) {
  CAPTURE(what);
  const Tensor x = randn_leaf({N, Lq, D}, seed);
  const Tensor mem = self ? Tensor() : randn_leaf({N, Lk, D}, seed + 10);
  const Params p = make_params(D, seed + 20);
  Generator g(seed + 30);
  const Tensor R = randn({N, Lq, D}, g);
  TV leaves = {x, mem, p.w_in, p.b_in, p.w_out, p.b_out};
  auto make = [&](bool fused) {
    return [&, fused](const TV& v) {
      const Tensor& kv = self ? v[0] : v[1];
      return fused ? nn::multihead_attention(v[0], kv, v[2], v[3], v[4], v[5], H, mask)
                   : nn::reference::multihead_attention(v[0], kv, v[2], v[3], v[4], v[5], H, mask);
    };
  };
  const Run a = run(make(true), leaves, R), b = run(make(false), leaves, R);
  expect_close(a.out, b.out, what + " out");
  for (size_t i = 0; i < leaves.size(); ++i)
    if (leaves[i].defined()) expect_close(a.grads[i], b.grads[i], what + " grad " + kNames[i]);
}

void compare_view(int64_t B, int64_t V, int64_t L, int64_t D, int64_t H, uint64_t seed) {
  CAPTURE(V);
  const Tensor x = randn_leaf({B, V, L, D}, seed);
  const Params p = make_params(D, seed + 20);
  Generator g(seed + 30);
  const Tensor R = randn({B, V, L, D}, g);
  TV leaves = {x, p.w_in, p.b_in, p.w_out, p.b_out};
  const Run a =
      run([&](const TV& v) { return nn::view_attention(v[0], v[1], v[2], v[3], v[4], H); }, leaves, R);
  const Run b = run(
      [&](const TV& v) { return nn::reference::view_attention(v[0], v[1], v[2], v[3], v[4], H); }, leaves, R);
  expect_close(a.out, b.out, "view out");
  const char* names[] = {"x", "in_proj_weight", "in_proj_bias", "out_proj_weight", "out_proj_bias"};
  for (size_t i = 0; i < leaves.size(); ++i)
    expect_close(a.grads[i], b.grads[i], std::string("view grad ") + names[i]);
}

}  // namespace

TEST_CASE("fused self-attention equals the reference without a mask") {
  compare_mha(2, 1, 1, 8, 2, Tensor(), true, 1, "L=1");
  compare_mha(2, 4, 4, 16, 4, Tensor(), true, 2, "L=4");
  compare_mha(3, 5, 5, 12, 3, Tensor(), true, 3, "odd L=5 D=12 H=3 (dh=4)");
  compare_mha(1, 7, 7, 6, 1, Tensor(), true, 4, "one head, D=6");
  compare_mha(2, 197, 197, 64, 4, Tensor(), true, 5, "L=197");
}

TEST_CASE("fused self-attention equals the reference with key-padding masks") {
  compare_mha(3, 4, 4, 16, 4, length_mask({4, 2, 1}, 4), true, 11, "prefix lengths 4, 2, 1");
  compare_mha(2, 9, 9, 12, 3, random_mask(2, 9, 0.4f, 7), true, 12, "scattered mask, L=9");
  compare_mha(3, 197, 197, 32, 4, length_mask({197, 120, 150}, 197), true, 13, "L=197 lengths 197/120/150");
  compare_mha(2, 197, 197, 32, 2, random_mask(2, 197, 0.3f, 8), true, 14, "L=197 scattered mask");
}

TEST_CASE("fused cross-attention equals the reference") {
  compare_mha(2, 5, 7, 12, 3, Tensor(), false, 21, "Lq=5 Lk=7 no mask");
  compare_mha(2, 1, 1, 8, 2, Tensor(), false, 22, "Lq=Lk=1");
  compare_mha(3, 5, 7, 12, 3, length_mask({7, 3, 1}, 7), false, 23, "prefix mask");
  compare_mha(2, 6, 11, 16, 4, random_mask(2, 11, 0.5f, 9), false, 24, "scattered mask");
  compare_mha(4, 197, 77, 32, 4, length_mask({4, 19, 12, 77}, 77), false, 25, "Lq=197 Lk=77 text lengths");
}

TEST_CASE("a fully masked row gives zero attention (out = out_proj bias) and finite gradients") {
  for (bool self : {true, false}) {
    CAPTURE(self);
    const int64_t N = 3, L = 5, D = 8, H = 2;
    const Tensor mask = length_mask({5, 0, 2}, L);  // sequence 1: every key masked
    compare_mha(N, L, L, D, H, mask, self, 31,
                self ? "self, one sequence fully masked" : "cross, fully masked");
    const Tensor x = randn_leaf({N, L, D}, 32), mem = randn_leaf({N, L, D}, 33);
    const Params p = make_params(D, 34);
    const Tensor out = nn::multihead_attention(x, self ? x : mem, p.w_in, p.b_in, p.w_out, p.b_out, H, mask);
    for (int64_t i = 0; i < L; ++i)
      for (int64_t j = 0; j < D; ++j) REQUIRE(out.at({1, i, j}) == p.b_out.at({j}));
    sum(out).backward();
    for (const Tensor& t : {x, mem, p.w_in, p.b_in, p.w_out, p.b_out}) {
      if (!t.grad().defined()) continue;
      for (float v : t.grad().to_vector()) REQUIRE(std::isfinite(v));
    }
  }
  // Every key of every sequence masked (cross: no memory row is projected at all).
  compare_mha(2, 3, 4, 8, 2, length_mask({0, 0}, 4), false, 35, "cross, all masked");
  compare_mha(2, 3, 3, 8, 2, length_mask({0, 0}, 3), true, 36, "self, all masked");
}

TEST_CASE("fused view attention equals the reference for V = 1..8") {
  for (int64_t V : {3, 4, 8}) compare_view(2, V, 5, 16, 2, 40 + static_cast<uint64_t>(V));
  compare_view(1, 7, 3, 12, 3, 50);  // a V without its own specialisation
  compare_view(2, 1, 3, 8, 2, 51);   // one view: out = out_proj(v)
  compare_view(1, 4, 197, 64, 4, 52);
}

TEST_CASE("multihead_attention: central differences") {
  GradCheckOptions opt;
  opt.eps = 1e-2f;
  opt.atol = 3e-3;
  opt.rtol = 2e-2;
  const int64_t N = 2, L = 4, D = 8, H = 2;
  const Params p = make_params(D, 60);
  const Tensor x = randn_leaf({N, L, D}, 61), mem = randn_leaf({N, 3, D}, 62);
  const Tensor mask = length_mask({4, 2}, L), mmask = random_mask(N, 3, 0.3f, 63);
  auto r = check_gradients(
      "self mha",
      [&](const TV& v) { return nn::multihead_attention(v[0], v[0], v[1], v[2], v[3], v[4], H, mask); },
      {x, p.w_in, p.b_in, p.w_out, p.b_out}, opt);
  CHECK_MESSAGE(r.ok, r.message);
  CHECK(r.checked > 0);
  r = check_gradients(
      "cross mha",
      [&](const TV& v) { return nn::multihead_attention(v[0], v[1], v[2], v[3], v[4], v[5], H, mmask); },
      {x, mem, p.w_in, p.b_in, p.w_out, p.b_out}, opt);
  CHECK_MESSAGE(r.ok, r.message);
  r = check_gradients(
      "view attention", [&](const TV& v) { return nn::view_attention(v[0], v[1], v[2], v[3], v[4], H); },
      {randn_leaf({2, 3, 2, D}, 64), p.w_in, p.b_in, p.w_out, p.b_out}, opt);
  CHECK_MESSAGE(r.ok, r.message);
}

TEST_CASE("attention: 1 and 2 threads give bitwise the same outputs and gradients") {
  const int saved = num_threads();
  // Large enough that the projections' GEMMs split across threads.
  const int64_t N = 4, L = 197, D = 128, H = 4, M = 77;
  const Tensor mask = length_mask({197, 120, 160, 133}, L), mmask = length_mask({4, 19, 11, 77}, M);
  const Tensor x = randn_leaf({N, L, D}, 70), mem = randn_leaf({N, M, D}, 71),
               xv = randn_leaf({2, 4, 100, D}, 72);
  const Params p = make_params(D, 73);
  Generator g(74);
  const Tensor R = randn({N, L, D}, g), Rv = randn({2, 4, 100, D}, g);
  const TV leaves = {x, mem, p.w_in, p.b_in, p.w_out, p.b_out};
  auto self_fn = [&](const TV& v) {
    return nn::multihead_attention(v[0], v[0], v[2], v[3], v[4], v[5], H, mask);
  };
  auto cross_fn = [&](const TV& v) {
    return nn::multihead_attention(v[0], v[1], v[2], v[3], v[4], v[5], H, mmask);
  };
  auto view_fn = [&](const TV& v) { return nn::view_attention(v[0], v[2], v[3], v[4], v[5], H); };
  for (int which = 0; which < 3; ++which) {
    CAPTURE(which);
    const AttnFn f = which == 0 ? AttnFn(self_fn) : which == 1 ? AttnFn(cross_fn) : AttnFn(view_fn);
    TV in = leaves;
    if (which == 2) in[0] = xv;
    const Tensor& RR = which == 2 ? Rv : R;
    set_num_threads(1);
    const Run a = run(f, in, RR);
    set_num_threads(2);
    const Run b = run(f, in, RR);
    CHECK(bitwise_equal(a.out, b.out));
    for (size_t i = 0; i < in.size(); ++i)
      if (a.grads[i].defined() || b.grads[i].defined())
        CHECK_MESSAGE(bitwise_equal(a.grads[i], b.grads[i]), kNames[i]);
  }
  // One long sequence, one head: the (sequence, head) loop runs serially, its GEMMs multithreaded.
  {
    const Tensor x1 = randn_leaf({1, 300, 64}, 75), m1 = length_mask({250}, 300);
    const Params p1 = make_params(64, 76);
    const Tensor R1 = randn({1, 300, 64}, g);
    const AttnFn f = [&](const TV& v) {
      return nn::multihead_attention(v[0], v[0], v[1], v[2], v[3], v[4], 1, m1);
    };
    const TV in1 = {x1, p1.w_in, p1.b_in, p1.w_out, p1.b_out};
    set_num_threads(1);
    const Run a = run(f, in1, R1);
    set_num_threads(2);
    const Run b = run(f, in1, R1);
    CHECK(bitwise_equal(a.out, b.out));
    for (size_t i = 0; i < in1.size(); ++i) CHECK(bitwise_equal(a.grads[i], b.grads[i]));
    compare_mha(1, 300, 300, 64, 1, m1, true, 77, "one long sequence, one head");
  }
  set_num_threads(saved);
}

TEST_CASE("attention: no-grad forward, strided inputs and same-valued distinct inputs") {
  const int64_t N = 2, L = 6, D = 12, H = 3;
  const Params p = make_params(D, 80);
  const Tensor x = randn_leaf({N, L, D}, 81), mask = length_mask({6, 3}, L);
  const Tensor y = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask);
  {
    NoGradGuard ng;  // probabilities go to scratch instead of the saved buffer: same arithmetic
    CHECK(bitwise_equal(nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask), y));
    const Tensor xv = randn_leaf({1, 4, 3, D}, 82);
    CHECK(bitwise_equal(nn::view_attention(xv, p.w_in, p.b_in, p.w_out, p.b_out, H),
                        nn::view_attention(xv.detach(), p.w_in, p.b_in, p.w_out, p.b_out, H)));
  }
  // A non-contiguous query: (L, N, D) storage seen as (N, L, D).
  const Tensor xt = randn_leaf({L, N, D}, 83);
  expect_close(
      nn::multihead_attention(xt.transpose(0, 1), xt.transpose(0, 1), p.w_in, p.b_in, p.w_out, p.b_out, H),
      nn::reference::multihead_attention(xt.transpose(0, 1), xt.transpose(0, 1), p.w_in, p.b_in, p.w_out,
                                         p.b_out, H),
      "strided query");
  // Two different tensors with the same values take the cross path; each gets its share.
  const Tensor a = randn_leaf({N, L, D}, 84), b = fresh_leaf(a);
  const Tensor ya = nn::multihead_attention(a, b, p.w_in, p.b_in, p.w_out, p.b_out, H, mask);
  const Tensor xs = fresh_leaf(a);
  const Tensor ys = nn::multihead_attention(xs, xs, p.w_in, p.b_in, p.w_out, p.b_out, H, mask);
  expect_close(ya, ys, "cross path on equal inputs vs self path");
  sum(ya).backward();
  sum(ys).backward();
  expect_close(add(a.grad(), b.grad()), xs.grad(), "query + key/value gradients vs the self gradient");
  // Biases may be absent (bias=False).
  const Tensor nb = nn::multihead_attention(x, x, p.w_in, Tensor(), p.w_out, Tensor(), H, mask);
  expect_close(nb, nn::reference::multihead_attention(x, x, p.w_in, Tensor(), p.w_out, Tensor(), H, mask),
               "no bias");
}

TEST_CASE("attention: a projected memory gives bitwise the cross-attention of the memory") {
  // Sampling's path: the text memory's keys and values projected once, reused at every step.
  const int64_t N = 4, Lq = 7, Lk = 9, D = 16, H = 4;
  const Params p = make_params(D, 90);
  const Tensor q = randn_leaf({N, Lq, D}, 91), mem = randn_leaf({N, Lk, D}, 92);
  const Tensor mask = length_mask({9, 3, 0, 5}, Lk);  // sequence 2 attends to nothing
  for (const bool bias : {true, false}) {
    CAPTURE(bias);
    const Tensor b_in = bias ? p.b_in : Tensor(), b_out = bias ? p.b_out : Tensor();
    for (const Tensor& m : {mask, Tensor()}) {
      NoGradGuard ng;
      const Tensor want = nn::multihead_attention(q, mem, p.w_in, b_in, p.w_out, b_out, H, m);
      const nn::AttentionMemory pm = nn::project_memory(mem, p.w_in, b_in, H, m);
      CHECK(pm.sequences() == N);
      CHECK(pm.keys() == Lk);
      // Twice: the first call must not change the projected memory (its biases are in already).
      for (int rep = 0; rep < 2; ++rep)
        CHECK(bitwise_equal(nn::multihead_attention(q, pm, p.w_in, b_in, p.w_out, b_out, H), want));
      // And a different query of another length against the same memory.
      const Tensor q2 = randn_leaf({N, 3, D}, 93);
      CHECK(bitwise_equal(nn::multihead_attention(q2, pm, p.w_in, b_in, p.w_out, b_out, H),
                          nn::multihead_attention(q2, mem, p.w_in, b_in, p.w_out, b_out, H, m)));
    }
  }
  // Errors: with grad enabled, other weights, other heads, another batch, an empty memory.
  nn::AttentionMemory pm;
  {
    NoGradGuard ng;
    pm = nn::project_memory(mem, p.w_in, p.b_in, H, mask);
  }
  CHECK_THROWS_WITH(nn::multihead_attention(q, pm, p.w_in, p.b_in, p.w_out, p.b_out, H),
                    doctest::Contains("inference (no grad)"));
  NoGradGuard ng;
  const Params other = make_params(D, 94);
  CHECK_THROWS_WITH(nn::multihead_attention(q, pm, other.w_in, p.b_in, p.w_out, p.b_out, H),
                    doctest::Contains("projected with other weights"));
  CHECK_THROWS_WITH(nn::multihead_attention(q, pm, p.w_in, p.b_in, p.w_out, p.b_out, 2),
                    doctest::Contains("projected with other weights or heads"));
  CHECK_THROWS_WITH(
      nn::multihead_attention(randn_leaf({2, Lq, D}, 95), pm, p.w_in, p.b_in, p.w_out, p.b_out, H),
      doctest::Contains("does not match query"));
  CHECK_THROWS_WITH(nn::multihead_attention(q, nn::AttentionMemory(), p.w_in, p.b_in, p.w_out, p.b_out, H),
                    doctest::Contains("empty AttentionMemory"));
  CHECK_THROWS_WITH(nn::project_memory(mem, p.w_in, p.b_in, H, length_mask({9, 3}, Lk)),
                    doctest::Contains("key_padding_mask must be"));
}

TEST_CASE("attention: clear errors for wrong shapes") {
  const int64_t D = 8;
  const Params p = make_params(D, 90);
  const Tensor x = randn_leaf({2, 3, D}, 91);
  auto mha = [&](const Tensor& q, const Tensor& kv, const Tensor& wi, const Tensor& bi, const Tensor& wo,
                 const Tensor& bo, int64_t h,
                 const Tensor& m) { nn::multihead_attention(q, kv, wi, bi, wo, bo, h, m); };
  CHECK_THROWS_WITH_AS(mha(randn_leaf({3, D}, 1), x, p.w_in, p.b_in, p.w_out, p.b_out, 2, Tensor()),
                       doctest::Contains("query must be (N, Lq, D)"), Error);
  CHECK_THROWS_WITH_AS(mha(x, randn_leaf({2, 3, D + 1}, 1), p.w_in, p.b_in, p.w_out, p.b_out, 2, Tensor()),
                       doctest::Contains("does not match query"), Error);
  CHECK_THROWS_WITH_AS(mha(x, x, p.w_in, p.b_in, p.w_out, p.b_out, 3, Tensor()),
                       doctest::Contains("3 heads do not divide the width 8"), Error);
  CHECK_THROWS_WITH_AS(mha(x, x, p.w_out, p.b_in, p.w_out, p.b_out, 2, Tensor()),
                       doctest::Contains("in_proj_weight must be (24, 8)"), Error);
  CHECK_THROWS_WITH_AS(mha(x, x, p.w_in, p.b_out, p.w_out, p.b_out, 2, Tensor()),
                       doctest::Contains("in_proj_bias must be (24)"), Error);
  CHECK_THROWS_WITH_AS(mha(x, x, p.w_in, p.b_in, p.w_in, p.b_out, 2, Tensor()),
                       doctest::Contains("out_proj weight must be (8, 8)"), Error);
  CHECK_THROWS_WITH_AS(mha(x, x, p.w_in, p.b_in, p.w_out, p.b_in, 2, Tensor()),
                       doctest::Contains("out_proj bias must be (8)"), Error);
  CHECK_THROWS_WITH_AS(mha(x, x, p.w_in, p.b_in, p.w_out, p.b_out, 2, Tensor::zeros({2, 4})),
                       doctest::Contains("key_padding_mask must be (N, Lk) = (2, 3)"), Error);
  CHECK_THROWS_WITH_AS(nn::view_attention(x, p.w_in, p.b_in, p.w_out, p.b_out, 2),
                       doctest::Contains("input must be (B, V, L, D)"), Error);
  CHECK_THROWS_WITH_AS(nn::view_attention(randn_leaf({1, 17, 2, D}, 2), p.w_in, p.b_in, p.w_out, p.b_out, 2),
                       doctest::Contains("17 views"), Error);
  CHECK_THROWS_WITH_AS(nn::view_attention(randn_leaf({1, 4, 2, D}, 2), p.w_in, p.b_in, p.w_out, p.b_out, 3),
                       doctest::Contains("3 heads do not divide"), Error);
  CHECK_THROWS_WITH_AS(nn::view_attention(randn_leaf({1, 4, 2, D}, 2), p.w_in, p.b_in, p.w_in, p.b_out, 2),
                       doctest::Contains("out_proj weight must be (8, 8)"), Error);
}

// ---- PyTorch parity (fixtures from tests/fixtures/gen_attention_fixtures.py) ----

namespace {

Tensor load_fixture(const std::string& c, const std::string& k) {
  return m23::testing::Fixture("attention", c)(k);
}

void check_fixture(const std::string& c, bool self) {
  CAPTURE(c);
  std::map<std::string, Tensor> t;
  for (const char* k : {"x", "in_proj_weight", "in_proj_bias", "out_proj_weight", "out_proj_bias"})
    t[k] = fresh_leaf(load_fixture(c, k));
  if (!self) t["memory"] = fresh_leaf(load_fixture(c, "memory"));
  const Tensor mask = load_fixture(c, "mask");
  const int64_t H = static_cast<int64_t>(load_fixture(c, "heads").item());
  const Tensor out =
      nn::multihead_attention(t["x"], self ? t["x"] : t["memory"], t["in_proj_weight"], t["in_proj_bias"],
                              t["out_proj_weight"], t["out_proj_bias"], H, mask);
  expect_close(out, load_fixture(c, "out"), c + " out", 1e-5, 1e-4);
  sum(mul(out, load_fixture(c, "R"))).backward();
  for (const auto& [k, v] : t)
    expect_close(v.grad(), load_fixture(c, "grad_" + k), c + " grad_" + k, 1e-5, 1e-4);
}

}  // namespace

TEST_CASE("parity with torch.nn.MultiheadAttention: self-attention with a key padding mask") {
  check_fixture("self", true);
}

TEST_CASE("parity with torch.nn.MultiheadAttention: cross-attention with a key padding mask") {
  check_fixture("cross", false);
}

TEST_CASE("parity with torch.nn.MultiheadAttention over the views (the peer's mv_attn)") {
  const std::string c = "view";
  std::map<std::string, Tensor> t;
  for (const char* k : {"x", "in_proj_weight", "in_proj_bias", "out_proj_weight", "out_proj_bias"})
    t[k] = fresh_leaf(load_fixture(c, k));
  const int64_t H = static_cast<int64_t>(load_fixture(c, "heads").item());
  const Tensor out = nn::view_attention(t["x"], t["in_proj_weight"], t["in_proj_bias"], t["out_proj_weight"],
                                        t["out_proj_bias"], H);
  expect_close(out, load_fixture(c, "out"), "view out", 1e-5, 1e-4);
  sum(mul(out, load_fixture(c, "R"))).backward();
  for (const auto& [k, v] : t)
    expect_close(v.grad(), load_fixture(c, "grad_" + k), "view grad_" + k, 1e-5, 1e-4);
}

// ---- attention dropout (AttentionDropout) ----

TEST_CASE("attention dropout: central differences with a fixed mask, self and cross") {
  GradCheckOptions opt;
  opt.eps = 1e-2f;
  opt.atol = 3e-3;
  opt.rtol = 2e-2;
  const int64_t N = 2, L = 5, D = 8, H = 2;
  const Params p = make_params(D, 100);
  const Tensor x = randn_leaf({N, L, D}, 101), mem = randn_leaf({N, 4, D}, 102);
  const Tensor mask = length_mask({5, 3}, L), mmask = length_mask({4, 2}, 4);
  // The generator is re-seeded inside f, so every evaluation drops the same probabilities.
  auto self = [&](const TV& v) {
    Generator g(7);
    return nn::multihead_attention(v[0], v[0], v[1], v[2], v[3], v[4], H, mask, {0.3f, &g});
  };
  auto r = check_gradients("self mha, dropout 0.3", self, {x, p.w_in, p.b_in, p.w_out, p.b_out}, opt);
  CHECK_MESSAGE(r.ok, r.message);
  auto cross = [&](const TV& v) {
    Generator g(8);
    return nn::multihead_attention(v[0], v[1], v[2], v[3], v[4], v[5], H, mmask, {0.5f, &g});
  };
  r = check_gradients("cross mha, dropout 0.5", cross, {x, mem, p.w_in, p.b_in, p.w_out, p.b_out}, opt);
  CHECK_MESSAGE(r.ok, r.message);
  // And the mask does matter: dropout changes the output, a different seed changes it again.
  NoGradGuard ng;
  Generator g1(7), g2(7), g3(9);
  const Tensor plain = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask);
  const Tensor a = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask, {0.3f, &g1});
  const Tensor b = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask, {0.3f, &g2});
  const Tensor c = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask, {0.3f, &g3});
  CHECK(bitwise_equal(a, b));
  CHECK_FALSE(bitwise_equal(a, plain));
  CHECK_FALSE(bitwise_equal(a, c));
  // The generator moves on: the next call draws new masks.
  const Tensor a2 = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask, {0.3f, &g1});
  CHECK_FALSE(bitwise_equal(a, a2));
}

TEST_CASE("attention dropout: unbiased (the mean over masks is the undropped output)") {
  // out is linear in the dropped probabilities, and E[keep / (1 - p)] = 1: the mean of K draws
  // approaches the dropout-free output like 1/sqrt(K). Without the 1/(1-p) scale it would stay
  // (1 - p) off.
  const int64_t N = 2, L = 6, D = 8, H = 2, K = 400;
  const Params p = make_params(D, 110);
  NoGradGuard ng;
  const Tensor x = randn_leaf({N, L, D}, 111).detach();
  const Tensor mask = length_mask({6, 4}, L);
  const auto plain = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask).to_vector();
  std::vector<double> mean(plain.size(), 0.0);
  double single = 0;
  Generator g(5);
  for (int64_t k = 0; k < K; ++k) {
    const auto y =
        nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask, {0.4f, &g}).to_vector();
    for (size_t i = 0; i < y.size(); ++i) {
      mean[i] += y[i] / static_cast<double>(K);
      if (k == 0) single = std::max(single, std::fabs(static_cast<double>(y[i]) - plain[i]));
    }
  }
  double worst = 0;
  for (size_t i = 0; i < mean.size(); ++i) worst = std::max(worst, std::fabs(mean[i] - plain[i]));
  CAPTURE(single);
  CAPTURE(worst);
  CHECK(single > 0.05);         // one draw is far off ...
  CHECK(worst < single / 6.0);  // ... the mean of 400 close (1/sqrt(400) = 1/20 of the spread)
}

TEST_CASE("attention dropout: 1 and 2 threads give bitwise the same outputs and gradients") {
  const int64_t N = 6, L = 40, D = 32, H = 4;
  const Params p = make_params(D, 120);
  const Tensor mask = random_mask(N, L, 0.2f, 121);
  const int saved = num_threads();
  std::vector<Tensor> out, grads;
  for (int t : {1, 2}) {
    set_num_threads(t);
    Tensor x = randn_leaf({N, L, D}, 122);
    Generator g(3);
    Tensor y = nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, H, mask, {0.2f, &g});
    sum(y * y).backward();
    out.push_back(y.detach());
    grads.push_back(x.grad());
  }
  set_num_threads(saved);
  CHECK(bitwise_equal(out[0], out[1]));
  CHECK(bitwise_equal(grads[0], grads[1]));
}

TEST_CASE("attention dropout: bad settings are clear errors") {
  const int64_t D = 8;
  const Params p = make_params(D, 130);
  const Tensor x = Tensor::zeros({1, 3, D});
  Generator g(1);
  CHECK_THROWS_WITH_AS(
      nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, 2, Tensor(), {0.2f, nullptr}),
      doctest::Contains("needs a Generator"), Error);
  CHECK_THROWS_WITH_AS(
      nn::multihead_attention(x, x, p.w_in, p.b_in, p.w_out, p.b_out, 2, Tensor(), {1.0f, &g}),
      doctest::Contains("not in [0, 1)"), Error);
}

TEST_CASE("attention with frozen weights: bitwise the same input gradients, nothing for the weights") {
  const int64_t N = 3, L = 7, M = 5, D = 16, H = 2;
  const Tensor x = randn_leaf({N, L, D}, 400), mem = randn_leaf({N, M, D}, 401);
  const Tensor xv = randn_leaf({2, 3, L, D}, 402);
  const Params p = make_params(D, 403);
  Generator g(404);
  const Tensor R = randn({N, L, D}, g), Rv = randn({2, 3, L, D}, g);
  const Tensor tmask = length_mask({7, 5, 3}, L), mmask = length_mask({5, 2, 4}, M);
  // which: 0 all trainable, 1 in-projection frozen, 2 out-projection frozen, 3 all frozen.
  auto grads = [&](int kind, int which) {
    Tensor xi = fresh_leaf(kind == 3 ? xv : x), mi = fresh_leaf(mem);
    TV w = {fresh_leaf(p.w_in), fresh_leaf(p.b_in), fresh_leaf(p.w_out), fresh_leaf(p.b_out)};
    if (which == 1 || which == 3) w[0].requires_grad_(false), w[1].requires_grad_(false);
    if (which == 2 || which == 3) w[2].requires_grad_(false), w[3].requires_grad_(false);
    Tensor out;
    if (kind == 0) out = nn::multihead_attention(xi, xi, w[0], w[1], w[2], w[3], H, tmask);  // split
    if (kind == 1) out = nn::multihead_attention(xi, xi, w[0], w[1], w[2], w[3], H);         // packed
    if (kind == 2) out = nn::multihead_attention(xi, mi, w[0], w[1], w[2], w[3], H, mmask);  // cross
    if (kind == 3) out = nn::view_attention(xi, w[0], w[1], w[2], w[3], H);
    sum(mul(out, kind == 3 ? Rv : R)).backward();
    TV gs = {xi.grad(), kind == 2 ? mi.grad() : Tensor()};
    for (const Tensor& t : w) gs.push_back(t.grad());
    return gs;
  };
  for (int kind = 0; kind < 4; ++kind) {
    CAPTURE(kind);
    const TV all = grads(kind, 0);
    for (int which = 1; which < 4; ++which) {
      CAPTURE(which);
      const TV fz = grads(kind, which);
      CHECK(bitwise_equal(fz[0], all[0]));
      if (kind == 2) CHECK(bitwise_equal(fz[1], all[1]));
      const bool in_frozen = which != 2, out_frozen = which != 1;
      CHECK(fz[2].defined() == !in_frozen);
      CHECK(fz[4].defined() == !out_frozen);
      if (!in_frozen) CHECK(bitwise_equal(fz[2], all[2]));
      if (!out_frozen) CHECK(bitwise_equal(fz[4], all[4]));
    }
  }
}
