"""Where the hanging grid's largest stretch sits: at the end of the 2 s swing and over it, by edge
direction (vertical: along the pull of the pins, horizontal, diagonal) and by row and column.

    python benchmarks/strain_where.py --sizes 512,1024 --settings 10x1,40x1 --device cuda [--json OUT]

``--perturb N`` runs each setting N more times from starts moved by up to 1e-7 m a free point
(about float32's round-off at 1 m) and prints the spread of the end-of-swing figure: at 40 and
more substeps the largest stretch sits in the free bottom edge, whose motion is chaotic, so one
run's last frame is one draw. ``--float64`` runs the same model through ``usdcloth.reference.ReferenceSolver`` (the solver's
substep loop in float64 numpy, on the host) instead: whether float32 round-off is what keeps
the stretch from falling with more substeps.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from newton_compare import FRAME_DT, SECONDS, build_usdcloth


def edge_classes(rest_points: np.ndarray, edges: np.ndarray):
    """(vertical, horizontal) masks of the grid's edges by their rest direction, and each edge's
    row and column (of its end nearer the pins, whose row is 0: the grid's lowest z at rest)."""
    d = rest_points[edges[:, 0]] - rest_points[edges[:, 1]]
    length = np.linalg.norm(d, axis=1)
    vertical = np.abs(d[:, 2]) > 0.9 * length
    horizontal = np.abs(d[:, 0]) > 0.9 * length
    cell = np.min(length)
    low = np.minimum(rest_points[edges[:, 0]], rest_points[edges[:, 1]])
    row = np.rint((low[:, 2] - rest_points[:, 2].min()) / cell).astype(int)
    column = np.rint((low[:, 0] - rest_points[:, 0].min()) / cell).astype(int)
    return vertical, horizontal, row, column


def swing(model, edges, rest, substeps: int, iterations: int, device: str, float64: bool) -> dict:
    """Step the 2 s swing; the edges' strain at the end, the largest over the swing and its frame
    (1-based), and the largest of each of the last 6 frames (the last quarter second)."""
    from usdcloth.reference import ReferenceSolver
    from usdcloth.solver import Solver

    if float64:
        solver = ReferenceSolver(model, frame_dt=FRAME_DT, substeps=substeps, iterations=iterations)
    else:
        solver = Solver(model, frame_dt=FRAME_DT, substeps=substeps, iterations=iterations, device=device)
    worst, worst_frame, per_frame = 0.0, 0, []
    for frame in range(int(round(SECONDS / FRAME_DT))):
        solver.step_frame()
        p = solver.positions()
        strain = (np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1) - rest) / rest
        per_frame.append(float(strain.max()))
        if strain.max() > worst:
            worst, worst_frame = float(strain.max()), frame + 1
    return dict(strain=strain, over=worst, over_frame=worst_frame, last_frames=per_frame[-6:])


def perturbed(model, seed: int, scale: float = 1.0e-7):
    """A copy of ``model`` whose free points start moved by up to ``scale`` [m] on each axis
    (uniform, seeded; rounded to the positions' float32)."""
    import copy

    moved = copy.copy(model)
    free = model.particle_inv_mass > 0
    position = model.particle_position.copy()
    noise = np.random.default_rng(seed).uniform(-scale, scale, (int(free.sum()), 3))
    position[free] = (position[free] + noise).astype(position.dtype)
    moved.particle_position = position
    return moved


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="512,1024")
    parser.add_argument("--settings", default="10x1,40x1")
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--uniform-mass", action="store_true",
                        help="every movable point gets the movable points' mean mass (an experiment: the lumped "
                             "masses give the boundary's points half, the corners a sixth to a third)")
    parser.add_argument("--float64", action="store_true",
                        help="step the float64 mirror of the solver (usdcloth.reference) instead; host only")
    parser.add_argument("--perturb", type=int, default=0, metavar="N",
                        help="also run each setting from N starts moved by up to 1e-7 m (seeds 1..N)")
    parser.add_argument("--json")
    args = parser.parse_args()

    rows = []
    for size in [int(s) for s in args.sizes.split(",")]:
        model, _, _ = build_usdcloth(size)
        if args.uniform_mass:
            movable = model.particle_inv_mass > 0
            mean_mass = np.mean(1.0 / model.particle_inv_mass[movable])
            model.particle_inv_mass = np.where(movable, 1.0 / mean_mass, 0.0).astype(model.particle_inv_mass.dtype)
        edges, rest = model.stretch_constraints()
        rest_points = model.particle_position
        vertical, horizontal, row, column = edge_classes(rest_points, edges)
        for setting in args.settings.split(","):
            substeps, iterations = (int(v) for v in setting.split("x"))
            run = swing(model, edges, rest, substeps, iterations, args.device, args.float64)
            strain, worst, worst_frame = run["strain"], run["over"], run["over_frame"]
            top = np.argsort(strain)[-8:][::-1]
            diagonal = ~vertical & ~horizontal
            result = dict(size=size, setting=setting, end=float(strain.max()), over=worst, over_frame=worst_frame,
                          last_frames=run["last_frames"],
                          end_vertical=float(strain[vertical].max()), end_horizontal=float(strain[horizontal].max()),
                          end_diagonal=float(strain[diagonal].max()),
                          top=[dict(strain=float(strain[k]), row=int(row[k]), column=int(column[k]),
                                    kind="vertical" if vertical[k] else "horizontal" if horizontal[k] else "diagonal")
                               for k in top])
            result["uniform_mass"] = args.uniform_mass
            result["precision"] = "float64" if args.float64 else "float32"
            print(f"{size}^2 {setting}{' uniform mass' if args.uniform_mass else ''}{' float64' if args.float64 else ''}: end {100 * result['end']:.2f}% (vertical {100 * result['end_vertical']:.2f}, "
                  f"horizontal {100 * result['end_horizontal']:.2f}, diagonal {100 * result['end_diagonal']:.2f}); "
                  f"over the swing {100 * worst:.2f}% (frame {worst_frame}); largest at the end: "
                  + ", ".join(f"{t['kind'][0]} r{t['row']} c{t['column']} {100 * t['strain']:.2f}%"
                              for t in result["top"][:5]), flush=True)
            if args.perturb:
                others = [swing(perturbed(model, seed), edges, rest, substeps, iterations, args.device, args.float64)
                          for seed in range(1, args.perturb + 1)]
                ends = [result["end"]] + [float(o["strain"].max()) for o in others]
                last = [max(result["last_frames"])] + [max(o["last_frames"]) for o in others]
                result["perturbed"] = dict(ends=ends, last_quarter_second_max=last,
                                           overs=[worst] + [o["over"] for o in others])
                print(f"    from {len(ends)} starts (1e-7 m apart): end {100 * min(ends):.2f}-{100 * max(ends):.2f}% "
                      f"(median {100 * float(np.median(ends)):.2f}); the last 0.25 s's largest "
                      f"{100 * min(last):.2f}-{100 * max(last):.2f}%; over the swing "
                      f"{100 * min(result['perturbed']['overs']):.2f}-{100 * max(result['perturbed']['overs']):.2f}%",
                      flush=True)
            rows.append(result)
    if args.json:
        json.dump(rows, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
