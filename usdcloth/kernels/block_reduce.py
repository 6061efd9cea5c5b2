"""A block of threads' partials into one value each (Warp tiles).

A reduction that adds every thread's partial with its own atomic onto one address
serialises them (the metrics at 1M points, 32 elements a thread: 0.98 ms a frame on an
H100; in blocks, 0.105 ms; BENCHMARKS.md, seventeenth run). Here the lanes of a block
combine their partials first (``wp.tile_sum`` and kin, in shared memory) and the
block's first lane writes the result. Every lane of the block must call these (they
wait for each other); a launch with ``block_dim=lanes`` and thread t in block
t / lanes. On the CPU, where Warp runs a block as one lane, each thread is a block.

A sum goes through a table of per-block partials (``store_block_sum``), added up in
a fixed order by ``sum_block_partials``: float atomics add in whatever order a GPU's
blocks finish, which moved a figure's last digits from run to run. A max
(``add_block_max``) is the same in any order and keeps its atomic.
"""

import warp as wp


@wp.func
def store_block_sum(value: float, thread: int, lanes: int, partials: wp.array2d(dtype=float), slot: int):
    """partials[slot, b] = the sum of ``value`` over the lanes of this thread's block b."""
    total = wp.tile_extract(wp.tile_sum(wp.tile(value)), 0)
    if thread % lanes == 0:
        partials[slot, thread / lanes] = total


@wp.func
def add_block_max(value: float, thread: int, lanes: int, results: wp.array(dtype=float), slot: int):
    """results[slot] = max(results[slot], the largest ``value`` over the lanes of this thread's block)."""
    largest = wp.tile_extract(wp.tile_max(wp.tile(value)), 0)
    if thread % lanes == 0:
        wp.atomic_max(results, slot, largest)


@wp.kernel
def sum_block_partials(
    partials: wp.array2d(dtype=float),
    slots: wp.array(dtype=int),
    lanes: int,
    results: wp.array(dtype=float),
):
    """results[s] = sum over b of partials[s, b] for each slot s of ``slots``, block k of
    ``lanes`` threads taking slots[k]: lane l adds columns l, l + lanes, ... in turn, then the
    block's ``wp.tile_sum``, so every run adds in the same order (columns no block wrote
    hold 0 and add nothing)."""
    thread = wp.tid()
    slot = slots[thread / lanes]
    total = float(0.0)
    for column in range(thread % lanes, partials.shape[1], lanes):
        total += partials[slot, column]
    total = wp.tile_extract(wp.tile_sum(wp.tile(total)), 0)
    if thread % lanes == 0:
        results[slot] = total
