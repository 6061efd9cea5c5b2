"""Cloth points against rigid analytic colliders (plane, sphere, box, capsule,
cylinder, frustum, tapered capsule), with thickness and Coulomb friction.

Each collider is given in its canonical frame (shape axis on local +Z):
world = R local + t, with a pose for every substep boundary, so colliders may
move. Signed distance functions return (distance, outward normal) in that
frame; the response projects the point to the surface offset by the combined
thickness and removes tangential motion relative to the collider up to mu
times the penetration depth (Macklin et al. 2014, "Unified Particle Physics",
sec. 6.1).
"""

import warp as wp

SHAPE_PLANE = wp.constant(0)
SHAPE_SPHERE = wp.constant(1)
SHAPE_BOX = wp.constant(2)
SHAPE_CAPSULE = wp.constant(3)
SHAPE_CYLINDER = wp.constant(4)
SHAPE_FRUSTUM = wp.constant(6)  # 5 is a mesh, which the mesh kernels take
SHAPE_TAPERED_CAPSULE = wp.constant(7)


@wp.func
def radial_normal(p: wp.vec3):
    """Unit vector from the Z axis towards p (x if p is on the axis)."""
    r = wp.sqrt(p[0] * p[0] + p[1] * p[1])
    if r == 0.0:
        return wp.vec3(1.0, 0.0, 0.0)
    return wp.vec3(p[0] / r, p[1] / r, 0.0)


@wp.func
def sdf_sphere(p: wp.vec3, radius: float):
    """d = |p| - r, n = p / |p|."""
    length = wp.length(p)
    n = wp.vec3(0.0, 0.0, 1.0)
    if length > 0.0:
        n = p / length
    return length - radius, n


@wp.func
def sdf_box(p: wp.vec3, half: wp.vec3):
    """Box of half extents h: q = |p| - h; outside d = |max(q, 0)|, inside
    d = max(q) (the nearest face). n is the gradient."""
    q = wp.vec3(wp.abs(p[0]) - half[0], wp.abs(p[1]) - half[1], wp.abs(p[2]) - half[2])
    s = wp.vec3(wp.sign(p[0]), wp.sign(p[1]), wp.sign(p[2]))
    outside = wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0))
    outside_length = wp.length(outside)
    if outside_length > 0.0:
        return outside_length, wp.cw_mul(outside, s) / outside_length
    axis = 0
    if q[1] > q[axis]:
        axis = 1
    if q[2] > q[axis]:
        axis = 2
    n = wp.vec3(0.0)
    n[axis] = s[axis]
    if s[axis] == 0.0:
        n[axis] = 1.0
    return q[axis], n


@wp.func
def sdf_capsule(p: wp.vec3, radius: float, half_height: float):
    """Distance to the spine segment z in [-h, h], minus r."""
    z = wp.clamp(p[2], -half_height, half_height)
    d, n = sdf_sphere(p - wp.vec3(0.0, 0.0, z), radius)
    if wp.length(p - wp.vec3(0.0, 0.0, z)) == 0.0:
        n = radial_normal(p)
    return d, n


@wp.func
def sdf_cylinder(p: wp.vec3, radius: float, half_height: float):
    """Capped cylinder: dr = sqrt(x^2 + y^2) - r, dz = |z| - h;
    d = |(max(dr, 0), max(dz, 0))| + min(max(dr, dz), 0)."""
    radial = radial_normal(p)
    dr = wp.sqrt(p[0] * p[0] + p[1] * p[1]) - radius
    dz = wp.abs(p[2]) - half_height
    axial = wp.vec3(0.0, 0.0, 1.0)
    if p[2] < 0.0:
        axial = wp.vec3(0.0, 0.0, -1.0)
    if dr > 0.0 and dz > 0.0:
        d = wp.sqrt(dr * dr + dz * dz)
        return d, (radial * dr + axial * dz) / d
    if dr > dz:
        return dr, radial
    return dz, axial


@wp.func
def in_meridian_plane(p: wp.vec3, n_rho: float, n_z: float):
    """The vector (n_rho, n_z) of p's meridian half-plane (rho along ``radial_normal``, z along Z) in 3D."""
    return radial_normal(p) * n_rho + wp.vec3(0.0, 0.0, n_z)


@wp.func
def closest_on_segment_2d(q: wp.vec2, a: wp.vec2, b: wp.vec2):
    """The point of segment ab nearest q: a + t (b - a), t = clamp((q - a) . (b - a) / |b - a|^2, 0, 1)."""
    e = b - a
    length_sq = wp.dot(e, e)
    t = float(0.0)
    if length_sq > 0.0:
        t = wp.clamp(wp.dot(q - a, e) / length_sq, 0.0, 1.0)
    return a + e * t


@wp.func
def sdf_frustum(p: wp.vec3, bottom_radius: float, top_radius: float, half_height: float):
    """Capped cone about Z (USD's Cone, top radius 0; a Cylinder_1 of two radii): z in [-h, h],
    radius r_b at z = -h and r_t at z = h. In p's meridian half-plane q = (rho, z) the profile is
    the convex quadrilateral (0, -h), (r_b, -h), (r_t, h), (0, h). Outside it, d = |q - c| for c
    the nearest point of its bottom, side and top, n = (q - c) / d; inside, d is the largest of
    the three signed distances to their lines (all <= 0): the bottom's -h - z, the top's z - h,
    the side's (q - (r_b, -h)) . n_s with n_s = (2h, r_b - r_t) / |(2h, r_b - r_t)|, and n that
    line's outward normal."""
    q = wp.vec2(wp.sqrt(p[0] * p[0] + p[1] * p[1]), p[2])
    h = half_height
    a = wp.vec2(bottom_radius, -h)
    b = wp.vec2(top_radius, h)
    side = wp.vec2(2.0 * h, bottom_radius - top_radius)
    side_length = wp.length(side)
    n_side = wp.vec2(1.0, 0.0)
    if side_length > 0.0:
        n_side = side / side_length
    d_side = wp.dot(q - a, n_side)
    d_bottom = -h - q[1]
    d_top = q[1] - h
    if d_side <= 0.0 and d_bottom <= 0.0 and d_top <= 0.0:  # inside (or on) the profile
        d = d_side
        n2 = n_side
        if d_bottom > d:
            d = d_bottom
            n2 = wp.vec2(0.0, -1.0)
        if d_top > d:
            d = d_top
            n2 = wp.vec2(0.0, 1.0)
        return d, in_meridian_plane(p, n2[0], n2[1])
    c = closest_on_segment_2d(q, a, b)
    n2 = n_side  # the nearest piece's outward normal, for a point on the outline itself
    bottom = wp.vec2(wp.clamp(q[0], 0.0, bottom_radius), -h)
    if wp.length_sq(q - bottom) < wp.length_sq(q - c):
        c = bottom
        n2 = wp.vec2(0.0, -1.0)
    top = wp.vec2(wp.clamp(q[0], 0.0, top_radius), h)
    if wp.length_sq(q - top) < wp.length_sq(q - c):
        c = top
        n2 = wp.vec2(0.0, 1.0)
    d = wp.length(q - c)
    if d > 0.0:  # (rounding may put a point on the outline just outside it: d 0, the piece's normal)
        n2 = (q - c) / d
    return d, in_meridian_plane(p, n2[0], n2[1])


@wp.func
def sdf_tapered_capsule(p: wp.vec3, bottom_radius: float, top_radius: float, half_height: float):
    """Convex hull of a sphere of radius r_b at z = -h and one of r_t at z = h about Z (USD's
    Capsule_1 of two radii). With the spine s = 2h, b = (r_b - r_t) / s, a = sqrt(1 - b^2) and
    q = (rho, z + h) in p's meridian half-plane, k = q . (-b, a): k < 0, the bottom sphere,
    d = |q| - r_b, n = q / |q|; k > a s, the top sphere, d = |q - (0, s)| - r_t; else the
    tangent cone between them, d = q . (a, b) - r_b, n = (a, b). Where one sphere holds the
    other (|r_b - r_t| >= s), the larger sphere."""
    s = 2.0 * half_height
    if wp.abs(bottom_radius - top_radius) >= s:
        if bottom_radius >= top_radius:
            return sdf_sphere(p + wp.vec3(0.0, 0.0, half_height), bottom_radius)
        return sdf_sphere(p - wp.vec3(0.0, 0.0, half_height), top_radius)
    b = (bottom_radius - top_radius) / s
    a = wp.sqrt(1.0 - b * b)
    q = wp.vec2(wp.sqrt(p[0] * p[0] + p[1] * p[1]), p[2] + half_height)
    k = wp.dot(q, wp.vec2(-b, a))
    if k < 0.0:
        return sdf_sphere(p + wp.vec3(0.0, 0.0, half_height), bottom_radius)
    if k > a * s:
        return sdf_sphere(p - wp.vec3(0.0, 0.0, half_height), top_radius)
    return wp.dot(q, wp.vec2(a, b)) - bottom_radius, in_meridian_plane(p, a, b)


@wp.func
def collider_signed_distance(shape: int, p: wp.vec3, dims: wp.vec3):
    """Signed distance and outward normal of point p (canonical frame) to a shape."""
    if shape == SHAPE_SPHERE:
        return sdf_sphere(p, dims[0])
    if shape == SHAPE_BOX:
        return sdf_box(p, dims)
    if shape == SHAPE_CAPSULE:
        return sdf_capsule(p, dims[0], dims[1])
    if shape == SHAPE_CYLINDER:
        return sdf_cylinder(p, dims[0], dims[1])
    if shape == SHAPE_FRUSTUM:
        return sdf_frustum(p, dims[0], dims[1], dims[2])
    if shape == SHAPE_TAPERED_CAPSULE:
        return sdf_tapered_capsule(p, dims[0], dims[1], dims[2])
    return p[2], wp.vec3(0.0, 0.0, 1.0)


@wp.func
def bounding_radius(shape: int, dims: wp.vec3):
    """Radius [m] of a sphere about the canonical origin that holds the shape: r for a sphere,
    |h| for a box of half extents h, r + h for a capsule, sqrt(r^2 + h^2) for a cylinder
    (half height h), sqrt(max(r_b, r_t)^2 + h^2) for a frustum, h + max(r_b, r_t) for a
    tapered capsule; -1 for a plane, which no sphere holds."""
    if shape == SHAPE_SPHERE:
        return dims[0]
    if shape == SHAPE_BOX:
        return wp.length(dims)
    if shape == SHAPE_CAPSULE:
        return dims[0] + dims[1]
    if shape == SHAPE_CYLINDER:
        return wp.sqrt(dims[0] * dims[0] + dims[1] * dims[1])
    if shape == SHAPE_FRUSTUM:
        r = wp.max(dims[0], dims[1])
        return wp.sqrt(r * r + dims[2] * dims[2])
    if shape == SHAPE_TAPERED_CAPSULE:
        return dims[2] + wp.max(dims[0], dims[1])
    return -1.0


@wp.func
def clear_of_collider(shape: int, dims: wp.vec3, p: wp.vec3, p_previous: wp.vec3, margin: float):
    """True where ``contact_push_local`` would find no contact, for certain: the start
    p_prev is further than R + margin + |p - p_prev| from the origin, R the shape's
    ``bounding_radius``. Then the start's distance to the shape d_prev >= |p_prev| - R, its
    tangent plane leaves the end at least d_prev - |p - p_prev| > margin out, and the end's
    own distance >= |p| - R > margin: no push. (0.01% and 1 um more, for float32's rounding
    of the distances.) A point far from every instance of a scatter skips their distances."""
    radius = bounding_radius(shape, dims)
    if radius < 0.0:
        return False
    reach = (radius + margin + wp.length(p - p_previous)) * 1.0001 + 1.0e-6
    return wp.length_sq(p_previous) > reach * reach


@wp.func
def friction_correction(displacement: wp.vec3, normal: wp.vec3, depth: float, mu: float):
    """Position-based Coulomb friction: the tangential part dt of the substep's
    motion is removed entirely if |dt| < mu * depth (static), else shortened by
    mu * depth (kinetic). Returns the correction to add."""
    tangential = displacement - normal * wp.dot(displacement, normal)
    length = wp.length(tangential)
    limit = mu * depth
    if length <= limit:
        return -tangential
    return -tangential * (limit / length)


@wp.func
def pose_local(
    x: wp.vec3, pose_rotation: wp.array2d(dtype=wp.mat33), pose_translation: wp.array2d(dtype=wp.vec3),
    row: int, c: int,
):
    """World point x in the frame of pose (row, c) of a pose table: p = R^T (x - t)."""
    return wp.transpose(pose_rotation[row, c]) * (x - pose_translation[row, c])


@wp.func
def into_collider_frame(
    x: wp.vec3, x_previous: wp.vec3, pose_rotation: wp.array2d(dtype=wp.mat33),
    pose_translation: wp.array2d(dtype=wp.vec3), substep: int, c: int,
):
    """Collider c's end-of-substep pose (R, t), the point's end position in that frame,
    p = R^T (x - t), and its start position in the start-of-substep frame; returns
    (R, t, p, p_previous). p - p_previous is the motion relative to the collider."""
    rotation = pose_rotation[substep + 1, c]
    translation = pose_translation[substep + 1, c]
    p = wp.transpose(rotation) * (x - translation)
    p_previous = pose_local(x_previous, pose_rotation, pose_translation, substep, c)
    return rotation, translation, p, p_previous


@wp.func
def respond_in_collider_frame(
    p: wp.vec3, p_previous: wp.vec3, previous_push: wp.vec3, normal: wp.vec3, depth: float, mu: float,
    rotation: wp.mat33, translation: wp.vec3, x: wp.vec3, x_previous: wp.vec3, x_predicted: wp.vec3,
):
    """After a contact push in a collider's frame (depth > 0): friction on the motion
    relative to the collider, back to world space x = R p + t, and the depenetration
    push carried to the start and predicted positions. Returns (x, x_previous, x_predicted)."""
    if depth <= 0.0:
        return x, x_previous, x_predicted
    p = p + friction_correction(p - p_previous - previous_push, normal, depth, mu)
    push = rotation * previous_push
    return rotation * p + translation, x_previous + push, x_predicted + push


@wp.func
def pair_ignored(particle_cloth: wp.array(dtype=int), ignored: wp.array2d(dtype=int), tid: int, c: int):
    """Whether point tid's cloth does not collide with collider c (filtered pairs: ``ignored``
    (cloths, colliders) 1 where so; empty where no pair is filtered)."""
    if ignored.shape[0] == 0:
        return False
    return ignored[particle_cloth[tid], c] != 0


@wp.func
def contact_push_local(p: wp.vec3, p_previous: wp.vec3, shape: int, dims: wp.vec3, margin: float):
    """In the collider's canonical frame: return (pushed p, push of the start
    position, outward normal, depth); depth <= 0 means no contact.

    ``p_previous`` is the point's start-of-substep position in the collider's
    start-of-substep frame, so p - p_previous is the motion relative to the
    collider, moving or not. Every shape is convex, so the tangent plane at the
    start position bounds it: a point that started outside (or on the surface)
    is pushed back along that start normal n by margin - (d_prev + (p - p_prev) . n),
    and a thin box is never crossed to its far side. A curved surface may still
    hold the point, so the signed distance is checked again. A point that
    started inside goes out along the nearest surface's normal, and its start
    position moves with it, so that leaving an intersection adds no velocity.
    """
    d_prev, n = collider_signed_distance(shape, p_previous, dims)
    depth = float(0.0)
    started_inside = d_prev < -1.0e-6
    if not started_inside:
        depth = margin - (d_prev + wp.dot(p - p_previous, n))
        if depth > 0.0:
            p = p + n * depth
    d, n_now = collider_signed_distance(shape, p, dims)
    previous_push = wp.vec3(0.0)
    if d < margin:
        n = n_now
        depth = wp.max(depth, 0.0) + (margin - d)
        p = p + n * (margin - d)
        if started_inside:
            previous_push = n * (margin - d)
    return p, previous_push, n, depth


@wp.func
def drop_clearances(mesh_contact_state: wp.array2d(dtype=int), tid: int):
    """Point ``tid``'s clearances from the mesh colliders (``mesh_collide.clearance_of``:
    entries <= -2) become -1, none known: they bound the distance from its start position,
    which a push has just moved. Kept contact faces (>= 0) stay."""
    for mesh in range(mesh_contact_state.shape[1]):
        if mesh_contact_state[tid, mesh] < -1:
            mesh_contact_state[tid, mesh] = -1


@wp.kernel
def collide_analytic(
    particle_inv_mass: wp.array(dtype=float),
    particle_thickness: wp.array(dtype=float),
    particle_friction: wp.array(dtype=float),
    collider_shape: wp.array(dtype=int),
    collider_rotation: wp.array2d(dtype=wp.mat33),
    collider_translation: wp.array2d(dtype=wp.vec3),
    collider_dimensions: wp.array(dtype=wp.vec3),
    collider_thickness: wp.array(dtype=float),
    collider_friction: wp.array(dtype=float),
    particle_cloth: wp.array(dtype=int),
    ignored: wp.array2d(dtype=int),
    substep: int,
    friction_scale: float,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    mesh_contact_state: wp.array2d(dtype=int),
):
    """Push each movable point out of every collider to distance (cloth + collider
    thickness) from its surface, then apply friction against the collider's motion, of
    coefficient mu = friction_scale (particle + collider) / 2 (a scale of 0: frictionless).

    Collider poses are rows ``substep`` (start of the substep) and ``substep + 1``
    (its end) of the frame's pose table: world = R local + t. A depenetration
    push of a point that started inside moves its start and predicted positions too, and
    drops the point's clearances from the mesh colliders (``mesh_contact_state``: rows
    (points, meshes), or none; ``mesh_collide.clearance_of``), which bound the distance
    from its start position (-1: none known). A pair that ``pair_ignored`` names is skipped.
    """
    tid = wp.tid()
    if particle_inv_mass[tid] == 0.0:
        return
    x = particle_position[tid]
    x_previous = particle_previous[tid]
    x_predicted = particle_predicted[tid]
    for c in range(collider_shape.shape[0]):
        if pair_ignored(particle_cloth, ignored, tid, c):
            continue
        rotation, translation, p, p_previous = into_collider_frame(
            x, x_previous, collider_rotation, collider_translation, substep, c
        )
        margin = particle_thickness[tid] + collider_thickness[c]
        if clear_of_collider(collider_shape[c], collider_dimensions[c], p, p_previous, margin):
            continue
        p, previous_push, n, depth = contact_push_local(p, p_previous, collider_shape[c], collider_dimensions[c],
                                                        margin)
        mu = friction_scale * 0.5 * (particle_friction[tid] + collider_friction[c])
        x, x_previous, x_predicted = respond_in_collider_frame(
            p, p_previous, previous_push, n, depth, mu, rotation, translation, x, x_previous, x_predicted
        )
        if wp.length_sq(previous_push) > 0.0 and mesh_contact_state.shape[0] > 0:
            drop_clearances(mesh_contact_state, tid)
    particle_position[tid] = x
    particle_previous[tid] = x_previous
    particle_predicted[tid] = x_predicted
