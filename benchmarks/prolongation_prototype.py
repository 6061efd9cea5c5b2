"""A CPU prototype, outside the solver: each coarse level's corrections carried down to every point.

The coarse levels of a drape (``usdcloth/coarse_levels.py``) move only their representatives;
their neighbours then pull them back. Müller 2008's hierarchy instead prolongates a coarse
solve to the fine points. Here, after the colours of coarse level k, every other free point
moves by the trilinear interpolation, in rest space, of the displacements that the level gave
the representatives of the 8 cubes of side 2^k edges around it (``--mode const``: its own cube's
representative's displacement; ``--mode chain``: level k's displacements since the levels began
to level k - 1's representatives only, and level 1's to every point, as the solver now does;
``--mode solver``: the solver's own prolongation, ``model.Prolongation``; ``--mode off``: neither).
It runs the built-in bench scene on the CPU without a graph, with NumPy between the launches
(slow: seconds a frame at 256^2), and prints max and mean strain over the frames, the lowest
point, and how many edges end stretched past 1-20%. ACCURACY.md ("Cloth that no pin holds",
"Carrying the levels down") has its readings.

    python benchmarks/prolongation_prototype.py [--mode off|const|linear|chain|solver] [--scene sphere]
                                                [--size 64] [--frames 48] [--friction F]
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from usdcloth.bench import build_scene
from usdcloth.coarse_levels import free_long_range_pairs, representatives
from usdcloth.metrics import MetricsProbe
from usdcloth.model import LONG_RANGE, STRETCH, build_model
from usdcloth.solver import Solver


def prolongation(rest: np.ndarray, spacing: float, inv_mass: np.ndarray, mode: str, targets=None):
    """(points, representatives, weights) of one level: each free point that is not the
    level's representative (or each of ``targets``) takes weight times the displacement of
    that representative."""
    chosen, cells = representatives(rest, spacing)
    rep_of_cube = {tuple(c): r for c, r in zip(cells.tolist(), chosen.tolist())}
    origin = rest.min(axis=0)
    is_rep = np.zeros(len(rest), dtype=bool)
    is_rep[chosen] = True
    candidates = np.flatnonzero(~is_rep & (inv_mass > 0))
    targets = candidates if targets is None else np.intersect1d(candidates, targets)
    points, reps, weights = [], [], []
    if mode == "const":
        for p, cube in zip(targets, np.floor((rest[targets] - origin) / spacing).astype(int).tolist()):
            points.append(p), reps.append(rep_of_cube[tuple(cube)]), weights.append(1.0)
        return np.array(points), np.array(reps), np.array(weights)
    u = (rest[targets] - origin) / spacing - 0.5  # cube-centre coordinates
    base = np.floor(u).astype(int)
    frac = u - base
    for p, b, f in zip(targets, base.tolist(), frac.tolist()):
        corners = []
        for offset in np.ndindex(2, 2, 2):
            rep = rep_of_cube.get((b[0] + offset[0], b[1] + offset[1], b[2] + offset[2]))
            weight = np.prod([f[a] if offset[a] else 1.0 - f[a] for a in range(3)])
            if rep is not None and weight > 0.0:
                corners.append((rep, weight))
        total = sum(w for _, w in corners)
        for rep, weight in corners:
            points.append(p), reps.append(rep), weights.append(weight / total)
    return np.array(points), np.array(reps), np.array(weights)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", default="linear", choices=("off", "const", "linear", "chain", "solver"))
    parser.add_argument("--scene", default="sphere", choices=("sphere", "mesh"))
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--friction", type=float, help="the cloth's and the collider's friction (default 0.5)")
    args = parser.parse_args()
    scene = build_scene(args.scene, args.size, 2000, 10, 1)
    if args.friction is not None:
        scene = replace(scene, cloths=[replace(scene.cloths[0], friction=args.friction)],
                        colliders=[replace(scene.colliders[0], friction=args.friction)])
    model = build_model(scene)
    rest = scene.cloths[0].points  # one cloth: its points are the model's
    edge = 1.0 / (args.size - 1)
    pairs, _, levels = free_long_range_pairs(rest, scene.cloths[0].triangles, edge)
    level_of_pair = {(min(a, b), max(a, b)): k for (a, b), k in zip(pairs.tolist(), levels.tolist())}
    level_list = sorted(set(levels.tolist()))
    if args.mode in ("chain", "solver"):  # level k to level k-1's representatives only; level 1 to every point
        tables = {k: prolongation(rest, edge * 2.0 ** k, model.particle_inv_mass, "linear",
                                  representatives(rest, edge * 2.0 ** (k - 1))[0] if k > 1 else None)
                  for k in level_list}
    else:
        tables = {k: prolongation(rest, edge * 2.0 ** k, model.particle_inv_mass, args.mode)
                  for k in level_list} if args.mode != "off" else {}
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", use_graph=False, fuse_small_runs=False,
                    prolong_coarse_levels=args.mode == "solver")
    runs = solver.constraint_runs
    run_level = [level_of_pair[tuple(sorted(model.constraint_points[r.start].tolist()))]
                 if model.constraint_kind[r.start] == LONG_RANGE else None for r in runs]

    def solve_constraints(inv_dt2):
        x = solver.state.particle_position.numpy()  # a view on the CPU
        start = x.copy()
        for k, run in enumerate(runs):
            solver._launch(*solver.constraint_launch(run, inv_dt2))
            level = run_level[k]
            if level in tables and (k + 1 == len(runs) or run_level[k + 1] != level):
                points, reps, weights = tables[level]
                moved = np.zeros_like(x)
                np.add.at(moved, points, weights[:, None] * (x - start)[reps])
                if args.mode == "chain":  # displacements since the coarse levels began
                    x[np.unique(points)] = start[np.unique(points)]
                x += moved
                if args.mode != "chain":
                    start = x.copy()

    if args.mode != "solver":
        solver._solve_constraints = solve_constraints
    probe = MetricsProbe(solver)
    started = time.perf_counter()
    maxima, means = [], []
    for frame in range(args.frames):
        solver.step_frame()
        metrics = probe.measure(frame)
        maxima.append(metrics.strain_max)
        means.append(metrics.strain_mean)
    x = solver.positions()
    stretch = model.constraint_kind == STRETCH
    i, j = model.constraint_points[stretch].T
    strain = np.linalg.norm(x[i] - x[j], axis=1) / model.constraint_rest_length[stretch] - 1.0
    print(f"{args.mode} {args.scene} {args.size}^2, {args.frames} frames: max strain {100 * max(maxima):.1f}% "
          f"(last frame {100 * maxima[-1]:.1f}%), mean {100 * np.mean(means):.2f}%, lowest point y "
          f"{x[:, 1].min():.3f} m, {time.perf_counter() - started:.1f} s; edges at the end past "
          + ", ".join(f"{100 * t:.0f}%: {int((strain > t).sum())}" for t in (0.01, 0.05, 0.2))
          + f" of {len(strain)}")


if __name__ == "__main__":
    main()
