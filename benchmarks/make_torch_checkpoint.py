#!/usr/bin/python3
"""Writes a 150 MB PyTorch checkpoint in Lightning's layout for benchmarks/torch_load.sh:
{"state_dict": 4 layers of a width-1024 transformer (attention in/out projections, a 4096-wide
MLP, two layer norms; one layer's MLP weight stored transposed) as float32, "epoch", "global_step", "hyper_parameters"}, random weights.

    /usr/bin/python3 benchmarks/make_torch_checkpoint.py OUT.ckpt
"""
import collections
import sys

import torch

g = torch.Generator().manual_seed(0)
sd = collections.OrderedDict()
d, f = 1024, 4096
for i in range(4):
    p = f"model.layers.{i}."
    sd[p + "self_attn.in_proj_weight"] = torch.randn(3 * d, d, generator=g)
    sd[p + "self_attn.in_proj_bias"] = torch.randn(3 * d, generator=g)
    sd[p + "self_attn.out_proj.weight"] = torch.randn(d, d, generator=g)
    sd[p + "self_attn.out_proj.bias"] = torch.randn(d, generator=g)
    sd[p + "linear1.weight"] = torch.randn(f, d, generator=g) if i < 3 else torch.randn(d, f, generator=g).t()
    sd[p + "linear1.bias"] = torch.randn(f, generator=g)
    sd[p + "linear2.weight"] = torch.randn(d, f // 4, generator=g)
    sd[p + "norm1.weight"] = torch.ones(d)
    sd[p + "norm2.weight"] = torch.ones(d)
n = sum(t.numel() * 4 for t in sd.values())
torch.save({"epoch": 1, "global_step": 10, "hyper_parameters": {"d": d}, "state_dict": sd}, sys.argv[1])
print(f"{sys.argv[1]}: {len(sd)} tensors, {n / 1e6:.1f} MB")
