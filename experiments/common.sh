# Shared by experiments/run.sh and experiments/ablation.sh (sourced): the tools, the data, and the
# two steps every experiment is made of, each skipped when its result exists so that an interrupted
# script continues where it stopped.
#   . common.sh [BUILD_DIR] [OUT_DIR]   (defaults: build/release, experiments/out)
# Sizes (environment; the defaults are what REPORT.md reports): STEPS_2D (1500) STEPS_MV (1500)
# STEPS_MDM (1000) STEPS_EVAL (1500) REPS (3) THREADS (1 per job).
# shellcheck shell=bash
build="${1:-build/release}"
out="${2:-experiments/out}"
steps_2d="${STEPS_2D:-1500}"
steps_mv="${STEPS_MV:-1500}"
steps_mdm="${STEPS_MDM:-1000}"
steps_eval="${STEPS_EVAL:-1500}"
reps="${REPS:-3}"
threads="${THREADS:-1}"
bin="$build/apps"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"  # several jobs share the cores
for tool in m23-data m23-train m23-eval; do
  [ -x "$bin/$tool" ] || { echo "experiments: $bin/$tool is missing (build first)" >&2; exit 1; }
done
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
runs="$out/runs"
res="$out/results"
mkdir -p "$runs" "$res"

train() {  # NAME ARGS...: m23-train into runs/NAME unless runs/NAME.done exists; a run that stopped
  # with a checkpoint is resumed (m23-train --resume keeps its settings and continues bit for bit)
  local name="$1"
  shift
  # Another script training the same run: wait for it instead of resuming beside it.
  while pgrep -f -- "-o $runs/$name\$" > /dev/null; do sleep 10; done
  if [ -f "$runs/$name.done" ]; then
    echo "experiments: $name done"
    return
  fi
  local t0=$SECONDS
  if [ -f "$runs/$name/checkpoint.safetensors" ]; then
    echo "experiments: resuming $name"
    local steps
    steps=$(printf '%s\n' "$@" | grep -A1 -x -- --steps | tail -1)
    "$bin/m23-train" --resume "$runs/$name/checkpoint.safetensors" --steps "$steps" \
      --threads "${THREADS:-1}" -o "$runs/$name" >> "$runs/$name.log" 2>&1
  else
    echo "experiments: training $name"
    rm -rf "${runs:?}/$name"
    "$bin/m23-train" "$@" -o "$runs/$name" > "$runs/$name.log" 2>&1
  fi
  echo "$name $((SECONDS - t0)) s" >> "$out/times.txt"
  touch "$runs/$name.done"
}

evaluate() {  # TABLE NAME ARGS...: one row of results/TABLE.{json,md} unless the table has it
  local table="$1" name="$2"
  shift 2
  if [ -f "$res/$table.json" ] && grep -qF "\"name\": \"$name\"" "$res/$table.json"; then
    echo "experiments: $table / $name done"
    return
  fi
  echo "experiments: evaluating $table / $name"
  local t0=$SECONDS
  # One evaluation at a time per table: two scripts side by side would each add their row to the
  # table they read, and one row would be lost.
  flock "$res/$table.lock" "$bin/m23-eval" "${ev[@]}" --name "$name" "$@" -o "$res/$table.json" \
    --markdown "$res/$table.md" >> "$res/$table.log" 2>&1
  echo "eval $table / $name $((SECONDS - t0)) s" >> "$out/times.txt"
}
