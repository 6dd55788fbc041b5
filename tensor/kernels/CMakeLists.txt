# Kernels of m23_tensor (GEMM and friends). Owned as a unit: tuned kernels + their dispatch.
# The ISA-specific files select their instruction sets with `#pragma GCC target`, not with flags:
# with -DM23_NATIVE=OFF they still build, and gemm.cpp calls them only on CPUs that have the ISA.
target_sources(m23_tensor PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx512.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_reference.cpp)
# They share helper names in their anonymous namespaces and each selects its ISA per file: never
# merged into one translation unit by a unity build (CMAKE_UNITY_BUILD, used by the asan preset).
set_source_files_properties(
  ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx512.cpp ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx2.cpp
  TARGET_DIRECTORY m23_tensor PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
# clang ignores `#pragma GCC target`: there the same instruction sets come as per-file flags.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx512.cpp TARGET_DIRECTORY m23_tensor PROPERTIES
                              COMPILE_OPTIONS "-mavx512f;-mavx512bw;-mavx512dq;-mavx512vl;-mfma;-Wno-unknown-pragmas")
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx2.cpp TARGET_DIRECTORY m23_tensor PROPERTIES
                              COMPILE_OPTIONS "-mavx2;-mfma;-Wno-unknown-pragmas")
endif()
# Tuning builds only (benchmarks/RESULTS.md, "Tuning record: the AVX2 kernel"): compile definitions
# for gemm_avx2.cpp alone, e.g. -DM23_GEMM_AVX2_TUNING="M23_GEMM_AVX2_KC=384;M23_GEMM_AVX2_MC_PANELS=20",
# so that trying a blocking recompiles one file.
set(M23_GEMM_AVX2_TUNING "" CACHE STRING "Tuning builds only: compile definitions for gemm_avx2.cpp")
if(M23_GEMM_AVX2_TUNING)
  set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/gemm_avx2.cpp TARGET_DIRECTORY m23_tensor APPEND PROPERTY
               COMPILE_DEFINITIONS ${M23_GEMM_AVX2_TUNING})
endif()
