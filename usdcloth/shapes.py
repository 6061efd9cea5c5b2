"""Rectangular quad grids: the cloth of the samples, tests and benchmarks."""

from __future__ import annotations

import numpy as np


def quad_grid(columns: int, rows: int, width: float, height: float):
    """A (columns x rows)-point grid of quads in the local XY plane, centred on the origin.

    Returns (points (n, 3) float64, faceVertexCounts (f,), faceVertexIndices (4f,)),
    in the units of ``width`` and ``height``; point index = row * columns + column,
    row 0 at y = -height / 2, faces counter-clockwise seen from +Z.
    """
    u, v = np.meshgrid(np.linspace(-width / 2, width / 2, columns), np.linspace(-height / 2, height / 2, rows))
    points = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], axis=1)
    corner = (np.arange(rows - 1)[:, None] * columns + np.arange(columns - 1)[None, :]).ravel()
    quads = np.stack([corner, corner + 1, corner + columns + 1, corner + columns], axis=1)
    return points, np.full(len(quads), 4, dtype=np.int64), quads.ravel()


def box_mesh(half=(0.5, 0.5, 0.5)):
    """A closed box centred on the origin with half extents ``half``: 8 points and 6
    outward-facing quads -> (points, faceVertexCounts, faceVertexIndices)."""
    points = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=float)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return points * np.asarray(half, dtype=float), np.full(6, 4, dtype=np.int64), np.array(quads).ravel()


def lumpy_sphere(segments: int, rings: int, radius: float, bumpiness: float = 0.1):
    """A closed, outward-wound UV sphere whose radius varies smoothly with direction
    (a rock-like collider): 2 * segments * (rings - 1) triangles.

    Returns (points (n, 3), faceVertexCounts, faceVertexIndices) with triangles at
    the poles and quads between; the seam shares its points, so every edge has
    two faces.
    """
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]  # ring latitudes, poles apart
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    directions = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], axis=-1).reshape(-1, 3)
    directions = np.vstack([[0.0, 1.0, 0.0], directions, [0.0, -1.0, 0.0]])
    x, y, z = directions.T
    lumps = np.sin(3 * x + 1.0) * np.cos(2 * z) + 0.5 * np.sin(5 * y + 2 * x)
    points = directions * (radius * (1.0 + bumpiness * lumps))[:, None]
    ring = lambda j, i: 1 + j * segments + i % segments  # noqa: E731  (point of ring j, segment i)
    bottom = len(points) - 1
    faces = [[0, ring(0, i + 1), ring(0, i)] for i in range(segments)]
    faces += [[ring(j, i), ring(j, i + 1), ring(j + 1, i + 1), ring(j + 1, i)]
              for j in range(rings - 2) for i in range(segments)]
    faces += [[bottom, ring(rings - 2, i), ring(rings - 2, i + 1)] for i in range(segments)]
    counts = np.array([len(f) for f in faces], dtype=np.int64)
    return points, counts, np.concatenate(faces).astype(np.int64)
