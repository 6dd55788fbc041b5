#pragma once
// The HumanML3D evaluation metrics of Guo et al. 2022 (SPEC §8), on embeddings that the evaluator's
// text and motion encoders produced: FID (Fréchet distance of the embedding Gaussians), R-Precision
// and MM Dist (in batches of 32 paired rows), Diversity (300 random pairs), MultiModality (pairs of
// generations of one text), and the mean ± 1.96·std/√reps summary over replications.
//
// Embeddings are row-major float32 tensors (N, D) (any strides); all arithmetic is in double.
// Non-finite inputs are an m23::Error naming the argument. Random pair draws follow
// np.random.choice(N, times, replace=False) (each index set without replacement) from an
// m23::Generator, so a seed gives the same answer on every run.
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Dense>

#include "tensor/rng.h"
#include "tensor/tensor.h"

namespace m23::eval {

// Row-major (N, D) doubles, the working form of an embedding matrix.
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A float tensor (N, D) as doubles; `what` names the argument in errors (not 2-d, non-finite).
RowMatrix to_matrix(const Tensor& x, const char* what);

// ---- FID ----

struct GaussianStats {
  Eigen::VectorXd mean;  // (D)
  Eigen::MatrixXd cov;   // (D, D), denominator N - 1 (np.cov(X, rowvar=False))
};

// Mean and covariance of the rows of X (N, D), N >= 2.
GaussianStats gaussian_stats(const Tensor& x);
GaussianStats gaussian_stats(const RowMatrix& x);

// ‖μ1 − μ2‖² + tr(S1 + S2 − 2·(S1 S2)^{1/2}). tr((S1 S2)^{1/2}) is computed as
// tr((√S1 S2 √S1)^{1/2}) with symmetric eigendecompositions whose round-off negative eigenvalues
// are clamped to 0, so singular covariances (N < D) give a finite answer; the result is clamped
// to >= 0. Errors: mismatched sizes, non-finite entries, a covariance that is clearly not positive
// semi-definite (an eigenvalue below -1e-8·max|λ|).
double frechet_distance(const Eigen::VectorXd& mu1, const Eigen::MatrixXd& s1, const Eigen::VectorXd& mu2,
                        const Eigen::MatrixXd& s2);
double frechet_distance(const GaussianStats& a, const GaussianStats& b);
// Fréchet distance of the Gaussians fitted to the rows of x (N, D) and y (M, D).
double fid(const Tensor& x, const Tensor& y);

// ---- R-Precision and MM Dist ----

struct MatchingScores {
  std::vector<double> r_precision;  // [k-1]: fraction of rows whose motion is among the k nearest
  double mm_dist = 0;               // mean distance of the matched text/motion pairs
  int64_t rows = 0;                 // rows used (whole batches only)
  int64_t batches = 0;
};

// text (N, D) and motion (N, D) are paired by row. In consecutive batches of `batch_size` rows
// (a last partial batch is dropped, as the original's drop_last loader), the Euclidean distances
// of every text to every motion of the batch are ranked (ties by index); row i is a top-k hit if
// motion i is among the k nearest to text i (k = 1..top_k). Error if N < batch_size.
MatchingScores matching_scores(const Tensor& text, const Tensor& motion, int64_t batch_size = 32,
                               int top_k = 3);

// ---- Diversity and MultiModality ----

// `count` distinct indices in [0, n), in random order (a partial Fisher–Yates shuffle).
std::vector<int64_t> choice_without_replacement(int64_t n, int64_t count, Generator& gen);

// Mean Euclidean distance of `times` pairs (x[a_j], x[b_j]), a and b each `times` distinct rows of
// x (N, D). Error if N < times.
double diversity(const Tensor& x, Generator& gen, int64_t times = 300);

// x (num_texts, num_gens, D): the same `times` pairs of generation indices (each set distinct) for
// every text, as the original; the mean distance over texts and pairs. Error if num_gens < times.
double multimodality(const Tensor& x, Generator& gen, int64_t times = 10);

// ---- replications ----

struct Summary {
  double mean = 0;
  double std = 0;       // population (ddof 0, as np.std)
  double interval = 0;  // 1.96 · std / √reps: the half-width of the 95% interval
  int64_t reps = 0;
};
// Error on an empty list or non-finite values.
Summary summarize(std::span<const double> values);

// ---- proportions ----

// The Wilson score interval of a proportion k / n at z (1.96: 95%); n = 0 gives [0, 1].
struct Proportion {
  double share = 0, low = 0, high = 1;
};
Proportion wilson_interval(int64_t k, int64_t n, double z = 1.96);

}  // namespace m23::eval
