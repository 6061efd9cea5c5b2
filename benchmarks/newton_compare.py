"""usdcloth against Newton 1.8 (SolverVBD and SolverXPBD) on the same hanging grid.

The scene of ``usdcloth bench --scene hanging``: a 1 m x 1 m cloth of N x N points,
0.2 kg in all, pinned along one edge, released horizontal under gravity (9.81 m/s^2),
frames of 1/24 s, swinging for 2 s. Every solver runs one frame as a captured graph
(CUDA graph on a GPU); ms/frame is the mean over frames 2..48 of the graph replays
(warm-up and capture excluded), and the max edge strain |l - l0| / l0 over the grid's
edges is read at the end (2 s), for each substeps x iterations setting.

Newton's cloth is elastic, so its strain also depends on its stiffness: VBD runs
with the membrane stiffness of Newton's cloth examples (tri_ke = tri_ka = 1e3,
N/m) and a 100x stiffer one; XPBD with springs on every edge: spring_ke 1e3 (Newton's
example value, which diverges on this grid within a few substeps on the CPU too) and 10.

    python benchmarks/newton_compare.py --sizes 64,256,1024 --device cuda --json out.json

Prints one line per run; JSON lists every run (NaN strain: the run blew up).
"""
from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

FRAME_DT = 1.0 / 24.0
SECONDS = 2.0
TOTAL_MASS = 0.2  # kg, as the bench scene's density 0.2 kg/m^2 over 1 m^2


def unique_edges(triangles: np.ndarray) -> np.ndarray:
    """(E, 2) sorted vertex pairs of a triangle list's edges, each once."""
    pairs = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return np.unique(np.sort(pairs, axis=1), axis=0)


def max_strain(positions: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> float:
    """max over edges of |l - l0| / l0 (NaN when any position is not finite)."""
    if not np.isfinite(positions).all():
        return float("nan")
    lengths = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1)
    return float(np.max(np.abs(lengths - rest) / rest))


def timed_frames(wp, device, step_frame, frames: int) -> float:
    """ms per frame of ``frames - 1`` frames after a first (capturing) one."""
    step_frame()
    wp.synchronize_device(device)
    started = time.perf_counter()
    for _ in range(frames - 1):
        step_frame()
    wp.synchronize_device(device)
    return 1000.0 * (time.perf_counter() - started) / (frames - 1)


_models: dict = {}


def run_usdcloth(size: int, substeps: int, iterations: int, device: str) -> dict:
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model
    from usdcloth.solver import Solver

    scene = build_scene("hanging", size, 0, substeps, iterations)
    if size not in _models:  # the model does not depend on the settings; 1M points take ~40 s to build
        _models.clear()
        _models[size] = build_model(scene)
    model = _models[size]
    solver = Solver(model, frame_dt=FRAME_DT, substeps=substeps, iterations=iterations, device=device)
    wp = solver.wp
    frames = int(round(SECONDS / FRAME_DT))
    ms = timed_frames(wp, solver.device, solver.step_frame, frames)
    edges = unique_edges(scene.cloths[0].triangles)
    rest_points = scene.cloths[0].points
    rest = np.linalg.norm(rest_points[edges[:, 0]] - rest_points[edges[:, 1]], axis=1)
    return {"ms_per_frame": ms, "strain_max": max_strain(solver.positions(), edges, rest)}


_newton_models: dict = {}


def newton_model(size: int, solver_name: str, stiffness: float, device: str):
    """(model, rest positions) of Newton's grid, built once per size, solver and stiffness
    (building 1M particles in Newton's ModelBuilder takes over a minute)."""
    import warp as wp

    import newton

    key = (size, solver_name, stiffness, device)
    if key not in _newton_models:
        _newton_models.clear()
        cell = 1.0 / (size - 1)
        builder = newton.ModelBuilder()
        grid = dict(pos=wp.vec3(0.0, 0.0, 1.0), rot=wp.quat_identity(), vel=wp.vec3(0.0, 0.0, 0.0),
                    dim_x=size - 1, dim_y=size - 1, cell_x=cell, cell_y=cell, mass=TOTAL_MASS / (size * size),
                    fix_left=True, particle_radius=0.0)  # no particle contacts: none in this scene
        if solver_name == "vbd":
            builder.add_cloth_grid(**grid, tri_ke=stiffness, tri_ka=stiffness, tri_kd=1.0e-3 * stiffness,
                                   edge_ke=1.0e-3)
            builder.color(include_bending=True)
        else:
            builder.add_cloth_grid(**grid, add_springs=True, spring_ke=stiffness, spring_kd=0.0, edge_ke=1.0e-3,
                                   tri_ke=0.0, tri_ka=0.0, tri_kd=0.0)  # springs alone
        _newton_models[key] = (builder.finalize(device=device), np.array(builder.particle_q, dtype=np.float64))
    return _newton_models[key]


def run_newton(size: int, substeps: int, iterations: int, device: str, solver_name: str, stiffness: float) -> dict:
    import warp as wp

    import newton

    model, rest_points = newton_model(size, solver_name, stiffness, device)
    with wp.ScopedDevice(device):
        if solver_name == "vbd":
            solver = newton.solvers.SolverVBD(model, iterations=iterations)
        else:
            solver = newton.solvers.SolverXPBD(model, iterations=iterations)
        states = [model.state(), model.state()]
        control = model.control()
        dt = FRAME_DT / substeps

        def simulate():
            for _ in range(substeps):
                states[0].clear_forces()
                solver.step(states[0], states[1], control, None, dt)
                states[0], states[1] = states[1], states[0]

        if substeps % 2:
            raise ValueError("an odd substep count would swap the captured states")
        simulate()  # frame 1 eagerly: loads every module before the capture
        with wp.ScopedCapture() as capture:
            simulate()
        graph = capture.graph

        frames = int(round(SECONDS / FRAME_DT))
        ms = timed_frames(wp, wp.get_device(device), lambda: wp.capture_launch(graph), frames - 1)
        edges = unique_edges(model.tri_indices.numpy())
        rest = np.linalg.norm(rest_points[edges[:, 0]] - rest_points[edges[:, 1]], axis=1)
        return {"ms_per_frame": ms, "strain_max": max_strain(states[0].particle_q.numpy(), edges, rest)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,256,1024")
    parser.add_argument("--settings", default="10x1,20x1,40x1,10x5,10x10",
                        help="substeps x iterations, comma-separated")
    parser.add_argument("--solvers", default="usdcloth,vbd,xpbd")
    parser.add_argument("--vbd-stiffness", default="1e3,1e5", help="Newton VBD tri_ke = tri_ka [N/m]")
    parser.add_argument("--xpbd-stiffness", default="1e1,1e3", help="Newton XPBD spring_ke [N/m]")
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--json")
    parser.add_argument("--budget-seconds", type=float, default=1e9, help="skip runs once this much time is spent")
    args = parser.parse_args()
    settings = [tuple(int(v) for v in s.split("x")) for s in args.settings.split(",")]
    rows, started = [], time.perf_counter()
    for size in (int(s) for s in args.sizes.split(",")):
        for solver_name in args.solvers.split(","):
            stiffnesses = {"usdcloth": [None], "vbd": [float(k) for k in args.vbd_stiffness.split(",")],
                           "xpbd": [float(k) for k in args.xpbd_stiffness.split(",")]}[solver_name]
            for stiffness in stiffnesses:
                for substeps, iterations in settings:
                    if time.perf_counter() - started > args.budget_seconds:
                        print("budget spent: skipping", size, solver_name, stiffness, substeps, iterations, flush=True)
                        continue
                    row = {"size": size, "solver": solver_name, "stiffness": stiffness, "substeps": substeps,
                           "iterations": iterations, "device": args.device}
                    try:
                        if solver_name == "usdcloth":
                            row.update(run_usdcloth(size, substeps, iterations, args.device))
                        else:
                            row.update(run_newton(size, substeps, iterations, args.device, solver_name, stiffness))
                    except Exception as error:  # a peer's failure is a result, not a crash of the sweep
                        row["error"] = f"{type(error).__name__}: {error}"
                    rows.append(row)
                    strain = row.get("strain_max", math.nan)
                    print(f"{size}^2 {solver_name:8s} k={stiffness} {substeps}x{iterations}: "
                          f"{row.get('ms_per_frame', math.nan):8.3f} ms/frame, max strain {100 * strain:8.2f}%"
                          + (f"  {row['error']}" if "error" in row else ""), flush=True)
                    if args.json:
                        with open(args.json, "w") as handle:
                            json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
