// Eigen's AVX-512 reductions, inlined with -march=native, trip -Wmaybe-uninitialized and
// -Wuninitialized (GCC PR 105593): silenced for this file only, as in geometry/triangulation.cpp.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "tensor/error.h"

namespace m23::eval {

namespace {

void check_finite(const Eigen::Ref<const Eigen::MatrixXd>& m, const char* where, const char* what) {
  M23_CHECK(m.allFinite(), "{}: {} has non-finite (NaN or Inf) entries", where, what);
}

// The eigenvalues of a symmetric matrix, checked to be >= 0 up to round-off, then clamped to 0.
Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> psd_eigen(const Eigen::MatrixXd& m, const char* what) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(m);
  M23_CHECK(es.info() == Eigen::Success, "frechet_distance: the eigendecomposition of {} failed", what);
  const Eigen::VectorXd& ev = es.eigenvalues();
  const double scale = ev.size() ? ev.cwiseAbs().maxCoeff() : 0.0;
  M23_CHECK(ev.size() == 0 || ev.minCoeff() >= -1e-8 * scale - 1e-300,
            "frechet_distance: {} is not positive semi-definite (eigenvalue {} with max |eigenvalue| {})",
            what, ev.minCoeff(), scale);
  return es;
}

double row_distance(const RowMatrix& a, int64_t i, const RowMatrix& b, int64_t j) {
  return (a.row(i) - b.row(j)).norm();
}

}  // namespace

RowMatrix to_matrix(const Tensor& x, const char* what) {
  M23_CHECK(x.defined(), "{}: an undefined tensor", what);
  M23_CHECK(x.ndim() == 2, "{}: expected an (N, D) matrix, got {} dims", what, x.ndim());
  const Tensor c = x.contiguous();
  const int64_t n = c.size(0), d = c.size(1);
  RowMatrix m(n, d);
  const float* p = c.data();
  for (int64_t i = 0; i < n * d; ++i) m.data()[i] = static_cast<double>(p[i]);
  M23_CHECK(m.allFinite(), "{}: the ({}, {}) embeddings have non-finite (NaN or Inf) entries", what, n, d);
  return m;
}

GaussianStats gaussian_stats(const RowMatrix& x) {
  M23_CHECK(x.rows() >= 2, "gaussian_stats: {} rows, a covariance needs at least 2", x.rows());
  M23_CHECK(x.cols() >= 1, "gaussian_stats: rows of dimension 0");
  check_finite(x, "gaussian_stats", "the samples");
  GaussianStats s;
  s.mean = x.colwise().mean().transpose();
  const Eigen::MatrixXd centred = x.rowwise() - s.mean.transpose();
  s.cov = (centred.transpose() * centred) / static_cast<double>(x.rows() - 1);
  return s;
}

GaussianStats gaussian_stats(const Tensor& x) { return gaussian_stats(to_matrix(x, "gaussian_stats")); }

double frechet_distance(const Eigen::VectorXd& mu1, const Eigen::MatrixXd& s1, const Eigen::VectorXd& mu2,
                        const Eigen::MatrixXd& s2) {
  const int64_t d = mu1.size();
  M23_CHECK(d >= 1, "frechet_distance: mu1 is empty");
  M23_CHECK(mu2.size() == d, "frechet_distance: mu1 has {} entries, mu2 {}", d, mu2.size());
  M23_CHECK(s1.rows() == d && s1.cols() == d,
            "frechet_distance: sigma1 is ({}, {}), expected ({}, {}) as mu1", s1.rows(), s1.cols(), d, d);
  M23_CHECK(s2.rows() == d && s2.cols() == d,
            "frechet_distance: sigma2 is ({}, {}), expected ({}, {}) as mu1", s2.rows(), s2.cols(), d, d);
  check_finite(mu1, "frechet_distance", "mu1");
  check_finite(mu2, "frechet_distance", "mu2");
  check_finite(s1, "frechet_distance", "sigma1");
  check_finite(s2, "frechet_distance", "sigma2");
  const Eigen::MatrixXd a1 = 0.5 * (s1 + s1.transpose());
  const Eigen::MatrixXd a2 = 0.5 * (s2 + s2.transpose());

  // √S1 = V diag(√λ) Vᵀ, then tr((S1 S2)^{1/2}) = Σ √eig(√S1 S2 √S1) (S1 S2 is similar to it).
  const auto e1 = psd_eigen(a1, "sigma1");
  psd_eigen(a2, "sigma2");
  const Eigen::VectorXd root = e1.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  const Eigen::MatrixXd sqrt1 = e1.eigenvectors() * root.asDiagonal() * e1.eigenvectors().transpose();
  Eigen::MatrixXd inner = sqrt1 * a2 * sqrt1;
  inner = 0.5 * (inner + inner.transpose()).eval();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ei(inner, Eigen::EigenvaluesOnly);
  M23_CHECK(ei.info() == Eigen::Success,
            "frechet_distance: the eigendecomposition of sqrt(sigma1) sigma2 "
            "sqrt(sigma1) failed");
  const double tr_covmean = ei.eigenvalues().cwiseMax(0.0).cwiseSqrt().sum();

  const double fd = (mu1 - mu2).squaredNorm() + a1.trace() + a2.trace() - 2.0 * tr_covmean;
  M23_CHECK(std::isfinite(fd), "frechet_distance: the result is not finite ({})", fd);
  return std::max(fd, 0.0);
}

double frechet_distance(const GaussianStats& a, const GaussianStats& b) {
  return frechet_distance(a.mean, a.cov, b.mean, b.cov);
}

double fid(const Tensor& x, const Tensor& y) {
  const RowMatrix mx = to_matrix(x, "fid: x"), my = to_matrix(y, "fid: y");
  M23_CHECK(mx.cols() == my.cols(), "fid: x has {} columns, y {}", mx.cols(), my.cols());
  return frechet_distance(gaussian_stats(mx), gaussian_stats(my));
}

MatchingScores matching_scores(const Tensor& text, const Tensor& motion, int64_t batch_size, int top_k) {
  const RowMatrix t = to_matrix(text, "matching_scores: text");
  const RowMatrix m = to_matrix(motion, "matching_scores: motion");
  M23_CHECK(t.rows() == m.rows() && t.cols() == m.cols(),
            "matching_scores: text is ({}, {}), motion ({}, {}); they must be paired by row", t.rows(),
            t.cols(), m.rows(), m.cols());
  M23_CHECK(batch_size >= 1, "matching_scores: batch_size {} must be >= 1", batch_size);
  M23_CHECK(top_k >= 1 && top_k <= batch_size, "matching_scores: top_k {} must be in [1, batch_size {}]",
            top_k, batch_size);
  M23_CHECK(t.rows() >= batch_size,
            "matching_scores: {} rows, fewer than one batch of {} (the last partial batch is dropped)",
            t.rows(), batch_size);

  MatchingScores out;
  out.batches = t.rows() / batch_size;
  out.rows = out.batches * batch_size;
  std::vector<int64_t> hits(static_cast<size_t>(top_k), 0);
  double matched = 0;
  std::vector<double> dist(static_cast<size_t>(batch_size));
  for (int64_t b = 0; b < out.batches; ++b) {
    const int64_t r0 = b * batch_size;
    for (int64_t i = 0; i < batch_size; ++i) {
      for (int64_t j = 0; j < batch_size; ++j)
        dist[static_cast<size_t>(j)] = row_distance(t, r0 + i, m, r0 + j);
      const double own = dist[static_cast<size_t>(i)];
      matched += own;
      // Rank of motion i among the batch for text i (0 = nearest); ties go to the lower index,
      // as a stable argsort.
      int64_t rank = 0;
      for (int64_t j = 0; j < batch_size; ++j) {
        const double dj = dist[static_cast<size_t>(j)];
        if (dj < own || (dj == own && j < i)) ++rank;
      }
      for (int k = 0; k < top_k; ++k)
        if (rank <= k) ++hits[static_cast<size_t>(k)];
    }
  }
  out.r_precision.resize(static_cast<size_t>(top_k));
  for (int k = 0; k < top_k; ++k)
    out.r_precision[static_cast<size_t>(k)] =
        static_cast<double>(hits[static_cast<size_t>(k)]) / static_cast<double>(out.rows);
  out.mm_dist = matched / static_cast<double>(out.rows);
  return out;
}

std::vector<int64_t> choice_without_replacement(int64_t n, int64_t count, Generator& gen) {
  M23_CHECK(n >= 0 && count >= 0, "choice_without_replacement: n {} and count {} must be >= 0", n, count);
  M23_CHECK(count <= n, "choice_without_replacement: {} distinct indices from only {}", count, n);
  std::vector<int64_t> idx(static_cast<size_t>(n));
  std::iota(idx.begin(), idx.end(), int64_t{0});
  const uint64_t first = gen.reserve(static_cast<uint64_t>(count));
  for (int64_t j = 0; j < count; ++j) {
    const uint64_t c = first + static_cast<uint64_t>(j);
    // A distinct word in the counter keeps these draws apart from rand()/randn() on the same stream.
    const auto w =
        philox4x32({static_cast<uint32_t>(c), static_cast<uint32_t>(c >> 32), 0x65766131u, 0u}, gen.seed());
    const uint64_t r = (static_cast<uint64_t>(w[0]) << 32) | w[1];
    const int64_t pick = j + static_cast<int64_t>(r % static_cast<uint64_t>(n - j));
    std::swap(idx[static_cast<size_t>(j)], idx[static_cast<size_t>(pick)]);
  }
  idx.resize(static_cast<size_t>(count));
  return idx;
}

double diversity(const Tensor& x, Generator& gen, int64_t times) {
  const RowMatrix m = to_matrix(x, "diversity");
  M23_CHECK(times >= 1, "diversity: times {} must be >= 1", times);
  M23_CHECK(m.rows() >= times, "diversity: {} rows, fewer than the {} distinct rows each index set needs",
            m.rows(), times);
  const auto a = choice_without_replacement(m.rows(), times, gen);
  const auto b = choice_without_replacement(m.rows(), times, gen);
  double sum = 0;
  for (size_t j = 0; j < a.size(); ++j) sum += row_distance(m, a[j], m, b[j]);
  return sum / static_cast<double>(times);
}

double multimodality(const Tensor& x, Generator& gen, int64_t times) {
  M23_CHECK(x.defined() && x.ndim() == 3,
            "multimodality: expected embeddings (num_texts, num_gens, D), got {} dims",
            x.defined() ? x.ndim() : 0);
  const int64_t texts = x.size(0), gens = x.size(1), d = x.size(2);
  M23_CHECK(texts >= 1, "multimodality: no texts");
  M23_CHECK(times >= 1, "multimodality: times {} must be >= 1", times);
  M23_CHECK(gens >= times,
            "multimodality: {} generations per text, fewer than the {} distinct ones each index "
            "set needs",
            gens, times);
  const RowMatrix m = to_matrix(x.reshape({texts * gens, d}), "multimodality");
  const auto a = choice_without_replacement(gens, times, gen);
  const auto b = choice_without_replacement(gens, times, gen);
  double sum = 0;
  for (int64_t t = 0; t < texts; ++t)
    for (size_t j = 0; j < a.size(); ++j) sum += row_distance(m, t * gens + a[j], m, t * gens + b[j]);
  return sum / static_cast<double>(texts * times);
}

Summary summarize(std::span<const double> values) {
  M23_CHECK(!values.empty(), "summarize: no replications");
  Summary s;
  s.reps = static_cast<int64_t>(values.size());
  for (double v : values) M23_CHECK(std::isfinite(v), "summarize: a non-finite replication value {}", v);
  s.mean = std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(s.reps);
  double q = 0;
  for (double v : values) q += (v - s.mean) * (v - s.mean);
  s.std = std::sqrt(q / static_cast<double>(s.reps));
  s.interval = 1.96 * s.std / std::sqrt(static_cast<double>(s.reps));
  return s;
}

Proportion wilson_interval(int64_t k, int64_t n, double z) {
  M23_CHECK(n >= 0 && k >= 0 && k <= n, "wilson_interval: {} of {}", k, n);
  if (n == 0) return {0, 0, 1};
  const double nn = static_cast<double>(n), p = static_cast<double>(k) / nn, z2 = z * z;
  const double centre = (p + z2 / (2 * nn)) / (1 + z2 / nn);
  const double half = z * std::sqrt(p * (1 - p) / nn + z2 / (4 * nn * nn)) / (1 + z2 / nn);
  return {p, std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

}  // namespace m23::eval
