# Google Benchmark binaries (developer microbenchmarks). m23-bench in apps/ is the one for people and
# prints the same JSON lines as ../shared/peer/torch_m23.py.
#   build/release/benchmarks/bench_gemm --benchmark_counters_tabular=true
add_executable(bench_gemm bench_gemm.cpp)
target_link_libraries(bench_gemm PRIVATE m23_tensor m23_options benchmark::benchmark)
#   build/release/benchmarks/bench_ops      elementwise, softmax, layer_norm kernels with autodiff
add_executable(bench_ops bench_ops.cpp)
target_link_libraries(bench_ops PRIVATE m23_tensor m23_options benchmark::benchmark)
