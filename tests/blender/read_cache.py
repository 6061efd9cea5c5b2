"""Runs inside Blender's Python (the bpy package): imports each USD cache given with
Blender's own USD importer and reports the evaluated local points of the mesh object
named OBJECT at each of FRAMES, as Blender's timeline plays them.

    BPY_PYTHON tests/blender/read_cache.py OUT.json OBJECT FRAMES CACHE...
"""

import json
import sys

import bpy
import numpy as np

report_path, object_name, frames = sys.argv[1], sys.argv[2], [int(f) for f in sys.argv[3].split(",")]
report = {}
for cache in sys.argv[4:]:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=cache)
    mesh_object = bpy.data.objects[object_name]
    evaluated = {}
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        mesh = mesh_object.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
        evaluated[frame] = np.array([v.co[:] for v in mesh.vertices]).tolist()
    report[cache] = {"modifiers": [m.type for m in mesh_object.modifiers], "evaluated": evaluated}
with open(report_path, "w") as stream:
    json.dump(report, stream)
