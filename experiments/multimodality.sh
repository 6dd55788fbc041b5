#!/usr/bin/env bash
# MultiModality (16 texts x 6 generations x 5 pairs) of issue 13's best rows (experiments/REPORT.md,
# "Motion quality I"), which experiments/ablation.sh measured without it: one replication each
# (MultiModality's spread is over its 16 texts; the other columns of these rows, with 3
# replications, are in results/ablation.md). Table results/multimodality.{json,md}. Needs the runs
# of ablation.sh (sections sampling, scratch, long, whole).
#   experiments/multimodality.sh [BUILD_DIR] [OUT_DIR]        (defaults: build/release, experiments/out)
# ROWS (environment, comma separated numbers 1-5, default all) picks rows. Each evaluation: 2 threads.
set -euo pipefail
. "$(dirname "$0")/common.sh" "$@"
d="$out/bandai"
rows="${ROWS:-1,2,3,4,5}"
wants() { [[ ",$rows," == *",$1,"* ]]; }
ev=(--evaluator "$runs/evaluator/evaluator.safetensors" --data "$d" --replications 1 --seed 1 --threads 2
  --split test --mm-texts 16 --mm-gens 6 --mm-times 5)
best=(--sampler ddpm --uncond-camera zero --height-norm clip --floor envelope --chirality feet)
t=multimodality
for r in mdm_full mv_today mv_long mv_scratch mv_whole; do
  [ -f "$runs/$r.done" ] || { echo "multimodality: run $r is missing (experiments/ablation.sh first)" >&2; exit 1; }
done
wants 1 && evaluate $t "MDM-3D, guidance 1.0" --checkpoint "$runs/mdm_full/checkpoint.safetensors" --guidance 1.0
wants 2 && evaluate $t "M2-3 +2+6a+7, chirality (reflection)" --checkpoint "$runs/mv_today/checkpoint.safetensors" \
  --views 4 "${best[@]}"
wants 3 && evaluate $t "M2-3, 2D base 4500 steps, +2+6a+7, chirality (reflection)" \
  --checkpoint "$runs/mv_long/checkpoint.safetensors" --views 4 "${best[@]}"
wants 4 && evaluate $t "w/o pretrain +2+6a+7, chirality (reflection)" \
  --checkpoint "$runs/mv_scratch/checkpoint.safetensors" --views 4 "${best[@]}"
wants 5 && evaluate $t "M2-3 +5 whole clips (2D base), +2+6a+7, chirality (reflection)" \
  --checkpoint "$runs/mv_whole/checkpoint.safetensors" --views 4 "${best[@]}"
echo "multimodality: $res/$t.md"
