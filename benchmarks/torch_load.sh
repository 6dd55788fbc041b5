#!/usr/bin/env bash
# Reading a 150 MB PyTorch checkpoint: m23's reader (bench_torch_load) beside torch.load, same file,
# same run. The file (not committed) is written first if absent: a Lightning-layout checkpoint of
# float32 weights, 150 MB, 4 transformer layers of width 1024 (benchmarks/make_torch_checkpoint.py).
#   benchmarks/torch_load.sh [build/release] [/tmp/m23_bench_150mb.ckpt]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build/release}
file=${2:-/tmp/m23_bench_150mb.ckpt}
[[ -f "$file" ]] || /usr/bin/python3 benchmarks/make_torch_checkpoint.py "$file"
isa=$(grep -o -m1 'avx512f' /proc/cpuinfo || echo avx2)
echo "# $(nproc) cores, $isa, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
cat "$file" > /dev/null  # warm the page cache: both readers see the same cached file
"$build/benchmarks/bench_torch_load" "$file" --reps 3
/usr/bin/python3 - "$file" <<'PY'
import json, resource, sys, time
import torch
def rss_kb():
    return int(open("/proc/self/statm").read().split()[1]) * 4
before = rss_kb()
best, first = 1e30, 0
for r in range(3):
    t0 = time.perf_counter()
    ck = torch.load(sys.argv[1], map_location="cpu")
    s = time.perf_counter() - t0
    first = s if r == 0 else first
    best = min(best, s)
    nbytes = sum(t.numel() * t.element_size() for t in ck["state_dict"].values())
    del ck
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"peer": "torch.load", "torch": torch.__version__, "tensor_mb": round(nbytes / 1e6, 1),
                  "first_s": round(first, 4), "best_s": round(best, 4),
                  "peak_rss_growth_mb": round((peak - before) / 1024, 1),
                  "peak_over_tensors": round((peak - before) * 1024 / nbytes, 2)}))
PY
