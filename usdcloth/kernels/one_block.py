"""A whole substep of a small cloth in one launch of one thread block.

A small cloth's colours hold a few hundred constraints each, so a launch a colour
costs more (~2 us a launch replayed from a CUDA graph) than the work in it. Here one
block runs the prediction, every colour of every iteration and the velocity update,
with a block-wide barrier wherever a colour ends (CUDA's __syncthreads), on a copy of
the points in the block's shared memory: position and inverse mass (x, y, z, w, one
16-byte load) and the distance to the anchor. Read from global memory instead, by one
block right after other threads wrote them, every position costs a trip to L2. Each
thread takes every ``thread_count``-th point or constraint. On the CPU (``thread_count``
1) the barrier is empty and the one thread does everything in order: the same
positions, since no two constraints of a colour move one point. One block has one SM
of the GPU's many, so it pays off only while the colours are small (``Solver``'s
one_block_suits; BENCHMARKS.md, fourth GPU run).

A larger cloth can still run its small colours this way: ``solve_small_runs_in_one_block``
takes consecutive small runs (a drape's coarsest levels: a few to a few hundred
constraints each, dozens of colours a substep) and only the points they touch, gathered
by index into shared memory with all of the runs' constraints, and scattered back: one
launch instead of one a colour.

The per-constraint and per-point math is the other kernels' own (``corrected_pair``,
``predict_point``, ``update_point_velocity``).
"""

import warp as wp

from .constraints import anchored_rest_from_distances, corrected_pair
from .integrate import predict_point, update_point_velocity
from .prolongation import ProlongationTable
from ..tiles import TILE_POINTS

THREADS = 1024  # one block's threads on CUDA: the most a block may have
# Points the block's shared memory holds, 20 B each: 8192 x 20 B = 160 KiB of the H100's
# 227 KiB a block (dynamic shared memory, which Warp sets up for the tile below; the CPU
# has 256 KiB for it).
SHARED_POINTS = 8192
SHARED_FLOATS = wp.constant(5 * SHARED_POINTS)
SharedPoints = wp.tile(dtype=float, shape=(SHARED_FLOATS,), storage="shared")
# A tile of ``tiles.TILE_POINTS`` points (16 KiB) for ``solve_runs_in_tiles``: small enough for
# several blocks an SM.
TILE_THREADS = 256  # H100, 1024^2 grid: 1.13x against fused small runs; 512 threads: 1.06x
TILE_FLOATS = wp.constant(4 * TILE_POINTS)
TilePointsStorage = wp.tile(dtype=float, shape=(TILE_FLOATS,), storage="shared")


@wp.struct
class RunTable:
    """The solver's ConstraintRuns as arrays, one entry a run: its first constraint, its
    count, its place among all runs' constraints packed one run after another (a fused
    group's arrays hold them so; the same as its first constraint unless tiles cut runs
    down), where its stored lengths start (-1: an attachment to an anchor, whose limits
    come from anchor distances) and its lambdas (-1: none), alpha~ = compliance / dt^2
    [1/kg], and 1 where a colour ends with it (where the block waits)."""

    start: wp.array(dtype=int)
    count: wp.array(dtype=int)
    packed_start: wp.array(dtype=int)
    length_start: wp.array(dtype=int)
    lambda_start: wp.array(dtype=int)
    alpha_tilde: wp.array(dtype=float)
    ends_colour: wp.array(dtype=int)


@wp.func_native("""
return (wp::uint64)(&storage.data(0));
""")
def block_points(storage: SharedPoints) -> wp.uint64:
    """The address of the shared tile ``storage``: SHARED_POINTS (x, y, z, w) float4s,
    then SHARED_POINTS anchor distances."""
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
const float4 v = ((const float4*)(points))[i];  // one 16-byte load (shared memory is 16-byte aligned)
return wp::vec4(v.x, v.y, v.z, v.w);
#else
const float* p = (const float*)(points) + 4 * i;  // a CPU tile's storage may be only 4-byte aligned
return wp::vec4(p[0], p[1], p[2], p[3]);
#endif
""")
def load_point(points: wp.uint64, i: int) -> wp.vec4:
    """Point i's (x, y, z, inverse mass) from the block's points."""
    ...


@wp.func_native("""
float* p = (float*)(points) + 4 * i;
p[0] = x[0];
p[1] = x[1];
p[2] = x[2];
p[3] = w;
""")
def store_point(points: wp.uint64, i: int, x: wp.vec3, w: float):
    """Point i of the block's points <- position x [m], inverse mass w [1/kg]."""
    ...


@wp.func_native("""
float* p = (float*)(points) + 4 * i;
p[0] = x[0];
p[1] = x[1];
p[2] = x[2];
""")
def store_position(points: wp.uint64, i: int, x: wp.vec3):
    """Point i's position <- x [m] (its inverse mass stays)."""
    ...


@wp.func_native(f"return ((const float*)(points))[4 * {SHARED_POINTS} + i];")
def load_anchor_distance(points: wp.uint64, i: int) -> float:
    """Point i's path length to its anchor [m] (after the SHARED_POINTS float4s)."""
    ...


@wp.func_native(f"((float*)(points))[4 * {SHARED_POINTS} + i] = d;")
def store_anchor_distance(points: wp.uint64, i: int, d: float):
    """Point i's path length to its anchor <- d [m]."""
    ...


@wp.func_native("""
int* p = (int*)((float*)(points) + cache) + 2 * k;
p[0] = ij[0];
p[1] = ij[1];
""")
def store_cached_pair(points: wp.uint64, cache: int, k: int, ij: wp.vec2i):
    """Constraint k's points <- ij, in the constraint cache that starts ``cache`` floats into the block's points."""
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
const int2 ij = ((const int2*)((const float*)(points) + cache))[k];  // one 8-byte load
return wp::vec2i(ij.x, ij.y);
#else
const int* p = (const int*)((const float*)(points) + cache) + 2 * k;
return wp::vec2i(p[0], p[1]);
#endif
""")
def load_cached_pair(points: wp.uint64, cache: int, k: int) -> wp.vec2i:
    """Constraint k's points from the constraint cache (``store_cached_pair``)."""
    ...


@wp.func_native("((float*)(points))[offset] = value;")
def store_shared_float(points: wp.uint64, offset: int, value: float):
    """The float ``offset`` floats into the block's points <- value."""
    ...


@wp.func_native("return ((const float*)(points))[offset];")
def load_shared_float(points: wp.uint64, offset: int) -> float:
    """The float ``offset`` floats into the block's points."""
    ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
__syncthreads();
#endif
""")
def block_barrier():
    """Every thread of the block waits here; shared and global writes before it are seen after it."""
    ...


@wp.func
def xyz(point: wp.vec4):
    """The position of a (x, y, z, w) point."""
    return wp.vec3(point[0], point[1], point[2])


@wp.func
def solve_pair_in_block(points: wp.uint64, ij: wp.vec2i, signed_rest: float, alpha_tilde: float, lambda_start: int,
                        place: int, constraint_lambda: wp.array(dtype=float)):
    """One constraint between the block's points ij[0], ij[1] (``corrected_pair``), its
    lambda at constraint_lambda[lambda_start + place] (none for lambda_start -1). A pin
    (inverse mass 0) is never written: a colour may hold many constraints on one."""
    lambda_ = float(0.0)
    if lambda_start >= 0:
        lambda_ = constraint_lambda[lambda_start + place]
    pi = load_point(points, ij[0])
    pj = load_point(points, ij[1])
    xi, xj, dl = corrected_pair(xyz(pi), xyz(pj), pi[3], pj[3], signed_rest, alpha_tilde, lambda_)
    if pi[3] > 0.0:
        store_position(points, ij[0], xi)
    if pj[3] > 0.0:
        store_position(points, ij[1], xj)
    if lambda_start >= 0:
        constraint_lambda[lambda_start + place] = lambda_ + dl


@wp.func
def solve_runs(
    lane: int,
    thread_count: int,
    points: wp.uint64,
    run_begin: int,
    run_end: int,
    runs: RunTable,
    block_constraint_points: wp.array(dtype=wp.vec2i),
    constraint_base: int,
    constraint_rest_length: wp.array(dtype=float),
    cache: int,
    cache_count: int,
    constraint_lambda: wp.array(dtype=float),
):
    """Runs [run_begin, run_end) of ``runs`` on the block's ``points``, with a barrier after
    each run that ends a colour. Constraint k's points, as places in ``points``, are
    block_constraint_points[k - constraint_base], and its stored length
    constraint_rest_length[length_start + its place in the run]; or, with ``cache`` >= 0,
    both from the block's constraint cache ``cache`` floats into ``points``: cache_count
    pairs of ints, then their lengths (as ``solve_small_runs_in_one_block`` fills it), a
    run's constraint t at place packed_start + t - constraint_base."""
    for run in range(run_begin, run_end):
        start = runs.start[run]
        count = runs.count[run]
        length_start = runs.length_start[run]
        lambda_start = runs.lambda_start[run]
        alpha_tilde = runs.alpha_tilde[run]
        for t in range(lane, count, thread_count):
            k = int(0)
            ij = wp.vec2i()
            if cache >= 0:
                k = runs.packed_start[run] + t - constraint_base
                ij = load_cached_pair(points, cache, k)
            else:
                k = start + t - constraint_base
                ij = block_constraint_points[k]
            signed_rest = float(0.0)
            if length_start < 0:
                signed_rest = anchored_rest_from_distances(load_anchor_distance(points, ij[0]),
                                                           load_anchor_distance(points, ij[1]))
            elif cache >= 0:
                signed_rest = load_shared_float(points, cache + 2 * cache_count + k)
            else:
                signed_rest = constraint_rest_length[length_start + t]
            solve_pair_in_block(points, ij, signed_rest, alpha_tilde, lambda_start, t, constraint_lambda)
        if runs.ends_colour[run] != 0:
            block_barrier()


@wp.func
def pass_start_of_place(points: wp.uint64, start_offset: int, place: int, block_point: wp.array(dtype=int),
                        pass_start_position: wp.array(dtype=wp.vec3)):
    """Where the pass began for the block's point ``place`` [m]: 3 floats at start_offset + 3
    place in the block's points (start_offset >= 0), else pass_start_position of its model
    point (block_point[place]; ``place`` itself where block_point is empty)."""
    if start_offset >= 0:
        at = start_offset + 3 * place
        return wp.vec3(load_shared_float(points, at), load_shared_float(points, at + 1),
                       load_shared_float(points, at + 2))
    if block_point.shape[0] == 0:
        return pass_start_position[place]
    return pass_start_position[block_point[place]]


@wp.func
def store_pass_start(points: wp.uint64, start_offset: int, place: int, x: wp.vec3):
    """The block's copy of where the pass began for point ``place`` <- x (``pass_start_of_place``)."""
    at = start_offset + 3 * place
    store_shared_float(points, at, x[0])
    store_shared_float(points, at + 1, x[1])
    store_shared_float(points, at + 2, x[2])


@wp.func
def prolonged_point_in_block(points: wp.uint64, table: ProlongationTable, t: int, start_offset: int,
                             block_point: wp.array(dtype=int), pass_start_position: wp.array(dtype=wp.vec3)):
    """``prolongation.prolonged_position`` of target t, whose point and corners are places in
    the block's points, their positions read there and where the pass began from
    ``pass_start_of_place``: the same sums in the same order, so the same bits."""
    moved = wp.vec3(0.0)
    for k in range(table.corner_start[t], table.corner_start[t + 1]):
        c = table.corner[k]
        moved += table.weight[k] * (xyz(load_point(points, c))
                                    - pass_start_of_place(points, start_offset, c, block_point, pass_start_position))
    return pass_start_of_place(points, start_offset, table.point[t], block_point, pass_start_position) + moved


@wp.func
def solve_runs_carrying_levels_down(
    lane: int,
    thread_count: int,
    points: wp.uint64,
    run_begin: int,
    run_end: int,
    runs: RunTable,
    block_constraint_points: wp.array(dtype=wp.vec2i),
    constraint_base: int,
    constraint_rest_length: wp.array(dtype=float),
    cache: int,
    cache_count: int,
    prolongation: ProlongationTable,
    start_offset: int,
    block_point: wp.array(dtype=int),
    pass_start_position: wp.array(dtype=wp.vec3),
    constraint_lambda: wp.array(dtype=float),
):
    """``solve_runs`` over [run_begin, run_end), each level of ``prolongation`` (its points
    places in the block's, see ``prolonged_point_in_block``; before_run inside (run_begin,
    run_end]) setting its targets just before its run, between two barriers; where the
    pass began from ``pass_start_of_place``."""
    begin = run_begin
    for level in range(prolongation.before_run.shape[0]):
        end = prolongation.before_run[level]
        solve_runs(lane, thread_count, points, begin, end, runs, block_constraint_points, constraint_base,
                   constraint_rest_length, cache, cache_count, constraint_lambda)
        block_barrier()
        for t in range(prolongation.level_start[level] + lane, prolongation.level_start[level + 1], thread_count):
            store_position(points, prolongation.point[t],
                           prolonged_point_in_block(points, prolongation, t, start_offset, block_point,
                                                    pass_start_position))
        block_barrier()
        begin = end
    solve_runs(lane, thread_count, points, begin, run_end, runs, block_constraint_points, constraint_base,
               constraint_rest_length, cache, cache_count, constraint_lambda)


@wp.kernel(launch_bounds=(THREADS, 1))  # at most 64 registers a thread, so that 1024 fit on one SM
def solve_substep_in_one_block(
    thread_count: int,
    predict: int,
    update_velocities: int,
    iterations: int,
    gravity: wp.vec3,
    dt: float,
    inv_dt: float,
    runs: RunTable,
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_anchor_distance: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    particle_damping: wp.array(dtype=float),
    prolongation: ProlongationTable,
    no_block_points: wp.array(dtype=int),
    constraint_lambda: wp.array(dtype=float),
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_position: wp.array(dtype=wp.vec3),
    particle_previous: wp.array(dtype=wp.vec3),
    particle_predicted: wp.array(dtype=wp.vec3),
    pass_start_position: wp.array(dtype=wp.vec3),
):
    """One substep of dt [s] (inv_dt = 1 / dt) for at most SHARED_POINTS points:
    ``predict`` (1: ``predict_point`` for every point; 0: done by earlier launches, as
    when attachments follow their targets), the points into shared memory (anchor
    distances only where ``particle_anchor_distance`` has them), lambdas zeroed,
    ``iterations`` passes over all of ``runs`` with the coarse levels carried down
    (``solve_runs_carrying_levels_down``; each pass's start kept in ``pass_start_position``,
    empty without levels), the positions back and ``update_velocities`` (1:
    ``update_point_velocity``; 0: left to the collision launches that follow). Launch
    ``thread_count`` threads as one block."""
    lane = wp.tid()
    point_count = particle_position.shape[0]
    points = block_points(wp.tile_empty(shape=SHARED_FLOATS, dtype=float, storage="shared"))
    has_anchor_distances = particle_anchor_distance.shape[0] > 0
    for i in range(lane, point_count, thread_count):
        if predict != 0:
            predict_point(i, particle_velocity, particle_inv_mass, particle_damping, gravity, dt, particle_position,
                          particle_previous, particle_predicted)
        store_point(points, i, particle_position[i], particle_inv_mass[i])
        if has_anchor_distances:
            store_anchor_distance(points, i, particle_anchor_distance[i])
    for k in range(lane, constraint_lambda.shape[0], thread_count):
        constraint_lambda[k] = 0.0
    block_barrier()
    # Where each pass began: after the points in shared memory where it fits (below the
    # anchor distances), else in global memory, whose reads cost a trip to L2 a corner.
    start_offset = int(-1)
    if 7 * point_count <= 4 * SHARED_POINTS:
        start_offset = 4 * point_count
    for _iteration in range(iterations):
        if prolongation.before_run.shape[0] > 0:
            for i in range(lane, point_count, thread_count):
                if start_offset >= 0:
                    store_pass_start(points, start_offset, i, xyz(load_point(points, i)))
                else:
                    pass_start_position[i] = xyz(load_point(points, i))
            block_barrier()
        solve_runs_carrying_levels_down(lane, thread_count, points, 0, runs.start.shape[0], runs, constraint_points,
                                        0, constraint_rest_length, -1, 0, prolongation, start_offset, no_block_points,
                                        pass_start_position, constraint_lambda)
    for i in range(lane, point_count, thread_count):
        particle_position[i] = xyz(load_point(points, i))
        if update_velocities != 0:
            update_point_velocity(i, particle_position, particle_predicted, inv_dt, particle_velocity)


@wp.kernel(launch_bounds=(THREADS, 1))
def solve_small_runs_in_one_block(
    thread_count: int,
    run_begin: int,
    run_end: int,
    runs: RunTable,
    constraint_base: int,
    block_constraint_points: wp.array(dtype=wp.vec2i),
    block_rest_length: wp.array(dtype=float),
    block_point: wp.array(dtype=int),
    particle_anchor_distance: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    prolongation: ProlongationTable,
    pass_start_position: wp.array(dtype=wp.vec3),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """Consecutive small runs [run_begin, run_end) of ``runs``, of a cloth of any size, in one launch of
    one block (``solve_runs_carrying_levels_down``, with the prolongation levels that go
    inside the group, as places in ``block_point``). Into shared memory first, all at once:
    the points they touch or those levels set and read (global indices ``block_point``) and,
    after them, every one of their constraints
    (``block_constraint_points[k - constraint_base]``, as places in ``block_point``, and
    its signed length ``block_rest_length[k - constraint_base]``, 0 for an attachment to an
    anchor), so that a run waits for no global memory; then the runs, then the positions
    back. At most SHARED_POINTS points, and 4 floats a point and 3 a constraint in
    4 * SHARED_POINTS floats. Launch ``thread_count`` threads as one block."""
    lane = wp.tid()
    points = block_points(wp.tile_empty(shape=SHARED_FLOATS, dtype=float, storage="shared"))
    has_anchor_distances = particle_anchor_distance.shape[0] > 0
    point_count = block_point.shape[0]
    for s in range(lane, point_count, thread_count):
        i = block_point[s]
        store_point(points, s, particle_position[i], particle_inv_mass[i])
        if has_anchor_distances:
            store_anchor_distance(points, s, particle_anchor_distance[i])
    cache = 4 * point_count
    cache_count = block_constraint_points.shape[0]
    for k in range(lane, cache_count, thread_count):
        store_cached_pair(points, cache, k, block_constraint_points[k])
        store_shared_float(points, cache + 2 * cache_count + k, block_rest_length[k])
    # Where the pass began, for the levels carried down inside: after the cache where it fits.
    start_offset = int(-1)
    if prolongation.before_run.shape[0] > 0 and 7 * point_count + 3 * cache_count <= 5 * SHARED_POINTS:
        start_offset = cache + 3 * cache_count
        for s in range(lane, point_count, thread_count):
            store_pass_start(points, start_offset, s, pass_start_position[block_point[s]])
    block_barrier()
    solve_runs_carrying_levels_down(lane, thread_count, points, run_begin, run_end, runs, block_constraint_points,
                                    constraint_base, block_rest_length, cache, cache_count, prolongation, start_offset,
                                    block_point, pass_start_position, constraint_lambda)
    block_barrier()  # the last run may end inside a colour, whose rest a later launch solves
    for s in range(lane, point_count, thread_count):
        particle_position[block_point[s]] = xyz(load_point(points, s))


@wp.func_native("""
return (wp::uint64)(&storage.data(0));
""")
def tile_block_points(storage: TilePointsStorage) -> wp.uint64:
    """The address of a tile's shared points: TILE_POINTS (x, y, z, w) float4s."""
    ...


@wp.kernel
def solve_runs_in_tiles(
    thread_count: int,
    run_begin: int,
    run_count: int,
    runs: RunTable,
    slice_first: wp.array(dtype=int),
    slice_count: wp.array(dtype=int),
    tile_point_offsets: wp.array(dtype=int),
    tile_points: wp.array(dtype=int),
    point_place: wp.array(dtype=int),
    constraint_points: wp.array(dtype=wp.vec2i),
    constraint_rest_length: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    constraint_lambda: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """The interior constraints of runs [run_begin, run_begin + run_count) of ``runs``, one
    block of ``thread_count`` threads a tile (``tiles.TilePlan``): the tile's points
    (global indices tile_points[tile_point_offsets[t]:tile_point_offsets[t + 1]], at most
    TILE_POINTS) into shared memory, then run by run its slots slice_first[t * run_count + r]
    .. + slice_count[..] (points constraint_points[slot], at places point_place[i] in the
    tile's list; stored length constraint_rest_length[length_start + slot - start]), a
    barrier where a colour ends, and the points back. Launch thread_count threads a tile,
    block_dim thread_count."""
    tid = wp.tid()
    tile = tid // thread_count
    lane = tid - tile * thread_count
    points = tile_block_points(wp.tile_empty(shape=TILE_FLOATS, dtype=float, storage="shared"))
    first_point = tile_point_offsets[tile]
    point_count = tile_point_offsets[tile + 1] - first_point
    for s in range(lane, point_count, thread_count):
        i = tile_points[first_point + s]
        store_point(points, s, particle_position[i], particle_inv_mass[i])
    block_barrier()
    for r in range(run_count):
        run = run_begin + r
        start = runs.start[run]
        length_start = runs.length_start[run]
        lambda_start = runs.lambda_start[run]
        alpha_tilde = runs.alpha_tilde[run]
        first = slice_first[tile * run_count + r]
        for t in range(lane, slice_count[tile * run_count + r], thread_count):
            slot = first + t
            ij = constraint_points[slot]
            place = slot - start  # in its run
            solve_pair_in_block(points, wp.vec2i(point_place[ij[0]], point_place[ij[1]]),
                                constraint_rest_length[length_start + place], alpha_tilde, lambda_start, place,
                                constraint_lambda)
        if runs.ends_colour[run] != 0:
            block_barrier()
    block_barrier()  # the last run may end inside a colour
    for s in range(lane, point_count, thread_count):
        particle_position[tile_points[first_point + s]] = xyz(load_point(points, s))
