# Google Benchmark binaries (developer microbenchmarks). m23-bench in apps/ is the one for people and
# prints the same JSON lines as ../shared/peer/torch_m23.py.
