#include "apps/train/run.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

#include "apps/progress.h"
#include "apps/train/loss_plot.h"
#include "data/layout.h"
#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::apps {
namespace {

namespace fs = std::filesystem;

struct LogRow {
  int64_t step;
  double loss, grad_norm, seconds;
};

// The rows of an existing log up to `step` (a resumed run continues it).
std::vector<LogRow> read_log(const fs::path& path, int64_t step) {
  std::vector<LogRow> rows;
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);  // header
  while (std::getline(f, line)) {
    LogRow r{};
    if (std::sscanf(line.c_str(), "%ld,%lf,%lf,%lf", &r.step, &r.loss, &r.grad_norm, &r.seconds) == 4 &&
        r.step <= step)
      rows.push_back(r);
  }
  return rows;
}

void write_log(const fs::path& path, const std::vector<LogRow>& rows) {
  std::string text = "step,loss,grad_norm,seconds\n";
  for (const LogRow& r : rows)
    text += fmt::format("{},{:.6g},{:.6g},{:.3f}\n", r.step, r.loss, r.grad_norm, r.seconds);
  write_text_atomic(path, text, "m23-train");
}

// The log first, then the checkpoint: a run killed in between leaves a log ahead of its checkpoint,
// whose extra rows --resume drops (read_log), never one behind it with steps missing for good.
void save_all(const pipeline::Trainer& t, const RunOptions& o, const std::vector<LogRow>& rows) {
  write_log(o.out / "log.csv", rows);
  t.save(o.out / "checkpoint.safetensors");
  if (o.keep) t.save(o.out / fmt::format("checkpoint_{:07d}.safetensors", t.steps_done()));
  std::vector<int64_t> steps;
  std::vector<double> losses;
  for (const LogRow& r : rows) steps.push_back(r.step), losses.push_back(r.loss);
  if (!rows.empty()) write_loss_plot(o.out / "loss.png", steps, losses);
}

void check_dir(const std::string& dir, const char* flag) {
  M23_CHECK(fs::is_directory(dir), "{} {}: no such directory", flag, dir);
}

}  // namespace

pipeline::TrainData read_train_data(const std::string& data, const std::string& data2d,
                                    const std::string& split) {
  pipeline::TrainData d;
  if (!data.empty()) {
    check_dir(data, "--data");
    M23_CHECK(
        fs::is_directory(fs::path(data) / "new_joints") || !fs::is_regular_file(fs::path(data) / "meta.json"),
        "--data {}: a 2D keypoint dataset (meta.json, keypoints2d/); give it as --data2d", data);
    d.clips3d = data::read_clips3d(data, split);
    M23_CHECK(!d.clips3d.empty(), "--data {}: the '{}' split has no clips", data, split);
  }
  if (!data2d.empty()) {
    check_dir(data2d, "--data2d");
    M23_CHECK(fs::is_regular_file(fs::path(data2d) / "meta.json") ||
                  !fs::is_directory(fs::path(data2d) / "new_joints"),
              "--data2d {}: a 3D dataset (HumanML3D layout, new_joints/); give it as --data", data2d);
    d.clips2d = data::read_clips2d(data2d, split);
    M23_CHECK(!d.clips2d.empty(), "--data2d {}: the '{}' split has no clips", data2d, split);
  }
  return d;
}

namespace {

// A digest of every parameter and buffer the checkpoint holds (FNV-1a over the bytes): the ranks of a
// data-parallel run must hold the same model after every step.
uint64_t state_digest(const pipeline::Trainer& t) {
  uint64_t h = 1469598103934665603ULL;
  const auto mix = [&h](const Tensor& p) {
    const Tensor c = p.contiguous();
    const auto* b = reinterpret_cast<const unsigned char*>(c.data());
    for (size_t i = 0; i < static_cast<size_t>(c.numel()) * sizeof(float); ++i)
      h = (h ^ b[i]) * 1099511628211ULL;
  };
  for (const Tensor& p : t.trainable()) mix(p);
  return h;
}

}  // namespace

fs::path run_training(pipeline::Trainer& t, const RunOptions& o) {
  const dist::World& world = dist::World::get();
  const bool root = world.is_root();
  if (!root) {  // a rank of a data-parallel run: the same steps, and rank 0 writes
    while (t.steps_done() < o.steps) {
      t.step();
      if (t.steps_done() % o.save_every == 0 || t.steps_done() == o.steps) {
        const std::vector<uint64_t> d = world.all_gather(state_digest(t));
        (void)d;  // rank 0 compares
      }
    }
    world.barrier();  // rank 0 has written the last checkpoint
    return o.out / "checkpoint.safetensors";
  }
  // Saves, after checking that every rank holds this model.
  const auto checked_save = [&](const std::vector<LogRow>& rows) {
    if (world.size() > 1) {
      const std::vector<uint64_t> d = world.all_gather(state_digest(t));
      for (size_t r = 1; r < d.size(); ++r)
        M23_CHECK(
            d[r] == d[0],
            "data-parallel run: rank {} holds other parameters than rank 0 after step {} (the ranks "
            "diverged: an MPI library whose all-reduce gives ranks different sums? --deterministic-reduce "
            "avoids that)",
            r, t.steps_done());
    }
    save_all(t, o, rows);
  };
  fs::create_directories(o.out);
  // What a killed run left half-written (checkpoint.safetensors.tmp.<pid>.<n>, 16 MB each) goes.
  if (const int n = io_detail::remove_stale_temporaries(o.out); n > 0)
    std::fprintf(stderr, "m23-train: removed %d temporary file(s) a killed run left in %s\n", n,
                 o.out.string().c_str());
  std::vector<LogRow> rows = o.resumed ? read_log(o.out / "log.csv", t.steps_done()) : std::vector<LogRow>{};
  if (o.resumed && !rows.empty() &&
      (rows.back().step != t.steps_done() ||
       rows.back().step - rows.front().step + 1 != static_cast<int64_t>(rows.size())))
    std::fprintf(stderr,
                 "m23-train: warning: %s has %zu rows for steps %lld..%lld, the checkpoint is at step %lld: "
                 "the log has gaps\n",
                 (o.out / "log.csv").string().c_str(), rows.size(), static_cast<long long>(rows.front().step),
                 static_cast<long long>(rows.back().step), static_cast<long long>(t.steps_done()));
  const auto& c = t.config();
  std::fprintf(stderr,
               "m23-train: %s: %lld 3D clips%s%s, %lld video clips%s%s (%s), stage %s, %s, %lld trainable "
               "parameters, batch %lld, lr %g, step %lld -> %lld\n",
               o.out.string().c_str(), static_cast<long long>(c.clips3d), c.data.empty() ? "" : " from ",
               c.data.c_str(), static_cast<long long>(c.clips2d), c.data2d.empty() ? "" : " from ",
               c.data2d.c_str(), c.split.c_str(), to_string(c.stage), t.model().config().str().c_str(),
               static_cast<long long>(t.model().num_parameters(true) + t.text().num_parameters(true)),
               static_cast<long long>(c.batch), c.lr, static_cast<long long>(t.steps_done()),
               static_cast<long long>(o.steps));
  if (t.clips_left_out() > 0)
    std::fprintf(stderr,
                 "m23-train: warning: %lld clips shorter than %lld frames at 30 fps are left out "
                 "(--min-clip-frames)\n",
                 static_cast<long long>(t.clips_left_out()), static_cast<long long>(c.shortest_clip()));
  if (world.size() > 1)
    std::fprintf(
        stderr,
        "m23-train: data-parallel over %d ranks (MPI): %lld samples per rank and step, %lld gradient "
        "buckets (%.1f MB per step)%s\n",
        world.size(), static_cast<long long>(c.batch / world.size()),
        o.reducer ? static_cast<long long>(o.reducer->stats().buckets) : 0LL,
        o.reducer ? o.reducer->stats().bytes / 1e6 : 0.0, "");
  Progress progress(world.size() > 1 ? fmt::format("{} x{} ranks", o.label, world.size()) : o.label, o.steps,
                    t.steps_done());
  const auto t0 = std::chrono::steady_clock::now();
  const double before = rows.empty() ? 0.0 : rows.back().seconds;
  // The progress line's average: the mean loss of the last kMeanOf steps, the resumed log's included.
  constexpr size_t kMeanOf = 100;
  double window = 0;
  for (size_t i = rows.size() - std::min(rows.size(), kMeanOf); i < rows.size(); ++i) window += rows[i].loss;
  while (t.steps_done() < o.steps) {
    const pipeline::StepStats s = t.step();
    const double secs = before + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    rows.push_back({t.steps_done(), s.loss, s.grad_norm, secs});
    window += s.loss;
    if (rows.size() > kMeanOf) window -= rows[rows.size() - 1 - kMeanOf].loss;
    const size_t n = std::min(rows.size(), kMeanOf);
    progress.update(t.steps_done(), fmt::format("loss {:.4f} (mean of last {} {:.4f})", s.loss, n,
                                                window / static_cast<double>(n)));
    if (t.steps_done() % o.save_every == 0 || t.steps_done() == o.steps) checked_save(rows);
  }
  const fs::path ckpt = o.out / "checkpoint.safetensors";
  if (!fs::is_regular_file(ckpt) || rows.empty() || rows.back().step != t.steps_done()) save_all(t, o, rows);
  if (world.size() > 1) {
    world.barrier();
    if (o.reducer && o.reducer->stats().steps > 0) {
      const dist::ReduceStats& r = o.reducer->stats();
      const double steps = static_cast<double>(r.steps);
      std::fprintf(stderr,
                   "m23-train: all-reduce: %.1f MB per step in %lld buckets, %.1f ms per step waiting after "
                   "backward, %.0f%% of buckets started during backward\n",
                   r.bytes / 1e6, static_cast<long long>(r.buckets), 1e3 * r.wait_seconds / steps,
                   100.0 * r.launched_early / (steps * static_cast<double>(r.buckets)));
    }
  }
  std::fprintf(stderr, "m23-train: %s at step %lld\n", ckpt.string().c_str(),
               static_cast<long long>(t.steps_done()));
  return ckpt;
}

}  // namespace m23::apps
