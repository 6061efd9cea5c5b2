"""Cloth against cloth (cloth:selfCollision): points held at the contact distance from the
triangles that are not their own, a crossed point taken back to its side with momentum kept,
a tangle found and undone, nothing changed where no cloth touches itself, and the layers
sample free of crossings."""

import dataclasses

import numpy as np
import pytest
from conftest import SAMPLES, add_grid_cloth, new_stage
from pxr import Gf, Usd, UsdGeom

from usdcloth.metrics import count_self_crossings
from usdcloth.model import build_model, edges_and_hinges, particle_model
from usdcloth.polygons import triangulate
from usdcloth.reader import read_stage
from usdcloth.shapes import quad_grid
from usdcloth.simulate import simulate
from usdcloth.solver import Solver

THICKNESS = 0.005  # [m] each side: a contact distance of 1 cm


def with_triangles(model, triangles):
    return dataclasses.replace(model, self_collision_triangles=np.asarray(triangles, dtype=np.int32).reshape(-1, 3))


def pinned_floor():
    """A 1 m, 5 x 5 grid of pinned points in the plane y = 0, triangulated."""
    points, counts, indices = quad_grid(5, 5, 1.0, 1.0)
    return points[:, [0, 2, 1]], triangulate(counts, indices)


def test_points_dropped_onto_a_pinned_sheet_rest_at_the_contact_distance():
    # 20 free 1 cm triangles (no constraints) dropped from 5-30 cm onto the sheet: every
    # corner comes to rest at thickness + thickness = 1 cm above it, and falls through it
    # without self-collision.
    floor, floor_triangles = pinned_floor()
    rng = np.random.default_rng(1)
    centres = np.column_stack([rng.uniform(-0.4, 0.4, 20), rng.uniform(0.05, 0.3, 20), rng.uniform(-0.4, 0.4, 20)])
    drops = (centres[:, None, :] + np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.0, 0.01]])).reshape(-1, 3)
    model = particle_model(np.vstack([floor, drops]), masses=np.r_[np.zeros(len(floor)), np.full(len(drops), 0.01)],
                           thickness=THICKNESS)
    drop_triangles = len(floor) + np.arange(len(drops)).reshape(-1, 3)
    heights = {}
    for label, triangles in (("on", np.vstack([floor_triangles, drop_triangles])), ("off", drop_triangles)):
        solver = Solver(with_triangles(model, triangles), frame_dt=1 / 24, substeps=10, device="cpu")
        for _ in range(48):
            solver.step_frame()
        heights[label] = solver.positions()[len(floor):, 1]
    np.testing.assert_allclose(heights["on"], 2 * THICKNESS, atol=5e-5)
    assert heights["off"].max() < -1.0


def one_pass(model, previous, positions, substep: int = 0):
    """One self-collision pass from substep start ``previous`` to ``positions`` [m] as the
    frame's substep ``substep`` (the first, 0, looks for tangles first); the result."""
    solver = Solver(model, frame_dt=1 / 24, substeps=1, device="cpu")
    state = solver.state
    state.particle_previous.assign(previous.astype(np.float32))
    state.particle_position.assign(positions.astype(np.float32))
    solver.self_collision.collide(solver.device_model, state, substep)
    return state.particle_position.numpy().astype(np.float64)


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_a_point_that_crossed_a_free_triangle_goes_back_to_its_side_with_momentum_kept(friction):
    # The point started 4 mm over a free triangle and ended 3 mm under it, moving 2 cm sideways:
    # one pass puts it the contact distance over the triangle's plane, the triangle pushed
    # the other way, sum m dx = 0; friction only shortens their relative sideways move.
    triangle = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    start = np.vstack([triangle, [0.25, 0.004, 0.25]])
    end = np.vstack([triangle, [0.27, -0.003, 0.25]])
    masses = np.array([0.1, 0.2, 0.3, 0.05])
    rest = np.vstack([triangle, [0.25, 0.1, 0.25]])  # the input shape: 10 cm apart
    model = with_triangles(particle_model(rest, masses=masses, thickness=THICKNESS, friction=friction),
                           [[0, 1, 2], [3, 3, 3]])
    after = one_pass(model, start, end)
    corners = after[:3]
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    height = np.dot(after[3] - corners[0], normal) * np.sign(normal[1])
    # (Friction moves the corners sideways by their inverse masses, which tilts the triangle a little.)
    assert height == pytest.approx(2 * THICKNESS, abs=1e-6 if friction == 0.0 else 5e-5)
    np.testing.assert_allclose(((after - end) * masses[:, None]).sum(axis=0), 0.0, atol=1e-8)
    sideways = after[3, 0] - start[3, 0]
    assert (sideways == pytest.approx(0.02, abs=1e-6)) if friction == 0.0 else (0.0 <= sideways < 0.02)


def test_neighbours_closer_than_the_contact_distance_keep_their_input_distance():
    # Two free points 4 mm over a pinned triangle at the start (closer than the 1 cm contact
    # distance): pressed to 2 mm, they go back to 4 mm, not out to 1 cm.
    floor, floor_triangles = pinned_floor()
    start = np.vstack([floor, [[0.1, 0.004, 0.05], [0.11, 0.004, 0.05], [0.1, 0.004, 0.06]]])
    pressed = start.copy()
    pressed[-3:, 1] = 0.002
    model = with_triangles(particle_model(start, masses=np.r_[np.zeros(len(floor)), np.full(3, 0.01)],
                                          thickness=THICKNESS),
                           np.vstack([floor_triangles, [len(floor), len(floor) + 1, len(floor) + 2]]))
    after = one_pass(model, start, pressed)
    np.testing.assert_allclose(after[-3:, 1], 0.004, atol=1e-6)


FLOOR_POINTS = 25  # pinned_floor's


def poked_through_the_floor():
    """The pinned floor (y = 0) and a free 3 x 3 patch of 5 cm cells 2 cm under it, whose
    middle point (the apex, over x = 0.06, z = 0.16, inside one floor triangle and 2 cm or
    more from its sides) has been poked up through it to 4 mm over it: (model, the poked
    positions [m], the apex's index). The input shape has the patch flat."""
    floor, floor_triangles = pinned_floor()
    grid, counts, indices = quad_grid(3, 3, 0.1, 0.1)
    patch = grid[:, [0, 2, 1]] + np.array([0.06, -0.02, 0.16]) - grid[4, [0, 2, 1]]
    apex = FLOOR_POINTS + 4
    model = with_triangles(particle_model(np.vstack([floor, patch]),
                                          masses=np.r_[np.zeros(FLOOR_POINTS), np.full(len(patch), 0.01)],
                                          thickness=THICKNESS),
                           np.vstack([floor_triangles, FLOOR_POINTS + triangulate(counts, indices)]))
    poked = model.particle_position.copy()
    poked[apex, 1] = 0.004
    return model, poked, apex


def floor_triangle_under(model, x: float, z: float):
    """The corners of the floor triangle that holds (x, 0, z)."""
    points = model.particle_position
    for corners in model.self_collision_triangles:
        if corners.max() >= FLOOR_POINTS:
            continue
        a, b, c = points[corners][:, [0, 2]]
        u, v = np.linalg.solve(np.column_stack([b - a, c - a]), np.array([x, z]) - a)
        if u >= 0 and v >= 0 and u + v <= 1:
            return set(corners.tolist())
    raise AssertionError("no floor triangle there")


def test_a_point_poked_through_a_sheet_gets_an_untangling_direction_back_through_it():
    # Each of the apex's edges crosses the floor triangle over it: the contour-shortening
    # directions send the apex and its neighbours back down (-y) and that triangle's corners
    # up, and leave every other point alone.
    model, poked, apex = poked_through_the_floor()
    solver = Solver(model, frame_dt=1 / 24, substeps=1, device="cpu")
    solver.state.particle_previous.assign(poked.astype(np.float32))
    solver.self_collision.find_tangles(solver.state)
    untangle = solver.self_collision.untangling_directions()
    assert count_self_crossings(poked, model.self_collision_triangles) >= 4  # the apex's edges
    assert -untangle[apex, 1] / np.linalg.norm(untangle[apex]) > 0.99
    moved = np.flatnonzero(np.linalg.norm(untangle, axis=1) > 0)
    patch_moved, floor_moved = moved[moved >= FLOOR_POINTS], moved[moved < FLOOR_POINTS]
    assert apex in patch_moved and (untangle[patch_moved, 1] < 0).all()
    assert set(floor_moved.tolist()) == floor_triangle_under(model, 0.06, 0.16)
    assert (untangle[floor_moved, 1] > 0).all()


def test_a_point_poked_through_a_sheet_goes_back_through_it_in_the_first_substep():
    # The frame's first pass takes the apex from 4 mm over the pinned floor to the contact
    # distance under it, and no edge crosses the floor after it; a later substep's pass (no
    # search for tangles) keeps the apex on the side it started on: the contact distance over.
    model, poked, apex = poked_through_the_floor()
    first = one_pass(model, poked, poked, substep=0)
    assert first[apex, 1] == pytest.approx(-2 * THICKNESS, abs=1e-6)
    assert count_self_crossings(first, model.self_collision_triangles) == 0
    later = one_pass(model, poked, poked, substep=1)
    assert later[apex, 1] == pytest.approx(2 * THICKNESS, abs=1e-6)
    assert count_self_crossings(later, model.self_collision_triangles) > 0


def test_a_point_poked_deeper_than_the_contact_distance_goes_back_through_in_the_first_substep():
    # Poked 3 cm up through the pinned floor, three contact distances: no pair of the apex is
    # within a contact's reach, but its edges pass through the floor and their crossings agree
    # (|g|^2 over SEVERAL_CROSSINGS), so the pass reaches it and takes it to the contact
    # distance under the floor, and no edge crosses the floor after it. Before, the apex stayed
    # 3 cm over the floor with every crossing kept.
    from usdcloth.kernels.self_collide import SEVERAL_CROSSINGS

    model, poked, apex = poked_through_the_floor()
    poked[apex, 1] = 0.03
    solver = Solver(model, frame_dt=1 / 24, substeps=1, device="cpu")
    solver.state.particle_previous.assign(poked.astype(np.float32))
    solver.self_collision.find_tangles(solver.state)
    untangle = solver.self_collision.untangling_directions()
    assert untangle[apex] @ untangle[apex] > SEVERAL_CROSSINGS
    first = one_pass(model, poked, poked, substep=0)
    assert first[apex, 1] == pytest.approx(-2 * THICKNESS, abs=1e-6)
    assert count_self_crossings(poked, model.self_collision_triangles) > 0
    assert count_self_crossings(first, model.self_collision_triangles) == 0


def test_an_edge_passes_through_a_triangle_only_where_one_of_the_points_edges_crosses_it():
    # Point 0 over the triangle (0, 0, 0), (1, 0, 0), (0, 0, 1) in y = 0, with edges to points
    # 1-4: to 1 under the face (crosses), to 2 under the plane past the hypotenuse (misses), to
    # 3 over the plane (misses), to corner 5 of the triangle itself (not counted).
    import warp as wp

    from usdcloth.kernels.self_collide import an_edge_passes_through

    @wp.kernel
    def passes(first: int, end: int, positions: wp.array(dtype=wp.vec3), neighbours: wp.array(dtype=int),
               result: wp.array(dtype=int)):
        if an_edge_passes_through(0, wp.vec3i(5, 6, 7), positions[5], positions[6], positions[7], first, end,
                                  neighbours, positions):
            result[0] = 1

    points = np.array([[0.2, 0.05, 0.2], [0.2, -0.05, 0.2], [1.5, -0.05, 1.5], [0.5, 0.1, 0.5], [0, 0, 0],
                       [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=np.float32)
    positions = wp.array(points, dtype=wp.vec3, device="cpu")
    neighbours = wp.array([1, 2, 3, 5], dtype=int, device="cpu")

    def through(first, end):
        result = wp.zeros(1, dtype=int, device="cpu")
        wp.launch(passes, dim=1, inputs=[first, end, positions, neighbours], outputs=[result], device="cpu")
        return bool(result.numpy()[0])

    assert through(0, 4) and through(0, 1)  # every edge; the one under the face alone
    assert not through(1, 4)  # past the hypotenuse, over the plane, and to the triangle's own corner
    assert not through(0, 0)  # no edges


def test_a_tangled_point_beside_a_triangle_takes_its_side_from_its_untangling_direction():
    # Triangle in the plane y = 0 (normal -y), a point off its edge ab (z < 0, so nearest the
    # edge, not over the face), 2 mm under the plane, its untangling direction g = +y. A
    # tangled point on the wrong side of g is measured along the face normal on g's side:
    # separation -2 mm along +y, so the pass pulls it up through the plane (a cell passed
    # through its neighbour has its points beside the triangles, not over them; before, such a
    # pair was left out). On g's side it keeps the edge's own direction, as an untangled point
    # does; a zero-area triangle gives no separation.
    import warp as wp

    from usdcloth.kernels.self_collide import closest_point_weights, separation_direction, unit_normal

    @wp.kernel
    def separation(x: wp.array(dtype=wp.vec3), x_previous: wp.array(dtype=wp.vec3),
                   corners: wp.array(dtype=wp.vec3), untangle: wp.array(dtype=wp.vec3),
                   directions: wp.array(dtype=wp.vec3), distances: wp.array(dtype=float)):
        i = wp.tid()
        a = corners[3 * i]
        b = corners[3 * i + 1]
        c = corners[3 * i + 2]
        weights = closest_point_weights(x[i], a, b, c)
        closest = a * weights[0] + b * weights[1] + c * weights[2]
        previous = x_previous[i]
        start_weights = closest_point_weights(previous, a, b, c)
        closest_previous = a * start_weights[0] + b * start_weights[1] + c * start_weights[2]
        normal = unit_normal(a, b, c)
        direction, distance = separation_direction(x[i], previous, weights, closest, closest_previous, normal,
                                                   normal, untangle[i])
        directions[i] = direction
        distances[i] = distance

    flat = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    degenerate = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
    under, over = [0.5, -0.002, -0.003], [0.5, 0.002, -0.003]
    cases = [  # (point, its start, triangle, g)
        (under, over, flat, [0.0, 1.0, 0.0]),  # tangled, the wrong side of g: along +y
        (over, under, flat, [0.0, 1.0, 0.0]),  # tangled, on g's side: the edge's direction
        (under, over, flat, [0.0, 0.0, 0.0]),  # not tangled: its start side, over the edge
        (under, over, degenerate, [0.0, 1.0, 0.0]),  # zero-area triangle: no separation
    ]
    vec3s = lambda rows: wp.array(np.asarray(rows, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device="cpu")
    directions = wp.zeros(len(cases), dtype=wp.vec3, device="cpu")
    distances = wp.zeros(len(cases), dtype=float, device="cpu")
    wp.launch(separation, dim=len(cases), inputs=[vec3s([c[0] for c in cases]), vec3s([c[1] for c in cases]),
                                                   vec3s([c[2] for c in cases]), vec3s([c[3] for c in cases])],
              outputs=[directions, distances], device="cpu")
    directions, distances = directions.numpy(), distances.numpy()
    np.testing.assert_allclose(directions[0], [0.0, 1.0, 0.0], atol=1e-7)
    assert distances[0] == pytest.approx(-0.002, abs=1e-8)
    offset = np.array(over) - [0.5, 0.0, 0.0]
    np.testing.assert_allclose(directions[1], offset / np.linalg.norm(offset), atol=1e-6)
    assert distances[1] == pytest.approx(np.linalg.norm(offset), abs=1e-8)
    # Untangled: its distance from the edge, which it went round (x - closest keeps to the
    # side of the start direction), not a push through the plane.
    below = np.array(under) - [0.5, 0.0, 0.0]
    np.testing.assert_allclose(directions[2], below / np.linalg.norm(below), atol=1e-6)
    assert distances[2] == pytest.approx(np.linalg.norm(below), abs=1e-8)
    assert distances[3] == pytest.approx(1.0e30)


@pytest.mark.parametrize("size, landing", [(32, 10), (64, 100)])
def test_the_crossings_of_a_fast_landing_are_untangled_within_a_second(size, landing):
    # The bench's sphere drape at 10 substeps lands too fast for point-against-triangle
    # contacts: tens (32^2) to hundreds (64^2) of edges end up through the cloth at the
    # landing (frames 9-10). The searches for tangles take them all back by frame 24 (none
    # left from frame 12 in both); before them (1c4ac41) 23 of 57 and 240 of 370 stayed
    # crossed. Which drapes keep a few longer is a draw of round-off: of 22 drapes, 24^2 to
    # 64^2 at 10 and 20 substeps, none kept one to frame 30 in three sweeps (two from starts
    # 1e-6 m apart) with the deep tangles' pass; 1, 1 and 3 did without it, where two
    # neighbours' stars had passed through each other deeper than the contact distance; 4 when
    # a tangled point beside a triangle was left out of the pass.
    from usdcloth.bench import build_scene

    scene = build_scene("sphere", size, 0, 10, 1)
    scene = dataclasses.replace(scene, cloths=[dataclasses.replace(c, self_collision=True) for c in scene.cloths])
    model = build_model(scene)
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    crossings = {}
    for frame in range(1, 25):
        solver.step_frame()
        if frame in (10, 24):
            crossings[frame] = count_self_crossings(solver.positions(), model.self_collision_triangles)
    assert crossings[10] > landing and crossings[24] <= crossings[10] // 10


def test_the_self_collision_pass_is_the_same_whatever_order_its_threads_run_in():
    # A GPU runs a launch's threads in no fixed order. The 32^2 drape at its landing (frame 10,
    # tens of edges through the cloth, points in several crossings among them, which the deep
    # tangles' pass takes) goes through three substeps' searches and passes twice:
    # with the edges and points in the model's order, then reversed. The sums are in fixed point
    # and a search reads only the marks of earlier substeps, so the positions and the marks
    # come out the same bit for bit (with float sums, or marks read as the launch makes them,
    # the order changes them).
    from usdcloth.bench import build_scene
    from usdcloth.kernels.self_collide import SEVERAL_CROSSINGS

    scene = build_scene("sphere", 32, 0, 10, 1)
    scene = dataclasses.replace(scene, cloths=[dataclasses.replace(c, self_collision=True) for c in scene.cloths])
    model = build_model(scene)
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    for _ in range(10):
        solver.step_frame()
    state, touching = solver.state, solver.self_collision
    landed = state.particle_position.numpy().copy(), state.particle_previous.numpy().copy()
    assert count_self_crossings(landed[0], model.self_collision_triangles) > 10
    touching.find_tangles(state)
    untangle = touching.untangling_directions()
    assert ((untangle ** 2).sum(axis=1) > SEVERAL_CROSSINGS).sum() > 5
    touching.untangle.zero_()
    results = []
    for order in (slice(None), slice(None, None, -1)):
        touching.edge_wings.assign(touching.edge_wings.numpy()[order].copy())
        touching.self_points.assign(touching.self_points.numpy()[order].copy())
        state.particle_position.assign(landed[0])
        state.particle_previous.assign(landed[1])
        passes = []
        for substep in range(3):
            touching.collide(solver.device_model, state, substep)
            passes.append((state.particle_position.numpy().copy(), touching.tangled.numpy().copy()))
        results.append(passes)
        touching.edge_wings.assign(touching.edge_wings.numpy()[order].copy())  # back to the model's order
        touching.self_points.assign(touching.self_points.numpy()[order].copy())
    forward, backward = results
    assert np.abs(forward[0][0] - landed[0]).max() > 1e-3  # the passes moved points
    assert (forward[0][1] == 0).sum() > 20  # the first search marked points in tangles
    for (x_forward, marks_forward), (x_backward, marks_backward) in zip(forward, backward):
        assert np.array_equal(x_forward, x_backward) and np.array_equal(marks_forward, marks_backward)


def test_a_cloth_that_never_touches_itself_steps_the_same_with_self_collision_on():
    # The hanging grid swings free: no pair comes within the contact distance, so the
    # positions are those without self-collision, bit for bit.
    scene = read_stage(str(SAMPLES / "hanging_grid.usda"))
    touching = dataclasses.replace(scene, cloths=[dataclasses.replace(c, self_collision=True) for c in scene.cloths])
    positions = []
    for each in (scene, touching):
        solver = Solver(build_model(each), frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu")
        for _ in range(24):
            solver.step_frame()
        positions.append(solver.positions())
    assert solver.self_collision is not None
    assert np.array_equal(*positions)


def two_sheets_stage(path, self_collision: bool):
    """A 12 x 12, 1 m sheet pinned along its border at y = 0.5, and a free 0.6 m sheet 20 cm over it."""
    stage = new_stage(path, frames=(1, 24))
    border = [k for k in range(144) if k // 12 in (0, 11) or k % 12 in (0, 11)]
    lower = add_grid_cloth(stage, "/Lower", 12, 12, 1.0, pinnedPoints=border, selfCollision=self_collision)
    lower.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.5, 0.0))
    lower.AddRotateXOp().Set(-90.0)
    upper = add_grid_cloth(stage, "/Upper", 12, 12, 0.6, selfCollision=self_collision)
    upper.AddTranslateOp().Set(Gf.Vec3d(0.03, 0.7, 0.02))
    upper.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()


def heights_under(points, surface, triangles):
    """The height y [m] of the surface (``triangles`` over ``surface``) straight under each of ``points``."""
    corners = [surface[triangles[:, k]] for k in range(3)]
    heights = np.full(len(points), np.nan)
    for i, p in enumerate(points):
        e1, e2, to_p = (corners[1] - corners[0])[:, [0, 2]], (corners[2] - corners[0])[:, [0, 2]], \
            p[[0, 2]] - corners[0][:, [0, 2]]
        det = e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1]
        v = (to_p[:, 0] * e2[:, 1] - e2[:, 0] * to_p[:, 1]) / det
        w = (e1[:, 0] * to_p[:, 1] - to_p[:, 0] * e1[:, 1]) / det
        inside = np.flatnonzero((v >= 0) & (w >= 0) & (v + w <= 1))
        k = inside[0]
        heights[i] = corners[0][k, 1] + v[k] * (corners[1][k, 1] - corners[0][k, 1]) + w[k] * (
            corners[2][k, 1] - corners[0][k, 1])
    return heights


def test_a_sheet_dropped_onto_another_lands_on_it_at_the_contact_distance(tmp_path):
    gaps = {}
    for on in (True, False):
        path = tmp_path / f"sheets_{int(on)}.usda"
        two_sheets_stage(path, on)
        scene = read_stage(str(path))
        model = build_model(scene)
        solver = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu")
        for _ in range(23):
            solver.step_frame()
        x = solver.positions().astype(np.float64)
        lower, upper = model.cloths
        below = x[lower.start:lower.start + lower.count]
        over = x[upper.start:upper.start + upper.count]
        gaps[on] = over[:, 1] - heights_under(over, below, scene.cloths[0].triangles)
    # Resting on the trampoline it sags: 1 cm (the two thicknesses) over it everywhere.
    assert gaps[True].min() >= 2 * THICKNESS - 3e-4 and gaps[True].max() <= 2 * THICKNESS + 5e-4
    assert gaps[False].max() < -1.0  # without it, the upper sheet fell through


def test_the_command_line_turns_self_collision_on_or_off_for_every_cloth(tmp_path, run_cli):
    # Two sheets authored without it: --self-collision lands the upper on the lower at the
    # contact distance, as authoring it does; --no-self-collision turns the layers sample's off.
    path = tmp_path / "sheets.usda"
    two_sheets_stage(path, False)
    out = tmp_path / "sheets.usdc"
    code, summary, err = run_cli("simulate", path, "-o", out, "--device", "cpu", "--self-collision", "--no-progress")
    assert code == 0, err
    stage = Usd.Stage.Open(str(out))

    def world_points(prim_path):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(prim_path))
        matrix = np.array(mesh.ComputeLocalToWorldTransform(24)).reshape(4, 4)
        return np.array(mesh.GetPointsAttr().Get(24), dtype=float) @ matrix[:3, :3] + matrix[3, :3]

    scene = read_stage(str(path))
    over = world_points("/Upper")
    gaps = over[:, 1] - heights_under(over, world_points("/Lower"), scene.cloths[0].triangles)
    assert gaps.min() >= 2 * THICKNESS - 3e-4 and gaps.max() <= 2 * THICKNESS + 5e-4
    code, listing, _ = run_cli("inspect", path, "--self-collision")
    assert code == 0 and listing.count("; self-collision") == 2
    code, listing, _ = run_cli("inspect", SAMPLES / "layers.usda", "--no-self-collision")
    assert code == 0 and "self-collision" not in listing
    code, listing, _ = run_cli("inspect", SAMPLES / "layers.usda")
    assert code == 0 and listing.count("; self-collision") == 2


def crossings_by_brute_force(points, triangles) -> int:
    """(edge, triangle) pairs sharing no point whose segment passes through the triangle, every
    pair tried in float64 (Moller-Trumbore)."""
    edges = edges_and_hinges(triangles)[0]
    a, b, c = (points[triangles[:, k]] for k in range(3))
    count = 0
    for edge in edges:
        p, q = points[edge[0]], points[edge[1]]
        d, e1, e2 = q - p, b - a, c - a
        h = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, h)
        s = p - a
        r = np.cross(s, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v, t = np.einsum("ij,ij->i", s, h) / det, (r @ d) / det, np.einsum("ij,ij->i", e2, r) / det
            crossing = (np.abs(det) > 1e-20) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
        count += int((crossing & ~np.isin(triangles, edge).any(axis=1)).sum())
    return count


def test_the_crossings_metric_counts_what_a_brute_force_search_finds():
    # A 12 x 12 sheet crumpled at random (corners moved up to 6 cm on a 9 cm grid): its edges
    # through its triangles, by the BVH kernel the metrics use and by trying every pair.
    points, counts, indices = quad_grid(12, 12, 1.0, 1.0)
    triangles = triangulate(counts, indices)
    rng = np.random.default_rng(3)
    crumpled = points + rng.uniform(-0.06, 0.06, points.shape)
    expected = crossings_by_brute_force(crumpled.astype(np.float32).astype(np.float64), triangles)
    assert expected >= 10 and count_self_crossings(crumpled, triangles) == expected
    assert count_self_crossings(points, triangles) == 0  # flat: none


def test_the_layers_sample_has_no_crossing_edge_and_has_them_without_self_collision(tmp_path):
    # Two cloths dropped one after the other onto a ball: no frame of the output but one at
    # the landing has an edge through a triangle (cloth against cloth, each against itself),
    # as the run's own metrics say too; the same drop without self-collision has hundreds by
    # frame 13.
    source = SAMPLES / "layers.usda"
    out = tmp_path / "layers.usdc"
    result = simulate(str(source), str(out), device="cpu")
    scene = read_stage(str(source))
    model = build_model(scene)
    assert len(model.self_collision_triangles) == sum(len(c.triangles) for c in scene.cloths)
    stage = Usd.Stage.Open(str(out))

    def world_points(time):
        parts = []
        for cloth in scene.cloths:
            mesh = UsdGeom.Mesh(stage.GetPrimAtPath(cloth.path))
            matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
            parts.append(np.array(mesh.GetPointsAttr().Get(time), dtype=float) @ matrix[:3, :3] + matrix[3, :3])
        return np.vstack(parts)

    first, last = scene.stage.frames
    crossings = [count_self_crossings(world_points(time), model.self_collision_triangles)
                 for time in range(first + 1, last + 1)]
    assert crossings == [m.self_crossings for m in result.metrics]
    # The landing's hardest frame (9) has a few edges through a triangle (2; 6 before the sums
    # were fixed point: one draw), untangled by the next.
    assert max(crossings) <= 6 and sum(c > 0 for c in crossings) <= 1 and crossings[-30:] == [0] * 30
    assert result.most_self_crossings == (max(crossings), first + 1 + int(np.argmax(crossings)))
    assert f"{max(crossings)} edges through the cloth at frame {result.most_self_crossings[1]} (none at the end)" \
        in result.summary()
    apart = dataclasses.replace(model, self_collision_triangles=np.zeros((0, 3), dtype=np.int32))
    solver = Solver(apart, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu")
    for _ in range(12):
        solver.step_frame()
    assert count_self_crossings(solver.positions(), model.self_collision_triangles) > 500


def test_a_frame_graph_with_self_collision_steps_as_its_launches_do():
    # The BVH's boxes and refit go into the captured frame (Warp's CPU graph records a
    # wp.Bvh refit): 12 frames of the layers sample, cloths in contact, the same bit for bit.
    scene = read_stage(str(SAMPLES / "layers.usda"))
    model = build_model(scene)
    positions = []
    for use_graph in (True, False):
        solver = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu",
                        use_graph=use_graph, contact_strain_limit=scene.settings.contact_strain_limit)
        for _ in range(12):
            solver.step_frame()
        assert (solver._graph is not None) == use_graph
        positions.append(solver.positions())
    assert np.array_equal(*positions)
    assert np.abs(positions[0] - model.particle_position).max() > 0.2  # they fell onto the ball


def test_a_contact_distance_of_many_edges_gets_a_warning_naming_the_prim(tmp_path):
    # 10 mm between layers on a 41 x 41 grid 10 cm wide (2.5 mm edges): each point would test
    # every triangle within 4 edges. The layers sample (2.7 cm edges) gets none.
    stage = new_stage(tmp_path / "fine.usda", frames=(1, 2))
    add_grid_cloth(stage, "/Fine", 41, 41, 0.1, selfCollision=True)
    stage.GetRootLayer().Save()
    assert read_stage(str(tmp_path / "fine.usda")).warnings == [
        "/Fine: cloth:selfCollision keeps 10 mm between layers, 4.0x its edges (2.5 mm): each point tests every "
        "triangle that near (slow); a cloth:thickness near half an edge keeps it cheap"]
    assert read_stage(str(SAMPLES / "layers.usda")).warnings == []
