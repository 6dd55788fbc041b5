# Run inside Blender (3.4, Debian 12's; any 3.x/4.x should do):
#   blender -b --factory-startup --python tests/blender/blender_compare_npy.py -- NAME.bvh NAME.npy [TOL_M]
# Imports NAME.bvh with Blender's own BVH importer (io_anim_bvh), reads per frame the world-space
# head of each of the 22 SMPL-22 bones (a joint's position is its bone's head), undoes the
# importer's axis conversion (BVH / HumanML3D y up -> Blender z up: Blender (x, y, z) = BVH
# (x, -z, y)) at scale 1, and compares them with NAME.npy (F, 22, 3), the joints m23-sample wrote
# beside it. Prints "blender_compare_npy: ... mean M max X m" and exits 0 when the max error is
# <= TOL_M (default 0.01 m), 1 above it, 2 when the files do not match (frames, bones).
import builtins
import struct
import sys

import bpy

# Blender 3.4's BVH add-on opens files with mode "rU", which Python 3.11 refuses: drop the "U"
# (universal newlines are the default anyway).
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u

SMPL22 = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
          "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
          "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"]


def read_npy_f32(path):
    """A little-endian float32 (or float64) C-order .npy -> (shape, flat list). No numpy needed."""
    with _open(path, "rb") as f:
        data = f.read()
    if data[:6] != b"\x93NUMPY":
        raise SystemExit(f"blender_compare_npy: {path} is not a .npy file")
    major = data[6]
    hlen = struct.unpack("<H", data[8:10])[0] if major == 1 else struct.unpack("<I", data[8:12])[0]
    start = 10 if major == 1 else 12
    header = eval(data[start:start + hlen].decode("latin1"))  # a Python dict literal, by the format
    if header["fortran_order"] or header["descr"] not in ("<f4", "<f8"):
        raise SystemExit(f"blender_compare_npy: {path}: need C-order <f4 or <f8, got {header}")
    shape = header["shape"]
    n = 1
    for s in shape:
        n *= s
    fmt = "<%d%s" % (n, "f" if header["descr"] == "<f4" else "d")
    return shape, struct.unpack_from(fmt, data, start + hlen)


argv = sys.argv[sys.argv.index("--") + 1:]
bvh_path, npy_path = argv[0], argv[1]
tol = float(argv[2]) if len(argv) > 2 else 0.01
shape, flat = read_npy_f32(npy_path)
if len(shape) != 3 or shape[1] != 22 or shape[2] != 3:
    print(f"blender_compare_npy: {npy_path} has shape {shape}, need (F, 22, 3)")
    sys.exit(2)
F = shape[0]

bpy.ops.import_anim.bvh(filepath=bvh_path, axis_forward="-Z", axis_up="Y", global_scale=1.0,
                        frame_start=1, use_fps_scale=False, update_scene_fps=False,
                        update_scene_duration=True, rotate_mode="NATIVE")
arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
missing = [n for n in SMPL22 if n not in arm.pose.bones]
if missing:
    print(f"blender_compare_npy: {bvh_path}: bones {missing} missing (has {[b.name for b in arm.pose.bones]})")
    sys.exit(2)
first = int(round(arm.animation_data.action.frame_range[0]))
last = int(round(arm.animation_data.action.frame_range[1]))
if last - first + 1 != F:
    print(f"blender_compare_npy: {bvh_path} has {last - first + 1} frames, {npy_path} {F}")
    sys.exit(2)

total, worst, worst_at, n = 0.0, 0.0, None, 0
for f in range(F):
    bpy.context.scene.frame_set(first + f)
    for j, name in enumerate(SMPL22):
        p = arm.matrix_world @ arm.pose.bones[name].head
        b = (p.x, p.z, -p.y)  # Blender (x, y, z) = BVH (x, -z, y)
        k = (f * 22 + j) * 3
        e = sum((b[a] - flat[k + a]) ** 2 for a in range(3)) ** 0.5
        total += e
        n += 1
        if e > worst:
            worst, worst_at = e, (f, name)
print(f"blender_compare_npy: Blender {bpy.app.version_string}: {bvh_path}: {F} frames x 22 joints: "
      f"|blender - npy| mean {total / n:.3g} max {worst:.3g} m (at frame {worst_at[0] if worst_at else '-'}, "
      f"{worst_at[1] if worst_at else '-'}); tolerance {tol} m")
sys.exit(0 if worst <= tol else 1)
