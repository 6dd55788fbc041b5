#!/usr/bin/python3
"""Runs cases of the PyTorch peer (../shared/peer/torch_m23.py) and adds to every JSON line the
process's peak resident set size so far ("peak_rss_mib"), which the peer prints only for its
training cases. Run one group per process to get that group's peak, e.g. the peak memory of
mv_layer_fwdbwd (the fwd case before it needs less):

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 benchmarks/peer_rss.py --cases layer

The peer's code runs unchanged: this only wraps its emit().
"""
import argparse
import importlib.util
import os
import resource
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
PEER = os.path.join(HERE, "..", "..", "shared", "peer", "torch_m23.py")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases", default="layer")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--peer", default=PEER, help="path of torch_m23.py")
    a = ap.parse_args()
    if not os.path.exists(a.peer):
        sys.exit(f"peer_rss: the peer script is missing: {a.peer}")
    spec = importlib.util.spec_from_file_location("torch_m23", a.peer)
    peer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peer)
    emit = peer.emit

    def emit_with_rss(case, ts, **extra):
        extra.setdefault("peak_rss_mib", round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))
        emit(case, ts, **extra)

    peer.emit = emit_with_rss
    peer.torch.set_num_threads(a.threads)
    for c in a.cases.split(","):
        if c.strip() not in peer.CASES:
            sys.exit(f"peer_rss: unknown case group '{c}' (the peer has {', '.join(peer.CASES)})")
        peer.CASES[c.strip()](a)


if __name__ == "__main__":
    main()
