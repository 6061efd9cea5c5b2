"""Where a frame's time goes, launch by launch: a built-in scene's frame (the hanging grid
unless ``--scene`` says sphere or mesh) on a CUDA device, each kernel timed with CUDA events (Warp's ``timing_begin``), beside the frame graph's
wall time, with the bytes each launch must move by a count (what it reads and writes
once) and the bandwidth that gives. A substep runs as a launch a colour here (not as one
block, nor with small runs fused: ``Solver(one_block=False, fuse_small_runs=False)``), so that
each colour's cost shows.

    python benchmarks/profile_frame.py [--sizes 64,1024] [--scene hanging] [--fuse] [--tiles] [--json PATH]
                                       [--eager-frames N]

``--fuse`` fuses each stretch of small runs into one launch as the solver does by default
(``solve_small_runs_in_one_block``, counted as one row). ``--tiles`` also solves the mesh's
colours in tiles (``Solver(tile_mesh_runs=True)``: one ``solve_runs_in_tiles`` row, its bytes
counted as 16 B read and 12 B written a point and 20 B an interior constraint: its two
indices, its length and its points' two places in their tile).

``--eager-frames`` only runs that many frames of the scene (with ``--fuse`` / ``--tiles`` as
given) without a graph and no timing, for ncu to replay chosen launches:
``ncu --launch-skip ... python benchmarks/profile_frame.py --sizes 1024 --eager-frames 2``.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from usdcloth.bench import build_scene, graph_ms_per_frame
from usdcloth.model import build_model
from usdcloth.solver import Solver

# Bytes a launch moves per thread, counted once each (4 B a float or index, 12 B a vec3):
# prediction reads v, w, damping, x and writes v, predicted, x; the velocity update reads
# x, predicted, v and writes v; a constraint reads its two indices, two positions and two
# inverse masses, writes two positions, and reads its length (4 B), or two anchor
# distances (8 B), and a compliant one with a lambda reads and writes it (8 B).
BYTES_PER_THREAD = {"predict_positions": 68, "update_velocities": 48, "solve_colour": 68,
                    "solve_anchored_colour": 72, "solve_compliant_colour": 76}
OTHER_KERNELS = ("solve_small_runs_in_one_block", "collide_analytic", "collide_meshes",  # timed, bytes not counted
                 "solve_runs_in_tiles",  # its bytes: tile_bytes
                 "prolong_level")


def kernel_name(timing_name: str) -> str:
    """Our kernel's name in a Warp timing result's name."""
    for name in sorted(list(BYTES_PER_THREAD) + list(OTHER_KERNELS), key=len, reverse=True):
        if name in timing_name:
            return name
    return timing_name


def expected_launches(solver: Solver) -> list[tuple[str, int]]:
    """(kernel, threads) of every launch of one frame, in order (a fused group of small runs
    as one launch of one block, the collisions as one launch a point)."""
    n = solver.model.particle_count
    groups = {begin: end for begin, end in solver.small_run_groups}
    runs, k = [], 0
    own = list(zip(solver._own_levels, np.diff(solver._own_level_start).tolist())) if solver.prolong_before else []

    def prolong_before(run):
        while own and solver.prolong_before[own[0][0]] <= run:
            count = own.pop(0)[1]
            if count:
                runs.append(("prolong_level", count))

    while k < len(solver.launch_runs):
        prolong_before(k)
        if solver.tiles is not None and k == solver.tiles.run_begin:
            runs.append(("solve_runs_in_tiles", solver.tiles.tile_count * solver.tile_threads))
        if k in groups:
            runs.append(("solve_small_runs_in_one_block", 1024))
            k = groups[k]
            continue
        kernel, threads, _, _ = solver.constraint_launch(solver.launch_runs[k], 1.0)
        runs.append((kernel_name(kernel.key), threads))
        k += 1
    prolong_before(len(solver.launch_runs))
    collisions = []
    if solver.has_colliders:
        collisions = [(name, n) for name, present in (("collide_analytic", solver.model.analytic_colliders),
                                                      ("collide_meshes", solver.model.mesh_colliders)) if present]
    substep = [("predict_positions", n)] + runs * solver.iterations + collisions + [("update_velocities", n)]
    return substep * solver.substeps


def tile_bytes(solver: Solver) -> int:
    """Bytes the tiles' launch moves by count (see the module docstring)."""
    return 28 * solver.model.particle_count + 20 * solver.tiles.interior_count


def scene_solver(size: int, scene: str = "hanging", fuse: bool = False, tiles: bool = False,
                 prolong: bool = True, use_graph: bool = True) -> Solver:
    """The built-in scene at ``size``^2 points (the mesh scene on 100k triangles), 10 x 1, on CUDA."""
    wp_model = build_model(build_scene(scene, size, 100_000 if scene == "mesh" else 0, 10, 1))
    return Solver(wp_model, frame_dt=1 / 24, substeps=10, iterations=1, device="cuda", one_block=False,
                  fuse_small_runs=fuse or tiles, tile_mesh_runs=tiles, prolong_coarse_levels=prolong,
                  use_graph=use_graph)


def profile(size: int, frames: int = 20, scene: str = "hanging", fuse: bool = False, tiles: bool = False,
            prolong: bool = True) -> dict:
    solver = scene_solver(size, scene, fuse, tiles, prolong)
    wp_model = solver.model
    wp = solver.wp
    graph_ms = graph_ms_per_frame(solver, frames, warmup=3)
    with solver.launching_eagerly():
        solver.step_frame()  # eager warm-up
        wp.synchronize_device(solver.device)
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        for _ in range(frames):
            solver.step_frame()
        results = wp.timing_end()
    launches = expected_launches(solver)
    names = [kernel_name(r.name) for r in results]
    if len(names) != frames * len(launches) or any(
            names[k] != launches[k % len(launches)][0] for k in range(len(names))):
        raise SystemExit(f"{scene} {size}^2: {len(names)} timed launches ({sorted(set(names))}) do not match "
                         f"{frames} x {len(launches)} expected")
    elapsed = np.array([r.elapsed for r in results]).reshape(frames, len(launches))
    per_launch_ms = np.median(elapsed, axis=0)  # median over frames
    rows = []
    per_substep = len(launches) // solver.substeps
    for k in range(per_substep):  # one substep's launches, each the mean over substeps
        kernel, threads = launches[k]
        ms = float(np.mean(per_launch_ms[k::per_substep]))
        moved = tile_bytes(solver) if kernel == "solve_runs_in_tiles" else BYTES_PER_THREAD.get(kernel, 0) * threads
        rows.append({"kernel": kernel, "threads": threads, "us": 1000.0 * ms, "bytes": moved,
                     "gb_per_s": moved / (ms / 1000.0) / 1e9 if ms > 0 else 0.0})
    kernel_ms = float(per_launch_ms.sum())
    small = [r for r in rows if r["threads"] < 100_000]
    summary = {
        "scene": scene, "fused": bool(solver.small_run_groups), "tiles": solver.tiles is not None, "size": size, "points": wp_model.particle_count, "constraints": wp_model.constraint_count,
        "launches_per_frame": len(launches), "graph_ms_per_frame": graph_ms,
        "kernel_ms_per_frame": kernel_ms, "gap_ms_per_frame": graph_ms - kernel_ms,
        "bytes_per_frame": solver.substeps * sum(r["bytes"] for r in rows),
        "shortest_launch_us": min(r["us"] for r in rows),
        "launches_under_100k_threads": len(small) * solver.substeps,
        "ms_in_launches_under_100k_threads": solver.substeps * sum(r["us"] for r in small) / 1000.0,
        "rows": rows,
    }
    summary["gb_per_s_over_kernels"] = summary["bytes_per_frame"] / (kernel_ms / 1000.0) / 1e9
    summary["gb_per_s_over_frame"] = summary["bytes_per_frame"] / (graph_ms / 1000.0) / 1e9
    return summary


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,1024")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--json")
    parser.add_argument("--eager-frames", type=int, default=0)
    parser.add_argument("--scene", default="hanging", choices=("hanging", "sphere", "mesh"))
    parser.add_argument("--fuse", action="store_true", help="fuse small runs, as the solver does by default")
    parser.add_argument("--tiles", action="store_true", help="the mesh's colours in tiles (and small runs fused)")
    parser.add_argument("--no-prolongation", action="store_true", help="a drape's coarse levels not carried down")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.eager_frames:
        for size in sizes:
            # the scene and launches asked for (ncu replays these eager launches one by one)
            solver = scene_solver(size, args.scene, args.fuse, args.tiles, not args.no_prolongation, use_graph=False)
            for _ in range(args.eager_frames):
                solver.step_frame()
            solver.wp.synchronize_device(solver.device)
            print(f"{size}^2: {len(expected_launches(solver))} launches a frame")
        return
    out = []
    for size in sizes:
        s = profile(size, args.frames, args.scene, args.fuse, args.tiles, not args.no_prolongation)
        out.append(s)
        print(f"{args.scene} {size}^2: graph {s['graph_ms_per_frame']:.3f} ms/frame, kernels {s['kernel_ms_per_frame']:.3f} ms "
              f"in {s['launches_per_frame']} launches (shortest {s['shortest_launch_us']:.1f} us), "
              f"{s['bytes_per_frame'] / 1e9:.2f} GB by count: {s['gb_per_s_over_kernels']:.0f} GB/s over the "
              f"kernels, {s['gb_per_s_over_frame']:.0f} GB/s over the frame; "
              f"{s['launches_under_100k_threads']} launches under 100k threads take "
              f"{s['ms_in_launches_under_100k_threads']:.3f} ms")
        for r in s["rows"]:
            print(f"  {r['kernel']:24s} {r['threads']:9d} threads {r['us']:8.1f} us {r['gb_per_s']:7.0f} GB/s")
    if args.json:
        json.dump(out, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
