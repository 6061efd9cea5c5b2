"""Graph colouring of constraints, so that one parallel pass never has two
constraints on the same point (the origin demo's "buffers of non-conflicting
constraints"). Gauss-Seidel then runs one colour after another.
"""

from __future__ import annotations

import numpy as np

# From this many constraints on, the same greedy loop runs compiled (a Warp CPU kernel). Once
# Warp has cached the kernel (every run after the first on a machine) it loads in ~3 ms
# and colours in ~40 ns a constraint, where the Python loop takes ~3.5 us: the hanging
# grid's build at 64^2 (44k constraints) 0.16 -> 0.03 s, 128^2 (194k) 0.77 -> 0.17 s. Its
# first compile costs ~0.4 s beside the solver's own CPU kernels, ~5 s where it is the
# first CPU kernel a process compiles (simulating on a GPU); below this count (the
# samples: 6-16k) the runs that would pay that back are too many.
COMPILED_FROM = 30_000


def colour_constraints(constraint_points: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """Greedy balanced colouring: each constraint takes, among the colours none
    of its points already has, the one used least so far (a new colour only when
    every existing colour conflicts).

    ``constraint_points`` is (m, k) point indices per constraint; an index below 0 is a
    point that never moves, which conflicts with nothing (``model.movable_points_only``).
    Returns (m,) int32 colours. The count is at most max point degree * k - k + 1 colours.
    ``compiled``: whether the compiled loop runs it (the same colours; past its 64
    colours the Python loop does); by default from COMPILED_FROM constraints.
    """
    constraint_points = np.asarray(constraint_points)
    if constraint_points.size == 0:
        return np.zeros(0, dtype=np.int32)
    if len(constraint_points) >= COMPILED_FROM if compiled is None else compiled:
        colours = _colour_compiled(constraint_points)
        if colours is not None:
            return colours
    point_masks: dict[int, int] = {}  # bit c set: the point has a constraint of colour c
    sizes: list[int] = []
    colours = np.empty(len(constraint_points), dtype=np.int32)
    for index, points in enumerate(constraint_points.tolist()):
        points = [point for point in points if point >= 0]
        busy = 0
        for point in points:
            busy |= point_masks.get(point, 0)
        best = -1
        best_size = 0
        for colour, size in enumerate(sizes):
            if not (busy >> colour) & 1 and (best < 0 or size < best_size):
                best, best_size = colour, size
        if best < 0:
            best = len(sizes)
            sizes.append(0)
        sizes[best] += 1
        colours[index] = best
        bit = 1 << best
        for point in points:
            point_masks[point] = point_masks.get(point, 0) | bit
    return colours


def _colour_compiled(constraint_points: np.ndarray) -> np.ndarray | None:
    """``colour_constraints`` through kernels/colouring.py; None past its 64 colours."""
    from .kernels import colouring
    from .warp_runtime import init_warp

    wp = init_warp()
    points = wp.array(np.ascontiguousarray(constraint_points, dtype=np.int32), dtype=wp.int32, device="cpu")
    point_count = max(int(constraint_points.max()) + 1, 1)  # the ends below 0 have no mask
    point_mask = wp.zeros(point_count, dtype=wp.int64, device="cpu")
    colour_size = wp.zeros(64, dtype=wp.int32, device="cpu")
    colours = wp.zeros(len(constraint_points), dtype=wp.int32, device="cpu")
    overflow = wp.zeros(1, dtype=wp.int32, device="cpu")
    wp.launch(colouring.greedy_balanced_colour, dim=1, inputs=[points, point_mask, colour_size],
              outputs=[colours, overflow], device="cpu")
    if overflow.numpy()[0]:
        return None
    return colours.numpy()


def colour_offsets(colours: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (order, offsets): ``order`` sorts constraints by colour (stable),
    and colour c holds sorted constraints offsets[c]:offsets[c + 1]."""
    order = stable_argsort_of_small(colours)
    counts = np.bincount(colours, minlength=int(colours.max()) + 1 if colours.size else 0)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return order, offsets


def stable_argsort_of_small(values: np.ndarray) -> np.ndarray:
    """``np.argsort(values, kind="stable")``, with non-negative integers sorted as 8- or
    16-bit ones where they fit, which numpy sorts by radix (0.34 s -> ~0.05 s for the
    1M-point grid's 16M constraints' groups as 16-bit; 8-bit takes one pass of the two:
    0.37-0.57 -> 0.31 s for 16M), the same order (a stable sort has only one)."""
    if values.dtype.kind in "iu" and values.size and 0 <= int(values.min()):
        largest = int(values.max())
        if largest < 2 ** 7:
            values = values.astype(np.int8)
        elif largest < 2 ** 15:
            values = values.astype(np.int16)
    return np.argsort(values, kind="stable")


def colour_in_groups(constraint_points: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour each group of constraints on its own and run the groups in ascending
    ``group`` order: (order, offsets) as ``colour_offsets`` gives them, with every
    colour inside one group. Gauss-Seidel then solves a whole group before the next
    (coarse long-range levels before fine ones, say) at the cost of a few colours."""
    constraint_points = np.asarray(constraint_points)
    group = np.asarray(group)
    orders, offsets = [], [np.zeros(1, dtype=np.int64)]
    done = 0
    # Each group's members in ascending order, from one stable sort of all the constraints (not
    # one scan of all of them for each group).
    by_group = stable_argsort_of_small(group)
    grouped = group[by_group]
    starts = np.flatnonzero(grouped[1:] != grouped[:-1]) + 1
    # Where the constraints come to COMPILED_FROM in all, every group takes the compiled loop:
    # its kernel loads once, and groups below the size would cost more in the Python loop
    # (the 1M-point grid's 8 smallest groups, 261k constraints).
    compiled = len(constraint_points) >= COMPILED_FROM
    for members in np.split(by_group, starts) if len(by_group) else []:
        order, group_offsets = colour_offsets(colour_constraints(constraint_points[members], compiled))
        orders.append(members[order])
        offsets.append(done + group_offsets[1:])
        done += len(members)
    if not orders:
        return np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64)
    return np.concatenate(orders), np.concatenate(offsets)
