#!/usr/bin/env bash
# The experiments of experiments/REPORT.md, end to end on Bandai-Namco (../shared/data/bandai):
#   experiments/run.sh [BUILD_DIR] [OUT_DIR]          (defaults: build/release, experiments/out)
# Steps that are done (runs/NAME.done, a method already in its results table) are skipped, so an
# interrupted run continues where it stopped (a training that did not finish is resumed). Sizes
# (environment; the defaults are what REPORT.md's first tables report):
#   STEPS_2D (1500) STEPS_MV (1500) STEPS_MDM (1000) STEPS_EVAL (1500) REPS (3) THREADS (1 per job)
#   SAMPLER_STEPS (20); trainings run two at a time, each on THREADS threads. PYTHON (python3): a
#   Python with numpy for the content check's summary (experiments/heldout_pose.py), optional.
# Needs: m23-data, m23-train, m23-eval built in BUILD_DIR; SHARED (default ../shared).
set -euo pipefail
sampler_steps="${SAMPLER_STEPS:-20}"
. "$(dirname "$0")/common.sh" "$@"
"$here/prepare.sh" "$build" "$out"
d="$out/bandai"
h2="$out/heldout2d"
common=(--model small --batch 32 --max-frames 150 --lr 5e-4 --seed 1 --threads "$threads" --save-every 250)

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
# (the settings of 2026-12-17, written out: the defaults have changed since, see ablation.sh)
mv=(--stage mv --batch 8 --max-frames 150 --lr 1e-3 --seed 1 --threads "$threads" --save-every 200 --steps "$steps_mv"
  --init-weights raw --view-dropout 0 --root-init random)
train mv_full --data "$d" --init "$runs/2d_full/checkpoint.safetensors" "${mv[@]}" &
train mv_ho --data "$d" --split train_seen --init "$runs/2d_ho/checkpoint.safetensors" "${mv[@]}" &
wait
# w/o pretrain: the whole multi-view model from random weights (as many steps as the mv stage).
train mv_scratch --data "$d" --stage mv --from-scratch --model small --batch 8 --max-frames 150 --lr 5e-4 --seed 1 \
  --threads "$threads" --save-every 250 --steps "$steps_mv" --view-dropout 0 &
train evaluator --data "$d" --stage evaluator --steps "$steps_eval" --seed 1 --threads "$threads" --save-every 250 &
wait

# 3. Evaluation. Table 1 analogue on the test split (all contents); the held-out contents' test clips
#    (every caption: the split is small).
ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1
  --sampler ddim --steps "$sampler_steps" --spacing leading --uncond-camera keep --height-norm frame --floor none
  --threads 2)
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

# 4. The content check of the held-out experiment: the share of frames with both wrists above the
#    head, for the held-out test clips' first captions (2 samples each) and, as a control, one-hand
#    prompts of seen contents (experiments/heldout_pose.py; needs python3 with numpy).
for n in $(cat "$d/heldout_test.txt"); do head -1 "$d/texts/$n.txt" | cut -d'#' -f1; done > "$res/heldout_prompts.txt"
grep -E "raise-up-(left|right)-hand|wave-(left|right)-hand" "$d/test_seen.txt" | head -29 > "$res/control_clips.txt"
for n in $(cat "$res/control_clips.txt"); do head -1 "$d/texts/$n.txt" | cut -d'#' -f1; done > "$res/control_prompts.txt"
pose() {  # OUTDIR PROMPTS CHECKPOINT ARGS...
  local o="$1" p="$2" c="$3"
  shift 3
  mkdir -p "$(dirname "$o")"
  [ -d "$o" ] || "$bin/m23-sample" --checkpoint "$c" --text-file "$p" --num 2 --seconds 4 --sampler ddim \
    --steps "$sampler_steps" --spacing leading --uncond-camera keep --height-norm frame --floor none --seed 1 \
    --threads 2 --no-gif "$@" -o "$o" > "$o.log" 2>&1
}
for set in heldout control; do
  pose "$res/pose_$set/mv_ho" "$res/${set}_prompts.txt" "$runs/mv_ho/checkpoint.safetensors"
  pose "$res/pose_$set/mv_ho_g25" "$res/${set}_prompts.txt" "$runs/mv_ho/checkpoint.safetensors" --guidance 2.5
  pose "$res/pose_$set/2d_ho" "$res/${set}_prompts.txt" "$runs/2d_ho/checkpoint.safetensors" --consistency-block
  pose "$res/pose_$set/mdm_ho" "$res/${set}_prompts.txt" "$runs/mdm_ho/checkpoint.safetensors"
  pose "$res/pose_$set/mv_full" "$res/${set}_prompts.txt" "$runs/mv_full/checkpoint.safetensors"
  pose "$res/pose_$set/mdm_full" "$res/${set}_prompts.txt" "$runs/mdm_full/checkpoint.safetensors"
done
py="${PYTHON:-python3}"
if "$py" -c "import numpy" 2>/dev/null; then
  for set in heldout control; do
    list="$d/heldout_test.txt"
    [ "$set" = control ] && list="$res/control_clips.txt"
    p="$res/pose_$set"
    "$py" "$here/heldout_pose.py" --list "$list" "Real=$d" "Motion-2-to-3, held out in 3D=$p/mv_ho" \
      "Motion-2-to-3, held out in 3D, guidance 2.5=$p/mv_ho_g25" "MAS (2D + CB), held out in 3D=$p/2d_ho" \
      "MDM, held out=$p/mdm_ho" "Motion-2-to-3, all contents=$p/mv_full" "MDM, all contents=$p/mdm_full" \
      > "$res/pose_$set.md"
  done
  echo "run: the content check in $res/pose_heldout.md and pose_control.md"
else
  echo "run: $py with numpy not found (set PYTHON): the content check's samples are in $res/pose_*, not summarised"
fi
