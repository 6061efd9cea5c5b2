"""Cloth points against triangle-mesh colliders, through each mesh's BVH (wp.Mesh).

Meshes are queried in their own canonical frame (world = R local + t, a pose
per substep boundary), so a rigidly moving mesh needs no refit: the point's
start and end positions are taken into the mesh's start and end frames and
the relative motion is what is tested. Per point and mesh:

1. Swept test: a ray along the relative motion p_prev -> p, for a move longer
   than ``margin`` or one that ends inside (or, for an open mesh, on the other
   side from its start). Hitting the front of a face (or either side of an open mesh)
   within the motion means the point crossed the surface: it is put back on
   the side it came from, onto the face's plane offset by ``margin``, keeping
   its tangential motion. Nothing tunnels, however fast the collider.
2. Proximity: the closest point c within ``margin``; the point is pushed to
   distance ``margin`` along the outward direction (for a closed mesh, the
   side is the mesh's inside/outside sign; for an open mesh, the side the
   point started on). Both sides are the sign of the angle-weighted normals at
   the closest feature (``wp.mesh_query_point_sign_normal``), a surface's own
   side at an edge, where one face's plane is not; the model orients an open
   mesh's faces consistently for it (``mesh_topology.orient_consistently``), panels that
   meet or lie within the contact distance of each other as one surface
   (``mesh_topology.oriented_across_seams``).
3. Inside a closed mesh: only a point that starts the run intersecting can be
   there (afterwards the swept test stops every crossing), so in the first
   frame a solver steps, before each pass, a point inside the mesh's bounds and
   not near its surface gets the closest point with the ray-vote sign; if
   inside, it goes out to ``margin`` and its start position moves with it,
   adding no velocity (``push_out_started_inside``: a kernel of its own, launched
   in that frame only, so that the pass every frame runs does not carry its
   registers).

With the contact strain limit, each point's contact face and side from the first
pass (``contact_state``) is kept for the second, frictionless one
(``reuse_contact_faces``): after the limit pass has moved the points a little, a
point still over the inside of its face is pushed off that face again without a
BVH query (``kept_face_contact``); the others take the whole pass again. A rigid mesh's
contact faces are carried into the next substep too (``carry_contact_faces``): a point resting
on a face, barely moving, is pushed off it again in the next substep's first pass, friction
included (``collide_meshes`` gives the bounds that keep it from a nearer face in a crease).

Points far from a rigid mesh skip it (``far_from_mesh``): each point and mesh keeps a
clearance, a lower bound on how far beyond the margin the point's start-of-substep
position lies from the surface. The nearest distance moves by at most the point's
own move, so while the clearance exceeds what a pass could reach, neither the query
nor the ray could find the surface and the pass leaves the point exactly as a full
pass would. A pass's end carries the bound over
(clearance minus the move) or, where it runs out, measures it again with one query
reaching ``CLEARANCE_LOOKAHEAD`` times (move + margin) beyond the margin. It is kept
in the same int a kept contact face uses (``contact_state``), so it costs no memory
where the contact strain limit is on. On by default on the CPU only: on a GPU it measured
slower (``colliders.skips_far_points_by_default``).

A deforming mesh (time-sampled points) is interpolated between its frame
samples at every substep and its BVH refit, not rebuilt; a point's start
position is carried with the velocity of the surface nearest to it, so the
tests above see the motion relative to the surface. Friction acts on the
motion relative to the mesh, as for analytic colliders.
"""

import warp as wp

from .collide import drop_clearances, into_collider_frame, pair_ignored, pose_local, respond_in_collider_frame

NO_HIT = wp.constant(1.0e30)
# The swept ray starts this far [m] behind the start position, so that a point
# resting exactly on the surface still sees the face it is about to cross.
SWEEP_BACKOFF = wp.constant(1.0e-4)
# A point's clearance from a mesh is kept in whole micrometres, rounded down (``clearance_code``).
CLEARANCE_UNIT = wp.constant(1.0e-6)
CLEARANCE_MAX = wp.constant(1000.0)
# How far beyond the margin a pass's end looks when it measures a point's clearance again, in
# multiples of the point's move that substep plus the margin (farther costs the query more; nearer
# runs out sooner).
CLEARANCE_LOOKAHEAD = wp.constant(8.0)
# A substep's first pass pushes a point off its carried contact face where that leaves it within
# this share of the margin of its start position (``collide_meshes``).
CARRIED_REACH_SHARE = wp.constant(0.25)
# A ``contact_state`` entry of SIDE_ONLY + ``contact_code``: the side of an open mesh's face that the
# substep before's last pass put a point on, without the face for reuse (the point moved too far
# to carry it); the next substep's start lies on that side (``open_mesh_sides``). Codes of faces
# below 2^29 stay under it (mesh_colliders.MESH_COLLIDER_TRIANGLES_MOST refuses larger meshes).
SIDE_ONLY = wp.constant(1 << 30)
# Registers a thread of the mesh pass may use on CUDA: 128 lets 4 blocks of 128 threads share an
# SM (16 warps; the 167 the compiler picks leave room for 3), its stack 432 -> 576 B a thread
# (the spill, which L1 and L2 mostly keep). The settled 1024^2 drape over 100k triangles on an
# H100: 12.06 -> 11.40 ms a frame (collisions 5.76 -> 5.09 ms); the 256^2 one 1-2% slower; 96
# and 80 gain 1-2% more at 1024^2 and lose 4-8% at 256^2 (BENCHMARKS.md, thirteenth GPU run).
MESH_PASS_MAX_REGISTERS = 128


@wp.func
def outward_direction(p: wp.vec3, closest: wp.vec3, face_normal: wp.vec3, side: float, on_side: bool,
                      on_side_by_normals: bool):
    """Unit vector from the surface towards the side the point belongs on (``side``
    times the face normal): the direction between the point and its closest point
    (flipped when the point is on the wrong side) where that agrees with the face or
    ``on_side_by_normals``, else the face normal times ``side`` (for points on the surface).

    ``on_side_by_normals``: the point is on its side of the mesh by the mesh's own sign (the
    angle-weighted normals of the closest feature: outside a closed mesh, or an open one's
    side its start lay on), so p - closest is the way out wherever it leans. At a convex edge
    the two faces' distances tie to round-off and the query may return either; a point a
    hair behind the returned face's plane (over the other face) would otherwise be pushed
    along that face's normal by the whole margin: sideways (the props sample: 5 mm along a
    ramp's end face, 14% strain in one frame)."""
    d = p - closest
    if not on_side:
        d = -d
    length = wp.length(d)
    if length > 1.0e-9:
        n = d / length
        if wp.dot(n, face_normal) * side > 0.0 or on_side_by_normals:
            return n
    return face_normal * side


@wp.func
def closest_point_on_triangle(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """The point of triangle abc nearest p [m] and whether it lies inside the face, not on
    an edge or a vertex (Ericson, Real-Time Collision Detection, 5.1.5: p's Voronoi
    region among the vertices, edges and face). Returns (point, inside)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a, False
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b, False
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + ab * (d1 / (d1 - d3)), False
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c, False
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + ac * (d2 / (d2 - d6)), False
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))), False
    denominator = 1.0 / (va + vb + vc)
    return a + ab * (vb * denominator) + ac * (vc * denominator), True


@wp.func
def contact_code(face: int, side: float):
    """A contact face and the side of it a point belongs on, as one int: 2 face for the
    front (side +1), 2 face + 1 for the back; -1 for no contact."""
    if side < 0.0:
        return 2 * face + 1
    return 2 * face


@wp.func
def side_of_code(code: int):
    """The side (+1 the face's front, -1 its back) of a ``contact_code`` >= 0."""
    return 1.0 - 2.0 * float(code % 2)


@wp.func
def clearance_of(state: int):
    """The clearance [m] a ``contact_state`` entry holds: for state <= -2, (-1 - state)
    micrometres; 0 for -1 (none known) and for a contact face (state >= 0)."""
    if state >= -1:
        return 0.0
    return float(-1 - state) * CLEARANCE_UNIT


@wp.func
def clearance_code(clearance: float):
    """The ``contact_state`` entry for a clearance [m]: -1 - whole micrometres (rounded down,
    so never more than the bound; at most CLEARANCE_MAX)."""
    return -1 - int(wp.min(wp.max(clearance, 0.0), CLEARANCE_MAX) / CLEARANCE_UNIT)


@wp.func
def round_off(p: wp.vec3):
    """What float32 round-off may take off a distance computed near p [m]: 1e-6 m plus 1e-6
    of p's largest coordinate (about 8 float32 steps there)."""
    return 1.0e-6 + 1.0e-6 * wp.max(wp.max(wp.abs(p[0]), wp.abs(p[1])), wp.abs(p[2]))


@wp.func
def far_from_mesh(clearance: float, travel: float, p: wp.vec3):
    """Whether a point whose start position lies at least margin + ``clearance`` [m] from a
    rigid mesh, and which has moved ``travel`` [m] since (to p, in the mesh's frame), can get
    nothing from the mesh this pass: the query reaches margin from p, the swept ray covers the
    move and SWEEP_BACKOFF behind its start, all within travel + backoff of the start, so
    clearance > travel + backoff (+ round-off) keeps the surface out of both."""
    return clearance > travel + SWEEP_BACKOFF + round_off(p)


@wp.func
def substep_move(
    x: wp.vec3, x_start: wp.vec3, mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3), substep: int, c: int,
):
    """How far [m] a point moved over substep ``substep`` relative to mesh ``c``: from x_start
    in the mesh's frame at the substep's start to x in its frame at the end; and p_end, x in
    the mesh's frame at the end."""
    p_end = pose_local(x, mesh_rotation, mesh_translation, substep + 1, c)
    return wp.length(p_end - pose_local(x_start, mesh_rotation, mesh_translation, substep, c)), p_end


@wp.func
def carried_clearance(
    mesh: wp.uint64, state: int, x: wp.vec3, x_start: wp.vec3, mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3), substep: int, c: int, margin: float, measure: bool,
):
    """The ``contact_state`` entry of a point at a substep's end, x [m], for the next substep
    (a rigid mesh's): -1 after a contact (``state`` >= 0); else the clearance
    carried over, c' = c - |p_end - p_start| (the nearest distance moves by at most the
    point's move), or, where that runs out or ``measure`` (the
    start position was pushed, so c no longer bounds it, or the first frame, whose passes
    skip nothing), measured again: the distance beyond
    ``margin`` to the surface within margin + L, L = CLEARANCE_LOOKAHEAD (move + margin), or L
    if none is that near; less round-off each time."""
    if state >= 0:
        return -1
    move, p_end = substep_move(x, x_start, mesh_rotation, mesh_translation, substep, c)
    clearance = clearance_of(state) - move - round_off(p_end)
    if measure or clearance <= 0.0:
        lookahead = CLEARANCE_LOOKAHEAD * (move + margin)
        query = wp.mesh_query_point_no_sign(mesh, p_end, margin + lookahead)
        clearance = lookahead
        if query.result:
            clearance = wp.length(p_end - wp.mesh_eval_position(mesh, query.face, query.u, query.v)) - margin
        clearance = clearance - round_off(p_end)
    return clearance_code(clearance)


@wp.func
def kept_face_contact(mesh: wp.uint64, code: int, p: wp.vec3, margin: float):
    """In the mesh's frame: p pushed out to distance ``margin`` from the face of ``code``
    (``contact_code``), on the side it was put, where p lies over that face's inside:
    there the face is the nearest one, as it was when a pass found it, for a point moved
    by a fraction of an edge since (on a convex stretch of the surface exactly so: the
    mesh lies behind the face's plane). Returns (p, the outward normal n, the push
    depth = margin - (p - c) . n (< 0: p is farther than margin, and left where it is),
    whether p is over the face: False for no kept face, or p over the face's edges or
    corners, where a neighbour may be nearer)."""
    if code < 0:
        return p, wp.vec3(0.0), 0.0, False
    face = code // 2
    side = side_of_code(code)
    # mesh_get_point takes a face-vertex index (it reads the mesh's index array itself).
    closest, over_face = closest_point_on_triangle(p, wp.mesh_get_point(mesh, 3 * face),
                                                   wp.mesh_get_point(mesh, 3 * face + 1),
                                                   wp.mesh_get_point(mesh, 3 * face + 2))
    if not over_face:
        return p, wp.vec3(0.0), 0.0, False
    face_normal = wp.mesh_eval_face_normal(mesh, face)
    normal = outward_direction(p, closest, face_normal, side, wp.dot(p - closest, face_normal) * side >= 0.0, False)
    depth = margin - wp.dot(p - closest, normal)
    if depth > 0.0:
        return p + normal * depth, normal, depth, True
    return p, normal, depth, True


@wp.func
def open_mesh_sides(mesh: wp.uint64, face: int, end_sign: float, p: wp.vec3, p_previous: wp.vec3,
                    closest: wp.vec3, face_normal: wp.vec3, reach: float, start_code: int,
                    face_piece: wp.array(dtype=int), face_start: int):
    """For a point near an open mesh, at p [m] at the end of its move from p_previous, p's
    closest point ``closest`` on face ``face`` (normal ``face_normal``; ``end_sign`` the
    query's angle-weighted sign at p): (the side its start lies on, +1 for the faces' front;
    whether p is on that side; whether both come from the surface's sides rather than the
    face's plane).

    Where p and p_previous both lie over the face's inside, that face's plane is the surface's
    side for both. Elsewhere (near the face's edges) p's side is ``end_sign`` (the model orients
    an open mesh's faces consistently, so that within a piece a front is every face's) and the
    start's is the side of ``start_code``, the ``contact_code`` a pass put p_previous on (this
    substep's pass before, or the substep before's last one: the start has not moved since),
    or else, with none, the sign of the angle-weighted normals at the start's own closest
    feature, within ``reach`` [m], from a second query; either only where its face lies in the
    face's piece (``face_piece[face_start + f]``, ``mesh_topology.oriented_across_seams``), whose front is
    the same. Else, or with neither, the face's plane is the side, as over its inside. A 64 x 64
    cloth landed on benchmarks/mesh_edges_ab's open roof: 2908 second queries a frame without
    the codes, 172 with them, the same points bit for bit. At a convex edge one face's plane is
    not the surface's side: the two faces' distances tie to round-off there, and a start a hair
    behind the other face's plane read as that face's back let a point sliding over a ridge
    through (tests/test_mesh_colliders.py); across the seam of two pieces, one authored upside
    down, the start's side from the other piece sent points sliding over it through."""
    a = wp.mesh_get_point(mesh, 3 * face)
    b = wp.mesh_get_point(mesh, 3 * face + 1)
    c = wp.mesh_get_point(mesh, 3 * face + 2)
    # Only whether each lies over the face's inside (the closest points themselves are unused).
    _end_closest, end_over = closest_point_on_triangle(p, a, b, c)
    _start_closest, start_over = closest_point_on_triangle(p_previous, a, b, c)
    if not (end_over and start_over):
        piece = face_piece[face_start + face]
        if start_code >= 0:  # a code, so a face to look up
            if face_piece[face_start + start_code // 2] == piece:
                known_side = side_of_code(start_code)
                return known_side, end_sign == known_side, True
        start = wp.mesh_query_point_sign_normal(mesh, p_previous, reach)
        if start.result and face_piece[face_start + start.face] == piece:
            return start.sign, end_sign == start.sign, True
    side = wp.sign(wp.dot(p_previous - closest, face_normal))
    if side == 0.0:
        side = 1.0
    return side, wp.dot(p - closest, face_normal) * side >= 0.0, False


@wp.func
def distance_to_segment(q: wp.vec3, a: wp.vec3, b: wp.vec3):
    """|q - c| [m], c the point of the segment a..b nearest q: c = a + t (b - a),
    t = clamp((q - a) . (b - a) / |b - a|^2, 0, 1) (a for a segment of no length)."""
    ab = b - a
    t = float(0.0)
    length_sq = wp.dot(ab, ab)
    if length_sq > 0.0:
        t = wp.clamp(wp.dot(q - a, ab) / length_sq, 0.0, 1.0)
    return wp.length(q - (a + ab * t))


@wp.func
def through_a_gap(mesh: wp.uint64, face: int, gap_sides: int, q: wp.vec3, reach: float):
    """Whether q [m, the mesh's frame] lies within ``reach`` [m] of a side of ``face`` that runs
    along a gap its panel was joined across (bit k of ``gap_sides``: the side from corner k to
    corner k + 1, ``mesh_topology.SeamedMesh.gap_sides``): where a swept ray that passed between
    two such panels meets the far one."""
    near = bool(False)
    for k in range(3):
        if (gap_sides >> k) & 1 != 0:
            a = wp.mesh_get_point(mesh, 3 * face + k)
            b = wp.mesh_get_point(mesh, 3 * face + (k + 1) % 3)
            if distance_to_segment(q, a, b) <= reach:
                near = True
    return near


@wp.func
def mesh_contact_local(mesh: wp.uint64, closed: int, p: wp.vec3, p_previous: wp.vec3, margin: float,
                       start_code: int, face_piece: wp.array(dtype=int), face_welded_piece: wp.array(dtype=int),
                       face_gap_sides: wp.array(dtype=int), face_start: int, join_gap: float):
    """In the mesh's frame: return (pushed p, push of the start position, normal, depth,
    ``contact_code`` of the face pushed off, -1 for none). ``start_code``: the contact code a
    pass put p_previous on, or < 0 for none; ``face_piece``, ``face_start``: the mesh's
    triangles' pieces (``open_mesh_sides``), ``face_welded_piece`` theirs before the gaps' joins,
    ``face_gap_sides`` which of their sides run along such a gap (``through_a_gap``), at most
    ``join_gap`` [m] wide."""
    code = int(-1)
    depth = float(0.0)
    normal = wp.vec3(0.0)
    previous_push = wp.vec3(0.0)
    motion = p - p_previous
    travel = wp.length(motion)
    query = wp.mesh_query_point_sign_normal(mesh, p, margin)
    # The swept ray only where the move could have crossed the surface: longer than the
    # margin, or ending inside (closed) or on the other side of the nearest face (open). A
    # shorter move that crosses ends within margin of the surface, so the query finds it.
    # Most points in contact move far less than the margin a substep (the rock sample: the
    # same positions bit for bit, 1.37x faster a frame on the CPU).
    closest = wp.vec3(0.0)
    face_normal = wp.vec3(0.0)
    if query.result:
        closest = wp.mesh_eval_position(mesh, query.face, query.u, query.v)
        face_normal = wp.mesh_eval_face_normal(mesh, query.face)
    # The side the point belongs on: outside a closed mesh; an open surface has no inside, so
    # the side it started on.
    side = float(1.0)
    on_side = query.sign > 0.0
    by_normals = closed != 0
    if query.result and closed == 0:
        side, on_side, by_normals = open_mesh_sides(mesh, query.face, query.sign, p, p_previous, closest,
                                                    face_normal, margin + travel + SWEEP_BACKOFF, start_code,
                                                    face_piece, face_start)
    sweep = travel > margin
    if travel > 0.0 and not sweep and query.result:
        sweep = not on_side
        if not by_normals:
            sweep = wp.dot(p_previous - closest, face_normal) * wp.dot(p - closest, face_normal) <= 0.0
    crossed = False
    if sweep:
        direction = motion / travel
        ray = wp.mesh_query_ray(mesh, p_previous - direction * SWEEP_BACKOFF, direction, travel + SWEEP_BACKOFF)
        # An open mesh's face of a panel joined across a gap to the start's
        # (mesh_topology.joined_across_gaps), met from behind where a pass put the start in front,
        # by the gap: the ray went under the near panel's edge, through the gap, not through the
        # surface; the push below keeps the side. Elsewhere such a hit is a crossing: a point that
        # went round a fold's free edge, the fold one welded piece or two panels joined at its
        # bend. The ray passed within the gap's width of the met panel's side along the gap, and
        # meets the panel at most its own length further on.
        if ray.result and closed == 0 and start_code >= 0:
            met = face_start + ray.face
            start_face = face_start + start_code // 2
            if face_piece[met] == face_piece[start_face] and face_welded_piece[met] != face_welded_piece[start_face]:
                if wp.sign(ray.sign) != side_of_code(start_code):
                    met_at = p_previous + direction * (ray.t - SWEEP_BACKOFF)
                    if through_a_gap(mesh, ray.face, face_gap_sides[met], met_at, join_gap + travel + SWEEP_BACKOFF):
                        ray.result = False
        if ray.result and (ray.sign > 0.0 or closed == 0):
            side = wp.sign(ray.sign)
            normal = ray.normal * side
            # Back onto the crossed face's plane, margin off it; the tangential
            # motion stays, for friction to judge.
            hit = p_previous + direction * (ray.t - SWEEP_BACKOFF)
            depth = margin - wp.dot(p - hit, normal)
            p = p + normal * depth
            crossed = True
            code = contact_code(ray.face, side)
    if not crossed:
        if query.result:
            normal = outward_direction(p, closest, face_normal, side, on_side, by_normals and on_side)
            separation = wp.dot(p - closest, normal)
            if separation < margin:
                depth = margin - separation
                p = p + normal * depth
                if closed != 0 and query.sign < 0.0:
                    previous_push = normal * depth
                code = contact_code(query.face, side)
    return p, previous_push, normal, depth, code


@wp.func
def inside_box(p: wp.vec3, lower: wp.vec3, upper: wp.vec3):
    """Whether p lies strictly inside the axis-aligned box lower..upper [m]."""
    return (p[0] > lower[0] and p[1] > lower[1] and p[2] > lower[2]
            and p[0] < upper[0] and p[1] < upper[1] and p[2] < upper[2])


@wp.func
def query_closed_mesh(mesh: wp.uint64, closed: int, p: wp.vec3):
    """The closest point of the whole closed mesh to p [m] (in its frame), with p's inside or
    outside: the sign by ray votes, or for ``closed`` 2, a solid with holes, by the winding number,
    which a ray through a hole does not fool (the mesh built with ``support_winding_number``)."""
    if closed == 2:
        return wp.mesh_query_point_sign_winding_number(mesh, p, NO_HIT)
    return wp.mesh_query_point(mesh, p, NO_HIT)


@wp.func
def push_out_from_deep_inside(mesh: wp.uint64, closed: int, p: wp.vec3, margin: float):
    """In a closed mesh's frame, for a point p [m] with no surface within ``margin``: where the
    closest point c of the whole mesh (``query_closed_mesh``) has p inside, p goes to c + n
    margin, n the outward direction at c, and on out to the margin from any face nearer than that
    there (beside an edge, a hole's rim), so that the pass after has nothing to push and the start,
    moved as far, gains no velocity. Returns (pushed p, the push m of p and its start position,
    m / |m|, |m|; |m| 0: p is outside, and left where it is)."""
    deep = query_closed_mesh(mesh, closed, p)
    if deep.result and deep.sign < 0.0:
        closest = wp.mesh_eval_position(mesh, deep.face, deep.u, deep.v)
        normal = outward_direction(p, closest, wp.mesh_eval_face_normal(mesh, deep.face), 1.0, False, False)
        pushed = closest + normal * margin
        near = wp.mesh_query_point_no_sign(mesh, pushed, margin)
        if near.result:
            away = pushed - wp.mesh_eval_position(mesh, near.face, near.u, near.v)
            distance = wp.length(away)
            if distance > 1.0e-9:
                pushed = pushed + away * ((margin - distance) / distance)
        move = pushed - p
        depth = wp.length(move)
        if depth > 0.0:  # always, for a point at least the margin inside; no division by 0 else
            return pushed, move, move / depth, depth
    return p, wp.vec3(0.0), wp.vec3(0.0), 0.0


@wp.kernel
def push_out_started_inside(
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    particle_friction: wp.array(dtype=float),
    mesh_id: wp.array(dtype=wp.uint64),
    mesh_closed: wp.array(dtype=int),
    mesh_bounds_lower: wp.array(dtype=wp.vec3),
    mesh_bounds_upper: wp.array(dtype=wp.vec3),
    mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3),
    mesh_thickness: wp.array(dtype=float),
    mesh_friction: wp.array(dtype=float),
    particle_cloth: wp.array(dtype=int),
    ignored: wp.array2d(dtype=int),
    substep: int,
    friction_scale: float,
    count_pushed: int,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    mesh_pushed_count: wp.array(dtype=int),
):
    """The first frame's check for points that start inside a closed mesh, before each of its
    mesh passes: a movable point inside a closed mesh's bounds (over the whole run) with no
    surface within its margin, and inside the mesh, is pushed out to the margin
    (``push_out_from_deep_inside``), its start and predicted positions with it (no velocity
    added), friction mu = friction_scale (particle + mesh) / 2 on its motion relative to the
    mesh. A point within the margin of the surface is left to the pass (``mesh_contact_local``).
    With ``count_pushed`` 1 (the frame's first pass), each point pushed out of mesh c adds one
    to ``mesh_pushed_count[c]``: the points that started inside it, for a warning."""
    tid = wp.tid()
    if particle_inv_mass[tid] == 0.0:
        return
    x = particle_position[tid]
    x_previous = particle_previous[tid]
    x_predicted = particle_predicted[tid]
    for c in range(mesh_id.shape[0]):
        if mesh_closed[c] == 0 or pair_ignored(particle_cloth, ignored, tid, c):
            continue
        rotation, translation, p, p_previous = into_collider_frame(
            x, x_previous, mesh_rotation, mesh_translation, substep, c
        )
        margin = particle_thickness[tid] + mesh_thickness[c]
        if not inside_box(p, mesh_bounds_lower[c], mesh_bounds_upper[c]):
            continue
        if wp.mesh_query_point_no_sign(mesh_id[c], p, margin).result:
            continue
        p, previous_push, n, depth = push_out_from_deep_inside(mesh_id[c], mesh_closed[c], p, margin)
        if count_pushed != 0 and depth > 0.0:
            wp.atomic_add(mesh_pushed_count, c, 1)
        mu = friction_scale * 0.5 * (particle_friction[tid] + mesh_friction[c])
        x, x_previous, x_predicted = respond_in_collider_frame(
            p, p_previous, previous_push, n, depth, mu, rotation, translation, x, x_previous, x_predicted
        )
    particle_position[tid] = x
    particle_previous[tid] = x_previous
    particle_predicted[tid] = x_predicted


@wp.kernel
def interpolate_mesh_points(
    frame_start: wp.array(dtype=wp.vec3),
    frame_end: wp.array(dtype=wp.vec3),
    alpha: float,
    inv_frame_dt: float,
    mesh_points: wp.array(dtype=wp.vec3),
    mesh_velocities: wp.array(dtype=wp.vec3),
):
    """A deforming mesh at a substep's end: x = a + alpha (b - a), v = (b - a) / frame_dt,
    between the frame's two time samples a and b."""
    tid = wp.tid()
    a = frame_start[tid]
    b = frame_end[tid]
    mesh_points[tid] = a + (b - a) * alpha
    mesh_velocities[tid] = (b - a) * inv_frame_dt


@wp.func
def carry_reach(margin: float, travel: float, surface_travel: float):
    """How near a deforming mesh's surface a point's start position must be for carrying it
    with the surface to change anything [m]: R = 1.01 (margin + travel + 2 s + backoff) + 1e-6,
    with travel = |p - p_previous| and s the surface's largest move in a substep. Farther off,
    neither the query at p (within margin of it) nor the swept ray from the start, carried or
    not (its reach from the uncarried start at most travel + 2 s + backoff), meets the
    surface, so the point gets no contact either way; the 1% and 1e-6 m cover round-off."""
    return 1.01 * (margin + travel + 2.0 * surface_travel + SWEEP_BACKOFF) + 1.0e-6


@wp.kernel(cuda_max_registers=MESH_PASS_MAX_REGISTERS)
def collide_meshes(
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    particle_friction: wp.array(dtype=float),
    mesh_id: wp.array(dtype=wp.uint64),
    mesh_closed: wp.array(dtype=int),
    mesh_face_start: wp.array(dtype=int),
    mesh_face_piece: wp.array(dtype=int),
    mesh_face_welded_piece: wp.array(dtype=int),
    mesh_face_gap_sides: wp.array(dtype=int),
    mesh_join_gap: wp.array(dtype=float),
    start_sides_from_contacts: int,
    mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3),
    mesh_thickness: wp.array(dtype=float),
    mesh_friction: wp.array(dtype=float),
    mesh_deforming: wp.array(dtype=int),
    mesh_surface_travel: wp.array(dtype=float),
    mesh_skippable: wp.array(dtype=int),
    particle_cloth: wp.array(dtype=int),
    ignored: wp.array2d(dtype=int),
    first_frame: int,
    substep: int,
    dt: float,
    friction_scale: float,
    reuse_contact_faces: int,
    use_carried_faces: int,
    carried_move_share: float,
    last_pass: int,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    contact_state: wp.array2d(dtype=int),
):
    """Push each movable point out of every mesh collider, then apply friction of coefficient
    mu = friction_scale (particle + mesh) / 2 (a scale of 0: frictionless).

    ``contact_state`` (points, meshes): a pass puts each contact's ``contact_code`` there
    (>= 0); with ``reuse_contact_faces`` (the frictionless second pass) a point over the inside
    of its kept face of a rigid mesh is pushed off that face alone (``kept_face_contact``).
    With ``carried_move_share`` s > 0 the substep's ``last_pass`` keeps a rigid mesh's contact
    face for the next substep where the point moved at most s margin over the substep; that
    substep's first pass (``use_carried_faces``) pushes the point off the face, friction
    included, without a BVH query, where it has moved at most the margin since the substep's
    start (so no swept ray is needed), lies over the face's inside within the margin, and the
    push leaves it within CARRIED_REACH_SHARE (1/4) of the margin of its start. Anywhere else
    the point takes the whole pass, and the carried face is dropped (-1). A carried face is the
    nearest one only where the surface is convex. With s = 1 / (2 (n - 1)) and each frame's
    last of its n substeps querying every point (``DeviceColliders.collide``), a point's
    substep starts stay within half the margin of where the last query left it, and each
    carried pass leaves it within a quarter more; so one resting on a face (about the margin
    from it at the query, and so at least about that from every other face) reaches no other
    face before the next query finds it: a crease, an overhang or another part of the mesh.
    (Carried wherever the move was under the margin, a point sliding at 0.25-3 m/s into the
    wedge under an overhang went through the overhang: tests/test_mesh_colliders.py.)
    An entry < 0 is the point's clearance (``clearance_of``; -1: none known), and a point
    ``far_from_mesh`` skips a ``mesh_skippable`` mesh (a rigid one without slivers,
    ``colliders.far_points_may_skip``, unless skipping is off); the substep's ``last_pass``
    turns every other entry into the clearance of the point's end position
    (``carried_clearance``; -1 for a mesh not skipped), but an open mesh's contact, which
    becomes SIDE_ONLY + its code: the side the next substep's start lies on, for
    ``open_mesh_sides`` (with ``start_sides_from_contacts``; any face of the code's piece,
    ``mesh_face_piece`` from ``mesh_face_start[c]`` on; ``mesh_face_welded_piece``, the pieces
    before the gaps' joins, ``mesh_face_gap_sides`` and ``mesh_join_gap`` [m], for
    ``mesh_contact_local``), no face to reuse.

    ``first_frame`` 1 in the first frame a solver steps, after ``push_out_started_inside``:
    every point takes the whole pass (no carried faces, no skipping), a deforming mesh's
    surface carries start positions from any distance, and the clearances are measured anew."""
    tid = wp.tid()
    if particle_inv_mass[tid] == 0.0:
        return
    x = particle_position[tid]
    x_previous = particle_previous[tid]
    x_predicted = particle_predicted[tid]
    x_start = x_previous
    start_moved = bool(False)  # a push of the start position: the clearances' bound no longer holds
    for c in range(mesh_id.shape[0]):
        if pair_ignored(particle_cloth, ignored, tid, c):
            continue  # a filtered pair: no contact, its state stays -1
        rotation, translation, p, p_previous = into_collider_frame(
            x, x_previous, mesh_rotation, mesh_translation, substep, c
        )
        margin = particle_thickness[tid] + mesh_thickness[c]
        mu = friction_scale * 0.5 * (particle_friction[tid] + mesh_friction[c])
        state = contact_state[tid, c]
        start_code = state  # the face and side a pass put the start on, where >= 0
        if state >= SIDE_ONLY:
            start_code = state - SIDE_ONLY
            state = -1
            contact_state[tid, c] = -1
        if start_sides_from_contacts == 0:
            start_code = -1
        travel = wp.length(p - p_previous)  # the move relative to the mesh since the substep's start
        if reuse_contact_faces != 0 and mesh_deforming[c] == 0:
            p_kept, n, depth, kept = kept_face_contact(mesh_id[c], state, p, margin)
            if kept:
                x = rotation * p_kept + translation
                continue
        elif use_carried_faces != 0 and state >= 0 and mesh_deforming[c] == 0:
            if first_frame == 0 and travel <= margin:
                p_kept, n, depth, kept = kept_face_contact(mesh_id[c], state, p, margin)
                if kept and depth >= 0.0 and wp.length(p_kept - p_previous) <= CARRIED_REACH_SHARE * margin:
                    x, x_previous, x_predicted = respond_in_collider_frame(
                        p_kept, p_previous, wp.vec3(0.0), n, depth, mu, rotation, translation, x, x_previous,
                        x_predicted)
                    continue
            contact_state[tid, c] = -1  # the whole pass below finds the contact, if any, again
        may_skip = mesh_skippable[c] != 0 and first_frame == 0 and not start_moved
        if may_skip and far_from_mesh(clearance_of(state), travel, p):
            continue
        if mesh_deforming[c] != 0:
            # Carry the start position with the surface it was nearest, so that
            # p - p_previous is the motion relative to the deforming mesh. Only a surface
            # within carry_reach can make a contact (carried or not), so the query stops
            # there: an unbounded one costs a far point a walk over much of the BVH. (Not in
            # the first frame, when points may start far inside a closed mesh.)
            reach = NO_HIT
            if first_frame == 0:
                reach = carry_reach(margin, travel, mesh_surface_travel[c])
            nearest = wp.mesh_query_point_no_sign(mesh_id[c], p_previous, reach)
            if nearest.result:
                p_previous = p_previous + wp.mesh_eval_velocity(mesh_id[c], nearest.face, nearest.u, nearest.v) * dt
        p, previous_push, n, depth, code = mesh_contact_local(mesh_id[c], mesh_closed[c], p, p_previous, margin,
                                                             start_code, mesh_face_piece, mesh_face_welded_piece,
                                                             mesh_face_gap_sides, mesh_face_start[c],
                                                             mesh_join_gap[c])
        if code >= 0:
            contact_state[tid, c] = code
        if wp.length_sq(previous_push) > 0.0:
            start_moved = True
        x, x_previous, x_predicted = respond_in_collider_frame(
            p, p_previous, previous_push, n, depth, mu, rotation, translation, x, x_previous, x_predicted
        )
    particle_position[tid] = x
    particle_previous[tid] = x_previous
    particle_predicted[tid] = x_predicted
    if last_pass != 0:
        for c in range(mesh_id.shape[0]):
            if pair_ignored(particle_cloth, ignored, tid, c):
                continue
            clearance = int(-1)
            state = contact_state[tid, c]
            margin = particle_thickness[tid] + mesh_thickness[c]
            carried = False
            if carried_move_share > 0.0 and state >= 0 and mesh_deforming[c] == 0:
                move, p_end = substep_move(x, x_start, mesh_rotation, mesh_translation, substep, c)
                carried = move <= carried_move_share * margin
            if carried:
                clearance = state  # the contact face, for the next substep's first pass
            elif state >= 0 and mesh_closed[c] == 0:
                clearance = SIDE_ONLY + state  # the side its start lies on, without a second query
            elif mesh_skippable[c] != 0:
                clearance = carried_clearance(
                    mesh_id[c], state, x, x_start, mesh_rotation, mesh_translation, substep, c, margin,
                    first_frame != 0 or start_moved)
            contact_state[tid, c] = clearance
    elif start_moved:
        drop_clearances(contact_state, tid)  # for the substep's next pass
