#!/usr/bin/env python3
"""A content check for the held-out experiment (experiments/REPORT.md): how often a motion holds
BOTH wrists above the head, the pose that both held-out contents (raise-up-both-hands,
wave-both-hands) are about and no seen content has (the seen ones raise or wave one hand).

  heldout_pose.py [--list FILE] NAME=DIR ...
      DIR: .npy joints (F, 22, 3), y up: m23-sample outputs (NN_KK_caption.npy, NN = the prompt's
      line), or a dataset directory whose new_joints/ holds the clips --list FILE names. With
      --list, each motion is also counted under its clip's content (the name's second field,
      dataset-N_CONTENT_STYLE_TAKE; for samples, the clip of prompt line NN).
Prints, per directory, the mean over motions of the fraction of frames with both wrists (SMPL-22
joints 20, 21) above the head (joint 15), ± 1.96 std / sqrt(n), and the share of motions that do it
in at least a quarter of their frames. An analysis aid for the report (numpy only), not part of m23.
"""
import glob
import math
import os
import sys

import numpy as np


def both_up(j):
    return float(((j[:, 20, 1] > j[:, 15, 1]) & (j[:, 21, 1] > j[:, 15, 1])).mean())


def main(argv):
    if len(argv) < 2 or argv[1] in ("-h", "--help"):
        print(__doc__)
        return 0 if len(argv) >= 2 else 1
    listed = None
    args = argv[1:]
    if args[0] == "--list":
        listed = [l.strip() for l in open(args[1]) if l.strip()]
        args = args[2:]
    print("| motions | n | frames with both wrists above the head | motions doing it (>= 25% of frames) |")
    print("|---|---|---|---|")
    by_content = []
    for a in args:
        name, d = a.split("=", 1)
        if listed is not None and os.path.isdir(os.path.join(d, "new_joints")):
            files = [os.path.join(d, "new_joints", n + ".npy") for n in listed]
        else:
            files = sorted(glob.glob(os.path.join(d, "*.npy")))
        if not files:
            print(f"heldout_pose: no .npy files in {d}", file=sys.stderr)
            return 1
        v = np.array([both_up(np.load(f)) for f in files])
        ci = 1.96 * v.std() / math.sqrt(len(v))
        print(f"| {name} | {len(v)} | {v.mean():.3f} ± {ci:.3f} | {(v >= 0.25).mean():.3f} |")
        if listed is not None:
            contents = []
            for f in files:
                base = os.path.basename(f)
                clip = base[:-4] if base[:-4] in listed else listed[int(base.split("_")[0])]
                contents.append(clip.split("_")[1])
            by_content.append((name, v, contents))
    if by_content:
        names = sorted(set(c for _, _, cs in by_content for c in cs))
        print()
        print("| motions | " + " | ".join(f"{c}: frames | motions" for c in names) + " |")
        print("|---|" + "---|---|" * len(names))
        for name, v, cs in by_content:
            cells = []
            for c in names:
                w = np.array([x for x, cc in zip(v, cs) if cc == c])
                ci = 1.96 * w.std() / math.sqrt(len(w))
                cells.append(f"{w.mean():.3f} ± {ci:.3f} (n = {len(w)}) | {(w >= 0.25).mean():.3f}")
            print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
