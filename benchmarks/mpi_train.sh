#!/usr/bin/env bash
# Data-parallel m23-train on one machine (issue 19): 1 rank x 2 threads against 2 ranks x 1 thread
# (OpenMPI, shared memory), paper size, for the peer's train_step_2d_32 (stage 2d, batch 32, 196
# frames) and train_step_mv_8x4views (stage mv, batch 8 x 4 views, the base frozen); the 2-rank runs
# also with one bucket (the all-reduce after backward, nothing overlapped) and with 4 ranks
# (oversubscribed: only the communication figures mean something there). Prints one Markdown row
# per run: seconds per step (mean of steps 3..N: the first two warm up), samples per second, what the
# all-reduce cost.
#   benchmarks/mpi_train.sh [BUILD_DIR] [STEPS]      (defaults: build/release, 6)
set -euo pipefail
build="$(cd "${1:-build/release}" && pwd)"
steps="${2:-6}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
"$build/apps/m23-data" procedural -o data --clips 64 --min-seconds 7 --max-seconds 8 --seed 1 > /dev/null
common="--data data --model paper --min-frames 196 --max-frames 196 --seed 1 --save-every $steps --steps $steps"
mpi() { mpirun -np "$1" --allow-run-as-root --oversubscribe --bind-to "$2" --mca btl self,vader -x OMP_NUM_THREADS=1 "${@:3}"; }
row() {  # name, run directory, log
  local per
  # log.csv: a header, then step k on line k + 1 with the seconds since the start; steps 3..n timed
  per=$(awk -F, -v n="$steps" 'NR==3{a=$4} NR==n+1{b=$4} END{printf "%.3f", (b-a)/(n-2)}' "$2/log.csv")
  local batch=$3
  local ar
  ar=$(grep -a "all-reduce:" "$4" | sed 's/^m23-train: all-reduce: //' || true)
  printf "| %s | %s | %s | %s |\n" "$1" "$per" "$(awk -v b="$batch" -v p="$per" 'BEGIN{printf "%.2f", b/p}')" "${ar:--}"
}
echo "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores, flags: $(grep -o -w 'avx512f\|avx2\|fma' /proc/cpuinfo | sort -u | xargs)"
echo
echo "| run | s/step | samples/s | all-reduce |"
echo "|---|---:|---:|---|"
t="$build/apps/m23-train"
"$t" $common --stage 2d --batch 32 --threads 2 -o a > a.log 2>&1; row "2d batch 32, 1 rank x 2 threads" a 32 a.log
mpi 2 core "$t" $common --stage 2d --batch 32 --threads 1 -o b > b.log 2>&1; row "2d batch 32, 2 ranks x 1 thread" b 32 b.log
mpi 2 core "$t" $common --stage 2d --batch 32 --threads 1 --bucket-mb 1024 -o c > c.log 2>&1; row "2d, 2 ranks, one bucket" c 32 c.log
mpi 4 none "$t" $common --stage 2d --batch 32 --threads 1 --bucket-mb 1024 -o d > d.log 2>&1; row "2d, 4 ranks (oversubscribed), one bucket" d 32 d.log
init="a/checkpoint.safetensors"
"$t" $common --stage mv --init "$init" --batch 8 --threads 2 -o e > e.log 2>&1; row "mv batch 8 x 4 views, 1 rank x 2 threads" e 8 e.log
mpi 2 core "$t" $common --stage mv --init "$init" --batch 8 --threads 1 -o f > f.log 2>&1; row "mv batch 8 x 4 views, 2 ranks x 1 thread" f 8 f.log
mpi 2 core "$t" $common --stage mv --init "$init" --batch 8 --threads 1 --bucket-mb 1024 -o g > g.log 2>&1; row "mv, 2 ranks, one bucket" g 8 g.log
mpi 4 none "$t" $common --stage mv --init "$init" --batch 8 --threads 1 --bucket-mb 1024 -o h > h.log 2>&1; row "mv, 4 ranks (oversubscribed), one bucket" h 8 h.log
