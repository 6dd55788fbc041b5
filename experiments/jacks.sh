#!/usr/bin/env bash
# Why "a person does jumping jacks" does not reach 3D (REPORT.md, "Why jumping jacks do not reach
# 3D"): where along the pipeline the movement is lost, measured on 30 samples per step
# (DDPM 100, --seed 1) with the arms rule of experiments/views_pose.py (2D views, and --joints3d
# on the 3D joints), the views' agreement on the arms' phase (the correlation of the wrists' height
# between views), the ankles' spread, and m23-eval --pose-test jumping_jacks (the full 3D test).
#   experiments/jacks.sh [BUILD_DIR] [OUT_DIR]    (defaults: build/release, experiments/out)
# Runs (2 threads each, one after the other):
#   2d_penn  the small 2D model on Penn Action alone (repetitions played back to back to 6 s, all
#            videos in train), 3000 steps
#   mv_penn  the mv stage on it, 3D from Bandai (experiments/scarce.sh's import), 1500 steps
#   2d_mix   the small 2D model on Bandai 3D and the same Penn data (half of every batch), 4000 steps
#   mv_mix   the mv stage on it, 1500 steps
# Then per model: one view alone (m23-sample --views 1), MAS / mv with the published ring of 4
# views, and with a fan of 4 views 20 degrees apart (--view-step 20).
# MODELS (default "penn mix") and ONLY (comma separated: train,measure,curve; default all) limit
# what runs.
set -euo pipefail
THREADS="${THREADS:-2}"
models="${MODELS:-penn mix}"
only="${ONLY:-train,measure,curve}"
wants() { [[ ",$only," == *",$1,"* ]]; }
. "$(dirname "$0")/common.sh" "$@"
shared="${SHARED:-../shared}"
py=/usr/bin/python3  # numpy
d="$out/scarce/bandai"
[ -f "$d/train.txt" ] || "$bin/m23-data" import-bandai "$shared/data/bandai" -o "$d" --val-fraction 0.1 \
  --test-fraction 0.25 --seed 0 -q
j="$out/jacks"
mkdir -p "$j"
runs="$j/runs"
res="$j/results"
mkdir -p "$runs" "$res"
p="$j/penn_reps"
[ -f "$p/train.txt" ] || "$bin/m23-data" import-penn "$shared/data/penn_action" -o "$p" --repeat-reps 6 \
  --all-train -q
common2d=(--stage 2d --model small --batch 32 --lr 5e-4 --seed 1 --threads "$THREADS" --save-every 500 --keep)
for m in $models; do
  wants train || break
  case $m in
    penn) train 2d_penn --data2d "$p" --steps 3000 "${common2d[@]}" ;;
    mix) train 2d_mix --data "$d" --data2d "$p" --steps 4000 "${common2d[@]}" ;;
  esac
  train "mv_$m" --data "$d" --init "$runs/2d_$m/checkpoint.safetensors" --stage mv --batch 8 --seed 1 \
    --threads "$THREADS" --save-every 500 --keep --steps 1500
done

text="a person does jumping jacks."
measure() {  # NAME CHECKPOINT m23-sample-ARGS...: 30 samples and their figures in results/NAME.txt
  local name="$1" ckpt="$2"
  shift 2
  local o="$j/samples/$name"
  mkdir -p "$j/samples"
  if [ ! -f "$o.done" ]; then
    rm -rf "$o"
    "$bin/m23-sample" --checkpoint "$ckpt" --text "$text" --num 30 --seed 1 --threads "$THREADS" --no-gif \
      "$@" -o "$o" > "$o.log" 2>&1
    touch "$o.done"
  fi
  {
    echo "# $name: m23-sample --checkpoint $ckpt --text \"$text\" --num 30 --seed 1 $*"
    echo "## views (2D arms rule)"
    "$py" "$here/views_pose.py" "$o" --json "$res/$name.views.json"
    if ls "$o"/*_jumping_jacks.npy > /dev/null 2>&1; then
      echo "## 3D joints (arms rule)"
      "$py" "$here/views_pose.py" --joints3d "$o" --json "$res/$name.joints3d.json"
      echo "## 3D joints (m23-eval --pose-test jumping_jacks: arms and ankles)"
      "$bin/m23-eval" --pose-test jumping_jacks --motions "$o" -o "$res/$name.pose.json"
    fi
    echo "## phase agreement and the ankles' spread"
    "$py" - "$o" << 'EOF'
import glob, sys
import numpy as np
corr, spread_lo, spread_hi, spread3 = [], [], [], []
for f in sorted(glob.glob(sys.argv[1] + "/*.views.npy")):
    v = np.load(f).astype(np.float64)  # (V, F, 22, 2), image y down; point p is SMPL joint p + 1
    y = v[..., 1]
    height = np.median(np.maximum(y[:, :, 6], y[:, :, 7]) - y[:, :, 14], axis=1)
    lift = (y[:, :, 14] - np.maximum(y[:, :, 19], y[:, :, 20])) / height[:, None]
    if len(v) > 1:
        c = np.corrcoef(lift)
        corr.append(np.nanmean(c[np.triu_indices(len(v), 1)]))
    s = np.abs(v[:, :, 6, 0] - v[:, :, 7, 0]) / height[:, None]
    spread_lo += list(s.min(axis=1))
    spread_hi += list(s.max(axis=1))
    g = f[:-len(".views.npy")] + ".npy"
    try:
        jj = np.load(g)
        hh = np.median(jj[:, 15, 1] - np.minimum(jj[:, 7, 1], jj[:, 8, 1]))
        spread3.append(np.linalg.norm(jj[:, 7, [0, 2]] - jj[:, 8, [0, 2]], axis=1).max() / hh)
    except FileNotFoundError:
        pass
print(f"views {len(spread_lo)}: ankles' spread / figure height in a view, median min {np.median(spread_lo):.2f}, "
      f"median max {np.median(spread_hi):.2f}")
if corr:
    print(f"the wrists' height, mean correlation between the views of a sample: {np.mean(corr):.2f}")
if spread3:
    print(f"3D: the ankles' largest horizontal spread / head height, median {np.median(spread3):.2f} "
          f"(the pose test's open pose needs > 0.25 H)")
EOF
  } > "$res/$name.txt" 2>&1
  echo "jacks: $name: $(grep -h '^views_pose:\|^jumping_jacks:' "$res/$name.txt" | tr '\n' ' ')"
}
# The 2D training clips themselves, by the same rule.
"$py" "$here/views_pose.py" "$p" --json "$res/penn_clips.json" > "$res/penn_clips.txt"
echo "jacks: Penn Action's clips: $(tail -n 1 "$res/penn_clips.txt")"
for m in $models; do
  wants measure || break
  measure "2d_${m}_one" "$runs/2d_$m/checkpoint.safetensors" --views 1
  measure "2d_${m}_mas" "$runs/2d_$m/checkpoint.safetensors" --save-views
  measure "2d_${m}_mas_fan20" "$runs/2d_$m/checkpoint.safetensors" --save-views --view-step 20
  # Classifier-free guidance 4 (the published run samples at 1, MDM at 2.5).
  measure "2d_${m}_one_g4" "$runs/2d_$m/checkpoint.safetensors" --views 1 --guidance 4
  measure "2d_${m}_mas_g4" "$runs/2d_$m/checkpoint.safetensors" --save-views --guidance 4
  measure "2d_${m}_mas_fan20_g4" "$runs/2d_$m/checkpoint.safetensors" --save-views --view-step 20 --guidance 4
  measure "2d_${m}_mas_g2.5" "$runs/2d_$m/checkpoint.safetensors" --save-views --guidance 2.5
  measure "2d_${m}_mas_fan20_g2.5" "$runs/2d_$m/checkpoint.safetensors" --save-views --view-step 20 \
    --guidance 2.5
  [ -f "$runs/mv_$m.done" ] || { echo "jacks: mv_$m is not trained yet"; continue; }
  measure "mv_${m}" "$runs/mv_$m/checkpoint.safetensors" --save-views
  measure "mv_${m}_g4" "$runs/mv_$m/checkpoint.safetensors" --save-views --guidance 4
done
# One view alone against the 2D stage's steps (every kept checkpoint; 20 samples, DDIM 20 trailing).
for m in $models; do
  wants curve || break
  for f in "$runs/2d_$m"/checkpoint_*.safetensors; do
    k="${f##*_}"
    k="$((10#${k%.safetensors}))"
    o="$j/samples/curve_${m}_$k"
    grep -q "^2d_$m step $k:" "$res/curve.txt" 2> /dev/null && continue
    rm -rf "$o"
    "$bin/m23-sample" --checkpoint "$f" --text "$text" --views 1 --num 20 --seed 1 --sampler ddim --steps 20 \
      --threads "$THREADS" --no-gif -o "$o" > "$o.log" 2>&1
    echo "2d_$m step $k: $("$py" "$here/views_pose.py" "$o" | tail -n 1)" >> "$res/curve.txt"
    o="$j/samples/curve_${m}_${k}_g4"
    rm -rf "$o"
    "$bin/m23-sample" --checkpoint "$f" --text "$text" --views 1 --num 20 --seed 1 --sampler ddim --steps 20 \
      --guidance 4 --threads "$THREADS" --no-gif -o "$o" > "$o.log" 2>&1
    echo "2d_$m step $k, guidance 4: $("$py" "$here/views_pose.py" "$o" | tail -n 1)" >> "$res/curve.txt"
  done
done
cat "$res/curve.txt"
