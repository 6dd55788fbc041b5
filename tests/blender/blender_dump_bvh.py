# Run inside Blender (not a test of CI; Blender is not a dependency):
#   blender -b --factory-startup --python tests/blender/blender_dump_bvh.py -- IN.bvh OUT.json
# Imports IN.bvh with Blender's own BVH importer (io_anim_bvh, the add-on people use) and writes,
# for every frame, the world position of every bone's head - the joint positions as Blender sees
# them - in the BVH's own axes (the importer maps BVH +Y up to Blender +Z; this script maps back).
import builtins
import json
import sys

import bpy

# Debian 12's Blender 3.4 runs on Python 3.11, where open() no longer takes mode "rU", which its
# BVH add-on still passes: drop the "U" (universal newlines are the default anyway).
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u

argv = sys.argv[sys.argv.index("--") + 1:]
src, dst = argv[0], argv[1]
bpy.ops.import_anim.bvh(filepath=src, axis_forward="-Z", axis_up="Y", global_scale=1.0,
                        frame_start=1, use_fps_scale=False, update_scene_fps=False,
                        update_scene_duration=True, rotate_mode="NATIVE")
arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
action = arm.animation_data.action
first, last = (int(round(v)) for v in action.frame_range)
names = [b.name for b in arm.pose.bones]
frames = []
for f in range(first, last + 1):
    bpy.context.scene.frame_set(f)
    row = []
    for pb in arm.pose.bones:
        p = arm.matrix_world @ pb.head
        row.append([p.x, p.z, -p.y])  # Blender (x, y, z) = BVH (x, -z, y)
    frames.append(row)
with open(dst, "w") as out:
    json.dump({"blender": bpy.app.version_string, "bones": names, "frames": frames}, out)
print(f"blender_dump_bvh: {src}: {len(frames)} frames, {len(names)} bones -> {dst}")
