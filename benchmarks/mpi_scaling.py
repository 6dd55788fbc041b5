#!/usr/bin/env python3
"""A scaling model for data-parallel m23-train on N machines (issue 19), from what one machine
measures (benchmarks/mpi_train.sh): the compute time of one step at the machine's batch and the
gradient bytes the step all-reduces.

Weak scaling (each machine keeps its batch; the global batch is N times it): a step costs
    compute + exposed communication,
with a ring all-reduce of `bytes` over N machines costing, per bucket of b bytes,
    2 (N - 1) * latency + 2 (N - 1) / N * b / bandwidth,
summed over the buckets. Exposed: all of it without overlap. With m23's overlap the buckets are
sent one after the other on the link, each as soon as it is complete and the link is free; bucket k
of K completes at (k + 1) / K of the backward pass (about 2/3 of a step, gradients completing at an
even rate), so the exposed time is when the last bucket's all-reduce ends, less the end of the
backward pass. Efficiency = compute / (compute + exposed).

    benchmarks/mpi_scaling.py [--latency-us 50] [--compute-scale 1]    (prints Markdown)
"""
import argparse

# Measured on one 2-core AVX-512 machine (benchmarks/RESULTS.md "Data-parallel training"): seconds
# per step at 2 threads, gradient MB per step, buckets of 4 MB.
CASES = {
    "train_step_2d_32 (paper size, batch 32 per machine)": (3.496, 130.0, 31),
    "train_step_mv_8x4views (paper size, batch 8 per machine)": (3.653, 42.1, 9),
}
BACKWARD_FRACTION = 2.0 / 3.0


def comm_seconds(n, mb, buckets, gbit, latency):
    if n == 1:
        return 0.0, 0.0
    bw = gbit * 1e9 / 8  # bytes per second
    b = mb * 1e6 / buckets
    per_bucket = 2 * (n - 1) * latency + 2 * (n - 1) / n * b / bw
    return buckets * per_bucket, per_bucket


def efficiency(n, compute, mb, buckets, gbit, latency, overlap):
    total, per_bucket = comm_seconds(n, mb, buckets, gbit, latency)
    if not overlap or n == 1:
        return compute / (compute + total)
    backward = BACKWARD_FRACTION * compute
    free = 0.0  # when the link is free, from the start of the backward pass
    for k in range(buckets):
        free = max(free, (k + 1) / buckets * backward) + per_bucket
    exposed = max(0.0, free - backward)
    return compute / (compute + exposed)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--latency-us", type=float, default=50.0, help="per message of the ring, microseconds")
    ap.add_argument("--compute-scale", type=float, default=1.0,
                    help="compute time relative to the measured 2-core machine (0.125: a machine 8x faster)")
    a = ap.parse_args()
    lat = a.latency_us * 1e-6
    ns = [2, 4, 8, 16, 32, 64]
    for name, (compute, mb, buckets) in CASES.items():
        compute *= a.compute_scale
        print(f"\n**{name}**: {compute:.2f} s compute per step, {mb:.1f} MB of gradients in {buckets} buckets, "
              f"latency {a.latency_us:g} us per ring message\n")
        print("| network | overlap | " + " | ".join(f"N={n}" for n in ns) + " | largest N (<= 64) at >= 80% |")
        print("|---|---|" + "---:|" * len(ns) + "---:|")
        for gbit in (1, 10, 100):
            for overlap in (False, True):
                effs = [efficiency(n, compute, mb, buckets, gbit, lat, overlap) for n in ns]
                best = max([1] + [n for n in range(2, 65) if efficiency(n, compute, mb, buckets, gbit, lat, overlap) >= 0.8])
                best_s = ">= 64" if best == 64 else str(best)
                print(f"| {gbit} Gb/s | {'yes' if overlap else 'no'} | " + " | ".join(f"{e:.0%}" for e in effs) +
                      f" | {best_s} |")


if __name__ == "__main__":
    main()
