#!/usr/bin/python3
"""Jumping jacks in 2D: do the arms of one view alternate between overhead and down?

The 3D pose test (eval/pose_tests.h, m23-eval --pose-test jumping_jacks) needs a 3D motion; this is
its arms half for 2D keypoints, so that what one view of a denoiser draws by itself
(m23-sample --views 1) and the 2D training clips can be held to the same rule:
  open    both wrists above the head (image y is down: a smaller y than the head's)
  closed  both wrists below the shoulders' mean
  pass    the phases (runs of >= 2 frames in one state) contain open, closed, open in that order,
          each open phase beginning at most 2 s after the one before (the 3D test's rhythm).
The ankles' spread is left out: in 2D it depends on the camera (a side view shows none).
Also printed per clip: the wrists' height above the head as a share of the figure's height in that
view (head to the lower ankle), its range over the clip (a held pose has a small one), and how
often the arms change between up and down.

Inputs (any mix):
  NAME.views.npy        m23-sample's views, (V, F, 22, 2) box-normalised local motion
                        (render/render_views.h: point p < 21 is SMPL joint p + 1 about the root);
                        every view is a clip
  NAME.npy              m23-sample's 3D joints, (F, 22, 3), y up: the same arms rule in 3D
                        (--joints3d; the full 3D test with the ankles is m23-eval --pose-test)
  DIR/                  such files in a directory, or an m23-data import-penn output (keypoints2d/
                        *.npy in penn13 order, pixels, y down, with confidence/), of whose clips
                        those whose caption (texts/NAME.txt) mentions jumping jacks are taken
Usage: experiments/views_pose.py [--fps 30] [--json OUT.json] [--joints3d] PATH...
"""
import argparse
import glob
import json
import math
import os
import sys

import numpy as np

# SMPL-22 joint j (j >= 1) is local-motion point j - 1.
SMPL = {"head": 15 - 1, "l_sh": 16 - 1, "r_sh": 17 - 1, "l_wr": 20 - 1, "r_wr": 21 - 1,
        "l_an": 7 - 1, "r_an": 8 - 1}
SMPL3D = {k: v + 1 for k, v in SMPL.items()}
PENN = {"head": 0, "l_sh": 1, "r_sh": 2, "l_wr": 5, "r_wr": 6, "l_an": 11, "r_an": 12}


def phases(state):
    runs = []
    t = 0
    while t < len(state):
        u = t
        while u < len(state) and state[u] == state[t]:
            u += 1
        if u - t >= 2 and state[t] != 0:
            runs.append((int(state[t]), t))
        t = u
    merged = []
    for s, start in runs:
        if not merged or merged[-1][0] != s:
            merged.append((s, start))
    return merged


def check(xy, idx, fps, valid=None):
    """xy (F, J, 2) y down -> dict of the figures and pass."""
    y = xy[..., 1]
    head, sh = y[:, idx["head"]], 0.5 * (y[:, idx["l_sh"]] + y[:, idx["r_sh"]])
    lw, rw = y[:, idx["l_wr"]], y[:, idx["r_wr"]]
    ankle = np.maximum(y[:, idx["l_an"]], y[:, idx["r_an"]])
    height = float(np.median(ankle - head))
    ok = np.ones(len(y), bool) if valid is None else valid
    state = np.zeros(len(y), int)
    state[(lw < head) & (rw < head) & ok] = 1
    state[(lw > sh) & (rw > sh) & ok] = 2
    ph = phases(state)
    seq = [s for s, _ in ph]
    found = False
    for i in range(len(seq) - 2):
        if seq[i:i + 3] == [1, 2, 1]:
            found = True
    opens = [start for s, start in ph if s == 1]
    longest = max([(b - a) / fps for a, b in zip(opens, opens[1:])], default=0.0)
    # the lower wrist above the head, in figure heights (positive: above)
    lift = (head - np.maximum(lw, rw)) / max(height, 1e-9)
    lift = lift[ok] if ok.any() else lift
    # how much the figure moves: the joints' std over time about the root, mean over joints, in
    # figure heights (a held pose: near 0; Penn Action's jumping jacks: about 0.1)
    if idx is PENN:
        rel = xy - 0.5 * (xy[:, 7:8] + xy[:, 8:9])  # about the hips' midpoint
    elif idx is SMPL3D:
        rel = xy - xy[:, :1]  # about the pelvis
    else:
        rel = xy  # the views are about the root already
    motion = float(np.mean(np.std(rel[ok] if ok.any() else rel, axis=0)) / max(height, 1e-9))
    return {"pass": bool(found and longest <= 2.0), "motion": motion, "phases": "".join("-OC"[s] for s in seq),
            "open_frames": int((state == 1).sum()), "closed_frames": int((state == 2).sum()),
            "lift_min": float(lift.min()), "lift_max": float(lift.max()),
            "lift_range": float(lift.max() - lift.min()), "frames": int(len(y))}


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def clips(path, joints3d=False):
    """Yields (name, xy (F, J, 2), joint indices, valid frames or None)."""
    if not os.path.exists(path):
        sys.exit(f"views_pose: {path}: no such file or directory")
    if os.path.isdir(path) and os.path.isdir(os.path.join(path, "keypoints2d")):
        for f in sorted(glob.glob(os.path.join(path, "keypoints2d", "*.npy"))):
            name = os.path.basename(f)[:-4]
            text = os.path.join(path, "texts", name + ".txt")
            if not os.path.exists(text) or "jumping jack" not in open(text).read().lower():
                continue
            xy = np.load(f).astype(np.float64)
            conf = np.load(os.path.join(path, "confidence", name + ".npy"))
            need = [PENN[k] for k in ("head", "l_sh", "r_sh", "l_wr", "r_wr")]
            yield name, xy, PENN, (conf[:, need] > 0.65).all(axis=1)
        return
    if joints3d:
        files = sorted(f for f in glob.glob(os.path.join(path, "*.npy")) if not f.endswith(".views.npy")) \
            if os.path.isdir(path) else [path]
        for f in files:
            j = np.load(f).astype(np.float64)
            if j.ndim != 3 or j.shape[1:] != (22, 3):
                sys.exit(f"views_pose: {f}: expected (F, 22, 3), got {j.shape}")
            xy = np.stack([j[..., 0], -j[..., 1]], axis=-1)  # y up -> y down, as the image views
            yield os.path.basename(f)[:-4], xy, SMPL3D, None
        return
    files = sorted(glob.glob(os.path.join(path, "*.views.npy"))) if os.path.isdir(path) else [path]
    for f in files:
        v = np.load(f).astype(np.float64)
        if v.ndim != 4 or v.shape[2:] != (22, 2):
            sys.exit(f"views_pose: {f}: expected (V, F, 22, 2), got {v.shape}")
        for k in range(v.shape[0]):
            yield f"{os.path.basename(f)[:-10]}/view{k}", v[k], SMPL, None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--json")
    ap.add_argument("--joints3d", action="store_true", help="read 3D joints NAME.npy instead of views")
    a = ap.parse_args()
    rows = []
    for p in a.paths:
        for name, xy, idx, valid in clips(p, a.joints3d):
            r = check(xy, idx, a.fps, valid)
            r["clip"] = name
            rows.append(r)
            print(f"{name}: {'pass' if r['pass'] else 'fail'}  phases {r['phases'] or '-'}  open {r['open_frames']}"
                  f" closed {r['closed_frames']} of {r['frames']}  wrists above head {r['lift_min']:+.2f}.."
                  f"{r['lift_max']:+.2f} H (range {r['lift_range']:.2f}), motion {r['motion']:.3f} H")
    if not rows:
        sys.exit("views_pose: no clips")
    k, n = sum(r["pass"] for r in rows), len(rows)
    lo, hi = wilson(k, n)
    med = float(np.median([r["lift_range"] for r in rows]))
    motion = float(np.median([r["motion"] for r in rows]))
    print(f"views_pose: {k} of {n} pass ({100 * k / n:.0f}%, 95% Wilson {100 * lo:.0f}-{100 * hi:.0f}%), "
          f"median range of the wrists' height {med:.2f} H, median motion {motion:.3f} H")
    if a.json:
        with open(a.json + ".tmp", "w") as f:
            json.dump({"pass": k, "clips": n, "wilson95": [lo, hi], "median_lift_range": med, "median_motion": motion, "rows": rows}, f,
                      indent=1)
        os.replace(a.json + ".tmp", a.json)


if __name__ == "__main__":
    main()
