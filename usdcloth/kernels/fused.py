"""Small cloth in one CUDA block: every colour pass of a substep (or every stage of
every substep of a frame) in one launch, the block's threads meeting at a barrier
(__syncthreads) between passes instead of at a kernel boundary.

A 64 x 64 cloth runs ~25 passes a substep, each too small to fill the GPU, so one
launch a pass spends more time launching than solving. In one block the order of
the work is the same as with one launch a pass: colour after colour, Gauss-Seidel.
Thread t of T takes constraints (and points) t, t + T, t + 2T, ... of each pass.
Launched with one thread on the CPU (where the barrier is empty) it is the same
sequential Gauss-Seidel as one launch a colour there.
"""

import warp as wp

from .constraints import project_distance
from .integrate import predict_one
from .tethers import tether_projection


@wp.func_native("""
#if defined(__CUDA_ARCH__)
__syncthreads();
#endif
""")
def block_barrier():
    """Every thread of the block waits here until all have arrived; their global
    memory writes before it are then visible to each other (CUDA __syncthreads)."""
    ...


@wp.func
def solve_colours(
    thread: int,
    thread_count: int,
    iterations: int,
    run_start: wp.array(dtype=int),
    run_count: wp.array(dtype=int),
    run_alpha_tilde: wp.array(dtype=float),
    run_lambda_start: wp.array(dtype=int),
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    tether_point: wp.array(dtype=int),
    tether_anchor: wp.array(dtype=int),
    tether_length: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """``iterations`` times: every run of constraints in order (run r: constraints
    run_start[r] + [0, run_count[r]), alpha~ = compliance / dt^2 = run_alpha_tilde[r],
    lambdas from run_lambda_start[r], -1 for none; lambda starts from 0 in the first
    iteration), then the tethers, with a barrier after each pass."""
    for iteration in range(iterations):
        for r in range(run_start.shape[0]):
            start = run_start[r]
            lambda_start = run_lambda_start[r]
            alpha_tilde = run_alpha_tilde[r]
            k = thread
            while k < run_count[r]:
                if lambda_start < 0:
                    project_distance(start + k, constraint_points, constraint_rest_length, particle_inv_mass,
                                     0.0, 0.0, particle_position)
                else:
                    lambda_ = float(0.0)
                    if iteration > 0:
                        lambda_ = constraint_lambda[lambda_start + k]
                    dl = project_distance(start + k, constraint_points, constraint_rest_length,
                                          particle_inv_mass, alpha_tilde, lambda_, particle_position)
                    constraint_lambda[lambda_start + k] = lambda_ + dl
                k += thread_count
            block_barrier()
        k = thread
        while k < tether_point.shape[0]:
            i = tether_point[k]
            particle_position[i] = tether_projection(particle_position[i],
                                                     particle_position[tether_anchor[k]], tether_length[k])
            k += thread_count
        block_barrier()


@wp.kernel
def solve_substep_colours(
    thread_count: int,
    iterations: int,
    run_start: wp.array(dtype=int),
    run_count: wp.array(dtype=int),
    run_alpha_tilde: wp.array(dtype=float),
    run_lambda_start: wp.array(dtype=int),
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    tether_point: wp.array(dtype=int),
    tether_anchor: wp.array(dtype=int),
    tether_length: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """One substep's constraint passes (``solve_colours``); launch as one block of
    thread_count threads."""
    solve_colours(wp.tid(), thread_count, iterations, run_start, run_count, run_alpha_tilde,
                  run_lambda_start, constraint_points, constraint_rest_length, particle_inv_mass, tether_point,
                  tether_anchor, tether_length, constraint_lambda, particle_position)


@wp.kernel
def step_frame(
    thread_count: int,
    substeps: int,
    iterations: int,
    dt: float,
    inv_dt: float,
    gravity: wp.vec3,
    run_start: wp.array(dtype=int),
    run_count: wp.array(dtype=int),
    run_alpha_tilde: wp.array(dtype=float),
    run_lambda_start: wp.array(dtype=int),
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_damping: wp.array(dtype=float),
    tether_point: wp.array(dtype=int),
    tether_anchor: wp.array(dtype=int),
    tether_length: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    particle_position: wp.array(dtype=wp.vec3),
):
    """A whole frame of a scene without colliders or attachments: per substep the
    prediction, the constraint passes and the velocity update v += (x - x_predicted) / dt
    (as integrate.update_velocities). Launch as one block of thread_count threads."""
    thread = wp.tid()
    point_count = particle_position.shape[0]
    for substep in range(substeps):
        p = thread
        while p < point_count:
            predict_one(p, particle_velocity, particle_inv_mass, particle_damping, gravity, dt, particle_position,
                        particle_predicted)
            p += thread_count
        block_barrier()
        solve_colours(thread, thread_count, iterations, run_start, run_count, run_alpha_tilde,
                      run_lambda_start, constraint_points, constraint_rest_length, particle_inv_mass, tether_point,
                      tether_anchor, tether_length, constraint_lambda, particle_position)
        p = thread
        while p < point_count:
            particle_velocity[p] = particle_velocity[p] + (particle_position[p] - particle_predicted[p]) * inv_dt
            p += thread_count
        block_barrier()
