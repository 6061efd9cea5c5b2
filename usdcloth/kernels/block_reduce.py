"""A block of threads' partials into one atomic each (Warp tiles).

A reduction that adds every thread's partial with its own atomic onto one address
serialises them (the metrics at 1M points, 32 elements a thread: 0.98 ms a frame on an
H100; in blocks, 0.105 ms; BENCHMARKS.md, seventeenth run). Here the lanes of a block
combine their partials first (``wp.tile_sum`` and kin, in shared memory) and the
block's first lane adds the result. Every lane of the block must call these (they
wait for each other); a launch with ``block_dim=lanes`` and thread t in block
t / lanes. On the CPU, where Warp runs a block as one lane, each thread adds its own.
"""

import warp as wp


@wp.func
def add_block_sum(value: float, thread: int, lanes: int, results: wp.array(dtype=float), slot: int):
    """results[slot] += the sum of ``value`` over the lanes of this thread's block."""
    total = wp.tile_extract(wp.tile_sum(wp.tile(value)), 0)
    if thread % lanes == 0:
        wp.atomic_add(results, slot, total)


@wp.func
def add_block_max(value: float, thread: int, lanes: int, results: wp.array(dtype=float), slot: int):
    """results[slot] = max(results[slot], the largest ``value`` over the lanes of this thread's block)."""
    largest = wp.tile_extract(wp.tile_max(wp.tile(value)), 0)
    if thread % lanes == 0:
        wp.atomic_max(results, slot, largest)
