#include <fmt/format.h>

#include <chrono>
#include <cstring>
#include <unordered_map>

#include "dist/dist.h"
#include "tensor/error.h"

#ifdef M23_HAVE_MPI
#include <mpi.h>

#include "dist/mpi_check.h"
using m23::dist::detail::check_mpi;
#endif

namespace m23::dist {

struct GradientReducer::Bucket {
  std::vector<size_t> params;   // indices into params_
  std::vector<size_t> offsets;  // each one's offset in buf (floats)
  std::vector<float> buf, gathered;
  size_t pending = 0;  // parameters of this step not yet complete
  bool launched = false, early = false;
#ifdef M23_HAVE_MPI
  MPI_Request req = MPI_REQUEST_NULL;
#endif
};

struct GradientReducer::Index {
  std::unordered_map<const AutogradMeta*, std::pair<size_t, size_t>> where;  // meta -> (bucket, param)
  std::vector<char> ready;                                                   // per param, this step
};

namespace {}  // namespace

GradientReducer::GradientReducer(const World& world, std::vector<Tensor> params, ReduceOptions options)
    : world_(world), params_(std::move(params)), options_(options), index_(std::make_unique<Index>()) {
  M23_CHECK(options_.bucket_bytes >= sizeof(float), "GradientReducer: bucket of {} bytes",
            options_.bucket_bytes);
  // From the last parameter to the first: the order backward completes them in.
  Bucket cur;
  size_t floats = 0;
  for (size_t k = params_.size(); k-- > 0;) {
    const Tensor& p = params_[k];
    M23_CHECK(p.defined() && p.meta(), "GradientReducer: parameter {} is not a leaf that requires grad", k);
    cur.offsets.push_back(floats);
    cur.params.push_back(k);
    floats += static_cast<size_t>(p.numel());
    if (floats * sizeof(float) >= options_.bucket_bytes) {
      cur.buf.resize(floats);
      buckets_.push_back(std::move(cur));
      cur = Bucket();
      floats = 0;
    }
  }
  if (!cur.params.empty()) {
    cur.buf.resize(floats);
    buckets_.push_back(std::move(cur));
  }
  for (size_t b = 0; b < buckets_.size(); ++b)
    for (size_t i : buckets_[b].params) index_->where[params_[i].meta().get()] = {b, i};
  index_->ready.assign(params_.size(), 0);
  for (const Bucket& b : buckets_) stats_.bytes += static_cast<double>(b.buf.size() * sizeof(float));
  stats_.buckets = static_cast<int64_t>(buckets_.size());
}

GradientReducer::~GradientReducer() = default;

GradReadyFn GradientReducer::hook() {
  return [this](const AutogradMeta& leaf) { note_ready(leaf); };
}

void GradientReducer::note_ready(const AutogradMeta& leaf) {
  if (!in_step_) {  // the first gradient of a step
    in_step_ = true;
    for (Bucket& b : buckets_) {
      b.pending = b.params.size();
      b.launched = b.early = false;
    }
    std::fill(index_->ready.begin(), index_->ready.end(), 0);
    next_launch_ = 0;
  }
  const auto it = index_->where.find(&leaf);
  if (it == index_->where.end()) return;  // not a parameter this reducer sums
  const auto [b, i] = it->second;
  if (index_->ready[i]) return;
  index_->ready[i] = 1;
  --buckets_[b].pending;
  while (next_launch_ < buckets_.size() && buckets_[next_launch_].pending == 0) {
    buckets_[next_launch_].early = true;
    launch(next_launch_++);
  }
  progress();
}

void GradientReducer::launch(size_t bi) {
  Bucket& b = buckets_[bi];
  for (size_t j = 0; j < b.params.size(); ++j) {
    const Tensor g = params_[b.params[j]].grad();
    float* dst = b.buf.data() + b.offsets[j];
    const size_t n = static_cast<size_t>(params_[b.params[j]].numel());
    if (g.defined()) {
      const Tensor c = g.contiguous();
      std::memcpy(dst, c.data(), n * sizeof(float));
    } else {
      std::memset(dst, 0, n * sizeof(float));
    }
  }
  b.launched = true;
#ifdef M23_HAVE_MPI
  if (world_.size() > 1) {
    const int n = static_cast<int>(b.buf.size());
    if (options_.deterministic) {
      b.gathered.resize(b.buf.size() * static_cast<size_t>(world_.size()));
      check_mpi(
          MPI_Iallgather(b.buf.data(), n, MPI_FLOAT, b.gathered.data(), n, MPI_FLOAT, MPI_COMM_WORLD, &b.req),
          "MPI_Iallgather");
    } else {
      check_mpi(MPI_Iallreduce(MPI_IN_PLACE, b.buf.data(), n, MPI_FLOAT, MPI_SUM, MPI_COMM_WORLD, &b.req),
                "MPI_Iallreduce");
    }
  }
#endif
}

void GradientReducer::progress() {
#ifdef M23_HAVE_MPI
  // OpenMPI advances non-blocking collectives when the process calls into MPI: a test per
  // completed gradient lets the buckets in flight move during the backward pass.
  for (size_t k = 0; k < next_launch_; ++k) {
    Bucket& b = buckets_[k];
    if (b.req == MPI_REQUEST_NULL) continue;
    int done = 0;
    check_mpi(MPI_Test(&b.req, &done, MPI_STATUS_IGNORE), "MPI_Test");
  }
#endif
}

void GradientReducer::finish() {
  if (!in_step_) {  // no gradient was reported (no hook installed): a fresh step
    for (Bucket& b : buckets_) b.launched = b.early = false;
    next_launch_ = 0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (next_launch_ < buckets_.size()) launch(next_launch_++);
  for (Bucket& b : buckets_) {
    if (b.early) stats_.launched_early += 1;
#ifdef M23_HAVE_MPI
    if (b.req != MPI_REQUEST_NULL) world_.wait(&b.req, "gradient all-reduce");
    if (world_.size() > 1 && options_.deterministic) {
      // The sum in rank order, the same on every rank.
      const size_t n = b.buf.size();
      for (size_t e = 0; e < n; ++e) {
        float s = b.gathered[e];
        for (int r = 1; r < world_.size(); ++r) s += b.gathered[static_cast<size_t>(r) * n + e];
        b.buf[e] = s;
      }
    }
#endif
    for (size_t j = 0; j < b.params.size(); ++j) {
      Tensor& p = params_[b.params[j]];
      const Tensor sum = Tensor::from_data(p.shape(), b.buf.data() + b.offsets[j]);
      p.mutable_meta().grad = sum;
    }
  }
  stats_.wait_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ++stats_.steps;
  in_step_ = false;
}

}  // namespace m23::dist
