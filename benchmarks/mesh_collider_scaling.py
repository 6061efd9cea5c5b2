"""Mesh-collider cost against collider size: 100 to 100k triangles.

4096 cloth points (a 64 x 64 cloth's worth) lie 0 to 2 cm off a closed
rock-like mesh (so every query does real work), and
the mesh-collision pass alone is timed for lumpy spheres of about 100, 1k, 10k
and 100k triangles. Prints ns per cloth point per pass and the ratio to the
100-triangle mesh; the BVH keeps that ratio small (about logarithmic).

    python benchmarks/mesh_collider_scaling.py [--device cpu|cuda] [--passes N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from usdcloth.model import particle_model
from usdcloth.polygons import triangulate
from usdcloth.scene import Collider, ColliderShape
from usdcloth.shapes import lumpy_sphere, quad_grid
from usdcloth.solver import Solver

# (segments, rings) -> 2 * segments * (rings - 1) triangles
SIZES = [(10, 6), (32, 16), (100, 51), (320, 157)]


def cloth_near(points: np.ndarray, triangles: np.ndarray, count: int, rng) -> np.ndarray:
    """``count`` points 0 to 2 cm off the mesh's upper half along face normals (area-weighted
    random surface points), so every mesh size sees the same distances."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    normals = np.cross(b - a, c - a)
    areas = 0.5 * np.linalg.norm(normals, axis=1)
    upper = np.flatnonzero((a + b + c)[:, 1] > 0.0)
    chosen = rng.choice(upper, count, p=areas[upper] / areas[upper].sum())
    u, v = rng.uniform(0, 1, (2, count))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    surface = a[chosen] + (b[chosen] - a[chosen]) * u[:, None] + (c[chosen] - a[chosen]) * v[:, None]
    unit = normals[chosen] / np.linalg.norm(normals[chosen], axis=1, keepdims=True)
    return surface + unit * rng.uniform(0.0, 0.02, (count, 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--passes", type=int, default=20)
    parser.add_argument("--json")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    cloth_points = len(quad_grid(64, 64, 1.0, 1.0)[0])
    rows = []
    for segments, rings in SIZES:
        points, counts, indices = lumpy_sphere(segments, rings, 0.5, bumpiness=0.1)
        triangles = triangulate(counts, indices)
        rock = Collider("/Rock", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5,
                        mesh_points=points, mesh_triangles=triangles)
        model = particle_model(cloth_near(points, triangles, cloth_points, rng), masses=np.full(cloth_points, 1e-4),
                               gravity=(0, -9.81, 0), colliders=[rock])
        solver = Solver(model, frame_dt=1 / 24, substeps=1, device=args.device, use_graph=False)
        solver.step_frame()  # compile and warm up; the first frame also checks for points starting inside
        solver.step_frame()
        colliders, state, arrays = solver.colliders, solver.state, solver.device_model
        solver.wp.synchronize_device(solver.device)
        started = time.perf_counter()
        for _ in range(args.passes):
            colliders.collide(0, arrays, state)
        solver.wp.synchronize_device(solver.device)
        seconds = (time.perf_counter() - started) / args.passes
        rows.append({"triangles": len(triangles), "cloth_points": cloth_points,
                     "ns_per_point": 1e9 * seconds / cloth_points})
    base = rows[0]["ns_per_point"]
    print(f"mesh collision pass, {cloth_points} cloth points near the surface, device {args.device}")
    print("| collider triangles | ns per cloth point | x the 100-triangle cost |")
    print("| ---: | ---: | ---: |")
    for row in rows:
        row["ratio"] = row["ns_per_point"] / base
        print(f"| {row['triangles']:,} | {row['ns_per_point']:.0f} | {row['ratio']:.2f} |")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
