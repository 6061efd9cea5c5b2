"""The mesh constraints' colours in tiles: one launch for most of them (host-side plan).

A substep ends with the stretch and bending colours (a dozen on a grid), each a launch that
reads and writes every point it touches in global memory. Here the points are cut into
tiles of at most ``TILE_POINTS`` neighbours (consecutive along a Z-order curve of the rest
positions), and a constraint whose two points lie in one tile is *interior*. One launch,
one block a tile (``kernels.one_block.solve_runs_in_tiles``), gathers each tile's points
into shared memory, solves the tile's interior constraints colour by colour with a block
barrier between colours, and scatters the points back; then the *boundary* constraints
(points in two tiles) run as the colours' own launches, cut down to them (and fused where
small, as any small runs are).

Tiles share no point, so the interior constraints of one colour still move no point twice,
and every constraint is solved once a pass: the same Gauss-Seidel sweep in another order
(each colour's interior constraints before all boundary ones), not the same positions as a
launch a colour. In storage each tiled run holds its boundary constraints first, then each
tile's interior ones, tile by tile (``TilePlan.order``; the order inside a colour changes
no per-colour result).

Measured (BENCHMARKS.md, sixth GPU run, H100): 1.12-1.13x faster than fused small runs on
the 1024^2 grid, 1.07x on the sphere drape there, 0.77-0.86x at 64^2 and 256^2, where a
colour's launch costs less than the tiles' extra work; copying each tile's constraints into
shared memory as well was slower (three 64 KiB blocks an SM instead of eight of 16 KiB).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import BEND, STRETCH, ClothRange, morton_order

TILE_POINTS = 1024  # points a tile, as the tile kernel's shared memory holds them (16 B each)


@dataclass
class TilePlan:
    """Runs [run_begin, run_end) of a solver's runs in tiles (see the module docstring).

    ``order``: new constraint slot q holds the model's constraint order[q] (the identity
    outside the tiled runs). Per tiled run: ``boundary_counts``, its first constraints in
    the new order. Tile t's points (global indices) are
    tile_points[tile_point_offsets[t]:tile_point_offsets[t + 1]], and point i's place in
    its tile's list is point_place[i]; its interior constraints of tiled run r are slots
    slice_first[t, r] .. + slice_count[t, r]."""

    run_begin: int
    run_end: int
    order: np.ndarray
    boundary_counts: np.ndarray
    tile_point_offsets: np.ndarray
    tile_points: np.ndarray
    slice_first: np.ndarray  # (tiles, runs)
    slice_count: np.ndarray  # (tiles, runs)
    point_place: np.ndarray  # (points,)

    @property
    def tile_count(self) -> int:
        return len(self.tile_point_offsets) - 1

    @property
    def interior_count(self) -> int:
        return int(self.slice_count.sum())


def tileable_runs(runs: list, constraint_kind: np.ndarray) -> tuple[int, int]:
    """The trailing runs whose constraints are all stretch or bending with stored lengths
    (the mesh's own colours, which come after the long-range levels, coarse to fine, and
    which this order may mix freely): (first run, end run), empty when there are none."""
    end = begin = len(runs)
    while begin > 0:
        run = runs[begin - 1]
        kinds = constraint_kind[run.start:run.start + run.count]
        if run.length_start < 0 or not np.isin(kinds, (STRETCH, BEND)).all():
            break
        begin -= 1
    return begin, end


def point_tiles(positions: np.ndarray, cloths: list[ClothRange], tile_points: int = TILE_POINTS) -> np.ndarray:
    """Each point's tile: consecutive runs of ``tile_points`` points along each cloth's
    Z-order curve of ``positions`` [m] (``model.morton_order``), cloth after cloth."""
    order = morton_order(positions, cloths)
    tile = np.empty(len(positions), dtype=np.int64)
    tile[order] = np.arange(len(positions)) // tile_points
    return tile


def plan_tiles(runs: list, constraint_points: np.ndarray, point_tile: np.ndarray, run_begin: int,
               run_end: int) -> TilePlan:
    """The ``TilePlan`` of runs [run_begin, run_end) for points in tiles ``point_tile``
    (``point_tiles``); ``constraint_points`` (m, 2) in the runs' storage order."""
    tile_count = int(point_tile.max()) + 1 if len(point_tile) else 0
    order = np.arange(len(constraint_points), dtype=np.int64)
    tiled = runs[run_begin:run_end]
    boundary_counts = np.zeros(len(tiled), dtype=np.int64)
    slice_first = np.zeros((tile_count, len(tiled)), dtype=np.int64)
    slice_count = np.zeros((tile_count, len(tiled)), dtype=np.int64)
    for r, run in enumerate(tiled):
        members = np.arange(run.start, run.start + run.count)
        tile_i = point_tile[constraint_points[members, 0]]
        tile_j = point_tile[constraint_points[members, 1]]
        # Boundary constraints first (key -1), then the interior ones tile by tile.
        key = np.where(tile_i == tile_j, tile_i, -1)
        arranged = np.argsort(key, kind="stable")
        order[members] = members[arranged]
        boundary_counts[r] = int((key < 0).sum())
        counts = np.bincount(key[key >= 0], minlength=tile_count)
        slice_count[:, r] = counts
        slice_first[:, r] = run.start + boundary_counts[r] + np.concatenate([[0], np.cumsum(counts)[:-1]])
    point_order = np.argsort(point_tile, kind="stable")
    tile_point_offsets = np.concatenate([[0], np.cumsum(np.bincount(point_tile, minlength=tile_count))])
    place = np.empty(len(point_tile), dtype=np.int64)
    place[point_order] = np.arange(len(point_tile)) - tile_point_offsets[point_tile[point_order]]
    return TilePlan(run_begin, run_end, order, boundary_counts, tile_point_offsets, point_order, slice_first,
                    slice_count, place.astype(np.int32))


def plan_mesh_tiles(runs: list, constraint_points: np.ndarray, constraint_kind: np.ndarray, positions: np.ndarray,
                    cloths: list[ClothRange]) -> TilePlan | None:
    """The ``TilePlan`` of a solver's ``tileable_runs`` in tiles of TILE_POINTS points
    (``point_tiles`` of ``positions`` [m]); None where there are none."""
    begin, end = tileable_runs(runs, constraint_kind)
    if end <= begin:
        return None
    return plan_tiles(runs, constraint_points, point_tiles(positions, cloths), begin, end)
