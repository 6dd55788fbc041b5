#!/usr/bin/env bash
# The shipped model of issue 15 (models/README.md): 3D from every Bandai-Namco style (the training
# split of experiments/scarce.sh's import: 1,008 clips of all 1,537 takes; its 405 test clips are
# kept out to measure it), 2D also from Penn Action's 1,112 training videos (so that "a person does
# jumping jacks" has something to come from), the small model, the corrected recipe (the mv stage's
# measured defaults on a frozen base). Checkpoints are kept along the way and evaluated, so that the
# number of steps is chosen from FID against steps, not guessed.
#   experiments/shipped.sh [BUILD_DIR] [OUT_DIR]          (defaults: build/release, experiments/out)
# Needs experiments/scarce.sh's data and evaluator (OUT/scarce). Sizes (environment): STEPS_2D
# (6000, kept every KEEP_2D 1500), STEPS_MV (3000, kept every KEEP_MV 1000), THREADS (1 per job).
# ONLY (comma separated: train,curve,guidance,reps,export; guidance and reps are not in the default) limits what runs; CURVE_2D / CURVE_MV (steps, space
# separated) pick the kept checkpoints the curve evaluates (default: all). Clips shorter than the
# crops train whole (m23-train --min-clip-frames 16, its default: Penn's jumping jacks are 18-42 frames). The steps curve is sampled with DDIM 20
# trailing, 1 replication (a curve, not a table row); the export is the last mv checkpoint.
set -euo pipefail
STEPS_2D="${STEPS_2D:-6000}"
STEPS_MV="${STEPS_MV:-3000}"
keep_2d="${KEEP_2D:-1500}"
keep_mv="${KEEP_MV:-1000}"
export STEPS_2D STEPS_MV
only="${ONLY:-train,curve,export}"
. "$(dirname "$0")/common.sh" "$@"
wants() { [[ ",$only," == *",$1,"* ]]; }
s="$out/scarce"
d="$s/bandai"
for f in "$d/train.txt" "$s/penn/train.txt"; do
  [ -f "$f" ] || { echo "shipped: $f is missing (run experiments/scarce.sh first)" >&2; exit 1; }
done
runs="$out/shipped"
res="$out/shipped/results"
mkdir -p "$runs" "$res"

if wants train; then
  train 2d --data "$d" --data2d "$s/penn" --stage 2d --steps "$STEPS_2D" --model small --batch 32 --lr 5e-4 --seed 1 \
    --threads "$threads" --save-every "$keep_2d" --keep
  train mv --data "$d" --init "$runs/2d/checkpoint.safetensors" --stage mv --batch 8 --seed 1 --threads "$threads" \
    --save-every "$keep_mv" --keep --steps "$STEPS_MV"
fi
if wants curve; then
  [ -f "$s/runs/evaluator/evaluator.safetensors" ] || { echo "shipped: no evaluator (experiments/scarce.sh)" >&2; exit 1; }
  ev=(--evaluator "$s/runs/evaluator/evaluator.safetensors" --data "$d" --split test --replications 1 --seed 1
    --threads 2 --sampler ddim --steps 20 --spacing trailing)
  # The kept checkpoints at these steps (CURVE_MV, CURVE_2D: space separated; default every kept one).
  for f in "$runs"/mv/checkpoint_*.safetensors; do
    [ -f "$f" ] || continue
    k="${f##*_}"
    k="$((10#${k%.safetensors}))"
    [ -z "${CURVE_MV:-}" ] || [[ " $CURVE_MV " == *" $k "* ]] || continue
    evaluate steps "Motion-2-to-3, mv step $k" --checkpoint "$f"
  done
  for f in "$runs"/2d/checkpoint_*.safetensors; do
    [ -f "$f" ] || continue
    k="${f##*_}"
    k="$((10#${k%.safetensors}))"
    [ -z "${CURVE_2D:-}" ] || [[ " $CURVE_2D " == *" $k "* ]] || continue
    evaluate steps "MAS (2D + CB), 2D step $k" --checkpoint "$f"
  done
fi
if wants guidance; then
  # Classifier-free guidance for the last mv checkpoint (the released run samples at 1; MDM at
  # 2.5): the same sampler and test split as the curve, GUIDANCE (space separated) the scales.
  [ -f "$s/runs/evaluator/evaluator.safetensors" ] || { echo "shipped: no evaluator (experiments/scarce.sh)" >&2; exit 1; }
  ev=(--evaluator "$s/runs/evaluator/evaluator.safetensors" --data "$d" --split test --replications 1 --seed 1
    --threads 2 --sampler ddim --steps 20 --spacing trailing)
  step="$(tail -n 1 "$runs/mv/log.csv" | cut -d, -f1)"
  for g in ${GUIDANCE:-1 1.5 2.5 4}; do
    evaluate guidance "Motion-2-to-3, mv step $step, guidance $g" --checkpoint "$runs/mv/checkpoint.safetensors" \
      --guidance "$g"
  done
fi
if wants reps; then
  # Repetitions and feet (REPORT.md, "The shipped model's candidate: repetitions and feet"): Penn
  # Action with its one-repetition clips of repetition exercises played back to back to 6 s and
  # all its videos in train (no measure here uses Penn's test videos); the 12,000-step 2D base
  # (2d_12k) fine-tuned on it (2d_reps); mv stages of 3000 steps on the two bases with and without
  # the foot losses; then each one's export, test_shipped_model, a row of the steps curve's FID
  # protocol (results/shipped_reps) and the jumping-jacks pose test on 30 samples.
  shared="${SHARED:-../shared}"
  [ -f "$runs/penn_reps/train.txt" ] || "$bin/m23-data" import-penn "$shared/data/penn_action" -o "$runs/penn_reps" \
    --repeat-reps 6 --all-train -q
  [ -f "$runs/2d_12k/checkpoint.safetensors" ] || { echo "shipped: $runs/2d_12k is missing" >&2; exit 1; }
  train 2d_reps --data "$d" --data2d "$runs/penn_reps" --init "$runs/2d_12k/checkpoint.safetensors" --stage 2d \
    --steps 3000 --model small --batch 32 --lr 2e-4 --seed 2 --threads "$threads" --save-every 500 --keep
  mv=(--data "$d" --stage mv --batch 8 --seed 1 --threads "$threads" --save-every 1000 --keep --steps 3000)
  # mv_12k_fc1flat was trained by the first form of the contact loss (every step weighted alike);
  # the code now weights it by abar_t, so that row is not reproducible with this script.
  train mv_12k_fca1 "${mv[@]}" --init "$runs/2d_12k/checkpoint.safetensors" --foot-contact 1
  train mv_reps_fc0 "${mv[@]}" --init "$runs/2d_reps/checkpoint.safetensors"
  train mv_reps_fv1 "${mv[@]}" --init "$runs/2d_reps/checkpoint.safetensors" --foot-velocity 1
  train mv_12k_fv01 "${mv[@]}" --init "$runs/2d_12k/checkpoint.safetensors" --foot-velocity 0.1
  [ -f "$s/runs/evaluator/evaluator.safetensors" ] || { echo "shipped: no evaluator (experiments/scarce.sh)" >&2; exit 1; }
  ev=(--evaluator "$s/runs/evaluator/evaluator.safetensors" --data "$d" --split test --replications 1 --seed 1
    --threads 2 --sampler ddim --steps 20 --spacing trailing)
  for r in ${REPS_EVAL:-mv_12k_fca1 mv_reps_fc0 mv_reps_fv1 mv_12k_fv01}; do
    [ -f "$runs/$r/checkpoint.safetensors" ] || continue
    "$bin/m23-train" --export "$runs/$r/checkpoint.safetensors" -o "$runs/candidate_$r.safetensors"
    M23_SHIPPED_TEST_CHECKPOINT="$runs/candidate_$r.safetensors" "$build/tests/test_shipped_model" \
      > "$res/shipped_candidate_${r}_tests.txt" 2>&1 || true
    echo "$r: $(grep -c 'ERROR' "$res/shipped_candidate_${r}_tests.txt") failed checks"
    evaluate shipped_reps "$r" --checkpoint "$runs/$r/checkpoint.safetensors"
    jj="$runs/jacks/$r"
    mkdir -p "$runs/jacks"
    [ -f "$jj.done" ] || { rm -rf "$jj"; "$bin/m23-sample" --checkpoint "$runs/candidate_$r.safetensors" \
      --text "a person does jumping jacks" --num 30 --seed 1 --threads 2 --no-gif -o "$jj" > "$jj.log" 2>&1 && touch "$jj.done"; }
    "$bin/m23-eval" --pose-test jumping_jacks --motions "$jj" -o "$jj.json" > "$jj.txt"
    echo "$r: $(tail -1 "$jj.txt")"
  done
fi
if wants export; then
  "$bin/m23-train" --export "$runs/mv/checkpoint.safetensors" -o "$runs/m23-small-bandai.safetensors"
  echo "shipped: $runs/m23-small-bandai.safetensors"
fi
