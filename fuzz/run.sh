#!/usr/bin/env bash
# Runs the parsers' libFuzzer harnesses (fuzz/README.md), built by `cmake --preset fuzz && cmake
# --build --preset fuzz`, each on a working copy of its committed corpus (fuzz/corpus/NAME, grown in
# build/fuzz/work/NAME), and prints one line per harness: executions, seconds, rate, corpus size.
#   fuzz/run.sh [--runs N | --seconds S] [--jobs J] [NAME...]
#     --runs N      stop each harness after N executions (the campaign: 10000000)
#     --seconds S   stop each after S seconds (CI: a few seconds each)
#     --jobs J      harnesses run J at a time (default: the number of cores)
# A finding stops that harness with its input saved as build/fuzz/findings/NAME/crash-* (or leak-,
# timeout-, oom-), and the script exits 1 after the others finish: fix the parser, then commit the
# input to fuzz/regressions/NAME/ so that ctest fuzz_replay_NAME keeps it fixed.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=""
seconds=""
jobs=$(nproc)
names=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --runs) runs="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "fuzz/run.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) names+=("$1"); shift ;;
  esac
done
if [[ -z "$runs" && -z "$seconds" ]]; then
  echo "fuzz/run.sh: give --runs N or --seconds S (see --help)" >&2
  exit 2
fi
if [[ ${#names[@]} -eq 0 ]]; then
  names=(npy safetensors torch clip bvh amc tables penn json checkpoint)
fi
bin=${M23_FUZZ_BIN:-build/fuzz/fuzz}
for n in "${names[@]}"; do
  if [[ ! -x "$bin/fuzz_$n" ]]; then
    echo "fuzz/run.sh: $bin/fuzz_$n not built (cmake --preset fuzz && cmake --build --preset fuzz)" >&2
    exit 2
  fi
done
limit=()
[[ -n "$runs" ]] && limit+=("-runs=$runs")
[[ -n "$seconds" ]] && limit+=("-max_total_time=$seconds")

one() {
  local n="$1"
  local work="build/fuzz/work/$n" found="build/fuzz/findings/$n" log="build/fuzz/logs/$n.log"
  mkdir -p "$work" "$found" "$(dirname "$log")"
  local t0 t1 rc=0
  t0=$(date +%s.%N)
  # -max_len: the seeds are cut to a few kB (fuzz/make_corpus.py); 16 kB leaves room to grow.
  # -rss_limit_mb / -malloc_limit_mb: an input that makes a parser allocate 1 GB is a finding.
  "$bin/fuzz_$n" "$work" "fuzz/corpus/$n" "${limit[@]}" -max_len=16384 -rss_limit_mb=2048 \
    -malloc_limit_mb=1024 -timeout=10 -artifact_prefix="$found/" -print_final_stats=1 > "$log" 2>&1 || rc=$?
  t1=$(date +%s.%N)
  local execs
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  execs=${execs:-0}
  awk -v n="$n" -v e="$execs" -v a="$t0" -v b="$t1" -v c="$(ls "$work" | wc -l)" -v rc="$rc" 'BEGIN {
    s = b - a; printf "fuzz_%-12s %12d executions %8.1f s %9.0f /s  corpus %5d  %s\n", n, e, s, e / s, c,
    rc == 0 ? "no finding" : "FINDING (see build/fuzz/findings/" n "/)" }'
  return "$rc"
}
export -f one
export bin
export limit_s="${limit[*]}"
status=0
printf '%s\n' "${names[@]}" | xargs -P "$jobs" -I{} bash -c 'limit=($limit_s); one {}' || status=1
exit "$status"
