#!/usr/bin/env bash
# Runs the PyTorch peer at its best (../shared/peer/peer_best.sh) and m23-bench on the same cases,
# one after the other, and prints a table per case: peer ms, m23 ms, peer/m23 (> 1: m23 is
# faster), GFLOP/s of both where the case has them, page faults per repetition and peak RSS of both.
# The case mlp_train_step (group mlp) is compared with benchmarks/torch_mlp.py under the same three
# settings as peer_best.sh.
#
#   benchmarks/compare_peer.sh [--cases gemm,fma_peak] [--reps 7] [--warmup 2] [--threads 2]
#                              [--build build/release] [--raw DIR] [--wait-idle] [--peer-rss]
#                              [--m23-per-case] [--omp-wait active|passive] [--isa avx2|avx512]
#                              [--ort]
#
# --cases goes to both; tokens the peer does not know (m23-only groups such as gemm_t, fma_peak)
# go to m23-bench only. --raw DIR keeps both JSON outputs (peer.jsonl, m23.jsonl). --wait-idle
# waits, before each side, until the other processes use < 5% of the CPUs (a shared build machine
# otherwise halves whichever side a compile job lands on). --peer-rss runs the peer's groups once
# more under each setting through benchmarks/peer_rss.py, which adds the process's peak RSS to
# every line (the peer prints it only for training), and shows for each case the peak of the
# setting that won it: run one group per invocation (e.g. --cases layer) for that group's peak.
# --m23-per-case runs every m23 case in a process of its own, so that its peak RSS is that case's
# (the peer runs a group in one process: its train_step_mv figure is max(2d, mv)). --omp-wait
# POLICY sets OMP_WAIT_POLICY (active or passive) for both sides: libgomp's threads spin while
# they wait by default, which on an oversubscribed machine burns the time slices the other thread
# needs (both m23 and torch run their loops on libgomp).
# --isa avx2 measures both sides' AVX2 paths on any machine (an AVX-512 one included): m23 with
# M23_ISA=avx2 from the build of `cmake --preset avx2` (build/avx2: the generic code compiled for
# x86-64-v3, as on a CPU without AVX-512), the peer with PEER_CORETYPE=Haswell (OpenBLAS's AVX2
# kernels) and ATEN_CPU_CAPABILITY=avx2 (torch's own vectorised loops). --isa avx512 requires
# AVX-512. Without --isa each side takes the widest ISA the CPU has.
# --ort adds the ONNX Runtime peer (../shared/peer/ort) for denoise_step_1x4views_cfg: the
# paper-size multi-view denoiser exported by export_onnx.py (torch) and timed by ort_peer.js
# (npm onnxruntime-node@$M23_ORT_VERSION, default 1.30.0, installed once with --ignore-scripts
# into $M23_ORT_DIR, default ~/.cache/m23/ort). ONNX Runtime picks its kernels from the CPU
# itself: --isa cannot pin it.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
cases=gemm reps=7 warmup=2 threads=2 build="" raw="" wait_idle=0 peer_rss=0 per_case=0 isa="" ort=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --cases) cases=$2; shift 2 ;;
    --reps) reps=$2; shift 2 ;;
    --warmup) warmup=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --raw) raw=$2; shift 2 ;;
    --wait-idle) wait_idle=1; shift ;;
    --peer-rss) peer_rss=1; shift ;;
    --m23-per-case) per_case=1; shift ;;
    --omp-wait)
      [[ "$2" == active || "$2" == passive ]] || { echo "compare_peer: --omp-wait takes active or passive, got '$2'" >&2; exit 2; }
      export OMP_WAIT_POLICY=$2; shift 2 ;;
    --isa)
      [[ "$2" == avx2 || "$2" == avx512 ]] || { echo "compare_peer: --isa takes avx2 or avx512, got '$2'" >&2; exit 2; }
      isa=$2; shift 2 ;;
    --ort) ort=1; shift ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "compare_peer: unknown argument '$1' (--help lists them)" >&2; exit 2 ;;
  esac
done

peer="$repo/../shared/peer/peer_best.sh"
if [[ ! -f "$peer" ]]; then
  echo "compare_peer: the peer is missing: $peer (it lives in the team's shared folder)" >&2
  exit 1
fi
if [[ -z "$build" ]]; then
  build=build/release
  [[ "$isa" == avx2 ]] && build=build/avx2
fi
[[ "$build" = /* ]] || build="$repo/$build"
flags=$(grep -m1 '^flags' /proc/cpuinfo | grep -o -w 'avx2\|fma\|avx512f\|avx512bw\|avx512dq\|avx512vl' | xargs || true)
if [[ "$isa" == avx512 && "$flags" != *avx512vl* ]]; then
  echo "compare_peer: --isa avx512: this CPU has no AVX-512 (flags: $flags)" >&2
  exit 1
fi
if [[ "$isa" == avx2 ]]; then
  export M23_ISA=avx2 PEER_CORETYPE=Haswell ATEN_CPU_CAPABILITY=avx2
elif [[ "$isa" == avx512 ]]; then
  export M23_ISA=avx512
  unset PEER_CORETYPE ATEN_CPU_CAPABILITY
fi
echo "compare_peer: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores, vector flags: $flags; --isa ${isa:-widest}" >&2
bench="$build/apps/m23-bench"
if [[ ! -x "$bench" ]]; then
  echo "compare_peer: $bench is not built (cmake --preset release && cmake --build --preset release)" >&2
  exit 1
fi

# The peer's groups (torch_m23.py CASES); everything else is m23-only.
peer_cases=()
peer_mlp=0  # mlp_train_step's twin is benchmarks/torch_mlp.py, not a case of torch_m23.py
IFS=',' read -r -a tokens <<< "$cases"
for t in "${tokens[@]}"; do
  case "$t" in
    gemm|attn|layer|model|train) peer_cases+=("$t") ;;
    mlp|mlp_train_step) peer_mlp=1 ;;
  esac
done

# Busy jiffies of all CPUs over one second < 5% of the total, or give up after 10 minutes.
wait_idle() {
  [[ $wait_idle -eq 1 ]] || return 0
  local tries=0 a b busy total
  while (( tries++ < 600 )); do
    read -r -a a < /proc/stat; sleep 1; read -r -a b < /proc/stat
    busy=$(( (b[1]+b[2]+b[3]+b[6]+b[7]) - (a[1]+a[2]+a[3]+a[6]+a[7]) ))
    total=$(( busy + (b[4]+b[5]) - (a[4]+a[5]) ))
    (( busy * 100 < total * 5 )) && return 0
  done
  echo "compare_peer: the machine stayed busy for 10 minutes; measuring anyway" >&2
}

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
: > "$tmp/peer.jsonl"
if [[ ${#peer_cases[@]} -gt 0 ]]; then
  peer_list=$(IFS=','; echo "${peer_cases[*]}")
  echo "compare_peer: peer_best.sh --cases $peer_list --reps $reps --warmup $warmup --threads $threads" >&2
  wait_idle
  bash "$peer" --cases "$peer_list" --reps "$reps" --warmup "$warmup" --threads "$threads" > "$tmp/peer.jsonl"
fi
if [[ $peer_rss -eq 1 && ${#peer_cases[@]} -gt 0 ]]; then
  echo "compare_peer: peer_rss.py (plain, huge, huge1) --cases $peer_list" >&2
  wait_idle
  rss() {
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE "$@" /usr/bin/python3 "$repo/benchmarks/peer_rss.py" \
      --cases "$peer_list" --reps "$reps" --warmup "$warmup" --threads "$threads"
  }
  rss > "$tmp/rss.plain"
  rss GLIBC_TUNABLES=glibc.malloc.hugetlb=1 > "$tmp/rss.huge"
  rss GLIBC_TUNABLES=glibc.malloc.hugetlb=1 OPENBLAS_NUM_THREADS=1 > "$tmp/rss.huge1"
  /usr/bin/python3 - "$tmp" <<'PY'
import json, os, sys
d = sys.argv[1]
rss = {}
for cfg in ("plain", "huge", "huge1"):
    for line in open(os.path.join(d, "rss." + cfg)):
        if line.startswith("{"):
            r = json.loads(line)
            rss[(r["case"], cfg)] = r["peak_rss_mib"]
out = []
for line in open(os.path.join(d, "peer.jsonl")):
    if line.startswith("{"):
        r = json.loads(line)
        r.setdefault("peak_rss_mib", rss.get((r["case"], r.get("config"))))
        out.append(json.dumps(r))
open(os.path.join(d, "peer.jsonl"), "w").write("\n".join(out) + "\n")
PY
fi
if [[ $peer_mlp -eq 1 ]]; then
  # torch_mlp.py under peer_best.sh's three settings; the fastest is kept, its name in "config".
  echo "compare_peer: torch_mlp.py (plain, huge, huge1) --reps $reps --warmup $warmup --threads $threads" >&2
  wait_idle
  mlp() {
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE "$@" /usr/bin/python3 "$repo/benchmarks/torch_mlp.py" \
      --reps "$reps" --warmup "$warmup" --threads "$threads"
  }
  mlp > "$tmp/mlp.plain"
  mlp GLIBC_TUNABLES=glibc.malloc.hugetlb=1 > "$tmp/mlp.huge"
  mlp GLIBC_TUNABLES=glibc.malloc.hugetlb=1 OPENBLAS_NUM_THREADS=1 > "$tmp/mlp.huge1"
  /usr/bin/python3 - "$tmp" >> "$tmp/peer.jsonl" <<'PY'
import json, os, sys
rows = []
for cfg in ("plain", "huge", "huge1"):
    for line in open(os.path.join(sys.argv[1], "mlp." + cfg)):
        if line.startswith("{"):
            r = json.loads(line)
            r["config"] = cfg
            rows.append(r)
print(json.dumps(min(rows, key=lambda r: r["ms_med"])))
PY
fi
: > "$tmp/ort.jsonl"
if [[ $ort -eq 1 ]]; then
  ortdir=${M23_ORT_DIR:-$HOME/.cache/m23/ort}
  ortsrc="$repo/../shared/peer/ort"
  command -v node > /dev/null || { echo "compare_peer: --ort needs node (Debian's nodejs)" >&2; exit 1; }
  if [[ ! -d "$ortdir/node_modules/onnxruntime-node" ]]; then
    echo "compare_peer: npm install --ignore-scripts onnxruntime-node into $ortdir" >&2
    mkdir -p "$ortdir"
    npm install --silent --no-audit --no-fund --ignore-scripts --prefix "$ortdir" "onnxruntime-node@${M23_ORT_VERSION:-1.30.0}" >&2
  fi
  if [[ ! -f "$ortdir/model/denoiser_mv.onnx" || "$ortsrc/export_onnx.py" -nt "$ortdir/model/denoiser_mv.onnx" ]]; then
    echo "compare_peer: export_onnx.py $ortdir/model" >&2
    /usr/bin/python3 "$ortsrc/export_onnx.py" "$ortdir/model" >&2
  fi
  echo "compare_peer: ort_peer.js --threads $threads --reps $reps" >&2
  wait_idle
  NODE_PATH="$ortdir/node_modules" node "$ortsrc/ort_peer.js" "$ortdir/model" "$threads" "$reps" > "$tmp/ort.jsonl"
fi
echo "compare_peer: m23-bench --cases $cases --reps $reps --warmup $warmup --threads $threads" >&2
wait_idle
if [[ $per_case -eq 1 ]]; then
  # The case names of the requested groups/cases, in m23-bench's order, one process each.
  : > "$tmp/m23.jsonl"
  IFS=',' read -r -a want <<< "$cases"
  while IFS=$'\t' read -r name group; do
    for w in "${want[@]}"; do
      if [[ "$w" == "$name" || "$w" == "$group" ]]; then
        "$bench" --cases "$name" --reps "$reps" --warmup "$warmup" --threads "$threads" >> "$tmp/m23.jsonl"
        break
      fi
    done
  done < <("$bench" --list)
else
  "$bench" --cases "$cases" --reps "$reps" --warmup "$warmup" --threads "$threads" > "$tmp/m23.jsonl"
fi
if [[ -n "$raw" ]]; then
  mkdir -p "$raw"
  cp "$tmp/peer.jsonl" "$tmp/m23.jsonl" "$tmp/ort.jsonl" "$raw/"
fi

# Standard library only: /usr/bin/python3 has torch, but the table needs nothing of it.
py=/usr/bin/python3
[[ -x "$py" ]] || py=python3
"$py" - "$tmp/peer.jsonl" "$tmp/m23.jsonl" "$tmp/ort.jsonl" <<'PY'
import json, os, sys

def load(path):
    out = {}
    for line in open(path):
        line = line.strip()
        if line.startswith("{"):
            r = json.loads(line)
            out[r["case"]] = r
    return out

peer, m23, ort = load(sys.argv[1]), load(sys.argv[2]), load(sys.argv[3])
def fmt(v, spec):
    width = int(spec.split(".")[0])
    return format(v, spec) if isinstance(v, (int, float)) else "-".rjust(width)

impls = sorted({r["impl"] for r in list(peer.values()) + list(m23.values())})
threads = sorted({r["threads"] for r in list(peer.values()) + list(m23.values())})
print(f"threads {','.join(map(str, threads))}; impls {', '.join(impls)};"
      f" OMP_WAIT_POLICY {os.environ.get('OMP_WAIT_POLICY', 'unset')};"
      f" M23_ISA {os.environ.get('M23_ISA', 'unset')}; PEER_CORETYPE {os.environ.get('PEER_CORETYPE', 'unset')}")
for case, o in ort.items():
    m = m23.get(case)
    ratio = f"{o['ms_med'] / m['ms_med']:.3f}" if m and m["ms_med"] > 0 else "-"
    print(f"ONNX Runtime peer ({o.get('peer', 'onnxruntime-node')}, {o['threads']} threads): {case}"
          f" {o['ms_med']:.3f} ms (min {o['ms_min']:.3f}, max {o['ms_max']:.3f}), ort/m23 {ratio},"
          f" output |sum| rel. error vs torch {o.get('abs_sum_rel_err', float('nan')):.2e},"
          f" peak RSS {o.get('peak_rss_mib', '-')} MiB")
hdr = (f"{'case':<26} {'peer ms':>9} {'m23 ms':>9} {'peer/m23':>9} {'peer GF/s':>10} {'m23 GF/s':>9}"
       f" {'peer flt/rep':>12} {'m23 flt/rep':>11} {'peer MiB':>8} {'m23 MiB':>8}  peer config")
print(hdr)
print("-" * len(hdr))
for case in list(peer) + [c for c in m23 if c not in peer]:
    p, m = peer.get(case, {}), m23.get(case, {})
    ratio = p["ms_med"] / m["ms_med"] if p and m and m["ms_med"] > 0 else None
    print(f"{case:<26} {fmt(p.get('ms_med'), '9.3f')} {fmt(m.get('ms_med'), '9.3f')} {fmt(ratio, '9.3f')}"
          f" {fmt(p.get('gflops'), '10.1f')} {fmt(m.get('gflops'), '9.1f')}"
          f" {fmt(p.get('faults_per_rep'), '12.1f')} {fmt(m.get('faults_per_rep'), '11.1f')}"
          f" {fmt(p.get('peak_rss_mib'), '8.1f')} {fmt(m.get('peak_rss_mib'), '8.1f')}  {p.get('config', '-')}")
PY
