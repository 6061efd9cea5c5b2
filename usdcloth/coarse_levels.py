"""Coarse stretch limits for cloth that no pin holds (drapes, tablecloths).

A pinned cloth gets its long-range attachments from the shortest-path tree to
its pins (``model.long_range_pairs``). A cloth held only by contact has no such
tree, and Gauss-Seidel carries its hanging weight one edge per pass, so its
strain grows with the square of the resolution. Here, as in Müller 2008
("Hierarchical Position Based Dynamics"), coarser and coarser point sets stand
in for the cloth: level k keeps one representative point per cube of side
2^k times the median edge length (a grid's side, not its diagonal), and joins representatives of neighbouring
cubes by a unilateral constraint |x_a - x_b| <= L_ab. Solved coarse to fine
before the mesh's own constraints, they cut a long stretch down in few passes.

L_ab must never hold back a cloth that is not stretched, so it is the
geodesic distance between a and b on the rest surface. It is known exactly
where the rest chord between them lies on the surface (a flat stretch of
cloth): then L_ab = |X_a - X_b|. A pair is kept only when points along the
chord (at most half an edge apart) all lie on the rest mesh, within 1% of
the chord's length (a chord that dips that far below a curved surface is
shorter than the geodesic by at most 0.03%), and the triangles they lie on
touch one after another (so the chord does not jump a cut or a hole).
Elsewhere (curved rest shapes, across slits) no coarse constraint is made.

A level's constraints move only its representatives. As in Müller's hierarchy,
the moves are then carried down (prolongated): after level k's colours, each
representative of level k - 1 that level k does not hold (and after level 1,
every other point) is set to its position at the levels' start plus the
trilinear interpolation, in rest space, of the displacements since the start
of the representatives of the 8 cubes around it (``prolongation_tables``).
Without it, the representatives' neighbours pull them back and the cloth
keeps the stretch (sphere drape 256^2, 10 x 1: mean strain 22.7% -> 1.43%).
"""

from __future__ import annotations

import numpy as np

# Neighbouring cubes: half of the 26 offsets, so each pair is made once.
_OFFSETS = np.array([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1),
                     (0, 1, 1), (0, 1, -1), (1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1)], dtype=np.int64)
CHORD_TOLERANCE = 0.01  # of the chord's length


def cube_keys(cells: np.ndarray) -> np.ndarray:
    """One int64 per integer cube coordinate (each coordinate in [-2^20, 2^20))."""
    shifted = cells + (1 << 20)
    return (shifted[:, 0] << 42) | (shifted[:, 1] << 21) | shifted[:, 2]


def cube_coordinates(points: np.ndarray, spacing: float) -> np.ndarray:
    """Each point's place in cubes of side ``spacing`` [m] from the points' lower corner (n, 3)."""
    return (points - points.min(axis=0)) / spacing


def representatives(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """One point per occupied cube of side ``spacing`` [m] (the one nearest its
    centre). Returns (point indices, their integer cube coordinates (r, 3))."""
    place = cube_coordinates(points, spacing)
    cells = np.floor(place).astype(np.int64)
    off_centre = np.linalg.norm(place - (cells + 0.5), axis=1)
    keys = cube_keys(cells)
    order = np.lexsort((off_centre, keys))  # by cube, nearest the centre first
    first = np.ones(len(order), dtype=bool)
    first[1:] = keys[order][1:] != keys[order][:-1]
    chosen = order[first]
    return chosen, cells[chosen]


def _find_cubes(cells: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """For each cube of ``wanted`` (w, 3), its row in ``cells`` (c, 3), or -1 where none."""
    keys = cube_keys(cells)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    wanted_keys = cube_keys(wanted)
    at = np.minimum(np.searchsorted(sorted_keys, wanted_keys), len(sorted_keys) - 1)
    return np.where(sorted_keys[at] == wanted_keys, order[at], -1)


def neighbour_pairs(chosen: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Pairs (p, 2) of representatives in cubes that share a face, edge or corner."""
    pairs = []
    for offset in _OFFSETS:
        row = _find_cubes(cells, cells + offset)
        found = row >= 0
        pairs.append(np.stack([chosen[found], chosen[row[found]]], axis=1))
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=np.int64)


def chords_on_surface(mesh, rest_position, pairs: np.ndarray, step: float) -> np.ndarray:
    """For each pair (a, b), True when the rest chord X_a -> X_b lies on the mesh
    (a ``wp.Mesh`` of the rest shape; ``rest_position`` its points on the CPU):
    samples at most ``step`` [m] apart within CHORD_TOLERANCE of the chord's
    length from the surface, consecutive samples' nearest triangles sharing a point."""
    if len(pairs) == 0:
        return np.zeros(0, dtype=bool)
    from .kernels import coarse_levels as kernels
    from .warp_runtime import init_warp

    wp = init_warp()
    on_surface = wp.zeros(len(pairs), dtype=wp.int32, device="cpu")
    wp.launch(kernels.chord_on_surface, dim=len(pairs), device="cpu",
              inputs=[mesh.id, rest_position, wp.array(pairs.astype(np.int32), dtype=wp.vec2i, device="cpu"),
                      float(step), CHORD_TOLERANCE],
              outputs=[on_surface])
    return on_surface.numpy().astype(bool)


def _hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2D points, counter-clockwise, collinear points dropped (monotone chain)."""
    ordered = sorted(set(map(tuple, points.tolist())))
    if len(ordered) < 3:
        return np.array(ordered)

    def half(sequence):
        chain = []
        for p in sequence:
            while len(chain) >= 2 and ((chain[-1][0] - chain[-2][0]) * (p[1] - chain[-2][1])
                                       - (chain[-1][1] - chain[-2][1]) * (p[0] - chain[-2][0])) <= 0.0:
                chain.pop()
            chain.append(p)
        return chain[:-1]

    return np.array(half(ordered) + half(ordered[::-1]))


def covers_its_convex_hull(points: np.ndarray, triangles: np.ndarray) -> bool:
    """True for a flat rest mesh in one piece that covers its convex hull once (no
    hole, notch, slit or overlap): then every chord between two of its points lies
    on it. Flat: all points within 1e-6 of the extent from one plane; covering:
    triangle area = hull area (to 1e-6) and every boundary edge on the hull."""
    centred = points - points.mean(axis=0)
    extent = float(np.ptp(points, axis=0).max())
    if extent == 0.0 or len(triangles) == 0:
        return False
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    if np.abs(centred @ axes[2]).max() > 1e-6 * extent:
        return False
    flat = centred @ axes[:2].T
    a, b, c = (flat[triangles[:, k]] for k in range(3))
    area = 0.5 * np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]).sum()
    lo = np.minimum(triangles, np.roll(triangles, -1, axis=1)).reshape(-1).astype(np.int64)
    hi = np.maximum(triangles, np.roll(triangles, -1, axis=1)).reshape(-1).astype(np.int64)
    keys, counts = np.unique(lo * len(points) + hi, return_counts=True)
    boundary = np.stack([keys // len(points), keys % len(points)], axis=1)[counts == 1]
    hull = _hull_2d(flat[np.unique(boundary)])
    if len(hull) < 3:
        return False
    start, end = hull, np.roll(hull, -1, axis=0)
    hull_area = 0.5 * np.abs((start[:, 0] * end[:, 1] - end[:, 0] * start[:, 1]).sum())
    if abs(area - hull_area) > 1e-6 * hull_area:
        return False
    # Each boundary point's distance to the hull outline must be ~0.
    q = flat[np.unique(boundary)][:, None, :]
    edge = (end - start)[None]
    t = np.clip(((q - start[None]) * edge).sum(-1) / (edge * edge).sum(-1), 0.0, 1.0)
    gap = np.linalg.norm(q - (start[None] + t[..., None] * edge), axis=-1).min(axis=1)
    return bool(gap.max() <= 1e-6 * extent)


def _rest_mesh(points: np.ndarray, triangles: np.ndarray):
    """(wp.Mesh, its points) of the rest shape on the CPU, for surface queries."""
    from .warp_runtime import init_warp

    wp = init_warp()
    rest_position = wp.array(points.astype(np.float32), dtype=wp.vec3, device="cpu")
    indices = wp.array(triangles.astype(np.int32).reshape(-1), dtype=int, device="cpu")
    return wp.Mesh(points=rest_position, indices=indices), rest_position


def free_long_range_pairs(points: np.ndarray, triangles: np.ndarray, edge_length: float,
                          level_representatives: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coarse stretch limits of one cloth: for k = 1, 2, ... while a level has
    two or more representatives, pairs of representatives of neighbouring cubes
    of side 2^k ``edge_length`` [m] whose rest chord lies on the surface. Each level's
    ``representatives`` go into ``level_representatives[k]`` where given (for
    ``prolongation_tables``). Returns (pairs (m, 2), max lengths (m,) [m], levels (m,))."""
    rest_mesh = None if covers_its_convex_hull(points, triangles) else _rest_mesh(points, triangles)
    pairs, lengths, levels = [], [], []
    level = 1
    while True:
        chosen, cells = representatives(points, edge_length * 2.0 ** level)
        if level_representatives is not None:
            level_representatives[level] = (chosen, cells)
        if len(chosen) < 2:
            break
        candidates = neighbour_pairs(chosen, cells)
        if rest_mesh is not None:  # else every chord lies on the surface
            candidates = candidates[chords_on_surface(*rest_mesh, candidates, 0.5 * edge_length)]
        pairs.append(candidates)
        lengths.append(np.linalg.norm(points[candidates[:, 0]] - points[candidates[:, 1]], axis=1))
        levels.append(np.full(len(candidates), level))
        level += 1
    if not pairs:
        return np.zeros((0, 2), dtype=np.int32), np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.concatenate(pairs).astype(np.int32), np.concatenate(lengths), np.concatenate(levels)


def interpolation_weights(points: np.ndarray, spacing: float, targets: np.ndarray,
                          level_representatives=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trilinear weights, in rest space, of each target point over the representatives
    (``representatives(points, spacing)``, or ``level_representatives`` where already
    found) of the 8 cubes around it: with u the target's place in cube-centre
    coordinates, corner c = floor(u) + o (o in {0, 1}^3) weighs prod_a (o_a ? f_a :
    1 - f_a), f = u - floor(u); empty cubes drop out and the rest are scaled to sum to 1
    (its own cube weighs at least 1/8, so never all drop out). Returns (corner starts
    (t + 1,), corner representatives (c,), weights (c,)), the corners of target t at
    [starts[t], starts[t + 1])."""
    chosen, cells = level_representatives or representatives(points, spacing)
    place = cube_coordinates(points, spacing)[targets] - 0.5
    base = np.floor(place).astype(np.int64)
    fraction = place - base
    corner_rows, corner_weights = [], []
    for offset in np.ndindex(2, 2, 2):
        offset = np.array(offset)
        corner_rows.append(_find_cubes(cells, base + offset))
        corner_weights.append(np.prod(np.where(offset == 1, fraction, 1.0 - fraction), axis=1))
    rows, weights = np.stack(corner_rows, axis=1), np.stack(corner_weights, axis=1)
    weights = np.where(rows >= 0, weights, 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    kept = weights > 0.0
    starts = np.concatenate([[0], np.cumsum(kept.sum(axis=1))])
    return starts, chosen[rows[kept]], weights[kept]


def prolongation_tables(points: np.ndarray, edge_length: float, levels: int,
                        level_representatives: dict | None = None) -> list[tuple]:
    """Where each coarse level k = levels .. 1 of one cloth (cubes of side 2^k
    ``edge_length`` [m]) carries its displacements down: the representatives of level
    k - 1 that level k does not hold (after level 1: every point but level 1's), with
    their ``interpolation_weights`` over level k's representatives (taken from
    ``level_representatives`` where ``free_long_range_pairs`` found them). Returns, coarse
    to fine, one (level, targets, corner starts, corner representatives, weights) a level."""
    level_representatives = dict(level_representatives or {})
    for k in range(1, levels + 1):
        if k not in level_representatives:
            level_representatives[k] = representatives(points, edge_length * 2.0 ** k)
    tables = []
    for level in range(levels, 0, -1):
        below = np.zeros(len(points), dtype=bool)
        below[level_representatives[level - 1][0] if level > 1 else slice(None)] = True
        below[level_representatives[level][0]] = False
        targets = np.flatnonzero(below)
        tables.append((level, targets) + interpolation_weights(points, edge_length * 2.0 ** level, targets,
                                                               level_representatives[level]))
    return tables
