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
``--unbounded-carry`` looks for each point's nearest deforming surface at any distance (the
way before ``mesh_collide.carry_reach``; the same positions), the baseline of that bound.
``--kernels`` then times every kernel of a few eager frames with CUDA events (Warp's
``timing_begin``, built-in kernels such as the BVH refit's included): ms a frame and
launches a frame by kernel, to say where such a frame goes.

    python benchmarks/deforming_graph.py [--sizes 64,256] [--frames 24] [--attach] [--kernels] [--unbounded-carry]
                                         [--json PATH]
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


def breathing_solver(model, device: str, unbounded_carry: bool = False) -> Solver:
    """The solver both ways use; ``unbounded_carry``: each point's nearest deforming surface
    looked for at any distance (as before mesh_collide.carry_reach), the same positions."""
    solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=1, device=device, contact_strain_limit=True)
    if unbounded_carry:
        solver.colliders.mesh_surface_travel.fill_(1.0e30)
    return solver


def run(model, frames: int, graph: bool, device: str, timed: int = 10, unbounded_carry: bool = False):
    """Positions at frames 6, 12, ... of ``frames``, then ms/frame over ``timed`` more frames."""
    solver = breathing_solver(model, device, unbounded_carry)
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


def kernel_times(model, device: str, frames: int = 5, unbounded_carry: bool = False) -> dict:
    """{kernel: (ms a frame, launches a frame)} over ``frames`` eager frames after two
    warm-up frames, CUDA events around every launch and memset (CUDA only)."""
    solver = breathing_solver(model, device, unbounded_carry)
    with solver.launching_eagerly():
        for _ in range(2):
            solver.step_frame()
        wp.synchronize_device(device)
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_KERNEL_BUILTIN | wp.TIMING_MEMSET | wp.TIMING_MEMCPY)
        for _ in range(frames):
            solver.step_frame()
        timings = wp.timing_end()
    totals = {}
    for result in timings:
        name = result.name.split(" ", 2)[-1]
        ms, count = totals.get(name, (0.0, 0))
        totals[name] = (ms + result.elapsed, count + 1)
    return {name: (ms / frames, count / frames) for name, (ms, count) in
            sorted(totals.items(), key=lambda item: -item[1][0])}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,256")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--triangles", type=int, default=10000)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--attach", action="store_true", help="the cloth's middle row attached to the mesh")
    parser.add_argument("--kernels", action="store_true", help="also time each kernel of a few eager frames (CUDA)")
    parser.add_argument("--unbounded-carry", action="store_true",
                        help="look for each point's nearest deforming surface at any distance (the baseline of "
                             "mesh_collide.carry_reach: the same positions)")
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        model = build_model(breathing_scene(size, args.frames, args.triangles, args.attach))
        eager, eager_ms = run(model, args.frames, False, args.device, unbounded_carry=args.unbounded_carry)
        try:
            captured, graph_ms = run(model, args.frames, True, args.device, unbounded_carry=args.unbounded_carry)
            differences = [float(np.abs(a - b).max()) for a, b in zip(eager, captured)]
            error = None
        except Exception as exc:  # the capture failing is a result too
            graph_ms, differences, error = None, [], f"{type(exc).__name__}: {exc}"
        kernels = kernel_times(model, args.device, unbounded_carry=args.unbounded_carry) if args.kernels else {}
        rows.append({"size": size, "attached_row": args.attach, "unbounded_carry": args.unbounded_carry,
                     "eager_ms_per_frame": eager_ms,
                     "graph_ms_per_frame": graph_ms, "max_difference_m": differences, "error": error,
                     "kernel_ms_per_frame": {name: ms for name, (ms, _) in kernels.items()},
                     "kernel_launches_per_frame": {name: count for name, (_, count) in kernels.items()}})
        attached = (", middle row attached" if args.attach else "") + (", unbounded carry" if args.unbounded_carry else "")
        print(f"{size}^2 deforming mesh{attached}: eager {eager_ms:.3f} ms/frame, graph "
              f"{'failed: ' + error if error else f'{graph_ms:.3f} ms/frame'}; max |dx| at frames 6, 12, ...: "
              f"{differences}", flush=True)
        for name, (ms, count) in kernels.items():
            print(f"    {ms:8.3f} ms/frame  {count:6.1f} launches/frame  {name}", flush=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
