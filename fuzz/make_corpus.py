#!/usr/bin/env python3
"""Writes the fuzz harnesses' seed corpora (fuzz/corpus/NAME/, committed) from real files: the
shared data (../shared/data), the shipped models' metadata and the tests' formats. Standard library
only (no numpy). Small on purpose: each seed is cut to what the parser needs (a BVH's hierarchy and
three frames, ten rows of an array), so that the fuzzer mutates structure, not bulk.

    fuzz/make_corpus.py [--shared ../shared]
"""
import argparse
import json
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SEP = b"\n%%%%\n"  # fuzz/harness.h parts()


def npy(descr, shape, data, fortran=False):
    shape_s = "(" + "".join(f"{d}," if len(shape) == 1 else f"{d}, " for d in shape).rstrip(" ") + ")"
    if len(shape) > 1:
        shape_s = "(" + ", ".join(str(d) for d in shape) + ")"
    header = f"{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {shape_s}, }}"
    pad = 64 - (10 + len(header) + 1) % 64
    header = header + " " * pad + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + data


def read_npy(path):
    with open(path, "rb") as f:
        raw = f.read()
    hlen = struct.unpack("<H", raw[8:10])[0]
    header = raw[10:10 + hlen].decode()
    return header, raw[10 + hlen:]


def safetensors(tensors, metadata):
    header = {}
    off = 0
    blob = b""
    for name, (dtype, shape, data) in tensors.items():
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [off, off + len(data)]}
        off += len(data)
        blob += data
    if metadata is not None:
        header["__metadata__"] = metadata
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    return struct.pack("<Q", len(h)) + h + blob


def read_safetensors_header(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        return json.loads(f.read(n))


def f32(values):
    return struct.pack(f"<{len(values)}f", *values)


def write(name, file, data):
    d = os.path.join(HERE, "corpus", name)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, file), "wb") as f:
        f.write(data)


def bvh_head(path, frames=3):
    """The hierarchy and the first `frames` motion lines, with the frame count to match."""
    with open(path, "rb") as f:
        lines = f.read().split(b"\n")
    out = []
    i = 0
    while not lines[i].strip().startswith(b"Frames:"):
        out.append(lines[i])
        i += 1
    out.append(b"Frames: %d" % frames)
    out.append(lines[i + 1])  # Frame Time
    out.extend(lines[i + 2:i + 2 + frames])
    return b"\n".join(out) + b"\n"


def amc_head(path, frames=3):
    with open(path, "rb") as f:
        text = f.read().split(b"\n")
    out = []
    n = 0
    for line in text:
        s = line.strip()
        if s.isdigit():
            n += 1
            if n > frames:
                break
        out.append(line)
    return b"\n".join(out) + b"\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", default=os.path.join(ROOT, "..", "shared"))
    a = ap.parse_args()
    data = os.path.join(a.shared, "data")
    if not os.path.isdir(data):
        sys.exit(f"make_corpus: {data}: no such directory (the shared data)")

    # ---- npy ----
    write("npy", "f4_3x22x3.npy", npy("<f4", (3, 22, 3), f32([0.01 * i for i in range(198)])))
    write("npy", "f8_2x3.npy", npy("<f8", (2, 3), struct.pack("<6d", 1, 2, 3, 4, 5, 6)))
    write("npy", "i4_4.npy", npy("<i4", (4,), struct.pack("<4i", 1, -2, 3, 2**31 - 1)))
    write("npy", "i8_2.npy", npy("<i8", (2,), struct.pack("<2q", 7, -(2**63))))
    write("npy", "u1_2x13.npy", npy("|u1", (2, 13), bytes(range(26))))
    write("npy", "b1_3.npy", npy("|b1", (3,), b"\x00\x01\x02"))
    write("npy", "scalar.npy", npy("<f4", (), f32([1.5])))
    write("npy", "empty_0x3.npy", npy("<f4", (0, 3), b""))
    write("npy", "fortran.npy", npy("<f4", (2, 2), f32([1, 2, 3, 4]), fortran=True))
    write("npy", "big_endian.npy", npy(">f4", (2,), struct.pack(">2f", 1, 2)))
    hml = os.path.join(data, "humanml3d_sample", "new_joints")
    first = sorted(os.listdir(hml))[0]
    header, body = read_npy(os.path.join(hml, first))
    write("npy", "humanml3d_joints_4frames.npy", npy("<f4", (4, 22, 3), body[:4 * 22 * 3 * 4]))
    mean_h, mean_b = read_npy(os.path.join(data, "humanml3d_sample", "Mean.npy"))
    write("npy", "humanml3d_mean.npy", npy("<f4", (263,), mean_b[:263 * 4]))

    # ---- PyTorch files: the tests' fixtures, written by torch (tests/fixtures/gen_torch_fixtures.py) ----
    fixtures = os.path.join(ROOT, "tests", "fixtures", "torch")
    for name in ("state_zip.pt", "state_legacy.pt", "nested.pt", "lightning.ckpt", "script.pt"):
        with open(os.path.join(fixtures, name), "rb") as f:
            write("torch", name, f.read())

    # ---- CLIP's text cleaning: the edge cases of the tokenizer's fixture ----
    with open(os.path.join(ROOT, "tests", "fixtures", "text", "clip_tokens.jsonl"), encoding="utf-8") as f:
        rows = [json.loads(l) for l in f]
    edge = [r["text"] for r in rows if "clean" in r]
    for k in range(0, len(edge), 8):
        write("clip", f"edge_{k // 8:02d}.txt", "\n".join(edge[k:k + 8]).encode("utf-8"))

    # ---- safetensors and checkpoint metadata ----
    write("safetensors", "f32_i32_meta.safetensors",
          safetensors({"a": ("F32", [2, 2], f32([1, 2, 3, 4])), "b": ("I32", [3], struct.pack("<3i", 1, 2, 3))},
                      {"step": "7", "note": "x"}))
    write("safetensors", "f16_bf16_i64_u8.safetensors",
          safetensors({"h": ("F16", [2], b"\x00\x3c\x00\x40"), "g": ("BF16", [2], b"\x80\x3f\x00\x40"),
                       "q": ("I64", [1], struct.pack("<q", 5)), "u": ("U8", [3], b"abc"),
                       "e": ("F32", [0, 4], b"")}, None))
    write("safetensors", "no_tensors.safetensors", safetensors({}, {"k": "v"}))
    for model in ("m23-small-bandai", "m23-small-procedural"):
        h = read_safetensors_header(os.path.join(ROOT, "models", model + ".safetensors"))
        meta = h["__metadata__"]
        # The model's metadata with one small tensor in place of its weights.
        file = safetensors({"embed_text.weight": ("F32", [2, 2], f32([0.5, -0.5, 0.25, 1]))}, meta)
        write("checkpoint", model + "_metadata.safetensors", file)
        write("safetensors", model + "_metadata.safetensors", file)
        config = json.loads(meta["config"])
        write("json", model + "_trainer.json", b"\x00" + json.dumps(config["trainer"]).encode())
        write("tables", model + "_vocabulary.txt", b"\x03" + config["vocabulary"].encode())
    ev = os.path.join(ROOT, "experiments", "out", "scarce", "runs", "evaluator", "evaluator.safetensors")
    if os.path.exists(ev):
        cfg = json.loads(read_safetensors_header(ev)["__metadata__"]["config"])
        write("json", "evaluator.json", b"\x01" + json.dumps(cfg["evaluator"]).encode())

    # ---- BVH ----
    bandai = os.path.join(data, "bandai")
    for rel in ("d1/dataset-1_walk_normal_001.bvh", "d2/dataset-2_walk_normal_001.bvh"):
        path = os.path.join(bandai, rel)
        if not os.path.exists(path):
            cands = sorted(os.listdir(os.path.dirname(path)))
            path = os.path.join(os.path.dirname(path), cands[0])
        write("bvh", os.path.basename(rel), bvh_head(path))
    write("bvh", "two_joints.bvh",
          b"HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation"
          b" Yrotation\n JOINT Spine\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n"
          b"  {\n   OFFSET 0 5 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n"
          b"0 90 0 0 0 0 10 0 0\n1 90 0 5 0 0 20 0 0\n")

    # ---- ASF/AMC ----
    hdm = os.path.join(data, "hdm05")
    with open(os.path.join(hdm, "HDM_bd.asf"), "rb") as f:
        asf = f.read()
    amcs = sorted(x for x in os.listdir(hdm) if x.startswith("HDM_bd_") and x.endswith(".amc"))
    for amc in (amcs[0], [x for x in amcs if "hop" in x][0]):
        write("amc", amc.replace(".amc", ".txt"), asf + SEP + amc_head(os.path.join(hdm, amc)))

    # ---- tables ----
    texts = os.path.join(data, "humanml3d_sample", "texts")
    caption = b"a man walks forward.#a/DET man/NOUN walk/VERB forward/ADV#0.0#0.0\n" \
              b"a person turns left#a/DET person/NOUN turn/VERB left/ADV#1.5#4.0\n"
    write("tables", "captions.txt", b"\x00" + caption)
    write("tables", "amc_labels.tsv", b"\x01# labels\nsquat1Reps\ta person squats\tsomeone squats down\n"
          b"bd/HDM_bd_hopBothLegs1hops_001_120.amc\ta person hops\n")
    with open(os.path.join(bandai, "clips.tsv"), "rb") as f:
        rows = f.read().split(b"\n")
    write("tables", "bandai_clips.tsv", b"\x02" + b"\n".join(rows[:6] + rows[-4:]) + b"\n")
    write("tables", "numbers.txt", b"\x04" + b"1 -2.5 3e-7 +4 0x10 1e308 nan -0 007\n\n12 1.\n")

    # ---- Penn Action ----
    penn = os.path.join(data, "penn_action")
    kh, kb = read_npy(os.path.join(penn, "keypoints.npy"))
    vh, vb = read_npy(os.path.join(penn, "visibility.npy"))
    rows = 12
    kp = npy("<f4", (rows, 13, 2), kb[:rows * 13 * 2 * 4])
    vis = npy("|u1", (rows, 13), vb[:rows * 13])
    tsv = (b"clip_id\taction\tfirst_frame\tnum_frames\twidth\theight\ttrain\tpose_view\n"
           b"0001\tbaseball_pitch\t0\t8\t480\t360\t0\tback\n0002\tjumping_jacks\t8\t4\t480\t270\t1\tfront\n")
    write("penn", "penn_12rows.bin", kp + SEP + vis + SEP + tsv)

    # ---- JSON ----
    cams = {"format": "m23-cameras", "version": 1, "projection": "orthographic", "representation": "local_motion",
            "kp_box_size": 250.1, "origin": [0, 0.9, 0],
            "cameras": [{"azimuth_deg": a, "elevation_deg": 10, "distance": 4.5, "target": [0, 0, 0],
                         "focal": 316.78, "cx": 112, "cy": 112} for a in (0, 90, 180, 270)]}
    write("json", "cameras.json", b"\x02" + json.dumps(cams).encode())
    with open(os.path.join(ROOT, "experiments", "results", "shipped_guidance.json"), "rb") as f:
        write("json", "results.json", b"\x03" + f.read())
    write("json", "meta2d.json", b"\x04" + b'{"joint_set": "penn13", "fps": 30.0, "clips": 2}')
    print("make_corpus: wrote", sum(len(fs) for _, _, fs in os.walk(os.path.join(HERE, "corpus"))), "seeds")


if __name__ == "__main__":
    main()
