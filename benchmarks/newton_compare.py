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


def grid_edges(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangle list's edges, each once (usdcloth's own edge list), and their rest lengths [m]."""
    from usdcloth.model import edges_and_hinges

    edges = edges_and_hinges(np.asarray(triangles, dtype=np.int64))[0]
    return edges, np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)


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


def build_usdcloth(size: int):
    """(model, rest points, triangles) of usdcloth's hanging grid (the settings do not enter the model)."""
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model

    scene = build_scene("hanging", size, 0, 10, 1)
    return build_model(scene), scene.cloths[0].points, scene.cloths[0].triangles


def build_newton(size: int, solver_name: str, stiffness: float, device: str):
    """(model, rest points, triangles) of the same grid in Newton."""
    import warp as wp

    import newton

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
    model = builder.finalize(device=device)
    return model, np.array(builder.particle_q, dtype=np.float64), model.tri_indices.numpy()


def run_usdcloth(model, substeps: int, iterations: int, device: str) -> tuple[float, np.ndarray]:
    """(ms/frame, positions at the end) of usdcloth's solver on ``model``."""
    from usdcloth.solver import Solver

    solver = Solver(model, frame_dt=FRAME_DT, substeps=substeps, iterations=iterations, device=device)
    ms = timed_frames(solver.wp, solver.device, solver.step_frame, int(round(SECONDS / FRAME_DT)))
    return ms, solver.positions()


def run_newton(model, solver_name: str, substeps: int, iterations: int, device: str) -> tuple[float, np.ndarray]:
    """(ms/frame, positions at the end) of Newton's SolverVBD or SolverXPBD on ``model``."""
    import warp as wp

    import newton

    if substeps % 2:
        raise ValueError("an odd substep count would swap the captured states")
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

        simulate()  # frame 1 eagerly: loads every module before the capture
        with wp.ScopedCapture() as capture:
            simulate()
        graph = capture.graph
        frames = int(round(SECONDS / FRAME_DT))
        ms = timed_frames(wp, wp.get_device(device), lambda: wp.capture_launch(graph), frames - 1)
        return ms, states[0].particle_q.numpy()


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
                built, build_error = None, None
                try:  # built once for every setting: a 1M-point build takes seconds (usdcloth) or minutes (Newton)
                    model, points, triangles = (build_usdcloth(size) if solver_name == "usdcloth"
                                                else build_newton(size, solver_name, stiffness, args.device))
                    built = (model, *grid_edges(points, triangles))
                except Exception as error:  # a peer's failure is a result, not a crash of the sweep
                    build_error = f"{type(error).__name__}: {error}"
                for substeps, iterations in settings:
                    if time.perf_counter() - started > args.budget_seconds:
                        print("budget spent: skipping", size, solver_name, stiffness, substeps, iterations, flush=True)
                        continue
                    row = {"size": size, "solver": solver_name, "stiffness": stiffness, "substeps": substeps,
                           "iterations": iterations, "device": args.device}
                    if built is None:
                        row["error"] = build_error
                    else:
                        model, edges, rest = built
                        try:
                            ms, positions = (run_usdcloth(model, substeps, iterations, args.device)
                                             if solver_name == "usdcloth"
                                             else run_newton(model, solver_name, substeps, iterations, args.device))
                            row.update(ms_per_frame=ms, strain_max=max_strain(positions, edges, rest))
                        except Exception as error:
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
