"""Which part of the air's drag the passes fail to hold on fine cloth: the hanging grid
(``usdcloth bench``'s) in a 3 m/s wind face-on to where it hangs, 10 x 1, max and 99th-percentile
edge strain over the run, with the drag's size taken four ways (each along the flow, C_D 1):

- ``projected``: a point's faces seen along the flow, sum |c . u^| (as Warp's warp.sim sizes a
  triangle's drag);
- ``mean-normal``: the point's area seen along the flow through its faces' mean normal, |(sum c) . u^|;
- ``area``: the point's area whatever the flow's direction, |sum c| (no dependence on the normals'
  tilt against the flow);
- ``rest``: the point's rest area, |sum c| at the start (no dependence on the cloth's shape at all).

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
from usdcloth.model import build_model
from usdcloth.solver import Solver


@wp.kernel
def drag_by_area(point_face_start: wp.array(dtype=int), point_faces: wp.array(dtype=wp.vec2i),
                 particle_air: wp.array(dtype=wp.vec2), particle_inv_mass: wp.array(dtype=float),
                 particle_position: wp.array(dtype=wp.vec3), wind: wp.array(dtype=wp.vec3), substep: int,
                 gravity: wp.vec3, dt: float, particle_velocity: wp.array(dtype=wp.vec3)):
    """``kernels.air.drag_in_air`` with the drag's size from |sum c| instead of sum |c . u^| (no lift)."""
    tid = wp.tid()
    inv_mass = particle_inv_mass[tid]
    start = point_face_start[tid]
    end = point_face_start[tid + 1]
    if inv_mass == 0.0 or start == end:
        return
    relative = particle_velocity[tid] + 0.5 * dt * gravity - wind[substep]
    if wp.length_sq(relative) == 0.0:
        return
    corner = particle_position[tid]
    summed = wp.vec3(0.0)
    for k in range(start, end):
        others = point_faces[k]
        summed += wp.cross(particle_position[others[0]] - corner, particle_position[others[1]] - corner)
    particle_velocity[tid] = particle_velocity[tid] + air.through_air(
        relative, wp.length(summed), wp.vec3(0.0), particle_air[tid][0], 0.0, inv_mass, dt) - relative


@wp.kernel
def drag_by_mean_normal(point_face_start: wp.array(dtype=int), point_faces: wp.array(dtype=wp.vec2i),
                        particle_air: wp.array(dtype=wp.vec2), particle_inv_mass: wp.array(dtype=float),
                        particle_position: wp.array(dtype=wp.vec3), wind: wp.array(dtype=wp.vec3), substep: int,
                        gravity: wp.vec3, dt: float, particle_velocity: wp.array(dtype=wp.vec3)):
    """``kernels.air.drag_in_air`` with the drag's size from |(sum c) . u^|, the point's area seen along the
    flow through the mean normal of its faces (no lift)."""
    tid = wp.tid()
    inv_mass = particle_inv_mass[tid]
    start = point_face_start[tid]
    end = point_face_start[tid + 1]
    if inv_mass == 0.0 or start == end:
        return
    relative = particle_velocity[tid] + 0.5 * dt * gravity - wind[substep]
    if wp.length_sq(relative) == 0.0:
        return
    corner = particle_position[tid]
    summed = wp.vec3(0.0)
    for k in range(start, end):
        others = point_faces[k]
        summed += wp.cross(particle_position[others[0]] - corner, particle_position[others[1]] - corner)
    particle_velocity[tid] = particle_velocity[tid] + air.through_air(
        relative, wp.abs(wp.dot(summed, wp.normalize(relative))), wp.vec3(0.0), particle_air[tid][0], 0.0,
        inv_mass, dt) - relative


@wp.kernel
def drag_by_projected_area(point_face_start: wp.array(dtype=int), point_faces: wp.array(dtype=wp.vec2i),
                           particle_air: wp.array(dtype=wp.vec2), particle_inv_mass: wp.array(dtype=float),
                           particle_position: wp.array(dtype=wp.vec3), wind: wp.array(dtype=wp.vec3),
                           substep: int, gravity: wp.vec3, dt: float, particle_velocity: wp.array(dtype=wp.vec3)):
    """The drag's size from sum |c . u^|, each face seen along the flow (as warp.sim's; no lift)."""
    tid = wp.tid()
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
    projected = float(0.0)
    for k in range(start, end):
        others = point_faces[k]
        projected += wp.abs(wp.dot(wp.cross(particle_position[others[0]] - corner,
                                            particle_position[others[1]] - corner), direction))
    particle_velocity[tid] = particle_velocity[tid] + air.through_air(
        relative, projected, wp.vec3(0.0), particle_air[tid][0], 0.0, inv_mass, dt) - relative


@wp.kernel
def drag_by_rest_area(point_face_start: wp.array(dtype=int), point_faces: wp.array(dtype=wp.vec2i),
                      particle_air: wp.array(dtype=wp.vec2), particle_inv_mass: wp.array(dtype=float),
                      particle_position: wp.array(dtype=wp.vec3), wind: wp.array(dtype=wp.vec3), substep: int,
                      gravity: wp.vec3, dt: float, particle_velocity: wp.array(dtype=wp.vec3)):
    """``kernels.air.drag_in_air`` with the drag's size from the rest area, read from ``particle_air[i][1]``
    (twice the point's rest area sum |c| there; no lift)."""
    tid = wp.tid()
    inv_mass = particle_inv_mass[tid]
    if inv_mass == 0.0 or point_face_start[tid] == point_face_start[tid + 1]:
        return
    relative = particle_velocity[tid] + 0.5 * dt * gravity - wind[substep]
    if wp.length_sq(relative) == 0.0:
        return
    particle_velocity[tid] = particle_velocity[tid] + air.through_air(
        relative, particle_air[tid][1], wp.vec3(0.0), particle_air[tid][0], 0.0, inv_mass, dt) - relative


def run(size: int, variant: str, frames: int, device: str) -> dict:
    model = build_model(windy(build_scene("hanging", size, 0, 10, 1)))
    solver = Solver(model, frame_dt=1.0 / 24.0, substeps=10, device=device, use_graph=False)
    kernel = {"projected": drag_by_projected_area, "mean-normal": drag_by_mean_normal, "area": drag_by_area,
              "rest": drag_by_rest_area}[variant]
    if variant == "rest":  # the rest area, where the lift's coefficient would be
        x, faces = model.particle_position, model.air_triangles
        twice = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])  # the same from each corner
        summed = np.zeros((model.particle_count, 3))
        for corner in range(3):
            np.add.at(summed, faces[:, corner], twice)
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
