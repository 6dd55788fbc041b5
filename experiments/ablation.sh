#!/usr/bin/env bash
# Issue 13's ablation (experiments/REPORT.md, "Motion quality I"): on the Bandai-Namco test split,
# today's recipe, then each change added one at a time, then all together, for Motion-2-to-3, MAS
# and w/o pretrain, with MDM-3D at guidance 1.0 and 2.5 and the real motions on top; every row the
# HumanML3D metrics and the physics metrics (m23-eval), 3 replications.
#   experiments/ablation.sh [BUILD_DIR] [OUT_DIR]        (defaults: build/release, experiments/out)
# The changes (issue 13, 1-7) and what each costs:
#   sampling only (no training): 2 the published sampler (DDPM, 100 steps, fresh world noise every
#     step) against today's DDIM 20 "leading"; 6a the unconditional branch without the camera;
#     7 one height scale per clip and the floor constraint;
#   the mv stage retrained: 1 the base from the 2D EMA; 3 the text path trainable; 4 lr 1e-4 with
#     a warm-up (at today's batch 8); 6b view-attention dropout 0.1 and the root head from the 2D rows;
#   the 2D base retrained: 5 whole clips up to 300 frames.
# Also results/steps.md: quality against the sampler's steps (DDIM 10-100 trailing, leading, eta 1,
# DDPM 100) on today's model.
# long: the 2D base 3x longer (STEPS_2D_LONG) under today's mv stage, the experiment that decides
# whether the frozen base's budget is what loses.
# chirality: the chirality rule (--chirality feet) on the best rows.
# locomotion: results/locomotion.{json,md}, backward locomotion on the test clips that walk or run.
# ONLY (environment, comma separated: sampling,mv,scratch,steps,whole,long,chirality,locomotion,whole_all) limits what runs; by default
# all, in this order, so that an interrupted run has the cheap rows first.
# Sizes as experiments/run.sh (STEPS_2D 1500, STEPS_MV 1500, STEPS_MDM 1000, STEPS_EVAL 1500,
# REPS 3, THREADS 1); trainings run two at a time.
set -euo pipefail
only="${ONLY:-sampling,mv,scratch,steps,whole,long,chirality,locomotion,whole_all}"
. "$(dirname "$0")/common.sh" "$@"
"$here/prepare.sh" "$build" "$out"
d="$out/bandai"
wants() { [[ ",$only," == *",$1,"* ]]; }

# Today's recipe (the REPORT of 2026-12-17), written out so that changed defaults do not change it.
common=(--model small --batch 32 --lr 5e-4 --seed 1 --threads "$threads" --save-every 250)
crops=(--crop random --min-frames 40 --max-frames 150)
mv_base=(--stage mv --batch 8 --seed 1 --threads "$threads" --save-every 250 --steps "$steps_mv")
sw() {  # LR WARMUP INIT_WEIGHTS VIEW_DROPOUT ROOT_INIT [--train-text]: the mv switches of one run
  sw_args=(--lr "$1" --warmup "$2" --init-weights "$3" --view-dropout "$4" --root-init "$5" "${@:6}")
}
sw 1e-3 0 raw 0 random
mv_today=("${mv_base[@]}" "${crops[@]}" "${sw_args[@]}")
# Sampling: today's DDIM 20 "leading", the camera kept in the unconditional branch, per-frame height
# normalisation, no floor constraint; and the published sampler with this issue's recovery.
# Every array names the chirality rule (added after these rows were measured, the default since).
s_today=(--sampler ddim --steps 20 --spacing leading --uncond-camera keep --height-norm frame --floor none
  --chirality none)
s_ddpm=(--sampler ddpm --uncond-camera keep --height-norm frame --floor none --chirality none)
s_cam=(--sampler ddim --steps 20 --spacing leading --uncond-camera zero --height-norm frame --floor none
  --chirality none)
s_rec=(--sampler ddim --steps 20 --spacing leading --uncond-camera keep --height-norm clip --floor envelope
  --chirality none)
s_all=(--sampler ddpm --uncond-camera zero --height-norm clip --floor envelope --chirality none)
# The best sampling (the default of m23-sample and m23-eval since 2026-12-21): s_all with the chirality
# rule, which reflects a mostly mirror-image clip (the rows before that swapped its labels instead).
s_best=(--sampler ddpm --uncond-camera zero --height-norm clip --floor envelope --chirality feet)

train evaluator --data "$d" --stage evaluator --steps "$steps_eval" --seed 1 --threads "$threads" --save-every 250 &
train 2d_full --data "$d" --stage 2d --steps "$steps_2d" "${common[@]}" "${crops[@]}" &
wait
train mdm_full --data "$d" --stage mdm3d --steps "$steps_mdm" --model small --batch 32 --max-frames 100 --lr 5e-4 \
  --seed 1 --threads "$threads" --save-every 250 &
train mv_today --data "$d" --init "$runs/2d_full/checkpoint.safetensors" "${mv_today[@]}" &
wait

ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1 --threads 2
  --split test)
mm=(--mm-texts 16 --mm-gens 6 --mm-times 5)  # MultiModality: the key rows only (it costs 2/3 of a row more)
t=ablation
m2d="$runs/2d_full/checkpoint.safetensors"
mvt="$runs/mv_today/checkpoint.safetensors"
# The rows in order of what they decide, so that an interrupted run has the most telling ones.
evaluate $t "Real" --real "${mm[@]}"
evaluate $t "MDM-3D, guidance 2.5" --checkpoint "$runs/mdm_full/checkpoint.safetensors" --guidance 2.5 "${mm[@]}"
evaluate $t "M2-3 today" --checkpoint "$mvt" --views 4 "${s_today[@]}" "${mm[@]}"
if wants sampling; then
  evaluate $t "M2-3 +7 clip scale, floor" --checkpoint "$mvt" --views 4 "${s_rec[@]}"
  evaluate $t "MDM-3D, guidance 1.0" --checkpoint "$runs/mdm_full/checkpoint.safetensors" --guidance 1.0
fi
if wants mv; then
  mvr() {  # NAME SWITCHES...: an mv retraining on the 2D base
    local name="$1"
    shift
    sw "$@"
    train "$name" --data "$d" --init "$m2d" "${mv_base[@]}" "${crops[@]}" "${sw_args[@]}"
  }
  mvr mv_all 1e-4 100 ema 0.1 2d &
  mvr mv_all_text 1e-4 100 ema 0.1 2d --train-text &
  wait
  evaluate $t "M2-3 +1+4+6b (retrained), +7" --checkpoint "$runs/mv_all/checkpoint.safetensors" --views 4 \
    "${s_rec[@]}"
  evaluate $t "M2-3 +1+3+4+6b (retrained), +7" --checkpoint "$runs/mv_all_text/checkpoint.safetensors" \
    --views 4 "${s_rec[@]}"
  mvr mv_ema 1e-3 0 ema 0 random &
  mvr mv_lr 1e-4 100 raw 0 random &
  wait
  evaluate $t "M2-3 +1 EMA base" --checkpoint "$runs/mv_ema/checkpoint.safetensors" --views 4 "${s_today[@]}"
  evaluate $t "M2-3 +4 lr 1e-4, warm-up" --checkpoint "$runs/mv_lr/checkpoint.safetensors" --views 4 "${s_today[@]}"
fi
if wants sampling; then
  evaluate $t "M2-3 +2 DDPM 100" --checkpoint "$mvt" --views 4 "${s_ddpm[@]}"
  evaluate $t "M2-3 +2+6a+7" --checkpoint "$mvt" --views 4 "${s_all[@]}"
  evaluate $t "M2-3 today (guidance 2.5)" --checkpoint "$mvt" --views 4 --guidance 2.5 "${s_today[@]}"
  evaluate $t "M2-3 +6a uncond. camera 0 (guidance 2.5)" --checkpoint "$mvt" --views 4 --guidance 2.5 "${s_cam[@]}"
  evaluate $t "MAS today" --checkpoint "$m2d" --views 4 "${s_today[@]}"
  evaluate $t "MAS +2+6a+7" --checkpoint "$m2d" --views 4 "${s_all[@]}"
fi
if wants mv; then
  evaluate $t "M2-3 all but 5 (+1+3+4+6b retrained, +2+6a+7)" --checkpoint "$runs/mv_all_text/checkpoint.safetensors" \
    --views 4 "${s_all[@]}"
  mvr mv_text 1e-3 0 raw 0 random --train-text &
  mvr mv_drop_root 1e-3 0 raw 0.1 2d &
  wait
  evaluate $t "M2-3 +3 text trainable" --checkpoint "$runs/mv_text/checkpoint.safetensors" --views 4 "${s_today[@]}"
  evaluate $t "M2-3 +6b view dropout, root from 2D" --checkpoint "$runs/mv_drop_root/checkpoint.safetensors" \
    --views 4 "${s_today[@]}"
fi
if wants scratch; then
  train mv_scratch --data "$d" --stage mv --from-scratch --model small --batch 8 --crop random --min-frames 40 \
    --max-frames 150 --lr 5e-4 --seed 1 --threads "$threads" --save-every 250 --steps "$steps_mv" --view-dropout 0 &
  wait
  evaluate $t "w/o pretrain today" --checkpoint "$runs/mv_scratch/checkpoint.safetensors" --views 4 "${s_today[@]}"
  evaluate $t "w/o pretrain +2+6a+7" --checkpoint "$runs/mv_scratch/checkpoint.safetensors" --views 4 "${s_all[@]}"
  evaluate $t "w/o pretrain +2+6a+7, chirality (reflection)" --checkpoint "$runs/mv_scratch/checkpoint.safetensors" \
    --views 4 "${s_best[@]}"
fi
if wants steps; then  # quality against sampler steps (today's model, today's recovery), cheapest first
  rec=(--uncond-camera keep --height-norm frame --floor none --chirality none)
  for n in 10 20; do
    evaluate steps "DDIM $n trailing" --checkpoint "$mvt" --views 4 --sampler ddim --steps $n --spacing trailing \
      "${rec[@]}"
  done
  evaluate steps "DDIM 20 leading" --checkpoint "$mvt" --views 4 --sampler ddim --steps 20 --spacing leading "${rec[@]}"
  evaluate steps "DDIM 20 trailing, eta 1" --checkpoint "$mvt" --views 4 --sampler ddim --steps 20 \
    --spacing trailing --eta 1 "${rec[@]}"
  evaluate steps "DDIM 50 trailing" --checkpoint "$mvt" --views 4 --sampler ddim --steps 50 --spacing trailing \
    "${rec[@]}"
  evaluate steps "DDPM 100" --checkpoint "$mvt" --views 4 --sampler ddpm "${rec[@]}"
  evaluate steps "DDIM 100 trailing" --checkpoint "$mvt" --views 4 --sampler ddim --steps 100 --spacing trailing \
    "${rec[@]}"
fi
if wants whole; then  # 5: the 2D base on whole clips up to 300 frames, then today's mv stage on it
  # (change 5 alone, as the other rows add one change); the mv stage on whole clips too, with every
  # retraining switch, is whole_all (about 3 h on one core: 300-frame sequences cost ~5 s a step).
  train 2d_whole --data "$d" --stage 2d --steps "$steps_2d" "${common[@]}" --crop whole --min-frames 40 \
    --max-frames 300 &
  wait
  train mv_whole --data "$d" --init "$runs/2d_whole/checkpoint.safetensors" "${mv_today[@]}" &
  wait
  evaluate $t "M2-3 +5 whole clips (2D base)" --checkpoint "$runs/mv_whole/checkpoint.safetensors" --views 4 \
    "${s_today[@]}"
  evaluate $t "M2-3 +5 whole clips (2D base), +2+6a+7, chirality (reflection)" \
    --checkpoint "$runs/mv_whole/checkpoint.safetensors" --views 4 "${s_best[@]}"
  evaluate $t "MAS +5 whole clips, +2+6a+7, chirality (reflection)" \
    --checkpoint "$runs/2d_whole/checkpoint.safetensors" --views 4 "${s_best[@]}"
fi
if wants whole_all; then
  sw 1e-4 100 ema 0.1 2d --train-text
  train mv_whole_all --data "$d" --init "$runs/2d_whole/checkpoint.safetensors" "${mv_base[@]}" --crop whole \
    --max-frames 300 "${sw_args[@]}" &
  wait
  evaluate $t "M2-3 all (+5 whole clips), chirality (reflection)" \
    --checkpoint "$runs/mv_whole_all/checkpoint.safetensors" --views 4 "${s_best[@]}"
  evaluate $t "M2-3 all (+5 whole clips)" --checkpoint "$runs/mv_whole_all/checkpoint.safetensors" --views 4 \
    "${s_all[@]}"
fi
if wants long; then  # the 2D base trained longer (STEPS_2D_LONG, default 3 x 1500): is the frozen base's
  # budget what loses? The 2D run continues from 2d_full (m23-train --resume: the same run, bit for bit),
  # then today's mv stage on it; both sampled with 2 + 6a + 7.
  steps_long="${STEPS_2D_LONG:-$((3 * steps_2d))}"
  if [ ! -e "$runs/2d_long" ] && [ ! -f "$runs/2d_long.done" ]; then
    mkdir -p "$runs/2d_long"
    cp "$runs/2d_full/checkpoint.safetensors" "$runs/2d_full/log.csv" "$runs/2d_long/"
  fi
  train 2d_long --data "$d" --stage 2d --steps "$steps_long" "${common[@]}" "${crops[@]}"
  train mv_long --data "$d" --init "$runs/2d_long/checkpoint.safetensors" "${mv_today[@]}"
  evaluate $t "MAS, 2D base ${steps_long} steps, +2+6a+7" --checkpoint "$runs/2d_long/checkpoint.safetensors" \
    --views 4 "${s_all[@]}"
  evaluate $t "M2-3, 2D base ${steps_long} steps, +2+6a+7" --checkpoint "$runs/mv_long/checkpoint.safetensors" \
    --views 4 "${s_all[@]}"
fi
if wants chirality; then  # the chirality rule (sampling only): a mirror-image clip gets left and right swapped
  # The rows named "chirality" without "(reflection)" were measured with the rule's first form (labels
  # swapped); they stay as measured. MAS's row came after the change.
  evaluate $t "M2-3 +2+6a+7, chirality" --checkpoint "$mvt" --views 4 "${s_best[@]}"
  have() { [ -f "$runs/$1.done" ]; }
  have mv_long && evaluate $t "M2-3, 2D base ${STEPS_2D_LONG:-$((3 * steps_2d))} steps, +2+6a+7, chirality" \
    --checkpoint "$runs/mv_long/checkpoint.safetensors" --views 4 "${s_best[@]}"
  evaluate $t "M2-3 +2+6a+7, chirality (reflection)" --checkpoint "$mvt" --views 4 "${s_best[@]}"
  evaluate $t "MAS +2+6a+7, chirality (reflection)" --checkpoint "$m2d" --views 4 "${s_best[@]}"
  have 2d_long && evaluate $t "MAS, 2D base ${STEPS_2D_LONG:-$((3 * steps_2d))} steps, +2+6a+7, chirality" \
    --checkpoint "$runs/2d_long/checkpoint.safetensors" --views 4 "${s_best[@]}"
  lev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1 --threads 2
    --split test_locomotion)
  ev_saved=("${ev[@]}")
  ev=("${lev[@]}")
  evaluate locomotion "M2-3 +2+6a+7, chirality" --checkpoint "$mvt" --views 4 "${s_best[@]}"
  have mv_long && evaluate locomotion "M2-3, 2D base ${STEPS_2D_LONG:-$((3 * steps_2d))} steps, +2+6a+7, chirality" \
    --checkpoint "$runs/mv_long/checkpoint.safetensors" --views 4 "${s_best[@]}"
  ev=("${ev_saved[@]}")
fi
if wants locomotion; then  # backward locomotion and mirrored bodies (eval/physics.h) where they can be seen: the test clips
  # that walk, run or dash forwards or sideways (walk-back left out), for every model trained so far
  # (rows of runs not trained yet are added when the section runs again).
  grep -E '_(walk|walk-left|walk-right|walk-turn-left|walk-turn-right|run|dash)_' "$d/test.txt" \
    > "$d/test_locomotion.txt"
  ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1 --threads 2
    --split test_locomotion)
  lt=locomotion
  have() { [ -f "$runs/$1.done" ]; }
  evaluate $lt "Real" --real
  evaluate $lt "MDM-3D, guidance 1.0" --checkpoint "$runs/mdm_full/checkpoint.safetensors" --guidance 1.0
  evaluate $lt "MAS +2+6a+7" --checkpoint "$m2d" --views 4 "${s_all[@]}"
  evaluate $lt "M2-3 +2+6a+7" --checkpoint "$mvt" --views 4 "${s_all[@]}"
  have mv_all_text && evaluate $lt "M2-3 all but 5 (+1+3+4+6b retrained, +2+6a+7)" \
    --checkpoint "$runs/mv_all_text/checkpoint.safetensors" --views 4 "${s_all[@]}"
  have mv_scratch && evaluate $lt "w/o pretrain +2+6a+7" --checkpoint "$runs/mv_scratch/checkpoint.safetensors" \
    --views 4 "${s_all[@]}"
  have 2d_long && evaluate $lt "MAS, 2D base ${STEPS_2D_LONG:-$((3 * steps_2d))} steps, +2+6a+7" \
    --checkpoint "$runs/2d_long/checkpoint.safetensors" --views 4 "${s_all[@]}"
  have mv_long && evaluate $lt "M2-3, 2D base ${STEPS_2D_LONG:-$((3 * steps_2d))} steps, +2+6a+7" \
    --checkpoint "$runs/mv_long/checkpoint.safetensors" --views 4 "${s_all[@]}"
fi
echo "ablation: $res/$t.md; times in $out/times.txt"
