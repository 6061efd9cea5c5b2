"""Which boundary edges of a mesh collider's pieces run alongside another piece's, across a gap
narrower than the contact distance (``usdcloth.mesh_topology.joined_across_gaps``): panels authored
apart, a hair from meeting, are one surface to the cloth, which cannot pass between them. A
sequential search through a BVH of the boundary edges' bounds, on the CPU, at model build."""

import warp as wp

# Edges run alongside each other where their directions are within acos(0.95) = 18 degrees.
ALONGSIDE_COS = wp.constant(0.95)
# Where the faces of two such edges fold back onto each other (their inward directions within
# acos(0.9) = 26 degrees: two panels stacked face to face, not one continuing the other), they
# are not joined.
FOLDED_COS = wp.constant(0.9)
# The edges' shared stretch must cover this share of the shorter one.
OVERLAP_SHARE = wp.constant(0.5)


@wp.func
def distance_to_segment(p: wp.vec3, a: wp.vec3, b: wp.vec3):
    """|p - q| [m], q the point of segment ab nearest p: q = a + clamp((p - a) . (b - a) / |b - a|^2,
    0, 1) (b - a)."""
    ab = b - a
    t = wp.clamp(wp.dot(p - a, ab) / wp.max(wp.dot(ab, ab), 1.0e-30), 0.0, 1.0)
    return wp.length(p - (a + ab * t))


@wp.kernel
def gap_partners(tails: wp.array(dtype=wp.vec3), heads: wp.array(dtype=wp.vec3),
                 inwards: wp.array(dtype=wp.vec3), pieces: wp.array(dtype=int), bvh: wp.uint64, gap: float,
                 partner: wp.array(dtype=int), same_way: wp.array(dtype=int)):
    """For each boundary edge i (tails[i] -> heads[i] [m], in its triangle's winding; ``inwards``
    the unit direction across it into its triangle, in the triangle's plane): the nearest boundary
    edge j of another piece (``partner[i]``, -1 for none) such that the two run within 18 degrees
    of each other, overlap along at least half the shorter one, lie within ``gap`` [m] of each
    other at the middle of that overlap (from edge i), and have faces that do not fold back onto
    each other (inward directions more than 26 degrees apart). ``same_way[i]``: 1 where edge j
    runs the same way as edge i: the two triangles then disagree about their front (across a
    shared edge, consistently oriented faces run it opposite ways)."""
    i = wp.tid()
    a = tails[i]
    b = heads[i]
    length = wp.length(b - a)
    partner[i] = -1
    same_way[i] = 0
    if length == 0.0:
        return
    direction = (b - a) / length
    reach = wp.vec3(gap, gap, gap)
    query = wp.bvh_query_aabb(bvh, wp.min(a, b) - reach, wp.max(a, b) + reach)
    j = int(0)
    nearest = gap
    while wp.bvh_query_next(query, j):
        if pieces[j] == pieces[i]:
            continue
        c = tails[j]
        d = heads[j]
        other_length = wp.length(d - c)
        if other_length == 0.0:
            continue
        alignment = wp.dot(direction, (d - c) / other_length)
        if wp.abs(alignment) < ALONGSIDE_COS or wp.dot(inwards[i], inwards[j]) > FOLDED_COS:
            continue
        # The stretch of edge i (from a, [m]) that edge j runs beside.
        t_c = wp.dot(c - a, direction)
        t_d = wp.dot(d - a, direction)
        low = wp.max(0.0, wp.min(t_c, t_d))
        high = wp.min(length, wp.max(t_c, t_d))
        if high - low < OVERLAP_SHARE * wp.min(length, other_length):
            continue
        distance = distance_to_segment(a + direction * (0.5 * (low + high)), c, d)
        if distance < nearest:
            nearest = distance
            partner[i] = j
            same_way[i] = int(alignment > 0.0)
