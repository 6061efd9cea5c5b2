"""Per-frame accuracy figures, reduced on the device with atomics into one small
results array (read back once a frame). Each thread of a reduction takes
REDUCTION_CHUNK neighbouring elements and adds its partial sum (and extreme, and
each run of equal histogram bins) with one atomic: one atomic an element on one
address serialises millions of them a frame at 1M points.

Slots of ``results``: see usdcloth.metrics.SLOTS. Strains also fill a histogram
of log-spaced bins, from which percentiles are read to within a bin.
"""

import warp as wp

from .collide import collider_signed_distance, pose_local
from .constraints import anchored_signed_rest

STRAIN_MAX = wp.constant(0)
STRAIN_SUM = wp.constant(1)
BEND_MAX = wp.constant(2)
BEND_SUM = wp.constant(3)
PENETRATION_COUNT = wp.constant(4)
PENETRATION_MAX = wp.constant(5)
KINETIC = wp.constant(6)
POTENTIAL = wp.constant(7)
RESIDUAL_SQUARED = wp.constant(8)
# Elements (edges, hinges, points, constraints) a thread of a reduction takes.
REDUCTION_CHUNK = wp.constant(32)
# Depth [m] below which a point counts as resting on a surface, not inside it.
PENETRATION_TOLERANCE = wp.constant(1.0e-5)


@wp.kernel
def clear_measurement(results: wp.array(dtype=float), histogram: wp.array(dtype=int)):
    """Zero one measurement's results and histogram (a launch, so that a graph records it)."""
    i = wp.tid()
    if i < results.shape[0]:
        results[i] = 0.0
    if i < histogram.shape[0]:
        histogram[i] = 0


@wp.kernel
def store_measurement(
    results: wp.array(dtype=float),
    histogram: wp.array(dtype=int),
    row: wp.array(dtype=int),
    results_table: wp.array2d(dtype=float),
    histogram_table: wp.array2d(dtype=int),
):
    """Copy one measurement into row ``row[0]`` of the tables (the row read on the device,
    so that one captured graph serves every row)."""
    i = wp.tid()
    r = row[0]
    if i < results.shape[0]:
        results_table[r, i] = results[i]
    if i < histogram.shape[0]:
        histogram_table[r, i] = histogram[i]


@wp.func
def strain_bin(strain: float, lowest_log10: float, bins_per_decade: float, bins: int):
    """Histogram bin of a strain: bin 0 holds strain <= 10^lowest_log10 (compression too)."""
    if strain <= 0.0:
        return 0
    b = int((wp.log10(strain) - lowest_log10) * bins_per_decade) + 1
    return wp.clamp(b, 0, bins - 1)


@wp.func
def chunk_end(chunk: int, count: int):
    """One past the last element of thread ``chunk``'s REDUCTION_CHUNK elements of ``count``."""
    return wp.min((chunk + 1) * REDUCTION_CHUNK, count)


@wp.kernel
def stretch_metrics(
    edge_points: wp.array(dtype=wp.vec2i),
    edge_rest_length: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    lowest_log10: float,
    bins_per_decade: float,
    edge_count: int,
    results: wp.array(dtype=float),
    histogram: wp.array(dtype=int),
):
    """Strain (|x_i - x_j| - L) / L of each edge: max, sum and histogram, REDUCTION_CHUNK
    edges a thread (a neighbouring edge's strain mostly falls in the same bin: a run of
    equal bins is one atomic)."""
    chunk = wp.tid()
    largest = float(-1.0e30)
    total = float(0.0)
    run_bin = int(0)
    run_length = int(0)
    for e in range(chunk * REDUCTION_CHUNK, chunk_end(chunk, edge_count)):
        ij = edge_points[e]
        rest = edge_rest_length[e]
        strain = (wp.length(particle_position[ij[0]] - particle_position[ij[1]]) - rest) / rest
        largest = wp.max(largest, strain)
        total += strain
        b = strain_bin(strain, lowest_log10, bins_per_decade, histogram.shape[0])
        if b != run_bin and run_length > 0:
            wp.atomic_add(histogram, run_bin, run_length)
            run_length = 0
        run_bin = b
        run_length += 1
    wp.atomic_max(results, STRAIN_MAX, largest)
    wp.atomic_add(results, STRAIN_SUM, total)
    wp.atomic_add(histogram, run_bin, run_length)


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
    results: wp.array(dtype=float),
):
    """|theta - theta_rest| of each hinge, wrapped to [0, pi]: max and sum [rad],
    REDUCTION_CHUNK hinges a thread."""
    chunk = wp.tid()
    largest = float(0.0)
    total = float(0.0)
    for h in range(chunk * REDUCTION_CHUNK, chunk_end(chunk, hinge_count)):
        p = hinge_points[h]
        theta = dihedral_angle(particle_position[p[0]], particle_position[p[1]], particle_position[p[2]],
                               particle_position[p[3]])
        error = wp.abs(theta - hinge_rest_angle[h])
        if error > wp.pi:
            error = 2.0 * wp.pi - error
        largest = wp.max(largest, error)
        total += error
    wp.atomic_max(results, BEND_MAX, largest)
    wp.atomic_add(results, BEND_SUM, total)


@wp.kernel
def energy_metrics(
    particle_position: wp.array(dtype=wp.vec3),
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_mass: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    gravity: wp.vec3,
    half_dt: float,
    particle_count: int,
    results: wp.array(dtype=float),
):
    """Kinetic m |v|^2 / 2 (v at the substep's end: the half-step velocity + g dt / 2)
    and potential -m g . x energy of the moving points [J], REDUCTION_CHUNK points a thread."""
    chunk = wp.tid()
    kinetic = float(0.0)
    potential = float(0.0)
    for i in range(chunk * REDUCTION_CHUNK, chunk_end(chunk, particle_count)):
        if particle_inv_mass[i] != 0.0:
            m = particle_mass[i]
            v = particle_velocity[i] + gravity * half_dt
            kinetic += 0.5 * m * wp.dot(v, v)
            potential += -m * wp.dot(gravity, particle_position[i])
    wp.atomic_add(results, KINETIC, kinetic)
    wp.atomic_add(results, POTENTIAL, potential)


@wp.kernel
def residual_metrics(
    run_start: int,
    length_start: int,
    lambda_start: int,
    alpha_tilde: float,
    run_count: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_anchor_distance: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    results: wp.array(dtype=float),
):
    """XPBD residual of one run of constraints (one compliance) after the last substep,
    C + alpha~ lambda [m]: sum of squares (a slack unilateral constraint, negative
    length -L and C <= 0, has none), REDUCTION_CHUNK constraints a thread. A run without
    lambdas (lambda_start -1) has alpha~ lambda = 0; one of attachments to anchors
    (length_start -1) has the limit L = d_i - d_j from the anchor distances d
    (``anchored_signed_rest``)."""
    chunk = wp.tid()
    total = float(0.0)
    for k in range(chunk * REDUCTION_CHUNK, chunk_end(chunk, run_count)):
        ij = constraint_points[run_start + k]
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
    wp.atomic_add(results, RESIDUAL_SQUARED, total)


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
    row: int,
    results: wp.array(dtype=float),
):
    """Points closer to an analytic collider than cloth + collider thickness, at pose ``row``."""
    i = wp.tid()
    if particle_inv_mass[i] == 0.0:
        return
    for c in range(collider_shape.shape[0]):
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
    row: int,
    results: wp.array(dtype=float),
):
    """Points closer to a mesh than the contact thickness, or inside a closed mesh (ray-vote sign)."""
    i = wp.tid()
    if particle_inv_mass[i] == 0.0:
        return
    for c in range(mesh_id.shape[0]):
        p = pose_local(particle_position[i], mesh_rotation, mesh_translation, row, c)
        margin = particle_thickness[i] + mesh_thickness[c]
        if mesh_closed[c] != 0:
            query = wp.mesh_query_point(mesh_id[c], p, 1.0e30)
            if query.result:
                closest = wp.mesh_eval_position(mesh_id[c], query.face, query.u, query.v)
                record_penetration(margin - query.sign * wp.length(p - closest), results)
        else:
            open_query = wp.mesh_query_point_no_sign(mesh_id[c], p, margin)
            if open_query.result:
                closest = wp.mesh_eval_position(mesh_id[c], open_query.face, open_query.u, open_query.v)
                record_penetration(margin - wp.length(p - closest), results)
