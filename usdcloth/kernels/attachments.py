"""Attached points: kinematic points that follow a target prim's rigid motion, a deforming
mesh's surface, or (pinned points) their own authored animation."""

import warp as wp

from .collide import pose_local


@wp.func
def held_motion(point: int, particle_velocity: wp.array(dtype=wp.vec3)):
    """v = 0 for a point just moved onto its target (its prediction left x_predicted = x_prev,
    inverse mass 0): the substep's velocity update, v + (x - x_predicted) / dt, then leaves it
    v = (x - x_prev) / dt, the motion its pin or target gave it: its velocity where the cache
    writes velocities, and where it lets go (cloth:releaseTime)."""
    particle_velocity[point] = wp.vec3(0.0)


@wp.kernel
def follow_targets(
    attachment_point: wp.array(dtype=int),
    attachment_local: wp.array(dtype=wp.vec3),
    attachment_target: wp.array(dtype=int),
    target_rotation: wp.array2d(dtype=wp.mat33),
    target_translation: wp.array2d(dtype=wp.vec3),
    row: int,
    particle_position: wp.array(dtype=wp.vec3),
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """x = R_row l + t_row: the point's start-frame offset l in its target's frame,
    carried by the target's pose at pose-table row ``row`` (the substep's end); v = 0, so
    that the substep's velocity update leaves the motion (``held_motion``)."""
    a = wp.tid()
    t = attachment_target[a]
    point = attachment_point[a]
    particle_position[point] = target_rotation[row, t] * attachment_local[a] + target_translation[row, t]
    held_motion(point, particle_velocity)


@wp.kernel
def follow_animation(
    point: wp.array(dtype=int),
    positions: wp.array2d(dtype=wp.vec3),
    row: int,
    particle_position: wp.array(dtype=wp.vec3),
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """x = the pinned point's authored world position at table row ``row`` (the substep's
    end); v = 0 (``held_motion``)."""
    j = wp.tid()
    particle_position[point[j]] = positions[row, j]
    held_motion(point[j], particle_velocity)


@wp.kernel
def bind_to_surfaces(
    attachment_point: wp.array(dtype=int),
    attachment_slot: wp.array(dtype=int),
    mesh_id: wp.array(dtype=wp.uint64),
    mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3),
    particle_position: wp.array(dtype=wp.vec3),
    binding_face: wp.array(dtype=int),
    binding_uv: wp.array(dtype=wp.vec2),
    binding_offset: wp.array(dtype=float),
):
    """Bind each point to its closest location on a deforming mesh at the start:
    face f, barycentrics (u, v) and the signed distance d along the face normal."""
    a = wp.tid()
    slot = attachment_slot[a]
    mesh = mesh_id[slot]
    p = pose_local(particle_position[attachment_point[a]], mesh_rotation, mesh_translation, 0, slot)
    query = wp.mesh_query_point_no_sign(mesh, p, 1.0e30)
    binding_face[a] = query.face
    binding_uv[a] = wp.vec2(query.u, query.v)
    closest = wp.mesh_eval_position(mesh, query.face, query.u, query.v)
    binding_offset[a] = wp.dot(p - closest, wp.mesh_eval_face_normal(mesh, query.face))


@wp.kernel
def follow_surfaces(
    attachment_point: wp.array(dtype=int),
    attachment_slot: wp.array(dtype=int),
    mesh_id: wp.array(dtype=wp.uint64),
    binding_face: wp.array(dtype=int),
    binding_uv: wp.array(dtype=wp.vec2),
    binding_offset: wp.array(dtype=float),
    mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3),
    row: int,
    particle_position: wp.array(dtype=wp.vec3),
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """x = R (c(f, u, v) + d n_f) + t on the deforming mesh as it is now; v = 0
    (``held_motion``)."""
    a = wp.tid()
    slot = attachment_slot[a]
    mesh = mesh_id[slot]
    face = binding_face[a]
    uv = binding_uv[a]
    local = wp.mesh_eval_position(mesh, face, uv[0], uv[1]) + wp.mesh_eval_face_normal(mesh, face) * binding_offset[a]
    particle_position[attachment_point[a]] = mesh_rotation[row, slot] * local + mesh_translation[row, slot]
    held_motion(attachment_point[a], particle_velocity)
