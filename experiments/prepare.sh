#!/usr/bin/env bash
# Data of the experiments (experiments/README.md): Bandai-Namco imported once, with split files for
# the held-out-content experiment, and the 2D "videos" of the held-out contents' training clips.
#   experiments/prepare.sh [BUILD_DIR] [OUT_DIR]     (defaults: build/release, experiments/out)
# Environment: SHARED (default ../shared), D2_STYLES (dataset-2 styles imported, comma separated;
# default "normal": with all of dataset-1 the 639 takes of the REPORT of 2026-12-17; "all" imports
# every clip of clips.tsv, 1,537 takes), HELDOUT (contents kept out of the 3D training, comma
# separated; default raise-up-both-hands,wave-both-hands), SEED (split seed, default 0).
# Writes OUT/bandai (3D layout: train/val/test.txt plus train_seen.txt = train without the held-out
# contents, heldout_train.txt, heldout_test.txt = test clips of the held-out contents) and
# OUT/heldout2d (synth2d of the heldout_train clips: 2 hand-held "videos" each, detector noise).
set -euo pipefail
build="${1:-build/release}"
out="${2:-experiments/out}"
shared="${SHARED:-../shared}"
heldout="${HELDOUT:-raise-up-both-hands,wave-both-hands}"
seed="${SEED:-0}"
bin="$build/apps"
[ -d "$shared/data/bandai" ] || { echo "prepare: $shared/data/bandai not found (set SHARED)" >&2; exit 1; }
mkdir -p "$out"
d="$out/bandai"
styles="${D2_STYLES:-normal}"
src="$shared/data/bandai"
if [ "$styles" != all ]; then
  # A view of the Bandai folder with dataset-1 and the chosen dataset-2 styles (links, a filtered clips.tsv).
  src="$out/bandai_src"
  if [ ! -f "$src/clips.tsv" ]; then
    rm -rf "$src"
    mkdir -p "$src/d1" "$src/d2"
    pat=$(echo "$styles" | sed 's/,/|/g')
    awk -F'\t' -v pat="^($pat)\$" 'NR == 1 || $2 == "dataset-1" || $4 ~ pat' "$shared/data/bandai/clips.tsv" \
      > "$src/clips.tsv.tmp"
    tail -n +2 "$src/clips.tsv.tmp" | cut -f1 | while read -r f; do
      ln -s "$(realpath "$shared/data/bandai/$f")" "$src/$f"
    done
    mv "$src/clips.tsv.tmp" "$src/clips.tsv"
  fi
fi
if [ ! -f "$d/train.txt" ]; then
  rm -rf "$d"
  "$bin/m23-data" import-bandai "$src" -o "$d" --val-fraction 0.1 --test-fraction 0.25 --seed "$seed" -q
fi
# The clip name carries its content: dataset-N_CONTENT_STYLE_TAKE[_SEGMENT].
pattern=$(echo "$heldout" | sed 's/,/|/g')
is_heldout() { grep -E "^dataset-[12]_(${pattern})_" || true; }
not_heldout() { grep -vE "^dataset-[12]_(${pattern})_" || true; }
not_heldout < "$d/train.txt" > "$d/train_seen.txt"
is_heldout < "$d/train.txt" > "$d/heldout_train.txt"
is_heldout < "$d/test.txt" > "$d/heldout_test.txt"
not_heldout < "$d/test.txt" > "$d/test_seen.txt"
for f in train train_seen heldout_train heldout_test test test_seen; do
  printf '%-14s %4d clips\n' "$f" "$(wc -l < "$d/$f.txt")"
done
# 2D of the held-out training clips: a 3D layout holding only them (links), then synth2d.
if [ ! -f "$out/heldout2d/train.txt" ]; then
  h3="$out/heldout3d"
  rm -rf "$h3" "$out/heldout2d"
  mkdir -p "$h3/new_joints" "$h3/new_joint_vecs" "$h3/texts"
  while read -r n; do
    ln -s "$(realpath "$d/new_joints/$n.npy")" "$h3/new_joints/$n.npy"
    ln -s "$(realpath "$d/new_joint_vecs/$n.npy")" "$h3/new_joint_vecs/$n.npy"
    ln -s "$(realpath "$d/texts/$n.txt")" "$h3/texts/$n.txt"
  done < "$d/heldout_train.txt"
  cp "$d/heldout_train.txt" "$h3/train.txt"
  cp "$d/heldout_train.txt" "$h3/all.txt"
  : > "$h3/val.txt"
  : > "$h3/test.txt"
  cp "$d/Mean.npy" "$d/Std.npy" "$h3/"
  "$bin/m23-data" synth2d "$h3" -o "$out/heldout2d" --views 2 --seed "$seed"
fi
echo "prepare: $d, $out/heldout2d"
# m23-train reads one --split name from both datasets: the 2D set's train split under the 3D name.
cp "$out/heldout2d/train.txt" "$out/heldout2d/train_seen.txt"
