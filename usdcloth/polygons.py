"""A mesh's polygons as triangles: convex faces fanned, concave ones ear-clipped, and the faces
that repeat one before them (doubled geometry) found. Pure numpy on (points, faceVertexCounts,
faceVertexIndices), as USD authors them."""

from __future__ import annotations

import numpy as np

from .coincidence import first_at_each_position, first_of_repeats


def repeated_faces(points: np.ndarray, counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Which faces (counts.size,) bool lie on the same points as a face before them, in any order
    or winding, points at one position taken as one."""
    welded = first_at_each_position(points)[indices]
    repeated = np.zeros(counts.size, dtype=bool)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for size in np.unique(counts):  # faces of one size at a time, each its sorted corners
        faces = np.flatnonzero(counts == size)
        corners = np.sort(welded[starts[faces][:, None] + np.arange(size)], axis=1)
        repeated[faces] = first_of_repeats(corners) != np.arange(len(faces))
    return repeated


def triangulate(face_vertex_counts: np.ndarray, face_vertex_indices: np.ndarray,
                points: np.ndarray | None = None, cut: list | None = None) -> np.ndarray:
    """Triangulate polygons: face (v0, v1, ..., vk) -> (v0, vi, vi+1) for i = 1..k-1 (a fan).

    With ``points`` (n, 3), a face that is not convex (a corner turning against the face's
    normal) is cut otherwise, since a fan from a corner that does not see the whole face covers
    what lies outside it (an L-shaped top's notch): a quad along the diagonal from its reflex
    corner (all such quads at once: 20k in 0.08 s on this machine), a larger face by ear
    clipping (``ear_clipped``, about 50 us a face). Returns a (T, 3) int32 array,
    T = sum(count - 2), each face's triangles in its place and winding. ``cut``, a list: gets
    the number of concave faces cut so appended.
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64)
    indices = np.asarray(face_vertex_indices, dtype=np.int64)
    face_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris_per_face = counts - 2
    face_of_tri = np.repeat(np.arange(counts.size), tris_per_face)
    first_tri = np.concatenate([[0], np.cumsum(tris_per_face)[:-1]])
    corner = np.arange(face_of_tri.size) - first_tri[face_of_tri]
    base = face_start[face_of_tri]
    tris = np.stack([indices[base], indices[base + corner + 1], indices[base + corner + 2]], axis=1)
    if points is not None:
        concave = concave_faces(points, counts, indices)
        quads = np.flatnonzero(concave & (counts == 4))
        if quads.size:  # the common case at numpy speed: the diagonal from the reflex corner
            corners = indices[face_start[quads][:, None] + np.arange(4)]
            reflex = _reflex_corner(np.asarray(points, dtype=np.float64)[corners])
            turned = corners[np.arange(quads.size)[:, None], (reflex[:, None] + np.arange(4)) % 4]
            tris[first_tri[quads]] = turned[:, [0, 1, 2]]
            tris[first_tri[quads] + 1] = turned[:, [0, 2, 3]]
        for face in np.flatnonzero(concave & (counts > 4)):
            corners = indices[face_start[face]:face_start[face] + counts[face]]
            tris[first_tri[face]:first_tri[face] + tris_per_face[face]] = corners[ear_clipped(points[corners])]
        if cut is not None:
            cut.append(int(concave.sum()))
    return tris.astype(np.int32)


def _reflex_corner(corners: np.ndarray) -> np.ndarray:
    """For quads (Q, 4, 3) with a reflex corner, which corner turns most against the quad's
    normal (Q,): a simple quad has one, and both triangles of the diagonal from it lie inside."""
    return np.argmin(_corner_turns(corners)[0], axis=1)


def _corner_turns(corners: np.ndarray):
    """For polygons of k corners each (F, k, 3): how each corner turns along the polygon's Newell
    normal, (incoming x outgoing) . normal (F, k), negative at a reflex corner; and the squared
    lengths it is made of, |incoming|^2 |outgoing|^2 |normal|^2 (F, k), to judge round-off by."""
    incoming = corners - np.roll(corners, 1, axis=1)
    outgoing = np.roll(incoming, -1, axis=1)
    normals = newell_normals(corners)[:, None, :]
    turn = (_cross(incoming, outgoing) * normals).sum(axis=-1)
    scale = (incoming * incoming).sum(-1) * (outgoing * outgoing).sum(-1) * (normals * normals).sum(-1)
    return turn, scale


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis of two (..., 3) arrays, by components (3x faster than np.cross)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def newell_normals(corners: np.ndarray) -> np.ndarray:
    """Newell normals (F, 3) of F polygons of k corners each (F, k, 3): twice each one's area
    vector, the sum over its sides of p_i x p_i+1; exact for a planar polygon, the best-fit
    plane's for others."""
    return _cross(corners, np.roll(corners, -1, axis=1)).sum(axis=1)


_FACES_A_CHUNK = 8192  # faces a chunk in concave_faces


def concave_faces(points: np.ndarray, counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Which faces (counts.size,) bool have a corner that turns against the face's normal
    (a reflex corner) beyond round-off: the faces a fan may cover wrongly. Triangles never do."""
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    points = np.asarray(points, dtype=np.float64)
    concave = np.zeros(counts.size, dtype=bool)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for size in np.unique(counts[counts > 3]):  # faces of one size at a time, corners (F, size, 3)
        same_size = np.flatnonzero(counts == size)
        # In chunks that keep the temporaries in cache (1M quads: 2.4 -> 0.57 s on this machine).
        for faces in np.array_split(same_size, -(-same_size.size // _FACES_A_CHUNK)):
            turn, scale = _corner_turns(points[indices[starts[faces][:, None] + np.arange(size)]])
            # Reflex beyond round-off: turn < -1e-9 |incoming| |outgoing| |normal|, compared squared.
            concave[faces] = ((turn < 0) & (turn * turn > 1e-18 * scale)).any(axis=1)
    return concave


def ear_clipped(corners: np.ndarray) -> np.ndarray:
    """Triangles (k - 2, 3) of one polygon's k corners (k, 3), as indices into them, cut off as
    ears: a convex corner whose triangle holds no other corner, in the plane of the polygon's
    Newell normal, keeping its winding. A polygon with no ear left (self-crossing) fans the rest."""
    count = len(corners)
    normal = newell_normals(np.asarray(corners, dtype=np.float64)[None])[0]
    axis = int(np.argmax(np.abs(normal)))  # drop the normal's largest axis: a faithful 2D view
    flat = np.delete(corners, axis, axis=1)
    following = np.roll(flat, -1, axis=0)
    if (flat[:, 0] * following[:, 1] - flat[:, 1] * following[:, 0]).sum() < 0:
        flat = flat[:, ::-1]  # seen so that the winding runs counter-clockwise

    def turn(a, b, c):  # > 0 where a -> b -> c turns counter-clockwise
        return ((flat[b, 0] - flat[a, 0]) * (flat[c, 1] - flat[a, 1])
                - (flat[b, 1] - flat[a, 1]) * (flat[c, 0] - flat[a, 0]))

    after = [(k + 1) % count for k in range(count)]  # the polygon left, as a ring
    before = [(k - 1) % count for k in range(count)]
    reflex = {k for k in range(count) if turn(before[k], k, after[k]) <= 0}  # only these can lie in an ear
    triangles = []
    corner, left, misses = 0, count, 0
    while left > 3:
        a, c = before[corner], after[corner]
        ear = corner not in reflex and not any(
            turn(a, corner, p) >= 0 and turn(corner, c, p) >= 0 and turn(c, a, p) >= 0
            for p in reflex if p not in (a, c))
        if not ear:
            corner, misses = c, misses + 1
            if misses > left:  # no ear: a self-crossing or degenerate polygon; fan what is left
                break
            continue
        triangles.append((a, corner, c))
        after[a], before[c] = c, a
        left, misses = left - 1, 0
        for end in (a, c):  # a neighbour may have turned convex
            if end in reflex and turn(before[end], end, after[end]) > 0:
                reflex.discard(end)
        corner = c
    first = corner
    while after[after[first]] != first:  # the last triangle, or the fan of what no ear took
        triangles.append((first, after[first], after[after[first]]))
        after[first] = after[after[first]]
    return np.array(triangles, dtype=np.int64).reshape(-1, 3)
