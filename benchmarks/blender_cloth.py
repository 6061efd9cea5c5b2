"""Blender's cloth on the hanging-grid scene, run inside Blender's Python (the ``bpy`` package).

Run with an interpreter that has ``bpy`` (it bundles its own USD, so it gets its
own virtual environment), usually through blender_vs_usdcloth.py:

    BPY_PYTHON -m ... or: BPY_PYTHON benchmarks/blender_cloth.py --size 64 --frames 48 --json out.json

A 1 m cloth of N x N points, horizontal, pinned along one edge (a "pin" vertex
group), Blender's cloth modifier at its defaults, 24 fps. Writes the wall time
per frame (the frames are simulated in order, as a bake does), and the final
positions, as JSON.
"""

import argparse
import json
import time

import bpy
import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--json", required=True)
    args = parser.parse_args()
    n = args.size

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, args.frames + 1
    u = np.linspace(-0.5, 0.5, n)
    vertices = [(x, y, 1.0) for y in u for x in u]  # row-major: index = row * n + column, row 0 at y = -0.5
    faces = [(r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c) for r in range(n - 1) for c in range(n - 1)]
    mesh = bpy.data.meshes.new("Cloth")
    mesh.from_pydata(vertices, [], faces)
    mesh.update()
    cloth = bpy.data.objects.new("Cloth", mesh)
    scene.collection.objects.link(cloth)
    pins = cloth.vertex_groups.new(name="pin")
    pins.add(list(range(n)), 1.0, "REPLACE")  # row 0
    modifier = cloth.modifiers.new("Cloth", "CLOTH")
    modifier.settings.vertex_group_mass = "pin"
    modifier.point_cache.frame_start, modifier.point_cache.frame_end = 1, args.frames + 1

    scene.frame_set(1)
    started = time.perf_counter()
    for frame in range(2, args.frames + 2):
        scene.frame_set(frame)
        bpy.context.evaluated_depsgraph_get()
    seconds = time.perf_counter() - started
    evaluated = cloth.evaluated_get(bpy.context.evaluated_depsgraph_get())
    positions = np.array([tuple(cloth.matrix_world @ v.co) for v in evaluated.data.vertices])
    settings = modifier.settings
    with open(args.json, "w") as handle:
        json.dump({"blender": bpy.app.version_string, "size": n, "frames": args.frames,
                   "ms_per_frame": 1000 * seconds / args.frames, "quality_steps": settings.quality,
                   "vertex_mass_kg": settings.mass, "positions": positions.tolist()}, handle)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
