#pragma once
// Internal to dist/'s .cpp files built with MPI: an MPI return code turned into an m23::Error
// (the world's error handler is MPI_ERRORS_RETURN).
#include <fmt/format.h>
#include <mpi.h>

#include <string>

#include "tensor/error.h"

namespace m23::dist::detail {

inline void check_mpi(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw Error(fmt::format("MPI: {} failed: {}", what, std::string(msg, static_cast<size_t>(len))));
}

}  // namespace m23::dist::detail
