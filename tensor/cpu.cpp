#include "tensor/cpu.h"

#include <cstdlib>

#include "tensor/error.h"

namespace m23 {

bool cpu_supports(Isa isa) {
  __builtin_cpu_init();  // in case this runs during static initialisation
  switch (isa) {
    case Isa::kGeneric:
      return true;
    case Isa::kAvx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case Isa::kAvx512:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  }
  return false;
}

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::kAvx512:
      return "avx512";
    case Isa::kAvx2:
      return "avx2";
    case Isa::kGeneric:
      return "generic";
  }
  return "generic";
}

Isa parse_isa(const std::string& name, const char* what) {
  Isa isa = Isa::kGeneric;
  if (name == "avx512")
    isa = Isa::kAvx512;
  else if (name == "avx2")
    isa = Isa::kAvx2;
  else
    M23_CHECK(name == "generic", "{}='{}': expected avx512, avx2 or generic", what, name);
  M23_CHECK(cpu_supports(isa), "{}={}: this CPU has no {} (its vector flags: {})", what, name,
            isa == Isa::kAvx512 ? "AVX-512 (F, BW, DQ, VL)" : "AVX2 + FMA", cpu_vector_flags());
  return isa;
}

Isa cpu_isa() {
  static const Isa isa = [] {
    const char* force = std::getenv("M23_ISA");
    if (force && *force) return parse_isa(force, "M23_ISA");
    if (cpu_supports(Isa::kAvx512)) return Isa::kAvx512;
    if (cpu_supports(Isa::kAvx2)) return Isa::kAvx2;
    return Isa::kGeneric;
  }();
  return isa;
}

std::string cpu_vector_flags() {
  std::string out;
  auto add = [&](bool has, const char* flag) {
    if (!has) return;
    if (!out.empty()) out += ' ';
    out += flag;
  };
  add(__builtin_cpu_supports("avx2"), "avx2");
  add(__builtin_cpu_supports("fma"), "fma");
  add(__builtin_cpu_supports("avx512f"), "avx512f");
  add(__builtin_cpu_supports("avx512bw"), "avx512bw");
  add(__builtin_cpu_supports("avx512dq"), "avx512dq");
  add(__builtin_cpu_supports("avx512vl"), "avx512vl");
  return out.empty() ? std::string("none") : out;
}

}  // namespace m23
