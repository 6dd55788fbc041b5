#!/usr/bin/env bash
# The README's main job on the built-in default:
#   1. motions from the shipped checkpoint (models/m23-small-bandai.safetensors, m23-sample's
#      default; trained by m23-train on Bandai-Namco motion capture, CC BY-NC 4.0: non-commercial
#      use only, see models/README.md) with m23-sample's defaults: a few seconds;
#   2. the training pipeline end to end in miniature: the procedural dataset (m23-data procedural,
#      synthetic hand-modelled motion, no files needed), a short run of the small 2D model
#      (m23-train) and two motions sampled from it (m23-sample: .npy, .bvh, .gif, .json each).
#   scripts/quickstart.sh [BUILD_DIR] [OUT_DIR]     (defaults: build/release, quickstart/)
# Re-running it keeps the dataset and starts the run and the samples afresh (its own OUT_DIR only).
# QUICKSTART_STEPS (default 600; 0 skips part 2) sets the training length; that model is tiny and
# briefly trained, so its motions are rough: the point is the pipeline, in a few minutes on 2 cores.
set -euo pipefail
build="${1:-build/release}"
out="${2:-quickstart}"
steps="${QUICKSTART_STEPS:-600}"
bin="$build/apps"
for tool in m23-data m23-train m23-sample; do
  [ -x "$bin/$tool" ] || { echo "quickstart: $bin/$tool is missing (build first)" >&2; exit 1; }
done
mkdir -p "$out"
rm -rf "$out/shipped"
"$bin/m23-sample" --text "a person walks forward" --text "a person waves with the right hand" \
  --text "a person raises both hands" --seconds 4 --seed 1 -o "$out/shipped"
echo "quickstart: motions of the shipped model in $out/shipped"
[ "$steps" -gt 0 ] || exit 0
if [ ! -f "$out/data/train.txt" ]; then
  rm -rf "$out/data"
  "$bin/m23-data" procedural --clips 400 --seed 1 -o "$out/data"
fi
rm -rf "$out/run" "$out/samples"
"$bin/m23-train" --data "$out/data" --stage 2d --model small --batch 16 --max-frames 120 --steps "$steps" \
  --save-every "$steps" --lr 5e-4 --seed 1 -o "$out/run"
"$bin/m23-sample" --checkpoint "$out/run/checkpoint.safetensors" --text "a person walks forward" \
  --text "a person jumps in place" --seconds 3 --sampler ddim --steps 25 --seed 1 -o "$out/samples"
echo "quickstart: data $out/data, run $out/run (log.csv, loss.png), samples $out/samples"
