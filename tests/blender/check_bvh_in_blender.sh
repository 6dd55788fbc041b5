#!/usr/bin/env bash
# Does Blender import the BVH that `m23-data joints2bvh` writes, with the joints where they were?
# A manual check (Blender is not a dependency of m23; `apt-get install blender` on Debian 12 gives
# 3.4): writes a BVH from JOINTS.npy (default: the HumanML3D sample in ../shared/data), imports it
# with Blender's own importer in the background, and compares every joint of every frame.
#   tests/blender/check_bvh_in_blender.sh [BUILD_DIR] [JOINTS.npy]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../../build}"
joints="${2:-$here/../../../shared/data/humanml3d_sample/new_joints/012314.npy}"
command -v blender >/dev/null || { echo "check_bvh_in_blender: blender is not installed (apt-get install blender)"; exit 2; }
[ -f "$joints" ] || { echo "check_bvh_in_blender: $joints is absent"; exit 2; }
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
"$build/apps/m23-data" joints2bvh "$joints" --fps 20 -o "$tmp/m.bvh"
blender -b --factory-startup --python "$here/blender_dump_bvh.py" -- "$tmp/m.bvh" "$tmp/m.json" 2>&1 |
  grep -E "blender_dump_bvh|Error|Traceback" || true
/usr/bin/python3 - "$joints" "$tmp/m.json" <<'PY'
import json, sys
import numpy as np
j = np.load(sys.argv[1]).astype(np.float64)
d = json.load(open(sys.argv[2]))
b = np.array(d["frames"], dtype=np.float64)
names = d["bones"]
smpl = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
        "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
        "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"]
idx = [names.index(n) for n in smpl]
b = b[:, idx]
assert b.shape == j.shape, (b.shape, j.shape)
err = np.abs(b - j).max()
print(f"Blender {d['blender']}: {b.shape[0]} frames x {b.shape[1]} joints imported; "
      f"max |blender - joints| = {err:.3g} m")
sys.exit(0 if err < 1e-4 else 1)
PY
