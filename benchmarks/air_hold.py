"""Whether the passes hold the hanging grid (``usdcloth bench``'s, pinned along one edge) in a
wind at a size and settings, against a fixed load of the same size: max and 99th-percentile
edge strain every 12 frames over the run, for the grid with drag (cloth:drag 1) in a 3 m/s
wind face-on to where it hangs, and in still air with gravity tilted to (0, -9.81, 27) m/s^2
(the wind's 5.4 Pa on 0.2 kg/m^2 as a load that does not follow the cloth).

    python benchmarks/air_hold.py --sizes 256,1024 --settings 10x1,40x1,10x4 --device cuda
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from air_cost import windy
from usdcloth.bench import build_scene
from usdcloth.model import build_model
from usdcloth.solver import Solver

TILTED = (0.0, -9.81, 27.0)  # [m/s^2]


def strains(model, positions: np.ndarray) -> tuple[float, float]:
    edges, rest = model.stretch_constraints()
    strain = np.abs(np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1) / rest - 1.0)
    return float(strain.max()), float(np.percentile(strain, 99))


def run(size: int, substeps: int, iterations: int, load: str, frames: int, device: str) -> dict:
    scene = build_scene("hanging", size, 0, substeps, iterations)
    if load == "wind":
        scene = windy(scene)
    else:
        scene.settings.gravity = np.array(TILTED)
    model = build_model(scene)
    solver = Solver(model, frame_dt=1.0 / 24.0, substeps=substeps, iterations=iterations, device=device)
    trace = []
    for frame in range(1, frames + 1):
        solver.step_frame()
        if frame % 12 == 0:
            trace.append(strains(model, solver.positions()))
    return {"size": size, "substeps": substeps, "iterations": iterations, "load": load,
            "max": max(m for m, _ in trace), "p99": max(p for _, p in trace), "trace": trace}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256")
    parser.add_argument("--settings", default="10x1")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--device", default=None)
    parser.add_argument("--out")
    args = parser.parse_args()
    rows = []
    print("| grid | substeps x iterations | load | max strain over the run | largest p99 |")
    print("| --- | --- | --- | ---: | ---: |")
    for size in map(int, args.sizes.split(",")):
        for setting in args.settings.split(","):
            substeps, iterations = map(int, setting.split("x"))
            for load in ("tilted", "wind"):
                row = run(size, substeps, iterations, load, args.frames, args.device)
                rows.append(row)
                print(f"| {size}^2 | {substeps} x {iterations} | {load} | {100 * row['max']:.2f}% | "
                      f"{100 * row['p99']:.2f}% |", flush=True)
    if args.out:
        with open(args.out, "w") as handle:
            json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
