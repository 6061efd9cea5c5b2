"""Air drag: the wind's push on cloth faces (cloth:normalDrag, cloth:tangentDrag, cloth:wind).

A face of area A whose corner moves at u relative to the air pushes that corner with a third of

    F = -1/2 rho_air |u| A [C_n (u . n) n + C_t (u - (u . n) n)],

n the face's unit normal, C_n and C_t the cloth's normal and tangential drag. Summed over a
point's faces this is F = -1/2 rho_air |u| D u with D = sum_f A_f / 3 [C_n n n^T + C_t (I - n n^T)],
a symmetric positive semi-definite matrix, so the substep takes it implicitly in u with |u|
held: u' = (I + dt w 1/2 rho_air |u| D)^-1 u (w the point's inverse mass), which slows the flow
through the cloth and never reverses it, however strong the wind or light the cloth.
"""

import warp as wp

# [kg/m^3]: air at sea level and 20 C.
AIR_DENSITY = wp.constant(1.2)


@wp.func
def face_drag(corner: wp.vec3, first: wp.vec3, second: wp.vec3, normal_drag: float, tangent_drag: float):
    """|c| [C_n n n^T + C_t (I - n n^T)] of the face (corner, first, second) [m^2]:
    c = (first - corner) x (second - corner), twice the face's area along its normal n = c / |c|;
    C_n = ``normal_drag``, C_t = ``tangent_drag``. Zero for a face of no area."""
    c = wp.cross(first - corner, second - corner)
    twice_area = wp.length(c)
    if twice_area == 0.0:
        return wp.mat33(0.0)
    n = c / twice_area
    across = wp.outer(n, n)
    return twice_area * (normal_drag * across + tangent_drag * (wp.identity(n=3, dtype=float) - across))


@wp.func
def through_air(relative: wp.vec3, drag: wp.mat33, inv_mass: float, dt: float):
    """The velocity relative to the air after a substep of drag: u' = (I + dt w rho_air |u| D2 / 12)^-1 u,
    u = ``relative`` [m/s], D2 = ``drag``, the point's faces' ``face_drag`` summed (twice their
    areas, hence 1/12 = 1/2 (drag) x 1/2 (area) x 1/3 (a corner's share)), w = ``inv_mass`` [1/kg],
    dt [s]."""
    speed = wp.length(relative)
    scale = AIR_DENSITY / 12.0 * inv_mass * speed * dt
    return wp.inverse(wp.identity(n=3, dtype=float) + drag * scale) @ relative


@wp.kernel
def drag_in_air(
    point_face_start: wp.array(dtype=int),
    point_faces: wp.array(dtype=wp.vec2i),
    particle_drag: wp.array(dtype=wp.vec2),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    wind: wp.array(dtype=wp.vec3),
    substep: int,
    gravity: wp.vec3,
    dt: float,
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """Before the prediction, each free point with faces in ``point_faces`` (its faces' other two
    corners, from ``point_face_start[i]`` to ``point_face_start[i + 1]``, at the substep's start
    positions) changes its half-step velocity v [m/s] by u' - u: ``through_air`` of
    u = v + g dt / 2 - wind[substep], the velocity mid-way through the gravity kick the prediction
    gives (which keeps a falling sheet's terminal speed to O(dt^2)), ``particle_drag`` (C_n, C_t)
    for D. A change of velocity, not of position: it survives float32 round-off of positions
    far from the origin."""
    tid = wp.tid()
    inv_mass = particle_inv_mass[tid]
    start = point_face_start[tid]
    end = point_face_start[tid + 1]
    if inv_mass == 0.0 or start == end:
        return
    relative = particle_velocity[tid] + 0.5 * dt * gravity - wind[substep]
    if wp.length_sq(relative) == 0.0:
        return
    coefficients = particle_drag[tid]
    corner = particle_position[tid]
    drag = wp.mat33(0.0)
    for k in range(start, end):
        others = point_faces[k]
        drag += face_drag(corner, particle_position[others[0]], particle_position[others[1]], coefficients[0],
                          coefficients[1])
    particle_velocity[tid] = particle_velocity[tid] + through_air(relative, drag, inv_mass, dt) - relative
