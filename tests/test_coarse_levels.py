"""Coarse stretch limits for unpinned cloth: which chords lie on the rest surface,
the pairs of each level, and what they do to a drape."""

from dataclasses import replace
from unittest import mock

import numpy as np
import pytest

from usdcloth import coarse_levels, model as model_module
from usdcloth.bench import build_scene
from usdcloth.coarse_levels import (chords_on_surface, covers_its_convex_hull, free_long_range_pairs,
                                    prolongation_tables, representatives)
from usdcloth.metrics import MetricsProbe
from usdcloth.model import ANCHORED, LONG_RANGE, build_model
from usdcloth.polygons import triangulate
from usdcloth.reference import ReferenceSolver
from usdcloth.shapes import quad_grid
from usdcloth.solver import Solver


def unit_grid(n):
    """n x n points over the unit square in z = 0, point r * n + c at (c, r) / (n - 1)."""
    points, counts, indices = quad_grid(n, n, 1.0, 1.0)
    points = points - points.min(axis=0)
    return points, triangulate(counts, indices)


def without_triangles(points, triangles, drop):
    """The mesh minus the triangles whose centroid satisfies ``drop(centroid)``."""
    centroid = points[triangles].mean(axis=1)
    return triangles[~np.array([drop(c) for c in centroid])]


def l_shape(n=11):
    points, triangles = unit_grid(n)
    return points, without_triangles(points, triangles, lambda c: c[0] > 0.5 and c[1] > 0.5)


def slit(n=11):
    """A cut from the bottom edge to the middle along x = 0.5: the triangles right of it
    use copies of the points on it."""
    points, triangles = unit_grid(n)
    on_cut = np.flatnonzero((np.abs(points[:, 0] - 0.5) < 1e-9) & (points[:, 1] < 0.5 + 1e-9))
    copies = len(points) + np.arange(len(on_cut))
    remap = np.arange(len(points))
    remap[on_cut] = copies
    right_below = points[triangles].mean(axis=1)
    right_below = (right_below[:, 0] > 0.5) & (right_below[:, 1] < 0.5)
    triangles = triangles.copy()
    triangles[right_below] = remap[triangles[right_below]]
    return np.concatenate([points, points[on_cut]]), triangles


def rolled(points, radius):
    """The flat grid rolled onto a cylinder of ``radius`` about the y axis (an isometry)."""
    angle = points[:, 0] / radius
    return np.stack([radius * np.sin(angle), points[:, 1], radius * (1.0 - np.cos(angle))], axis=1)


def test_a_flat_convex_sheet_covers_its_hull_and_holes_notches_slits_and_curves_do_not():
    points, triangles = unit_grid(11)
    assert covers_its_convex_hull(points, triangles)
    assert covers_its_convex_hull(points @ np.array([[0.6, 0.0, 0.8], [0.0, 1.0, 0.0], [-0.8, 0.0, 0.6]]),
                                  triangles)  # any plane
    hole = without_triangles(points, triangles, lambda c: abs(c[0] - 0.5) < 0.15 and abs(c[1] - 0.5) < 0.15)
    assert not covers_its_convex_hull(points, hole)
    assert not covers_its_convex_hull(*l_shape())
    assert not covers_its_convex_hull(*slit())
    assert not covers_its_convex_hull(rolled(points, 1.0), triangles)


def rest_mesh_chords(points, triangles, pairs, step=0.05):
    return chords_on_surface(*coarse_levels._rest_mesh(points, triangles), np.array(pairs), step)


def test_a_chord_across_a_notch_or_a_slit_is_off_the_surface():
    points, triangles = l_shape()
    corner, top_left, bottom_right = 0, 110, 10  # (0, 0), (0, 1), (1, 0)
    centre_top, centre_right = 115, 65  # (0.5, 1), (1, 0.5): the notch lies between them
    assert rest_mesh_chords(points, triangles, [(corner, top_left), (corner, bottom_right), (top_left, 60)]).all()
    assert not rest_mesh_chords(points, triangles, [(centre_top, centre_right)]).any()
    points, triangles = slit()
    left_of_cut, right_of_cut, above_cut = 4, 6, 93  # (0.4, 0), (0.6, 0), (0.5, 0.8)
    assert not rest_mesh_chords(points, triangles, [(left_of_cut, right_of_cut)]).any()
    assert rest_mesh_chords(points, triangles, [(left_of_cut, above_cut), (right_of_cut, above_cut)]).all()


def test_on_a_curved_sheet_short_chords_stay_on_it_and_long_ones_leave_it():
    # Radius 1: a chord spanning 0.05 rad dips 0.31 mm (0.6% of its length) below the
    # surface; one spanning 0.2 rad dips 5 mm (2.5%).
    flat, triangles = unit_grid(21)
    points = rolled(flat, 1.0)
    near, far = (0, 1), (0, 4)  # 0.05 and 0.2 along the rolled direction
    assert rest_mesh_chords(points, triangles, [near], step=0.025).all()
    assert not rest_mesh_chords(points, triangles, [far], step=0.025).any()


def test_each_level_joins_a_lattice_of_representatives_with_their_rest_distances():
    # 16 x 16 points: cubes of 2, 4, 8 edges hold 8 x 8, 4 x 4, 2 x 2 representatives;
    # an m x m lattice has 2 m (m - 1) side and 2 (m - 1)^2 diagonal neighbours.
    points, triangles = unit_grid(16)
    pairs, lengths, levels = free_long_range_pairs(points, triangles, 1.0 / 15.0)
    for level, m in ((1, 8), (2, 4), (3, 2)):
        assert (levels == level).sum() == 2 * m * (m - 1) + 2 * (m - 1) ** 2
    assert set(levels.tolist()) == {1, 2, 3}
    np.testing.assert_allclose(lengths, np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1))


def test_no_coarse_limit_holds_back_a_sheet_that_bends_without_stretching():
    # Rolling a flat sheet onto a cylinder keeps every geodesic length, so every
    # pair's distance may only shrink: none of the unilateral constraints acts.
    points, triangles = unit_grid(32)
    pairs, lengths, _ = free_long_range_pairs(points, triangles, 1.0 / 31.0)
    bent = rolled(points, 0.3)
    distance = np.linalg.norm(bent[pairs[:, 0]] - bent[pairs[:, 1]], axis=1)
    assert (distance <= lengths + 1e-12).all()
    assert (distance < lengths - 1e-3).any()  # the long ones across the roll are slack


def test_pairs_on_an_l_shaped_sheet_never_cut_across_the_notch():
    points, triangles = l_shape(21)
    pairs, lengths, _ = free_long_range_pairs(points, triangles, 0.05)
    assert len(pairs)
    t = np.linspace(0.0, 1.0, 50)[:, None, None]
    along = points[pairs[:, 0]][None] + t * (points[pairs[:, 1]] - points[pairs[:, 0]])[None]
    inside_notch = (along[..., 0] > 0.5 + 1e-6) & (along[..., 1] > 0.5 + 1e-6)
    assert not inside_notch.any()


def test_only_a_cloth_held_by_nothing_gets_coarse_limits_as_compliant_as_the_edges_they_span():
    scene = build_scene("sphere", 16, 0, 10, 1)
    cloth = scene.cloths[0]
    cloth.stretch_compliance = 1e-4
    model = build_model(scene)
    coarse = model.constraint_kind == LONG_RANGE
    assert coarse.sum() == 258  # 210 + 42 + 6 on the 16 x 16 grid
    # Level k spans 2^k edges (2^k sqrt 2 on a diagonal): 2^k times an edge's compliance.
    span = model.constraint_rest_length[coarse] * 15.0
    level = np.round(np.log2(model.constraint_compliance[coarse] / 1e-4))
    assert set(level.tolist()) == {1.0, 2.0, 3.0}
    assert ((span >= 2.0 ** level - 1e-9) & (span <= 2.0 ** level * np.sqrt(2.0) + 1e-9)).all()
    # A pinned (or attached) cloth gets the long-range attachments of its shortest-path
    # tree to the pins instead: the coarse levels are never built for it.
    cloth.pinned_points = np.array([0], dtype=np.int32)
    with mock.patch.object(model_module, "free_long_range_pairs", side_effect=AssertionError("built")):
        pinned = build_model(scene)
    assert (pinned.constraint_kind == ANCHORED).sum() > 0 and not (pinned.constraint_kind == LONG_RANGE).any()


def test_coarse_limits_more_than_halve_the_stretch_of_a_cloth_draped_on_a_sphere():
    def drape(scene):
        solver = Solver(build_model(scene), frame_dt=1 / 24, substeps=10, device="cpu")
        probe = MetricsProbe(solver)
        for frame in range(36):
            solver.step_frame()
        return probe.measure(36)

    scene = build_scene("sphere", 32, 0, 10, 1)
    with_levels = drape(scene)
    none = (np.zeros((0, 2), dtype=np.int32), np.zeros(0), np.zeros(0, dtype=np.int64))
    with mock.patch.object(model_module, "free_long_range_pairs", lambda *args: none):
        without = drape(scene)
    # Measured at 1.5 s: max 11.8% against 31.6%, mean 0.71% against 1.98%.
    assert with_levels.strain_max < 0.6 * without.strain_max
    assert with_levels.strain_mean < 0.5 * without.strain_mean


def test_each_level_carries_its_moves_to_the_next_levels_representatives_exactly_for_an_affine_move():
    # On a 33 x 33 grid the cube centres of every level are grid points, so each level's
    # representatives sit on them (but for the last row and column's cubes, which hold one
    # line of points); trilinear weights then carry an affine displacement u(X) = A X + b
    # exactly to every target whose corners are such cubes, and a displacement that is the
    # same everywhere to every target (they sum to 1).
    points, _ = unit_grid(33)
    edge = 1.0 / 32
    tables = prolongation_tables(points, edge, 4)
    assert [table[0] for table in tables] == [4, 3, 2, 1]
    affine = np.array([[0.3, -0.2, 0.0], [0.1, 0.5, 0.0], [0.2, 0.4, 0.0]])

    def displacement(x):
        return x @ affine.T + np.array([0.01, -0.02, 0.03])

    exact_count = target_count = 0
    for level, targets, starts, corners, weights in tables:
        held = representatives(points, edge * 2.0 ** level)[0]
        below = representatives(points, edge * 2.0 ** (level - 1))[0] if level > 1 else np.arange(len(points))
        assert set(targets.tolist()) == set(below.tolist()) - set(held.tolist())
        assert set(corners.tolist()) <= set(held.tolist()) and (weights > 0).all()
        owner = np.repeat(np.arange(len(targets)), np.diff(starts))
        np.testing.assert_allclose(np.bincount(owner, weights), 1.0, atol=1e-12)
        carried = np.zeros((len(targets), 3))
        np.add.at(carried, owner, weights[:, None] * displacement(points[corners]))
        # Inside [s/2, 1 - s/2) the cubes around a target are whole ones, centred on their representatives.
        spacing = edge * 2.0 ** level
        inside = points[targets][:, :2]
        exact = np.all((inside >= 0.5 * spacing - 1e-12) & (inside < 1.0 - 0.5 * spacing - 1e-12), axis=1)
        assert exact.any()
        exact_count, target_count = exact_count + exact.sum(), target_count + len(targets)
        np.testing.assert_allclose(carried[exact], displacement(points[targets[exact]]), atol=1e-12)
    assert exact_count > 0.5 * target_count


def free_sheet_flying_apart(size=24):
    """The sphere drape's cloth without the sphere, every point moving away from the centre
    at 3 m/s per metre: the coarse limits and their prolongation have stretch to take out."""
    scene = build_scene("sphere", size, 0, 10, 1)
    cloth = scene.cloths[0]
    centre = cloth.points.mean(axis=0)
    cloth = replace(cloth, velocities=3.0 * (cloth.points - centre))
    return replace(scene, cloths=[cloth], colliders=[])


@pytest.mark.parametrize("iterations", [1, 2])  # 1 reads the predicted positions, 2 copies each pass's start
def test_the_solver_carries_coarse_levels_down_as_the_float64_reference_does(iterations):
    model = build_model(free_sheet_flying_apart())
    assert model.prolongation is not None and model.prolongation.level_count == 4
    positions = {}
    for prolong in (True, False):
        solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=iterations, device="cpu",
                        prolong_coarse_levels=prolong)
        assert solver._copies_pass_start == (prolong and iterations > 1)
        for _ in range(6):
            solver.step_frame()
        positions[prolong] = solver.positions()
    reference = ReferenceSolver(model, frame_dt=1 / 24, substeps=10, iterations=iterations)
    for _ in range(6):
        reference.step_frame()
    expected = reference.positions()
    np.testing.assert_allclose(positions[True], expected, atol=1e-5)
    # The prolongation is what makes it agree: without it the points end centimetres away.
    assert np.abs(positions[False] - expected).max() > 1e-2


def test_carrying_coarse_levels_down_more_than_halves_a_drapes_mean_strain():
    def drape(prolong):
        solver = Solver(build_model(build_scene("sphere", 32, 0, 10, 1)), frame_dt=1 / 24, substeps=10,
                        device="cpu", prolong_coarse_levels=prolong)
        probe = MetricsProbe(solver)
        for frame in range(36):
            solver.step_frame()
        return probe.measure(36)

    carried, representatives_only = drape(True), drape(False)
    # Measured at 1.5 s (32^2, 10 x 1): mean 0.30% against 0.69%; the max, in a few edges on
    # the sphere's side, 15.6% against 12.1% (ACCURACY.md).
    assert carried.strain_mean < 0.5 * representatives_only.strain_mean


def test_the_scene_can_turn_the_prolongation_off_as_the_solver_can():
    # cloth:coarseProlongation false builds no prolongation: the run is the solver's with
    # prolong_coarse_levels off, bit for bit.
    scene = free_sheet_flying_apart(16)
    off = replace(scene, settings=replace(scene.settings, coarse_prolongation=False))
    model, model_off = build_model(scene), build_model(off)
    assert model.prolongation is not None and model_off.prolongation is None
    solvers = [Solver(model, frame_dt=1 / 24, device="cpu", prolong_coarse_levels=False),
               Solver(model_off, frame_dt=1 / 24, device="cpu")]
    for _ in range(4):
        for solver in solvers:
            solver.step_frame()
    assert np.array_equal(solvers[0].positions(), solvers[1].positions())


def test_a_pinned_cloth_beside_a_drape_moves_alike_in_one_block_fused_runs_and_a_launch_a_colour():
    # The pinned grid's anchored levels and the drape's coarse levels share colours (level
    # k of each), and only the drape's are carried down: one block (the passes' starts in
    # its shared memory, below the anchor distances) and fused runs agree with a launch a
    # colour bit for bit.
    hanging, drape = build_scene("hanging", 12, 0, 10, 1), build_scene("sphere", 20, 0, 10, 1)
    grid = replace(hanging.cloths[0], path="/Grid", points=hanging.cloths[0].points + [2.0, 0.0, 0.0])
    scene = replace(drape, cloths=[grid, drape.cloths[0]])
    model = build_model(scene)
    assert model.prolongation is not None and (model.constraint_kind == ANCHORED).any()
    assert model.particle_inv_mass[model.prolongation.point].min() > 0  # no pinned point is carried
    positions = []
    for one_block, fuse in ((False, False), (True, None), (False, True)):
        solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", one_block=one_block, fuse_small_runs=fuse)
        assert solver.one_block == one_block and bool(solver.small_run_groups) == bool(fuse)
        for _ in range(8):
            solver.step_frame()
        positions.append(solver.positions())
    assert np.abs(positions[0] - model.particle_position).max() > 0.05
    assert np.array_equal(positions[0], positions[1]) and np.array_equal(positions[0], positions[2])
