"""Cloth points against triangle-mesh colliders, through each mesh's BVH (wp.Mesh).

Meshes are queried in their own canonical frame (world = R local + t, a pose
per substep boundary), so a rigidly moving mesh needs no refit: the point's
start and end positions are taken into the mesh's start and end frames and
the relative motion is what is tested. Per point and mesh:

1. Swept test: a ray along the relative motion p_prev -> p, for a move longer
   than ``margin`` or one that ends inside (or across the nearest face of an
   open mesh). Hitting the front of a face (or either side of an open mesh)
   within the motion means the point crossed the surface: it is put back on
   the side it came from, onto the face's plane offset by ``margin``, keeping
   its tangential motion. Nothing tunnels, however fast the collider.
2. Proximity: the closest point c within ``margin``; the point is pushed to
   distance ``margin`` along the outward direction (for a closed mesh, the
   side is the mesh's inside/outside sign; for an open mesh, the side the
   point started on).
3. Inside a closed mesh: only a point that starts the run intersecting can be
   there (afterwards the swept test stops every crossing), so in the first
   frame a point inside the mesh's bounds and not near its surface gets the
   closest point with the ray-vote sign; if inside, it goes out to ``margin``
   and its start position moves with it, adding no velocity.

A deforming mesh (time-sampled points) is interpolated between its frame
samples at every substep and its BVH refit, not rebuilt; a point's start
position is carried with the velocity of the surface nearest to it, so the
tests above see the motion relative to the surface. Friction acts on the
motion relative to the mesh, as for analytic colliders.
"""

import warp as wp

from .collide import into_collider_frame, respond_in_collider_frame

NO_HIT = wp.constant(1.0e30)
# The swept ray starts this far [m] behind the start position, so that a point
# resting exactly on the surface still sees the face it is about to cross.
SWEEP_BACKOFF = wp.constant(1.0e-4)


@wp.func
def outward_direction(p: wp.vec3, closest: wp.vec3, face_normal: wp.vec3, side: float, on_side: bool):
    """Unit vector from the surface towards the side the point belongs on (``side``
    times the face normal): the direction between the point and its closest point
    (flipped when the point is on the wrong side) where that agrees with the face,
    else the face normal times ``side`` (at edges and for points on the surface)."""
    d = p - closest
    if not on_side:
        d = -d
    length = wp.length(d)
    if length > 1.0e-9:
        n = d / length
        if wp.dot(n, face_normal) * side > 0.0:
            return n
    return face_normal * side


@wp.func
def mesh_contact_local(
    mesh: wp.uint64, closed: int, bounds_lower: wp.vec3, bounds_upper: wp.vec3, p: wp.vec3, p_previous: wp.vec3,
    margin: float, deep_check: int,
):
    """In the mesh's frame: return (pushed p, push of the start position, normal, depth)."""
    depth = float(0.0)
    normal = wp.vec3(0.0)
    previous_push = wp.vec3(0.0)
    motion = p - p_previous
    travel = wp.length(motion)
    query = wp.mesh_query_point_sign_normal(mesh, p, margin)
    # The swept ray only where the move could have crossed the surface: longer than the
    # margin, or ending inside (closed) or on the other side of the nearest face (open). A
    # shorter move that crosses ends within margin of the surface, so the query finds it.
    # Most points in contact move far less than the margin a substep (the rock sample: the
    # same positions bit for bit, 1.37x faster a frame on the CPU).
    closest = wp.vec3(0.0)
    face_normal = wp.vec3(0.0)
    if query.result:
        closest = wp.mesh_eval_position(mesh, query.face, query.u, query.v)
        face_normal = wp.mesh_eval_face_normal(mesh, query.face)
    sweep = travel > margin
    if travel > 0.0 and not sweep and query.result:
        if closed != 0:
            sweep = query.sign < 0.0
        else:
            sweep = wp.dot(p_previous - closest, face_normal) * wp.dot(p - closest, face_normal) <= 0.0
    crossed = False
    if sweep:
        direction = motion / travel
        ray = wp.mesh_query_ray(mesh, p_previous - direction * SWEEP_BACKOFF, direction, travel + SWEEP_BACKOFF)
        if ray.result and (ray.sign > 0.0 or closed == 0):
            side = wp.sign(ray.sign)
            normal = ray.normal * side
            # Back onto the crossed face's plane, margin off it; the tangential
            # motion stays, for friction to judge.
            hit = p_previous + direction * (ray.t - SWEEP_BACKOFF)
            depth = margin - wp.dot(p - hit, normal)
            p = p + normal * depth
            crossed = True
    if not crossed:
        if query.result:
            # A closed mesh's points belong outside; an open surface has no inside,
            # so a point belongs on the side it started on.
            side = float(1.0)
            on_side = query.sign > 0.0
            if closed == 0:
                side = wp.sign(wp.dot(p_previous - closest, face_normal))
                if side == 0.0:
                    side = 1.0
                on_side = wp.dot(p - closest, face_normal) * side >= 0.0
            normal = outward_direction(p, closest, face_normal, side, on_side)
            separation = wp.dot(p - closest, normal)
            if separation < margin:
                depth = margin - separation
                p = p + normal * depth
                if closed != 0 and query.sign < 0.0:
                    previous_push = normal * depth
        elif closed != 0 and deep_check != 0:
            inside_bounds = (p[0] > bounds_lower[0] and p[1] > bounds_lower[1] and p[2] > bounds_lower[2]
                             and p[0] < bounds_upper[0] and p[1] < bounds_upper[1] and p[2] < bounds_upper[2])
            if inside_bounds:
                deep = wp.mesh_query_point(mesh, p, NO_HIT)
                if deep.result and deep.sign < 0.0:
                    closest = wp.mesh_eval_position(mesh, deep.face, deep.u, deep.v)
                    normal = outward_direction(p, closest, wp.mesh_eval_face_normal(mesh, deep.face), 1.0, False)
                    depth = wp.length(closest - p) + margin
                    p = closest + normal * margin
                    previous_push = normal * depth
    return p, previous_push, normal, depth


@wp.kernel
def interpolate_mesh_points(
    frame_start: wp.array(dtype=wp.vec3),
    frame_end: wp.array(dtype=wp.vec3),
    alpha: float,
    inv_frame_dt: float,
    mesh_points: wp.array(dtype=wp.vec3),
    mesh_velocities: wp.array(dtype=wp.vec3),
):
    """A deforming mesh at a substep's end: x = a + alpha (b - a), v = (b - a) / frame_dt,
    between the frame's two time samples a and b."""
    tid = wp.tid()
    a = frame_start[tid]
    b = frame_end[tid]
    mesh_points[tid] = a + (b - a) * alpha
    mesh_velocities[tid] = (b - a) * inv_frame_dt


@wp.kernel
def collide_meshes(
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    particle_friction: wp.array(dtype=float),
    mesh_id: wp.array(dtype=wp.uint64),
    mesh_closed: wp.array(dtype=int),
    mesh_bounds_lower: wp.array(dtype=wp.vec3),
    mesh_bounds_upper: wp.array(dtype=wp.vec3),
    mesh_rotation: wp.array2d(dtype=wp.mat33),
    mesh_translation: wp.array2d(dtype=wp.vec3),
    mesh_thickness: wp.array(dtype=float),
    mesh_friction: wp.array(dtype=float),
    mesh_deforming: wp.array(dtype=int),
    deep_check: wp.array(dtype=int),
    substep: int,
    dt: float,
    friction_scale: float,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
):
    """Push each movable point out of every mesh collider, then apply friction of coefficient
    mu = friction_scale (particle + mesh) / 2 (a scale of 0: frictionless)."""
    tid = wp.tid()
    if particle_inv_mass[tid] == 0.0:
        return
    x = particle_position[tid]
    x_previous = particle_previous[tid]
    x_predicted = particle_predicted[tid]
    for c in range(mesh_id.shape[0]):
        rotation, translation, p, p_previous = into_collider_frame(
            x, x_previous, mesh_rotation, mesh_translation, substep, c
        )
        if mesh_deforming[c] != 0:
            # Carry the start position with the surface it was nearest, so that
            # p - p_previous is the motion relative to the deforming mesh.
            nearest = wp.mesh_query_point_no_sign(mesh_id[c], p_previous, NO_HIT)
            if nearest.result:
                p_previous = p_previous + wp.mesh_eval_velocity(mesh_id[c], nearest.face, nearest.u, nearest.v) * dt
        margin = particle_thickness[tid] + mesh_thickness[c]
        p, previous_push, n, depth = mesh_contact_local(
            mesh_id[c], mesh_closed[c], mesh_bounds_lower[c], mesh_bounds_upper[c], p, p_previous, margin,
            deep_check[0],
        )
        mu = friction_scale * 0.5 * (particle_friction[tid] + mesh_friction[c])
        x, x_previous, x_predicted = respond_in_collider_frame(
            p, p_previous, previous_push, n, depth, mu, rotation, translation, x, x_previous, x_predicted
        )
    particle_position[tid] = x
    particle_previous[tid] = x_previous
    particle_predicted[tid] = x_predicted
