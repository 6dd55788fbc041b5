# Kernels of m23_tensor (GEMM and friends). Owned as a unit: tuned kernels + their dispatch.
# The ISA-specific files select their instruction sets with `#pragma GCC target`, not with flags:
# with -DM23_NATIVE=OFF they still build, and gemm.cpp calls them only on CPUs that have the ISA.
target_sources(m23_tensor PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx512.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_reference.cpp)
