# m23_dist: data-parallel runs over MPI (dist/dist.h). M23_MPI: AUTO (use MPI when found), ON
# (require it), OFF (one process). Without MPI the world is one process and the collectives are the
# identity.
add_library(m23_dist STATIC world.cpp reducer.cpp)
target_link_libraries(m23_dist PUBLIC m23_tensor PRIVATE fmt::fmt)
if(M23_HAVE_MPI)
  target_link_libraries(m23_dist PRIVATE MPI::MPI_CXX)
  target_compile_definitions(m23_dist PRIVATE M23_HAVE_MPI=1)
endif()
add_library(m23::dist ALIAS m23_dist)
