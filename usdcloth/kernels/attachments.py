"""Attached points: kinematic points that follow a target prim's rigid motion."""

import warp as wp


@wp.kernel
def follow_targets(
    attachment_point: wp.array(dtype=int),
    attachment_local: wp.array(dtype=wp.vec3),
    attachment_target: wp.array(dtype=int),
    target_rotation: wp.array2d(dtype=wp.mat33),
    target_translation: wp.array2d(dtype=wp.vec3),
    row: int,
    particle_position: wp.array(dtype=wp.vec3),
):
    """x = R_row l + t_row: the point's start-frame offset l in its target's frame,
    carried by the target's pose at pose-table row ``row`` (the substep's end)."""
    a = wp.tid()
    t = attachment_target[a]
    particle_position[attachment_point[a]] = target_rotation[row, t] * attachment_local[a] + target_translation[row, t]
