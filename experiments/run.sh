#!/usr/bin/env bash
# The experiments of experiments/REPORT.md, end to end on Bandai-Namco (../shared/data/bandai):
#   experiments/run.sh [BUILD_DIR] [OUT_DIR]          (defaults: build/release, experiments/out)
# Steps that are done (runs/NAME.done, a method already in its results table) are skipped, so an
# interrupted run continues where it stopped; a training that did not finish starts afresh. Sizes (environment; the defaults are what REPORT.md reports):
#   STEPS_2D (1500) STEPS_MV (1500) STEPS_MDM (1000) STEPS_EVAL (1500) REPS (3) THREADS (1 per job)
#   JOBS (2: trainings run two at a time, each on THREADS threads) SAMPLER_STEPS (20)
# Needs: m23-data, m23-train, m23-eval built in BUILD_DIR; SHARED (default ../shared).
set -euo pipefail
build="${1:-build/release}"
out="${2:-experiments/out}"
bin="$build/apps"
steps_2d="${STEPS_2D:-1500}"
steps_mv="${STEPS_MV:-1500}"
steps_mdm="${STEPS_MDM:-1000}"
steps_eval="${STEPS_EVAL:-1500}"
reps="${REPS:-3}"
threads="${THREADS:-1}"
sampler_steps="${SAMPLER_STEPS:-20}"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"  # several jobs share the cores
for tool in m23-data m23-train m23-eval; do
  [ -x "$bin/$tool" ] || { echo "run: $bin/$tool is missing (build first)" >&2; exit 1; }
done
here="$(dirname "$0")"
"$here/prepare.sh" "$build" "$out"
d="$out/bandai"
h2="$out/heldout2d"
runs="$out/runs"
res="$out/results"
mkdir -p "$runs" "$res"
common=(--model small --batch 32 --max-frames 150 --lr 5e-4 --seed 1 --threads "$threads" --save-every 250)

train() {  # NAME ARGS...: m23-train into runs/NAME unless its checkpoint exists
  local name="$1"
  shift
  if [ -f "$runs/$name.done" ]; then
    echo "run: $name done"
    return
  fi
  echo "run: training $name"
  rm -rf "${runs:?}/$name"
  local t0=$SECONDS
  "$bin/m23-train" "$@" -o "$runs/$name" > "$runs/$name.log" 2>&1
  echo "$name $((SECONDS - t0)) s" >> "$out/times.txt"
  touch "$runs/$name.done"
}

# 1. The 2D models (all contents in 3D; and the held-out contents only as 2D "videos") and the
#    MDM-3D baselines, two at a time.
train 2d_full --data "$d" --stage 2d --steps "$steps_2d" "${common[@]}" &
train 2d_ho --data "$d" --data2d "$h2" --split train_seen --video-fraction 0.2 --stage 2d --steps "$steps_2d" \
  "${common[@]}" &
wait
train mdm_full --data "$d" --stage mdm3d --steps "$steps_mdm" --model small --batch 32 --max-frames 100 --lr 5e-4 \
  --seed 1 --threads "$threads" --save-every 250 &
train mdm_ho --data "$d" --split train_seen --stage mdm3d --steps "$steps_mdm" --model small --batch 32 \
  --max-frames 100 --lr 5e-4 --seed 1 --threads "$threads" --save-every 250 &
wait
# 2. The multi-view stages on the 2D bases (frozen), and the evaluator on the full training split.
mv=(--stage mv --batch 8 --max-frames 150 --lr 1e-3 --seed 1 --threads "$threads" --save-every 200 --steps "$steps_mv")
train mv_full --data "$d" --init "$runs/2d_full/checkpoint.safetensors" "${mv[@]}" &
train mv_ho --data "$d" --split train_seen --init "$runs/2d_ho/checkpoint.safetensors" "${mv[@]}" &
wait
# w/o pretrain: the whole multi-view model from random weights (as many steps as the mv stage).
train mv_scratch --data "$d" --stage mv --from-scratch --model small --batch 8 --max-frames 150 --lr 5e-4 --seed 1 \
  --threads "$threads" --save-every 250 --steps "$steps_mv" &
train evaluator --data "$d" --stage evaluator --steps "$steps_eval" --seed 1 --threads "$threads" --save-every 250 &
wait

# 3. Evaluation. Table 1 analogue on the test split (all contents); the held-out contents' test clips
#    (every caption: the split is small).
ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1
  --steps "$sampler_steps" --threads 2)
evaluate() {  # TABLE NAME ARGS...
  local table="$1" name="$2"
  shift 2
  if [ -f "$res/$table.json" ] && grep -q "\"name\": \"$name\"" "$res/$table.json"; then
    echo "run: $table / $name done"
    return
  fi
  echo "run: evaluating $table / $name"
  "$bin/m23-eval" "${ev[@]}" --name "$name" "$@" -o "$res/$table.json" --markdown "$res/$table.md" \
    >> "$res/$table.log" 2>&1
}
t1=(--split test --mm-texts 16 --mm-gens 6 --mm-times 5)
evaluate table1 Real --real "${t1[@]}"
evaluate table1 "MDM (3D)" --checkpoint "$runs/mdm_full/checkpoint.safetensors" "${t1[@]}"
evaluate table1 "MAS (2D + CB)" --checkpoint "$runs/2d_full/checkpoint.safetensors" --views 4 "${t1[@]}"
evaluate table1 "Motion-2-to-3" --checkpoint "$runs/mv_full/checkpoint.safetensors" --views 4 "${t1[@]}"
evaluate table1 "Motion-2-to-3, guidance 2.5" --guidance 2.5 --checkpoint "$runs/mv_full/checkpoint.safetensors" \
  --views 4 "${t1[@]}"
evaluate table1 "w/o pretrain" --checkpoint "$runs/mv_scratch/checkpoint.safetensors" --views 4 "${t1[@]}"
evaluate table1 "w/ CB" --checkpoint "$runs/mv_full/checkpoint.safetensors" --views 4 --consistency-block "${t1[@]}"
evaluate table1 "V = 3" --checkpoint "$runs/mv_full/checkpoint.safetensors" --views 3 "${t1[@]}"
evaluate table1 "V = 5" --checkpoint "$runs/mv_full/checkpoint.safetensors" --views 5 "${t1[@]}"
evaluate table1 "Real through 4 views" --real --through-views 4 --split test
ho=(--split heldout_test --all-captions)
evaluate heldout Real --real "${ho[@]}"
evaluate heldout "MDM (3D, held out)" --checkpoint "$runs/mdm_ho/checkpoint.safetensors" "${ho[@]}"
evaluate heldout "MAS (2D + CB, held out in 3D)" --checkpoint "$runs/2d_ho/checkpoint.safetensors" "${ho[@]}"
evaluate heldout "Motion-2-to-3 (held out in 3D)" --checkpoint "$runs/mv_ho/checkpoint.safetensors" "${ho[@]}"
evaluate heldout "Motion-2-to-3 (held out in 3D), guidance 2.5" --guidance 2.5 \
  --checkpoint "$runs/mv_ho/checkpoint.safetensors" "${ho[@]}"
evaluate heldout "MDM (3D, all contents)" --checkpoint "$runs/mdm_full/checkpoint.safetensors" "${ho[@]}"
evaluate heldout "Motion-2-to-3 (all contents)" --checkpoint "$runs/mv_full/checkpoint.safetensors" "${ho[@]}"
evaluate heldout "Real through 4 views" --real --through-views 4 "${ho[@]}"
echo "run: tables in $res (table1.md, heldout.md), training times in $out/times.txt"
