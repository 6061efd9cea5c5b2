"""Model builder: a ``Scene`` -> the flat, static, host-side ``Model`` (numpy).

Generates what the origin demo's OBJ converter made offline: vertex masses from
areal density, a stretch constraint on every edge, a bending constraint on every
interior edge (the distance between the two vertices opposite it, as in Müller's
Ten Minute Physics), pins, and a colouring of all constraints. The model never
changes during a run; the per-step state lives in the solver.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field, replace

import numpy as np

from .coarse_levels import covers_its_convex_hull, free_long_range_pairs, prolongation_tables
from .colouring import colour_constraints, colour_in_groups, colour_offsets
from .errors import UsdClothError
from .mesh_colliders import prepared_colliders
from .mesh_topology import edge_adjacency, piece_labels
from .scene import Collider, ColliderShape, PinAnimation, Scene, Turbulence
from .stitches import boundary_coincidences

STRETCH = 0
BEND = 1
LONG_RANGE = 2  # unilateral (acts only when stretched beyond its length): coarse levels of free cloth
# Unilateral too: a long-range attachment up the shortest-path tree to an anchor. Its limit is
# the difference of its points' path lengths to the anchor (Model.particle_anchor_distance),
# so the device keeps one length a point instead of one a constraint.
ANCHORED = 3
# Unilateral too: a point's tether to its anchor, with a length of its own (Model.constraint_rest_length):
# the shortest way over the rest surface that ``tethers`` can bound, not the tree's edge path.
TETHER = 4
# A zero-length distance constraint between coincident points of cloth that share no face (a seam
# an export left unwelded, panels exported one prim each: cloth:weldCoincidentPoints, stitches.py).
STITCH = 5
UNILATERAL_KINDS = (LONG_RANGE, ANCHORED, TETHER)
# From this many directed edges on (a grid of about 130^2 points, whose colouring is compiled too:
# colouring.COMPILED_FROM), nearest_pins runs its search compiled (a Warp CPU kernel; the same
# results). Cached, it is 4-7x faster than the Python loop: 128^2 74 -> 11 ms, 256^2 0.30 -> 0.04 s,
# 512^2 1.40 -> 0.21 s. Its first compile costs ~0.8 s once the colouring's has started Warp's compiler.
SHORTEST_PATHS_COMPILED_FROM = 100_000


def is_unilateral(kind: np.ndarray) -> np.ndarray:
    """True for the constraint kinds that only act when stretched (C = |x_i - x_j| - L <= 0)."""
    return np.isin(kind, UNILATERAL_KINDS)


@dataclass
class ClothRange:
    """Where one cloth prim's points sit in the model's particle arrays."""

    path: str
    start: int
    count: int


@dataclass
class AttachmentTarget:
    """A prim that attached points follow: its pose at every substep boundary."""

    path: str
    rotations: np.ndarray  # (K, 3, 3), columns = the target's axes
    translations: np.ndarray  # (K, 3) [m]


@dataclass
class Prolongation:
    """How the coarse levels of free cloth carry their moves down to finer points
    (``coarse_levels.prolongation_tables``), every cloth's level k merged, levels coarse to
    fine. Level l (of ``level_count``) sets points ``point[level_start[l]:level_start[l + 1]]``
    just before colour ``before_colour[l]`` (the first colour of a finer level, or of the
    mesh): x_p = x0_p + sum_c w_c (x_c - x0_c), x0 the positions where the iteration's
    constraint pass began, over target t's corners ``corner[corner_start[t]:corner_start[t + 1]]``
    with weights ``weight`` (summing to 1)."""

    level_start: np.ndarray  # (levels + 1,)
    before_colour: np.ndarray  # (levels,)
    point: np.ndarray  # (t,) int32
    corner_start: np.ndarray  # (t + 1,) int32
    corner: np.ndarray  # (c,) int32
    weight: np.ndarray  # (c,)

    @property
    def level_count(self) -> int:
        return len(self.before_colour)


def merge_prolongation(tables: list[tuple], colour_level: np.ndarray) -> Prolongation | None:
    """One ``Prolongation`` from the cloths' ``prolongation_tables`` (each table's points
    already offset to the model's), given each colour's coarse level (0: the mesh's
    constraints), colours in descending level. None without tables."""
    if not tables:
        return None
    levels = sorted({table[0] for table in tables}, reverse=True)
    level_start, before, points, corner_starts, corners, weights = [0], [], [], [], [], []
    corner_count = 0
    for level in levels:
        for _, targets, starts, corner, weight in (table for table in tables if table[0] == level):
            points.append(targets)
            corner_starts.append(starts[:-1] + corner_count)
            corners.append(corner)
            weights.append(weight)
            corner_count += len(corner)
        level_start.append(sum(len(p) for p in points))
        before.append(int(np.count_nonzero(colour_level >= level)))
    return Prolongation(np.array(level_start), np.array(before), np.concatenate(points).astype(np.int32),
                        np.append(np.concatenate(corner_starts), corner_count).astype(np.int32),
                        np.concatenate(corners).astype(np.int32), np.concatenate(weights))


@dataclass
class Model:
    """Static simulation data for all cloth prims, concatenated. SI units.

    Constraints are distance constraints C = |x_i - x_j| - L sorted by colour:
    colour c is ``constraint_points[colour_offsets[c]:colour_offsets[c+1]]``.
    """

    particle_position: np.ndarray  # (n, 3) initial positions [m]
    particle_velocity: np.ndarray  # (n, 3) initial velocities [m/s]
    particle_mass: np.ndarray  # (n,) [kg], pinned points included
    particle_inv_mass: np.ndarray  # (n,) [1/kg], 0 for pinned points
    particle_damping: np.ndarray  # (n,) [1/s]
    particle_thickness: np.ndarray  # (n,) [m]
    particle_friction: np.ndarray  # (n,) [-]
    constraint_points: np.ndarray  # (m, 2) int32
    constraint_rest_length: np.ndarray  # (m,) [m]
    constraint_compliance: np.ndarray  # (m,) [m/N]
    constraint_kind: np.ndarray  # (m,) STRETCH, BEND, LONG_RANGE, ANCHORED or TETHER
    colour_offsets: np.ndarray  # (colours + 1,)
    colliders: list[Collider]  # analytic and mesh, static or with a pose per substep boundary
    gravity: np.ndarray  # (3,) [m/s^2]
    cloths: list[ClothRange]
    # (cloths, colliders) bool: True where the pair does not collide (UsdPhysics filtered pairs,
    # ``filtered_pairs``); None where every cloth collides with every collider.
    collision_ignored: np.ndarray | None = None
    # Attached points (inverse mass 0) follow attachment_targets[attachment_target[k]]:
    # x = R l + t with l = attachment_local[k], their offset in the target's start frame.
    attachment_point: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    attachment_local: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # [m]
    attachment_target: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    attachment_targets: list[AttachmentTarget] = field(default_factory=list)
    # Points attached to a deforming mesh collider follow its surface instead:
    # surface_attachment_mesh[k] indexes mesh_colliders; the solver binds each to
    # the closest face and barycentrics at the start.
    surface_attachment_point: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    surface_attachment_mesh: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    # Pinned points (inverse mass 0) whose authored place animates follow it: animated_pin_point
    # holds each pin_animations entry's points in turn (its PinAnimation.positions, at every
    # substep boundary, as the poses of moving colliders).
    animated_pin_point: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    pin_animations: list[PinAnimation] = field(default_factory=list)
    # For the bending metric: every interior edge's hinge (i, j, k, l) and its rest dihedral angle [rad].
    hinge_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int32))
    hinge_rest_angle: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # Path length along the mesh to the point's anchor [m] (inf where none): an ANCHORED
    # constraint (i, j)'s limit is particle_anchor_distance[i] - particle_anchor_distance[j].
    particle_anchor_distance: np.ndarray | None = None
    # Substeps a frame at whose boundaries the animated colliders' and attachment targets'
    # poses were sampled (None: not known, as for models built by hand).
    pose_substeps: int | None = None
    # How free cloth's coarse levels carry their moves down (None: no free cloth with levels,
    # or the scene's cloth:coarseProlongation off).
    prolongation: Prolongation | None = None
    # Cloth prims whose stretch and bending constraints were coloured one direction of
    # their grid at a time (build_model's colour_by_direction, direction_classes).
    cloths_by_direction: tuple[str, ...] = ()
    # The triangles of the cloths with cloth:selfCollision (t, 3), each point of them kept off
    # every one that is not its own (kernels.self_collide); none: no self-collision pass.
    self_collision_triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int32))
    # The air (kernels.air): each point's (cloth:drag, cloth:lift) [-], (n, 2), zeros where the
    # air leaves it alone; the triangles of the cloths it acts on (t, 3); and its velocity [m/s]
    # (K, 3) at every substep boundary (pose_substeps a frame), or one row, with its eddies.
    particle_air: np.ndarray | None = None
    air_triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int32))
    wind: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    turbulence: Turbulence = field(default_factory=Turbulence)

    def __post_init__(self):
        if self.particle_anchor_distance is None:
            self.particle_anchor_distance = np.full(self.particle_count, np.inf)
        if self.particle_air is None:
            self.particle_air = np.zeros((self.particle_count, 2))

    @property
    def has_air(self) -> bool:
        """Whether the air acts on some point (a drag or lift above 0 on a cloth with faces)."""
        return len(self.air_triangles) > 0 and bool(np.any(self.particle_air > 0))

    @property
    def has_moving_poses(self) -> bool:
        """Whether a collider or attachment target has a pose a substep boundary (sampled
        for ``pose_substeps``), not one for the run."""
        return (any(len(item.rotations) > 1 for item in list(self.colliders) + list(self.attachment_targets))
                or bool(self.pin_animations) or (self.has_air and len(self.wind) > 1))

    @property
    def particle_count(self) -> int:
        return len(self.particle_position)

    @property
    def constraint_count(self) -> int:
        return len(self.constraint_points)

    @property
    def colour_count(self) -> int:
        return len(self.colour_offsets) - 1

    @property
    def analytic_colliders(self) -> list[Collider]:
        return [c for c in self.colliders if c.shape != ColliderShape.MESH]

    @property
    def mesh_colliders(self) -> list[Collider]:
        return [c for c in self.colliders if c.shape == ColliderShape.MESH]

    def point_cloths(self) -> np.ndarray:
        """(particle_count,) int32: each point's cloth, its index in ``cloths``."""
        return np.repeat(np.arange(len(self.cloths), dtype=np.int32), [c.count for c in self.cloths])

    def stretch_constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """(points (s, 2), rest lengths (s,)) of the stretch constraints, for strain metrics."""
        mask = self.constraint_kind == STRETCH
        return self.constraint_points[mask], self.constraint_rest_length[mask]


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row by row a x b of two (n, 3) arrays: (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0),
    the same products and differences as ``np.cross`` (the same bits) without its axis
    shuffles: 3x faster (2M rows, 0.23 -> 0.08 s on the CPU machine)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    (a0, a1, a2), (b0, b1, b2) = a.T, b.T
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


def point_distances(points: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """|points[first] - points[second]| row by row [m]: ``np.linalg.norm`` of the rows'
    differences, summed in its order (x^2 + y^2, then + z^2), from one coordinate's
    column at a time, which numpy gathers faster than whole rows (on the CPU machine, 3M
    random pairs of 1M points 1.08 -> 0.37 s; the 1M-point grid's 3.1M edges 0.27 -> 0.19 s)."""
    dx, dy, dz = (column[first] - column[second] for column in map(np.ascontiguousarray, np.asarray(points).T))
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def triangle_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area of each triangle, 0.5 |(b - a) x (c - a)| [m^2]."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(cross_rows(b - a, c - a), axis=1)


def vertex_masses(points: np.ndarray, triangles: np.ndarray, density: float) -> np.ndarray:
    """Lumped masses: each triangle gives density * area / 3 to each of its vertices [kg].

    Masses are summed first and inverted later (not inverse masses summed).
    """
    share = np.repeat(density * triangle_areas(points, triangles) / 3.0, 3)
    # bincount adds in the same order as np.add.at (the same sums to the bit), 2x faster at 1M points.
    return np.bincount(np.asarray(triangles).reshape(-1), weights=share, minlength=len(points))


def _sorted_half_edges(triangles: np.ndarray):
    """The triangles' half-edges sorted by edge: (lo, hi, opposite, run_start, run_length), an
    edge's half-edges one run (lo < hi its points, opposite the third point of each half-edge's
    triangle), in int32 where the indices fit (half the bytes to sort and gather: 1.6 -> 0.9 s
    for the 1M-point grid)."""
    triangles = np.asarray(triangles)
    fits = triangles.size == 0 or int(triangles.max()) < np.iinfo(np.int32).max
    triangles = triangles.astype(np.int32 if fits else np.int64, copy=False)
    half_a = triangles.reshape(-1)
    half_b = np.roll(triangles, -1, axis=1).reshape(-1)
    opposite = np.roll(triangles, -2, axis=1).reshape(-1)
    lo, hi = np.minimum(half_a, half_b), np.maximum(half_a, half_b)
    order = np.lexsort((hi, lo))
    lo, hi, opposite = lo[order], hi[order], opposite[order]
    new_edge = np.ones(lo.size, dtype=bool)
    new_edge[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    run_start = np.flatnonzero(new_edge)
    run_length = np.diff(np.append(run_start, lo.size))
    return lo, hi, opposite, run_start, run_length


def edges_and_hinges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique edges (e, 2) and, for every interior edge shared by exactly two
    triangles, its hinge (i, j, k, l): the edge's points i, j and the points k, l
    opposite it in its two triangles (h, 4). Found by sorting half-edges."""
    lo, hi, opposite, run_start, run_length = _sorted_half_edges(triangles)
    edges = np.stack([lo[run_start], hi[run_start]], axis=1)
    # An edge shared by exactly two triangles: its run of half-edges has length 2.
    pairs = run_start[run_length == 2]
    pairs = pairs[opposite[pairs] != opposite[pairs + 1]]  # not two copies of one triangle
    hinges = np.stack([lo[pairs], hi[pairs], opposite[pairs], opposite[pairs + 1]], axis=1)
    return edges.astype(np.int32), hinges.astype(np.int32)


def edge_wings(triangles: np.ndarray) -> np.ndarray:
    """Every unique edge with the points opposite it in its first two triangles (e, 4):
    (i, j, k, l), i < j, in ``edges_and_hinges``' edge order; l = -1 on an edge of one
    triangle (the cloth's border)."""
    lo, hi, opposite, run_start, run_length = _sorted_half_edges(triangles)
    second = np.where(run_length >= 2, opposite[np.minimum(run_start + 1, lo.size - 1)], -1)
    return np.stack([lo[run_start], hi[run_start], opposite[run_start], second], axis=1).astype(np.int32)


def dihedral_angles(points: np.ndarray, hinges: np.ndarray) -> np.ndarray:
    """Signed angle between the two triangles of each hinge (i, j, k, l) [rad], 0 when flat:
    theta = atan2((n1 x n2) . e, n1 . n2), n1 = (x_j - x_i) x (x_k - x_i),
    n2 = (x_l - x_i) x (x_j - x_i), e = (x_j - x_i) / |x_j - x_i|."""
    xi, xj, xk, xl = (points[hinges[:, c]] for c in range(4))
    e = xj - xi
    n1, n2 = cross_rows(e, xk - xi), cross_rows(xl - xi, e)
    e_unit = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-30)
    return np.arctan2(np.einsum("ij,ij->i", cross_rows(n1, n2), e_unit), np.einsum("ij,ij->i", n1, n2))


def nearest_pins(points: np.ndarray, edges: np.ndarray, pins: np.ndarray, lengths: np.ndarray | None = None):
    """Multi-source Dijkstra over the mesh edges: for every point, the nearest pin
    along the mesh, the path length to it [m] and its parent on that shortest path
    (-1, inf and -1 where no pin is reachable; a pin is its own parent). ``lengths``
    [m]: each edge's length, where known or where it is not the straight distance
    (a hinge chord's); by default the straight distance.

    The edge-path length is never shorter than the true geodesic, so a long-range
    attachment of that length never pulls on a cloth that is not stretched.
    """
    count = len(points)
    distance = np.full(count, np.inf)
    anchor = np.full(count, -1, dtype=np.int64)
    if len(pins) == 0:
        return anchor, distance, anchor.copy()
    if lengths is None:
        lengths = point_distances(points, edges[:, 0], edges[:, 1])
    start, target, order = edge_adjacency(edges, count)
    weight = np.concatenate([lengths, lengths])[order]
    if len(target) >= SHORTEST_PATHS_COMPILED_FROM:
        return _nearest_pins_compiled(start, target, weight, pins, count)
    target, weight, start = target.tolist(), weight.tolist(), start.tolist()
    distance_list = distance.tolist()
    anchor_list = anchor.tolist()
    parent_list = anchor.tolist()
    heap = []
    for pin in pins.tolist():
        distance_list[pin] = 0.0
        anchor_list[pin] = pin
        parent_list[pin] = pin
        heap.append((0.0, pin))
    heapq.heapify(heap)
    while heap:
        d, v = heapq.heappop(heap)
        if d > distance_list[v]:
            continue
        for k in range(start[v], start[v + 1]):
            u = target[k]
            candidate = d + weight[k]
            if candidate < distance_list[u]:
                distance_list[u] = candidate
                anchor_list[u] = anchor_list[v]
                parent_list[u] = v
                heapq.heappush(heap, (candidate, u))
    return np.array(anchor_list, dtype=np.int64), np.array(distance_list), np.array(parent_list, dtype=np.int64)


def _nearest_pins_compiled(start: np.ndarray, target: np.ndarray, weight: np.ndarray, pins: np.ndarray,
                           count: int):
    """``nearest_pins``'s search through kernels/shortest_paths.py (the same results)."""
    from .kernels import shortest_paths
    from .warp_runtime import init_warp

    wp = init_warp()

    def host(values, dtype):
        return wp.array(np.ascontiguousarray(values, dtype=dtype), device="cpu")

    capacity = len(pins) + len(target) + 1
    distance = host(np.full(count, np.inf), np.float64)
    anchor, parent = host(np.full(count, -1), np.int32), host(np.full(count, -1), np.int32)
    wp.launch(shortest_paths.multi_source_dijkstra, dim=1, device="cpu",
              inputs=[host(start, np.int32), host(target, np.int32), host(weight, np.float64),
                      host(pins, np.int32), wp.zeros(capacity, dtype=wp.float64, device="cpu"),
                      wp.zeros(capacity, dtype=wp.int32, device="cpu")],
              outputs=[distance, anchor, parent])
    return anchor.numpy().astype(np.int64), distance.numpy(), parent.numpy().astype(np.int64)


def hinge_chords(points: np.ndarray, hinges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each hinge's two opposite points (k, l) joined straight across its edge (i, j) with
    the two triangles unfolded into one plane: a way over the surface that no mesh edge
    takes (on a grid, the quads' other diagonal, which the edges make 2 edges long,
    41% longer). Returns (pairs (c, 2), lengths (c,) [m]) for the hinges whose unfolded
    line crosses their edge between its ends (a convex pair of triangles); the others'
    shortest way goes through i or j, which the edges have already."""
    i, j, k, l = (points[hinges[:, c]] for c in range(4))
    axis = j - i
    edge_length = np.linalg.norm(axis, axis=1)
    axis = axis / np.maximum(edge_length, 1e-30)[:, None]

    def unfolded(p):  # (along the edge, distance from its line) of p in its triangle's plane
        along = ((p - i) * axis).sum(axis=1)
        return along, np.linalg.norm(p - i - along[:, None] * axis, axis=1)

    (k_along, k_away), (l_along, l_away) = unfolded(k), unfolded(l)
    # k sits at (k_along, k_away) and l at (l_along, -l_away): the chord crosses the edge's line at
    # the share k_away / (k_away + l_away) of the way from k to l.
    apart = k_away + l_away
    crossing = k_along + (l_along - k_along) * k_away / np.maximum(apart, 1e-30)
    convex = (apart > 0) & (crossing > 0) & (crossing < edge_length)
    lengths = np.hypot(l_along - k_along, apart)
    return hinges[convex][:, 2:].astype(np.int64), lengths[convex]


def tethers(points: np.ndarray, triangles: np.ndarray, edges: np.ndarray, hinges: np.ndarray,
            anchors: np.ndarray, tree_anchor: np.ndarray,
            edge_lengths: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every point's tether (Kim et al. 2012): an anchor and the most the point may be from
    it [m], a bound on their geodesic that is never short of it (so a taut tether never
    pulls on cloth that is not stretched) and as tight as cheaply known. On a flat cloth
    that covers its convex hull: the straight distance to ``tree_anchor`` (the nearest
    along the edges, ``nearest_pins``), exact there. Elsewhere: the nearest anchor by the
    shortest path over the mesh edges and the hinges' unfolded chords (``hinge_chords``;
    on a grid of square cells such a path is at most 1 / cos 22.5 deg, 8%, long, where
    over the edges alone a point on the pin's other diagonal gets 41% of slack), and that
    path's length (``edge_lengths`` [m]: the edges' own, where known). Returns (anchor (n,),
    -1 where none is reachable; length (n,), inf there)."""
    if covers_its_convex_hull(points, triangles):
        reached = tree_anchor >= 0
        length = np.full(len(points), np.inf)
        length[reached] = point_distances(points, reached, tree_anchor[reached])
        return tree_anchor, length
    chords, chord_lengths = hinge_chords(points, hinges)
    if edge_lengths is None:
        edge_lengths = point_distances(points, edges[:, 0], edges[:, 1])
    anchor, length, _ = nearest_pins(points, np.concatenate([edges, chords]), anchors,
                                     np.concatenate([edge_lengths, chord_lengths]))
    return anchor, length


def long_range_pairs(parent: np.ndarray, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hierarchical long-range attachments: every point paired with its ancestors
    2, 4, 8, ... edges up the shortest-path tree to the anchors, up to and including
    the first of them that is the anchor itself (the point's tether, Kim et al. 2012,
    here solved at its level with the rest), with the path length between them as
    the most they may be apart [m]. A point next to an anchor has no pair: its edge
    holds it.

    Unilateral, they carry a load up the tree in log2(depth) hops instead of one
    edge per pass. Returns (pairs (m, 2) as (point, ancestor), max lengths (m,),
    levels (m,): k for a pair 2^k edges apart, or fewer where the anchor came first).
    """
    reachable = parent >= 0
    safe_parent = np.where(reachable, parent, np.arange(len(parent)))
    points = np.flatnonzero(reachable & (safe_parent != np.arange(len(parent))))
    below = safe_parent[points]  # the ancestor one level down the hierarchy (one edge up)
    ancestor = safe_parent[safe_parent]  # two edges up (an anchor is its own parent)
    pairs, lengths, levels = [], [], []
    level = 1
    while True:
        above = ancestor[points]
        # The ancestor one level down was not yet the anchor: the pair is new.
        keep = safe_parent[below] != below
        if not keep.any():
            break
        chosen = points[keep]
        pairs.append(np.stack([chosen, above[keep]], axis=1))
        lengths.append(distance[chosen] - distance[above[keep]])
        levels.append(np.full(len(chosen), level))
        below = above
        ancestor = ancestor[ancestor]  # twice as far up
        level += 1
    if not pairs:
        return np.zeros((0, 2), dtype=np.int32), np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.concatenate(pairs).astype(np.int32), np.concatenate(lengths), np.concatenate(levels)


def anchored_long_range(points: np.ndarray, triangles: np.ndarray, edges: np.ndarray, hinges: np.ndarray,
                        anchors: np.ndarray, edge_lengths: np.ndarray):
    """A pinned or attached cloth's long-range attachments (``long_range_pairs`` up the
    shortest-path tree to ``anchors``, ``nearest_pins``), the last pair of each point, to the
    anchor itself, its tether with the tighter length (and maybe another anchor) of
    ``tethers`` (flag sample, max strain over the run: 11.23% -> 7.73%, its cloth hanging off
    the pin's diagonal): (pairs (m, 2), limits (m,) [m], levels (m,), kinds (m,) ANCHORED or
    TETHER, every point's path length to its anchor (n,) [m], inf where none is reachable)."""
    tree_anchor, anchor_distance, parent = nearest_pins(points, edges, anchors, edge_lengths)
    pairs, limits, levels = long_range_pairs(parent, anchor_distance)
    pair_kinds = np.full(len(pairs), ANCHORED, dtype=np.int8)
    to_its_anchor = np.isin(pairs[:, 1], anchors)
    if to_its_anchor.any():
        tether_anchor, tether_length = tethers(points, triangles, edges, hinges, anchors, tree_anchor, edge_lengths)
        tethered = pairs[to_its_anchor, 0]
        pairs[to_its_anchor, 1] = tether_anchor[tethered]
        limits[to_its_anchor] = tether_length[tethered]
        pair_kinds[to_its_anchor] = TETHER
    return pairs, limits, levels, pair_kinds, anchor_distance


@dataclass
class SeamGroup:
    """Cloths stitched into one by seam stitches (cloth:weldCoincidentPoints): their points as
    one mesh for the long-range attachments, which then span the seams (a lower panel hangs from
    the pins of the one above it). ``place_of`` maps a model point to its place among the group's
    points (-1 outside); ``long_range`` holds the group's (pairs as model points, limits [m],
    levels, kinds), ``anchor_distance`` its points' path lengths to their anchors [m]."""

    cloths: list[int]
    place_of: np.ndarray
    has_anchors: bool
    anchor_distance: np.ndarray
    long_range: tuple


def _seams(cloths, topology) -> tuple[np.ndarray, dict[int, SeamGroup]]:
    """The seam stitches between the points of the cloths with cloth:weldCoincidentPoints
    (``stitches.boundary_coincidences``, as model points (s, 2)) and, for
    each cloth stitched to another, its ``SeamGroup`` (by cloth index)."""
    welded = [k for k, c in enumerate(cloths) if c.weld_coincident]
    if not welded:
        return np.zeros((0, 2), dtype=np.int64), {}
    offsets = np.concatenate([[0], np.cumsum([len(c.points) for c in cloths])]).astype(np.int64)
    all_points = np.concatenate([c.points for c in cloths])
    stitches, owners, _ = boundary_coincidences(cloths, welded, [edges for edges, _ in topology])
    # Cloths joined through stitches: the pieces of the stitched pairs' cloths.
    piece = piece_labels(len(cloths), owners[:, 0], owners[:, 1])
    members: dict[int, list[int]] = {}
    for k in range(len(cloths)):
        members.setdefault(int(piece[k]), []).append(k)
    groups = {}
    for group in (g for g in members.values() if len(g) > 1):
        points = np.concatenate([np.arange(offsets[k], offsets[k + 1]) for k in group])
        place_of = np.full(len(all_points), -1, dtype=np.int64)
        place_of[points] = np.arange(len(points))

        def local(rows, k):
            return place_of[rows + offsets[k]]

        edges = np.concatenate([local(topology[k][0], k) for k in group]
                               + [place_of[stitches[np.isin(stitches[:, 0], points)]]])
        triangles = np.concatenate([local(cloths[k].triangles, k) for k in group])
        hinges = np.concatenate([local(topology[k][1], k) for k in group])
        group_points = all_points[points]
        anchors = _moving_as_one([cloths[k] for k in group], [offsets[k] for k in group], place_of)
        distance = np.full(len(points), np.inf)
        long_range = None
        if len(anchors):
            lengths = point_distances(group_points, edges[:, 0], edges[:, 1])
            pairs, limits, levels, pair_kinds, distance = anchored_long_range(group_points, triangles, edges, hinges,
                                                                              anchors, lengths)
            long_range = (points[pairs], limits, levels, pair_kinds)
        seam_group = SeamGroup(group, place_of, len(anchors) > 0, distance, long_range)
        groups.update({k: seam_group for k in group})
    return stitches, groups


def _seamed(triangles: np.ndarray, stitches: np.ndarray, point_count: int) -> np.ndarray:
    """The self-colliding ``triangles`` with each stitched point replaced by the point it is
    stitched to (the first at its place): across a seam, one surface with shared corners and
    edges, so that no point meets the triangles beside it over the seam as another layer's
    (a two-panel curtain with cloth:selfCollision: 57.6% max strain and 143 edges through the
    cloth, with each panel's own corners)."""
    if not len(stitches) or not len(triangles):
        return triangles
    root = np.arange(point_count)
    root[stitches[:, 1]] = stitches[:, 0]
    return root[triangles.astype(np.int64)]


def _moving_as_one(cloths, offsets, place_of) -> np.ndarray:
    """The anchors of stitched ``cloths`` (their points at ``offsets`` in the model, as places
    ``place_of``) for long-range attachments, which need anchors that move as one: all their
    pinned points where none is attached, all attached ones where none is pinned and every
    attached cloth has one target; else none."""
    pinned = [place_of[c.pinned_points + o] for c, o in zip(cloths, offsets)]
    attached = [place_of[c.attached_points + o] for c, o in zip(cloths, offsets)]
    any_pinned, any_attached = any(len(p) for p in pinned), any(len(a) for a in attached)
    targets = {c.attachment_target for c in cloths if len(c.attached_points)}
    if any_pinned and not any_attached:
        return np.concatenate(pinned)
    if any_attached and not any_pinned and len(targets) == 1:
        return np.concatenate(attached)
    return np.zeros(0, dtype=np.int64)


def movable_points_only(constraint_points: np.ndarray, inv_mass: np.ndarray) -> np.ndarray:
    """The constraints' points for colouring: each end that never moves (inverse mass 0:
    pinned or attached) replaced by -1, which ``colour_constraints`` takes for a point that
    conflicts with nothing. Constraints that share only such a point do not conflict (none
    of them moves it), so one pass can hold them all: every point's attachment to one pin
    would otherwise need as many colours, one launch each, as the pin has attachments."""
    points = np.array(constraint_points, dtype=np.int64, copy=True)
    fixed = np.asarray(inv_mass) == 0.0  # a byte a point: the gather below reads 8x less than inv_mass
    points[fixed[points]] = -1
    return points


def build_model(scene: Scene, *, sort_within_colours: bool = False,
                colour_by_direction: str = "anchored") -> Model:
    """Concatenate the scene's cloth prims into one Model with coloured constraints.

    ``sort_within_colours`` sorts each colour's constraints by their lower point, a layout
    experiment (``usdcloth bench --order sorted``): positions are the same bit for bit,
    but on an H100 the 1024^2 hanging grid ran 4.88 ms/frame sorted against 4.17 ms in
    the colouring's own order, so that order stays. ``colour_by_direction`` says whose
    stretch and bending constraints are coloured one direction of a structured mesh at a
    time (``direction_classes``): "anchored" (cloth with long-range attachments to its pins
    or attachment points; the default), "all" or "none" (``usdcloth bench --order
    by-direction / mixed``). Another Gauss-Seidel order with the same colour count on a
    grid; on anchored cloth it lowers the strain
    (CPU, hanging grid, 10 x 1, max over the 2 s swing: 32^2 4.16% -> 3.14%, 256^2 9.25%
    -> 6.15%), and on an H200 it ran the 1024^2 grid 1.17x faster (10 x 1, 3.639 -> 3.108
    ms/frame); on the drapes it was mixed (the rock sample 9.60% -> 12.15%), so they keep
    the colouring's own mix of directions."""
    if colour_by_direction not in ("anchored", "all", "none"):
        raise ValueError(f"colour_by_direction must be anchored, all or none, not {colour_by_direction!r}")
    positions, velocities, masses, inv_masses = [], [], [], []
    damping, thickness, friction, anchor_distances = [], [], [], []
    constraint_points, rest_lengths, compliances, kinds = [], [], [], []
    # Small integers kept narrow (int8, int16), since 16M of them are joined, filtered and gathered at 1M points.
    directions = []  # direction_classes of each cloth's constraints (0: coloured as a mix)
    solve_groups = []  # Gauss-Seidel order: long-range levels coarse to fine, then the mesh constraints
    prolongations = []  # coarse_levels.prolongation_tables of the free cloths, points offset
    attached_points, attached_local, attached_target, targets = [], [], [], []
    surface_points, surface_meshes = [], []
    hinge_points, hinge_rest_angles = [], []
    self_collision_triangles = []
    animated_pins, pin_animations = [], []
    air, air_triangles = [], []
    colliders = prepared_colliders(scene.colliders, scene.thickest_cloth)
    colliders, collision_ignored = _without_colliders_no_cloth_meets(scene.cloths, colliders)
    deforming_meshes = {c.path: k for k, c in enumerate(c for c in colliders if c.shape == ColliderShape.MESH)
                        if c.deforming}
    ranges = []
    by_direction_paths = []
    topology = [edges_and_hinges(cloth.triangles) for cloth in scene.cloths]
    stitches, seam_groups = _seams(scene.cloths, topology)

    def add_constraints(pairs, rest, compliance, kind, *, direction=0, level=0):
        """Append constraints: ``pairs`` (m, 2) as model points, rest lengths ``rest`` (m,) [m];
        ``compliance`` [m/N], ``kind``, direction class (``direction_classes``) and coarse
        ``level``, each one a constraint or one for all (a level solved before the one below
        it: coarse levels first, the mesh's constraints at 0)."""
        count = len(pairs)
        constraint_points.append(pairs)
        rest_lengths.append(rest)
        compliances.append(np.full(count, compliance, dtype=np.float64))
        kinds.append(np.full(count, kind, dtype=np.int8))
        directions.append(np.full(count, direction, dtype=np.int8))
        solve_groups.append(np.full(count, -np.asarray(level), dtype=np.int16))

    offset = 0
    for cloth_index, cloth in enumerate(scene.cloths):
        count = len(cloth.points)
        mass = vertex_masses(cloth.points, cloth.triangles, cloth.density)
        if not np.any(mass > 0):
            raise UsdClothError("all triangles have zero area, so the cloth has no mass",
                                file=scene.stage.path, prim=cloth.path, attribute="points")
        # Points in no triangle (or only zero-area ones) get the cloth's mean mass so
        # that they still move and never divide by zero; needle-thin triangles leave
        # points nearly massless, so no point weighs less than 1% of the mean.
        mass = np.where(mass > 0, mass, mass[mass > 0].mean())
        mass = np.maximum(mass, 0.01 * mass.mean())
        inv_mass = 1.0 / mass
        inv_mass[cloth.pinned_points] = 0.0
        if cloth.pin_animation is not None:
            animated_pins.append(cloth.pinned_points + offset)
            pin_animations.append(cloth.pin_animation)
        inv_mass[cloth.attached_points] = 0.0  # kinematic: they follow their target
        if len(cloth.attached_points) and cloth.attachment_target in deforming_meshes:
            surface_points.append(cloth.attached_points + offset)
            surface_meshes.append(np.full(len(cloth.attached_points), deforming_meshes[cloth.attachment_target]))
        elif len(cloth.attached_points):
            rotation, translation = cloth.attachment_rotations[0], cloth.attachment_translations[0]
            attached_points.append(cloth.attached_points + offset)
            attached_local.append((cloth.points[cloth.attached_points] - translation) @ rotation)
            attached_target.append(np.full(len(cloth.attached_points), len(targets)))
            targets.append(AttachmentTarget(cloth.attachment_target, cloth.attachment_rotations,
                                            cloth.attachment_translations))
        edges, hinges = topology[cloth_index]
        edge_lengths = point_distances(cloth.points, edges[:, 0], edges[:, 1])  # [m]; the stretch rest lengths
        bends = hinges[:, 2:]
        hinge_points.append(hinges + offset)
        hinge_rest_angles.append(dihedral_angles(cloth.points, hinges))
        # Long-range attachments need anchors that move as one (all pinned, or all attached
        # to one target): anchors pulled apart would tear one row of edges instead of
        # stretching the cloth evenly, so a cloth both pinned and attached gets none.
        anchors = cloth.attached_points if len(cloth.attached_points) else cloth.pinned_points
        if len(cloth.attached_points) and len(cloth.pinned_points):
            anchors = np.zeros(0, dtype=np.int64)
        anchor_distance = np.full(count, np.inf)
        seamed = seam_groups.get(cloth_index)  # stitched to other cloths: their attachments span the seams
        if seamed is not None:
            anchored = seamed.has_anchors
            anchor_distance = seamed.anchor_distance[seamed.place_of[offset:offset + count]]
            if cloth_index == seamed.cloths[0] and anchored:
                pairs, limits, levels, pair_kinds = seamed.long_range
                add_constraints(pairs, limits, 0.0, pair_kinds, level=levels)
        else:
            anchored = len(anchors) > 0
            if anchored:
                pairs, limits, levels, pair_kinds, anchor_distance = anchored_long_range(
                    cloth.points, cloth.triangles, edges, hinges, anchors, edge_lengths)
                add_constraints(pairs + offset, limits, 0.0, pair_kinds, level=levels)
        if not anchored and not len(cloth.pinned_points) and not len(cloth.attached_points):
            # Held by nothing but contact: coarse stretch limits between representatives,
            # as compliant as the 2^k edges a level-k pair spans (compliances add in series;
            # one value a level, so that each colour has one compliance).
            edge = float(np.median(edge_lengths))
            level_representatives = {}  # computed once, for the pairs and the prolongation
            pairs, limits, levels = free_long_range_pairs(cloth.points, cloth.triangles, edge, level_representatives)
            add_constraints(pairs + offset, limits, cloth.stretch_compliance * 2.0 ** levels, LONG_RANGE,
                            level=levels)
            if len(levels) and scene.settings.coarse_prolongation:
                prolongations += [(level, targets + offset, starts, corners + offset, weights) for
                                  level, targets, starts, corners, weights in
                                  prolongation_tables(cloth.points, edge, int(levels.max()),
                                                      level_representatives)]
        by_direction = colour_by_direction == "all" or (colour_by_direction == "anchored" and anchored)
        for kind, pairs, compliance in ((STRETCH, edges, cloth.stretch_compliance),
                                        (BEND, bends, cloth.bend_compliance)):
            rest = edge_lengths if kind == STRETCH else point_distances(cloth.points, pairs[:, 0], pairs[:, 1])
            # A kind's own classes (bending's after stretch's), so that the two never share a group.
            classes = direction_classes(pairs) if by_direction else np.zeros(len(pairs), dtype=np.int64)
            add_constraints(pairs + offset, rest, compliance, kind,
                            direction=classes + (DIRECTION_CLASSES + 1) * (kind == BEND) * (classes > 0))
            if classes.any() and cloth.path not in by_direction_paths:
                by_direction_paths.append(cloth.path)
        if cloth.self_collision:
            self_collision_triangles.append(cloth.triangles + offset)
        air.append(np.tile([cloth.drag, cloth.lift], (count, 1)))
        if cloth.drag > 0 or cloth.lift > 0:
            air_triangles.append(cloth.triangles + offset)
        positions.append(cloth.points)
        velocities.append(cloth.velocities)
        masses.append(mass)
        inv_masses.append(inv_mass)
        damping.append(np.full(count, cloth.damping))
        thickness.append(np.full(count, cloth.thickness))
        friction.append(np.full(count, cloth.friction))
        anchor_distances.append(anchor_distance)
        ranges.append(ClothRange(cloth.path, offset, count))
        offset += count

    if len(stitches):
        all_points = np.concatenate(positions)
        add_constraints(stitches, point_distances(all_points, stitches[:, 0], stitches[:, 1]), 0.0, STITCH)

    # Constraints with both ends pinned can never move anything: drop them, from each part
    # before they are joined (only the parts that have such: the mesh's constraints along a
    # pinned edge; ~2.5 -> ~0.35 s for the 1M-point grid's 16M constraints).
    inv_mass_all = np.concatenate(inv_masses)
    free = inv_mass_all > 0
    parts = [constraint_points, rest_lengths, compliances, kinds, solve_groups, directions]
    for index, ends in enumerate(constraint_points):
        movable = free[ends[:, 0]] | free[ends[:, 1]]
        if not movable.all():
            for part in parts:
                part[index] = part[index][movable]
    points, rest, compliance, kind, group, direction = (np.concatenate(part) for part in parts)
    points = points.astype(np.int32, copy=False)  # int32 already unless a part's offset outgrew it
    level = -group  # the coarse level, 0 for the mesh's constraints
    # Long-range levels coarse to fine before the mesh's own constraints: like a multigrid
    # V-cycle's way down, each level starts from one its ancestors already settled. Within
    # a level, one group per kind of limit and per compliance (stiffest first): the solver
    # passes a colour's compliance as a number, keeps lambdas for compliant colours only and
    # reads an anchored colour's limits from the points' anchor distances. A level's
    # tethers (to the anchor itself) go first (one colour: they share only the anchors),
    # so that the rest of the level pulls towards points already in place (hanging grid,
    # 10 x 1, end of the swing, mixed in -> first: 64^2 1.79% -> 1.49%, 256^2 4.49% -> 3.33%).
    # Seam stitches last: closed at every pass's end, so that a seam does not open (the two-panel
    # curtain hanging from one: 2.2 mm mixed in with the stretch, tests/test_stitches.py).
    to_anchor = kind == TETHER
    group = distinct_row_ids([group, kind == ANCHORED, ~to_anchor, kind == STITCH, compliance, direction])
    order, offsets = colour_in_groups(movable_points_only(points, inv_mass_all), group)
    if sort_within_colours:
        order = order[sorted_within_colours(points[order], offsets)]
    colour_level = level[order[offsets[:-1]]].astype(np.int64) if len(order) else np.zeros(0, dtype=np.int64)
    return Model(
        particle_position=np.concatenate(positions),
        particle_velocity=np.concatenate(velocities),
        particle_mass=np.concatenate(masses),
        particle_inv_mass=inv_mass_all,
        particle_damping=np.concatenate(damping),
        particle_thickness=np.concatenate(thickness),
        particle_friction=np.concatenate(friction),
        constraint_points=points[order],
        constraint_rest_length=rest[order],
        constraint_compliance=compliance[order],
        constraint_kind=kind[order],
        colour_offsets=offsets,
        colliders=colliders,
        gravity=np.asarray(scene.settings.gravity, dtype=np.float64),
        cloths=ranges,
        collision_ignored=collision_ignored,
        attachment_point=np.concatenate(attached_points or [np.zeros(0)]).astype(np.int32),
        attachment_local=np.concatenate(attached_local or [np.zeros((0, 3))]),
        attachment_target=np.concatenate(attached_target or [np.zeros(0)]).astype(np.int32),
        attachment_targets=targets,
        surface_attachment_point=np.concatenate(surface_points or [np.zeros(0)]).astype(np.int32),
        surface_attachment_mesh=np.concatenate(surface_meshes or [np.zeros(0)]).astype(np.int32),
        animated_pin_point=np.concatenate(animated_pins or [np.zeros(0)]).astype(np.int32),
        pin_animations=pin_animations,
        hinge_points=np.concatenate(hinge_points).astype(np.int32).reshape(-1, 4),
        hinge_rest_angle=np.concatenate(hinge_rest_angles),
        particle_anchor_distance=np.concatenate(anchor_distances),
        pose_substeps=scene.settings.pose_substeps,
        prolongation=merge_prolongation(prolongations, colour_level),
        cloths_by_direction=tuple(by_direction_paths),
        self_collision_triangles=_seamed(np.concatenate(self_collision_triangles or [np.zeros((0, 3))]), stitches,
                                         len(inv_mass_all)).astype(
            np.int32).reshape(-1, 3),
        particle_air=np.concatenate(air).astype(np.float64),
        air_triangles=np.concatenate(air_triangles or [np.zeros((0, 3))]).astype(np.int32).reshape(-1, 3),
        wind=np.asarray(scene.wind, dtype=np.float64).reshape(-1, 3),
        turbulence=scene.turbulence,
    )


DIRECTION_CLASSES = 8  # the commonest index offsets a structured mesh's pairs are grouped by


def distinct_row_ids(columns: list[np.ndarray]) -> np.ndarray:
    """For rows made of ``columns`` (equal lengths), each row's rank among the distinct rows
    in lexicographic order (the first column first): ``np.unique(np.column_stack(columns),
    axis=0, return_inverse=True)[1]``, which sorts whole rows and took 80 s for the 1M-point
    grid's 16M constraints; here each column becomes a rank of its own (an integer column
    its offset from its least value, any other its place among its sorted values), the
    ranks one integer key, and the key its rank among the keys present (``ranks_among_distinct``:
    2.7 s there with two sorts, 0.7 s without)."""
    key = np.zeros(len(columns[0]), dtype=np.int64)
    combinations = 1
    for column in columns:
        column = np.asarray(column).reshape(-1)
        least = 0
        if column.dtype.kind in "biu" and len(column):
            least = int(column.min())
            rank, radix = column, int(column.max()) - least + 1
        else:
            rank, radix = ranks_among_distinct(column)
            radix = max(radix, 1)
        combinations *= radix
        if combinations >= 2 ** 62:
            raise ValueError("too many combinations of values for one integer key")
        # key * radix + (column - least), in place: no 16M-entry temporaries (1.3 -> 0.9 s for the
        # 1M-point grid). Exact: int64 wraps modulo 2^64 and the key stays below 2^62.
        key *= radix
        np.add(key, rank, out=key, casting="unsafe")
        key -= least
    return ranks_among_distinct(key, combinations)[0]


def ranks_among_distinct(values: np.ndarray, bound: int | None = None) -> tuple[np.ndarray, int]:
    """(each value's rank among the distinct values in ascending order, how many there are):
    ``np.unique(values, return_inverse=True)``'s inverse and length, without its sort where
    that can be avoided: non-negative integers below ``bound`` (not much above the count)
    by marking those present, values that come in long runs of equals (a constraint kind's
    compliance) by their runs."""
    values = np.asarray(values).reshape(-1)
    if bound is not None and values.dtype.kind in "iu" and 0 < bound <= 4 * len(values) + 65536:
        present = np.zeros(bound, dtype=bool)
        present[values] = True
        rank_of = np.cumsum(present) - 1
        return rank_of[values], int(rank_of[-1]) + 1
    if len(values) > 1:
        run_starts = np.concatenate([[0], np.flatnonzero(values[1:] != values[:-1]) + 1])
        if len(run_starts) * 8 <= len(values):
            distinct, run_rank = np.unique(values[run_starts], return_inverse=True)
            return np.repeat(run_rank.reshape(-1), np.diff(np.append(run_starts, len(values)))), len(distinct)
    distinct, rank = np.unique(values, return_inverse=True)
    return rank.reshape(-1), len(distinct)


def direction_classes(pairs: np.ndarray, covered: float = 0.99) -> np.ndarray:
    """A class for each of one mesh's ``pairs`` (its edges, or its hinges' far points) where
    the mesh is structured: 1 + the rank of the pair's index offset |j - i| among the
    DIRECTION_CLASSES commonest, where those cover at least ``covered`` of the pairs (a grid
    numbered row by row: a few offsets, one a direction), DIRECTION_CLASSES + 1 for the
    rest; all 0 for an unstructured mesh. Coloured one class at a time, each colour of a grid
    pairs every point with its neighbour in one direction (two colours a direction, as many
    as the mixed colouring's), and a warp's 32 constraints read two runs of neighbouring
    points: 24-25 32-byte sectors a warp on the 256^2 grid's stretch colours (the diagonal's
    37) instead of 26-31, 32-42 on its bending colours instead of 50."""
    classes = np.zeros(len(pairs), dtype=np.int64)
    if not len(pairs):
        return classes
    offset = np.abs(pairs[:, 1].astype(np.int64) - pairs[:, 0])
    values, inverse, counts = np.unique(offset, return_inverse=True, return_counts=True)
    commonest = np.argsort(-counts, kind="stable")[:DIRECTION_CLASSES]
    if counts[commonest].sum() < covered * len(pairs):
        return classes
    rank = np.full(len(values), DIRECTION_CLASSES + 1)
    rank[commonest] = np.arange(1, len(commonest) + 1)
    return rank[inverse.reshape(-1)]


def particle_model(positions, *, masses, constraints=(), rest_lengths=None, compliance=0.0, velocities=None,
                   gravity=(0.0, -9.81, 0.0), damping=0.0, thickness=0.005, friction=0.5, colliders=()) -> Model:
    """A Model of free particles and distance constraints, without a mesh (tests, benchmarks).

    ``masses`` [kg] per particle, 0 for pinned; ``constraints`` (m, 2) point pairs
    with ``rest_lengths`` [m] (default: the distances at ``positions``).
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    masses = np.asarray(masses, dtype=np.float64)
    n = len(positions)
    inv_mass = np.divide(1.0, masses, out=np.zeros(n), where=masses > 0)
    pairs = np.asarray(constraints, dtype=np.int32).reshape(-1, 2)
    if rest_lengths is None:
        rest_lengths = point_distances(positions, pairs[:, 0], pairs[:, 1])
    order, offsets = colour_offsets(colour_constraints(pairs))
    return Model(
        particle_position=positions,
        particle_velocity=np.zeros_like(positions) if velocities is None else np.asarray(velocities, float),
        particle_mass=masses,
        particle_inv_mass=inv_mass,
        particle_damping=np.full(n, float(damping)),
        particle_thickness=np.full(n, float(thickness)),
        particle_friction=np.full(n, float(friction)),
        constraint_points=pairs[order],
        constraint_rest_length=np.asarray(rest_lengths, dtype=np.float64)[order],
        constraint_compliance=np.full(len(pairs), float(compliance)),
        constraint_kind=np.full(len(pairs), STRETCH, dtype=np.int8),
        colour_offsets=offsets,
        colliders=prepared_colliders(list(colliders), float(thickness)),
        gravity=np.asarray(gravity, dtype=np.float64),
        cloths=[ClothRange("/particles", 0, n)],
    )


def _at_or_under(path: str, ancestor: str) -> bool:
    """Whether prim path ``path`` is ``ancestor`` or lies under it."""
    return path == ancestor or path.startswith(ancestor.rstrip("/") + "/")


def filtered_pairs(cloths, colliders) -> np.ndarray | None:
    """(cloths, colliders) bool: True where a cloth and a collider do not collide, as UsdPhysics'
    FilteredPairsAPI says: the cloth's physics:filteredPairs names the collider or a prim above it
    (each prim of a merged mesh's surface, its ``merged_paths``), or the collider's names the
    cloth or a prim above it (each prim of a merged surface's: its ``filtered_paths`` are those
    its prims share); or as its collision groups say (its ``group_filtered_paths``, each prim of
    a merged surface). None where no pair is filtered (no work for a feature no prim asks
    for)."""
    if not any(c.filtered_paths or c.group_filtered_paths for c in cloths) \
            and not any(c.filtered_paths for c in colliders):
        return None
    ignored = np.zeros((len(cloths), len(colliders)), dtype=bool)
    for i, cloth in enumerate(cloths):
        kept_from = cloth.filtered_paths + cloth.group_filtered_paths
        for j, collider in enumerate(colliders):
            paths = collider.merged_paths or (collider.path,)
            ignored[i, j] = ((bool(kept_from) and all(any(_at_or_under(p, target) for target in kept_from)
                                                      for p in paths))
                             or any(_at_or_under(cloth.path, target) for target in collider.filtered_paths))
    return ignored if ignored.any() else None


def _without_colliders_no_cloth_meets(cloths, colliders):
    """(colliders, their ``filtered_pairs`` table) without the colliders that every cloth's
    filtered pairs keep it from (a render mesh beside its proxy): no pass for them at all. A
    collider that some cloth is attached to stays (its surface is followed)."""
    ignored = filtered_pairs(cloths, colliders)
    if ignored is None:
        return colliders, None
    targets = {cloth.attachment_target for cloth in cloths}
    kept = ~ignored.all(axis=0) | np.array([c.path in targets for c in colliders])
    ignored = ignored[:, kept]
    return [c for c, keep in zip(colliders, kept) if keep], ignored if ignored.any() else None


def morton_order(points: np.ndarray, cloths: list[ClothRange]) -> np.ndarray:
    """A permutation that lays each cloth's points along a Z-order (Morton) curve of
    their rest positions, cloth by cloth: new index k holds old point order[k]."""
    order = np.arange(len(points))
    for cloth in cloths:
        span = slice(cloth.start, cloth.start + cloth.count)
        local = points[span]
        low, size = local.min(axis=0), np.ptp(local, axis=0).max()
        cells = np.floor((local - low) / max(size, 1e-30) * (2**20 - 1)).astype(np.uint64)
        code = np.zeros(len(local), dtype=np.uint64)
        for bit in range(20):
            for axis in range(3):
                code |= ((cells[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
        order[span] = cloth.start + np.argsort(code, kind="stable")
    return order


def sorted_within_colours(constraint_points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """A permutation that sorts the constraints inside each colour by their lower point
    (stable), the colours kept in place: neighbouring threads of a pass then touch
    neighbouring points. (The order inside a colour changes no result: no two of its
    constraints share a point that moves.)"""
    parts = [a + np.argsort(constraint_points[a:b].min(axis=1), kind="stable")
             for a, b in zip(offsets[:-1].tolist(), offsets[1:].tolist())]
    return np.concatenate(parts or [np.zeros(0, dtype=np.int64)]).astype(np.int64)


def reorder_particles(model: Model, order: np.ndarray) -> Model:
    """The same model with its particles renumbered: new particle k is old particle
    ``order[k]`` (each cloth's points kept within its range). Constraints keep their
    colours and order of colours, so Gauss-Seidel does the same work; inside a colour
    (no two constraints share a point that moves, so their order changes nothing) they
    are sorted by their lower new point (``sorted_within_colours``).

    For layout experiments (``usdcloth bench --order``): the cache writer expects each
    prim's points in the prim's order."""
    order = np.asarray(order, dtype=np.int64)
    new_index = np.empty_like(order)
    new_index[order] = np.arange(len(order))
    points = new_index[model.constraint_points].astype(np.int32)
    sorted_order = sorted_within_colours(points, model.colour_offsets)
    return replace(
        model,
        particle_position=model.particle_position[order],
        particle_velocity=model.particle_velocity[order],
        particle_mass=model.particle_mass[order],
        particle_inv_mass=model.particle_inv_mass[order],
        particle_damping=model.particle_damping[order],
        particle_thickness=model.particle_thickness[order],
        particle_friction=model.particle_friction[order],
        particle_anchor_distance=model.particle_anchor_distance[order],
        constraint_points=points[sorted_order],
        constraint_rest_length=model.constraint_rest_length[sorted_order],
        constraint_compliance=model.constraint_compliance[sorted_order],
        constraint_kind=model.constraint_kind[sorted_order],
        attachment_point=new_index[model.attachment_point].astype(np.int32),
        surface_attachment_point=new_index[model.surface_attachment_point].astype(np.int32),
        animated_pin_point=new_index[model.animated_pin_point].astype(np.int32),
        hinge_points=new_index[model.hinge_points].astype(np.int32).reshape(-1, 4),
        self_collision_triangles=new_index[model.self_collision_triangles].astype(np.int32).reshape(-1, 3),
        particle_air=model.particle_air[order],
        air_triangles=new_index[model.air_triangles].astype(np.int32).reshape(-1, 3),
        prolongation=None if model.prolongation is None else replace(
            model.prolongation, point=new_index[model.prolongation.point].astype(np.int32),
            corner=new_index[model.prolongation.corner].astype(np.int32)),
    )
