"""XPBD distance constraints (stretch, bending, long-range), Gauss-Seidel over colours.

Macklin, Müller, Chentanez 2016, "XPBD: Position-Based Simulation of Compliant
Constrained Dynamics", eqs. 17-18. Every colour has one compliance, passed as a
number: a stiff colour (compliance 0) needs no lambda at all, since its
Delta lambda = -C / (w_i + w_j) does not depend on it, so only compliant colours
keep one (in a compact array, from ``lambda_start``).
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
def distance_correction(
    c: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    alpha_tilde: float,
    lambda_: float,
    particle_position: wp.array(dtype=wp.vec3),
):
    """Constraint c's points i, j, their positions and inverse masses, its Delta lambda
    dl and its direction n = grad_xi C: x_i += w_i dl n, x_j -= w_j dl n applies it.
    Returns (i, j, x_i, x_j, w_i, w_j, dl, n)."""
    ij = constraint_points[c]
    xi = particle_position[ij[0]]
    xj = particle_position[ij[1]]
    wi = particle_inv_mass[ij[0]]
    wj = particle_inv_mass[ij[1]]
    dl = signed_distance_delta_lambda(xi, xj, wi, wj, constraint_rest_length[c], alpha_tilde, lambda_)
    return ij[0], ij[1], xi, xj, wi, wj, dl, distance_direction(xi, xj)


@wp.func
def project_distance(
    c: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    alpha_tilde: float,
    lambda_: float,
    particle_position: wp.array(dtype=wp.vec3),
):
    """Constraint c moves its points (``distance_correction``). Returns its Delta lambda dl."""
    i, j, xi, xj, wi, wj, dl, n = distance_correction(c, constraint_points, constraint_rest_length, particle_inv_mass,
                                                      alpha_tilde, lambda_, particle_position)
    particle_position[i] = xi + n * (wi * dl)
    particle_position[j] = xj - n * (wj * dl)
    return dl


@wp.kernel
def solve_stiff_colour(
    colour_start: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour of compliance-0 constraints: no two share a point, so the updates do not race."""
    project_distance(colour_start + wp.tid(), constraint_points, constraint_rest_length, particle_inv_mass,
                     0.0, 0.0, particle_position)


@wp.kernel
def solve_compliant_colour(
    colour_start: int,
    lambda_start: int,
    alpha_tilde: float,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour of constraints of compliance alpha~ dt^2: as the stiff colour, and
    lambda (at lambda_start + the constraint's place in the colour) accumulates dl."""
    tid = wp.tid()
    k = lambda_start + tid
    dl = project_distance(colour_start + tid, constraint_points, constraint_rest_length, particle_inv_mass,
                          alpha_tilde, constraint_lambda[k], particle_position)
    constraint_lambda[k] = constraint_lambda[k] + dl
