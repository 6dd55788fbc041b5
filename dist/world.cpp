#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "dist/dist.h"
#include "tensor/error.h"

#ifdef M23_HAVE_MPI
#include <mpi.h>

#include "dist/mpi_check.h"
using m23::dist::detail::check_mpi;
#endif

namespace m23::dist {

bool built_with_mpi() {
#ifdef M23_HAVE_MPI
  return true;
#else
  return false;
#endif
}

namespace {
World* g_world = nullptr;

}  // namespace

int launcher_processes() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "SLURM_STEP_NUM_TASKS"}) {
    const char* e = std::getenv(v);
    if (e == nullptr || *e == '\0') continue;
    char* end = nullptr;
    const long n = std::strtol(e, &end, 10);
    if (end != e && *end == '\0' && n > 1 && n < (1L << 30)) return static_cast<int>(n);
  }
  return 1;
}

World& World::init(int* argc, char*** argv) {
#ifndef M23_HAVE_MPI
  const int launched = launcher_processes();
  M23_CHECK(
      launched == 1,
      "started as one of {} processes (mpirun / srun), but this m23 was built without MPI: each process "
      "would run alone and write the same files. Install libopenmpi-dev and rebuild (cmake -DM23_MPI=ON), "
      "or run one process",
      launched);
#endif
  if (g_world) return *g_world;
  g_world = new World();  // lives until exit (finalize() at exit)
#ifdef M23_HAVE_MPI
  int provided = 0;
  check_mpi(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  // Errors come back as return codes (turned into m23::Error) instead of aborting inside MPI.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  MPI_Comm_rank(MPI_COMM_WORLD, &g_world->rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &g_world->size_);
  char name[MPI_MAX_PROCESSOR_NAME];
  int len = 0;
  MPI_Get_processor_name(name, &len);
  g_world->processor_ = std::string(name, static_cast<size_t>(len));
  g_world->initialised_ = true;
  std::atexit([] { g_world->finalize(); });
#else
  (void)argc;
  (void)argv;
#endif
  return *g_world;
}

World& World::get() {
  if (!g_world) g_world = new World();
  return *g_world;
}

void World::finalize() {
#ifdef M23_HAVE_MPI
  if (initialised_ && !finalised_) {
    finalised_ = true;
    int done = 0;
    MPI_Finalized(&done);
    if (!done) MPI_Finalize();
  }
#endif
}

void World::wait(void* request, const char* what) const {
#ifdef M23_HAVE_MPI
  auto* req = static_cast<MPI_Request*>(request);
  const auto t0 = std::chrono::steady_clock::now();
  for (int done = 0; *req != MPI_REQUEST_NULL;) {
    check_mpi(MPI_Test(req, &done, MPI_STATUS_IGNORE), what);
    if (done) break;
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    M23_CHECK(
        timeout_ <= 0 || waited < timeout_,
        "rank {} of {}: {}: no answer from the other ranks for {:.0f} s (a rank hangs, or the network is "
        "down; --mpi-timeout)",
        rank_, size_, what, waited);
    std::this_thread::yield();
  }
#else
  (void)request;
  (void)what;
#endif
}

void World::barrier() const {
#ifdef M23_HAVE_MPI
  if (size_ > 1) {
    MPI_Request req;
    check_mpi(MPI_Ibarrier(MPI_COMM_WORLD, &req), "MPI_Ibarrier");
    wait(&req, "barrier");
  }
#endif
}

double World::sum(double v) const {
#ifdef M23_HAVE_MPI
  if (size_ > 1) {
    double out = 0;
    MPI_Request req;
    check_mpi(MPI_Iallreduce(&v, &out, 1, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD, &req), "MPI_Iallreduce");
    wait(&req, "sum");
    return out;
  }
#endif
  return v;
}

#ifdef M23_HAVE_MPI
namespace {
// One value of every rank, in rank order.
template <class T>
std::vector<T> all_gather_of(const World& w, T v, MPI_Datatype type) {
  std::vector<T> out(static_cast<size_t>(w.size()), v);
  if (w.size() > 1) {
    MPI_Request req;
    check_mpi(MPI_Iallgather(&v, 1, type, out.data(), 1, type, MPI_COMM_WORLD, &req), "MPI_Iallgather");
    w.wait(&req, "all_gather");
  }
  return out;
}
}  // namespace

std::vector<double> World::all_gather(double v) const { return all_gather_of(*this, v, MPI_DOUBLE); }
std::vector<uint64_t> World::all_gather(uint64_t v) const { return all_gather_of(*this, v, MPI_UINT64_T); }
#else
std::vector<double> World::all_gather(double v) const { return {v}; }
std::vector<uint64_t> World::all_gather(uint64_t v) const { return {v}; }
#endif

std::vector<std::string> World::gather_bytes(const std::string& mine) const {
  if (size_ == 1) return {mine};
  std::vector<std::string> out;
#ifdef M23_HAVE_MPI
  const uint64_t n = mine.size();
  const std::vector<uint64_t> sizes = all_gather(n);
  MPI_Request req;
  if (rank_ == 0) {
    out.resize(static_cast<size_t>(size_));
    out[0] = mine;
    for (int r = 1; r < size_; ++r) {
      std::string& o = out[static_cast<size_t>(r)];
      o.resize(sizes[static_cast<size_t>(r)]);
      check_mpi(MPI_Irecv(o.data(), static_cast<int>(o.size()), MPI_BYTE, r, 7, MPI_COMM_WORLD, &req),
                "MPI_Irecv");
      wait(&req, "gather");
    }
  } else {
    check_mpi(MPI_Isend(mine.data(), static_cast<int>(n), MPI_BYTE, 0, 7, MPI_COMM_WORLD, &req), "MPI_Isend");
    wait(&req, "gather");
  }
#endif
  return out;
}

std::string World::broadcast_bytes(const std::string& from_root) const {
  if (size_ == 1) return from_root;
  std::string out = from_root;
#ifdef M23_HAVE_MPI
  uint64_t n = from_root.size();
  MPI_Request req;
  check_mpi(MPI_Ibcast(&n, 1, MPI_UINT64_T, 0, MPI_COMM_WORLD, &req), "MPI_Ibcast");
  wait(&req, "broadcast");
  out.resize(n);
  check_mpi(MPI_Ibcast(out.data(), static_cast<int>(n), MPI_BYTE, 0, MPI_COMM_WORLD, &req), "MPI_Ibcast");
  wait(&req, "broadcast");
#endif
  return out;
}

void World::abort(int code) const {
  std::fflush(stdout);
  std::fflush(stderr);
#ifdef M23_HAVE_MPI
  if (initialised_ && size_ > 1) MPI_Abort(MPI_COMM_WORLD, code);
#endif
  std::exit(code);
}

}  // namespace m23::dist
