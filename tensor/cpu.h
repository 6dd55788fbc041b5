#pragma once
// The x86 vector instruction set m23's run-time dispatched code uses (the GEMM kernels, the FMA
// peak benchmark). The rest of m23 is compiled for one target (-march=native by default, or
// M23_MARCH: see CMakeLists.txt) and does not dispatch.
//
// M23_ISA=avx2|avx512|generic picks a narrower one than the CPU has (to measure or test the AVX2
// path on an AVX-512 machine); asking for one the CPU lacks is an error. M23_GEMM (eigen|avx2|
// avx512) overrides the GEMM kernel alone.
#include <string>

namespace m23 {

enum class Isa { kGeneric, kAvx2, kAvx512 };

// Whether this CPU can run `isa` (AVX2 means AVX2 + FMA; AVX-512 means F, BW, DQ and VL).
bool cpu_supports(Isa isa);
// The ISA in use: M23_ISA if set, else the widest this CPU supports. Read once.
Isa cpu_isa();
const char* isa_name(Isa isa);  // "avx512", "avx2", "generic"
// Parses "avx512" / "avx2" / "generic"; an error naming `what` (e.g. "M23_ISA") otherwise, or if
// this CPU cannot run it.
Isa parse_isa(const std::string& name, const char* what);
// This CPU's vector flags, for benchmark reports: e.g. "avx2 fma avx512f avx512bw avx512dq
// avx512vl" (the ones the dispatch looks at that the CPU has).
std::string cpu_vector_flags();

}  // namespace m23
