"""Cloth against cloth: each self-colliding point against the self-colliding triangles
that are not its own (cloth:selfCollision), as point-triangle distance constraints.

A point i and a triangle (a, b, c) keep at least the contact distance
h = thickness_i + (thickness_a + thickness_b + thickness_c) / 3 apart, or their distance
in the input shape where that is less (so that neighbours closer than h at rest are
never pushed apart). The point stays on the side of the triangle it started the
substep on. Corrections are Jacobi: accumulated for the points involved, then averaged
weighted by depth (after Macklin et al. 2014, "Unified Particle Physics", sec. 4.2), so
the pass is order-free on any device. A BVH over the triangles' boxes, each swept over
the substep and grown by the contact distance (``triangle_bounds``), refitted at the
pass's start, finds the candidates. Point-triangle only: two edges that cross between
points are not seen, so a layer thinner than the contact distance can slip through a
coarse one (an edge-edge pass halved a fast drape's crossings for 4.7x the cost:
BENCHMARKS.md).

A point that ended a substep on the wrong side would be held there by the start-side rule,
so the pass takes the side from a search for tangles where it found one
(``untangling_directions``: each edge through a triangle gives its points and the
triangle's corners the directions that shorten the curve along which the two surfaces
cross); against the other surface's triangles a tangled point then takes its side from
that direction. A point in several crossings may sit deeper through the other surface
than the contact distance (two neighbours' stars through each other): it also meets, up to
an edge's length further, the triangles that its own edges pass through
(``collide_deep_tangles``).

Every sum a pass adds from many threads (the corrections, their weights, the untangling
directions) is kept in fixed point (``fixed_point``), and a search reads only the tangle
marks of earlier substeps, so that on a GPU, whose threads run in no fixed order, the same
stage gives the same positions each run.
"""

import warp as wp

from . import fixed_point
from .collide import friction_correction
from .fixed_point import from_fixed, to_fixed, vec3_from_fixed, vec3_to_fixed, vec3l

# A point's untangling direction is a sum of unit vectors, in steps of 2^-40.
UNTANGLE_SCALE = wp.constant(fixed_point.scale_for(1.0))
# ``particle_tangled`` where no search of this frame found the point in a tangle.
NOT_TANGLED = wp.constant(1 << 30)
# |g|^2 over which a point's untangling direction sums more than one crossing that agree
# (one crossing gives 1): a point whose star passed through the other surface's, which may
# sit deeper through it than the contact distance (``collide_self``'s reach for it).
SEVERAL_CROSSINGS = wp.constant(1.5)


@wp.func
def closest_point_weights(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """Barycentric weights (w_a, w_b, w_c) of the point of triangle abc nearest p (Ericson,
    Real-Time Collision Detection, 5.1.5: p's Voronoi region among the vertices, edges and
    face): the nearest point is w_a a + w_b b + w_c c, each w in [0, 1], summing to 1."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return wp.vec3(1.0, 0.0, 0.0)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return wp.vec3(0.0, 1.0, 0.0)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return wp.vec3(1.0 - v, v, 0.0)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return wp.vec3(0.0, 0.0, 1.0)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return wp.vec3(1.0 - w, 0.0, w)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return wp.vec3(0.0, 1.0 - w, w)
    denominator = va + vb + vc
    if denominator <= 0.0:  # a degenerate (zero-area) triangle: its first corner
        return wp.vec3(1.0, 0.0, 0.0)
    v = vb / denominator
    w = vc / denominator
    return wp.vec3(1.0 - v - w, v, w)


@wp.func
def blend(weights: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """w_a a + w_b b + w_c c."""
    return a * weights[0] + b * weights[1] + c * weights[2]


@wp.func
def unit_normal(a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """(b - a) x (c - a) / |...|, or 0 for a zero-area triangle."""
    n = wp.cross(b - a, c - a)
    length = wp.length(n)
    if length > 0.0:
        return n / length
    return wp.vec3(0.0)


@wp.func
def segment_crosses_triangle(p: wp.vec3, q: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """Whether segment pq passes through triangle abc (Moller and Trumbore 1997: p + t (q - p)
    = a + u (b - a) + v (c - a) with t, u, v >= 0, u + v <= 1, t <= 1; a segment in the
    triangle's plane counts as not crossing)."""
    d = q - p
    e1 = b - a
    e2 = c - a
    h = wp.cross(d, e2)
    det = wp.dot(e1, h)
    if wp.abs(det) < 1.0e-20:
        return False
    s = p - a
    u = wp.dot(s, h) / det
    r = wp.cross(s, e1)
    v = wp.dot(d, r) / det
    t = wp.dot(e2, r) / det
    return u >= 0.0 and v >= 0.0 and u + v <= 1.0 and t >= 0.0 and t <= 1.0


@wp.func
def an_edge_passes_through(i: int, corners: wp.vec3i, a: wp.vec3, b: wp.vec3, c: wp.vec3, first: int, end: int,
                           neighbours: wp.array(dtype=int), particle_position: wp.array(dtype=wp.vec3)):
    """Whether one of point i's edges (i, j), j in neighbours[first .. end - 1] and not a corner
    of the triangle, passes through triangle abc (``segment_crosses_triangle``, at
    ``particle_position``)."""
    x = particle_position[i]
    for k in range(first, end):
        j = neighbours[k]
        if j != corners[0] and j != corners[1] and j != corners[2]:
            if segment_crosses_triangle(x, particle_position[j], a, b, c):
                return True
    return False


@wp.func
def boxes_overlap(lower: wp.vec3, upper: wp.vec3, other_lower: wp.vec3, other_upper: wp.vec3):
    """Whether boxes [lower, upper] and [other_lower, other_upper] meet (touching counts,
    as in a BVH query)."""
    for k in range(3):
        if lower[k] > other_upper[k] or other_lower[k] > upper[k]:
            return False
    return True


@wp.func
def shares_a_point(t: wp.vec3i, i: int, j: int):
    """Whether triangle t has point i or point j among its corners."""
    return t[0] == i or t[1] == i or t[2] == i or t[0] == j or t[1] == j or t[2] == j


@wp.func
def contour_direction(normal: wp.vec3, e0: wp.vec3, e1: wp.vec3, wing: wp.vec3):
    """R: the unit direction, in the plane of triangle (e0, e1, wing), in which a surface of
    unit ``normal`` cutting edge e0e1 leaves the edge into that triangle: along
    normal x n_wing (n_wing the triangle's normal), signed to point from the edge towards
    ``wing``; 0 where the two planes are parallel."""
    along = wp.cross(normal, unit_normal(e0, e1, wing))
    length = wp.length(along)
    if length < 1.0e-6:
        return wp.vec3(0.0)
    edge = e1 - e0
    into = (wing - e0) - edge * (wp.dot(wing - e0, edge) / wp.dot(edge, edge))
    if wp.dot(along, into) < 0.0:
        return -along / length
    return along / length


@wp.func
def untangling_direction(e0: wp.vec3, e1: wp.vec3, wing0: wp.vec3, wing1: wp.vec3, has_wing1: bool,
                         a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """The unit direction v in which edge e0e1 (with its triangles to ``wing0`` and, where
    ``has_wing1``, ``wing1``) moves against triangle abc, which it crosses, to shorten the
    curve along which the two surfaces intersect (intersection contour minimisation, after
    Volino and Magnenat-Thalmann 2006). The curve crosses the edge at P and runs on into the
    edge's triangles along ``contour_direction``s R_k; moving the edge's surface by d slides
    P by d - e (N . d) / (e . N) (e = e1 - e0, N the unit normal of abc), which changes the
    curve's length by -(sum_k R_k - N (e . sum_k R_k) / (e . N)) . d, so
    v = (sum_k R_k - N (e . sum_k R_k) / (e . N)) / |...|; 0 where the edge lies in the
    triangle's plane or the sum vanishes. A point poked through a sheet gets v pointing back
    through it."""
    normal = unit_normal(a, b, c)
    edge = e1 - e0
    along_normal = wp.dot(edge, normal)
    if wp.abs(along_normal) < 1.0e-12:
        return wp.vec3(0.0)
    contour = contour_direction(normal, e0, e1, wing0)
    if has_wing1:
        contour += contour_direction(normal, e0, e1, wing1)
    v = contour - normal * (wp.dot(edge, contour) / along_normal)
    length = wp.length(v)
    if length < 1.0e-6:
        return wp.vec3(0.0)
    return v / length


@wp.func
def tangled_against(untangle: wp.vec3, corners_untangle: wp.vec3):
    """The point's untangling direction g where the triangle is on the other side of its
    tangle (g . (g_a + g_b + g_c) < 0: a crossing moves an edge's points and a triangle's
    corners apart), else 0: against its own surface's triangles the point keeps its start side."""
    if wp.dot(untangle, corners_untangle) < 0.0:
        return untangle
    return wp.vec3(0.0)


@wp.func
def separation_direction(x: wp.vec3, x_previous: wp.vec3, weights: wp.vec3, closest: wp.vec3,
                         closest_previous: wp.vec3, normal: wp.vec3, normal_previous: wp.vec3,
                         untangle: wp.vec3):
    """(u, d): the unit direction u along which point x and the triangle's nearest point
    ``closest`` (barycentric ``weights``; ``closest_previous`` the same weights at the
    substep's start) separate, and their separation d along it [m], negative where the
    point has passed to the triangle's other side, so that the push takes it back.
    Where x lies over the face (every weight > 0), u = s n, s = sign((x_prev -
    closest_prev) . n_prev), the side of the face it started the substep on, and
    d = (x - closest) . u. Nearest an edge or a corner, d = |x - closest| along
    u = (x - closest) / d while x - closest keeps to the side of the pair's start direction
    u0 = (x_prev - closest_prev) / |...|; past it, u = u0 and d = (x - closest) . u0 < 0
    (x - closest's own direction would carry a point that slipped through beside a corner
    on to the wrong side, and u0 alone would push pairs whose direction merely turned).
    A point that started the substep tangled (``untangle`` g != 0: the sum of the
    ``untangling_direction``s of the crossings it is part of, where the triangle is on the
    other side of its tangle; ``collide_self`` passes 0 otherwise) takes its side from g,
    not from its start: s = sign(g . n) over the face; nearest an edge or a corner,
    u = (x - closest) / |...| where that keeps to g's side, else u = s n and
    d = (x - closest) . u, as over the face, so that the pass pulls it back through (a
    cell that passed through its neighbour has its points near the triangles' edges, not
    over their faces; leaving those pairs out kept such tangles in place: BENCHMARKS.md,
    twenty-fourth run); d = inf (no separation) for a zero-area triangle."""
    offset = x - closest
    over_face = weights[0] > 0.0 and weights[1] > 0.0 and weights[2] > 0.0
    start = x_previous - closest_previous
    tangled = wp.length_sq(untangle) > 0.0
    if over_face and wp.length_sq(normal) > 0.0:
        side = wp.dot(start, normal_previous)
        if tangled:
            side = wp.dot(untangle, normal)
        if side == 0.0:  # no side to keep: the side it is on now
            side = wp.dot(offset, normal)
        direction = normal
        if side < 0.0:
            direction = -normal
        return direction, wp.dot(offset, direction)
    distance = wp.length(offset)
    if tangled:
        if distance > 0.0 and wp.dot(offset, untangle) >= 0.0:
            return offset / distance, distance
        if wp.length_sq(normal) == 0.0:
            return normal, 1.0e30
        direction = normal
        if wp.dot(untangle, normal) < 0.0:
            direction = -normal
        return direction, wp.dot(offset, direction)
    start_length = wp.length(start)
    if start_length > 0.0 and wp.dot(offset, start) < 0.0:
        return start / start_length, wp.dot(offset, start) / start_length
    if distance == 0.0:
        if start_length > 0.0:
            return start / start_length, 0.0
        return normal, 0.0
    return offset / distance, distance


@wp.kernel
def triangle_bounds(
    triangle_points: wp.array(dtype=wp.vec3i),
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    grow: float,
    lowers: wp.array(dtype=wp.vec3),
    uppers: wp.array(dtype=wp.vec3),
):
    """Each triangle's box over its corners' substep, start ``particle_previous`` to now,
    grown by ``grow`` [m] on every side: the BVH leaves a point's own swept box is queried
    against (a triangle it may touch or have passed overlaps it)."""
    t = triangle_points[wp.tid()]
    lower = wp.min(particle_position[t[0]], particle_previous[t[0]])
    upper = wp.max(particle_position[t[0]], particle_previous[t[0]])
    for k in range(1, 3):
        lower = wp.min(lower, wp.min(particle_position[t[k]], particle_previous[t[k]]))
        upper = wp.max(upper, wp.max(particle_position[t[k]], particle_previous[t[k]]))
    lowers[wp.tid()] = lower - wp.vec3(grow)
    uppers[wp.tid()] = upper + wp.vec3(grow)


@wp.kernel
def reset_tangled(particle_tangled: wp.array(dtype=int)):
    """particle_tangled = NOT_TANGLED everywhere: a frame's first search starts afresh."""
    particle_tangled[wp.tid()] = NOT_TANGLED


@wp.kernel
def untangling_directions(
    bvh: wp.uint64,
    edge_wings: wp.array(dtype=wp.vec4i),
    triangle_points: wp.array(dtype=wp.vec3i),
    particle_start: wp.array(dtype=wp.vec3),
    substep: int,
    particle_tangled: wp.array(dtype=int),
    particle_untangle: wp.array(dtype=vec3l),
):
    """For self-colliding edge (i, j) with its wings (k, l; l = -1 on the border), at the
    substep's start positions ``particle_start``: for each triangle (a, b, c) that shares no
    point with it and that it crosses (``segment_crosses_triangle``; candidates through
    ``bvh``, whose boxes hold the triangles' start), adds ``untangling_direction`` v to
    ``particle_untangle`` at i and j and -v at a, b and c (fixed point, steps of
    1 / UNTANGLE_SCALE): which way each of them leaves the tangle (``separation_direction``
    reads it), and marks the five points in ``particle_tangled`` with the first substep of
    the frame that found them. On the frame's ``substep`` 0 every edge is searched; on the
    others only an edge with a point marked in an earlier substep (the tangles the frame's
    searches found, as they come undone)."""
    wing = edge_wings[wp.tid()]
    # Marks made in this launch are not read (< substep): on a GPU another thread's may or may
    # not be there yet, and the edges searched would differ from run to run.
    if substep != 0 and particle_tangled[wing[0]] >= substep and particle_tangled[wing[1]] >= substep:
        return
    p = particle_start[wing[0]]
    q = particle_start[wing[1]]
    query = wp.bvh_query_aabb(bvh, wp.min(p, q), wp.max(p, q))
    face = int(0)
    while wp.bvh_query_next(query, face):
        t = triangle_points[face]
        if shares_a_point(t, wing[0], wing[1]):
            continue
        a = particle_start[t[0]]
        b = particle_start[t[1]]
        c = particle_start[t[2]]
        if not segment_crosses_triangle(p, q, a, b, c):
            continue
        has_wing1 = wing[3] >= 0
        wing1 = p
        if has_wing1:
            wing1 = particle_start[wing[3]]
        v = vec3_to_fixed(untangling_direction(p, q, particle_start[wing[2]], wing1, has_wing1, a, b, c),
                          UNTANGLE_SCALE)
        wp.atomic_add(particle_untangle, wing[0], v)
        wp.atomic_add(particle_untangle, wing[1], v)
        wp.atomic_min(particle_tangled, wing[0], substep)
        wp.atomic_min(particle_tangled, wing[1], substep)
        for k in range(3):
            wp.atomic_sub(particle_untangle, t[k], v)
            wp.atomic_min(particle_tangled, t[k], substep)


@wp.func
def triangle_at(corners: wp.vec3i, positions: wp.array(dtype=wp.vec3)):
    """The positions of a triangle's three corners."""
    return positions[corners[0]], positions[corners[1]], positions[corners[2]]


@wp.func
def pair_contact_distance(i: int, corners: wp.vec3i, particle_thickness: wp.array(dtype=float)):
    """h = thickness_i + (thickness_a + thickness_b + thickness_c) / 3 [m]."""
    return particle_thickness[i] + (particle_thickness[corners[0]] + particle_thickness[corners[1]]
                                    + particle_thickness[corners[2]]) / 3.0


@wp.func
def largest_move(a: wp.vec3, b: wp.vec3, c: wp.vec3, a_previous: wp.vec3, b_previous: wp.vec3, c_previous: wp.vec3):
    """max(|a - a_previous|, |b - b_previous|, |c - c_previous|): the farthest a corner moved [m]."""
    return wp.max(wp.length(a - a_previous), wp.max(wp.length(b - b_previous), wp.length(c - c_previous)))


@wp.func
def add_self_contact(
    i: int, corners: wp.vec3i, x: wp.vec3, x_previous: wp.vec3, weights: wp.vec3, closest: wp.vec3,
    a: wp.vec3, b: wp.vec3, c: wp.vec3, a_previous: wp.vec3, b_previous: wp.vec3, c_previous: wp.vec3,
    pair_untangle: wp.vec3, contact_distance: float,
    particle_inv_mass: wp.array(dtype=float), particle_friction: wp.array(dtype=float),
    particle_rest: wp.array(dtype=wp.vec3), friction_scale: float, delta_scale: float, contact_scale: float,
    particle_delta: wp.array(dtype=vec3l), particle_contacts: wp.array(dtype=wp.int64),
):
    """Point i at x against triangle ``corners`` at a, b, c (``weights`` of its nearest point
    ``closest``; ``*_previous`` at the substep's start): the unilateral constraint
    C = d - L >= 0 (d: ``separation_direction``'s, u its direction, with ``pair_untangle``;
    L = min(h, d_rest), h = ``contact_distance``, d_rest their distance in ``particle_rest``,
    the input shape). With inverse masses m, lambda = -C / (m_i + sum_k w_k^2 m_k); i moves
    by m_i lambda u and corner k by -w_k m_k lambda u, then friction (mu = friction_scale
    (f_i + f_a) / 2) on their relative tangential move, split the same way. Moves add up in
    ``particle_delta`` weighted by the pair's depth L - d [m^2, in steps of 1 /
    ``delta_scale``], and the depths in ``particle_contacts`` [m, steps of 1 /
    ``contact_scale``] (``apply_self_contacts`` averages them)."""
    direction, separation = separation_direction(
        x, x_previous, weights, closest, blend(weights, a_previous, b_previous, c_previous),
        unit_normal(a, b, c), unit_normal(a_previous, b_previous, c_previous), pair_untangle)
    if separation >= contact_distance:
        return
    rest = particle_rest[i]
    rest_a, rest_b, rest_c = triangle_at(corners, particle_rest)
    rest_distance = wp.length(rest - blend(closest_point_weights(rest, rest_a, rest_b, rest_c), rest_a, rest_b,
                                           rest_c))
    limit = wp.min(contact_distance, rest_distance)
    depth = limit - separation
    if depth <= 0.0:
        return
    m_i = particle_inv_mass[i]
    m_a = particle_inv_mass[corners[0]]
    m_b = particle_inv_mass[corners[1]]
    m_c = particle_inv_mass[corners[2]]
    w_sum = m_i + weights[0] * weights[0] * m_a + weights[1] * weights[1] * m_b + weights[2] * weights[2] * m_c
    if w_sum == 0.0:
        return
    move = direction * (depth / w_sum)  # lambda u, lambda = depth / w_sum
    relative = (x - x_previous) - blend(weights, a - a_previous, b - b_previous, c - c_previous)
    mu = friction_scale * 0.5 * (particle_friction[i] + particle_friction[corners[0]])
    move += friction_correction(relative + move * w_sum, direction, depth, mu) / w_sum
    # Weighted by depth: a point's deepest contacts (one that crossed) outweigh its grazing ones.
    weight = to_fixed(depth, contact_scale)
    wp.atomic_add(particle_delta, i, vec3_to_fixed(move * (m_i * depth), delta_scale))
    wp.atomic_add(particle_contacts, i, weight)
    for k in range(3):
        corner = corners[k]
        m_k = particle_inv_mass[corner]
        if m_k > 0.0:
            wp.atomic_add(particle_delta, corner, vec3_to_fixed(-move * (weights[k] * m_k * depth), delta_scale))
            wp.atomic_add(particle_contacts, corner, weight)


@wp.func
def pair_untangling_direction(untangle: wp.vec3, corners: wp.vec3i, particle_untangle: wp.array(dtype=vec3l)):
    """``tangled_against`` of the point's untangling direction and the sum of the triangle's
    corners' (``particle_untangle``, fixed point)."""
    corners_untangle = particle_untangle[corners[0]] + particle_untangle[corners[1]] + particle_untangle[corners[2]]
    return tangled_against(untangle, vec3_from_fixed(corners_untangle, UNTANGLE_SCALE))


@wp.kernel
def collide_self(
    bvh: wp.uint64,
    triangle_points: wp.array(dtype=wp.vec3i),
    self_points: wp.array(dtype=int),
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    particle_friction: wp.array(dtype=float),
    particle_rest: wp.array(dtype=wp.vec3),
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_untangle: wp.array(dtype=vec3l),
    friction_scale: float,
    delta_scale: float,
    contact_scale: float,
    particle_delta: wp.array(dtype=vec3l),
    particle_contacts: wp.array(dtype=wp.int64),
):
    """For self-colliding point ``self_points[tid]`` = i and each triangle (a, b, c) near it
    (``bvh`` over ``triangle_points``' ``triangle_bounds``, queried with the point's own
    swept box) that is not its own and within the contact distance plus how far the two
    moved this substep: ``add_self_contact``. A point whose ``particle_untangle`` g
    (``untangling_directions``) is longer than 1/2 takes its side from g against the
    triangles whose corners' directions oppose it (``tangled_against``,
    ``separation_direction``)."""
    i = self_points[wp.tid()]
    x = particle_position[i]
    x_previous = particle_previous[i]
    untangle = vec3_from_fixed(particle_untangle[i], UNTANGLE_SCALE)
    moved = wp.length(x - x_previous)
    # Tangled where its crossings' unit directions add up to half of one or more; where
    # they mostly cancel (both sides of a tight fold) the start side is the better guess.
    tangled = wp.length_sq(untangle) > 0.25
    query = wp.bvh_query_aabb(bvh, wp.min(x, x_previous), wp.max(x, x_previous))
    face = int(0)
    while wp.bvh_query_next(query, face):
        corners = triangle_points[face]
        if corners[0] == i or corners[1] == i or corners[2] == i:
            continue
        pair_untangle = wp.vec3(0.0)
        if tangled:
            pair_untangle = pair_untangling_direction(untangle, corners, particle_untangle)
        a, b, c = triangle_at(corners, particle_position)
        weights = closest_point_weights(x, a, b, c)
        closest = blend(weights, a, b, c)
        contact_distance = pair_contact_distance(i, corners, particle_thickness)
        a_previous, b_previous, c_previous = triangle_at(corners, particle_previous)
        # Further than it and the triangle could have moved towards each other: neither in
        # contact nor crossed over this substep (most candidates: the point's own neighbours).
        travel = moved + largest_move(a, b, c, a_previous, b_previous, c_previous)
        if wp.length(x - closest) >= contact_distance + travel:
            continue
        add_self_contact(i, corners, x, x_previous, weights, closest, a, b, c, a_previous, b_previous, c_previous,
                         pair_untangle, contact_distance, particle_inv_mass, particle_friction, particle_rest,
                         friction_scale, delta_scale, contact_scale, particle_delta, particle_contacts)


@wp.kernel
def collide_deep_tangles(
    bvh: wp.uint64,
    triangle_points: wp.array(dtype=wp.vec3i),
    self_points: wp.array(dtype=int),
    neighbour_start: wp.array(dtype=int),
    neighbours: wp.array(dtype=int),
    tangle_reach: float,
    lowers: wp.array(dtype=wp.vec3),
    uppers: wp.array(dtype=wp.vec3),
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    particle_friction: wp.array(dtype=float),
    particle_rest: wp.array(dtype=wp.vec3),
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_untangle: wp.array(dtype=vec3l),
    friction_scale: float,
    delta_scale: float,
    contact_scale: float,
    particle_delta: wp.array(dtype=vec3l),
    particle_contacts: wp.array(dtype=wp.int64),
):
    """The pairs ``collide_self`` does not reach, of a point in several crossings (|g|^2 >
    SEVERAL_CROSSINGS), through its query grown by ``tangle_reach`` [m] (the longest edge:
    an edge through a triangle has its ends within about its length of it): for
    self-colliding point i = ``self_points[tid]``, ``add_self_contact`` into the same sums
    with each triangle that ``collide_self``'s query missed (its box, ``lowers`` and
    ``uppers``, apart from the point's swept box) and is within the contact distance plus
    their move, and with each triangle of the other surface (``tangled_against``) beyond
    that, by less than ``tangle_reach``, that one of i's edges passes through
    (``an_edge_passes_through``; ``neighbour_start``, ``neighbours``: each point's
    self-colliding edges' other ends). Where two neighbours' stars had passed through each
    other, every pair of the tangle lay deeper than the contact distance and none came into
    the pass (BENCHMARKS.md, twenty-eighth run); a push through a triangle that no edge of
    the point crosses made new crossings, which ran away to thousands of edges. Every other
    point leaves at once."""
    i = self_points[wp.tid()]
    untangle = vec3_from_fixed(particle_untangle[i], UNTANGLE_SCALE)
    if wp.length_sq(untangle) <= SEVERAL_CROSSINGS:
        return
    x = particle_position[i]
    x_previous = particle_previous[i]
    moved = wp.length(x - x_previous)
    swept_lower = wp.min(x, x_previous)
    swept_upper = wp.max(x, x_previous)
    reach = wp.vec3(tangle_reach)
    query = wp.bvh_query_aabb(bvh, swept_lower - reach, swept_upper + reach)
    face = int(0)
    while wp.bvh_query_next(query, face):
        corners = triangle_points[face]
        if corners[0] == i or corners[1] == i or corners[2] == i:
            continue
        pair_untangle = pair_untangling_direction(untangle, corners, particle_untangle)
        # collide_self's query meets this triangle: within its reach the pair is collide_self's,
        # beyond it only a triangle of the other surface counts, so without g there is nothing here.
        met = boxes_overlap(swept_lower, swept_upper, lowers[face], uppers[face])
        if met and wp.length_sq(pair_untangle) == 0.0:
            continue
        a, b, c = triangle_at(corners, particle_position)
        weights = closest_point_weights(x, a, b, c)
        closest = blend(weights, a, b, c)
        contact_distance = pair_contact_distance(i, corners, particle_thickness)
        a_previous, b_previous, c_previous = triangle_at(corners, particle_previous)
        contact_reach = contact_distance + (moved + largest_move(a, b, c, a_previous, b_previous, c_previous))
        distance = wp.length(x - closest)
        if distance < contact_reach:
            if met:
                continue
        else:
            if wp.length_sq(pair_untangle) == 0.0 or distance >= contact_reach + tangle_reach:
                continue
            if not an_edge_passes_through(i, corners, a, b, c, neighbour_start[i], neighbour_start[i + 1],
                                          neighbours, particle_position):
                continue
        add_self_contact(i, corners, x, x_previous, weights, closest, a, b, c, a_previous, b_previous, c_previous,
                         pair_untangle, contact_distance, particle_inv_mass, particle_friction, particle_rest,
                         friction_scale, delta_scale, contact_scale, particle_delta, particle_contacts)


@wp.kernel
def apply_self_contacts(
    self_points: wp.array(dtype=int),
    particle_delta: wp.array(dtype=vec3l),
    particle_contacts: wp.array(dtype=wp.int64),
    delta_scale: float,
    contact_scale: float,
    particle_position: wp.array(dtype=wp.vec3),
    particle_untangle: wp.array(dtype=vec3l),
):
    """x += delta / contacts for each self-colliding point with contacts (Jacobi averaging; the
    sums in fixed point, ``collide_self``'s scales), then the accumulators and the untangling
    direction back to zero for the next pass."""
    i = self_points[wp.tid()]
    contacts = particle_contacts[i]
    if contacts > wp.int64(0):
        particle_position[i] = particle_position[i] + vec3_from_fixed(particle_delta[i], delta_scale) / from_fixed(
            contacts, contact_scale)
    # Cleared with or without contacts: a depth under one step of contact_scale adds 0 to contacts
    # and may still add to delta.
    particle_delta[i] = vec3l()
    particle_contacts[i] = wp.int64(0)
    particle_untangle[i] = vec3l()
