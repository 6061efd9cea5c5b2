"""usdcloth's CPU backend beside Blender's cloth on the same hanging grids.

    python benchmarks/blender_vs_usdcloth.py --blender-python /path/to/bpy-venv/bin/python [--sizes 64,128]

The scene: a 1 m cloth of N x N points, horizontal, pinned along one edge,
swinging for 2 s (48 frames at 24 fps). Blender runs at its cloth defaults in
its own interpreter (benchmarks/blender_cloth.py); usdcloth runs on the CPU at
several settings. Both are judged by the same figure, the largest stretch of
the grid's own edges (rows and columns) at the last frame, and by wall time
per frame. Prints a Markdown table and, per size, the fastest usdcloth
setting whose strain is at most Blender's, with the speed ratio.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from usdcloth.bench import build_scene
from usdcloth.model import build_model
from usdcloth.solver import Solver

SETTINGS = [(10, 1), (15, 1), (20, 1), (20, 2), (40, 2), (40, 5)]


def grid_edge_strain(positions: np.ndarray, n: int) -> float:
    """Largest stretch of the grid's row and column edges, (|x_i - x_j| - L) / L, L = 1 / (n - 1)."""
    grid = positions.reshape(n, n, 3)
    rest = 1.0 / (n - 1)
    rows = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    columns = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    return float(max(rows.max(), columns.max()) / rest - 1.0)


def usdcloth_run(n: int, substeps: int, iterations: int, frames: int) -> tuple[float, float]:
    model = build_model(build_scene("hanging", n, 0, substeps, iterations))
    solver = Solver(model, frame_dt=1 / 24, substeps=substeps, iterations=iterations, device="cpu")
    solver.step_frame()  # compiles and captures the frame graph; not timed
    started = time.perf_counter()
    for _ in range(frames - 1):
        solver.step_frame()
    positions = solver.positions()
    return 1000 * (time.perf_counter() - started) / (frames - 1), grid_edge_strain(positions, n)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blender-python", required=True, help="a Python with the bpy package")
    parser.add_argument("--sizes", default="64,128")
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--json")
    args = parser.parse_args()
    script = Path(__file__).with_name("blender_cloth.py")
    results = []
    for n in [int(s) for s in args.sizes.split(",")]:
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder) / "blender.json"
            subprocess.run([args.blender_python, str(script), "--size", str(n), "--frames", str(args.frames),
                            "--json", str(out)], check=True, capture_output=True)
            blender = json.loads(out.read_text())
        # Blender's grid is in XY with Z up; the strain figure does not care about axes.
        blender_strain = grid_edge_strain(np.array(blender["positions"]), n)
        rows = [{"size": n, "solver": f"Blender {blender['blender']} cloth, defaults "
                 f"({blender['quality_steps']} steps/frame)", "ms_per_frame": blender["ms_per_frame"],
                 "strain": blender_strain}]
        for substeps, iterations in SETTINGS:
            ms, strain = usdcloth_run(n, substeps, iterations, args.frames)
            rows.append({"size": n, "solver": f"usdcloth CPU {substeps} x {iterations}", "ms_per_frame": ms,
                         "strain": strain})
        results.extend(rows)
        print(f"\n{n} x {n} points, {args.frames} frames")
        print("| solver | ms/frame | max grid-edge strain at the end |\n| --- | ---: | ---: |")
        for row in rows:
            print(f"| {row['solver']} | {row['ms_per_frame']:.2f} | {100 * row['strain']:.2f}% |")
        good = [r for r in rows[1:] if r["strain"] <= blender_strain]
        if good:
            best = min(good, key=lambda r: r["ms_per_frame"])
            print(f"fastest usdcloth setting at or below Blender's strain: {best['solver']}, "
                  f"{rows[0]['ms_per_frame'] / best['ms_per_frame']:.1f}x Blender's speed")
        else:
            print("no usdcloth setting here reaches Blender's strain")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
