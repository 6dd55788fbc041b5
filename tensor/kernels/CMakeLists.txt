# Kernels of m23_tensor (GEMM and friends). Owned as a unit: tuned kernels + their dispatch.
target_sources(m23_tensor PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_reference.cpp)
