#pragma once
// Data-parallel runs over MPI (OpenMPI; mpirun, a hostfile or Slurm's srun): the process group, the
// few collectives m23 needs, and the gradient reducer that sums a training step's gradients over
// the ranks in buckets while the backward pass is still running.
//
// Built without MPI (M23_MPI=OFF, or no MPI found with AUTO) the World is one process, rank 0 of 1,
// and every collective is the identity: the tools run as they always did. With MPI, a process
// started without mpirun is also a world of one (MPI singleton init).
//
// Rules the callers keep: every rank makes the same collective calls in the same order (the
// reducer launches its buckets in a fixed order, whatever order their gradients complete in);
// MPI is called from the main thread only (MPI_THREAD_FUNNELED; OpenMP threads never call it).
// A rank that fails calls World::abort, which ends every rank of the job (MPI_Abort) with the
// failing rank's message on stderr, so that no rank waits for a peer that is gone.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "tensor/autograd.h"
#include "tensor/tensor.h"

namespace m23::dist {

// Whether this build has MPI.
bool built_with_mpi();

// The number of processes a launcher (mpirun / mpiexec: OMPI_COMM_WORLD_SIZE, PMI_SIZE; Slurm's
// srun: SLURM_STEP_NUM_TASKS) says it started for this job, from the environment; 1 if none says.
// World::init refuses more than 1 in a build without MPI: the processes would each train alone and
// write the same run directory.
int launcher_processes();

class World {
 public:
  // Initialises MPI (when built with it) once per process; later calls return the same world.
  static World& init(int* argc, char*** argv);
  // The world (init() must have run; a world of one if it has not).
  static World& get();

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }
  std::string processor() const { return processor_; }  // the host name MPI reports

  void barrier() const;
  // The sum of v over the ranks (every rank gets it).
  double sum(double v) const;
  // The values of every rank, in rank order (every rank gets them).
  std::vector<double> all_gather(double v) const;
  std::vector<uint64_t> all_gather(uint64_t v) const;
  // Bytes of every rank concatenated in rank order, on rank 0 (other ranks get an empty vector).
  std::vector<std::string> gather_bytes(const std::string& mine) const;
  // Sends rank 0's bytes to every rank.
  std::string broadcast_bytes(const std::string& from_root) const;
  // Ends the whole job: MPI_Abort with `code` (a world of one: std::exit).
  [[noreturn]] void abort(int code) const;
  // MPI_Finalize (at exit; idempotent).
  void finalize();
  // Every collective above (and the reducer's) waits at most this long for the other ranks, then
  // throws naming this rank (the tool then ends the job): OpenMPI's collectives have no timeout of
  // their own, so a rank that hangs without dying would stall the others forever. 0: no limit.
  void set_timeout(double seconds) { timeout_ = seconds; }
  double timeout() const { return timeout_; }
  // Waits for a request (an MPI_Request*, as void* so that this header needs no mpi.h) with the
  // timeout; `what` names the operation in the error.
  void wait(void* request, const char* what) const;

 private:
  World() = default;
  int rank_ = 0, size_ = 1;
  [[maybe_unused]] bool initialised_ = false, finalised_ = false;  // (used with MPI only)
  std::string processor_ = "localhost";
  double timeout_ = 600;
};

struct ReduceOptions {
  size_t bucket_bytes = size_t{4} << 20;  // gradients per all-reduce
  // A fixed order: every rank's bucket is gathered (MPI_Allgather) and the sum taken in rank order
  // 0, 1, .., N-1 on every rank, so the result does not depend on the MPI library's algorithm or
  // on timing. N times the traffic of an all-reduce.
  bool deterministic = false;
};

struct ReduceStats {
  int64_t steps = 0;
  int64_t buckets = 0;        // per step
  double bytes = 0;           // gradient bytes per step and rank
  double wait_seconds = 0;    // summed over steps: time in finish() (communication not hidden)
  double launched_early = 0;  // summed over steps: buckets started before backward ended
};

// Sums the gradients of `params` (the trainable parameters, in the order training registers them)
// over the ranks. Buckets hold consecutive parameters from the last to the first (the order the
// backward pass completes them in); each is started (MPI_Iallreduce, or the fixed-order gather)
// once its gradients are complete and every earlier bucket has started, while the backward pass
// continues. A parameter the backward never reached counts as a zero gradient (and holds back its
// bucket, and the ones after it, until finish()).
class GradientReducer {
 public:
  GradientReducer(const World& world, std::vector<Tensor> params, ReduceOptions options = {});
  ~GradientReducer();
  GradientReducer(const GradientReducer&) = delete;
  GradientReducer& operator=(const GradientReducer&) = delete;

  // Install during backward (GradReadyScope): notes a complete gradient, starts buckets.
  GradReadyFn hook();
  // After backward: starts what is left, waits for every bucket, writes the sums into each
  // parameter's .grad. Then every rank holds the same gradients.
  void finish();
  const ReduceStats& stats() const { return stats_; }

 private:
  struct Bucket;
  void note_ready(const AutogradMeta& leaf);
  void launch(size_t b);
  void progress();

  [[maybe_unused]] const World& world_;  // (used with MPI only)
  std::vector<Tensor> params_;
  ReduceOptions options_;
  std::vector<Bucket> buckets_;
  size_t next_launch_ = 0;
  bool in_step_ = false;
  ReduceStats stats_;
  struct Index;
  std::unique_ptr<Index> index_;
};

}  // namespace m23::dist
