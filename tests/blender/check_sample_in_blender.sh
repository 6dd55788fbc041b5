#!/usr/bin/env bash
# ctest blender_sample_bvh: does Blender's own BVH importer put the joints of an m23-sample BVH where
# the .npy beside it has them (within 1 cm at every joint of every frame)? Samples a short motion
# with the shipped checkpoint, imports NAME.bvh in background Blender (blender_compare_npy.py) and
# compares with NAME.npy. Prints "skipped" and passes when `blender` is not on PATH (it is not a
# dependency of m23; Debian 12: apt-get install blender, 3.4).
#   tests/blender/check_sample_in_blender.sh M23_SAMPLE_EXE [extra m23-sample flags, e.g. --raw-joints]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
sample="$1"; shift
if ! command -v blender >/dev/null; then
  echo "check_sample_in_blender: skipped: blender is not on PATH (apt-get install blender)"
  exit 0
fi
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
"$sample" --text "a person walks forward" --frames 40 --sampler ddim --steps 10 --seed 1 --no-gif \
  -o "$tmp" "$@" >/dev/null 2>"$tmp/sample.log" || { cat "$tmp/sample.log"; exit 1; }
base="$(ls "$tmp"/*.bvh)"; base="${base%.bvh}"
set +e
blender -b --factory-startup --python-exit-code 3 --python "$here/blender_compare_npy.py" -- \
  "$base.bvh" "$base.npy" 0.01 >"$tmp/blender.log" 2>&1
rc=$?
set -e
grep -E "blender_compare_npy|Error|Traceback" "$tmp/blender.log" || cat "$tmp/blender.log"
exit $rc
