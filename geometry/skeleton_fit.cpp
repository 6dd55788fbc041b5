#include "geometry/skeleton_fit.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "geometry/kinematics.h"
#include "geometry/skeleton.h"
#include "tensor/error.h"

namespace m23::geometry {
namespace {

constexpr int J = kSmpl22Joints;
// Left/right bone pairs of SMPL-22 (by child joint).
constexpr std::array<std::pair<int, int>, 8> kPairs = {
    {{1, 2}, {4, 5}, {7, 8}, {10, 11}, {13, 14}, {16, 17}, {18, 19}, {20, 21}}};
constexpr std::array<int, 4> kFeet = {7, 8, 10, 11};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t n = v.size(), h = n / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(h), v.end());
  const double hi = v[h];
  if (n % 2 == 1) return hi;
  const double lo = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(h));
  return 0.5 * (lo + hi);
}

void check_input(const Positions& P, const SkeletonFitOptions& o) {
  M23_CHECK(P.joints == J && P.frames >= 1, "fit_skeleton: joints must be (F >= 1, 22, 3), got ({}, {}, 3)",
            P.frames, P.joints);
  M23_CHECK(std::isfinite(o.smooth_sigma) && o.smooth_sigma >= 0,
            "fit_skeleton: smooth_sigma {} must be finite and >= 0", o.smooth_sigma);
  for (int64_t f = 0; f < P.frames; ++f)
    for (int64_t j = 0; j < J; ++j)
      M23_CHECK(P(f, j).allFinite(), "fit_skeleton: joint {} of frame {} is not finite", j, f);
}

}  // namespace

const char* anchor_name(SkeletonFitOptions::Anchor a) {
  return a == SkeletonFitOptions::Anchor::Pelvis ? "pelvis" : "mean";
}

SkeletonFit fit_skeleton(const Positions& P, const SkeletonFitOptions& o) {
  check_input(P, o);
  const Skeleton& sk = smpl22();
  const int64_t F = P.frames;
  SkeletonFit fit;

  // 1. Lengths per frame, medians, spread, fallbacks.
  std::vector<std::vector<double>> len(J);  // non-degenerate lengths per bone
  for (int j = 1; j < J; ++j) {
    const int p = sk.parents[static_cast<size_t>(j)];
    for (int64_t f = 0; f < F; ++f) {
      const double l = (P(f, j) - P(f, p)).norm();
      if (l >= kMinBoneLength) len[static_cast<size_t>(j)].push_back(l);
    }
  }
  std::vector<double> L(J, 0.0);
  for (int j = 1; j < J; ++j) {
    const std::vector<double>& v = len[static_cast<size_t>(j)];
    L[static_cast<size_t>(j)] = median(v);
    if (v.empty()) continue;
    const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
    double mean = 0, var = 0;
    for (double x : v) mean += x / static_cast<double>(v.size());
    for (double x : v) var += (x - mean) * (x - mean) / static_cast<double>(v.size());
    const double m = L[static_cast<size_t>(j)];
    fit.input_length_range = std::max(fit.input_length_range, (*hi - *lo) / m);
    fit.input_length_rel_std = std::max(fit.input_length_rel_std, std::sqrt(var) / m);
  }
  const std::vector<double>& ref = humanml3d_reference_bone_lengths();
  std::vector<double> ratios;
  for (int j = 1; j < J; ++j)
    if (L[static_cast<size_t>(j)] >= kMinBoneLength)
      ratios.push_back(L[static_cast<size_t>(j)] / ref[static_cast<size_t>(j)]);
  const double scale = ratios.empty() ? 1.0 : median(ratios);
  for (int j = 1; j < J; ++j)
    if (L[static_cast<size_t>(j)] < kMinBoneLength)
      L[static_cast<size_t>(j)] = ref[static_cast<size_t>(j)] * scale;
  if (o.symmetric)
    for (const auto& [a, b] : kPairs) {
      const double m = 0.5 * (L[static_cast<size_t>(a)] + L[static_cast<size_t>(b)]);
      L[static_cast<size_t>(a)] = L[static_cast<size_t>(b)] = m;
    }
  fit.bone_lengths = L;

  // 2. Unit directions with the degenerate-frame fallback; 3. smoothing.
  std::vector<std::vector<Vec3>> dir(J);
  for (int j = 1; j < J; ++j) {
    const int p = sk.parents[static_cast<size_t>(j)];
    std::vector<Vec3>& d = dir[static_cast<size_t>(j)];
    d.assign(static_cast<size_t>(F), Vec3::Zero());
    std::vector<bool> ok(static_cast<size_t>(F), false);
    int64_t first_ok = -1;
    for (int64_t f = 0; f < F; ++f) {
      const Vec3 v = P(f, j) - P(f, p);
      const double n = v.norm();
      if (n >= kMinBoneLength) {
        d[static_cast<size_t>(f)] = v / n;
        ok[static_cast<size_t>(f)] = true;
        if (first_ok < 0) first_ok = f;
      }
    }
    const Vec3 rest = sk.raw_offsets[static_cast<size_t>(j)].normalized();
    for (int64_t f = 0; f < F; ++f) {
      if (ok[static_cast<size_t>(f)]) continue;
      ++fit.degenerate;
      d[static_cast<size_t>(f)] = f > first_ok && first_ok >= 0 ? d[static_cast<size_t>(f - 1)]  // earlier
                                  : first_ok >= 0               ? d[static_cast<size_t>(first_ok)]
                                                                : rest;
    }
    if (o.smooth_sigma > 0) {
      std::vector<Vec3> s = d;
      gaussian_filter_nearest(s, o.smooth_sigma);
      for (int64_t f = 0; f < F; ++f) {
        const double n = s[static_cast<size_t>(f)].norm();
        if (n > 1e-6) d[static_cast<size_t>(f)] = s[static_cast<size_t>(f)] / n;
      }
    }
  }

  // 4. FK from a root at the origin, then the per-frame translation (anchor), smoothed.
  Positions out(F, J, Vec3::Zero());
  std::vector<Vec3> root(static_cast<size_t>(F));
  for (int64_t f = 0; f < F; ++f) {
    for (const auto& chain : sk.chains)
      for (size_t k = 1; k < chain.size(); ++k) {
        const int j = chain[k], p = chain[k - 1];
        out(f, j) =
            out(f, p) + L[static_cast<size_t>(j)] * dir[static_cast<size_t>(j)][static_cast<size_t>(f)];
      }
    if (o.anchor == SkeletonFitOptions::Anchor::Pelvis) {
      root[static_cast<size_t>(f)] = P(f, 0);
    } else {
      Vec3 c = Vec3::Zero();
      for (int j = 0; j < J; ++j) c += (P(f, j) - out(f, j)) / J;
      root[static_cast<size_t>(f)] = c;
    }
  }
  gaussian_filter_nearest(root, o.smooth_sigma);
  for (int64_t f = 0; f < F; ++f)
    for (int j = 0; j < J; ++j) out(f, j) += root[static_cast<size_t>(f)];

  // 5. The floor: the median over frames of the frame's lowest joint, input vs fit.
  if (o.keep_floor) {
    std::vector<double> in_low(static_cast<size_t>(F)), out_low(static_cast<size_t>(F));
    for (int64_t f = 0; f < F; ++f) {
      double a = INFINITY, b = INFINITY;
      for (int j = 0; j < J; ++j) {
        a = std::min(a, P(f, j).y());
        b = std::min(b, out(f, j).y());
      }
      in_low[static_cast<size_t>(f)] = a;
      out_low[static_cast<size_t>(f)] = b;
    }
    const double dy = median(in_low) - median(out_low);
    for (Vec3& v : out.data) v.y() += dy;
  }

  // Report.
  double sum = 0, fsum = 0;
  for (int64_t f = 0; f < F; ++f)
    for (int j = 0; j < J; ++j) {
      const double e = (out(f, j) - P(f, j)).norm();
      sum += e;
      fit.max_displacement = std::max(fit.max_displacement, e);
      if (std::find(kFeet.begin(), kFeet.end(), j) != kFeet.end()) {
        fsum += e;
        fit.max_foot_displacement = std::max(fit.max_foot_displacement, e);
      }
    }
  fit.mean_displacement = sum / static_cast<double>(F * J);
  fit.mean_foot_displacement = fsum / static_cast<double>(F * static_cast<int64_t>(kFeet.size()));
  fit.joints = std::move(out);
  return fit;
}

SkeletonFit fit_skeleton(const Tensor& joints, const SkeletonFitOptions& options) {
  M23_CHECK(joints.defined() && joints.ndim() == 3 && joints.size(0) >= 1 && joints.size(1) == J &&
                joints.size(2) == 3,
            "fit_skeleton: joints must be (F >= 1, 22, 3), got {}",
            joints.defined() ? joints.shape() : Shape{});
  return fit_skeleton(positions_from_tensor(joints, "fit_skeleton: joints"), options);
}

double max_bone_length_range(const Positions& P) {
  M23_CHECK(P.joints == J, "max_bone_length_range: {} joints per frame, need 22", P.joints);
  const Skeleton& sk = smpl22();
  double worst = 0;
  for (int j = 1; j < J; ++j) {
    double lo = INFINITY, hi = -INFINITY;
    for (int64_t f = 0; f < P.frames; ++f) {
      const double l = (P(f, j) - P(f, sk.parents[static_cast<size_t>(j)])).norm();
      lo = std::min(lo, l);
      hi = std::max(hi, l);
    }
    if (P.frames > 0) worst = std::max(worst, hi - lo);
  }
  return worst;
}

}  // namespace m23::geometry
