"""Air on cloth: its drag and its faces' lift in the wind (cloth:drag, cloth:lift, cloth:wind).

A point moving at u relative to the air (û = u / |u|) feels the drag

    F_D = -1/2 rho_air C_D A |N . û| |u| u         (against the flow, as large as the point's
                                                    patch of cloth seen along it)

A its area (a third of its faces', along their mean normal: |sum_f c_f| / 6 with c_f a face's
twice-area vector) and N the unit normal of its patch (``air.air_patches``: the points of a cube
of ``air.PATCH_SIZE`` of rest space with their normals leaning one way, their area vectors
summed); and each of its faces (area A_f, unit normal n) adds a third of the lift

    F_L = -1/2 rho_air C_L A_f (u . n) |u| (n - (n . û) û)   (across the flow, largest for a face
                                                              at 45 degrees to it, none face-on
                                                              or edge-on)

with C_D and C_L the cloth's. Face-on, the drag is a flat plate's, -1/2 rho_air C_D A |u| u; a
sheet streaming out of the wind turns edge-on and sheds it. The drag's direction is the flow's,
and its size follows the cloth's tilt over patches, not each face's: pushed along each face's
normal (a plate's pressure) a 1024^2 sheet in a face-on 3 m/s wind tore at 10 substeps (630%
strain), sized by each face seen along the flow it still did (211%), the fine wrinkles' tilt
feeding the push (ACCURACY.md, "The air"). The drag is taken implicitly with |u| held:
u' = u / (1 + dt w rho_air C_D |u| P / 12), P = |sum c| |N . û| (w the point's inverse mass), so it
slows the flow through the cloth and never reverses it. The lift is explicit and then scaled
back where it would speed the point up relative to the air, so it only turns the flow; it
follows the faces' normals, and so is kept to a few tenths.
"""

import warp as wp

# [kg/m^3]: air at sea level and 20 C.
AIR_DENSITY = wp.constant(1.2)
# Each axis's RMS of wp.curlnoise over 3-space at two octaves (lacunarity 2, gain 0.5), over
# 400,000 random points and four seeds: 0.785-0.789, mean 0 to 0.003 (tests/test_air.py checks it).
CURL_NOISE_RMS = wp.constant(0.787)
EDDY_OCTAVES = wp.constant(wp.uint32(2))


@wp.func
def turbulent_wind(wind: wp.vec3, position: wp.vec3, ridden: wp.vec3, intensity: float, inverse_eddy_size: float,
                   seed: int):
    """The air's velocity [m/s] at ``position`` [m]: the mean ``wind`` W plus its eddies,
    I |W| / 0.787 curl((x - X) / L): Warp's curl noise (divergence free, two octaves) normalised to
    an RMS of I |W| on each axis, I = ``intensity``, L = 1 / ``inverse_eddy_size`` [m], and
    ``ridden`` = X / L, how far the eddies have ridden with the wind since the run's start
    (``air.WindTable``): frozen eddies carried by the mean wind (Taylor's hypothesis); ``seed``
    picks the field."""
    if intensity == 0.0:
        return wind
    at = position * inverse_eddy_size - ridden
    return wind + (intensity * wp.length(wind) / CURL_NOISE_RMS) * wp.curlnoise(wp.rand_init(seed), at, EDDY_OCTAVES,
                                                                                 2.0, 0.5)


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
    by the drag, u' = u_L / (1 + dt w rho_air C_D |u| P / 12). P = ``projected`` = |sum_f c_f| |N . û|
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
def area_vectors(
    point_face_start: wp.array(dtype=int),
    point_faces: wp.array(dtype=wp.vec2i),
    particle_position: wp.array(dtype=wp.vec3),
    particle_area: wp.array(dtype=wp.vec3),
):
    """Each point's area vector [m^2]: sum_f c_f over its faces (``point_faces``, their other two
    corners, from ``point_face_start[i]`` to ``point_face_start[i + 1]``), c_f = (b - x) x (c - x)."""
    tid = wp.tid()
    corner = particle_position[tid]
    summed = wp.vec3(0.0)
    for k in range(point_face_start[tid], point_face_start[tid + 1]):
        others = point_faces[k]
        summed += wp.cross(particle_position[others[0]] - corner, particle_position[others[1]] - corner)
    particle_area[tid] = summed


@wp.kernel
def chunk_areas(
    chunk_start: wp.array(dtype=int),
    patch_points: wp.array(dtype=int),
    particle_area: wp.array(dtype=wp.vec3),
    chunk_area: wp.array(dtype=wp.vec3),
):
    """Each chunk's area vector [m^2]: the area vectors (``area_vectors``) of its points,
    ``patch_points[chunk_start[k]:chunk_start[k + 1]]``, summed (``air.PatchChunks``)."""
    tid = wp.tid()
    summed = wp.vec3(0.0)
    for k in range(chunk_start[tid], chunk_start[tid + 1]):
        summed += particle_area[patch_points[k]]
    chunk_area[tid] = summed


@wp.kernel
def patch_normals(
    patch_chunk_start: wp.array(dtype=int),
    chunk_area: wp.array(dtype=wp.vec3),
    patch_normal: wp.array(dtype=wp.vec3),
):
    """Each patch's unit normal: its chunks' area vectors (``chunk_areas``, from
    ``patch_chunk_start[p]`` to ``patch_chunk_start[p + 1]``) summed, normalised (zero for a patch
    of no area)."""
    tid = wp.tid()
    summed = wp.vec3(0.0)
    for k in range(patch_chunk_start[tid], patch_chunk_start[tid + 1]):
        summed += chunk_area[k]
    if wp.length_sq(summed) > 0.0:
        summed = wp.normalize(summed)
    patch_normal[tid] = summed


@wp.kernel
def drag_in_air(
    point_face_start: wp.array(dtype=int),
    point_faces: wp.array(dtype=wp.vec2i),
    particle_patch: wp.array(dtype=int),
    patch_normal: wp.array(dtype=wp.vec3),
    particle_area: wp.array(dtype=wp.vec3),
    particle_air: wp.array(dtype=wp.vec2),
    particle_inv_mass: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
    wind: wp.array(dtype=wp.vec3),
    eddies: wp.array(dtype=wp.vec3),
    turbulence: float,
    inverse_eddy_size: float,
    seed: int,
    substep: int,
    gravity: wp.vec3,
    dt: float,
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """Before the prediction, each free point with faces in ``point_faces`` (its faces' other two
    corners, from ``point_face_start[i]`` to ``point_face_start[i + 1]``, at the substep's start
    positions; its area vector in ``particle_area`` and its patch's normal N in
    ``patch_normal[particle_patch[i]]``, from ``area_vectors``, ``chunk_areas`` and ``patch_normals``) changes its
    half-step velocity v [m/s] by u' - u: ``through_air`` of
    u = v + g dt / 2 - w, the velocity mid-way through the gravity kick the prediction gives (which
    keeps a falling sheet's terminal speed to O(dt^2)), with ``particle_air``'s (C_D, C_L); w the
    air's velocity at the point, ``wind[substep]`` with its eddies where ``turbulence`` is above 0
    (``turbulent_wind`` at ``eddies[substep]``). A change of velocity, not of position: it survives float32 round-off of
    positions far from the origin."""
    tid = wp.tid()
    inv_mass = particle_inv_mass[tid]
    start = point_face_start[tid]
    end = point_face_start[tid + 1]
    if inv_mass == 0.0 or start == end:
        return
    air = turbulent_wind(wind[substep], particle_position[tid], eddies[substep], turbulence, inverse_eddy_size, seed)
    relative = particle_velocity[tid] + 0.5 * dt * gravity - air
    if wp.length_sq(relative) == 0.0:
        return
    direction = wp.normalize(relative)
    coefficients = particle_air[tid]
    lift = wp.vec3(0.0)
    if coefficients[1] != 0.0:  # the faces' own crosses again, for cloth with lift only
        corner = particle_position[tid]
        for k in range(start, end):
            others = point_faces[k]
            lift += face_lift(wp.cross(particle_position[others[0]] - corner, particle_position[others[1]] - corner),
                              direction)
    projected = wp.length(particle_area[tid]) * wp.abs(wp.dot(patch_normal[particle_patch[tid]], direction))
    particle_velocity[tid] = particle_velocity[tid] + through_air(
        relative, projected, lift, coefficients[0], coefficients[1], inv_mass, dt) - relative
