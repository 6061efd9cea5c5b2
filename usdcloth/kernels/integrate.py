"""Substep prediction and velocity update (the PBD loop's preSolve and postSolve)."""

import warp as wp


@wp.func
def damped_velocity(velocity: wp.vec3, gravity: wp.vec3, damping: float, dt: float):
    """v' = v max(0, 1 - c dt) + g dt, with damping rate c [1/s]. Damping acts on
    the velocity only, so a resting point still feels all of gravity."""
    return velocity * wp.max(0.0, 1.0 - damping * dt) + gravity * dt


@wp.func
def predict_point(
    tid: int,
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_inv_mass: wp.array(dtype=float),
    particle_damping: wp.array(dtype=float),
    gravity: wp.vec3,
    dt: float,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
):
    """Remember x (where ``particle_previous`` has room: the colliders' start of the
    substep; empty without colliders), then x <- x + v' dt with v' the damped velocity
    after gravity (a pinned point stays); x is also kept as the predicted position.

    Velocities are held at half steps (leapfrog), so with no constraints the
    trajectory is exactly x0 + v0 t + g t^2 / 2.
    """
    x = particle_position[tid]
    if particle_previous.shape[0] > 0:
        particle_previous[tid] = x
    if particle_inv_mass[tid] == 0.0:
        particle_predicted[tid] = x
        return
    v = damped_velocity(particle_velocity[tid], gravity, particle_damping[tid], dt)
    particle_velocity[tid] = v
    x_predicted = x + v * dt
    particle_predicted[tid] = x_predicted
    particle_position[tid] = x_predicted


@wp.kernel
def predict_positions(
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_inv_mass: wp.array(dtype=float),
    particle_damping: wp.array(dtype=float),
    gravity: wp.vec3,
    dt: float,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
):
    """``predict_point`` for every point."""
    predict_point(wp.tid(), particle_velocity, particle_inv_mass, particle_damping, gravity, dt, particle_position,
                  particle_previous, particle_predicted)


@wp.func
def update_point_velocity(
    tid: int,
    particle_position: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    inv_dt: float,
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """v = (x - x_prev) / dt, computed as v' + (x - x_predicted) / dt: the same
    value, but a point no constraint moved keeps v' bit for bit instead of
    picking up the round-off of x / dt (float32 free fall stays exact)."""
    particle_velocity[tid] = particle_velocity[tid] + (particle_position[tid] - particle_predicted[tid]) * inv_dt


@wp.kernel
def update_velocities(
    particle_position: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    inv_dt: float,
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """``update_point_velocity`` for every point."""
    update_point_velocity(wp.tid(), particle_position, particle_predicted, inv_dt, particle_velocity)


@wp.kernel
def update_velocities_then_predict(
    particle_inv_mass: wp.array(dtype=float),
    particle_damping: wp.array(dtype=float),
    gravity: wp.vec3,
    dt: float,
    inv_dt: float,
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    particle_velocity: wp.array(dtype=wp.vec3),
):
    """A substep's end and the next one's start in one pass over the points:
    ``update_point_velocity``, then ``predict_point``, the same arithmetic as the two kernels
    one after the other (the same positions bit for bit) with one read of x and v fewer and
    one launch fewer a substep."""
    tid = wp.tid()
    update_point_velocity(tid, particle_position, particle_predicted, inv_dt, particle_velocity)
    predict_point(tid, particle_velocity, particle_inv_mass, particle_damping, gravity, dt, particle_position,
                  particle_previous, particle_predicted)
