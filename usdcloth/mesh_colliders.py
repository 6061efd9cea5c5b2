"""A mesh collider's preparation for the solver, from the reader's ``Collider``: its facts
(closed or open, faces turned to agree, pieces, the gaps they are joined across, shells facing
out; ``_with_mesh_facts`` over ``mesh_topology``) and the rigid open meshes that meet merged into
one surface (``joined_mesh_colliders``). ``build_model`` takes the scene's colliders through
``prepared_colliders``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .errors import UsdClothError
from .mesh_topology import orient_shells_outwards, oriented_across_seams, piece_labels
from .scene import Collider, ColliderShape


def mesh_join_gap(collider: Collider, cloth_thickness: float) -> float:
    """The gap [m] across which a mesh collider's pieces are joined (``mesh_topology.joined_across_gaps``): the
    contact distance, ``cloth_thickness`` (the thickest cloth's) plus the collider's own, which no
    cloth point passes between."""
    return cloth_thickness + collider.thickness


# Up to this many open meshes of a kind, only those whose bounds overlap another's take the seam
# pass together (an n^2 test, 4M pairs at most); past it, all do (its cost is linear in triangles).
JOIN_BOUNDS_MOST = 2000


def joined_mesh_colliders(colliders: list[Collider], cloth_thickness: float) -> list[Collider]:
    """``colliders`` with the rigid open mesh colliders that meet each other merged, so that the
    seams and gaps between prims join as within one mesh (``oriented_across_seams``): a roof
    built as a prim a panel kept the cloth on one panel's side at a time, and at each ridge the
    next panel's edge read the sliding points as behind it (16 prims meeting at their ridges:
    1.9 cm through; as one mesh: 5 mm above). Meshes merge where they share a piece, joined
    across an edge two of them share or a gap narrower than ``mesh_join_gap``
    (``cloth_thickness`` [m], the thickest cloth's); only open ones (``mesh_closed`` False, as
    ``build_model`` reads it: a closed mesh has no edge to share) of one thickness, friction and
    cloth:collider:meshVolume that move together (``_moving_together``: static ones, then in world
    space under an identity pose, or animated ones as one body, in the first one's frame); and
    only where their bounds, grown by that gap, overlap another's. Deforming meshes and meshes
    that meet nothing stay as they are.
    A merged collider takes its first mesh's place and path and names them all
    (``merged_paths``); it has its mesh facts still to find (``_with_mesh_facts``)."""
    groups: dict[tuple, list[int]] = {}
    for index, collider in enumerate(colliders):
        if collider.shape != ColliderShape.MESH or collider.deforming or collider.mesh_closed:
            continue
        groups.setdefault((collider.thickness, collider.friction, collider.mesh_volume, len(collider.rotations)),
                          []).append(index)
    merged: dict[int, Collider | None] = {}  # index -> its merged collider, or None: merged into another
    for members in groups.values():
        if len(members) < 2:
            continue
        gap = mesh_join_gap(colliders[members[0]], cloth_thickness)
        for frame, together, points in _moving_together([colliders[k] for k in members]):
            together = [members[k] for k in together]
            if len(together) < 2:
                continue
            near = np.zeros(len(together), dtype=np.int64)  # past JOIN_BOUNDS_MOST meshes, all in one seam pass
            if len(together) <= JOIN_BOUNDS_MOST:
                lower = np.array([p.min(axis=0) for p in points]) - gap
                upper = np.array([p.max(axis=0) for p in points]) + gap
                first, second = np.nonzero(np.triu((lower[:, None] <= upper[None]).all(axis=2)
                                                   & (lower[None] <= upper[:, None]).all(axis=2), k=1))
                near = piece_labels(len(together), first, second)
            for root in np.unique(near):
                nearby = np.flatnonzero(near == root)
                if len(nearby) > 1:
                    merged.update(_merged_where_they_meet([colliders[together[k]] for k in nearby],
                                                          [points[k] for k in nearby], frame, gap,
                                                          [together[k] for k in nearby]))
    return [merged.get(index, collider) for index, collider in enumerate(colliders)
            if merged.get(index, collider) is not None]


# Two animated meshes move together where the pose of one in the other's frame stays within this
# of its first [m, and radians]: the transforms' round-off, not a motion.
RIGID_TOGETHER_TOLERANCE = 1e-9


def _moving_together(meshes: list[Collider]):
    """For ``joined_mesh_colliders``: ``meshes`` (as many poses each) in sets that move as one
    body, each as (frame, members, points): the set's poses (rotations, translations), the
    members' indices in ``meshes`` and their points [m] in that frame. Static meshes are one set
    in world space under an identity pose; animated ones join the first set whose first mesh's
    frame holds them at one pose over the run (world = R_k local + t_k: the relative pose
    R_a,k^T R_b,k, R_a,k^T (t_b,k - t_a,k) the same at every k), in that mesh's frame."""
    if not meshes[0].animated:
        return [((np.eye(3), np.zeros(3)), list(range(len(meshes))),
                 [m.mesh_points @ m.rotation.T + m.translation for m in meshes])]
    sets: list[tuple[Collider, list[int], list[np.ndarray]]] = []
    for index, mesh in enumerate(meshes):
        for base, members, points in sets:
            rotation = np.einsum("kji,kjl->kil", base.rotations, mesh.rotations)  # R_a^T R_b, a pose
            offset = np.einsum("kji,kj->ki", base.rotations, mesh.translations - base.translations)
            if (np.abs(rotation - rotation[0]).max() <= RIGID_TOGETHER_TOLERANCE
                    and np.abs(offset - offset[0]).max() <= RIGID_TOGETHER_TOLERANCE):
                members.append(index)
                points.append(mesh.mesh_points @ rotation[0].T + offset[0])
                break
        else:
            sets.append((mesh, [index], [mesh.mesh_points]))
    return [((base.rotations, base.translations), members, points) for base, members, points in sets]


def _merged_where_they_meet(meshes: list[Collider], points: list[np.ndarray], frame: tuple, gap: float,
                            indices: list[int]) -> dict[int, Collider | None]:
    """For ``joined_mesh_colliders``: of ``meshes`` (at ``indices`` among the colliders, their
    ``points`` in one ``frame``: its rotations and translations), each set that shares pieces
    (``oriented_across_seams`` over them all, pieces joined across ``gap`` [m]) as one collider
    at its first mesh's index, in that frame, None at the others'."""
    starts = np.cumsum([0] + [len(p) for p in points])
    triangles = np.concatenate([m.mesh_triangles + start for m, start in zip(meshes, starts)])
    owner = np.repeat(np.arange(len(meshes)), [len(m.mesh_triangles) for m in meshes])
    pieces = oriented_across_seams(np.concatenate(points), triangles, gap=gap).pieces
    component = piece_labels(len(meshes), owner, owner[pieces])
    merged: dict[int, Collider | None] = {}
    for root in np.unique(component):
        parts = np.flatnonzero(component == root)
        # Past a contact code's triangles (MESH_COLLIDER_TRIANGLES_MOST) they stay apart, each one it can hold.
        if len(parts) < 2 or sum(len(meshes[k].mesh_triangles) for k in parts) > MESH_COLLIDER_TRIANGLES_MOST:
            continue
        part_starts = np.cumsum([0] + [len(points[k]) for k in parts])
        merged[indices[parts[0]]] = replace(
            meshes[parts[0]], rotations=frame[0], translations=frame[1],
            mesh_points=np.concatenate([points[k] for k in parts]),
            mesh_triangles=np.concatenate([meshes[k].mesh_triangles + start
                                           for k, start in zip(parts, part_starts)]).astype(np.int32),
            mesh_closed=False, mesh_pieces=None, mesh_welded_pieces=None, mesh_gap_sides=None,
            merged_paths=tuple(meshes[k].path for k in parts),
            # One surface: it filters a cloth only where every part of it does.
            filtered_paths=tuple(sorted(set.intersection(*(set(meshes[k].filtered_paths) for k in parts)))))
        for k in parts[1:]:
            merged[indices[k]] = None
    return merged


def prepared_colliders(colliders: list[Collider], cloth_thickness: float) -> list[Collider]:
    """The colliders as the solver takes them: each mesh with its facts (``_with_mesh_facts``),
    then the open meshes that meet merged into one (``joined_mesh_colliders``), whose facts are
    then found anew. A scene without two such meshes pays nothing for the merge."""
    prepared = [_with_mesh_facts(c, cloth_thickness) for c in colliders]
    return [_with_mesh_facts(c, cloth_thickness) if c.merged_paths else c
            for c in joined_mesh_colliders(prepared, cloth_thickness)]


# A mesh pass's contact_state keeps 2 face + side below mesh_collide.SIDE_ONLY = 2^30.
MESH_COLLIDER_TRIANGLES_MOST = 1 << 29


def _with_mesh_facts(collider: Collider, cloth_thickness: float) -> Collider:
    """A mesh collider with ``mesh_closed`` set and its triangles oriented consistently
    (``mesh_topology.orient_consistently``; the names below are that module's), a closed mesh's
    shells away from the solid they bound (``orient_shells_outwards``, at its first frame's
    points): the side of a point is
    the sign of the angle-weighted normals at its closest feature, which needs neighbouring faces
    to agree and, for a closed mesh's inside, to point out. A closed mesh authored inside out
    (every face reversed) caught a falling point inside it, on its floor, as did one such box
    of two in one mesh while the mesh was turned as a whole. Faces meeting at coincident points
    count as joined there, as do pieces a gap narrower than the contact distance apart along
    their boundary edges (``mesh_join_gap`` of ``cloth_thickness`` [m], the thickest cloth's;
    ``oriented_across_seams``). ``mesh_pieces``
    (``triangle_pieces``): an open mesh's pass compares sides only within a piece
    (``mesh_collide.open_mesh_sides``); ``mesh_welded_pieces``, the pieces before the gaps'
    joins, tell it where a piece was joined across a gap (``mesh_collide.mesh_contact_local``).
    The collider's ``mesh_volume`` (cloth:collider:meshVolume) makes a mesh with holes a solid
    (``mesh_holes``: the first frame's inside test then takes the winding number) or a closed
    one a shell."""
    if collider.shape != ColliderShape.MESH:
        return collider
    if len(collider.mesh_triangles) > MESH_COLLIDER_TRIANGLES_MOST:
        raise UsdClothError(f"{len(collider.mesh_triangles)} triangles, more than the {MESH_COLLIDER_TRIANGLES_MOST} "
                            "a mesh collider can have: split it into several meshes", prim=collider.path,
                            attribute="faceVertexCounts")
    gap = mesh_join_gap(collider, cloth_thickness)
    seamed = oriented_across_seams(collider.mesh_points, collider.mesh_triangles, gap=gap)
    holes = collider.mesh_volume == "solid" and not seamed.closed
    closed = {"solid": True, "shell": False}.get(collider.mesh_volume, seamed.closed)
    triangles, gap_sides = seamed.triangles, seamed.gap_sides
    if closed:
        triangles = orient_shells_outwards(np.asarray(collider.mesh_points, dtype=np.float64), triangles,
                                           seamed.pieces)
        # A turned triangle (a, c, b) has the old side c -> a first and a -> b last: bits 0 and 2 swap.
        swap = (triangles != seamed.triangles).any(axis=1)
        gap_sides = np.where(swap, (gap_sides & 2) | ((gap_sides & 1) << 2) | ((gap_sides >> 2) & 1), gap_sides)
    return replace(collider, mesh_closed=closed, mesh_holes=holes, mesh_triangles=triangles, mesh_pieces=seamed.pieces,
                   mesh_welded_pieces=seamed.welded_pieces, mesh_gap_sides=gap_sides.astype(np.int32),
                   mesh_join_gap=gap)
