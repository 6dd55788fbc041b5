// eval/metrics: the Fréchet distance against closed forms (diagonal, commuting, a non-commuting
// 2×2 case via tr√M = √(tr M + 2√det M), singular covariances), FID of samples from known
// Gaussians, R-Precision / MM Dist on constructed rankings and on independent embeddings (k/32),
// FID / R-Precision / MM Dist against a numpy implementation (tests/fixtures/gen_eval_fixtures.py),
// Diversity and MultiModality on point sets with known pairwise distances, the replication summary,
// and the errors.
// Eigen with -march=native under GCC 12 trips -Wmaybe-uninitialized (GCC PR 105593; see
// tensor/kernels/gemm_reference.cpp).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <doctest/doctest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "tensor/error.h"
#include "tensor/rng.h"
#include "tests/fixture.h"
#include "tests/test_util.h"

using namespace m23;
using namespace m23::eval;
using m23::testing::error_of;

namespace {

Tensor from_rows(const std::vector<std::vector<double>>& rows) {
  const int64_t n = static_cast<int64_t>(rows.size()), d = static_cast<int64_t>(rows.front().size());
  std::vector<float> v;
  for (const auto& r : rows)
    for (double x : r) v.push_back(static_cast<float>(x));
  return Tensor::from_vector({n, d}, v);
}

// A random orthogonal matrix (Q of the QR of a Gaussian matrix).
Eigen::MatrixXd random_orthogonal(int d, Generator& gen) {
  const auto g = randn({d, d}, gen).to_vector();
  Eigen::MatrixXd a(d, d);
  for (int i = 0; i < d * d; ++i) a.data()[i] = g[static_cast<size_t>(i)];
  return Eigen::HouseholderQR<Eigen::MatrixXd>(a).householderQ();
}

Eigen::MatrixXd random_spd(int d, Generator& gen) {
  const Eigen::MatrixXd q = random_orthogonal(d, gen);
  Eigen::VectorXd ev(d);
  for (int i = 0; i < d; ++i) ev[i] = 0.5 + i;
  return q * ev.asDiagonal() * q.transpose();
}

// Gaussian samples (n, d): mean + z·diag(sd).
Tensor gaussian_samples(int64_t n, const std::vector<double>& mean, const std::vector<double>& sd,
                        Generator& gen) {
  const int64_t d = static_cast<int64_t>(mean.size());
  auto z = randn({n, d}, gen).to_vector();
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < d; ++j) {
      float& x = z[static_cast<size_t>(i * d + j)];
      x = static_cast<float>(mean[static_cast<size_t>(j)] + sd[static_cast<size_t>(j)] * x);
    }
  return Tensor::from_vector({n, d}, z);
}

}  // namespace

TEST_CASE("frechet_distance: diagonal covariances give |dmu|^2 + sum (sigma1 - sigma2)^2") {
  Eigen::VectorXd mu1(4), mu2(4), v1(4), v2(4);
  mu1 << 0.5, -1.0, 2.0, 0.0;
  mu2 << 1.5, 1.0, 2.0, -3.0;
  v1 << 1.0, 4.0, 0.25, 9.0;
  v2 << 4.0, 1.0, 1.0, 9.0;
  double expected = (mu1 - mu2).squaredNorm();
  for (int i = 0; i < 4; ++i) expected += std::pow(std::sqrt(v1[i]) - std::sqrt(v2[i]), 2);
  CHECK(frechet_distance(mu1, v1.asDiagonal().toDenseMatrix(), mu2, v2.asDiagonal().toDenseMatrix()) ==
        doctest::Approx(expected).epsilon(1e-12));
}

TEST_CASE("frechet_distance: commuting covariances (a shared eigenbasis)") {
  Generator gen(7);
  const int d = 6;
  const Eigen::MatrixXd q = random_orthogonal(d, gen);
  Eigen::VectorXd a(d), b(d);
  a << 0.1, 1.0, 2.0, 3.0, 5.0, 0.5;
  b << 2.0, 0.3, 2.0, 7.0, 1.0, 0.5;
  const Eigen::MatrixXd s1 = q * a.asDiagonal() * q.transpose(), s2 = q * b.asDiagonal() * q.transpose();
  const Eigen::VectorXd mu1 = Eigen::VectorXd::Constant(d, 0.3), mu2 = Eigen::VectorXd::Zero(d);
  double expected = mu1.squaredNorm();
  for (int i = 0; i < d; ++i) expected += std::pow(std::sqrt(a[i]) - std::sqrt(b[i]), 2);
  CHECK(frechet_distance(mu1, s1, mu2, s2) == doctest::Approx(expected).epsilon(1e-10));
}

TEST_CASE("frechet_distance: a non-commuting 2x2 case against tr sqrt(M) = sqrt(tr M + 2 sqrt(det M))") {
  Eigen::Matrix2d s1, s2;
  s1 << 2.0, 1.0, 1.0, 2.0;
  s2 << 1.0, 0.0, 0.0, 3.0;
  const Eigen::Matrix2d m = s1 * s2;
  REQUIRE((s1 * s2 - s2 * s1).norm() > 1.0);  // they do not commute
  const double tr_sqrt = std::sqrt(m.trace() + 2.0 * std::sqrt(m.determinant()));
  Eigen::Vector2d mu1(1.0, 2.0), mu2(-1.0, 0.5);
  const double expected = (mu1 - mu2).squaredNorm() + s1.trace() + s2.trace() - 2.0 * tr_sqrt;
  const double fd = frechet_distance(mu1, s1, mu2, s2);
  CHECK(fd == doctest::Approx(expected).epsilon(1e-12));
  CHECK(frechet_distance(mu2, s2, mu1, s1) == doctest::Approx(expected).epsilon(1e-12));
}

TEST_CASE("frechet_distance: identical Gaussians give 0; symmetric in its arguments") {
  Generator gen(11);
  const int d = 8;
  const Eigen::MatrixXd s1 = random_spd(d, gen), s2 = random_spd(d, gen);
  REQUIRE((s1 * s2 - s2 * s1).norm() > 0.1);
  const Eigen::VectorXd mu1 = Eigen::VectorXd::LinSpaced(d, -1.0, 1.0), mu2 = Eigen::VectorXd::Zero(d);
  CHECK(frechet_distance(mu1, s1, mu1, s1) < 1e-9);
  const double ab = frechet_distance(mu1, s1, mu2, s2), ba = frechet_distance(mu2, s2, mu1, s1);
  CHECK(ab > 0.1);
  CHECK(ab == doctest::Approx(ba).epsilon(1e-10));
}

TEST_CASE("frechet_distance: singular covariances are finite, >= 0, and match the closed form") {
  // diag(1, 0, 0) vs diag(0, 4, 0): sum (sigma1 - sigma2)^2 = 1 + 4.
  Eigen::MatrixXd s1 = Eigen::MatrixXd::Zero(3, 3), s2 = Eigen::MatrixXd::Zero(3, 3);
  s1(0, 0) = 1.0;
  s2(1, 1) = 4.0;
  const Eigen::VectorXd z = Eigen::VectorXd::Zero(3);
  CHECK(frechet_distance(z, s1, z, s2) == doctest::Approx(5.0).epsilon(1e-12));
  CHECK(frechet_distance(z, s1, z, s1) == doctest::Approx(0.0).scale(1.0));

  // N < D: rank-deficient sample covariances (rank 4 in 20 dims), rotated so zeros are not exact.
  Generator gen(3);
  const Tensor x = randn({5, 20}, gen), y = randn({6, 20}, gen);
  const GaussianStats sx = gaussian_stats(x), sy = gaussian_stats(y);
  const double fxy = frechet_distance(sx, sy);
  CHECK(std::isfinite(fxy));
  CHECK(fxy > 0.0);
  CHECK(fxy == doctest::Approx(frechet_distance(sy, sx)).epsilon(1e-8));
  const double fxx = frechet_distance(sx, sx);
  CHECK(std::isfinite(fxx));
  CHECK(fxx >= 0.0);
  CHECK(fxx < 1e-6 * sx.cov.trace());
  CHECK(fid(x, x) < 1e-6 * sx.cov.trace());
}

TEST_CASE("gaussian_stats: mean and the N-1 covariance (np.cov rowvar=False)") {
  const Tensor x = from_rows({{1, 2}, {3, 0}, {5, 7}});
  const GaussianStats s = gaussian_stats(x);
  CHECK(s.mean[0] == doctest::Approx(3.0));
  CHECK(s.mean[1] == doctest::Approx(3.0));
  // deviations (-2,-1), (0,-3), (2,4): sums of products / 2
  CHECK(s.cov(0, 0) == doctest::Approx(4.0));
  CHECK(s.cov(1, 1) == doctest::Approx(13.0));
  CHECK(s.cov(0, 1) == doctest::Approx(5.0));
  CHECK(s.cov(1, 0) == doctest::Approx(5.0));
  CHECK(error_of([&] { gaussian_stats(from_rows({{1, 2}})); }).find("at least 2") != std::string::npos);
}

TEST_CASE("fid: large samples from two known Gaussians approach the closed form; fid(X, X) = 0") {
  Generator gen(2024);
  const std::vector<double> mu1 = {0, 0, 0, 0}, sd1 = {1, 2, 3, 1};
  const std::vector<double> mu2 = {1, -1, 0.5, 0}, sd2 = {2, 1, 1, 1};
  const Tensor x = gaussian_samples(40000, mu1, sd1, gen), y = gaussian_samples(40000, mu2, sd2, gen);
  double expected = 0;
  for (size_t j = 0; j < 4; ++j) expected += std::pow(mu1[j] - mu2[j], 2) + std::pow(sd1[j] - sd2[j], 2);
  CHECK(expected == doctest::Approx(8.25));
  CHECK(fid(x, y) == doctest::Approx(expected).epsilon(0.02));
  CHECK(fid(x, x) < 1e-9);
}

TEST_CASE("frechet_distance / fid: errors name the bad argument") {
  Eigen::VectorXd mu = Eigen::VectorXd::Zero(2);
  Eigen::MatrixXd s = Eigen::MatrixXd::Identity(2, 2), bad = s;
  bad(1, 0) = std::nan("");
  CHECK(error_of([&] { frechet_distance(mu, s, mu, bad); }).find("sigma2") != std::string::npos);
  Eigen::VectorXd mu_inf = mu;
  mu_inf[0] = INFINITY;
  CHECK(error_of([&] { frechet_distance(mu_inf, s, mu, s); }).find("mu1") != std::string::npos);
  CHECK(error_of([&] { frechet_distance(mu, s, Eigen::VectorXd::Zero(3), s); }).find("mu2") !=
        std::string::npos);
  Eigen::MatrixXd neg = s;
  neg(0, 0) = -1.0;
  CHECK(error_of([&] { frechet_distance(mu, neg, mu, s); }).find("positive semi-definite") !=
        std::string::npos);
  const Tensor y = from_rows({{0, 1}, {NAN, 2}, {3, 3}});
  CHECK(error_of([&] { fid(from_rows({{0, 1}, {1, 2}}), y); }).find("fid: y") != std::string::npos);
}

TEST_CASE("matching_scores: text = motion + tiny noise gives top-1 = 1 and MM Dist = the noise scale") {
  Generator gen(5);
  const int64_t n = 320, d = 16;
  const double sigma = 1e-3;
  const Tensor motion = randn({n, d}, gen);
  auto t = motion.to_vector();
  const auto noise = randn({n, d}, gen).to_vector();
  for (size_t i = 0; i < t.size(); ++i) t[i] += static_cast<float>(sigma * noise[i]);
  const MatchingScores s = matching_scores(Tensor::from_vector({n, d}, t), motion);
  REQUIRE(s.r_precision.size() == 3);
  CHECK(s.r_precision[0] == 1.0);
  CHECK(s.r_precision[2] == 1.0);
  CHECK(s.rows == n);
  CHECK(s.batches == 10);
  // E|noise| = sigma * E[chi_16] = sigma * sqrt(2) Gamma(8.5) / Gamma(8) = sigma * 3.9375
  CHECK(s.mm_dist == doctest::Approx(sigma * 3.9375).epsilon(0.03));
}

TEST_CASE("matching_scores: independent embeddings give top-k = k/32 and MM Dist = E|z1 - z2|") {
  Generator gen(99);
  const int64_t batches = 400, n = 32 * batches, d = 8;
  const MatchingScores s = matching_scores(randn({n, d}, gen), randn({n, d}, gen));
  for (int k = 1; k <= 3; ++k) {
    const double p = k / 32.0, se = std::sqrt(p * (1 - p) / static_cast<double>(n));
    CAPTURE(k);
    CHECK(std::abs(s.r_precision[static_cast<size_t>(k - 1)] - p) < 4 * se);
  }
  // |z1 - z2| = sqrt(2) chi_8; E[chi_8] = sqrt(2) Gamma(4.5) / Gamma(4) = 2.74157
  CHECK(s.mm_dist == doctest::Approx(std::sqrt(2.0) * 2.74157).epsilon(0.01));
}

TEST_CASE(
    "matching_scores: a hand-built batch with a known rank for every row; the last partial batch is "
    "dropped") {
  // 1-d motions at j = 0..31. Text i at i + offset: offset 0.1 -> rank 0 (own motion nearest),
  // 0.6 -> rank 1 (i+1 nearer), 1.2 -> rank 2 (i+1, i+2), 1.6 -> rank 3 (i+2, i+1, i+3).
  const double offsets[4] = {0.1, 0.6, 1.2, 1.6};
  std::vector<std::vector<double>> text, motion;
  double matched = 0;
  for (int i = 0; i < 32; ++i) {
    const double off = i < 28 ? offsets[i % 4] : 0.1;
    text.push_back({i + off});
    motion.push_back({static_cast<double>(i)});
    matched += off;
  }
  // 31 more rows, all misses, which must not count: not a whole batch.
  for (int i = 0; i < 31; ++i) {
    text.push_back({100.0 + 5 * i});
    motion.push_back({static_cast<double>(i)});
  }
  const MatchingScores s = matching_scores(from_rows(text), from_rows(motion));
  CHECK(s.rows == 32);
  CHECK(s.batches == 1);
  // ranks: 0 x 11 (7 + rows 28..31), 1 x 7, 2 x 7, 3 x 7
  CHECK(s.r_precision[0] == doctest::Approx(11.0 / 32));
  CHECK(s.r_precision[1] == doctest::Approx(18.0 / 32));
  CHECK(s.r_precision[2] == doctest::Approx(25.0 / 32));
  CHECK(s.mm_dist == doctest::Approx(matched / 32).epsilon(1e-6));
  CHECK(matched / 32 == doctest::Approx(24.9 / 32));

  const MatchingScores s4 = matching_scores(from_rows(text), from_rows(motion), 32, 4);
  CHECK(s4.r_precision[3] == doctest::Approx(1.0));
}

TEST_CASE("matching_scores: errors") {
  Generator gen(1);
  const Tensor a = randn({31, 4}, gen), b = randn({31, 4}, gen);
  CHECK(error_of([&] { matching_scores(a, b); }).find("fewer than one batch of 32") != std::string::npos);
  CHECK(error_of([&] {
          matching_scores(a, randn({31, 5}, gen), 8);
        }).find("paired by row") != std::string::npos);
  CHECK(error_of([&] { matching_scores(a, b, 8, 9); }).find("top_k") != std::string::npos);
  CHECK(matching_scores(a, b, 8).rows == 24);
}

TEST_CASE("choice_without_replacement: distinct, in range, uniform, reproducible") {
  Generator g1(42), g2(42);
  const auto a = choice_without_replacement(1000, 300, g1);
  CHECK(a == choice_without_replacement(1000, 300, g2));
  CHECK(std::set<int64_t>(a.begin(), a.end()).size() == 300);
  for (int64_t v : a) CHECK((v >= 0 && v < 1000));
  CHECK(a != choice_without_replacement(1000, 300, g1));  // the generator moved on
  std::vector<int> counts(10, 0);
  Generator g(8);
  const int draws = 20000;
  for (int r = 0; r < draws; ++r)
    for (int64_t v : choice_without_replacement(10, 3, g)) ++counts[static_cast<size_t>(v)];
  for (int c : counts) CHECK(c / static_cast<double>(draws) == doctest::Approx(0.3).epsilon(0.04));
  CHECK(error_of([&] { choice_without_replacement(5, 6, g); }).find("only 5") != std::string::npos);
}

TEST_CASE("diversity: simplex vertices at distance sqrt(2); determinism; too few rows") {
  // The 300 unit vectors of R^300: distinct pairs are sqrt(2) apart. With times = N both index sets
  // are permutations, and a pair (a_j, b_j) contributes sqrt(2) unless a_j == b_j.
  const int64_t n = 300;
  std::vector<float> eye(static_cast<size_t>(n * n), 0.0f);
  for (int64_t i = 0; i < n; ++i) eye[static_cast<size_t>(i * n + i)] = 1.0f;
  const Tensor x = Tensor::from_vector({n, n}, eye);
  Generator g(17), replay(17);
  const double div = diversity(x, g);
  const auto a = choice_without_replacement(n, 300, replay), b = choice_without_replacement(n, 300, replay);
  int distinct = 0;
  for (size_t j = 0; j < a.size(); ++j) distinct += a[j] != b[j];
  CHECK(distinct > 290);
  CHECK(div == doctest::Approx(std::sqrt(2.0) * distinct / 300.0).epsilon(1e-12));

  Generator r1(5), r2(5), r3(6);
  Generator gx(1);
  const Tensor y = randn({500, 8}, gx);
  const double d1 = diversity(y, r1);
  CHECK(d1 == diversity(y, r2));
  CHECK(d1 != diversity(y, r3));
  // E|z1 - z2| for distinct rows of N(0, I_8): sqrt(2) E[chi_8]
  CHECK(d1 == doctest::Approx(std::sqrt(2.0) * 2.74157).epsilon(0.08));
  CHECK(error_of([&] { diversity(randn({299, 8}, gx), r1); }).find("299 rows") != std::string::npos);
  CHECK(diversity(randn({20, 8}, gx), r1, 20) > 0);
}

TEST_CASE("multimodality: generations on scaled simplices; determinism; too few generations") {
  // Text t's generations are s_t * e_g in R^10: distinct generations s_t * sqrt(2) apart.
  const int64_t texts = 3, gens = 10;
  const double scale[3] = {1.0, 2.0, 0.5};
  std::vector<float> v(static_cast<size_t>(texts * gens * gens), 0.0f);
  for (int64_t t = 0; t < texts; ++t)
    for (int64_t g = 0; g < gens; ++g)
      v[static_cast<size_t>((t * gens + g) * gens + g)] = static_cast<float>(scale[t]);
  const Tensor x = Tensor::from_vector({texts, gens, gens}, v);
  Generator g(23), replay(23);
  const double mm = multimodality(x, g);
  const auto a = choice_without_replacement(gens, 10, replay),
             b = choice_without_replacement(gens, 10, replay);
  int distinct = 0;
  for (size_t j = 0; j < a.size(); ++j) distinct += a[j] != b[j];
  const double mean_scale = (1.0 + 2.0 + 0.5) / 3;
  CHECK(mm == doctest::Approx(mean_scale * std::sqrt(2.0) * distinct / 10.0).epsilon(1e-12));

  Generator r1(4), r2(4);
  Generator gx(2);
  const Tensor y = randn({5, 30, 6}, gx);
  CHECK(multimodality(y, r1) == multimodality(y, r2));
  CHECK(error_of([&] {
          multimodality(randn({5, 9, 6}, gx), r1);
        }).find("9 generations") != std::string::npos);
  CHECK(error_of([&] {
          multimodality(randn({5, 6}, gx), r1);
        }).find("num_texts, num_gens, D") != std::string::npos);
}

TEST_CASE("summarize: mean, population std, 1.96 std / sqrt(reps)") {
  const std::vector<double> v = {1.0, 2.0, 3.0, 4.0};
  const Summary s = summarize(v);
  CHECK(s.reps == 4);
  CHECK(s.mean == doctest::Approx(2.5));
  CHECK(s.std == doctest::Approx(std::sqrt(1.25)));
  CHECK(s.interval == doctest::Approx(1.96 * std::sqrt(1.25) / 2.0));
  const std::vector<double> one = {0.611};
  CHECK(summarize(one).std == 0.0);
  CHECK(summarize(one).interval == 0.0);
  CHECK(error_of([] { summarize(std::vector<double>{}); }).find("no replications") != std::string::npos);
}

TEST_CASE("parity: FID, R-Precision and MM Dist against an independent numpy implementation") {
  // tests/fixtures/gen_eval_fixtures.py: 106 paired rows (3 whole batches, 10 dropped), D = 16.
  const m23::testing::Fixture fx("eval", "parity");
  const Tensor text = fx("text"), motion = fx("motion");
  const Tensor gen = fx("gen");
  const auto expected = fx("expected").to_vector();
  REQUIRE(expected.size() == 5);
  CHECK(fid(motion, gen) == doctest::Approx(expected[0]).epsilon(1e-5));
  const MatchingScores s = matching_scores(text, motion);
  CHECK(s.rows == 96);
  for (size_t k = 0; k < 3; ++k) CHECK(s.r_precision[k] == doctest::Approx(expected[1 + k]).epsilon(1e-6));
  CHECK(s.mm_dist == doctest::Approx(expected[4]).epsilon(1e-5));
}

TEST_CASE("the Wilson interval matches its closed form's published values") {
  // Newcombe (1998), Table I: 81/263 -> 0.2553-0.3662; 15/148 -> 0.0624-0.1605; 0/20 -> 0-0.1611.
  Proportion p = wilson_interval(81, 263);
  CHECK(p.low == doctest::Approx(0.2553).epsilon(1e-3));
  CHECK(p.high == doctest::Approx(0.3662).epsilon(1e-3));
  p = wilson_interval(15, 148);
  CHECK(p.low == doctest::Approx(0.0624).epsilon(2e-3));
  CHECK(p.high == doctest::Approx(0.1605).epsilon(1e-3));
  p = wilson_interval(0, 20);
  CHECK(p.low == 0);
  CHECK(p.high == doctest::Approx(0.1611).epsilon(1e-3));
  p = wilson_interval(0, 0);
  CHECK(p.low == 0);
  CHECK(p.high == 1);
  CHECK(error_of([] { wilson_interval(3, 2); }).find("3 of 2") != std::string::npos);
}
