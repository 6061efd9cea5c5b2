"""A mesh prim's geometry as the reader takes it: its points and triangles, validated, in
stage units and its own space; a Mesh's faces without its holes, a TetMesh's surface, a
collider's repeated faces left out, concave faces triangulated inside their outlines
(``polygons``). ``reader`` is the reader's per-prim reader (``reader._PrimReader``: ``prim``,
``time``, ``error``)."""

from __future__ import annotations

import numpy as np

from .polygons import repeated_faces, triangulate


def read_mesh_geometry(reader, drop_repeated_faces: bool = False, notes: list | None = None):
    """Return (points, triangles) in stage units and local space, validated: a Mesh's faces,
    or a TetMesh's surface (``_tet_surface``). With
    ``drop_repeated_faces`` (a collider), a face on the same points as one before it, coincident
    points taken as one (doubled geometry, a face made double-sided by a reversed copy), is left
    out: the surface is the same, and a reversed quad's fan takes the other diagonal, so its
    triangles would repeat none of the first's (``repeated_faces``). ``notes``, a list: gets what
    was done to the faces on the way, for ``inspect`` (holes left out, repeats dropped, concave
    faces cut)."""
    from pxr import UsdGeom

    notes = [] if notes is None else notes
    mesh = UsdGeom.Mesh(reader.prim)
    points = mesh.GetPointsAttr().Get(reader.time)
    if points is None or len(points) == 0:
        raise reader.error("mesh has no points", "points")
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise reader.error(f"point {bad[0]} is NaN or infinite ({bad.size} such points)", "points")
    if reader.prim.IsA(UsdGeom.TetMesh):
        counts, indices = _tet_surface(reader, len(points))
    else:
        counts, indices = _polygon_faces(reader, mesh, len(points), notes)
    if drop_repeated_faces:
        kept = ~repeated_faces(points, counts, indices)
        indices = indices[np.repeat(kept, counts)]
        counts = counts[kept]
        if not kept.all():
            notes.append(_count(int((~kept).sum()), "repeated face") + " left out")
    cut = []
    triangles = triangulate(counts, indices, points, cut)
    if cut and cut[0]:
        notes.append(_count(cut[0], "concave face") + f" triangulated inside {'its' if cut[0] == 1 else 'their'} "
                     f"outline{'' if cut[0] == 1 else 's'}")
    if mesh.GetOrientationAttr().Get(reader.time) == UsdGeom.Tokens.leftHanded:
        triangles = triangles[:, [0, 2, 1]]
    return points, triangles


def _tet_surface(reader, point_count: int):
    """(counts, indices) of a TetMesh's surface triangles: its ``surfaceFaceVertexIndices``, or,
    where none are authored, the faces USD finds on one tetrahedron only
    (``UsdGeom.TetMesh.ComputeSurfaceFaces``, wound outward for a right-handed mesh); an index
    out of range is an error naming the attribute it came from."""
    from pxr import UsdGeom

    tet_mesh = UsdGeom.TetMesh(reader.prim)
    faces, attribute = tet_mesh.GetSurfaceFaceVertexIndicesAttr().Get(reader.time), "surfaceFaceVertexIndices"
    if faces is None or len(faces) == 0:
        tets = tet_mesh.GetTetVertexIndicesAttr().Get(reader.time)
        if tets is None or len(tets) == 0:
            raise reader.error("tet mesh has no tetrahedra", "tetVertexIndices")
        attribute = "tetVertexIndices"
        _require_indices_in_range(reader, np.asarray(tets, dtype=np.int64).reshape(-1), point_count, attribute)
        faces = UsdGeom.TetMesh.ComputeSurfaceFaces(tet_mesh, reader.time)
    indices = np.asarray(faces, dtype=np.int64).reshape(-1)
    _require_indices_in_range(reader, indices, point_count, attribute)
    return np.full(len(indices) // 3, 3, dtype=np.int64), indices


def _require_indices_in_range(reader, indices: np.ndarray, point_count: int, attribute: str):
    """Raise, naming ``attribute``, where an index of ``indices`` names no point."""
    out_of_range = np.flatnonzero((indices < 0) | (indices >= point_count))
    if out_of_range.size:
        k = out_of_range[0]
        raise reader.error(f"index {indices[k]} at position {k} is out of range for {point_count} points", attribute)


def _count(n: int, noun: str) -> str:
    """'1 hole face', '3 hole faces'."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _polygon_faces(reader, mesh, point_count: int, notes: list):
    """(counts, indices) of a Mesh's faces, validated, without its holes (``_without_holes``,
    noted in ``notes``)."""
    counts = mesh.GetFaceVertexCountsAttr().Get(reader.time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(reader.time)
    counts = np.asarray(counts if counts is not None else [], dtype=np.int64)
    indices = np.asarray(indices if indices is not None else [], dtype=np.int64)
    if counts.size == 0:
        raise reader.error("mesh has no faces", "faceVertexCounts")
    small = np.flatnonzero(counts < 3)
    if small.size:
        raise reader.error(f"face {small[0]} has {counts[small[0]]} vertices; faces need at least 3",
                           "faceVertexCounts")
    if counts.sum() != indices.size:
        raise reader.error(f"faceVertexCounts add up to {counts.sum()} but there are {indices.size} indices",
                           "faceVertexIndices")
    _require_indices_in_range(reader, indices, point_count, "faceVertexIndices")
    kept_counts, kept_indices = _without_holes(reader, counts, indices)
    if kept_counts.size < counts.size:
        notes.append(_count(counts.size - kept_counts.size, "hole face") + " left out")
    return kept_counts, kept_indices


def _without_holes(reader, counts: np.ndarray, indices: np.ndarray):
    """(counts, indices) without the faces that the mesh's ``holeIndices`` name: a hole is
    not drawn, so a cloth has no cloth there and a collider no surface. An index that names
    no face, or holes for every face, is an error naming the attribute."""
    from pxr import UsdGeom

    holes = UsdGeom.Mesh(reader.prim).GetHoleIndicesAttr().Get(reader.time)
    if holes is None or len(holes) == 0:
        return counts, indices
    holes = np.asarray(holes, dtype=np.int64)
    out_of_range = np.flatnonzero((holes < 0) | (holes >= counts.size))
    if out_of_range.size:
        k = out_of_range[0]
        raise reader.error(f"hole {holes[k]} at position {k} names no face of the {counts.size} faces",
                           "holeIndices")
    kept = np.ones(counts.size, dtype=bool)
    kept[holes] = False
    if not kept.any():
        raise reader.error(f"every one of the {counts.size} faces is a hole, so the mesh has no surface",
                           "holeIndices")
    return counts[kept], indices[np.repeat(kept, counts)]
