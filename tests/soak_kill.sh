#!/usr/bin/env bash
# Kill -9 soak of m23-train (issue 18): a small training run is killed with SIGKILL at random
# moments N times and resumed after each; the end must be what an uninterrupted run gives:
#   - the final checkpoint's tensors and step byte for byte (safetensors minus its header's
#     volatile nothing: the files are compared whole),
#   - log.csv with every step exactly once (1..STEPS, in order) and the same losses,
#   - no temporary file (*.tmp.*) left in the run directory.
#   tests/soak_kill.sh M23_TRAIN_EXE [N] [STEPS]      (N kills, default 20; STEPS default 400: about
#   8 steps are made between kills, so STEPS must exceed ~10 N)
set -euo pipefail
exe="$1"
kills="${2:-20}"
steps="${3:-400}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
data="$work/data"
"$(dirname "$exe")/m23-data" procedural -o "$data" --clips 6 --seed 2 --min-seconds 2 --max-seconds 3 > /dev/null
common=(--data "$data" --stage 2d --batch 3 --min-frames 30 --max-frames 48 --seed 3
  --save-every 1 --threads 1 --steps "$steps")

"$exe" "${common[@]}" -o "$work/straight" > /dev/null 2>&1

run="$work/killed"
killed=0
attempt=0
RANDOM=7
while [ "$killed" -lt "$kills" ]; do
  attempt=$((attempt + 1))
  [ "$attempt" -le $((kills * 4)) ] || { echo "soak: only $killed kills in $attempt attempts" >&2; exit 1; }
  if [ -f "$run/checkpoint.safetensors" ]; then
    "$exe" --resume "$run/checkpoint.safetensors" --steps "$steps" --threads 1 -o "$run" > /dev/null 2>&1 &
  else
    "$exe" "${common[@]}" -o "$run" > /dev/null 2>&1 &
  fi
  pid=$!
  # A random moment within the run: 0.3-2.5 s (with a checkpoint every step, fsync'd, a step takes
  # ~0.1 s here, most of it writing: so kills land in writes, between the log and the checkpoint, in
  # steps and in the start-up).
  ms=$((300 + RANDOM % 2200))
  sleep "$((ms / 1000)).$(printf '%03d' $((ms % 1000)))"
  if kill -9 "$pid" 2> /dev/null; then
    wait "$pid" 2> /dev/null || true
    killed=$((killed + 1))
  else
    wait "$pid" || { echo "soak: a run failed by itself" >&2; exit 1; }
    if [ "$(tail -n 1 "$run/log.csv" | cut -d, -f1)" = "$steps" ]; then
      echo "soak: the run reached step $steps after $killed of $kills kills: give more STEPS" >&2
      exit 1
    fi
  fi
done
# The last resume runs to the end.
if [ -f "$run/checkpoint.safetensors" ]; then
  "$exe" --resume "$run/checkpoint.safetensors" --steps "$steps" --threads 1 -o "$run" > /dev/null 2>&1
else
  "$exe" "${common[@]}" -o "$run" > /dev/null 2>&1
fi

fail=0
cmp -s "$work/straight/checkpoint.safetensors" "$run/checkpoint.safetensors" ||
  { echo "soak: the final checkpoint differs from the uninterrupted run's" >&2; fail=1; }
want="$(seq 1 "$steps" | tr '\n' ' ')"
got="$(tail -n +2 "$run/log.csv" | cut -d, -f1 | tr '\n' ' ')"
[ "$got" = "$want" ] || { echo "soak: log.csv steps are '$got', want 1..$steps once each" >&2; fail=1; }
diff <(tail -n +2 "$work/straight/log.csv" | cut -d, -f1-3) <(tail -n +2 "$run/log.csv" | cut -d, -f1-3) > /dev/null ||
  { echo "soak: log.csv losses differ from the uninterrupted run's" >&2; fail=1; }
left="$(find "$run" -name '*.tmp.*' | wc -l)"
[ "$left" -eq 0 ] || { echo "soak: $left temporary file(s) left: $(find "$run" -name '*.tmp.*')" >&2; fail=1; }
[ "$fail" -eq 0 ] && echo "soak: $killed kills (SIGKILL at random moments, $attempt runs), resumed each time: final checkpoint identical, log.csv steps 1..$steps once each, no temporary file"
exit "$fail"
