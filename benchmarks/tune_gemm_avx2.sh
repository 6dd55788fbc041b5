#!/usr/bin/env bash
# The AVX2 kernel's blocking, measured (benchmarks/RESULTS.md, "Tuning record: the AVX2 kernel"):
# for each K block x A-block rows, gemm_avx2.cpp is recompiled with those constants
# (-DM23_GEMM_AVX2_TUNING, one file) and m23-bench runs the gemm and gemm_t cases with M23_ISA=avx2
# (the AVX2 kernel on any machine), in interleaved rounds so that drift hits every setting alike.
#   benchmarks/tune_gemm_avx2.sh [BUILD_DIR=/tmp/m23-tune] [ROUNDS=2] [REPS=7] ["KC:MC_PANELS ..."]
# Prints one line per (round, setting, case): GFLOP/s.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-/tmp/m23-tune} rounds=${2:-2} reps=${3:-7}
settings=${4:-"256:40 384:40 512:40 256:20 256:80 384:20"}
grep -q -w avx2 /proc/cpuinfo || { echo "tune_gemm_avx2: this CPU has no AVX2" >&2; exit 1; }
echo "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores, flags: $(grep -m1 '^flags' /proc/cpuinfo | grep -o -w 'avx2\|fma\|avx512f' | xargs)"
# One build directory, reconfigured per setting: only gemm_avx2.cpp recompiles, and each setting's
# m23-bench is kept beside it.
for s in $settings; do
  kc=${s%%:*} mc=${s##*:}
  [[ -x "$build/m23-bench-kc$kc-mc$mc" ]] && continue
  cmake -S "$repo" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DM23_BUILD_TESTS=OFF -DM23_BUILD_BENCHMARKS=OFF \
    -DM23_MPI=OFF "-DM23_GEMM_AVX2_TUNING=M23_GEMM_AVX2_KC=$kc;M23_GEMM_AVX2_MC_PANELS=$mc" > /dev/null
  cmake --build "$build" --target m23-bench > /dev/null
  cp "$build/apps/m23-bench" "$build/m23-bench-kc$kc-mc$mc"
done
for r in $(seq 1 "$rounds"); do
  for s in $settings; do
    kc=${s%%:*} mc=${s##*:}
    M23_ISA=avx2 "$build/m23-bench-kc$kc-mc$mc" --cases gemm,gemm_t --reps "$reps" --threads 2 |
      /usr/bin/python3 -c "import json,sys
for l in sys.stdin:
    if l.startswith('{'):
        r = json.loads(l); print('round $r kc $kc mc $((mc * 6))', r['case'], r['impl'], r.get('gflops'))"
  done
done
