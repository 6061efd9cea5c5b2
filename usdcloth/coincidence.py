"""Points at one position and rows repeated: what a mesh's authored topology leaves to be
found (a collider's faces on points of their own, doubled geometry), for the reader and the
model alike."""

from __future__ import annotations

import numpy as np


def first_at_each_position(points: np.ndarray) -> np.ndarray:
    """For each point (V, 3) [m], the index of the first point at exactly its position (V,)."""
    # Each row's bytes as one value (-0.0 made 0.0 first, the one pair of equal floats whose bytes
    # differ): the same groups as comparing rows of floats, about 2x faster (1M points 0.44 -> 0.23 s).
    rows = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3) + 0.0)
    _, first, inverse = np.unique(rows.view(np.dtype((np.void, rows.itemsize * 3))).ravel(), return_index=True,
                                  return_inverse=True)
    return first[inverse.reshape(-1)]


def first_of_repeats(rows: np.ndarray) -> np.ndarray:
    """For each row of ``rows`` (N, k) int, the index of the first row equal to it (N,): its own
    where no row before it is the same."""
    if len(rows) == 0:
        return np.zeros(0, dtype=np.int64)
    base = int(rows.max()) + 1
    if rows.min() >= 0 and base ** rows.shape[1] < 2 ** 63:  # one int64 key a row: 10x faster than lexsort
        key = np.zeros(len(rows), dtype=np.int64)
        for column in rows.T:
            key = key * base + column
        order = np.argsort(key, kind="stable")  # stable: equal rows keep their order, the first leading
    else:
        order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    starts = np.r_[True, (ordered[1:] != ordered[:-1]).any(axis=1)]
    first = np.empty(len(rows), dtype=np.int64)
    first[order] = order[np.flatnonzero(starts)][np.cumsum(starts) - 1]
    return first
