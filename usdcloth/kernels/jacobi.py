"""Jacobi XPBD distance constraints: all constraints at once, corrections summed
atomically and averaged per point (for comparison with coloured Gauss-Seidel).

Averaging is folded into each constraint: its Delta lambda is scaled by
1 / max(n_i, n_j), with n the number of constraints on a point, so that a
point's summed correction is at most the mean of its constraints' full
corrections (Müller et al. 2014's averaging) and lambda stays the sum of what
was really applied, which keeps XPBD's fixed point C = -alpha~ lambda.

The sums are in fixed point (``fixed_point``), so a GPU's pass gives the same positions
each run.
"""

import warp as wp

from .constraints import distance_correction
from .fixed_point import vec3_from_fixed, vec3_to_fixed, vec3l


@wp.kernel
def accumulate_distance(
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    constraint_compliance: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_constraint_count: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    inv_dt2: float,
    delta_scale: float,
    constraint_lambda: wp.array(dtype=float),
    particle_delta: wp.array(dtype=vec3l),
):
    """Each constraint adds its averaged corrections w dl n / max(n_i, n_j) [m] to its points'
    sums, in steps of 1 / ``delta_scale`` [m] (``fixed_point.to_fixed``)."""
    c = wp.tid()
    ij = constraint_points[c]
    i = ij[0]
    j = ij[1]
    xi, xj, wi, wj, dl, n = distance_correction(ij, constraint_rest_length[c], particle_inv_mass,
                                                constraint_compliance[c] * inv_dt2, constraint_lambda[c],
                                                particle_position)
    dl = dl / wp.max(particle_constraint_count[i], particle_constraint_count[j])
    constraint_lambda[c] = constraint_lambda[c] + dl
    wp.atomic_add(particle_delta, i, vec3_to_fixed(n * (wi * dl), delta_scale))
    wp.atomic_add(particle_delta, j, vec3_to_fixed(-n * (wj * dl), delta_scale))


@wp.kernel
def apply_delta(particle_delta: wp.array(dtype=vec3l), delta_scale: float, particle_position: wp.array(dtype=wp.vec3)):
    """x += sum of corrections (fixed point, steps of 1 / ``delta_scale`` [m]), then clear the
    sum for the next pass."""
    tid = wp.tid()
    particle_position[tid] = particle_position[tid] + vec3_from_fixed(particle_delta[tid], delta_scale)
    particle_delta[tid] = vec3l()
