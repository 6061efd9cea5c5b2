"""Seam stitches: points of cloth (cloth:weldCoincidentPoints) that lie at one position but share
no face, as an export that splits points at UV seams or garment panels exported one prim a
panel leave them, held together by zero-length distance constraints."""

from __future__ import annotations

import numpy as np

from .mesh_topology import boundary_sides

# Points this close (a fraction of the welded cloths' median edge) count as one position: the
# panels' own transforms, baked into world space, leave seam points a few float64 steps apart.
WELD_TOLERANCE_EDGES = 1e-3


def boundary_points(triangles: np.ndarray) -> np.ndarray:
    """The points (sorted indices) on a mesh's boundary edges: where an unwelded seam or a
    panel's edge lies."""
    sides = boundary_sides(triangles)
    if not len(sides):
        return np.zeros(0, dtype=np.int64)
    triangle, corner = sides // 3, sides % 3
    return np.unique(np.concatenate([triangles[triangle, corner], triangles[triangle, (corner + 1) % 3]]))


def seam_stitches(points: np.ndarray, candidates: np.ndarray, tolerance: float,
                  connected: set[tuple[int, int]] = frozenset()) -> np.ndarray:
    """(s, 2) pairs of ``candidates`` (indices into ``points`` (n, 3) [m]) no further apart than
    ``tolerance`` [m], each group of such points stitched to its first (lowest index) member; no
    pair in ``connected`` (sorted (i, j) tuples: an edge of the mesh already joins them)."""
    if len(candidates) < 2 or tolerance <= 0.0:
        return np.zeros((0, 2), dtype=np.int64)
    candidates = np.unique(candidates)
    cells = np.floor(points[candidates] / tolerance).astype(np.int64)
    by_cell: dict[tuple, list[int]] = {}
    for index, cell in zip(candidates.tolist(), map(tuple, cells.tolist())):
        by_cell.setdefault(cell, []).append(index)
    neighbours = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]
    first_of = {}
    for index, cell in zip(candidates.tolist(), map(tuple, cells.tolist())):
        nearby = [other for dx, dy, dz in neighbours
                  for other in by_cell.get((cell[0] + dx, cell[1] + dy, cell[2] + dz), ())
                  if other < index and np.linalg.norm(points[other] - points[index]) <= tolerance]
        if nearby:
            first = min(first_of.get(other, other) for other in nearby)
            first_of[index] = first
    pairs = [(first, index) for index, first in first_of.items() if (first, index) not in connected]
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def median_edge(points: np.ndarray, triangles: np.ndarray) -> float:
    """The median length of a mesh's triangle sides [m] (each inner edge counted twice; 0 for none)."""
    if not len(triangles):
        return 0.0
    sides = points[triangles] - points[np.roll(triangles, -1, axis=1)]
    return float(np.median(np.linalg.norm(sides, axis=2)))


def boundary_coincidences(cloths, chosen: list[int], edges: list[np.ndarray] | None = None):
    """Where the ``chosen`` cloths' (indices into ``cloths``) boundary points lie at one place
    (``seam_stitches``, within WELD_TOLERANCE_EDGES of the chosen cloths' shortest median edge),
    each stitched to the first at its place; with ``edges`` (each cloth's (e, 2) edges, by
    index into ``cloths``), not two points an edge of their cloth already joins. Returns (pairs
    (s, 2) as indices into all the cloths' points in order, each pair's cloths (s, 2), each
    chosen cloth's boundary points by cloth index)."""
    offsets = np.concatenate([[0], np.cumsum([len(c.points) for c in cloths])]).astype(np.int64)
    boundaries = {k: boundary_points(cloths[k].triangles) for k in chosen}
    connected = set()
    for k, ends in boundaries.items() if edges is not None else ():
        along = edges[k][np.isin(edges[k][:, 0], ends) & np.isin(edges[k][:, 1], ends)] + offsets[k]
        connected.update(map(tuple, np.sort(along, axis=1).tolist()))
    tolerance = WELD_TOLERANCE_EDGES * min(median_edge(cloths[k].points, cloths[k].triangles) for k in chosen)
    candidates = np.concatenate([ends + offsets[k] for k, ends in boundaries.items()])
    pairs = seam_stitches(np.concatenate([c.points for c in cloths]), candidates, tolerance, connected)
    return pairs, np.searchsorted(offsets, pairs, side="right") - 1, boundaries


def cloths_meeting_unstitched(cloths) -> list[tuple[str, str, int]]:
    """(path, other path, points) for each pair of cloth prims whose boundary points lie on each
    other's (``boundary_coincidences``) without cloth:weldCoincidentPoints on both: panels
    exported one prim each that come apart where they should be sewn. Not where the two share
    the whole boundary of either (a cloth laid exactly on another, a duplicate): no seam."""
    if len(cloths) < 2:
        return []
    _, owners, boundaries = boundary_coincidences(cloths, list(range(len(cloths))))
    counts: dict[tuple[int, int], int] = {}
    for a, b in owners.tolist():
        if a != b and not (cloths[a].weld_coincident and cloths[b].weld_coincident):
            counts[(a, b)] = counts.get((a, b), 0) + 1
    return [(cloths[a].path, cloths[b].path, count) for (a, b), count in sorted(counts.items())
            if count < min(len(boundaries[a]), len(boundaries[b]))]
