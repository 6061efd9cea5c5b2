"""Model building: masses, constraints and their colouring."""

import dataclasses

import numpy as np
import pytest

from usdcloth.colouring import colour_constraints, colour_in_groups, colour_offsets
from usdcloth.shapes import quad_grid
from usdcloth.model import (ANCHORED, BEND, STRETCH, TETHER, build_model, cross_rows, dihedral_angles, direction_classes,
                            distinct_row_ids, edge_wings, edges_and_hinges, hinge_chords, is_unilateral, movable_points_only,
                            nearest_pins, point_distances, tethers, vertex_masses)
from usdcloth.polygons import triangulate
from usdcloth.scene import ClothMesh, Scene, SolverSettings, StageInfo


def grid_triangles(columns, rows):
    _, counts, indices = quad_grid(columns, rows, 1.0, 1.0)
    return triangulate(counts, indices)


def grid_scene(columns=9, rows=7, width=2.0, height=1.5, density=0.2, pinned=(0,)):
    """A grid from (0, 0) to (width, height); point 0 is the corner at the origin."""
    points = quad_grid(columns, rows, width, height)[0] + [width / 2, height / 2, 0.0]
    cloth = ClothMesh(path="/Cloth", points=points, velocities=np.zeros_like(points),
                      triangles=grid_triangles(columns, rows), pinned_points=np.array(pinned, dtype=np.int32),
                      density=density, stretch_compliance=1e-6, bend_compliance=0.5, damping=0.0,
                      thickness=0.005, friction=0.5)
    return Scene(stage=StageInfo("mem.usda", 1.0, "Y", 24.0, (1, 10)), settings=SolverSettings(),
                 cloths=[cloth], colliders=[])


def test_total_mass_is_density_times_area():
    scene = grid_scene(density=0.2, width=2.0, height=1.5)
    model = build_model(scene)
    assert model.particle_mass.sum() == pytest.approx(0.2 * 2.0 * 1.5, rel=1e-12)


def test_vertex_masses_are_summed_then_inverted():
    # Two triangles sharing an edge: the shared vertices get a third of both areas.
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    triangles = np.array([[0, 1, 2], [1, 3, 2]])
    masses = vertex_masses(points, triangles, density=3.0)
    assert masses.tolist() == pytest.approx([0.5, 1.0, 1.0, 0.5])


def test_pinned_points_have_zero_inverse_mass_and_others_one_over_mass():
    model = build_model(grid_scene(pinned=(0, 8)))
    assert model.particle_inv_mass[[0, 8]].tolist() == [0.0, 0.0]
    free = np.ones(model.particle_count, dtype=bool)
    free[[0, 8]] = False
    np.testing.assert_allclose(model.particle_inv_mass[free], 1.0 / model.particle_mass[free])


def test_grid_edges_and_bends_counts():
    columns, rows = 5, 4
    edges, hinges = edges_and_hinges(grid_triangles(columns, rows))
    bends = hinges[:, 2:]
    quads = (columns - 1) * (rows - 1)
    # Each quad adds a diagonal; boundary edges are shared by one triangle only.
    assert len(edges) == rows * (columns - 1) + columns * (rows - 1) + quads
    boundary = 2 * (columns - 1) + 2 * (rows - 1)
    assert len(bends) == len(edges) - boundary
    assert len({tuple(e) for e in edges.tolist()}) == len(edges)


def test_rest_lengths_come_from_the_input_mesh():
    model = build_model(grid_scene(columns=5, rows=5, width=1.0, height=1.0))
    positions = model.particle_position
    lengths = np.linalg.norm(positions[model.constraint_points[:, 0]] - positions[model.constraint_points[:, 1]],
                             axis=1)
    mesh = ~is_unilateral(model.constraint_kind)
    np.testing.assert_allclose(model.constraint_rest_length[mesh], lengths[mesh])
    # A long-range attachment's length is the path along the mesh: never shorter than straight.
    assert (model.constraint_rest_length[~mesh] >= lengths[~mesh] - 1e-12).all() and (~mesh).any()
    stretch_edges, rest = model.stretch_constraints()
    assert set(np.round(rest, 9)) == {0.25, round(0.25 * np.sqrt(2), 9)}
    assert (model.constraint_kind == BEND).sum() > 0 and (model.constraint_kind == STRETCH).sum() == len(rest)


@pytest.mark.parametrize("colour_by_direction", ["anchored", "all", "none"])
@pytest.mark.parametrize("pinned", [(), tuple(range(20))])
def test_colouring_never_puts_two_constraints_on_one_moving_point_in_a_pass(pinned, colour_by_direction):
    model = build_model(grid_scene(columns=20, rows=15, pinned=pinned), colour_by_direction=colour_by_direction)
    moving = model.particle_inv_mass > 0
    for start, end in zip(model.colour_offsets[:-1], model.colour_offsets[1:]):
        points = model.constraint_points[start:end].ravel()
        points = points[moving[points]]
        assert len(np.unique(points)) == len(points)
        assert len(np.unique(model.constraint_compliance[start:end])) == 1  # one compliance a colour


def test_attachments_sharing_only_a_pin_share_a_colour():
    # A 20-point column under one pin: each point from the third down is tethered to the pin
    # at its level, 18 tethers on one point that never moves; one colour may hold them
    # all, so the colours do not grow with the pin's count of tethers.
    model = build_model(grid_scene(columns=2, rows=20, width=0.1, height=2.0, pinned=(0, 1)))
    to_pin = model.constraint_kind == TETHER
    assert (model.particle_inv_mass[model.constraint_points[to_pin, 1]] == 0).all()
    colour = np.repeat(np.arange(model.colour_count), np.diff(model.colour_offsets))
    per_colour = np.bincount(colour[to_pin])
    assert to_pin.sum() >= 36 and per_colour.max() >= 8
    assert len(np.unique(colour[to_pin | (model.constraint_kind == ANCHORED)])) <= 12


def test_edge_wings_give_each_edge_the_points_opposite_it():
    # Two triangles on the diagonal 0-2 of a square: the diagonal has both opposite points,
    # each of the four sides one (and -1), in edges_and_hinges' order; on a 6 x 6 grid every
    # interior edge's wings are its hinge's.
    wings = edge_wings(np.array([[0, 1, 2], [0, 2, 3]]))
    assert wings.tolist() == [[0, 1, 2, -1], [0, 2, 1, 3], [0, 3, 2, -1], [1, 2, 0, -1], [2, 3, 0, -1]]
    triangles = grid_triangles(6, 6)
    wings = edge_wings(triangles)
    edges, hinges = edges_and_hinges(triangles)
    assert (wings[:, :2] == edges).all()
    interior = wings[wings[:, 3] >= 0]
    assert (np.sort(interior[:, 2:], axis=1) == np.sort(hinges[:, 2:], axis=1)).all()
    assert ((wings[:, 3] < 0).sum() == 4 * 5)  # the border's edges


def test_colouring_is_balanced_and_near_the_degree_bound():
    triangles = grid_triangles(40, 40)
    edges, hinges = edges_and_hinges(triangles)
    constraints = np.concatenate([edges, hinges[:, 2:]])
    colours = colour_constraints(constraints)
    sizes = np.bincount(colours)
    degree = np.bincount(constraints.ravel()).max()
    assert degree <= len(sizes) <= degree + 2  # greedy needs at least the max point degree
    assert sizes.max() / sizes.min() <= 1.25
    order, offsets = colour_offsets(colours)
    assert (np.diff(colours[order]) >= 0).all() and offsets[-1] == len(constraints)


def test_a_grid_coloured_by_direction_keeps_its_colour_count_and_one_direction_a_colour():
    # Row-major 20 x 15 grid: stretch offsets 1 (across), 20 (down), 21 or 19 (the diagonal);
    # each direction's pairs form chains, two colours each, as many as the mixed colouring's.
    scene = grid_scene(columns=20, rows=15, pinned=tuple(range(20)))
    mixed, by_direction = build_model(scene, colour_by_direction="none"), build_model(scene)
    assert by_direction.colour_count == mixed.colour_count
    # (Valid colours by direction too: test_colouring_never_puts_two_constraints_on_one_moving_point_in_a_pass.)
    for start, end in zip(by_direction.colour_offsets[:-1], by_direction.colour_offsets[1:]):
        pairs = by_direction.constraint_points[start:end]
        if by_direction.constraint_kind[start] in (STRETCH, BEND):
            assert len(np.unique(np.abs(pairs[:, 1] - pairs[:, 0]))) == 1  # one direction
    # The same constraints, only regrouped.
    key = lambda m: sorted(map(tuple, np.sort(m.constraint_points, axis=1).tolist()))
    assert key(mixed) == key(by_direction)
    assert by_direction.cloths_by_direction == ("/Cloth",) and mixed.cloths_by_direction == ()


def test_direction_classes_leave_an_unstructured_mesh_alone():
    triangles = grid_triangles(12, 12)
    edges, hinges = edges_and_hinges(triangles)
    assert set(direction_classes(edges)) == {1, 2, 3}  # across, down, the diagonal
    assert 0 not in direction_classes(hinges[:, 2:])
    shuffled = np.random.default_rng(3).permutation(144)[triangles]  # the same mesh, numbered at random
    edges, hinges = edges_and_hinges(shuffled)
    assert not direction_classes(edges).any() and not direction_classes(hinges[:, 2:]).any()
    # A pinned cloth so numbered keeps the mixed colouring, the very same.
    scene = grid_scene(columns=12, rows=12, pinned=tuple(range(12)))
    cloth = scene.cloths[0]
    order = np.random.default_rng(3).permutation(144)  # new index of each point
    points = np.empty_like(cloth.points)
    points[order] = cloth.points
    scene.cloths[0] = dataclasses.replace(cloth, points=points, velocities=np.zeros_like(points),
                                          triangles=order[cloth.triangles].astype(np.int32),
                                          pinned_points=order[cloth.pinned_points].astype(np.int32))
    model = build_model(scene, colour_by_direction="all")
    assert model.cloths_by_direction == ()
    assert np.array_equal(model.constraint_points, build_model(scene, colour_by_direction="none").constraint_points)


def test_only_anchored_cloth_is_coloured_by_direction_by_default():
    free = grid_scene(columns=20, rows=15, pinned=())
    assert np.array_equal(build_model(free).constraint_points,
                          build_model(free, colour_by_direction="none").constraint_points)
    assert build_model(free).cloths_by_direction == ()
    assert not np.array_equal(build_model(free).constraint_points,
                              build_model(free, colour_by_direction="all").constraint_points)
    with pytest.raises(ValueError, match="colour_by_direction"):
        build_model(free, colour_by_direction="yes")


def test_distinct_row_ids_rank_rows_as_numpy_unique_does():
    # Mixed columns as build_model's groups have them: negative levels, flags, compliances, classes.
    rng = np.random.default_rng(7)
    count = 5000
    columns = [-rng.integers(0, 6, count), rng.random(count) < 0.3, rng.random(count) < 0.5,
               rng.choice([0.0, 1e-6, 2e-6, 0.5], count), rng.integers(0, 9, count)]
    expected = np.unique(np.column_stack(columns), axis=0, return_inverse=True)[1].reshape(-1)
    np.testing.assert_array_equal(distinct_row_ids(columns), expected)
    # Narrow and unsigned integer columns are added into the int64 key as they are.
    narrow = [rng.integers(-100, 100, count).astype(np.int8), rng.integers(0, 70000, count).astype(np.uint32),
              rng.integers(2 ** 40, 2 ** 40 + 3, count).astype(np.uint64), rng.random(count) < 0.5]
    expected = np.unique(np.column_stack([c.astype(np.int64) for c in narrow]), axis=0,
                         return_inverse=True)[1].reshape(-1)
    np.testing.assert_array_equal(distinct_row_ids(narrow), expected)


def test_ranks_among_distinct_values_are_numpy_uniques_on_each_path():
    # Bounded integers (marked present), long runs of equals (compliances by kind), and the rest.
    from usdcloth.model import ranks_among_distinct

    rng = np.random.default_rng(11)
    bounded = rng.integers(0, 50, 4000) * 3
    runs = np.repeat(rng.choice([0.0, 1e-6, 2e-6, 0.5, np.nan], 40), rng.integers(50, 150, 40))
    scattered = rng.random(3000)
    for values, bound in ((bounded, 150), (runs, None), (scattered, None), (bounded, None), (np.zeros(1), None)):
        distinct, expected = np.unique(values, return_inverse=True)
        ranks, count = ranks_among_distinct(values, bound)
        np.testing.assert_array_equal(ranks, expected.reshape(-1))
        assert count == len(distinct)


def test_stable_argsort_of_small_integers_is_numpys_stable_argsort():
    from usdcloth.colouring import stable_argsort_of_small

    rng = np.random.default_rng(12)
    for values in (rng.integers(0, 40, 10000), rng.integers(0, 128, 10000), rng.integers(0, 129, 10000),
                   rng.integers(0, 2 ** 15 + 1, 10000), rng.integers(0, 2 ** 20, 1000), np.zeros(0, dtype=np.int64)):
        np.testing.assert_array_equal(stable_argsort_of_small(values), np.argsort(values, kind="stable"))


def test_groups_coloured_compiled_together_give_the_python_colouring(monkeypatch):
    # Past COMPILED_FROM constraints in all, every group takes the compiled loop, small ones too.
    from usdcloth import colouring

    edges, hinges = edges_and_hinges(grid_triangles(30, 30))
    constraints = np.concatenate([edges, hinges[:, 2:]])
    group = np.arange(len(constraints)) % 3
    monkeypatch.setattr(colouring, "COMPILED_FROM", 10 ** 12)
    python = colour_in_groups(constraints, group)
    calls = []
    real_compiled = colouring._colour_compiled
    monkeypatch.setattr(colouring, "_colour_compiled", lambda points: calls.append(len(points)) or real_compiled(points))
    monkeypatch.setattr(colouring, "COMPILED_FROM", len(constraints))  # each group below it, all of them at it
    compiled = colouring.colour_in_groups(constraints, group)
    assert sorted(calls) == sorted(np.bincount(group).tolist())
    for expected, got in zip(python, compiled):
        np.testing.assert_array_equal(got, expected)


def test_constraints_between_two_pinned_points_are_dropped():
    model = build_model(grid_scene(columns=3, rows=3, pinned=(0, 1)))
    pinned_pair = (model.particle_inv_mass[model.constraint_points[:, 0]] == 0) & (
        model.particle_inv_mass[model.constraint_points[:, 1]] == 0)
    assert not pinned_pair.any()


def test_nearest_pins_follow_mesh_paths():
    # A path 0-1-2-3-4 with pins at both ends, and a shortcut-free geometry: the
    # middle point is 2 edges from either pin; ties go to whichever pin reached it first.
    points = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    anchor, distance, parent = nearest_pins(points, edges, np.array([0, 4]))
    assert anchor[[0, 1, 3, 4]].tolist() == [0, 0, 4, 4] and anchor[2] in (0, 4)
    assert distance.tolist() == [0, 1, 2, 1, 0]


def test_every_free_point_of_a_pinned_cloth_is_tethered_to_its_pin_at_its_straight_distance():
    model = build_model(grid_scene(columns=5, rows=4, width=4.0, height=3.0, pinned=(0,)))
    to_pin = model.constraint_kind == TETHER
    assert (model.constraint_points[to_pin, 1] == 0).all()
    # Every point but the pin and its neighbours along the mesh (their edges hold them) has one.
    neighbours = set(model.constraint_points[(model.constraint_kind == STRETCH)
                                             & (model.constraint_points == 0).any(axis=1)].ravel().tolist()) - {0}
    assert sorted(model.constraint_points[to_pin, 0].tolist()) == sorted(set(range(1, 20)) - neighbours)
    # The cloth is flat and convex: a tether is as long as the straight line to the pin. Point 19
    # is the far corner (4, 3), 5 m away; its path along the mesh is 3 diagonals and an edge.
    far = model.constraint_rest_length[to_pin & (model.constraint_points[:, 0] == 19)]
    assert far.tolist() == [pytest.approx(5.0)]
    assert model.particle_anchor_distance[19] == pytest.approx(3 * np.sqrt(2) + 1)
    tethered = model.constraint_points[to_pin, 0]
    np.testing.assert_allclose(model.constraint_rest_length[to_pin],
                               np.linalg.norm(model.particle_position[tethered] - model.particle_position[0], axis=1))
    # Every other long-range pair's limit is the difference of its points' anchor distances,
    # which is all the device keeps of it (one length a point).
    anchored = model.constraint_kind == ANCHORED
    i, j = model.constraint_points[anchored].T
    assert anchored.sum() > 0
    np.testing.assert_allclose(model.particle_anchor_distance[i] - model.particle_anchor_distance[j],
                               model.constraint_rest_length[anchored], rtol=1e-12)
    assert model.particle_anchor_distance[0] == 0.0


def test_hinge_chords_cross_the_edge_unfolded():
    # Two triangles on the edge (0, 1) from (0, 0, 0) to (1, 1, 0), opposite points 2 and 3: flat,
    # the chord is the unit square's other diagonal; folded 90 degrees about the edge, the
    # unfolded chord keeps its length, longer than the straight line through the air.
    points = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0.0]])
    hinge = np.array([[0, 1, 2, 3]])
    pairs, lengths = hinge_chords(points, hinge)
    assert pairs.tolist() == [[2, 3]] and lengths == pytest.approx([np.sqrt(2)])
    folded = points.copy()
    folded[3] = [0.5, 0.5, np.sqrt(0.5)]  # 3 rotated about the edge until it stands straight up
    pairs, lengths = hinge_chords(folded, hinge)
    assert lengths == pytest.approx([np.sqrt(2)]) and np.linalg.norm(folded[3] - folded[2]) < np.sqrt(2) - 0.1
    # A dart: the line from 2 to 3 passes beside the edge, not across it; no chord.
    dart = np.array([[0, 0, 0], [1, 0, 0], [2, -1, 0], [2, 0.2, 0.0]])
    assert len(hinge_chords(dart, hinge)[0]) == 0


def cylinder_grid(columns=13, rows=9, radius=1.0, sweep=np.pi):
    """A half cylinder meshed as a grid of square facets (rows of points around, up the axis),
    and the same grid unrolled flat: its polygons are flat squares, so its geodesics are
    straight lines in the unrolled grid."""
    facet = 2 * radius * np.sin(sweep / (columns - 1) / 2)  # a facet's width, and its height
    around, up = np.meshgrid(np.linspace(0.0, sweep, columns), np.arange(rows) * facet)
    curved = np.stack([radius * np.cos(around), up, radius * np.sin(around)], axis=-1).reshape(-1, 3)
    across = np.meshgrid(np.arange(columns) * facet, up[:, 0])[0]
    flat = np.stack([across, up, np.zeros_like(up)], axis=-1).reshape(-1, 3)
    return curved, flat, grid_triangles(columns, rows)


def test_tethers_on_a_curved_cloth_are_never_shorter_than_its_geodesics_and_near_them():
    columns = 13
    curved, flat, triangles = cylinder_grid(columns=columns)
    edges, hinges = edges_and_hinges(triangles)
    pin = np.array([columns - 1])  # the corner whose diagonal the triangles' edges do not follow
    tree_anchor, edge_path, _ = nearest_pins(curved, edges, pin)
    anchor, length = tethers(curved, triangles, edges, hinges, pin, tree_anchor)
    geodesic = np.linalg.norm(flat - flat[pin], axis=1)
    assert (anchor == pin).all() and length[pin] == 0.0
    assert (length >= geodesic - 1e-12).all()
    # Along the edges alone, a point on the pin's diagonal lies 41% further than its geodesic.
    far = geodesic > 0
    assert (edge_path[far] / geodesic[far]).max() > 1.41
    # Edges and chords: at most 1 / cos(22.5 deg) long on square cells, where the two are 45 degrees apart.
    assert (length[far] / geodesic[far]).max() <= 1.0 / np.cos(np.pi / 8) + 1e-9
    # Flat and convex: the straight line itself, to the anchor the edges found.
    anchor, flat_length = tethers(flat, triangles, edges, hinges, pin, tree_anchor)
    assert (anchor == tree_anchor).all()
    np.testing.assert_allclose(flat_length, geodesic, rtol=1e-12)


def test_tethers_on_a_flat_cloth_with_a_notch_go_round_it():
    # An L of 3 x 3 unit squares less one corner square, pinned at the L's outer corner at (0, 2):
    # the point at (2, 0) is 2 sqrt(2) away in a straight line, but the line crosses the notch.
    columns, rows = 4, 4
    points, _, _ = quad_grid(columns, rows, 3.0, 3.0)
    points = points + [1.5, 1.5, 0.0]
    triangles = grid_triangles(columns, rows)
    notch = (points[triangles].mean(axis=1)[:, :2] > 2.0).all(axis=1)  # the square at (2..3, 2..3)
    triangles = triangles[~notch]
    edges, hinges = edges_and_hinges(triangles)
    pin = int(np.flatnonzero((points[:, 0] == 3.0) & (points[:, 1] == 1.0))[0])
    target = int(np.flatnonzero((points[:, 0] == 1.0) & (points[:, 1] == 3.0))[0])
    tree_anchor, _, _ = nearest_pins(points, edges, np.array([pin]))
    _, length = tethers(points, triangles, edges, hinges, np.array([pin]), tree_anchor)
    # Round the notch's corner at (2, 2): two straight legs of sqrt(2) each.
    assert length[target] >= 2 * np.sqrt(2) - 1e-12
    assert length[target] == pytest.approx(2 * np.sqrt(2), rel=0.09)


def test_dihedral_angle_of_a_folded_hinge():
    # Two triangles on the edge (0, 1) along x; the second folded up by 60 degrees.
    fold = np.radians(60.0)
    points = np.array([[0, 0, 0], [1, 0, 0], [0.5, -1, 0], [0.5, np.cos(fold), np.sin(fold)]])
    hinge = np.array([[0, 1, 2, 3]])
    flat = points.copy()
    flat[3] = [0.5, 1, 0]
    assert dihedral_angles(flat, hinge)[0] == pytest.approx(0.0, abs=1e-12)
    assert abs(dihedral_angles(points, hinge)[0]) == pytest.approx(fold)
    mirrored = points * [1, 1, -1]
    assert dihedral_angles(mirrored, hinge)[0] == pytest.approx(-dihedral_angles(points, hinge)[0])


def test_long_range_pairs_climb_the_tree_in_powers_of_two():
    from usdcloth.model import long_range_pairs

    # A path 0 (the anchor) - 1 - 2 - ... - 9 with unit edges: point v pairs with v - 2,
    # v - 4, v - 8, ..., up to and including the first that would reach the anchor
    # (then the anchor itself, at that level); point 1 has only its edge.
    parent = np.array([0, 0, 1, 2, 3, 4, 5, 6, 7, 8])
    distance = np.arange(10.0)
    pairs, lengths, levels = long_range_pairs(parent, distance)
    expected = sorted((v, max(v - 2 ** k, 0), k) for k in (1, 2, 3, 4) for v in range(10) if v - 2 ** (k - 1) >= 1)
    assert sorted(zip(*pairs.T.tolist(), levels.tolist())) == expected
    assert sorted(pairs[pairs[:, 1] == 0, 0].tolist()) == list(range(2, 10))  # one pair to the anchor each
    np.testing.assert_allclose(lengths, pairs[:, 0] - pairs[:, 1])


def test_long_range_levels_run_coarse_to_fine_before_the_mesh_constraints():
    model = build_model(grid_scene(columns=6, rows=20, width=1.0, height=4.0, pinned=tuple(range(6))))
    colour_kinds = [set(model.constraint_kind[a:b].tolist())
                    for a, b in zip(model.colour_offsets[:-1], model.colour_offsets[1:])]
    long_range = {ANCHORED, TETHER}
    assert all(len(kinds) == 1 or not kinds & long_range for kinds in colour_kinds)  # no colour mixes them
    first_mesh = next(c for c, kinds in enumerate(colour_kinds) if not kinds & long_range)
    assert all(kinds & long_range for kinds in colour_kinds[:first_mesh])
    assert not any(kinds & long_range for kinds in colour_kinds[first_mesh:])
    spans = [model.constraint_rest_length[a:b].max()
             for a, b in zip(model.colour_offsets[:first_mesh], model.colour_offsets[1:first_mesh + 1])]
    # Each level starts with its tethers, to the pins themselves: one colour of its own
    # (they share only pins, which no constraint moves), never mixed with the level's others.
    to_pin = [set((model.particle_inv_mass[model.constraint_points[a:b]] == 0).any(axis=1).tolist())
              for a, b in zip(model.colour_offsets[:first_mesh], model.colour_offsets[1:first_mesh + 1])]
    assert all(len(flags) == 1 for flags in to_pin) and to_pin[0] == {True}
    pin_colours = [c for c, flags in enumerate(to_pin) if flags == {True}]
    assert len(pin_colours) >= 3  # one a level (the coarsest level may hold nothing else)
    # Level k holds pairs 2^k edges apart, or 2^(k-1) to 2^k where they end at the pin.
    levels = np.ceil(np.log2(np.array(spans) / (4.0 / 19.0) - 1e-9))
    assert (np.diff(levels) <= 0).all() and levels[0] >= levels[-1] + 3 and len(levels) > len(set(levels))


def test_compiled_colouring_gives_the_python_colouring(monkeypatch):
    from usdcloth import colouring

    edges, hinges = edges_and_hinges(grid_triangles(30, 30))
    constraints = np.concatenate([edges, hinges[:, 2:]])
    compiled = colouring._colour_compiled(constraints)
    monkeypatch.setattr(colouring, "COMPILED_FROM", 10 ** 12)
    np.testing.assert_array_equal(compiled, colour_constraints(constraints))


def test_compiled_shortest_paths_give_the_python_search(monkeypatch):
    # A grid with chords (ties everywhere), pins at a corner and twice in the middle: the heap
    # pops points in the same (distance, point) order, so every result is the same.
    import usdcloth.model as model

    triangles = grid_triangles(30, 20)
    points = quad_grid(30, 20, 1.5, 1.0)[0]
    edges, hinges = edges_and_hinges(triangles)
    chords, chord_lengths = hinge_chords(points, hinges)
    graph = np.concatenate([edges, chords])
    lengths = np.concatenate([np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1), chord_lengths])
    pins = np.array([0, 317, 317, 599])
    monkeypatch.setattr(model, "SHORTEST_PATHS_COMPILED_FROM", 10 ** 12)
    python = nearest_pins(points, graph, pins, lengths)
    monkeypatch.setattr(model, "SHORTEST_PATHS_COMPILED_FROM", 0)
    compiled = nearest_pins(points, graph, pins, lengths)
    for expected, got in zip(python, compiled):
        np.testing.assert_array_equal(got, expected)
    assert np.isfinite(python[1]).all() and python[2][317] == 317


@pytest.mark.parametrize("compiled", [False, True])
def test_an_end_that_never_moves_conflicts_with_nothing(compiled):
    # 70 tethers from one pinned point (-1, movable_points_only) and a chain 0-1-2-3 beside them.
    star = np.stack([np.full(70, -1), np.arange(10, 80)], axis=1)
    chain = np.array([[0, 1], [1, 2], [2, 3]])
    colours = colour_constraints(np.concatenate([star, chain]), compiled)
    assert (colours[:70] == colours[0]).all() and len(set(colours[70:].tolist())) == 2
    assert colours[70] != colours[71] != colours[72]
    inv_mass = np.array([0.0, 1.0, 1.0])
    np.testing.assert_array_equal(movable_points_only(np.array([[0, 1], [1, 2], [2, 0]]), inv_mass),
                                  [[-1, 1], [1, 2], [2, -1]])


def test_colouring_past_64_colours_falls_back_to_python(monkeypatch):
    from usdcloth import colouring

    star = np.stack([np.zeros(70, dtype=np.int32), np.arange(1, 71, dtype=np.int32)], axis=1)  # 70 on point 0
    assert colouring._colour_compiled(star) is None
    monkeypatch.setattr(colouring, "COMPILED_FROM", 1)
    assert sorted(colour_constraints(star).tolist()) == list(range(70))


@pytest.mark.parametrize("scene_name", ["hanging", "sphere"])
def test_renumbering_particles_along_a_z_curve_changes_no_position(scene_name):
    from usdcloth.bench import build_scene
    from usdcloth.model import morton_order, reorder_particles
    from usdcloth.solver import Solver

    model = build_model(build_scene(scene_name, 24, 0, 10, 1))
    order = morton_order(model.particle_position, model.cloths)
    assert sorted(order.tolist()) == list(range(model.particle_count)) and (order != np.arange(len(order))).any()
    triangles = model.hinge_points[:, :3]  # an edge and one of its opposite corners: a triangle each
    touching = reorder_particles(dataclasses.replace(model, self_collision_triangles=triangles), order)
    assert np.array_equal(order[touching.self_collision_triangles], triangles)  # the same corners, renumbered
    renumbered = reorder_particles(model, order)
    for start, end in zip(renumbered.colour_offsets[:-1], renumbered.colour_offsets[1:]):
        lower = renumbered.constraint_points[start:end].min(axis=1)
        assert (np.diff(lower) >= 0).all()  # neighbouring threads, neighbouring points
        points = renumbered.constraint_points[start:end].ravel()
        points = points[renumbered.particle_inv_mass[points] > 0]
        assert len(np.unique(points)) == len(points)
    solvers = [Solver(m, frame_dt=1 / 24, device="cpu") for m in (model, renumbered)]
    for _ in range(6):
        for solver in solvers:
            solver.step_frame()
    original, moved = (solver.positions() for solver in solvers)
    assert np.abs(original - model.particle_position).max() > 0.01
    assert np.array_equal(original[order], moved)  # the same Gauss-Seidel, bit for bit


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_cross_rows_gives_np_cross_to_the_bit(dtype):
    rng = np.random.default_rng(7)
    a, b = (rng.normal(size=(1000, 3)).astype(dtype) for _ in range(2))
    for left, right in ((a, b), (b, a), (a[:1], b)):  # a row against every row too
        product = cross_rows(left, right)
        assert product.dtype == dtype and np.array_equal(product, np.cross(left, right))
    np.testing.assert_array_equal(cross_rows(np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])), [[0, 0, 1.0]])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_point_distances_give_the_norm_of_the_differences_to_the_bit(dtype):
    # The stretch rest lengths and the shortest paths' weights came from np.linalg.norm; the
    # models must stay the same.
    rng = np.random.default_rng(3)
    points = rng.normal(size=(500, 3)).astype(dtype)
    first, second = rng.integers(0, 500, size=(2, 4000))
    distances = point_distances(points, first, second)
    assert distances.dtype == dtype
    assert np.array_equal(distances, np.linalg.norm(points[first] - points[second], axis=1))
    np.testing.assert_array_equal(point_distances(np.array([[0.0, 0, 0], [3.0, 4.0, 12.0]]), [0], [1]), [13.0])
    assert point_distances(points, first[:0], second[:0]).shape == (0,)

