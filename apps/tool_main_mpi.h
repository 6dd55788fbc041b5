#pragma once
// The main() of the tools that run data-parallel under mpirun / srun (dist/dist.h): MPI is set up
// before the tool runs, and an error on any rank ends the whole job (MPI_Abort) with one line
// "TOOL: rank R of N (HOST): error: ..." on stderr, so that no rank waits for a peer that is gone.
// As one process it is tool_main (apps/tool_main.h).
#include <cstdio>
#include <exception>

#include "dist/dist.h"

namespace m23::apps {

template <class Run>
int tool_main_mpi(const char* tool, Run&& run, int argc, char** argv) {
  dist::World* world = nullptr;
  try {
    world = &dist::World::init(&argc, &argv);
    const int code = run(argc, argv);
    world->finalize();
    return code;
  } catch (const std::exception& e) {  // m23::Error is one
    if (world && world->size() > 1) {
      std::fprintf(stderr, "%s: rank %d of %d (%s): error: %s\n", tool, world->rank(), world->size(),
                   world->processor().c_str(), e.what());
      world->abort(1);
    }
    std::fprintf(stderr, "%s: error: %s\n", tool, e.what());
  }
  return 1;
}

}  // namespace m23::apps
