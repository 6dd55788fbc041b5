#!/usr/bin/env bash
# Issue 15's experiment (experiments/REPORT.md, "Motion quality II"): 3D data scarce, 2D plentiful.
#   experiments/scarce.sh [BUILD_DIR] [OUT_DIR]          (defaults: build/release, experiments/out)
# Data (OUT/scarce/): every Bandai-Namco clip imported once (1,537 takes, one split by a hash of the
# name: test 25 %, val 10 %). The 3D stage and MDM-3D get the training clips of dataset-1 without its
# "old" and "active" takes plus the "normal" style of dataset-2 (train3d.txt). The 2D stage also gets
# the rest as 2D only: the training clips of dataset-2's "active" and "elderly" styles and of
# dataset-1's "old" and "active" ones through synth2d (2 hand-held videos each, detector noise,
# dropped joints), and Penn Action's 1,258 training videos (real keypoints, penn13 mapped to SMPL-22
# with the 9 joints it lacks and the invisible ones masked out of the loss; sides swapped to the
# subject's, data/import_penn.h), merged into one 2D set (m23-data merge2d).
# Methods, at equal total compute (one core each; STEPS_2D + STEPS_MV steps of the two-stage
# pipeline, its training time T; w/o pretrain and MDM-3D get as many steps as fit in T at their
# measured step time): Motion-2-to-3 with the 2D-only data, the same without it, MAS (the 2D base
# with the 2D-only data and the consistency block), w/o pretrain, MDM-3D. Evaluated on the test
# clips of all styles (test_all.txt) and of the styles only 2D saw (test_2donly.txt), with an
# evaluator trained on all training clips, and the physics metrics.
# Sizes (environment): STEPS_2D (1200) STEPS_MV (1200) STEPS_EVAL (1000) REPS (3) THREADS (1 per job)
# SAMPLER (the sampling flags of every row; default DDIM 20 trailing, with m23-eval's recovery
# defaults). STEPS_2D_LONG (4000): the long section's 2D bases. ONLY (comma separated:
# train,eval,content,long) limits what runs (content: the pose tests of
# Penn Action's actions, seen only in 2D, and the gait of a style seen only in 2D; NUM samples per
# prompt, default 30; MODELS, default "mv_extra mv_scarce mdm").
set -euo pipefail
STEPS_2D="${STEPS_2D:-1200}"
STEPS_MV="${STEPS_MV:-1200}"
STEPS_EVAL="${STEPS_EVAL:-1000}"
export STEPS_2D STEPS_MV STEPS_EVAL
only="${ONLY:-train,eval,content,long}"
. "$(dirname "$0")/common.sh" "$@"
wants() { [[ ",$only," == *",$1,"* ]]; }
shared="${SHARED:-../shared}"
s="$out/scarce"
mkdir -p "$s"
d="$s/bandai"
x2="$s/extra2d"

# ---- data ----
if [ ! -f "$d/train.txt" ]; then
  rm -rf "$d"
  "$bin/m23-data" import-bandai "$shared/data/bandai" -o "$d" --val-fraction 0.1 --test-fraction 0.25 --seed 0 -q
fi
# Clip names carry dataset, content and style: dataset-N_CONTENT_STYLE_TAKE[_SEGMENT].
only2d='^(dataset-1_[^_]+_(old|active)_|dataset-2_[^_]+_(active|elderly)_)'
grep -vE "$only2d" "$d/train.txt" > "$d/train3d.txt" || true
grep -E "$only2d" "$d/train.txt" > "$d/train2donly.txt" || true
cp "$d/test.txt" "$d/test_all.txt"
grep -E "$only2d" "$d/test.txt" > "$d/test_2donly.txt" || true
grep -vE "$only2d" "$d/test.txt" > "$d/test_3d.txt" || true
if [ ! -f "$s/styles2d/train.txt" ]; then
  h3="$s/styles3d"
  rm -rf "$h3" "$s/styles2d"
  mkdir -p "$h3/new_joints" "$h3/new_joint_vecs" "$h3/texts"
  while read -r n; do
    for sub in new_joints new_joint_vecs; do ln -s "$(realpath "$d/$sub/$n.npy")" "$h3/$sub/$n.npy"; done
    ln -s "$(realpath "$d/texts/$n.txt")" "$h3/texts/$n.txt"
  done < "$d/train2donly.txt"
  cp "$d/train2donly.txt" "$h3/train.txt"
  cp "$d/train2donly.txt" "$h3/all.txt"
  : > "$h3/val.txt"
  : > "$h3/test.txt"
  cp "$d/Mean.npy" "$d/Std.npy" "$d/licence.txt" "$h3/"
  "$bin/m23-data" synth2d "$h3" -o "$s/styles2d" --views 2 --seed 0 -q
fi
[ -f "$s/penn/train.txt" ] || "$bin/m23-data" import-penn "$shared/data/penn_action" -o "$s/penn"
[ -f "$x2/train.txt" ] || "$bin/m23-data" merge2d "$s/styles2d" "$s/penn" -o "$x2"
# m23-train reads one --split name from both datasets: the 2D set's train split under the 3D name.
cp "$x2/train.txt" "$x2/train3d.txt"
for f in train train3d train2donly test_all test_3d test_2donly; do
  printf 'scarce: %-12s %4d clips\n' "$f" "$(wc -l < "$d/$f.txt")"
done
printf 'scarce: 2D-only videos %d (synth2d %d, Penn Action %d)\n' "$(wc -l < "$x2/train.txt")" \
  "$(wc -l < "$s/styles2d/train.txt")" "$(wc -l < "$s/penn/train.txt")"

# ---- training ----
runs="$s/runs"
res="$s/results"
mkdir -p "$runs" "$res"
common=(--model small --batch 32 --lr 5e-4 --seed 1 --threads "$threads" --save-every 100 --split train3d)
rate() {  # NAME: seconds per step of a finished run (its log.csv: elapsed seconds in the last row)
  python3 - "$runs/$1/log.csv" << 'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(float(rows[-1]["seconds"]) / int(rows[-1]["step"]))
EOF
}
if wants train; then
  train 2d_extra --data "$d" --data2d "$x2" --stage 2d --steps "$STEPS_2D" "${common[@]}" &
  train 2d_scarce --data "$d" --stage 2d --steps "$STEPS_2D" "${common[@]}" &
  wait
  train mv_extra --data "$d" --init "$runs/2d_extra/checkpoint.safetensors" --stage mv --batch 8 --seed 1 \
    --threads "$threads" --save-every 100 --split train3d --steps "$STEPS_MV" &
  train mv_scarce --data "$d" --init "$runs/2d_scarce/checkpoint.safetensors" --stage mv --batch 8 --seed 1 \
    --threads "$threads" --save-every 100 --split train3d --steps "$STEPS_MV" &
  wait
  # Equal compute: T = the two-stage pipeline's training time (with the 2D-only data) at its step
  # counts; w/o pretrain and MDM-3D get T / (their seconds per step) steps. The four step times come
  # from 40-step probe runs made one after another under the same load (log.csv's seconds).
  for probe in 2d mv scratch mdm; do
    [ -f "$runs/probe_$probe/log.csv" ] && continue
    rm -rf "$runs/probe_$probe"
    case $probe in
      2d) args=(--data2d "$x2" --stage 2d --batch 32 --model small --lr 5e-4) ;;
      mv) args=(--init "$runs/2d_extra/checkpoint.safetensors" --stage mv --batch 8) ;;
      scratch) args=(--stage mv --from-scratch --batch 8 --model small --lr 5e-4) ;;
      mdm) args=(--stage mdm3d --batch 32 --model small --max-frames 100 --lr 5e-4) ;;
    esac
    "$bin/m23-train" --data "$d" --split train3d "${args[@]}" --steps 40 --seed 1 --threads "$threads" \
      -o "$runs/probe_$probe" > "$runs/probe_$probe.log" 2>&1
  done
  budget=$(python3 -c "print($(rate probe_2d) * $STEPS_2D + $(rate probe_mv) * $STEPS_MV)")
  steps_of() { python3 -c "print(int(round($budget / $(rate "$1"))))"; }
  n_scratch=$(steps_of probe_scratch)
  n_mdm=$(steps_of probe_mdm)
  echo "scarce: budget $budget s per method: w/o pretrain $n_scratch steps, MDM-3D $n_mdm steps" | tee "$s/budget.txt"
  train scratch --data "$d" --stage mv --from-scratch --model small --batch 8 --lr 5e-4 --seed 1 --threads "$threads" \
    --save-every 100 --split train3d --steps "$n_scratch" &
  train mdm --data "$d" --stage mdm3d --model small --batch 32 --max-frames 100 --lr 5e-4 --seed 1 --threads "$threads" \
    --save-every 100 --split train3d --steps "$n_mdm" &
  train evaluator --data "$d" --stage evaluator --steps "$STEPS_EVAL" --seed 1 --threads "$threads" \
    --save-every 250 &
  wait
fi

# ---- evaluation ----
if wants eval; then
  read -r -a sampler <<< "${SAMPLER:---sampler ddim --steps 20 --spacing trailing}"
  for split in test_all test_2donly; do
    ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1 --threads 2
      --split "$split")
    t="scarce_$split"
    evaluate $t "Real" --real
    evaluate $t "MDM-3D (3D part)" --checkpoint "$runs/mdm/checkpoint.safetensors" "${sampler[@]}"
    evaluate $t "Motion-2-to-3, 2D pretraining with the 2D-only data" \
      --checkpoint "$runs/mv_extra/checkpoint.safetensors" "${sampler[@]}"
    evaluate $t "Motion-2-to-3, 2D pretraining on the 3D part only" \
      --checkpoint "$runs/mv_scarce/checkpoint.safetensors" "${sampler[@]}"
    evaluate $t "w/o pretrain" --checkpoint "$runs/scratch/checkpoint.safetensors" "${sampler[@]}"
    evaluate $t "MAS (2D base with the 2D-only data + CB)" \
      --checkpoint "$runs/2d_extra/checkpoint.safetensors" "${sampler[@]}"
  done
fi

# ---- the two 2D bases trained on to STEPS_2D_LONG (copies resumed), sampled as MAS ----
if wants long; then
  long="${STEPS_2D_LONG:-4000}"
  for b in extra scarce; do
    if [ ! -f "$runs/2d_${b}_long.done" ]; then
      [ -f "$runs/2d_${b}_long/checkpoint.safetensors" ] || cp -r "$runs/2d_$b" "$runs/2d_${b}_long"
      "$bin/m23-train" --resume "$runs/2d_${b}_long/checkpoint.safetensors" --steps "$long" --threads "$threads" \
        -o "$runs/2d_${b}_long" > "$runs/2d_${b}_long.log" 2>&1 &
    fi
  done
  wait
  touch "$runs/2d_extra_long.done" "$runs/2d_scarce_long.done"
  read -r -a sampler <<< "${SAMPLER:---sampler ddim --steps 20 --spacing trailing}"
  ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications "$reps" --seed 1 --threads 2
    --split test_all)
  evaluate scarce_long "MAS, 2D base with the 2D-only data, $long steps" \
    --checkpoint "$runs/2d_extra_long/checkpoint.safetensors" "${sampler[@]}"
  evaluate scarce_long "MAS, 2D base on the 3D part only, $long steps" \
    --checkpoint "$runs/2d_scarce_long/checkpoint.safetensors" "${sampler[@]}"
  # Its pose tests and gait: MODELS=2d_extra_long NUM=20 ONLY=content experiments/scarce.sh
fi

# ---- contents and a style seen only in 2D ----
if wants content; then
  num="${NUM:-30}"
  c="$s/content"
  mkdir -p "$c"
  read -r -a sampler <<< "${SAMPLER:---sampler ddim --steps 20 --spacing trailing}"
  declare -A prompt=([jumping_jacks]="a person does jumping jacks." [squat]="a person does squats."
    [pushup]="a person does push-ups." [situp]="a person does sit-ups." [golf_swing]="a person swings a golf club."
    [tennis_serve]="a person serves a tennis ball.")
  read -r -a models <<< "${MODELS:-mv_extra mv_scarce mdm}"
  sample() {  # MODEL NAME PROMPT: NUM samples of 4 s into content/MODEL/NAME
    local o="$c/$1/$2"
    [ -f "$o.done" ] && return
    rm -rf "$o"
    mkdir -p "$(dirname "$o")"
    "$bin/m23-sample" --checkpoint "$runs/$1/checkpoint.safetensors" --text "$3" --num "$num" --seconds 4 \
      "${sampler[@]}" --seed 1 --threads 2 --no-gif -o "$o" > "$o.log" 2>&1
    touch "$o.done"
  }
  for a in jumping_jacks squat pushup situp golf_swing tennis_serve; do
    for m in "${models[@]}"; do
      sample "$m" "$a" "${prompt[$a]}"
      "$bin/m23-eval" --pose-test "$a" --motions "$c/$m/$a" -o "$c/$m/$a.json" > "$c/$m/$a.txt"
      tail -1 "$c/$m/$a.txt"
    done
  done
  for st in plain:"a person walks forward." elderly:"an elderly person walks forward." \
    active:"an energetic person walks forward."; do
    for m in "${models[@]}"; do
      sample "$m" "walk_${st%%:*}" "${st#*:}"
      "$bin/m23-eval" --gait --motions "$c/$m/walk_${st%%:*}" -o "$c/$m/walk_${st%%:*}.json" > "$c/$m/walk_${st%%:*}.txt"
      echo "$m ${st%%:*}: $(tail -1 "$c/$m/walk_${st%%:*}.txt")"
    done
  done
  # The real walks of dataset-2 by style (every split), at the layout's 20 fps.
  for st in normal elderly active; do
    ls "$d/new_joints/" | grep -E "^dataset-2_walk_${st}_" | sed "s|^|$d/new_joints/|" > "$c/real_walk_$st.txt"
    # shellcheck disable=SC2046
    "$bin/m23-eval" --gait --fps 20 --motions $(cat "$c/real_walk_$st.txt") -o "$c/real_walk_$st.json" \
      > "$c/real_walk_$st.txt.out"
    echo "real $st: $(tail -1 "$c/real_walk_$st.txt.out")"
  done
  # A picture of each: the first sample of every action and model that passes its test (or the
  # first sample when none does), a contact sheet of 8 frames; content/pictures.txt says which.
  : > "$c/pictures.txt"
  for a in jumping_jacks squat pushup situp golf_swing tennis_serve; do
    for m in "${models[@]}"; do
      f=$(python3 -c "
import json, sys
s = json.load(open(sys.argv[1]))['samples']
p = [x['file'] for x in s if x['pass']]
print((p or [s[0]['file']])[0], 'pass' if p else 'fail')" "$c/$m/$a.json")
      fps=$([ "$m" = mdm ] && echo 20 || echo 30)
      "$bin/m23-data" render "${f% *}" -o "$c/$m/$a.png" --fps "$fps" --size 160 200 --fixed-camera > /dev/null
      echo "$m $a ${f##* } ${f% *}" >> "$c/pictures.txt"
    done
  done
fi
