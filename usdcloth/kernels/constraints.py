"""XPBD distance constraints (stretch and bending), Gauss-Seidel over colours.

Macklin, Müller, Chentanez 2016, "XPBD: Position-Based Simulation of Compliant
Constrained Dynamics", eqs. 17-18.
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
def distance_constraint_step(
    c: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    constraint_compliance: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    inv_dt2: float,
    constraint_lambda: wp.array(dtype=float),
):
    """Constraint c's points i, j, their inverse masses, its Delta lambda and its
    direction n; the caller applies x_i += w_i dl n, x_j -= w_j dl n, lambda += dl.
    A negative length -L marks a unilateral constraint (a long-range attachment,
    C = |x_i - x_j| - L <= 0): it does nothing while its points are no further
    apart than L. (The sign saves a flag array: 4 bytes a constraint.)"""
    ij = constraint_points[c]
    xi = particle_position[ij[0]]
    xj = particle_position[ij[1]]
    wi = particle_inv_mass[ij[0]]
    wj = particle_inv_mass[ij[1]]
    signed_rest = constraint_rest_length[c]
    rest = wp.abs(signed_rest)
    dl = float(0.0)
    if signed_rest >= 0.0 or wp.length(xi - xj) > rest:
        dl = distance_delta_lambda(xi, xj, wi, wj, rest, constraint_compliance[c] * inv_dt2, constraint_lambda[c])
    return ij[0], ij[1], wi, wj, dl, distance_direction(xi, xj)


@wp.kernel
def solve_distance_colour(
    colour_start: int,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    constraint_compliance: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    inv_dt2: float,
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One colour of constraints: no two share a point, so the updates do not race."""
    c = colour_start + wp.tid()
    i, j, wi, wj, dl, n = distance_constraint_step(
        c, constraint_points, constraint_rest_length, constraint_compliance, particle_inv_mass,
        particle_position, inv_dt2, constraint_lambda,
    )
    constraint_lambda[c] = constraint_lambda[c] + dl
    particle_position[i] = particle_position[i] + n * (wi * dl)
    particle_position[j] = particle_position[j] - n * (wj * dl)
