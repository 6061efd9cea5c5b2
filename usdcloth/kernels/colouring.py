"""The greedy balanced colouring of ``usdcloth.colouring`` as one sequential Warp
kernel on the CPU: the same algorithm, constraint by constraint, compiled, for
models of millions of constraints (the Python loop takes ~40 s at 1M points).
Point colour sets are 64-bit masks, so it gives up (``overflow``) past 64 colours.
"""

import warp as wp


@wp.kernel
def greedy_balanced_colour(
    constraint_points: wp.array2d(dtype=wp.int32),
    point_mask: wp.array(dtype=wp.int64),
    colour_size: wp.array(dtype=wp.int32),
    colours: wp.array(dtype=wp.int32),
    overflow: wp.array(dtype=wp.int32),
):
    """Launched with dim 1: each constraint in turn takes the least-used colour none of
    its points has (a new colour only when every colour in use conflicts); a point index
    below 0 never moves and conflicts with nothing."""
    count = constraint_points.shape[0]
    arity = constraint_points.shape[1]
    used = int(0)
    one = wp.int64(1)
    for index in range(count):
        busy = wp.int64(0)
        for a in range(arity):
            p = constraint_points[index, a]
            if p >= 0:
                busy = busy | point_mask[p]
        best = int(-1)
        best_size = int(0)
        for colour in range(used):
            if ((busy >> wp.int64(colour)) & one) == wp.int64(0):
                if best < 0 or colour_size[colour] < best_size:
                    best = colour
                    best_size = colour_size[colour]
        if best < 0:
            if used == 64:
                overflow[0] = 1
                return
            best = used
            used = used + 1
        colour_size[best] = colour_size[best] + 1
        colours[index] = best
        bit = one << wp.int64(best)
        for a in range(arity):
            p = constraint_points[index, a]
            if p >= 0:
                point_mask[p] = point_mask[p] | bit
