"""A deforming mesh collider in a CUDA frame graph: does the per-substep BVH refit capture?

The mesh scene of ``usdcloth bench`` with its lumpy sphere made to breathe (its points
scaled by 1 + 0.1 sin(2 pi t / 1 s), time-sampled at every frame), under an n^2 cloth,
10 x 1, the contact strain limit on, stepped by two solvers: one launching every kernel
eagerly (``use_graph = False``), one capturing its frame as a graph (``use_graph = True``)
with the BVH refit of every substep inside it. Prints, per size, ms/frame both ways and the largest position
difference between them at each checked frame (0.0 if the captured graph does what the
eager launches do). ``--attach`` also attaches the cloth's middle row to the breathing mesh's
surface (``cloth:attachmentTarget`` on a deforming mesh: each point bound to its closest
face, followed every substep), so the graph holds the surface attachments' launches too.

    python benchmarks/deforming_graph.py [--sizes 64,256] [--frames 24] [--attach] [--json PATH]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import warp as wp

from usdcloth.bench import build_scene
from usdcloth.model import build_model
from usdcloth.solver import Solver


def breathing_scene(size: int, frames: int, triangles: int, attach: bool = False):
    """The bench's mesh scene, its collider's points scaled by 1 + 0.1 sin(2 pi t) over the frames;
    with ``attach``, the cloth's middle row attached to the collider's surface."""
    scene = build_scene("mesh", size, triangles, 10, 1)
    rock = scene.colliders[0]
    times = np.arange(frames + 1) / 24.0
    scale = 1.0 + 0.1 * np.sin(2.0 * np.pi * times)
    frames_points = rock.mesh_points[None, :, :] * scale[:, None, None]
    scene.colliders[0] = dataclasses.replace(rock, mesh_point_frames=frames_points)
    if attach:
        middle_row = np.arange(size, dtype=np.int32) + (size // 2) * size
        scene.cloths[0] = dataclasses.replace(scene.cloths[0], attached_points=middle_row,
                                              attachment_target=rock.path)
    return scene


def run(model, frames: int, graph: bool, device: str, timed: int = 10):
    """Positions at frames 6, 12, ... of ``frames``, then ms/frame over ``timed`` more frames."""
    solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=1, device=device, contact_strain_limit=True)
    # Eager (False) or the whole frame captured (True), whatever the solver would pick (on the
    # CPU it picks a graph a substep after each refit: neither of the two compared here).
    solver.use_graph, solver.use_substep_graphs = graph, False
    positions = []
    for frame in range(frames):
        solver.step_frame()
        if frame % 6 == 5:
            positions.append(solver.positions())
    wp.synchronize_device(device)
    started = time.perf_counter()
    for _ in range(timed):
        solver.step_frame()
    wp.synchronize_device(device)
    return positions, 1000.0 * (time.perf_counter() - started) / timed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,256")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--triangles", type=int, default=10000)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--attach", action="store_true", help="the cloth's middle row attached to the mesh")
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        model = build_model(breathing_scene(size, args.frames, args.triangles, args.attach))
        eager, eager_ms = run(model, args.frames, False, args.device)
        try:
            captured, graph_ms = run(model, args.frames, True, args.device)
            differences = [float(np.abs(a - b).max()) for a, b in zip(eager, captured)]
            error = None
        except Exception as exc:  # the capture failing is a result too
            graph_ms, differences, error = None, [], f"{type(exc).__name__}: {exc}"
        rows.append({"size": size, "attached_row": args.attach, "eager_ms_per_frame": eager_ms,
                     "graph_ms_per_frame": graph_ms, "max_difference_m": differences, "error": error})
        attached = ", middle row attached" if args.attach else ""
        print(f"{size}^2 deforming mesh{attached}: eager {eager_ms:.3f} ms/frame, graph "
              f"{'failed: ' + error if error else f'{graph_ms:.3f} ms/frame'}; max |dx| at frames 6, 12, ...: "
              f"{differences}", flush=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
