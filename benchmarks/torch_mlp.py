#!/usr/bin/python3
"""mlp_train_step in PyTorch: the twin of m23-bench's case (apps/bench/cases_mlp.cpp).

One training step of a post-norm feed-forward block on 6304 token rows (8 samples x 4 views x 197):
    y = layer_norm(x + linear2(gelu(linear1(x)))), loss = masked_mse(y, target, mask)
then backward and an SGD update. Prints the JSON line of torch_m23.py, with faults_per_rep
(minor page faults per timed step) and peak_rss_mib.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 benchmarks/torch_mlp.py --threads 2
"""
import argparse
import json
import resource
import statistics
import time

import torch
import torch.nn.functional as F

ROWS, D, FF = 8 * 4 * 197, 512, 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--cases", default="mlp")  # accepted for symmetry with m23-bench
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    g = torch.Generator().manual_seed(0)
    x, target = torch.randn(ROWS, D, generator=g), torch.randn(ROWS, D, generator=g)
    mask = (torch.rand(ROWS, 1, generator=g) > 0.1).float()
    params = [torch.randn(FF, D, generator=g) / D ** 0.5, torch.zeros(FF), torch.randn(D, FF, generator=g) / FF ** 0.5,
              torch.zeros(D), torch.ones(D), torch.zeros(D)]
    for p in params:
        p.requires_grad_(True)
    w1, b1, w2, b2, lw, lb = params

    def step():
        y = F.layer_norm(x + F.linear(F.gelu(F.linear(x, w1, b1)), w2, b2), (D,), lw, lb)
        m = mask.expand_as(y)
        (((y - target) ** 2 * m).sum() / m.sum()).backward()
        with torch.no_grad():
            for p in params:
                p.add_(p.grad, alpha=-1e-3)
                p.grad = None

    for _ in range(a.warmup):
        step()
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    ts = []
    for _ in range(a.reps):
        t0 = time.perf_counter()
        step()
        ts.append((time.perf_counter() - t0) * 1e3)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    med = statistics.median(ts)
    print(json.dumps(dict(case="mlp_train_step", ms_med=round(med, 3), ms_min=round(min(ts), 3),
                          ms_max=round(max(ts), 3), reps=len(ts), threads=torch.get_num_threads(),
                          impl="torch-" + torch.__version__,
                          gflops=round(5 * 2.0 * ROWS * D * FF / med / 1e6, 1),
                          peak_rss_mib=round(ru.ru_maxrss / 1024, 1),
                          faults_per_rep=round((ru.ru_minflt - f0) / len(ts), 1))), flush=True)


if __name__ == "__main__":
    main()
