"""The mesh's colours in tiles (usdcloth/tiles.py, kernels/one_block.solve_runs_in_tiles)."""

from dataclasses import replace

import numpy as np
import pytest

from usdcloth.bench import build_scene
from usdcloth.model import BEND, STRETCH, build_model
from usdcloth.launch_plan import launch_plan, solver_runs
from usdcloth.solver import Solver
from usdcloth.tiles import TILE_POINTS, plan_tiles, point_tiles, tileable_runs


def run(model, frames, **options):
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", one_block=False, **options)
    for _ in range(frames):
        solver.step_frame()
    return solver


@pytest.fixture(scope="module")
def grid():
    return build_model(build_scene("hanging", 48, 0, 10, 1))  # 2,304 points: 3 tiles


def test_a_tile_plan_splits_each_mesh_run_into_boundary_then_interior_constraints_by_tile(grid):
    runs, _, _ = solver_runs(grid, "gaussSeidel", lambdas=False)
    begin, end = tileable_runs(runs, grid.constraint_kind)
    assert end == len(runs) and end - begin == 12  # 6 stretch, then 6 bending colours, after the levels
    assert all(np.isin(grid.constraint_kind[r.start:r.start + r.count], (STRETCH, BEND)).all() for r in runs[begin:])
    assert grid.constraint_kind[runs[begin - 1].start] not in (STRETCH, BEND)
    tile = point_tiles(grid.particle_position, grid.cloths)
    assert np.bincount(tile).max() == TILE_POINTS and tile.max() == 2
    plan = plan_tiles(runs, grid.constraint_points, tile, begin, end)
    # Every point sits in exactly one tile, its place there as local_pairs say.
    assert np.array_equal(np.sort(plan.tile_points), np.arange(grid.particle_count))
    assert np.array_equal(tile[plan.tile_points], np.repeat(np.arange(3), np.diff(plan.tile_point_offsets)))
    points = grid.constraint_points[plan.order]
    for r, run in enumerate(runs[begin:end]):
        members = np.arange(run.start, run.start + run.count)
        assert np.array_equal(np.sort(plan.order[members]), members)  # reordered inside the run only
        boundary = points[run.start:run.start + plan.boundary_counts[r]]
        assert (tile[boundary[:, 0]] != tile[boundary[:, 1]]).all()
        for t in range(plan.tile_count):
            slots = np.arange(plan.slice_first[t, r], plan.slice_first[t, r] + plan.slice_count[t, r])
            assert (tile[points[slots]] == t).all()
            local = plan.point_place[points[slots]]
            assert np.array_equal(plan.tile_points[plan.tile_point_offsets[t] + local], points[slots])
            assert local.max() < TILE_POINTS
        assert plan.boundary_counts[r] + plan.slice_count[:, r].sum() == run.count
    assert np.array_equal(plan.order[:runs[begin].start], np.arange(runs[begin].start))
    assert 0.85 < plan.interior_count / sum(r.count for r in runs[begin:end]) < 1.0


def interior_then_boundary(model, plan, runs):
    """The model with each tiled colour split in two, every colour's interior constraints
    first and the boundary ones after all of them: the order the tiles solve them in."""
    order = plan.order
    span = runs[plan.run_begin:plan.run_end]
    interiors = [np.arange(r.start + b, r.start + r.count) for r, b in zip(span, plan.boundary_counts)]
    boundaries = [np.arange(r.start, r.start + b) for r, b in zip(span, plan.boundary_counts)]
    head = np.arange(span[0].start)
    arranged = order[np.concatenate([head] + interiors + boundaries)]
    offsets = list(model.colour_offsets[:np.searchsorted(model.colour_offsets, span[0].start) + 1])
    for part in interiors + boundaries:
        offsets.append(offsets[-1] + len(part))
    return replace(model, constraint_points=model.constraint_points[arranged],
                   constraint_rest_length=model.constraint_rest_length[arranged],
                   constraint_compliance=model.constraint_compliance[arranged],
                   constraint_kind=model.constraint_kind[arranged], colour_offsets=np.array(offsets))


def two_grids():
    """Two 30^2 grids side by side (1,800 points): the first tile holds all of one and part of the other."""
    scene = build_scene("hanging", 30, 0, 10, 1)
    second = replace(scene.cloths[0], path="/Cloth2", points=scene.cloths[0].points + [2.0, 0.0, 0.0])
    return build_model(replace(scene, cloths=[scene.cloths[0], second]))


@pytest.mark.parametrize("cloths, iterations", [("one", 1), ("one", 2), ("two", 1)])
def test_tiles_solve_each_colour_inside_the_tiles_then_across_them(grid, cloths, iterations):
    # The tiled solve is Gauss-Seidel in another order: bit for bit the per-colour solve of
    # a model whose tiled colours are cut into interior and boundary parts, interior ones
    # first (iterated, with the bending colours' lambdas, at 2 iterations; and with a tile
    # across two cloth prims).
    model = grid if cloths == "one" else two_grids()
    tiled = run(model, 6, iterations=iterations, tile_mesh_runs=True, fuse_small_runs=False, record_lambdas=True)
    assert tiled.tiles is not None and tiled.tiles.tile_count == (3 if cloths == "one" else 2)
    reference = run(interior_then_boundary(model, tiled.tiles, tiled.constraint_runs), 6, iterations=iterations,
                    fuse_small_runs=False)
    assert np.abs(tiled.positions() - model.particle_position).max() > 0.05  # [m] the grid swung
    assert np.array_equal(tiled.positions(), reference.positions())
    # Against a launch a colour (the usual order), only the order differs: the same swing.
    plain = run(model, 6, iterations=iterations, fuse_small_runs=False)
    assert 0.0 < np.abs(tiled.positions() - plain.positions()).max() < 0.01


def test_tiled_boundary_runs_fuse_on_their_side_of_the_tiles_only():
    # The sphere drape's coarse levels and the tiled colours' small boundary parts are both
    # fused, in groups that never straddle the tiles' launch: the same positions as
    # unfused, and the metrics' residual still sees every constraint.
    from usdcloth.metrics import MetricsProbe

    drape = build_model(build_scene("sphere", 40, 0, 10, 1))
    fused = run(drape, 8, tile_mesh_runs=True, fuse_small_runs=True, record_lambdas=True)
    unfused = run(drape, 8, tile_mesh_runs=True, fuse_small_runs=False, record_lambdas=True)
    begin = fused.tiles.run_begin
    assert any(b <= begin for _, b in fused.small_run_groups) and any(a >= begin for a, _ in fused.small_run_groups)
    assert all(b <= begin or a >= begin for a, b in fused.small_run_groups)
    assert np.array_equal(fused.positions(), unfused.positions())
    assert sum(run.count for run in fused.constraint_runs) == drape.constraint_count
    assert MetricsProbe(fused).measure(8).residual_rms == pytest.approx(MetricsProbe(unfused).measure(8).residual_rms)


def test_launch_plan_tiles_only_when_asked(grid):
    runs, _, _ = solver_runs(grid, "gaussSeidel", lambdas=False)
    assert launch_plan(grid, runs, "gaussSeidel", is_cuda=True, one_block=False).tiles is None
    assert launch_plan(grid, runs, "gaussSeidel", is_cuda=True, tile_mesh_runs=True).tiles is None  # one block there
    plan = launch_plan(grid, runs, "gaussSeidel", is_cuda=True, one_block=False, tile_mesh_runs=True)
    assert plan.tiles is not None and len(plan.runs) == len(runs)
    assert [r.count for r in plan.runs[plan.tiles.run_begin:]] == plan.tiles.boundary_counts.tolist()
    assert launch_plan(grid, runs, "jacobi", is_cuda=True, tile_mesh_runs=True).tiles is None

