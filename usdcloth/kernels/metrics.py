"""Per-frame accuracy figures, reduced on the device into one small results array
(read back once a frame).

A reduction runs in blocks of ``lanes`` threads (REDUCTION_LANES on the GPU; one on
the CPU, which runs a block's lanes as one thread). Lane l of block b takes elements
(b per_thread + k) lanes + l, k < per_thread: a warp reads neighbouring elements
together, and a CPU thread its per_thread neighbours. The block's lanes combine their
partials (Warp tiles, ``block_reduce``): a max with one atomic a block, a sum into a
table of block partials that ``block_reduce.sum_block_partials`` adds in a fixed order
(so a GPU gives the same figures every run); the strain histogram gathers in shared memory and adds each non-empty bin with one
atomic a block. One atomic an element on one address serialises millions of them a
frame at 1M points; one thread taking 32 neighbours in turn with an atomic each left
8,000 edges (64^2) to 250 threads, each waiting on 32 gathers in a row (H100: the
metrics 0.098 ms a frame that way at 64^2, 0.019 in blocks; 0.98 and 0.105 at 1M).

Slots of ``results``: see usdcloth.metrics.SLOTS. Strains also fill a histogram
of log-spaced bins, from which percentiles are read to within a bin.
"""

import warp as wp

from .block_reduce import add_block_max, store_block_sum
from .collide import collider_signed_distance, pair_ignored, pose_local
from .constraints import anchored_signed_rest
from .mesh_collide import query_closed_mesh
from .self_collide import segment_crosses_triangle, shares_a_point

STRAIN_MAX = wp.constant(0)
STRAIN_SUM = wp.constant(1)
BEND_MAX = wp.constant(2)
BEND_SUM = wp.constant(3)
PENETRATION_COUNT = wp.constant(4)
PENETRATION_MAX = wp.constant(5)
KINETIC = wp.constant(6)
POTENTIAL = wp.constant(7)
RESIDUAL_SQUARED = wp.constant(8)
SELF_CROSSINGS = wp.constant(9)
# Strain histogram bins (usdcloth.metrics gives their edges).
STRAIN_BINS = wp.constant(1 + 24 * 10)
# Threads a block of a reduction on the GPU.
REDUCTION_LANES = 256
# Depth [m] below which a point counts as resting on a surface, not inside it.
PENETRATION_TOLERANCE = wp.constant(1.0e-5)


@wp.kernel
def store_measurement(
    row: wp.array(dtype=int),
    results: wp.array(dtype=float),
    histogram: wp.array(dtype=int),
    results_table: wp.array2d(dtype=float),
    histogram_table: wp.array2d(dtype=int),
):
    """Copy one measurement into row ``row[0]`` of the tables (the row read on the device,
    so that one captured graph serves every row) and zero it for the next."""
    i = wp.tid()
    r = row[0]
    if i < results.shape[0]:
        results_table[r, i] = results[i]
        results[i] = 0.0
    if i < histogram.shape[0]:
        histogram_table[r, i] = histogram[i]
        histogram[i] = 0


@wp.func
def reduction_element(thread: int, lanes: int, k: int, per_thread: int):
    """Element ``k`` (< per_thread) of reduction thread ``thread`` in blocks of ``lanes``:
    (b per_thread + k) lanes + l for lane l of block b."""
    block = thread / lanes
    return (block * per_thread + k) * lanes + thread - block * lanes


@wp.func
def strain_bin(strain: float, lowest_log10: float, bins_per_decade: float, bins: int):
    """Histogram bin of a strain: bin 0 holds strain <= 10^lowest_log10 (compression too)."""
    if strain <= 0.0:
        return 0
    b = int((wp.log10(strain) - lowest_log10) * bins_per_decade) + 1
    return wp.clamp(b, 0, bins - 1)


@wp.kernel
def stretch_metrics(
    edge_points: wp.array(dtype=wp.vec2i),
    edge_rest_length: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    lowest_log10: float,
    bins_per_decade: float,
    edge_count: int,
    lanes: int,
    per_thread: int,
    results: wp.array(dtype=float),
    partials: wp.array2d(dtype=float),
    histogram: wp.array(dtype=int),
):
    """Strain (|x_i - x_j| - L) / L of each edge: max, sum (block partials) and histogram (STRAIN_BINS,
    gathered in shared memory, one atomic a non-empty bin a block)."""
    thread = wp.tid()
    largest = float(-1.0e30)
    total = float(0.0)
    bins = wp.tile_zeros(shape=STRAIN_BINS, dtype=int, storage="shared")
    for k in range(per_thread):
        e = reduction_element(thread, lanes, k, per_thread)
        b = int(0)
        if e < edge_count:
            ij = edge_points[e]
            rest = edge_rest_length[e]
            strain = (wp.length(particle_position[ij[0]] - particle_position[ij[1]]) - rest) / rest
            largest = wp.max(largest, strain)
            total += strain
            b = strain_bin(strain, lowest_log10, bins_per_decade, STRAIN_BINS)
        wp.tile_scatter_add(bins, b, 1, e < edge_count)
    add_block_max(largest, thread, lanes, results, STRAIN_MAX)
    store_block_sum(total, thread, lanes, partials, STRAIN_SUM)
    for b in range(thread % lanes, STRAIN_BINS, lanes):
        count = bins[b]
        if count > 0:
            wp.atomic_add(histogram, b, count)


@wp.func
def dihedral_angle(xi: wp.vec3, xj: wp.vec3, xk: wp.vec3, xl: wp.vec3):
    """atan2((n1 x n2) . e, n1 . n2) with n1 = e x (x_k - x_i), n2 = (x_l - x_i) x e, e = x_j - x_i."""
    e = xj - xi
    n1 = wp.cross(e, xk - xi)
    n2 = wp.cross(xl - xi, e)
    return wp.atan2(wp.dot(wp.cross(n1, n2), wp.normalize(e)), wp.dot(n1, n2))


@wp.kernel
def bending_metrics(
    hinge_points: wp.array(dtype=wp.vec4i),
    hinge_rest_angle: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    hinge_count: int,
    lanes: int,
    per_thread: int,
    results: wp.array(dtype=float),
    partials: wp.array2d(dtype=float),
):
    """|theta - theta_rest| of each hinge, wrapped to [0, pi]: max and sum (block partials) [rad]."""
    thread = wp.tid()
    largest = float(0.0)
    total = float(0.0)
    for k in range(per_thread):
        h = reduction_element(thread, lanes, k, per_thread)
        if h < hinge_count:
            p = hinge_points[h]
            theta = dihedral_angle(particle_position[p[0]], particle_position[p[1]], particle_position[p[2]],
                                   particle_position[p[3]])
            error = wp.abs(theta - hinge_rest_angle[h])
            if error > wp.pi:
                error = 2.0 * wp.pi - error
            largest = wp.max(largest, error)
            total += error
    add_block_max(largest, thread, lanes, results, BEND_MAX)
    store_block_sum(total, thread, lanes, partials, BEND_SUM)


@wp.kernel
def energy_metrics(
    particle_position: wp.array(dtype=wp.vec3),
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_mass: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    gravity: wp.vec3,
    half_dt: float,
    particle_count: int,
    lanes: int,
    per_thread: int,
    partials: wp.array2d(dtype=float),
):
    """Block partials of kinetic m |v|^2 / 2 (v at the substep's end: the half-step velocity + g dt / 2)
    and potential -m g . x energy of the moving points [J]."""
    thread = wp.tid()
    kinetic = float(0.0)
    potential = float(0.0)
    for k in range(per_thread):
        i = reduction_element(thread, lanes, k, per_thread)
        if i < particle_count:
            if particle_inv_mass[i] != 0.0:
                m = particle_mass[i]
                v = particle_velocity[i] + gravity * half_dt
                kinetic += 0.5 * m * wp.dot(v, v)
                potential += -m * wp.dot(gravity, particle_position[i])
    store_block_sum(kinetic, thread, lanes, partials, KINETIC)
    store_block_sum(potential, thread, lanes, partials, POTENTIAL)


@wp.func
def run_holding(constraint: int, run_start: wp.array(dtype=int)):
    """The run holding ``constraint``: runs r = 0 .. R - 1 hold constraints run_start[r]
    .. run_start[r + 1] - 1 (R + 1 entries, the last the constraint count); the last r
    with run_start[r] <= constraint, clamped to R - 1 (a binary search)."""
    low = int(0)
    high = run_start.shape[0] - 2
    while low < high:
        middle = (low + high + 1) / 2
        if run_start[middle] <= constraint:
            low = middle
        else:
            high = middle - 1
    return low


@wp.kernel
def residual_metrics(
    run_start: wp.array(dtype=int),  # R + 1: each run's first constraint, then the count
    run_length_start: wp.array(dtype=int),
    run_lambda_start: wp.array(dtype=int),
    run_alpha_tilde: wp.array(dtype=float),
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_anchor_distance: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    constraint_count: int,
    lanes: int,
    per_thread: int,
    partials: wp.array2d(dtype=float),
):
    """XPBD residual C + alpha~ lambda [m] of every constraint after the last substep,
    each with its run's compliance (alpha~ = compliance / dt^2), lengths and lambdas: sum
    of squares (block partials) (a slack unilateral constraint, negative length -L and C <= 0, has none).
    A run without lambdas (lambda start -1) has alpha~ lambda = 0; one of attachments to
    anchors (length start -1) has the limit L = d_i - d_j from the anchor distances d
    (``anchored_signed_rest``)."""
    thread = wp.tid()
    total = float(0.0)
    # A thread's constraints come in increasing order: one search, then steps forward.
    run = run_holding(reduction_element(thread, lanes, 0, per_thread), run_start)
    first = run_start[run]
    end = run_start[run + 1]
    length_start = run_length_start[run]
    lambda_start = run_lambda_start[run]
    alpha_tilde = run_alpha_tilde[run]
    for j in range(per_thread):
        c = reduction_element(thread, lanes, j, per_thread)
        if c < constraint_count:
            while c >= end:
                run += 1
                first = end
                end = run_start[run + 1]
                length_start = run_length_start[run]
                lambda_start = run_lambda_start[run]
                alpha_tilde = run_alpha_tilde[run]
            k = c - first
            ij = constraint_points[c]
            signed_rest = float(0.0)
            if length_start < 0:
                signed_rest = anchored_signed_rest(ij, particle_anchor_distance)
            else:
                signed_rest = constraint_rest_length[length_start + k]
            C = wp.length(particle_position[ij[0]] - particle_position[ij[1]]) - wp.abs(signed_rest)
            if signed_rest >= 0.0 or C > 0.0:
                r = C
                if lambda_start >= 0:
                    r = C + alpha_tilde * constraint_lambda[lambda_start + k]
                total += r * r
    store_block_sum(total, thread, lanes, partials, RESIDUAL_SQUARED)


@wp.func
def record_penetration(depth: float, results: wp.array(dtype=float)):
    if depth > PENETRATION_TOLERANCE:
        wp.atomic_add(results, PENETRATION_COUNT, 1.0)
        wp.atomic_max(results, PENETRATION_MAX, depth)


@wp.kernel
def analytic_penetration(
    particle_position: wp.array(dtype=wp.vec3),
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    collider_shape: wp.array(dtype=int),
    collider_rotation: wp.array2d(dtype=wp.mat33),
    collider_translation: wp.array2d(dtype=wp.vec3),
    collider_dimensions: wp.array(dtype=wp.vec3),
    collider_thickness: wp.array(dtype=float),
    particle_cloth: wp.array(dtype=int),
    ignored: wp.array2d(dtype=int),
    row: int,
    results: wp.array(dtype=float),
):
    """Points closer to an analytic collider than cloth + collider thickness, at pose ``row``;
    not a filtered pair's (``collide.pair_ignored``)."""
    i = wp.tid()
    if particle_inv_mass[i] == 0.0:
        return
    for c in range(collider_shape.shape[0]):
        if pair_ignored(particle_cloth, ignored, i, c):
            continue
        p = pose_local(particle_position[i], collider_rotation, collider_translation, row, c)
        d, n = collider_signed_distance(collider_shape[c], p, collider_dimensions[c])
        record_penetration(particle_thickness[i] + collider_thickness[c] - d, results)


@wp.kernel
def mesh_penetration(
    particle_position: wp.array(dtype=wp.vec3),
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    mesh_id: wp.array(dtype=wp.uint64),
    mesh_closed: wp.array(dtype=int),
    mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3),
    mesh_thickness: wp.array(dtype=float),
    particle_cloth: wp.array(dtype=int),
    ignored: wp.array2d(dtype=int),
    row: int,
    results: wp.array(dtype=float),
):
    """Points closer to a mesh than the contact thickness, or inside a closed mesh, as the first
    frame's pass reads it (``mesh_collide.query_closed_mesh``); not a filtered pair's."""
    i = wp.tid()
    if particle_inv_mass[i] == 0.0:
        return
    for c in range(mesh_id.shape[0]):
        if pair_ignored(particle_cloth, ignored, i, c):
            continue
        p = pose_local(particle_position[i], mesh_rotation, mesh_translation, row, c)
        margin = particle_thickness[i] + mesh_thickness[c]
        if mesh_closed[c] != 0:
            query = query_closed_mesh(mesh_id[c], mesh_closed[c], p)
            if query.result:
                closest = wp.mesh_eval_position(mesh_id[c], query.face, query.u, query.v)
                record_penetration(margin - query.sign * wp.length(p - closest), results)
        else:
            open_query = wp.mesh_query_point_no_sign(mesh_id[c], p, margin)
            if open_query.result:
                closest = wp.mesh_eval_position(mesh_id[c], open_query.face, open_query.u, open_query.v)
                record_penetration(margin - wp.length(p - closest), results)


@wp.kernel
def self_crossings(
    bvh: wp.uint64,
    edge_wings: wp.array(dtype=wp.vec4i),
    triangle_points: wp.array(dtype=wp.vec3i),
    particle_position: wp.array(dtype=wp.vec3),
    results: wp.array(dtype=float),
):
    """Count the (edge, triangle) pairs of the self-colliding cloths that share no point and
    cross (``segment_crosses_triangle``), the edges (i, j) the first two of ``edge_wings``
    (``model.edge_wings``), the triangles found through ``bvh`` over their boxes at these
    positions: one for each place an edge pierces the cloth."""
    edge = edge_wings[wp.tid()]
    p = particle_position[edge[0]]
    q = particle_position[edge[1]]
    query = wp.bvh_query_aabb(bvh, wp.min(p, q), wp.max(p, q))
    face = int(0)
    while wp.bvh_query_next(query, face):
        t = triangle_points[face]
        if not shares_a_point(t, edge[0], edge[1]) and segment_crosses_triangle(
                p, q, particle_position[t[0]], particle_position[t[1]], particle_position[t[2]]):
            wp.atomic_add(results, SELF_CROSSINGS, 1.0)
