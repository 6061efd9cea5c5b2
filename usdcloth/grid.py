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
