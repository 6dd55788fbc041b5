#include "data/import_common.h"

#include <fmt/format.h>
#include <omp.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <mutex>
#include <set>
#include <unordered_map>

#include "data/layout_detail.h"
#include "data/stager.h"
#include "geometry/retarget.h"
#include "tensor/error.h"
#include "tensor/hash.h"
#include "tensor/io_common.h"

namespace m23::data {
using geometry::positions_from_tensor;
using geometry::to_humanml3d_convention;

namespace fs = std::filesystem;

std::string ImportSummary::line(std::string_view op) const {
  std::string s =
      fmt::format("{}: {} clips, {} frames, {:.2f} h of motion", op, clips, frames, motion_seconds / 3600.0);
  int64_t n_skipped = 0;
  for (const auto& [reason, n] : skipped) n_skipped += n;
  if (n_skipped == 0) {
    s += ", 0 skipped";
  } else {
    s += fmt::format(", {} skipped (", n_skipped);
    bool first = true;
    for (const auto& [reason, n] : skipped) {
      s += fmt::format("{}{} {}", first ? "" : ", ", n, reason);
      first = false;
    }
    s += ")";
  }
  for (const auto& [reason, n] : remarks) s += fmt::format(", {} {}", n, reason);
  s += fmt::format(", {:.1f} s", wall_seconds);
  return s;
}

void for_each_clip(int64_t n, const std::function<void(int64_t)>& fn, std::string_view progress) {
  std::mutex mu;
  int64_t first_failed = n;
  std::exception_ptr error;
  std::atomic<int64_t> done{0};
  const auto start = std::chrono::steady_clock::now();
  double last_print = 0;
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t i = 0; i < n; ++i) {
    try {
      fn(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu);
      if (i < first_failed) {
        first_failed = i;
        error = std::current_exception();
      }
    }
    const int64_t k = ++done;
    if (!progress.empty()) {
      std::lock_guard<std::mutex> lock(mu);
      const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (t - last_print >= 1.0 || k == n) {
        last_print = t;
        std::fprintf(stderr, "\r%.*s: %lld/%lld clips%s", static_cast<int>(progress.size()), progress.data(),
                     static_cast<long long>(k), static_cast<long long>(n), k == n ? "\n" : "");
        std::fflush(stderr);
      }
    }
  }
  if (error) std::rethrow_exception(error);
}

std::vector<Clip3D> split_long_clip(Clip3D clip, double max_seconds) {
  const int64_t F = clip.joints.frames;
  // Strictly shorter than max_seconds: HumanML3D's loader keeps clips of 40 <= F < 200 frames.
  const int64_t max_frames =
      max_seconds > 0 ? static_cast<int64_t>(std::ceil(max_seconds * clip.fps - 1e-9)) - 1 : F;
  std::vector<Clip3D> out;
  if (F <= max_frames || max_frames < 1) {
    out.push_back(std::move(clip));
    return out;
  }
  const int64_t pieces = (F + max_frames - 1) / max_frames;
  const int64_t J = clip.joints.joints;
  int64_t begin = 0;
  for (int64_t p = 0; p < pieces; ++p) {
    // Equal lengths: the first F % pieces segments get one frame more.
    const int64_t len = F / pieces + (p < F % pieces ? 1 : 0);
    Tensor seg = Tensor::empty({len, J, 3});
    float* d = seg.data();
    for (int64_t f = 0; f < len; ++f)
      for (int64_t j = 0; j < J; ++j)
        for (int c = 0; c < 3; ++c) d[(f * J + j) * 3 + c] = static_cast<float>(clip.joints(begin + f, j)[c]);
    Clip3D s;
    s.name = fmt::format("{}_{:03d}", clip.name, p);
    s.fps = clip.fps;
    s.captions = clip.captions;
    s.joints = positions_from_tensor(to_humanml3d_convention(seg), s.name);
    out.push_back(std::move(s));
    begin += len;
  }
  return out;
}

void write_name_list(const fs::path& path, const std::vector<std::string>& names) {
  std::string text;
  for (const auto& n : names) text += n + "\n";
  write_text_atomic(path, text, "write_name_list");
}

void write_imported(const fs::path& dir, const Imported3D& data) {
  StagingDir stage(dir, "write_imported");
  detail::write_dataset3d_files(stage.path(), data.clips, data.splits);
  if (!data.holdout.empty()) write_name_list(stage.path() / "holdout.txt", data.holdout);
  if (!data.licence.empty()) write_licence(stage.path(), data.licence);
  stage.commit();
}

void write_imported(const fs::path& dir, const Imported2D& data) {
  StagingDir stage(dir, "write_imported");
  detail::write_dataset2d_files(stage.path(), data.clips, data.splits);
  if (!data.licence.empty()) write_licence(stage.path(), data.licence);
  stage.commit();
}

uint64_t name_hash(std::string_view name, uint64_t seed) {
  // The offset basis is one digit short of FNV's (kept: the imported datasets' captions and cameras
  // depend on it); the final avalanche makes names differing in the last byte differ in every bit.
  return mix64(fnv1a(name, 1469598103934665603ull ^ (seed * 0x9E3779B97F4A7C15ull)));
}

Splits expand_splits(const Splits& by_clip,
                     const std::vector<std::pair<std::string, std::string>>& segment_parent) {
  std::unordered_map<std::string, int> where;
  for (const auto& n : by_clip.train) where[n] = 0;
  for (const auto& n : by_clip.val) where[n] = 1;
  for (const auto& n : by_clip.test) where[n] = 2;
  Splits out;
  for (const auto& [seg, parent] : segment_parent) {
    const auto it = where.find(parent);
    if (it == where.end()) continue;
    (it->second == 0 ? out.train : it->second == 1 ? out.val : out.test).push_back(seg);
  }
  return out;
}

}  // namespace m23::data
