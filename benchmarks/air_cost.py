"""What the air (cloth:drag, cloth:lift, cloth:wind) costs a frame, on a device: the hanging grid
(``usdcloth bench``'s, pinned along one edge) at each size in still air against the same grid in
a wind with drag, with drag and lift, and with drag in a wind with eddies, ms/frame replayed from the frame graph (alternating,
twice each), device bytes a point, max edge strain after the timed frames and, on CUDA, the air's
own kernels' device time a frame (CUDA events, launched eagerly); and a free sheet
falling flat in still air, its speed after 2 s against the closed-form terminal speed
sqrt(2 density g / (rho_air C_D)).

    python benchmarks/air_cost.py --sizes 64,256,1024 --device cuda [--out results.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from usdcloth.bench import _device_bytes, build_scene, graph_ms_per_frame
from usdcloth.kernels.air import AIR_DENSITY
from usdcloth.model import build_model
from usdcloth.scene import Turbulence
from usdcloth.solver import Solver

WIND = (0.0, 0.0, 3.0)  # [m/s], face-on to the grid as it hangs (in XY)
LIFT = 0.3  # the lift coefficient of the third variant


EDDIES = Turbulence(intensity=0.3, eddy_size=0.5)  # the fourth variant's (cloth:windTurbulence etc.)


def windy(scene, drag: float = 1.0, lift: float = 0.0, wind=WIND, turbulence: Turbulence = Turbulence()):
    """``scene`` with its cloths feeling the air and the wind blowing, with ``turbulence``."""
    cloths = [dataclasses.replace(c, drag=drag, lift=lift) for c in scene.cloths]
    return dataclasses.replace(scene, cloths=cloths, wind=np.array([wind], dtype=np.float64), turbulence=turbulence)


def max_strain(model, positions: np.ndarray) -> float:
    edges, rest = model.stretch_constraints()
    lengths = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1)
    return float(np.max(np.abs(lengths / rest - 1.0)))


def time_grid(size: int, device: str, frames: int) -> dict:
    still = build_scene("hanging", size, 0, 10, 1)
    solvers = {}
    for name, scene in (("still", still), ("drag", windy(still)), ("lift", windy(still, lift=LIFT)),
                        ("eddies", windy(still, turbulence=EDDIES))):
        model = build_model(scene)
        solvers[name] = (model, Solver(model, frame_dt=1.0 / 24.0, substeps=10, device=device))
    times = {name: [] for name in solvers}
    for _ in range(2):
        for name, (_, solver) in solvers.items():
            times[name].append(graph_ms_per_frame(solver, frames))
    row = {"size": size, "points": size * size}
    for name, (model, solver) in solvers.items():
        row[f"{name}_ms"] = times[name]
        row[f"{name}_bytes_per_point"] = _device_bytes(solver) / model.particle_count
        row[f"{name}_max_strain"] = max_strain(model, solver.positions())
    if solvers["drag"][1].device.is_cuda:
        row["air_kernel_ms"] = air_kernel_ms(solvers["drag"][1], frames=10)
        row["eddies_kernel_ms"] = air_kernel_ms(solvers["eddies"][1], frames=10)
    row["drag_ratio"] = min(times["drag"]) / min(times["still"])
    row["lift_ratio"] = min(times["lift"]) / min(times["still"])
    row["eddies_ratio"] = min(times["eddies"]) / min(times["still"])
    return row


def air_kernel_ms(solver, frames: int) -> dict:
    """Each of the air's kernels (``kernels.air``): its device time a frame [ms], summed over a
    frame's substeps and averaged over ``frames`` frames launched eagerly."""
    wp = solver.wp
    names = ("area_vectors", "chunk_areas", "patch_normals", "drag_in_air")
    with solver.launching_eagerly():
        solver.step_frame()  # warm-up
        wp.synchronize_device(solver.device)
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        for _ in range(frames):
            solver.step_frame()
        results = wp.timing_end()
    totals = {}
    for result in results:
        name = next((key for key in names if key in result.name), None)
        if name is not None:
            totals[name] = totals.get(name, 0.0) + result.elapsed / frames
    return totals


def falling_sheet(device: str, size: int = 32, drag: float = 1.0) -> dict:
    """A free horizontal sheet (the bench grid's, 0.2 kg/m^2, no damping) falling 2 s in still air."""
    scene = build_scene("hanging", size, 0, 10, 1)
    cloth = dataclasses.replace(scene.cloths[0], pinned_points=np.zeros(0, dtype=np.int32), damping=0.0,
                                drag=drag)
    scene = dataclasses.replace(scene, cloths=[cloth])
    model = build_model(scene)
    solver = Solver(model, frame_dt=1.0 / 24.0, substeps=10, device=device)
    heights = []
    for _ in range(48):
        solver.step_frame()
        heights.append(float(solver.positions()[:, 1].mean()))
    terminal = float(np.sqrt(2 * cloth.density * 9.81 / (AIR_DENSITY * drag)))
    speed = (heights[-2] - heights[-1]) * 24.0
    return {"terminal_m_s": terminal, "last_frame_speed_m_s": speed, "relative_error": speed / terminal - 1.0}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="64,256,1024")
    parser.add_argument("--device", default=None)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--out")
    args = parser.parse_args()
    rows = [time_grid(int(size), args.device, args.frames) for size in args.sizes.split(",")]
    fall = falling_sheet(args.device)
    print(f"| grid | still air ms/frame | drag 1 ms/frame | and lift {LIFT:g} ms/frame | drag and eddies "
          f"{EDDIES.intensity:g} ({EDDIES.eddy_size:g} m) ms/frame | ratios | B/point still, air | "
          "max strain still, drag, and lift, and eddies |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['size']}^2 | " + " | ".join(" / ".join(f"{t:.3f}" for t in row[f"{name}_ms"])
                                                 for name in ("still", "drag", "lift", "eddies"))
              + f" | {row['drag_ratio']:.3f}, {row['lift_ratio']:.3f}, {row['eddies_ratio']:.3f} | "
              f"{row['still_bytes_per_point']:.0f}, {row['drag_bytes_per_point']:.0f} | "
              + ", ".join(f"{100 * row[f'{name}_max_strain']:.2f}%" for name in ("still", "drag", "lift", "eddies"))
              + " |")
    for row in rows:
        for key, label in (("air_kernel_ms", "drag"), ("eddies_kernel_ms", "drag and eddies")):
            if key in row:
                print(f"{row['size']}^2, {label}, the air's kernels, ms a frame: "
                      + ", ".join(f"{name} {ms:.3f}" for name, ms in row[key].items()))
    print(f"falling sheet: {fall['last_frame_speed_m_s']:.5f} m/s after 2 s against the terminal "
          f"{fall['terminal_m_s']:.5f} m/s ({100 * fall['relative_error']:+.3f}%)")
    if args.out:
        with open(args.out, "w") as handle:
            json.dump({"grids": rows, "falling_sheet": fall}, handle, indent=1)


if __name__ == "__main__":
    main()
