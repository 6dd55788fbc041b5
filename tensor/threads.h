#pragma once
// The OpenMP thread count m23 uses. Default: M23_THREADS if set, else the number of cores.
// Apps set it from --threads. Every kernel partitions work so that the result does not depend on
// the thread count (reductions and GEMM never split a sum across threads), unless its comment
// says otherwise.
namespace m23 {

int num_threads();
void set_num_threads(int n);  // n >= 1

}  // namespace m23
