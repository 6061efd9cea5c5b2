"""A cache frame's points into each cloth prim's local space, with their extent.
``points_to_local``: one compiled pass on the host (Warp's CPU backend, whatever device
simulates) takes each cloth's world positions into its prim's local space, straight
into the USD array's storage, and reduces their extent on the way. numpy took
three passes for this, each slow on (n, 3) arrays: the transform (a float32 matmul and a
broadcast add, ~38 ms at 1M points on the CPU machine), the extent (~4 ms) and the copy
into the array (~3 ms). ``points_to_prim_space``: the same on the simulating device, for
all cloths in one launch, with the run's blow-up check, so that only the local points
and their bounds copy back (``device_points``)."""

import warp as wp

# Points a thread takes in order (``points_to_local``): its partial box is one of n / CHUNK
# that the host reduces. A loop over all points in one thread ran ~2x slower on the CPU.
POINTS_PER_CHUNK = 1024


@wp.kernel
def points_to_local(
    world: wp.array(dtype=wp.vec3),
    linear: wp.mat33,
    offset: wp.vec3,
    identity: int,
    local: wp.array(dtype=wp.vec3),
    partial_lower: wp.array(dtype=wp.vec3),
    partial_upper: wp.array(dtype=wp.vec3),
):
    """Thread t, for points i of chunk t (POINTS_PER_CHUNK of them from t CHUNK): local_i =
    linear world_i + offset, float32 (``linear`` the transpose of the row-vector matrix's
    3 x 3 part, stage units per metre included; ``identity`` 1: local_i = world_i,
    exactly), and the chunk's box [min_i local_i, max_i local_i] per axis into partial
    box t; NaN corners where a coordinate is not finite (NaN, +-inf), for the writer's
    blow-up check to find (numpy's min and max of the partial boxes pass a NaN on). That
    is read off the chunk's sum of local_i, which NaN and +-inf reach (wp.min may drop a
    NaN); a sum that overflows (coordinates of ~3e35 and up) reads so too, and the check's
    exact pass over the positions then settles it."""
    t = wp.tid()
    lower = wp.vec3(wp.inf, wp.inf, wp.inf)
    upper = wp.vec3(-wp.inf, -wp.inf, -wp.inf)
    total = wp.vec3(0.0)
    i = t * POINTS_PER_CHUNK
    end = wp.min(i + POINTS_PER_CHUNK, world.shape[0])
    while i < end:
        x = world[i]
        if identity == 0:
            x = linear * x + offset
        local[i] = x
        total += x  # testing each point for NaN ran the pass ~2x slower
        lower = wp.min(lower, x)
        upper = wp.max(upper, x)
        i += 1
    if not wp.isfinite(total):
        lower = wp.vec3(wp.nan, wp.nan, wp.nan)
        upper = lower
    partial_lower[t] = lower
    partial_upper[t] = upper


# Points a thread of ``points_to_prim_space`` takes at most: a cloth of n points gets
# ceil(n / POINTS_PER_DEVICE_THREAD) threads, thread j takes points j, j + threads, j + 2 threads,
# ... (neighbouring threads read neighbouring points, as a GPU's memory wants), and adds its
# partial box with one atomic a coordinate.
POINTS_PER_DEVICE_THREAD = 32
# A cloth's floats in ``points_to_prim_space``'s bounds: min x, y, z, max x, y, z, and whether a
# point blew up (0 or 1).
BOUND_FLOATS = 7


@wp.kernel
def points_to_prim_space(
    world: wp.array(dtype=wp.vec3),
    thread_cloth: wp.array(dtype=wp.int32),
    cloth_first_thread: wp.array(dtype=wp.int32),
    cloth_threads: wp.array(dtype=wp.int32),
    cloth_start: wp.array(dtype=wp.int32),
    cloth_count: wp.array(dtype=wp.int32),
    cloth_first_sample: wp.array(dtype=wp.int32),
    cloth_samples: wp.array(dtype=wp.int32),
    sample_linear: wp.array(dtype=wp.mat33),
    sample_offset: wp.array(dtype=wp.vec3),
    sample_identity: wp.array(dtype=wp.int32),
    frame: int,
    blow_up: float,
    local: wp.array(dtype=wp.vec3),
    bounds: wp.array(dtype=wp.float32),
):
    """A frame's points into each cloth prim's space on the simulating device, as
    ``points_to_local`` does on the host: for cloth c's points i (from cloth_start[c],
    cloth_count[c] of them), local_i = linear world_i + offset, float32, with the matrix of
    the cloth's sample s = cloth_first_sample[c] + min(frame, cloth_samples[c] - 1)
    (``identity`` 1: local_i = world_i, exactly). Cloth c's bounds (BOUND_FLOATS from
    BOUND_FLOATS c, set to +inf, -inf and 0 before the launch) become [min_i local_i, max_i
    local_i] per axis, and 1 past them where a world coordinate [m] is not finite or
    |world_i| > ``blow_up`` in one (the run's blow-up check, exact: NaN fails every
    comparison). Thread t is thread j = t - cloth_first_thread[c] of its cloth c =
    thread_cloth[t], and takes points j, j + T, j + 2T, ... (T = cloth_threads[c])."""
    t = wp.tid()
    c = thread_cloth[t]
    stride = cloth_threads[c]
    start = cloth_start[c]
    count = cloth_count[c]
    s = cloth_first_sample[c] + wp.min(frame, cloth_samples[c] - 1)
    linear = sample_linear[s]
    offset = sample_offset[s]
    identity = sample_identity[s]
    lower = wp.vec3(wp.inf, wp.inf, wp.inf)
    upper = wp.vec3(-wp.inf, -wp.inf, -wp.inf)
    blown = float(0.0)
    i = t - cloth_first_thread[c]
    while i < count:
        x = world[start + i]
        if not (wp.abs(x[0]) <= blow_up and wp.abs(x[1]) <= blow_up and wp.abs(x[2]) <= blow_up):
            blown = 1.0
        if identity == 0:
            x = linear * x + offset
        local[start + i] = x
        lower = wp.min(lower, x)
        upper = wp.max(upper, x)
        i += stride
    first = BOUND_FLOATS * c
    for axis in range(3):
        wp.atomic_min(bounds, first + axis, lower[axis])
        wp.atomic_max(bounds, first + 3 + axis, upper[axis])
    if blown > 0.0:
        wp.atomic_max(bounds, first + 6, blown)
