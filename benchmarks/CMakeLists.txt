# Google Benchmark binaries (developer microbenchmarks). m23-bench in apps/ is the one for people and
# prints the same JSON lines as ../shared/peer/torch_m23.py.
#   build/release/benchmarks/bench_gemm --benchmark_counters_tabular=true
add_executable(bench_gemm bench_gemm.cpp)
target_link_libraries(bench_gemm PRIVATE m23_tensor m23_options benchmark::benchmark)
#   build/release/benchmarks/bench_ops      every case of the op table (tests/op_cases.h), forward and backward
if(NOT TARGET m23_op_cases)  # defined by tests/ unless M23_BUILD_TESTS is off
  add_library(m23_op_cases STATIC ${PROJECT_SOURCE_DIR}/tests/op_cases.cpp)
  target_link_libraries(m23_op_cases PUBLIC m23_tensor m23_options)
endif()
add_executable(bench_ops bench_ops.cpp)
target_link_libraries(bench_ops PRIVATE m23_op_cases m23_tensor m23_options benchmark::benchmark)
#   build/release/benchmarks/bench_torch_load FILE   reading a PyTorch file: seconds and peak memory
#   (benchmarks/torch_load.sh runs it beside torch.load on a 150 MB checkpoint)
add_executable(bench_torch_load bench_torch_load.cpp)
target_link_libraries(bench_torch_load PRIVATE m23_tensor m23_options)
