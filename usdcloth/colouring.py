"""Graph colouring of constraints, so that one parallel pass never has two
constraints on the same point (the origin demo's "buffers of non-conflicting
constraints"). Gauss-Seidel then runs one colour after another.
"""

from __future__ import annotations

import numpy as np


def colour_constraints(constraint_points: np.ndarray) -> np.ndarray:
    """Greedy balanced colouring: each constraint takes, among the colours none
    of its points already has, the one used least so far (a new colour only when
    every existing colour conflicts).

    ``constraint_points`` is (m, k) point indices per constraint. Returns (m,)
    int32 colours. The count is at most max point degree * k - k + 1 colours.
    """
    constraint_points = np.asarray(constraint_points)
    if constraint_points.size == 0:
        return np.zeros(0, dtype=np.int32)
    point_masks: dict[int, int] = {}  # bit c set: the point has a constraint of colour c
    sizes: list[int] = []
    colours = np.empty(len(constraint_points), dtype=np.int32)
    for index, points in enumerate(constraint_points.tolist()):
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


def colour_offsets(colours: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (order, offsets): ``order`` sorts constraints by colour (stable),
    and colour c holds sorted constraints offsets[c]:offsets[c + 1]."""
    order = np.argsort(colours, kind="stable")
    counts = np.bincount(colours, minlength=int(colours.max()) + 1 if colours.size else 0)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return order, offsets


def colour_in_groups(constraint_points: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour each group of constraints on its own and run the groups in ascending
    ``group`` order: (order, offsets) as ``colour_offsets`` gives them, with every
    colour inside one group. Gauss-Seidel then solves a whole group before the next
    (coarse long-range levels before fine ones, say) at the cost of a few colours."""
    constraint_points = np.asarray(constraint_points)
    group = np.asarray(group)
    orders, offsets = [], [np.zeros(1, dtype=np.int64)]
    done = 0
    for key in np.unique(group):
        members = np.flatnonzero(group == key)
        order, group_offsets = colour_offsets(colour_constraints(constraint_points[members]))
        orders.append(members[order])
        offsets.append(done + group_offsets[1:])
        done += len(members)
    if not orders:
        return np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64)
    return np.concatenate(orders), np.concatenate(offsets)
