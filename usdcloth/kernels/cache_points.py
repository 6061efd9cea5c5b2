"""A cache frame's points on the host: one compiled pass (Warp's CPU backend, whatever
device simulates) takes each cloth's world positions into its prim's local space,
straight into the USD array's storage, and reduces their extent on the way. numpy took
three passes for this, each slow on (n, 3) arrays: the transform (a float32 matmul and a
broadcast add, ~38 ms at 1M points on the CPU machine), the extent (~4 ms) and the copy
into the array (~3 ms)."""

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
