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
    """One colour of constraints: no two share a point, so the updates do not race.
    x_i += w_i dl n, x_j -= w_j dl n, lambda += dl."""
    c = colour_start + wp.tid()
    ij = constraint_points[c]
    i = ij[0]
    j = ij[1]
    xi = particle_position[i]
    xj = particle_position[j]
    wi = particle_inv_mass[i]
    wj = particle_inv_mass[j]
    dl = distance_delta_lambda(
        xi, xj, wi, wj, constraint_rest_length[c], constraint_compliance[c] * inv_dt2, constraint_lambda[c]
    )
    n = distance_direction(xi, xj)
    constraint_lambda[c] = constraint_lambda[c] + dl
    particle_position[i] = xi + n * (wi * dl)
    particle_position[j] = xj - n * (wj * dl)
