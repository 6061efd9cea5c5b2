"""Air on cloth: the drag and lift of its faces in the wind (cloth:drag, cloth:lift, cloth:wind).

A face of area A and unit normal n whose corner moves at u relative to the air (û = u / |u|)
pushes that corner with a third of

    drag   F_D = -1/2 rho_air C_D A |u . n| u                    (against the flow, as large as
                                                                    the face seen along it)
    lift   F_L = -1/2 rho_air C_L A (u . n) |u| (n - (n . û) û)   (across the flow, largest at
                                                                    45 degrees, none face-on or
                                                                    edge-on)

with C_D and C_L the cloth's. The drag's direction is the flow's, whatever the face's normal:
pushed along each face's own normal (a flat plate's pressure), a 1024^2 sheet in a face-on 3 m/s
wind tore at 10 substeps (630% strain) and a 256^2 one reached 118%, where along the flow they
reached 211% and 9.7%. What is left of it is the drag's size following the faces' tilt against
the flow, which fine cloth does not hold at few substeps (sized by the points' area whatever
the flow's direction, the 1024^2 sheet held at 1.0%, but a sheet streaming edge-on out of the
wind would then carry all of the wind's push: ACCURACY.md, "The air"). Summed over the point's
faces, F_D = -(rho_air C_D / 12) |u| P u with P = sum_f |c_f . û| (c_f the face's twice-area
vector), which the substep takes implicitly with |u| P held: u' = u / (1 + dt w rho_air C_D |u| P / 12)
(w the point's inverse mass), so the drag slows the flow through the cloth and never reverses it.
The lift is explicit and then scaled back where it would speed the point up relative to the air,
so it only turns the flow; it follows the faces' normals, and so is kept to a few tenths.
"""

import warp as wp

# [kg/m^3]: air at sea level and 20 C.
AIR_DENSITY = wp.constant(1.2)


@wp.func
def face_lift(area: wp.vec3, direction: wp.vec3):
    """(c . û) (c - (c . û) û) / |c| [m^2] for a face of twice-area vector c = ``area`` (its normal
    n = c / |c|) and the flow's unit direction û = ``direction``: 2 A (n . û) (n - (n . û) û), the
    face's lift per unit of -1/2 rho_air C_L |u|^2 (twice it); zero for a face of no area."""
    twice_area = wp.length(area)
    if twice_area == 0.0:
        return wp.vec3(0.0)
    along = wp.dot(area, direction)
    return along * (area - along * direction) / twice_area


@wp.func
def through_air(relative: wp.vec3, projected: float, lift: wp.vec3, drag_coefficient: float,
                lift_coefficient: float, inv_mass: float, dt: float):
    """The velocity relative to the air after a substep in it: u = ``relative`` [m/s] turned by the
    lift, u_L = u - dt w rho_air C_L |u|^2 L / 12 scaled back to |u| where longer, then slowed
    by the drag, u' = u_L / (1 + dt w rho_air C_D |u| P / 12). P = ``projected`` = sum_f |c_f . û|
    and L = ``lift`` = sum_f ``face_lift`` over the point's faces [m^2] (twice their areas, hence
    1/12 = 1/2 x 1/2 (area) x 1/3 (a corner's share)); C_D = ``drag_coefficient``, C_L =
    ``lift_coefficient``, w = ``inv_mass`` [1/kg], dt [s]."""
    speed = wp.length(relative)
    scale = AIR_DENSITY / 12.0 * inv_mass * dt
    turned = relative - (scale * lift_coefficient * speed * speed) * lift
    turned_speed = wp.length(turned)
    if turned_speed > speed:
        turned = turned * (speed / turned_speed)
    return turned / (1.0 + scale * drag_coefficient * speed * projected)


@wp.kernel
def drag_in_air(
    point_face_start: wp.array(dtype=int),
    point_faces: wp.array(dtype=wp.vec2i),
    particle_air: wp.array(dtype=wp.vec2),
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
    gives (which keeps a falling sheet's terminal speed to O(dt^2)), with ``particle_air``'s
    (C_D, C_L). A change of velocity, not of position: it survives float32 round-off of
    positions far from the origin."""
    tid = wp.tid()
    inv_mass = particle_inv_mass[tid]
    start = point_face_start[tid]
    end = point_face_start[tid + 1]
    if inv_mass == 0.0 or start == end:
        return
    relative = particle_velocity[tid] + 0.5 * dt * gravity - wind[substep]
    if wp.length_sq(relative) == 0.0:
        return
    direction = wp.normalize(relative)
    corner = particle_position[tid]
    projected = float(0.0)
    lift = wp.vec3(0.0)
    for k in range(start, end):
        others = point_faces[k]
        area = wp.cross(particle_position[others[0]] - corner, particle_position[others[1]] - corner)
        projected += wp.abs(wp.dot(area, direction))
        lift += face_lift(area, direction)
    coefficients = particle_air[tid]
    particle_velocity[tid] = particle_velocity[tid] + through_air(
        relative, projected, lift, coefficients[0], coefficients[1], inv_mass, dt) - relative
