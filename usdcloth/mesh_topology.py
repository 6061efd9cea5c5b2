"""A mesh collider's topology, read once at model build: its triangles turned to agree across
every edge two of them share (``orient_consistently``), its pieces (``triangle_pieces``),
coincident points taken as one (``oriented_across_seams``: panels authored apart but meeting at
the same points), panels a gap narrower than the contact distance apart joined
(``joined_across_gaps``), whether it is closed (``is_closed_mesh``) and, for a closed one, each
shell turned to face away from the solid it bounds (``orient_shells_outwards``). The mesh pass
(``kernels/mesh_collide.py``) reads the side of a point from these: its angle-weighted normals
need neighbouring faces to agree, and an open mesh's sides are compared within a piece only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .coincidence import first_at_each_position, first_of_repeats


def edge_adjacency(edges: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each of ``count`` points' neighbours along ``edges`` ((e, 2)) in CSR form: (start,
    target, order), the neighbours of v are target[start[v]:start[v + 1]], and order takes
    per-end values (an edge's value listed for (i, j), then for (j, i): 2e of them) into the
    same order as target."""
    source = np.concatenate([edges[:, 0], edges[:, 1]])
    order = np.argsort(source, kind="stable")
    target = np.concatenate([edges[:, 1], edges[:, 0]])[order]
    start = np.concatenate([[0], np.cumsum(np.bincount(source, minlength=count))])
    return start, target, order


def _triangle_edges(triangles: np.ndarray):
    """The triangles' (T > 0, 3) edges grouped by undirected edge: (owner, forward, starts, sizes),
    the 3T triangle sides sorted by edge, each side's triangle and whether it runs from the lower
    point to the higher, where each edge's run of sides starts and how many share it."""
    sides, forward, starts, sizes = _sorted_sides(triangles)
    return sides // 3, forward, starts, sizes


def _sorted_sides(triangles: np.ndarray):
    """``_triangle_edges`` with each sorted side as its index 3 t + k (corner k to corner k + 1 of
    triangle t) instead of its triangle t."""
    tails = triangles.reshape(-1)
    heads = np.roll(triangles, -1, axis=1).reshape(-1)
    key = np.minimum(tails, heads).astype(np.int64) * (int(triangles.max()) + 1) + np.maximum(tails, heads)
    order = np.argsort(key, kind="stable")
    key = key[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    sizes = np.diff(np.r_[starts, len(key)])
    return order, (tails < heads)[order], starts, sizes


def is_closed_mesh(triangles: np.ndarray) -> bool:
    """True when every edge is shared by exactly two triangles (a watertight surface)."""
    triangles = np.asarray(triangles)
    return len(triangles) > 0 and bool((_triangle_edges(triangles)[3] == 2).all())


def orient_consistently(triangles: np.ndarray) -> np.ndarray:
    """The triangles (T, 3) with some reversed so that every edge two of them share runs one
    way in one and the other way in the other (a consistently oriented surface), each
    connected piece keeping the winding of its lowest-numbered triangle. Edges of one or of
    three or more triangles join nothing; on a non-orientable piece (a Moebius strip) the
    last edge reached stays inconsistent."""
    triangles = np.asarray(triangles)
    if len(triangles) == 0:
        return triangles
    return _oriented_with_edges(triangles)[0]


def _oriented_with_edges(triangles: np.ndarray):
    """``orient_consistently`` of triangles (T > 0, 3) and what its grouping of their sides by edge
    (``_triangle_edges``) tells of the result: (oriented, owner, pairs, same_way, sizes), ``pairs``
    the sorted sides that begin each edge of two triangles, ``same_way`` whether those two run it
    the same way after the orientation (only on a non-orientable piece), ``sizes`` how many sides
    each edge has."""
    count = len(triangles)
    owner, forward, starts, sizes = _triangle_edges(triangles)
    pairs = starts[sizes == 2]
    # Two triangles running their shared edge the same way disagree: one of them reverses.
    same_way = forward[pairs] == forward[pairs + 1]
    if not same_way.any():  # as authored meshes mostly are (a walk over 1M triangles takes ~6 s)
        return triangles, owner, pairs, same_way, sizes
    flip = _parities(count, owner[pairs], owner[pairs + 1], same_way)
    # Reversing a triangle reverses its three sides.
    same_way = same_way ^ (flip[owner[pairs]] != flip[owner[pairs + 1]])
    return np.where(flip[:, None] == 1, triangles[:, [0, 2, 1]], triangles), owner, pairs, same_way, sizes


def _parities(count: int, first: np.ndarray, second: np.ndarray, disagree: np.ndarray) -> np.ndarray:
    """For ``count`` items joined in pairs (``first[k]``, ``second[k]``): each item's parity (count,)
    int8, 0 or 1, differing across a pair where ``disagree[k]`` and equal where not, from a walk
    out of each item not yet reached, which takes 0. A cycle of odd disagreement (a Moebius strip)
    leaves the last pair the walk reaches unmet."""
    neighbour_start, neighbour, order = edge_adjacency(np.stack([first, second], axis=1), count)
    disagree_by_neighbour = np.concatenate([disagree, disagree])[order]
    flip = np.full(count, -1, dtype=np.int8)
    for seed in range(count):
        if flip[seed] >= 0:
            continue
        flip[seed] = 0
        stack = [seed]
        while stack:
            t = stack.pop()
            for k in range(neighbour_start[t], neighbour_start[t + 1]):
                other = neighbour[k]
                if flip[other] < 0:
                    flip[other] = flip[t] ^ int(disagree_by_neighbour[k])
                    stack.append(other)
    return flip


def piece_labels(count: int, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """For ``count`` items joined in pairs (``first[k]``, ``second[k]``): each item's piece, as
    the smallest item in it (count,). Each round hooks every pair's two roots onto the smaller
    and then jumps every item to its root; a grid of 2M triangles takes two rounds (~1 s)."""
    label = np.arange(count)
    while True:
        low = np.minimum(label[first], label[second])
        if np.array_equal(label[first], low) and np.array_equal(label[second], low):
            return label
        np.minimum.at(label, label[first], low)
        np.minimum.at(label, label[second], low)
        while not np.array_equal(label[label], label):
            label = label[label]


def triangle_pieces(triangles: np.ndarray) -> np.ndarray:
    """Each triangle's piece (T,) int32: the smallest triangle index among those it reaches over
    edges that two triangles share and run opposite ways (consistently oriented there). Within
    a piece, after ``orient_consistently``, a face's front is the surface's front; separate
    pieces (two panels of a floor, one authored upside down) have no front in common."""
    triangles = np.asarray(triangles)
    if len(triangles) == 0:
        return np.zeros(0, dtype=np.int32)
    owner, forward, starts, sizes = _triangle_edges(triangles)
    pairs = starts[sizes == 2]
    return _pieces_over(len(triangles), owner, pairs, forward[pairs] == forward[pairs + 1])


def _pieces_over(count: int, owner: np.ndarray, pairs: np.ndarray, same_way: np.ndarray) -> np.ndarray:
    """``triangle_pieces`` from a grouping of sides by edge (``_oriented_with_edges``)."""
    joined = pairs[~same_way]
    return piece_labels(count, owner[joined], owner[joined + 1]).astype(np.int32)


def _signed_volumes(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Each triangle's a . (b x c) / 6 [m^3]: the signed volume of its tetrahedron with the origin."""
    a, b, c = (np.asarray(points, dtype=np.float64)[triangles[:, k]] for k in range(3))
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def enclosed_volume(points: np.ndarray, triangles: np.ndarray) -> float:
    """The signed volume [m^3] a closed surface encloses, sum over triangles of a . (b x c) / 6:
    positive where its faces wind counter-clockwise seen from outside (their normals point out)."""
    return float(_signed_volumes(points, triangles).sum())


def winding_number(points: np.ndarray, triangles: np.ndarray, query: np.ndarray) -> float:
    """How many times the closed surface ``triangles`` winds around the point ``query`` [m]: the
    solid angles its triangles subtend there (Van Oosterom and Strackee: tan(omega / 2) =
    a . (b x c) / (|a||b||c| + (a . b)|c| + (a . c)|b| + (b . c)|a|), a, b, c the corners
    less the query point) over 4 pi; +1 inside a surface whose normals point out, -1 inside
    one turned inwards, 0 outside either."""
    a, b, c = (np.asarray(points, dtype=np.float64)[triangles[:, k]] - query for k in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
    denominator = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb
                   + np.einsum("ij,ij->i", b, c) * la)
    return float(2.0 * np.arctan2(numerator, denominator).sum() / (4.0 * np.pi))


NESTING_SHELLS_MOST = 2000  # more shells in one mesh: each turned outwards, nesting unchecked (2000: 0.2 s)
NESTING_SAMPLES = 8  # a shell's points that must all lie inside another for it to be nested there


def orient_shells_outwards(points: np.ndarray, triangles: np.ndarray, pieces: np.ndarray) -> np.ndarray:
    """A closed mesh's consistently oriented triangles with each shell (a piece,
    ``triangle_pieces``) turned so that its normals point away from the solid: outwards
    (a positive ``enclosed_volume``) for a shell inside an even number of the others, inwards
    for one inside an odd number (the wall of a cavity). A shell lies inside another where
    that one winds around each of up to NESTING_SAMPLES of its points (``winding_number``,
    checked only for the others whose bounds hold its first point; not at all past
    NESTING_SHELLS_MOST shells): shells that only intersect, as merged parts do, keep
    their own outside."""
    order = np.argsort(pieces, kind="stable")
    starts = np.flatnonzero(np.r_[True, pieces[order][1:] != pieces[order][:-1]])
    shells = np.split(order, starts[1:])
    corners = points[triangles[order]]  # (T, 3, 3), shell by shell
    volumes = np.add.reduceat(_signed_volumes(points, triangles[order]), starts)
    lower = np.minimum.reduceat(corners.min(axis=1), starts)
    upper = np.maximum.reduceat(corners.max(axis=1), starts)
    firsts = points[triangles[[shell[0] for shell in shells], 0]]
    depths = np.zeros(len(shells), dtype=np.int64)
    if 1 < len(shells) <= NESTING_SHELLS_MOST:
        for block in range(0, len(shells), 1024):  # which shells' bounds hold each first point
            held = ((lower[None] <= firsts[block:block + 1024, None])
                    & (firsts[block:block + 1024, None] <= upper[None])).all(axis=2)
            for row in np.flatnonzero(held.sum(axis=1) > 1):  # held by another shell's bounds, not only its own
                s = block + row
                own = np.unique(triangles[shells[s]])
                samples = points[own[np.linspace(0, len(own) - 1, min(NESTING_SAMPLES, len(own))).astype(int)]]
                depths[s] = sum(all(abs(winding_number(points, triangles[shells[r]], sample)) > 0.5
                                    for sample in samples) for r in np.flatnonzero(held[row]) if r != s)
    turned = triangles.copy()
    for s, shell in enumerate(shells):
        if (volumes[s] > 0.0) != (depths[s] % 2 == 0):
            turned[shell] = triangles[shell][:, [0, 2, 1]]
    return turned


def welded_triangles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The triangles (T, 3) with each corner the first of the points at exactly its position:
    pieces authored apart but meeting along coincident edges (two panels of a floor, a roof's
    two slopes) share those edges there."""
    if len(points) == 0:
        return triangles
    return first_at_each_position(points)[triangles]


class SeamedMesh(NamedTuple):
    """A mesh's triangles oriented with coincident points taken as one (``oriented_across_seams``)."""

    triangles: np.ndarray  # (T, 3) on the mesh's own points
    pieces: np.ndarray  # (T,) int32: each triangle's piece, joined across gaps
    welded_pieces: np.ndarray  # (T,) int32: its piece before the gaps' joins
    closed: bool  # every edge on two faces, coincident points taken as one (``is_closed_mesh``)
    # (T,) int32: bit k set where the triangle's side from corner k to corner k + 1 (of ``triangles``)
    # runs along a gap its piece was joined across (``joined_across_gaps``); 0 for every side else.
    gap_sides: np.ndarray


def oriented_across_seams(points: np.ndarray, triangles: np.ndarray, gap: float = 0.0) -> SeamedMesh:
    """``orient_consistently``, ``triangle_pieces`` and ``is_closed_mesh`` over the mesh with
    coincident points taken as one (``welded_triangles``), the triangles themselves kept on
    their own points. Triangles whose corners coincide there keep their winding and a piece of
    their own; a triangle on the same three points as one before it (doubled geometry, a card
    made double-sided by a reversed copy) takes that one's piece and is turned to agree with it.
    With ``gap`` [m] > 0, pieces whose boundary edges run alongside each other within it are
    joined too, each turned to agree with the other (``joined_across_gaps``). Closed too is a
    mesh whose own edges are each on two faces though its coincident points, taken as one, join
    more (two boxes touching along an edge). A box authored with each face on points of its own
    (as exported with hard edges) is closed: before, read as open, it left a point that started
    inside it falling inside. A 1001 x 1001 grid (2M triangles): 1.4-2.8 s on the CPU machine."""
    welded = welded_triangles(points, triangles)
    whole = (welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2]) & (welded[:, 0] != welded[:, 2])
    kept = np.flatnonzero(whole)
    # Each kept triangle's first twin among the kept ones (itself, unless repeated), and where that
    # lies among the faces: the kept triangles less the repeats.
    twin = first_of_repeats(np.sort(welded[kept], axis=1))
    faces = np.flatnonzero(twin == np.arange(len(kept)))
    slot = np.searchsorted(faces, twin)
    oriented = welded[kept][faces]
    if len(faces) == 0:  # every triangle degenerate with its coincident points taken as one
        welded_pieces_of_faces, closed = np.zeros(0, dtype=np.int32), is_closed_mesh(triangles)
    else:  # one grouping of the sides by edge for the orientation, the pieces and closedness
        oriented, owner, pairs, same_way, sizes = _oriented_with_edges(oriented)
        welded_pieces_of_faces = _pieces_over(len(faces), owner, pairs, same_way)
        # Welding only joins edges: where every triangle is a face, an edge of one face here is one
        # as authored too, and the mesh as authored needs a look only if no edge here has one.
        closed = bool((sizes == 2).all()) or (
            (len(faces) < len(triangles) or not (sizes == 1).any()) and is_closed_mesh(triangles))
    pieces_of_faces = welded_pieces_of_faces
    gap_edges = np.zeros((0, 2), dtype=np.int64)
    if gap > 0.0:
        turned, pieces_of_faces, gap_edges = joined_across_gaps(points, oriented, welded_pieces_of_faces, gap)
        oriented = np.where(turned[:, None], oriented[:, [0, 2, 1]], oriented)
    flipped = np.zeros(len(triangles), dtype=bool)
    flipped[kept] = _runs_sorted_way(welded[kept]) != _runs_sorted_way(oriented[slot])
    pieces = np.arange(len(triangles), dtype=np.int32)
    welded_pieces = pieces.copy()
    pieces[kept] = kept[faces[pieces_of_faces[slot]]]
    welded_pieces[kept] = kept[faces[welded_pieces_of_faces[slot]]]
    # The gaps' sides by their welded points, so that they hold whichever way a triangle was turned.
    gap_sides = _sides_along(np.where(flipped[:, None], welded[:, [0, 2, 1]], welded), gap_edges)
    return SeamedMesh(np.where(flipped[:, None], triangles[:, [0, 2, 1]], triangles), pieces, welded_pieces, closed,
                      gap_sides)


def _sides_along(triangles: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """For triangles (T, 3): bit k of each (T,) int32 set where its side from corner k to corner
    k + 1 is one of ``edges`` (E, 2), each edge either way round."""
    bits = np.zeros(len(triangles), dtype=np.int32)
    if len(edges) == 0 or len(triangles) == 0:
        return bits
    span = int(max(triangles.max(), edges.max())) + 1
    keys = np.minimum(edges[:, 0], edges[:, 1]).astype(np.int64) * span + np.maximum(edges[:, 0], edges[:, 1])
    for k in range(3):
        tails, heads = triangles[:, k].astype(np.int64), triangles[:, (k + 1) % 3].astype(np.int64)
        along = np.isin(np.minimum(tails, heads) * span + np.maximum(tails, heads), keys)
        bits[along] |= 1 << k
    return bits


def _runs_sorted_way(triangles: np.ndarray) -> np.ndarray:
    """Whether each triangle (T, 3) of three distinct points runs its corners in the cyclic order
    of their sorted indices (an even permutation of them) (T,) bool: two triangles on the same
    points face the same way where this agrees."""
    t0, t1, t2 = triangles.T
    return ((t0 < t1).astype(np.int8) + (t1 < t2) + (t2 < t0)) == 2


def boundary_sides(triangles: np.ndarray) -> np.ndarray:
    """The triangle sides (indices 3 t + k: corner k to corner k + 1 of triangle t) whose edge
    no other side shares: the mesh's boundary."""
    sides, _, starts, sizes = _sorted_sides(np.asarray(triangles))
    return np.sort(sides[starts[sizes == 1]])


def joined_across_gaps(points: np.ndarray, triangles: np.ndarray, pieces: np.ndarray,
                       gap: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(turned, pieces, gap_edges): of a consistently oriented mesh's triangles (T, 3) in
    ``pieces`` (``triangle_pieces``), which to reverse (T,) bool, the pieces (T,) int after
    joining each two whose boundary edges run alongside each other within ``gap`` [m] (an edge
    of one beside an edge of the other along half the shorter, their directions within 18
    degrees, their faces not folded onto each other: ``kernels/mesh_gaps.gap_partners``), and
    the boundary edges along which two pieces were joined (E, 2), as pairs of points. A piece is
    turned where its edges run the same way as the other's, by the majority of its edges beside
    that piece (a tie joins nothing). Panels authored a hair apart (a roof built as a panel a
    slope, each a millimetre short of the ridge) are then one surface to the pass, as panels
    meeting at coincident points are (``oriented_across_seams``): the cloth cannot pass between
    them; the pass knows a way through the gap by those edges (``mesh_collide.through_a_gap``)."""
    triangles = np.asarray(triangles)
    turned = np.zeros(len(triangles), dtype=bool)
    no_edges = np.zeros((0, 2), dtype=np.int64)
    piece_ids, compact = np.unique(pieces, return_inverse=True)
    if len(piece_ids) < 2:
        return turned, pieces, no_edges
    sides = boundary_sides(triangles)
    owner, corner = sides // 3, sides % 3
    points = np.asarray(points, dtype=np.float64)
    tails = points[triangles[owner, corner]]
    heads = points[triangles[owner, (corner + 1) % 3]]
    others = points[triangles[owner, (corner + 2) % 3]]
    along = heads - tails
    along /= np.maximum(np.linalg.norm(along, axis=1), 1e-30)[:, None]
    inwards = (others - tails) - np.einsum("ij,ij->i", others - tails, along)[:, None] * along
    inwards /= np.maximum(np.linalg.norm(inwards, axis=1), 1e-30)[:, None]
    side_piece = compact[owner]
    partner, same_way = _gap_partners_compiled(tails, heads, inwards, side_piece, gap)
    found = np.flatnonzero(partner >= 0)
    if len(found) == 0:
        return turned, pieces, no_edges
    first, second = side_piece[found], side_piece[partner[found]]
    low, high = np.minimum(first, second), np.maximum(first, second)
    pair, pair_index = np.unique(low.astype(np.int64) * len(piece_ids) + high, return_inverse=True)
    votes = np.bincount(pair_index, weights=np.where(same_way[found] == 1, 1.0, -1.0), minlength=len(pair))
    decided = votes != 0.0
    low, high = pair[decided] // len(piece_ids), pair[decided] % len(piece_ids)
    flip = _parities(len(piece_ids), low, high, votes[decided] > 0.0)
    joined = piece_labels(len(piece_ids), low, high)
    # Both sides of every gap a join was decided across.
    along = found[decided[pair_index]]
    along = np.unique(np.concatenate([along, partner[along]]))
    gap_edges = np.stack([triangles[owner[along], corner[along]], triangles[owner[along], (corner[along] + 1) % 3]],
                         axis=1).astype(np.int64)
    return flip[compact] == 1, piece_ids[joined[compact]].astype(pieces.dtype), gap_edges


def _gap_partners_compiled(tails: np.ndarray, heads: np.ndarray, inwards: np.ndarray, side_piece: np.ndarray,
                           gap: float) -> tuple[np.ndarray, np.ndarray]:
    """``kernels/mesh_gaps.gap_partners`` on the CPU: (partner, same_way) of each boundary edge."""
    from .kernels import mesh_gaps
    from .warp_runtime import init_warp

    wp = init_warp()

    def host(values, dtype):
        return wp.array(np.ascontiguousarray(values, dtype=np.float32 if dtype == wp.vec3 else np.int32),
                        dtype=dtype, device="cpu")

    count = len(tails)
    bvh = wp.Bvh(host(np.minimum(tails, heads), wp.vec3), host(np.maximum(tails, heads), wp.vec3))
    partner, same_way = wp.zeros(count, dtype=int, device="cpu"), wp.zeros(count, dtype=int, device="cpu")
    wp.launch(mesh_gaps.gap_partners, dim=count, device="cpu",
              inputs=[host(tails, wp.vec3), host(heads, wp.vec3), host(inwards, wp.vec3), host(side_piece, int),
                      bvh.id, float(gap)],
              outputs=[partner, same_way])
    return partner.numpy(), same_way.numpy()
