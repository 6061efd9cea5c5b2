"""Which part of the air's drag the passes fail to hold on fine cloth: the hanging grid
(``usdcloth bench``'s) in a 3 m/s wind face-on to where it hangs, 10 x 1, max and 99th-percentile
edge strain over the run, with the drag's size taken five ways (each along the flow, C_D 1):

- ``projected``: a point's faces seen along the flow, sum |c . u^| (as Warp's warp.sim sizes a
  triangle's drag);
- ``mean-normal``: the point's area seen along the flow through its faces' mean normal, |(sum c) . u^|;
- ``area``: the point's area whatever the flow's direction, |sum c| (no dependence on the normals'
  tilt against the flow);
- ``rest``: the point's rest area, |sum c| at the start (no dependence on the cloth's shape at all);
- ``patches``: the solver's own (``kernels.air``): the point's area seen along the flow through its
  patch's normal, |sum c| |N . u^|.

    python benchmarks/air_variants.py --sizes 256,1024 --device cuda
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

import usdcloth.kernels.air as air
from air_cost import windy
from air_hold import strains
from usdcloth.bench import build_scene
from usdcloth.model import build_model, cross_rows
from usdcloth.solver import Solver


PROJECTED, MEAN_NORMAL, AREA, REST = 0, 1, 2, 3


@wp.func
def sized_drag(tid: int, size_kind: int, point_face_start: wp.array(dtype=int),
               point_faces: wp.array(dtype=wp.vec2i), particle_air: wp.array(dtype=wp.vec2),
               particle_inv_mass: wp.array(dtype=float), particle_position: wp.array(dtype=wp.vec3),
               wind: wp.array(dtype=wp.vec3), substep: int, gravity: wp.vec3, dt: float,
               particle_velocity: wp.array(dtype=wp.vec3)):
    """``kernels.air.drag_in_air``'s drag (no lift) with its size P taken as ``size_kind`` says:
    PROJECTED sum |c . u^|, MEAN_NORMAL |(sum c) . u^|, AREA |sum c|, REST ``particle_air[i][1]``."""
    inv_mass = particle_inv_mass[tid]
    start = point_face_start[tid]
    end = point_face_start[tid + 1]
    if inv_mass == 0.0 or start == end:
        return
    relative = particle_velocity[tid] + 0.5 * dt * gravity - wind[substep]
    if wp.length_sq(relative) == 0.0:
        return
    direction = wp.normalize(relative)
    corner = particle_position[tid]
    summed = wp.vec3(0.0)
    projected = float(0.0)
    for k in range(start, end):
        others = point_faces[k]
        area = wp.cross(particle_position[others[0]] - corner, particle_position[others[1]] - corner)
        summed += area
        projected += wp.abs(wp.dot(area, direction))
    size = projected
    if size_kind == MEAN_NORMAL:
        size = wp.abs(wp.dot(summed, direction))
    elif size_kind == AREA:
        size = wp.length(summed)
    elif size_kind == REST:
        size = particle_air[tid][1]
    particle_velocity[tid] = particle_velocity[tid] + air.through_air(
        relative, size, wp.vec3(0.0), particle_air[tid][0], 0.0, inv_mass, dt) - relative


def sized_drag_kernel(size_kind: int):
    """A kernel of ``kernels.air.drag_in_air``'s inputs (the patches' unused) running ``sized_drag``."""

    def kernel(point_face_start: wp.array(dtype=int), point_faces: wp.array(dtype=wp.vec2i),
               particle_patch: wp.array(dtype=int), patch_normal: wp.array(dtype=wp.vec3),
               particle_area: wp.array(dtype=wp.vec3), particle_air: wp.array(dtype=wp.vec2),
               particle_inv_mass: wp.array(dtype=float), particle_position: wp.array(dtype=wp.vec3),
               wind: wp.array(dtype=wp.vec3), substep: int, gravity: wp.vec3, dt: float,
               particle_velocity: wp.array(dtype=wp.vec3)):
        sized_drag(wp.tid(), size_kind, point_face_start, point_faces, particle_air, particle_inv_mass,
                   particle_position, wind, substep, gravity, dt, particle_velocity)

    return wp.Kernel(kernel, key=f"sized_drag_{size_kind}")


def run(size: int, variant: str, frames: int, device: str) -> dict:
    model = build_model(windy(build_scene("hanging", size, 0, 10, 1)))
    solver = Solver(model, frame_dt=1.0 / 24.0, substeps=10, device=device, use_graph=False)
    kinds = {"projected": PROJECTED, "mean-normal": MEAN_NORMAL, "area": AREA, "rest": REST}
    kernel = air.drag_in_air if variant == "patches" else sized_drag_kernel(kinds[variant])
    if variant == "rest":  # the rest area, where the lift's coefficient would be
        x, faces = model.particle_position, model.air_triangles
        twice = np.repeat(cross_rows(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]), 3, axis=0)
        summed = np.stack([np.bincount(faces.reshape(-1), weights=twice[:, k], minlength=model.particle_count)
                           for k in range(3)], axis=1)
        rest = np.linalg.norm(summed, axis=1)
        table = np.stack([model.particle_air[:, 0], rest], axis=1).astype(np.float32)
        solver.particle_air = wp.array(table, dtype=wp.vec2, device=solver.device)
    original = air.drag_in_air
    air.drag_in_air = kernel
    try:
        trace = []
        for frame in range(1, frames + 1):
            solver.step_frame()
            if frame % 12 == 0:
                trace.append(strains(model, solver.positions()))
    finally:
        air.drag_in_air = original
    return {"size": size, "variant": variant, "max": max(m for m, _ in trace), "p99": max(p for _, p in trace),
            "trace": trace}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256")
    parser.add_argument("--variants", default="projected,mean-normal,area,rest")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--device", default=None)
    parser.add_argument("--out")
    args = parser.parse_args()
    rows = []
    print("| grid | drag's size | max strain over the run | largest p99 |")
    print("| --- | --- | ---: | ---: |")
    for size in map(int, args.sizes.split(",")):
        for variant in args.variants.split(","):
            row = run(size, variant, args.frames, args.device)
            rows.append(row)
            print(f"| {size}^2 | {variant} | {100 * row['max']:.2f}% | {100 * row['p99']:.2f}% |", flush=True)
    if args.out:
        with open(args.out, "w") as handle:
            json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
