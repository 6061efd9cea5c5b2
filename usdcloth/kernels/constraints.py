"""XPBD distance constraints (stretch, bending, long-range), Gauss-Seidel over colours.

Macklin, Müller, Chentanez 2016, "XPBD: Position-Based Simulation of Compliant
Constrained Dynamics", eqs. 17-18. Every colour has one compliance, passed as a
number: a stiff colour (compliance 0) needs no lambda at all, since its
Delta lambda = -C / (w_i + w_j) does not depend on it, and neither does a compliant
one solved once a substep (lambda starts each substep at 0), so lambdas are kept
(in a compact array, from ``lambda_start``) only for compliant colours iterated
more than once or whose residual is measured. Long-range attachments to anchors
take their limits from a length a point (``solve_anchored_colour``).
"""

import warp as wp


@wp.func
def distance_delta_lambda(
    xi: wp.vec3, xj: wp.vec3, wi: float, wj: float, rest_length: float, alpha_tilde: float, lambda_: float
):
    """Delta lambda = (-C - alpha~ lambda) / (w_i + w_j + alpha~), with
    C = |x_i - x_j| - L and alpha~ = compliance / dt^2. Returns 0 when nothing can move."""
    denominator = wi + wj + alpha_tilde
    length = wp.length(xi - xj)
    if denominator == 0.0 or length == 0.0:
        return 0.0
    return (-(length - rest_length) - alpha_tilde * lambda_) / denominator


@wp.func
def distance_direction(xi: wp.vec3, xj: wp.vec3):
    """grad_xi C = (x_i - x_j) / |x_i - x_j| (zero for coincident points)."""
    d = xi - xj
    length = wp.length(d)
    if length == 0.0:
        return wp.vec3(0.0)
    return d / length


@wp.func
def signed_distance_delta_lambda(
    xi: wp.vec3, xj: wp.vec3, wi: float, wj: float, signed_rest: float, alpha_tilde: float, lambda_: float
):
    """``distance_delta_lambda`` for a signed length: a negative length -L marks a
    unilateral constraint (a long-range attachment, C = |x_i - x_j| - L <= 0), which
    does nothing while its points are no further apart than L. (The sign saves a
    flag array: 4 bytes a constraint.)"""
    rest = wp.abs(signed_rest)
    if signed_rest >= 0.0 or wp.length(xi - xj) > rest:
        return distance_delta_lambda(xi, xj, wi, wj, rest, alpha_tilde, lambda_)
    return 0.0


@wp.func
def anchored_rest_from_distances(di: float, dj: float):
    """The signed rest length of a long-range attachment up the shortest-path tree to an
    anchor: -(d_i - d_j), unilateral with limit d_i - d_j, d the points' path lengths
    to their anchor [m] (one a point instead of a stored length a constraint)."""
    return dj - di


@wp.func
def anchored_signed_rest(ij: wp.vec2i, particle_anchor_distance: wp.array(dtype=float)):
    """``anchored_rest_from_distances`` of points ij[0], ij[1]."""
    return anchored_rest_from_distances(particle_anchor_distance[ij[0]], particle_anchor_distance[ij[1]])


@wp.func
def distance_correction(
    ij: wp.vec2i,
    signed_rest: float,
    particle_inv_mass: wp.array(dtype=float),
    alpha_tilde: float,
    lambda_: float,
    particle_position: wp.array(dtype=wp.vec3),
):
    """A distance constraint between points ij[0], ij[1] of signed rest length
    ``signed_rest`` [m] (see ``signed_distance_delta_lambda``): their positions and inverse
    masses, its Delta lambda dl and its direction n = grad_xi C; x_i += w_i dl n,
    x_j -= w_j dl n applies it. Returns (x_i, x_j, w_i, w_j, dl, n)."""
    xi = particle_position[ij[0]]
    xj = particle_position[ij[1]]
    wi = particle_inv_mass[ij[0]]
    wj = particle_inv_mass[ij[1]]
    dl = signed_distance_delta_lambda(xi, xj, wi, wj, signed_rest, alpha_tilde, lambda_)
    return xi, xj, wi, wj, dl, distance_direction(xi, xj)


@wp.func
def corrected_pair(xi: wp.vec3, xj: wp.vec3, wi: float, wj: float, signed_rest: float, alpha_tilde: float,
                   lambda_: float):
    """Points x_i, x_j (inverse masses w_i, w_j) after one solve of their distance
    constraint (``signed_distance_delta_lambda``): x_i + w_i dl n, x_j - w_j dl n with
    n = grad_xi C. Returns (x_i', x_j', dl)."""
    dl = signed_distance_delta_lambda(xi, xj, wi, wj, signed_rest, alpha_tilde, lambda_)
    n = distance_direction(xi, xj)
    return xi + n * (wi * dl), xj - n * (wj * dl), dl


@wp.func
def project_distance(
    ij: wp.vec2i,
    signed_rest: float,
    particle_inv_mass: wp.array(dtype=float),
    alpha_tilde: float,
    lambda_: float,
    particle_position: wp.array(dtype=wp.vec3),
):
    """The constraint between points ij[0], ij[1] moves them (``corrected_pair``). Returns
    its Delta lambda dl.

    A point of inverse mass 0 is never written: a colour may hold many constraints on
    one pin (the colouring lets them share it), and none of them moves it."""
    wi = particle_inv_mass[ij[0]]
    wj = particle_inv_mass[ij[1]]
    xi, xj, dl = corrected_pair(particle_position[ij[0]], particle_position[ij[1]], wi, wj, signed_rest,
                                alpha_tilde, lambda_)
    if wi > 0.0:
        particle_position[ij[0]] = xi
    if wj > 0.0:
        particle_position[ij[1]] = xj
    return dl


@wp.kernel
def solve_colour(
    colour_start: int,
    length_start: int,
    alpha_tilde: float,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour of constraints (no two share a point that moves, so the updates do not race) that
    keeps no lambda: stiff ones (alpha~ = 0, where Delta lambda does not depend on lambda)
    and compliant ones solved once a substep (their lambda is 0 at its only use). Constraint
    colour_start + t has its signed length at constraint_rest_length[length_start + t]."""
    tid = wp.tid()
    project_distance(constraint_points[colour_start + tid], constraint_rest_length[length_start + tid],
                     particle_inv_mass, alpha_tilde, 0.0, particle_position)


@wp.kernel
def solve_colour_as_limits(
    colour_start: int,
    length_start: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour solved as stiff limits: each constraint may only shorten its points' distance
    to its length L, |x_i - x_j| <= L (signed length -|L|, ``signed_distance_delta_lambda``),
    whatever its own kind and compliance (the contact strain limit's pass over the stretch
    colours, reading their own lengths)."""
    tid = wp.tid()
    project_distance(constraint_points[colour_start + tid], -wp.abs(constraint_rest_length[length_start + tid]),
                     particle_inv_mass, 0.0, 0.0, particle_position)


@wp.kernel
def solve_compliant_colour(
    colour_start: int,
    length_start: int,
    lambda_start: int,
    alpha_tilde: float,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour of constraints of compliance alpha~ dt^2: as ``solve_colour``, and
    lambda (at lambda_start + the constraint's place in the colour) accumulates dl."""
    tid = wp.tid()
    k = lambda_start + tid
    dl = project_distance(constraint_points[colour_start + tid], constraint_rest_length[length_start + tid],
                          particle_inv_mass, alpha_tilde, constraint_lambda[k], particle_position)
    constraint_lambda[k] = constraint_lambda[k] + dl


@wp.kernel
def solve_anchored_colour(
    colour_start: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    particle_anchor_distance: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour of long-range attachments up the shortest-path tree to an anchor
    (stiff, unilateral): |x_i - x_j| <= d_i - d_j (``anchored_signed_rest``)."""
    ij = constraint_points[colour_start + wp.tid()]
    project_distance(ij, anchored_signed_rest(ij, particle_anchor_distance), particle_inv_mass, 0.0, 0.0,
                     particle_position)
