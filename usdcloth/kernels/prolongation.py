"""The coarse levels' moves carried down to finer points (``model.Prolongation``)."""

import warp as wp


@wp.struct
class ProlongationTable:
    """``model.Prolongation`` on the device: level l sets points point[level_start[l]:
    level_start[l + 1]] just before run before_run[l] of the solver's runs; target t's
    corners are corner[corner_start[t]:corner_start[t + 1]], with weights ``weight``."""

    before_run: wp.array(dtype=int)
    level_start: wp.array(dtype=int)
    point: wp.array(dtype=int)
    corner_start: wp.array(dtype=int)
    corner: wp.array(dtype=int)
    weight: wp.array(dtype=float)


@wp.func
def prolonged_position(
    table: ProlongationTable,
    t: int,
    start_position: wp.array(dtype=wp.vec3),
    position: wp.array(dtype=wp.vec3),
):
    """x0_p + sum_c w_c (x_c - x0_c) [m] for target t (point p): p where the constraint
    pass began (x0), moved by the weighted displacements since then of its corners c
    (weights summing to 1)."""
    moved = wp.vec3(0.0)
    for k in range(table.corner_start[t], table.corner_start[t + 1]):
        c = table.corner[k]
        moved += table.weight[k] * (position[c] - start_position[c])
    return start_position[table.point[t]] + moved


@wp.kernel
def prolong_level(
    first: int,
    table: ProlongationTable,
    start_position: wp.array(dtype=wp.vec3),
    position: wp.array(dtype=wp.vec3),
):
    """Target first + tid of one level set to its ``prolonged_position``. A level's targets
    are never its corners, so the threads read no point another one writes."""
    t = first + wp.tid()
    position[table.point[t]] = prolonged_position(table, t, start_position, position)
