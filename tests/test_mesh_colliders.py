"""Triangle-mesh colliders: closest point, inside/outside, sidedness, and fast motion."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import add_grid_cloth, add_mesh, corrugated_roof_height, corrugated_roof_stage, folded_sheet, new_stage
from pxr import Gf, Sdf, Usd, UsdGeom

from usdcloth.shapes import box_mesh, lumpy_sphere, quad_grid
from usdcloth.kernels.mesh_collide import SIDE_ONLY
from usdcloth.coincidence import first_at_each_position, first_of_repeats
from usdcloth.mesh_topology import enclosed_volume, is_closed_mesh, orient_consistently, piece_labels
from usdcloth.mesh_topology import boundary_sides, joined_across_gaps, oriented_across_seams
from usdcloth.mesh_topology import orient_shells_outwards
from usdcloth.mesh_topology import triangle_pieces, welded_triangles, winding_number
from usdcloth.model import particle_model
from usdcloth.polygons import triangulate
from usdcloth.scene import Collider, ColliderShape
from usdcloth.simulate import simulate
from usdcloth.solver import Solver

G = np.array([0.0, -9.81, 0.0])


def mesh_collider(points, counts, indices, thickness=0.0, friction=0.0, translation=(0, 0, 0)):
    return Collider("/Mesh", ColliderShape.MESH, np.eye(3), np.asarray(translation, float), np.zeros(3),
                    thickness, friction, mesh_points=np.asarray(points, float),
                    mesh_triangles=triangulate(np.asarray(counts), np.asarray(indices)))


def settle(start, collider, frames=24, velocity=(0, 0, 0), gravity=G, thickness=0.02):
    model = particle_model([start], masses=[1.0], velocities=[velocity], gravity=gravity, thickness=thickness,
                           colliders=[collider])
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    for _ in range(frames):
        solver.step_frame()
    return solver.positions()[0].astype(float), model


def test_an_open_meshs_faces_are_oriented_consistently_and_a_consistent_one_is_left_as_it_is():
    _, counts, indices = quad_grid(6, 5, 1.0, 1.0)
    triangles = triangulate(counts, indices)
    assert orient_consistently(triangles) is triangles
    scrambled = triangles.copy()
    reversed_ = np.random.default_rng(0).uniform(size=len(triangles)) < 0.5
    scrambled[reversed_] = scrambled[reversed_][:, [0, 2, 1]]
    oriented = orient_consistently(scrambled)
    # Every shared edge runs one way in one triangle and the other way in the other: no
    # directed edge twice; the first triangle keeps its winding, so all are as authored.
    directed = np.stack([oriented.reshape(-1), np.roll(oriented, -1, axis=1).reshape(-1)], axis=1)
    assert len(np.unique(directed, axis=0)) == len(directed)
    np.testing.assert_array_equal(oriented, triangles if not reversed_[0] else triangles[:, [0, 2, 1]])
    # Two separate pieces are each oriented on their own.
    two = np.concatenate([scrambled, scrambled + triangles.max() + 1])
    assert (orient_consistently(two)[:len(scrambled)] == oriented).all()


def test_piece_labels_give_each_item_the_smallest_item_joined_to_it():
    # 0 and 2 alone; 5 - 3 - 1 a chain given out of order; 6 - 4.
    labels = piece_labels(7, np.array([5, 3, 6]), np.array([3, 1, 4]))
    assert labels.tolist() == [0, 1, 2, 1, 4, 1, 4]
    # A long chain joined back to front, its pairs shuffled: every item's label is 0.
    order = np.random.default_rng(1).permutation(999)
    assert (piece_labels(1000, np.arange(1, 1000)[order], np.arange(999)[order]) == 0).all()


def test_a_meshs_pieces_are_joined_by_edges_two_triangles_share_running_opposite_ways():
    _, counts, indices = quad_grid(6, 5, 1.0, 1.0)
    grid = triangulate(counts, indices)
    assert (triangle_pieces(grid) == 0).all()
    two = triangle_pieces(np.concatenate([grid, grid + grid.max() + 1]))  # two sheets
    assert (two[:len(grid)] == 0).all() and (two[len(grid):] == len(grid)).all()
    # Two sheets that share one corner point only: no edge joins them.
    corner = grid.max()
    other = np.where(grid == 0, corner, grid + corner + 1)
    assert len(np.unique(triangle_pieces(np.concatenate([grid, other])))) == 2
    # Faces reversed here and there split the sheet where they disagree, until oriented.
    scrambled = grid.copy()
    scrambled[::3] = scrambled[::3][:, [0, 2, 1]]
    assert len(np.unique(triangle_pieces(scrambled))) > 1
    assert (triangle_pieces(orient_consistently(scrambled)) == 0).all()


def panel(columns: int, rows: int, corner, along, across, facing_up: bool = True):
    """A flat panel of columns x rows points from ``corner`` [m], ``along`` and ``across`` its
    sides [m], as (points, triangles); facing ``along x across``, or the other way."""
    grid, counts, indices = quad_grid(columns, rows, 1.0, 1.0)
    u, v = grid[:, 0] + 0.5, 0.5 - grid[:, 1]  # 0..1 each way
    points = np.asarray(corner, float) + u[:, None] * np.asarray(along, float) + v[:, None] * np.asarray(across, float)
    triangles = triangulate(counts, indices)
    corners = points[triangles]
    up = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]) @ np.cross(along, across) > 0
    triangles = np.where(up[:, None] == facing_up, triangles, triangles[:, [0, 2, 1]])
    return points, triangles


def panels(*parts):
    """The panels (points, triangles) as one mesh."""
    offsets = np.cumsum([0] + [len(p) for p, _ in parts])
    return np.concatenate([p for p, _ in parts]), np.concatenate([t + o for (_, t), o in zip(parts, offsets)])


def test_a_meshs_boundary_is_the_sides_no_other_triangle_shares():
    _, triangles = panel(4, 3, (0, 0, 0), (1, 0, 0), (0, 0, -1))  # 3 x 2 quads: 10 boundary edges
    sides = boundary_sides(triangles)
    ends = np.sort(np.stack([triangles.reshape(-1)[sides], np.roll(triangles, -1, axis=1).reshape(-1)[sides]]), axis=0)
    rim = {(0, 1), (1, 2), (2, 3), (8, 9), (9, 10), (10, 11), (0, 4), (4, 8), (3, 7), (7, 11)}  # points row by row
    assert len(sides) == 10 and set(map(tuple, ends.T.tolist())) == rim


@pytest.mark.parametrize("second_up", [True, False], ids=["as-the-first", "upside-down"])
@pytest.mark.parametrize("rows", [5, 8], ids=["same-points", "other-points"])
def test_two_panels_a_hair_apart_are_joined_and_turned_to_agree_within_the_gap(second_up, rows):
    # Two 1 m floor panels facing +y, the second 1 mm beyond the first along x, its points along
    # the seam the first's (5) or others (8: every edge beside a longer or shorter one).
    first = panel(5, 5, (0, 0, 0), (1, 0, 0), (0, 0, -1))
    second = panel(5, rows, (1.001, 0, 0), (1, 0, 0), (0, 0, -1), facing_up=second_up)
    points, triangles = panels(first, second)
    count = len(first[1])
    for gap, joined in [(0.005, True), (0.0005, False)]:
        oriented, pieces, welded, closed, gap_sides = oriented_across_seams(points, triangles, gap)
        assert not closed
        assert (welded[:count] == 0).all() and (welded[count:] == count).all()
        assert (pieces == 0).all() if joined else (pieces[:count] == 0).all() and (pieces[count:] == count).all()
        corners = points[oriented]
        up = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])[:, 1] > 0
        assert up[:count].all() and (up[count:].all() if joined or second_up else not up[count:].any())
        # The sides along the seam, the first's at x = 1 and the second's at x = 1.001, and only
        # those, run along the gap (of the turned triangles, as turned): none where nothing joined.
        seam_x = np.where(np.arange(len(triangles)) < count, 1.0, 1.001)[:, None]
        on_seam = [np.isclose(corners[:, k, 0], seam_x[:, 0]) & np.isclose(corners[:, (k + 1) % 3, 0], seam_x[:, 0])
                   for k in range(3)]
        expected = sum(on_seam[k].astype(np.int32) << k for k in range(3))
        assert np.array_equal(gap_sides, expected if joined else np.zeros(len(triangles)))
        assert (expected > 0).sum() == 4 + (rows - 1)  # a triangle a quad along each side of the seam


def test_panels_across_a_gap_join_at_a_corner_not_stacked_face_to_face():
    # A box's top and side as two panels 1 mm apart at their edge (a 90-degree corner: joined),
    # the side authored facing in (turned out with the top); a second floor 3 mm below the first,
    # its edges beside the first's but its face on the first's (stacked: not one surface).
    top = panel(4, 4, (0, 1, 0), (1, 0, 0), (0, 0, -1))  # facing +y
    side = panel(4, 4, (1.001, 0.999, 0), (0, -1, 0), (0, 0, -1), facing_up=False)  # facing -x
    points, triangles = panels(top, side)
    oriented, pieces, _, _, _ = oriented_across_seams(points, triangles, 0.005)
    assert (pieces == 0).all()
    corners = points[oriented]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (normals[:len(top[1]), 1] > 0).all() and (normals[len(top[1]):, 0] > 0).all()
    below = panel(4, 4, (0, 0.997, 0), (1, 0, 0), (0, 0, -1))
    turned, pieces, _ = joined_across_gaps(*panels(top, below), triangle_pieces(panels(top, below)[1]), 0.005)
    assert not turned.any() and len(np.unique(pieces)) == 2


def test_rigid_mesh_colliders_that_meet_merge_into_one_surface_and_the_others_stay_apart(monkeypatch):
    # Floor panels 1 m square, each a collider of its own. The second one's points are local, and
    # its pose puts it beside the first: touching it (coincident points in world space), 1 mm
    # away (inside the 5 mm contact distance) or 1 cm away. Meeting, the two are one collider (the
    # first's place and path) of both meshes in world space, one piece; 1 cm apart, or with
    # another friction, or moving otherwise, they stay two.
    from usdcloth.mesh_colliders import joined_mesh_colliders

    def floor(path, corner, friction=0.0, poses=1, shift=(0.0, 0.0, 0.0)):
        points, triangles = panel(5, 5, (0, 0, 0), (1, 0, 0), (0, 0, -1))
        moves = np.asarray(corner, float) + np.outer(np.arange(poses), shift)
        return Collider(path, ColliderShape.MESH, np.repeat(np.eye(3)[None], poses, axis=0), moves, np.zeros(3),
                        0.0, friction, mesh_points=points, mesh_triangles=triangles)

    ball = Collider("/Ball", ColliderShape.SPHERE, np.eye(3), np.zeros(3), np.array([0.1, 0, 0]), 0.0, 0.5)
    for gap, joined in [(0.0, True), (0.001, True), (0.01, False)]:
        colliders = [floor("/A", (0, 0, 0)), ball, floor("/B", (1.0 + gap, 0, 0))]
        result = joined_mesh_colliders(colliders, 0.005)
        assert [c.path for c in result] == (["/A", "/Ball"] if joined else ["/A", "/Ball", "/B"])
        if joined:
            merged = result[0]
            assert merged.merged_paths == ("/A", "/B") and len(merged.mesh_triangles) == 64
            np.testing.assert_allclose(merged.mesh_points[25:].min(axis=0), [1.0 + gap, 0, -1.0])
            model = particle_model([[0.5, 0.1, -0.5]], masses=[1.0], thickness=0.005, colliders=colliders)
            assert len(model.mesh_colliders) == 1 and len(np.unique(model.mesh_colliders[0].mesh_pieces)) == 1
    for second in [floor("/B", (1, 0, 0), friction=0.5), floor("/B", (1, 0, 0), poses=3, shift=(0, 0.1, 0))]:
        assert len(joined_mesh_colliders([floor("/A", (0, 0, 0)), second], 0.005)) == 2
    # Moving together, under the same poses, the second's points beside the first's: one, in their
    # own frame. So too where the second's own frame sits 1 m along x and turned 90 degrees about
    # y in the first's, both carried by one motion (a rising, turning parent): its points go into
    # the first's frame.
    first = floor("/A", (0, 0, 0), poses=3, shift=(0, 0.1, 0))
    beside = replace(floor("/B", (0, 0, 0), poses=3, shift=(0, 0.1, 0)), mesh_points=first.mesh_points + [1, 0, 0])
    moving = joined_mesh_colliders([first, beside], 0.005)
    assert len(moving) == 1 and moving[0].merged_paths == ("/A", "/B") and len(moving[0].rotations) == 3
    np.testing.assert_allclose(moving[0].mesh_points[25:], first.mesh_points + [1, 0, 0])
    turn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # local x -> -z, local z -> x
    spin = [np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]) for a in (0.0, 0.3, 0.6)]
    rise = np.array([[0, 0, 0], [0, 0.1, 0], [0, 0.2, 0]])
    parent = replace(first, rotations=np.array(spin), translations=rise)
    offset = replace(beside, mesh_points=first.mesh_points @ turn,  # in its own frame: turned back
                     rotations=np.array([r @ turn for r in spin]),
                     translations=rise + np.array([r @ [1.0, 0, 0] for r in spin]))
    together = joined_mesh_colliders([parent, offset], 0.005)
    assert len(together) == 1 and together[0].merged_paths == ("/A", "/B")
    np.testing.assert_allclose(together[0].mesh_points[25:], first.mesh_points + [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(together[0].rotations, parent.rotations)
    apart = replace(offset, translations=offset.translations + [[0, 0, 0], [0, 0.01, 0], [0, 0.02, 0]])
    assert len(joined_mesh_colliders([parent, apart], 0.005)) == 2  # the second rises faster: not one body
    # Together more triangles than a mesh collider can have (here, with the limit lowered to 40): apart.
    import usdcloth.mesh_colliders as mesh_colliders_module

    monkeypatch.setattr(mesh_colliders_module, "MESH_COLLIDER_TRIANGLES_MOST", 40)
    assert len(joined_mesh_colliders([floor("/A", (0, 0, 0)), floor("/B", (1, 0, 0))], 0.005)) == 2


def test_a_box_of_six_face_prims_is_one_closed_mesh_that_pushes_out_a_point_started_inside():
    # Each face of box_mesh() a collider of its own (4 points each): merged where they meet, the
    # six are one closed box, which has an inside (each face alone is an open quad: a point
    # inside the box stayed inside).
    points, counts, indices = box_mesh()
    faces = [replace(mesh_collider(np.asarray(points, float)[quad], [4], [0, 1, 2, 3]), path=f"/Box/Face{k}")
             for k, quad in enumerate(np.reshape(indices, (6, 4)))]
    model = particle_model([[0.1, 0.3, 0.0]], masses=[1.0], gravity=(0, 0, 0), thickness=0.02, colliders=faces)
    box, = model.mesh_colliders
    assert box.mesh_closed and box.merged_paths == tuple(f"/Box/Face{k}" for k in range(6))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    solver.step_frame()
    np.testing.assert_allclose(solver.positions()[0], [0.1, 0.5 + 0.02, 0.0], atol=1e-5)
    assert solver.started_inside() == [("/Box/Face0 (and the 5 meshes it meets)", 1)]


def test_a_mesh_collider_of_more_triangles_than_a_contact_code_holds_is_refused_naming_it(monkeypatch):
    import usdcloth.mesh_colliders as mesh_colliders_module
    from usdcloth.errors import UsdClothError

    assert 2 * mesh_colliders_module.MESH_COLLIDER_TRIANGLES_MOST == SIDE_ONLY  # every code 2 face + side below it
    monkeypatch.setattr(mesh_colliders_module, "MESH_COLLIDER_TRIANGLES_MOST", 11)  # a box has 12
    with pytest.raises(UsdClothError, match="12 triangles, more than the 11 a mesh collider can have") as error:
        particle_model([[0.0, 2.0, 0.0]], masses=[1.0], colliders=[mesh_collider(*box_mesh())])
    assert error.value.prim == "/Mesh" and error.value.attribute == "faceVertexCounts"
    monkeypatch.setattr(mesh_colliders_module, "MESH_COLLIDER_TRIANGLES_MOST", 12)
    assert particle_model([[0.0, 2.0, 0.0]], masses=[1.0], colliders=[mesh_collider(*box_mesh())]).colliders


def test_first_of_repeats_gives_each_row_the_first_row_equal_to_it():
    rows = np.array([[1, 2, 3], [3, 4, 5], [1, 2, 3], [0, 0, 0], [3, 4, 5], [1, 2, 3]])
    assert first_of_repeats(rows).tolist() == [0, 1, 0, 3, 1, 0]
    assert first_of_repeats(rows * 2 ** 40).tolist() == [0, 1, 0, 3, 1, 0]  # past one int64 key a row
    assert first_of_repeats(np.zeros((0, 3), dtype=int)).tolist() == []


def test_first_at_each_position_groups_points_by_value_zero_and_minus_zero_as_one():
    points = np.array([[0.0, 1, 2], [-0.0, 1, 2], [1, 2, 3], [0, 1, 2.001], [1, 2, 3], [0, -0.0, 0], [0, 0, 0]])
    assert first_at_each_position(points).tolist() == [0, 0, 2, 3, 2, 5, 5]
    assert first_at_each_position(points.astype(np.float32)).tolist() == [0, 0, 2, 3, 2, 5, 5]


@pytest.mark.parametrize("copy", ["same-way", "reversed"])
def test_a_repeated_triangle_follows_the_one_it_repeats(copy):
    # A grid and a box, each triangle followed by a copy (as authored, or reversed: a double-sided
    # card): every edge on four faces. Each repeat takes its first's piece and faces its way, so
    # the grid is one piece facing one way and the box a closed one (before: a piece a triangle,
    # open).
    _, counts, indices = quad_grid(5, 4, 1.0, 1.0)
    grid = triangulate(counts, indices)
    box_points, box_counts, box_indices = box_mesh()
    box = triangulate(np.asarray(box_counts), np.asarray(box_indices))
    for points, triangles, closed in [(quad_grid(5, 4, 1.0, 1.0)[0], grid, False), (box_points, box, True)]:
        repeats = triangles[:, ::-1] if copy == "reversed" else triangles
        doubled = np.stack([triangles, repeats], axis=1).reshape(-1, 3)
        seamed = oriented_across_seams(np.asarray(points, float), doubled)
        assert (seamed.pieces == 0).all() and seamed.closed == closed
        corners = np.asarray(points, float)[seamed.triangles]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        np.testing.assert_allclose(normals[1::2], normals[0::2], atol=1e-12)  # each repeat as its first


def test_box_mesh_is_closed_and_a_grid_is_not():
    points, counts, indices = box_mesh()
    assert is_closed_mesh(triangulate(np.array(counts), indices))
    _, counts, indices = quad_grid(4, 4, 1.0, 1.0)
    assert not is_closed_mesh(triangulate(counts, indices))


def box_faces_apart():
    """``box_mesh()`` as a Collider with each face on points of its own (24, none shared)."""
    points, counts, indices = box_mesh()
    return mesh_collider(np.asarray(points, float)[np.ravel(indices)], np.full(6, 4), np.arange(24))


def test_a_box_with_each_face_on_points_of_its_own_is_closed_and_pushes_out_a_point_started_inside():
    # As exported with hard edges: 24 points, none shared. Read as open (its own edges each on one
    # face), the box left a point that started inside it falling inside (y = 0.17 after 2 frames).
    x, model = settle([0.1, 0.2, -0.1], box_faces_apart(), frames=2)
    assert model.colliders[0].mesh_closed
    np.testing.assert_allclose(x, [0.1, 0.5 + 0.02, -0.1], atol=1e-5)
    # Two boxes in one mesh touching along an edge: taken as one there, that edge is on four faces,
    # but each box's own edges are on two: closed, as before.
    touching, triangles = cube_meshes((0.5, (0, 0, 0), False), (0.5, (1, 1, 0), False))  # 1 m cubes
    assert not is_closed_mesh(welded_triangles(touching, triangles))
    assert oriented_across_seams(touching, triangles).closed


def sphere_with_holes(volume: str, holes: bool = True):
    """A 0.5 m sphere mesh collider (``lumpy_sphere``, no lumps), its bottom cap of 32 triangles
    taken off (a hole 0.1 m across at y = -0.49) and two quads by the equator, or whole; read as
    cloth:collider:meshVolume ``volume``."""
    points, counts, indices = lumpy_sphere(32, 16, 0.5, 0.0)
    triangles = triangulate(counts, indices)
    if holes:
        triangles = np.delete(triangles[:-32], [200, 201, 300, 301], axis=0)
    return replace(mesh_collider(points, np.full(len(triangles), 3), triangles.ravel()), mesh_volume=volume)


@pytest.mark.parametrize("start", [[0.05, 0.46, 0.0], [0.0, -0.3, 0.0], [0.02, -0.45, 0.0]],
                         ids=["under-the-top", "above-the-hole", "in-the-hole's-mouth"])
def test_a_sphere_with_holes_read_as_a_solid_pushes_out_a_point_that_started_inside_it(start):
    # Open by its edges, the sphere keeps each point on the side it started on: inside. Read as a
    # solid (cloth:collider:meshVolume), the first frame's inside test takes the winding number,
    # which a ray through a hole does not fool: the point goes out through the nearest surface (by
    # the hole, its rim) and on to the contact distance from every face there, its start with it,
    # so it gains no velocity (pushed out past a face beside the rim but not its start, the one in
    # the hole's mouth left at 0.71 m/s).
    x, model = settle(start, sphere_with_holes("auto"), frames=3, gravity=(0, 0, 0), thickness=0.01)
    assert not model.colliders[0].mesh_closed and np.linalg.norm(x) < 0.49
    x, model = settle(start, sphere_with_holes("solid"), frames=1, gravity=(0, 0, 0), thickness=0.01)
    sphere = model.colliders[0]
    assert sphere.mesh_closed and sphere.mesh_holes
    assert abs(winding_number(sphere.mesh_points, sphere.mesh_triangles, x)) < 0.5  # out
    later, _ = settle(start, sphere_with_holes("solid"), frames=3, gravity=(0, 0, 0), thickness=0.01)
    np.testing.assert_allclose(later, x, atol=1e-6)  # and at rest there
    if start[1] > 0:  # under the top: straight out, the contact distance off the faceted surface
        assert 0.5 < np.linalg.norm(x) < 0.5 + 0.01 + 1e-4
        np.testing.assert_allclose(x / np.linalg.norm(x), np.asarray(start) / np.linalg.norm(start), atol=0.01)


def test_a_closed_sphere_read_as_a_shell_keeps_a_point_inside_it_on_its_floor():
    # Cloth in a closed container: as a solid (auto) the point inside is pushed out of the sphere
    # in the first frame; as a shell it falls onto the inside of the floor and rests there.
    x, model = settle([0.1, 0.0, 0.0], sphere_with_holes("auto", holes=False), frames=3)
    assert model.colliders[0].mesh_closed and np.linalg.norm(x) > 0.5
    x, model = settle([0.1, 0.0, 0.0], sphere_with_holes("shell", holes=False), frames=48)
    assert not model.colliders[0].mesh_closed
    assert 0.5 - 0.02 - 2e-3 < np.linalg.norm(x) < 0.5 - 0.02 + 1e-4 and x[1] < -0.4  # the thickness off it


def test_a_point_falling_on_the_inside_out_one_of_two_boxes_in_one_mesh_rests_on_its_top():
    # While a closed mesh was turned as a whole (by its total volume) the inside-out box of the
    # two caught the point inside it, resting on its floor at y = -0.49.
    points, triangles = cube_meshes((0.5, (0, 0, 0), False), (0.5, (2, 0, 0), True))
    x, model = settle([2.1, 1.0, -0.2], mesh_collider(points, np.full(len(triangles), 3), triangles.ravel()))
    assert model.colliders[0].mesh_closed
    np.testing.assert_allclose(x, [2.1, 0.5 + 0.02, -0.2], atol=2e-4)


@pytest.mark.parametrize("faces", ["as authored", "inside out", "two reversed"])
def test_point_falling_on_a_closed_box_mesh_rests_at_its_thickness_above_the_top(faces):
    # Inside out (every face reversed, its normals pointing in), the box caught the point inside
    # it, resting on its floor at y = -0.48, before the model turned a closed mesh's faces out.
    points, counts, indices = box_mesh()
    quads = np.asarray(indices).reshape(-1, 4)
    if faces == "inside out":
        quads = quads[:, ::-1]
    elif faces == "two reversed":
        quads[[2, 4]] = quads[[2, 4], ::-1]
    x, model = settle([0.1, 1.0, -0.2], mesh_collider(points, counts, quads.reshape(-1)))
    assert model.colliders[0].mesh_closed
    assert enclosed_volume(model.colliders[0].mesh_points, model.colliders[0].mesh_triangles) == pytest.approx(1.0)
    np.testing.assert_allclose(x, [0.1, 0.5 + 0.02, -0.2], atol=2e-4)


def cube_meshes(*cubes):
    """(points, triangles) of one mesh of cubes, each (half extent [m], centre, inside out)."""
    points, counts, indices = box_mesh((1.0, 1.0, 1.0))
    triangles = triangulate(np.array(counts), np.array(indices))
    return (np.concatenate([points * half + np.asarray(centre, float) for half, centre, _ in cubes]),
            np.concatenate([(triangles[:, [0, 2, 1]] if inside_out else triangles) + 8 * k
                            for k, (_, _, inside_out) in enumerate(cubes)]))


def test_a_closed_surfaces_winding_number_is_one_inside_and_zero_outside():
    points, counts, indices = box_mesh()
    triangles = triangulate(np.array(counts), np.array(indices))
    assert winding_number(points, triangles, np.array([0.1, -0.2, 0.3])) == pytest.approx(1.0, abs=1e-12)
    assert winding_number(points, triangles[:, [0, 2, 1]], np.zeros(3)) == pytest.approx(-1.0, abs=1e-12)
    assert winding_number(points, triangles, np.array([0.7, 0.0, 0.0])) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("cubes, volumes", [
    ([(0.5, (0, 0, 0), False), (0.5, (2, 0, 0), True)], [1.0, 1.0]),  # side by side, one inside out
    ([(1.0, (0, 0, 0), False), (0.5, (0, 0, 0), False)], [8.0, -1.0]),  # a cavity: its wall faces in
    ([(1.5, (0, 0, 0), True), (1.0, (0, 0, 0), False), (0.5, (0, 0, 0), True)], [27.0, -8.0, 1.0]),  # a box in it
    ([(0.5, (0, 0, 0), False), (0.5, (0.5, 0.3, 0), False)], [1.0, 1.0]),  # intersecting, as merged parts
], ids=["side by side", "a cavity", "a box in a cavity", "intersecting"])
def test_each_shell_of_a_closed_mesh_faces_away_from_the_solid_it_bounds(cubes, volumes):
    points, triangles = cube_meshes(*cubes)
    pieces = triangle_pieces(triangles)
    turned = orient_shells_outwards(points, triangles, pieces)
    assert [enclosed_volume(points, turned[pieces == p]) for p in np.unique(pieces)] == pytest.approx(volumes)


def points_on_a_box_shell(count, half, distance, rng):
    """``count`` points ``distance`` [m] (less up to 2 um) outside a cube of half extent ``half``,
    over its faces, edges and corners, half of them within 30 um of a face's boundary."""
    surface = rng.uniform(-half, half, (count, 3))
    on_face = np.zeros((count, 3), bool)
    for i, faces in enumerate(rng.integers(1, 4, count)):  # 1: a face, 2: an edge, 3: a corner
        on_face[i, rng.choice(3, faces, replace=False)] = True
    side = np.where(rng.uniform(size=(count, 3)) < 0.5, -1.0, 1.0)
    near_boundary = ~on_face & (rng.uniform(size=(count, 3)) < 0.5)
    surface = np.where(on_face, side * half, surface)
    surface = np.where(near_boundary, np.sign(surface) * (half - rng.uniform(0, 3e-5, (count, 3))), surface)
    outward = np.where(on_face, side, 0.0)
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    return surface + outward * (distance - rng.uniform(0, 2e-6, (count, 1)))


@pytest.mark.parametrize("faces", ["sharing-points", "each-on-its-own"])
def test_points_resting_a_hair_inside_a_box_meshs_contact_distance_move_as_on_the_analytic_box(faces):
    # Over faces, edges and corners, many within 30 um of a face's boundary: at an edge or a
    # corner the faces' distances tie to round-off and the query returns any of them. Pushed
    # along the normal of a face the point lay a hair behind (over another face), 47 of these
    # 1000 went the 2 cm contact distance sideways in a substep, up to 20 cm in the frame. The
    # box with each face on points of its own is closed too, and moves them the same.
    count, half, thickness = 1000, 0.5, 0.02
    starts = points_on_a_box_shell(count, half, thickness, np.random.default_rng(0))

    def one_frame(collider):
        model = particle_model(list(starts), masses=[1.0] * count, velocities=[(0, 0, 0)] * count,
                               gravity=(0, 0, 0), thickness=thickness, friction=0.0, colliders=[collider])
        solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
        solver.step_frame()
        return solver.positions().astype(float)

    on_mesh = one_frame(mesh_collider(*box_mesh()) if faces == "sharing-points" else box_faces_apart())
    on_box = one_frame(Collider("/Box", ColliderShape.BOX, np.eye(3), np.zeros(3), np.full(3, half), 0.0, 0.0))
    assert np.linalg.norm(on_box - starts, axis=1).max() < 3e-5  # out to the contact distance, no further
    np.testing.assert_allclose(on_mesh, on_box, atol=2e-6)


def test_points_resting_on_a_closed_mesh_a_hair_from_its_edge_stay_where_they_rest():
    # Over the top face, 0.1-20 um inside its edge with the +x side, under gravity: 14 of these
    # 64 went 2 cm sideways and slid off when the side face's normal pushed them.
    rng = np.random.default_rng(0)
    count, thickness = 64, 0.02
    starts = np.stack([0.5 - rng.uniform(1e-7, 2e-5, count), np.full(count, 0.5 + thickness),
                       rng.uniform(-0.4, 0.4, count)], axis=1)
    model = particle_model(list(starts), masses=[1.0] * count, velocities=[(0, 0, 0)] * count, gravity=G,
                           thickness=thickness, colliders=[mesh_collider(*box_mesh())])
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    for _ in range(6):
        solver.step_frame()
        np.testing.assert_allclose(solver.positions(), starts, atol=1e-6)


@pytest.mark.parametrize("start, expected", [
    ([0.1, 0.3, 0.0], [0.1, 0.5 + 0.02, 0.0]),   # nearest face: the top
    ([-0.45, 0.0, 0.1], [-0.5 - 0.02, 0.0, 0.1]),  # nearest face: -x
])
def test_point_starting_inside_a_closed_mesh_leaves_through_the_nearest_face_without_velocity(start, expected):
    x, _ = settle(start, mesh_collider(*box_mesh()), frames=1, gravity=(0, 0, 0))
    np.testing.assert_allclose(x, expected, atol=1e-5)
    x, _ = settle(start, mesh_collider(*box_mesh()), frames=6, gravity=(0, 0, 0))
    np.testing.assert_allclose(x, expected, atol=1e-5)  # and it stays there: no velocity was added


@pytest.mark.parametrize("strain_limit", [False, True], ids=["one-pass", "with-the-frictionless-pass"])
def test_the_points_a_closed_mesh_pushes_out_in_the_first_frame_are_counted_once_each(strain_limit):
    # Three points inside the box (one deep, two a hair under its top, beyond the contact
    # distance) and two outside it, one resting within the contact distance of its top. Only
    # the first pass of the first frame counts (the frictionless pass after the strain limit
    # and the substeps after it push again where they must): three, and still three frames on.
    starts = [[0.0, 0.0, 0.0], [0.2, 0.45, 0.1], [-0.3, 0.45, -0.2], [0.0, 0.51, 0.0], [2.0, 0.0, 0.0]]
    model = particle_model(starts, masses=[1.0] * 5, gravity=G, thickness=0.02,
                           colliders=[mesh_collider(*box_mesh())])
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", contact_strain_limit=strain_limit)
    assert solver.started_inside() == []  # nothing stepped yet
    for _ in range(3):
        solver.step_frame()
        assert solver.started_inside() == [("/Mesh", 3)]
    # A point outside every closed mesh, or an open mesh (no inside): nothing to say.
    outside = particle_model([[2.0, 0.0, 0.0]], masses=[1.0], gravity=G, thickness=0.02,
                             colliders=[mesh_collider(*box_mesh())])
    solver = Solver(outside, frame_dt=1 / 24, substeps=10, device="cpu")
    solver.step_frame()
    assert solver.started_inside() == []
    points, counts, indices = quad_grid(5, 5, 2.0, 2.0)
    sheet = particle_model([[0.2, -0.5, 0.1]], masses=[1.0], gravity=G, thickness=0.02,
                           colliders=[mesh_collider(points[:, [0, 2, 1]], counts, indices)])
    solver = Solver(sheet, frame_dt=1 / 24, substeps=10, device="cpu")
    solver.step_frame()
    assert solver.started_inside() == []


def test_the_first_frame_stepped_looks_for_points_inside_whatever_its_index_and_no_later_frame_does(monkeypatch):
    # Only a point that starts the run inside can be there, so the inside check is a kernel
    # of its own, launched in the first frame a solver steps (here the run's sixth), one
    # launch before each mesh pass; the frames after run the mesh pass alone.
    import warp as wp

    model = particle_model([[0.1, 0.3, 0.0]], masses=[1.0], velocities=[[0, 0, 0]], gravity=(0, 0, 0),
                           thickness=0.02, colliders=[mesh_collider(*box_mesh())])
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", use_graph=False)
    solver.set_frame(5)
    launched = []
    launch = wp.launch
    monkeypatch.setattr(wp, "launch", lambda kernel, *args, **kwargs: (launched.append(kernel.key),
                                                                      launch(kernel, *args, **kwargs)))
    per_frame = []
    for _ in range(2):
        launched.clear()
        solver.step_frame()
        per_frame.append((launched.count("push_out_started_inside"), launched.count("collide_meshes")))
    assert per_frame == [(10, 10), (0, 10)]
    np.testing.assert_allclose(solver.positions()[0], [0.1, 0.5 + 0.02, 0.0], atol=1e-5)
    # An open mesh has no inside: its first frame launches the mesh pass alone.
    points, counts, indices = quad_grid(5, 5, 2.0, 2.0)
    sheet = particle_model([[0.2, 0.5, 0.1]], masses=[1.0], velocities=[[0, 0, 0]], gravity=G, thickness=0.02,
                           colliders=[mesh_collider(points[:, [0, 2, 1]], counts, indices)])
    launched.clear()
    Solver(sheet, frame_dt=1 / 24, substeps=10, device="cpu", use_graph=False).step_frame()
    assert (launched.count("push_out_started_inside"), launched.count("collide_meshes")) == (0, 10)


def test_open_mesh_keeps_each_point_on_the_side_it_started_on():
    points, counts, indices = quad_grid(5, 5, 2.0, 2.0)
    sheet = points[:, [0, 2, 1]]  # the grid laid flat in XZ at y = 0; its normal points down
    above, _ = settle([0.2, 0.5, 0.1], mesh_collider(sheet, counts, indices))
    np.testing.assert_allclose(above, [0.2, 0.02, 0.1], atol=2e-4)
    # Thrown up from below at 20 m/s: it must not pass through the sheet.
    below, _ = settle([0.2, -0.3, 0.1], mesh_collider(sheet, counts, indices), frames=3, velocity=(0, 20.0, 0))
    assert below[1] < -0.02 + 1e-4


@pytest.mark.parametrize("second_slope", [[1, 4, 5, 2], [1, 2, 5, 4]], ids=["as one surface", "reversed"])
def test_points_sliding_over_an_open_meshs_ridge_stay_on_its_side(second_slope):
    # An open roof, a 90-degree ridge along z (its second slope authored either way round: the
    # model orients an open mesh's faces consistently). Each point rests at the contact distance
    # over one slope, within 30 um of the ridge, sliding slowly uphill along it. At the ridge the
    # two faces' distances tie to round-off; when a point's side was that of the returned face's
    # plane, a start a hair behind the other face's plane read as its back, and 50 of these 2000
    # were pushed through the roof and fell away.
    roof = [(-0.5, 0, -0.5), (0, 0.5, -0.5), (0.5, 0, -0.5), (-0.5, 0, 0.5), (0, 0.5, 0.5), (0.5, 0, 0.5)]
    rng = np.random.default_rng(0)
    count, thickness, r = 2000, 0.02, np.sqrt(0.5)
    slope = np.where(rng.uniform(size=count) < 0.5, -1.0, 1.0)  # -1: the -x slope, +1: the +x one
    from_ridge = rng.uniform(0, 3e-5, count)
    z = rng.uniform(-0.4, 0.4, count)
    downhill = np.stack([slope * r, np.full(count, -r), np.zeros(count)], axis=1)
    normal = np.stack([slope * r, np.full(count, r), np.zeros(count)], axis=1)
    starts = (np.stack([np.zeros(count), np.full(count, 0.5), z], axis=1) + downhill * from_ridge[:, None]
              + normal * (thickness - rng.uniform(0, 2e-6, (count, 1))))
    velocities = -downhill * rng.uniform(0.005, 0.3, (count, 1))
    model = particle_model(list(starts), masses=[1.0] * count, velocities=list(velocities), gravity=(0, 0, 0),
                           thickness=thickness, friction=0.5,
                           colliders=[mesh_collider(roof, [4, 4], [0, 3, 4, 1] + second_slope)])
    assert not model.colliders[0].mesh_closed
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    solver.step_frame()
    x = solver.positions().astype(float)
    assert (x[:, 1] > 0.5 - np.abs(x[:, 0])).all()  # above the roof (and its planes beyond the eaves)


@pytest.mark.parametrize("panels, gap, doubled, prims", [
    (False, 0.0, "", False), (True, 0.0, "", False), (True, 0.0005, "", False), (True, 0.002, "", False),
    (False, 0.0, "triangles", False), (False, 0.0, "quads", False), (True, 0.0, "", True), (True, 0.0005, "", True)],
    ids=["one-piece", "a-panel-a-slope", "panels-0.5mm-apart", "panels-2mm-apart", "each-triangle-doubled-reversed",
         "each-quad-doubled-reversed", "a-prim-a-slope", "prims-0.5mm-apart"])
def test_a_cloth_dropped_across_an_open_meshs_ridges_keeps_every_point_above_them(tmp_path, panels, gap, doubled,
                                                                                   prims):
    # An open 2 m roof of 16 x 16 quads, its ridges and valleys on the grid lines so that the
    # triangle wave is the mesh exactly; a 1 m, 32 x 32 cloth dropped onto it from 0.3 m, as a
    # user would (simulate, the scene's defaults). Where an open mesh took a point's side from
    # the returned face's plane, three points by the cloth's corner slid over the ridge at
    # x = 0.375 at frame 8 and went 2.6 cm through (5111c67, at any roof resolution tried and
    # from starts up to 1e-4 m apart).
    # Each slope a panel of its own points: they meet at coincident points, taken as one. Panels
    # 0.5 or 2 mm apart at every ridge and valley (inside the 5 mm contact distance) are joined
    # across the gap (mesh_topology.joined_across_gaps); before, the points by the corner went 2.6 cm
    # through there, as on the one-piece roof at 5111c67, and with the panels joined but the swept
    # ray taking a face met from behind through the 2 mm gap as a crossing, one went 1.3 cm through.
    # Each triangle followed by a reversed copy: every edge on four faces joined none, each face a
    # piece of its own, and points went 2.3 cm through; a repeat now follows the face it repeats.
    # Each quad so (its fan the other diagonal, so no triangle repeated): 2.65 cm through; the
    # reader now leaves a repeated face out.
    # Each panel a prim and a collider of its own, meeting at the ridges or 0.5 mm apart: each
    # panel's edge read the points sliding over a ridge as behind it (1.92 cm and 1.21 cm
    # through); the model now merges meshes that meet into one (mesh_colliders.joined_mesh_colliders).
    stage = corrugated_roof_stage(tmp_path / "in.usda", panels, gap, doubled, prims)
    simulate(stage, str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    cloth = UsdGeom.Mesh(out.GetPrimAtPath("/Cloth"))
    lowest = []
    for time in range(1, 13):
        world = np.array(cloth.GetPointsAttr().Get(time), dtype=float) @ [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
        lowest.append((world[:, 1] + 0.3 - corrugated_roof_height(world[:, 0])).min())
    assert lowest[-1] < 0.02  # landed on it
    # The contact distance (the cloth's default thickness), from the panels' edges over a gap:
    # a point 5 mm from both edges of a 2 mm gap at a ridge is 3.9 mm above its apex.
    assert min(lowest) > 0.005 - gap - 1e-4


@pytest.mark.parametrize("bend_gap", [0.0, 0.001], ids=["one-piece", "two-panels-joined-at-the-bend"])
def test_a_point_thrown_round_a_folds_free_edge_is_stopped_by_the_arm_beyond_it(bend_gap):
    # A point resting by the upper arm's free edge (2 mm contact distance) is thrown down and
    # back round that edge: its move misses the upper arm and meets the lower one from inside the
    # U. That is a crossing, though the pass put the start on the upper arm's outer side: the
    # point stays inside the U. Built as two panels joined across a 1 mm gap at the bend, the
    # lower arm is met from behind in another welded piece, as a ray through a gap meets the far
    # panel, but 1 m from the gap: a crossing too (before, the point went through, y = -2.3 mm,
    # and fell on; only by a gap is such a hit no crossing: the gapped roofs and floors above).
    fold = folded_sheet(bend_gap)
    thickness = 0.002
    model = particle_model([[1.001, 0.0055, 0.0]], masses=[1.0], gravity=(0, 0, 0), thickness=thickness,
                           friction=0.0, colliders=[fold])
    built = model.colliders[0]
    assert len(np.unique(built.mesh_pieces)) == 1
    assert len(np.unique(built.mesh_welded_pieces)) == (2 if bend_gap else 1)
    assert (built.mesh_gap_sides != 0).sum() == (20 if bend_gap else 0)  # a triangle a quad each side of the gap
    solver = Solver(model, frame_dt=1 / 240, substeps=1, device="cpu")
    solver.step_frame()  # pushed off the upper arm's edge to the contact distance
    start = solver.positions()[0].astype(float)
    assert np.linalg.norm(start[:2] - [1.0, 0.004]) == pytest.approx(thickness, abs=1e-6)
    sides = solver.colliders.contact_state.numpy().copy()
    assert sides[0, 0] >= 0  # the contact the pass put it in: its face carried on, with the side
    solver.load_state(start[None], np.array([[-0.004, -0.008, 0.0]]) * 240)  # 9 mm a substep
    solver.colliders.contact_state.assign(sides)  # kept, as between two substeps
    for _ in range(3):
        solver.step_frame()
        assert 0.0 < solver.positions()[0, 1] < 0.004


def test_an_open_meshs_start_sides_from_contacts_give_the_points_the_second_query_gives(tmp_path):
    # Near a face's edges the pass needs the side of the point's start: the side the pass before
    # put it on (its contact code), or a second query. Landing on the corrugated roof the two
    # give the same points to the bit, frame by frame.
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    scene = read_stage(corrugated_roof_stage(tmp_path / "in.usda"))
    model = build_model(scene)
    solvers = [Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu",
                      contact_strain_limit=True) for _ in range(2)]
    solvers[1].colliders.start_sides_from_contacts = False
    for frame in range(11):
        for solver in solvers:
            solver.step_frame()
        assert np.array_equal(solvers[0].positions(), solvers[1].positions()), frame
    # Landed, about a third of the 1024 points rest on the roof (364: 236 keep their face for the
    # next substep, 128 only their side, which moved too far to keep it).
    state = solvers[0].colliders.contact_state.numpy()[:, 0]
    assert (state >= 0).sum() > 300 and (state >= SIDE_ONLY).sum() > 100


@pytest.mark.parametrize("sides_from_contacts", [True, False], ids=["from-contacts", "second-query"])
@pytest.mark.parametrize("flipped", [False, True], ids=["as-the-first", "upside-down"])
@pytest.mark.parametrize("gap", [0.0, 0.001], ids=["touching", "1mm-apart"])
def test_points_sliding_across_the_seam_of_two_floor_panels_stay_on_them(gap, flipped, sides_from_contacts):
    # A floor of two separate 1 m panels (no shared points) meeting at x = 0, or 1 mm apart, the
    # second one authored facing down or as the first; 20 points thrown along +x at 0.5-1.45 m/s,
    # resting at the contact distance, no friction, slide over the seam. Taken from the first
    # panel, a start's side said nothing of the upside-down one: every point that crossed onto it
    # fell through (0287d32, to y = -2.09 m). Touching (their coincident points taken as one) or
    # 1 mm apart (inside the 5 mm contact distance: mesh_topology.joined_across_gaps), the panels are
    # oriented as one surface.
    points, counts, indices = quad_grid(9, 9, 1.0, 1.0)
    panel = triangulate(counts, indices)[:, [0, 2, 1]]  # laid in XZ, facing +y
    flat = points[:, [0, 2, 1]].astype(float)
    second = panel[:, [0, 2, 1]] if flipped else panel
    triangles = np.concatenate([panel, second + len(flat)])
    floor = mesh_collider(np.concatenate([flat - [0.5, 0, 0], flat + [0.5 + gap, 0, 0]]),
                          np.full(len(triangles), 3), triangles.ravel())
    thickness = 0.005
    starts = [[-0.05 - 0.001 * k, thickness, -0.3 + 0.03 * k] for k in range(20)]
    model = particle_model(starts, masses=[1.0] * 20, velocities=[[0.5 + 0.05 * k, 0, 0] for k in range(20)],
                           gravity=G, thickness=thickness, friction=0.0, colliders=[floor])
    built = model.colliders[0]
    assert len(np.unique(built.mesh_pieces)) == 1
    corners = built.mesh_points[built.mesh_triangles]  # turned to face up with the first
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (normals[:, 1] > 0).all()
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    # The pieces before the gaps' joins go to the device only where a gap joined some.
    welded, joined = solver.colliders.mesh_face_welded_piece, solver.colliders.mesh_face_piece
    assert (welded is joined) == (gap == 0.0) and (welded.numpy() != joined.numpy()).any() == (gap > 0.0)
    solver.colliders.start_sides_from_contacts = sides_from_contacts
    for frame in range(12):
        solver.step_frame()
        assert solver.positions()[:, 1].min() > thickness - 1e-5, frame
    assert solver.positions()[:, 0].min() > 0.1  # every point crossed onto the second panel


def test_fast_point_never_tunnels_through_a_thin_closed_mesh():
    slab = mesh_collider(*box_mesh((1.0, 0.005, 1.0)))
    x, _ = settle([0.0, 0.5, 0.0], slab, frames=4, velocity=(0, -60.0, 0), thickness=0.0)
    assert x[1] == pytest.approx(0.005, abs=1e-5)


def slide_on_floor(columns: int, start, thickness: float, mu: float, v0: float, carry: bool = True):
    """A point thrown at v0 [m/s] along +x from ``start`` over a 10 m floor mesh of columns^2
    points (y = 0, facing +y, friction mu), stepped 24 frames at 40 substeps: (solver, floor)."""
    points, counts, indices = quad_grid(columns, columns, 10.0, 10.0)
    triangles = triangulate(counts, indices)[:, [0, 2, 1]]  # the grid laid in XZ, facing +y
    floor = mesh_collider(points[:, [0, 2, 1]], np.full(len(triangles), 3), triangles.ravel(), friction=mu)
    model = particle_model([start], masses=[1.0], velocities=[[v0, 0, 0]], gravity=G, thickness=thickness,
                           friction=mu, colliders=[floor])
    solver = Solver(model, frame_dt=1 / 24, substeps=40, device="cpu")
    solver.colliders.carry_contact_faces = carry
    for _ in range(24):
        solver.step_frame()
    return solver, floor


def test_friction_on_a_mesh_stops_a_slide_at_the_coulomb_distance():
    mu, v0 = 0.5, 2.0
    solver, _ = slide_on_floor(3, [0.0, 0.0, 0.0], 0.0, mu, v0)
    assert solver.positions()[0, 0] == pytest.approx(v0 ** 2 / (2 * mu * 9.81), rel=0.03)


@pytest.mark.parametrize("carry", [True, False], ids=["faces-carried", "queried-every-substep"])
def test_a_slide_with_a_contact_margin_stops_at_the_coulomb_distance_on_the_face_under_it(carry):
    # With a 2 cm contact thickness the point slides less than the margin a substep, so with faces
    # carried from one substep into the next, the first pass pushes it off (and applies friction
    # on) the face the substep before ended on, without a BVH query; the slide crosses the cells
    # and diagonals of a fine floor, where the point takes the whole pass again. Either way it stops
    # at v0^2 / (2 mu g), resting at the thickness, and the face it keeps is the one under it.
    mu, v0, thickness = 0.5, 2.0, 0.02
    start = np.array([0.1, thickness, 0.37])
    # 0.25 m cells: the slide crosses ~5 faces
    solver, ground = slide_on_floor(41, start, thickness, mu, v0, carry=carry)
    floor, triangles = ground.mesh_points, ground.mesh_triangles
    x = solver.positions()[0].astype(float)
    assert x[0] - start[0] == pytest.approx(v0 ** 2 / (2 * mu * 9.81), rel=0.03)
    assert x[1] == pytest.approx(thickness, abs=1e-5) and x[2] == pytest.approx(start[2], abs=1e-6)
    state = int(solver.colliders.contact_state.numpy()[0, 0])
    if not carry:
        # A contact leaves no clearance and no face to reuse: on an open mesh, the side it put the
        # point on (for the next substep's start), with the face it was pushed off.
        assert state >= SIDE_ONLY
        state -= SIDE_ONLY
    assert state >= 0 and state % 2 == 0  # a face, and its front side
    a, b, c = floor[triangles[state // 2]][:, [0, 2]]
    # x over the face: the same sign of the 2D cross product against each of its edges.
    u, w = x[0], x[2]
    sides = [(q[0] - p[0]) * (w - p[1]) - (q[1] - p[1]) * (u - p[0]) for p, q in ((a, b), (b, c), (c, a))]
    assert all(side > 0 for side in sides) or all(side < 0 for side in sides)


@pytest.mark.parametrize("speed", [0.25, 0.5, 3.0])
@pytest.mark.parametrize("overhang", [30.0, 10.0])
def test_a_point_sliding_into_the_wedge_under_an_overhang_never_passes_through_it(overhang, speed):
    # An open mesh: a floor, and a wall rising from its far edge at `overhang` degrees back over
    # it. Over the floor's inside near the crease, the floor is not the nearest face: the wall is.
    # A point resting on the floor carries the floor as its contact face from one substep into
    # the next; it must still meet the wall (and never end a frame on the wall's far side).
    # Carried wherever it moved less than the margin (as first committed), it went through in
    # all six cases.
    thickness = 0.02
    angle = np.radians(overhang)
    crease = [np.array([0.5, 0.0, -1.0]), np.array([0.5, 0.0, 1.0])]
    top = np.array([0.5 - np.cos(angle), np.sin(angle), 0.0])
    points = np.array([[-1, 0, -1], [-1, 0, 1], crease[0], crease[1], top - [0, 0, 1], top + [0, 0, 1]], float)
    wall_normal = np.cross(points[3] - points[2], points[5] - points[2])
    wall_normal /= np.linalg.norm(wall_normal)
    start = np.array([0.0, thickness, 0.0])
    wedge_side = np.sign(np.dot(start - points[2], wall_normal))
    ground = mesh_collider(points, np.full(4, 3), [0, 1, 3, 0, 3, 2, 2, 3, 5, 2, 5, 4])
    model = particle_model([start], masses=[1.0], velocities=[[speed, 0, 0]], gravity=G, thickness=thickness,
                           friction=0.0, colliders=[ground])
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    assert solver.colliders.carry_contact_faces
    nearest_to_the_wall = np.inf
    for _ in range(max(24, int(np.ceil(24 * 0.7 / speed)))):  # long enough to reach the wall
        solver.step_frame()
        x = solver.positions()[0].astype(float)
        nearest_to_the_wall = min(nearest_to_the_wall, wedge_side * np.dot(x - points[2], wall_normal))
    assert nearest_to_the_wall > thickness - 1e-3


def hanging_cloth_and_moving_box(tmp_path, mesh: bool):
    """A 1 m cloth pinned along its top edge, and a 0.3 m box crossing it at 20 m/s."""
    stage = new_stage(tmp_path / "in.usda", frames=(1, 6))
    add_grid_cloth(stage, "/Cloth", 16, 16, size=1.0, pinnedPoints=list(range(240, 256)))
    if mesh:
        box = add_mesh(stage, "/Box", *box_mesh((0.15, 0.15, 0.15)), cloth=False)
    else:
        box = UsdGeom.Cube.Define(stage, "/Box")
        box.CreateSizeAttr(0.3)
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    move = box.AddTranslateOp()
    move.Set(Gf.Vec3d(0.0, 0.0, -1.0), 1)  # 20 m/s along +z: 0.833 m a frame
    move.Set(Gf.Vec3d(0.0, 0.0, -1.0 + 20.0 * 5 / 24), 6)
    stage.GetRootLayer().Save()
    return tmp_path / "in.usda"


@pytest.mark.parametrize("mesh", [False, True], ids=["cube", "mesh"])
def test_a_box_at_20_m_per_s_leaves_no_vertex_inside_it_at_any_frame_end(tmp_path, mesh):
    source = hanging_cloth_and_moving_box(tmp_path, mesh)
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu")
    stage = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    cloth = UsdGeom.Mesh(stage.GetPrimAtPath("/Cloth"))
    box = UsdGeom.Xformable(stage.GetPrimAtPath("/Box"))
    hit = False
    for time in range(1, 7):
        points = np.array(cloth.GetPointsAttr().Get(time), dtype=float)
        centre = np.array(box.ComputeLocalToWorldTransform(time)).reshape(4, 4)[3, :3]
        inside = np.all(np.abs(points - centre) < 0.15 - 1e-4, axis=1)
        assert not inside.any(), f"frame {time}: {inside.sum()} points inside the box"
        hit |= bool(np.abs(points[:, 2]).max() > 0.05)
    assert hit  # the box really went through the cloth and dragged it


def rising_floor_stage(tmp_path, name, *, deform: bool):
    """A cloth resting on a floor mesh that rises 0.3 m over 6 frames, either by its
    transform (rigid) or by time-sampled points (deforming)."""
    stage = new_stage(tmp_path / name, frames=(1, 7))
    cloth = add_grid_cloth(stage, "/Cloth", 6, 6, size=0.5)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.01, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    points, counts, indices = quad_grid(3, 3, 2.0, 2.0)
    flat = points[:, [0, 2, 1]] * [1, 1, -1]  # XZ plane, normal up
    floor = add_mesh(stage, "/Floor", flat, counts, indices, cloth=False)
    floor.GetPrim().ApplyAPI("ClothColliderAPI")
    for time in range(1, 8):
        lift = 0.3 * min(time - 1, 6) / 6
        if deform:
            floor.GetPointsAttr().Set([Gf.Vec3f(*(p + [0, lift, 0])) for p in flat], time)
        else:
            floor.AddTranslateOp() if time == 1 else None
            floor.GetPrim().GetAttribute("xformOp:translate").Set(Gf.Vec3d(0, lift, 0), time)
    stage.GetRootLayer().Save()
    return tmp_path / name


def test_a_deforming_mesh_moves_cloth_like_the_same_motion_as_a_transform(tmp_path):
    results = {}
    for deform in (False, True):
        source = rising_floor_stage(tmp_path, f"floor_{deform}.usda", deform=deform)
        out = tmp_path / f"out_{deform}.usdc"
        simulate(str(source), str(out), device="cpu")
        stage = Usd.Stage.Open(str(out))
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Cloth"))
        matrix = np.array(mesh.ComputeLocalToWorldTransform(7)).reshape(4, 4)
        results[deform] = np.array(mesh.GetPointsAttr().Get(7)) @ matrix[:3, :3] + matrix[3, :3]
    # Carried up by the floor to 0.3 m, resting at the 5 mm thickness above it, both ways.
    np.testing.assert_allclose(results[False][:, 1], 0.305, atol=2e-3)
    np.testing.assert_allclose(results[True], results[False], atol=2e-3)


def test_a_refit_bvh_answers_like_a_rebuilt_one():
    import warp as wp

    from usdcloth.warp_runtime import init_warp

    init_warp()
    points, counts, indices = box_mesh()
    triangles = triangulate(np.array(counts), indices).reshape(-1).astype(np.int32)
    moved = (points * [1.5, 0.5, 1.0] + [0.2, 0.1, 0.0]).astype(np.float32)
    refit = wp.Mesh(points=wp.array(points.astype(np.float32), dtype=wp.vec3, device="cpu"),
                    indices=wp.array(triangles, dtype=wp.int32, device="cpu"))
    refit.points.assign(moved)
    refit.refit()
    rebuilt = wp.Mesh(points=wp.array(moved, dtype=wp.vec3, device="cpu"),
                      indices=wp.array(triangles, dtype=wp.int32, device="cpu"))

    @wp.kernel
    def closest(mesh: wp.uint64, queries: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
        tid = wp.tid()
        q = wp.mesh_query_point_no_sign(mesh, queries[tid], 100.0)
        out[tid] = wp.mesh_eval_position(mesh, q.face, q.u, q.v)

    queries = wp.array(np.random.default_rng(1).uniform(-2, 2, (200, 3)).astype(np.float32), dtype=wp.vec3,
                       device="cpu")
    answers = []
    for mesh in (refit, rebuilt):
        out = wp.zeros(200, dtype=wp.vec3, device="cpu")
        wp.launch(closest, dim=200, inputs=[mesh.id, queries], outputs=[out], device="cpu")
        answers.append(out.numpy())
    np.testing.assert_allclose(answers[0], answers[1], atol=1e-6)


def test_the_closest_point_on_a_triangle_matches_a_dense_sampling_and_says_when_it_is_inside():
    import warp as wp

    from usdcloth.kernels.mesh_collide import closest_point_on_triangle
    from usdcloth.warp_runtime import init_warp

    init_warp()

    @wp.kernel
    def closest(p: wp.array(dtype=wp.vec3), a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3),
                c: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3), inside: wp.array(dtype=int)):
        i = wp.tid()
        point, over_face = closest_point_on_triangle(p[i], a[i], b[i], c[i])
        out[i] = point
        inside[i] = wp.where(over_face, 1, 0)

    rng = np.random.default_rng(7)
    p, a, b, c = (rng.normal(size=(300, 3)).astype(np.float32) for _ in range(4))
    arrays = [wp.array(v, dtype=wp.vec3, device="cpu") for v in (p, a, b, c)]
    out, inside = wp.zeros(300, dtype=wp.vec3, device="cpu"), wp.zeros(300, dtype=int, device="cpu")
    wp.launch(closest, dim=300, inputs=arrays, outputs=[out, inside], device="cpu")
    u, v = np.meshgrid(np.linspace(0, 1, 401), np.linspace(0, 1, 401))
    keep = u + v <= 1
    u, v = u[keep][:, None], v[keep][:, None]
    for i in range(300):
        samples = a[i] + u * (b[i] - a[i]) + v * (c[i] - a[i])
        nearest = np.linalg.norm(samples - p[i], axis=1).min()
        assert np.linalg.norm(out.numpy()[i] - p[i]) == pytest.approx(nearest, abs=5e-3)
        # Inside the face: p's projection onto the triangle's plane is the closest point.
        normal = np.cross(b[i] - a[i], c[i] - a[i])
        normal /= np.linalg.norm(normal)
        projection = p[i] - normal * np.dot(p[i] - a[i], normal)
        assert bool(inside.numpy()[i]) == bool(np.allclose(out.numpy()[i], projection, atol=1e-5))


def test_passes_off_kept_and_carried_faces_leave_no_point_inside_and_the_cloth_of_whole_mesh_passes():
    # A 24^2 cloth dropped on a 2,000-triangle lumpy sphere, the contact strain limit on: its
    # frictionless second pass pushes a resting point off the face the first pass found (no BVH
    # query) and gives the others the whole pass again; the next substep's first pass starts from
    # the faces the substep before ended on, the same way. From the same settled state, one frame
    # against the whole pass for every point in either pass: the same cloth to a tenth of a
    # millimetre; and no point inside in any frame.
    from usdcloth.bench import build_scene
    from usdcloth.metrics import MetricsProbe
    from usdcloth.model import build_model

    model = build_model(build_scene("mesh", 24, 2000, 10, 1))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", contact_strain_limit=True)
    probe = MetricsProbe(solver)
    for frame in range(16):
        solver.step_frame()
        assert probe.measure(frame).penetration_count == 0, frame
    # After a substep the points resting on the mesh keep their contact face (>= 0) for the
    # next substep; the free ones hold a clearance (< -1).
    codes = solver.colliders.contact_state.numpy()[:, 0]
    assert (codes >= 0).sum() > 100 and (codes < -1).sum() > 100
    start = solver.positions(), solver.velocities()
    ends = []
    # (the second pass reusing the first pass's faces, the first pass starting from the faces the
    # substep before ended on): the solver's, the second pass querying every point again, and the
    # first pass querying every point.
    for reuse, carry in ((True, True), (False, True), (True, False)):
        again = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", contact_strain_limit=True)
        again.colliders.reuse_contact_faces = reuse
        again.colliders.carry_contact_faces = carry
        again.load_state(*start)
        again.set_frame(16)
        again.colliders.first_frame_pending = False  # it carries on a settled run
        again.step_frame()
        ends.append(again.positions())
    for whole_pass in ends[1:]:
        assert 0 < np.abs(ends[0] - whole_pass).max() < 1e-4


def test_a_deforming_mesh_runs_without_a_frame_graph_on_the_cpu_only():
    # Warp's CPU graph does not record a mesh refit (a captured frame would collide with the
    # first frame's surface forever: 0.66 m off by frame 12, benchmarks/deforming_graph.py);
    # a CUDA graph captures the refit, so there the frame is captured as for a rigid mesh.
    import dataclasses

    from usdcloth.bench import build_scene
    from usdcloth.model import build_model

    scene = build_scene("mesh", 8, 200, 10, 1)
    rock = scene.colliders[0]
    rigid = Solver(build_model(scene), frame_dt=1 / 24, substeps=10, device="cpu")
    scene.colliders[0] = dataclasses.replace(rock, mesh_point_frames=np.stack([rock.mesh_points] * 3))
    deforming = Solver(build_model(scene), frame_dt=1 / 24, substeps=10, device="cpu")
    for solver in (rigid, deforming):
        solver.step_frame()
    assert rigid._graph is not None and deforming._graph is None and not deforming.use_graph
    assert len(deforming._substep_graphs) == 10  # a graph a substep, after each refit


def test_a_deforming_mesh_on_the_cpu_steps_the_same_from_substep_graphs_as_from_launches():
    # The wave sample's floor rolls a wave under the cloth: each substep refits its BVH
    # eagerly, then replays that substep's graph; the same positions, bit for bit, as eager
    # launches throughout.
    from conftest import SAMPLES

    from usdcloth.model import build_model
    from usdcloth.reader import ReadOptions, read_stage

    scene = read_stage(str(SAMPLES / "wave.usda"), ReadOptions(frames=(1, 13)))
    model = build_model(scene)
    solvers = [Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu",
                      use_graph=use_graph, contact_strain_limit=scene.settings.contact_strain_limit)
               for use_graph in (True, False)]
    assert solvers[0]._substep_graphs is None and solvers[0].use_substep_graphs and not solvers[1].use_substep_graphs
    start = model.particle_position.copy()
    for frame in range(12):
        for solver in solvers:
            solver.step_frame()
        graphed, eager = (solver.positions() for solver in solvers)
        assert np.array_equal(graphed, eager), frame
    assert solvers[1]._substep_graphs is None
    assert np.abs(graphed - start).max() > 0.05  # it fell onto the floor and moved with it


def test_a_deforming_meshs_largest_move_a_substep_is_its_largest_between_frames_over_the_substeps(tmp_path):
    from usdcloth.colliders import surface_travel_per_substep
    from usdcloth.reader import read_stage

    deforming = read_stage(str(rising_floor_stage(tmp_path, "floor.usda", deform=True))).colliders[0]
    rigid = read_stage(str(rising_floor_stage(tmp_path, "rigid.usda", deform=False))).colliders[0]
    # 0.3 m in 6 frames: 0.05 m a frame, 5 mm a substep at 10 substeps, 2.5 mm at 20.
    assert surface_travel_per_substep(deforming, 10) == pytest.approx(0.005, rel=1e-5)
    assert surface_travel_per_substep(deforming, 20) == pytest.approx(0.0025, rel=1e-5)
    assert surface_travel_per_substep(rigid, 10) == 0.0


def test_a_floor_sliding_by_its_points_drags_the_cloth_on_it_and_the_bounded_query_changes_nothing(tmp_path):
    # Each point's start is carried with the deforming surface nearest it, which is how
    # static friction drags a cloth along a floor whose points slide sideways (without the
    # carry it would stay behind). The query for that surface looks only as far as a
    # contact could come from (mesh_collide.carry_reach): the same positions bit for bit as
    # with the reach unbounded (a surface travel of 1e30 m), a second, hanging cloth 1 m up
    # included, which no bounded query reaches.
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    stage = new_stage(tmp_path / "slide.usda", frames=(1, 13))
    resting = add_grid_cloth(stage, "/Cloth", 6, 6, size=0.5, friction=1.0)
    resting.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.006, 0.0))
    resting.AddRotateXOp().Set(-90.0)
    hanging = add_grid_cloth(stage, "/Hanging", 4, 4, size=0.3, pinnedPoints=[0, 1, 2, 3])
    hanging.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.0, 0.0))
    points, counts, indices = quad_grid(3, 3, 2.0, 2.0)
    flat = points[:, [0, 2, 1]] * [1, 1, -1]  # XZ plane, normal up
    floor = add_mesh(stage, "/Floor", flat, counts, indices, cloth=False)
    floor.GetPrim().ApplyAPI("ClothColliderAPI")
    floor.GetPrim().CreateAttribute("cloth:collider:friction", Sdf.ValueTypeNames.Float).Set(1.0)
    for time in range(1, 14):
        floor.GetPointsAttr().Set([Gf.Vec3f(*(p + [0.02 * (time - 1), 0, 0])) for p in flat], time)
    stage.GetRootLayer().Save()
    scene = read_stage(str(tmp_path / "slide.usda"))
    model = build_model(scene)
    cloth = model.cloths[0]
    solvers = [Solver(model, frame_dt=scene.frame_dt, substeps=10, device="cpu") for _ in range(3)]
    solvers[1].colliders.mesh_surface_travel.fill_(1.0e30)  # unbounded
    # A reach of about the point's own move: no surface a margin away is found, nothing carried.
    margin = float(model.particle_thickness.max() + model.colliders[0].thickness)
    solvers[2].colliders.mesh_surface_travel.fill_(-0.5 * (margin + 1.0e-4))
    start = model.particle_position[cloth.start:cloth.start + cloth.count, 0].mean()
    for frame in range(12):
        for solver in solvers:
            solver.step_frame()
        assert np.array_equal(solvers[0].positions(), solvers[1].positions()), frame
    moved = [s.positions()[cloth.start:cloth.start + cloth.count, 0].mean() - start for s in solvers]
    assert moved[0] == pytest.approx(0.24, abs=0.03)  # with the floor's 12 x 2 cm
    assert abs(moved[2]) < 0.05  # left behind without the carry


def drape_with_ground(size=24, triangles=2000):
    """The bench's mesh drape (a cloth dropped on a lumpy sphere) with a ground plane under
    it, an analytic collider beside the mesh."""
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model

    scene = build_scene("mesh", size, triangles, 10, 1)
    up = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # the plane's local +Z is world +Y
    scene.colliders.append(Collider("/Ground", ColliderShape.PLANE, up, np.array([0.0, -0.25, 0.0]),
                                    np.zeros(3), 0.0, 0.5))
    return build_model(scene)


def distances_beyond_margin(solver):
    """Each point's distance [m] from the solver's first mesh collider at the end of the last
    frame, less the margin (cloth + mesh thickness), from an unbounded closest-point query."""
    import warp as wp

    @wp.kernel
    def distance(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
        tid = wp.tid()
        query = wp.mesh_query_point_no_sign(mesh, points[tid], 1.0e6)
        out[tid] = wp.length(points[tid] - wp.mesh_eval_position(mesh, query.face, query.u, query.v))

    # In the mesh's frame at the frame's end (its pose table's last row): p = R^T (x - t).
    poses = solver.colliders.mesh_poses
    rotation, translation = poses.rotation.numpy()[-1, 0], poses.translation.numpy()[-1, 0]
    local = (solver.positions() - translation) @ rotation
    out = wp.zeros(solver.model.particle_count, dtype=float, device="cpu")
    wp.launch(distance, dim=len(out), inputs=[solver.colliders.mesh_objects[0].id,
                                              wp.array(local, dtype=wp.vec3, device="cpu")],
              outputs=[out], device="cpu")
    margin = solver.model.particle_thickness + solver.model.mesh_colliders[0].thickness
    return out.numpy() - margin


def drape_on_a_box(size=24, triangles=2000):
    """The bench's mesh drape with a second mesh collider under it: a closed 1.6 x 0.1 x 1.6 m
    box whose top is at y = -0.25, which the sphere pokes into."""
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model

    scene = build_scene("mesh", size, triangles, 10, 1)
    points, counts, indices = box_mesh((0.8, 0.05, 0.8))
    scene.colliders.append(mesh_collider(points, counts, indices, friction=0.5, translation=(0.0, -0.3, 0.0)))
    return build_model(scene)


@pytest.mark.parametrize("case", ["drape", "drape, contact strain limit", "drape on a ground plane",
                                  "drape on a box mesh", "box at 20 m/s"])
def test_points_far_from_a_mesh_skip_it_and_step_bit_for_bit_as_if_every_point_queried_it(tmp_path, case):
    # Far points skip a mesh's pass (mesh_collide.far_from_mesh) where nothing could reach
    # them; every frame's positions are those of the whole pass for every point, and each
    # point's kept clearance is at most its true distance beyond the margin.
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    if case == "box at 20 m/s":
        scene = read_stage(str(hanging_cloth_and_moving_box(tmp_path, mesh=True)))
        model, frames, substeps, frame_dt = build_model(scene), 5, scene.settings.substeps, scene.frame_dt
    else:
        from usdcloth.bench import build_scene

        model = (drape_with_ground() if "ground" in case else drape_on_a_box() if "box mesh" in case
                 else build_model(build_scene("mesh", 24, 2000, 10, 1)))
        frames, substeps, frame_dt = 30, 10, 1 / 24
    limit = case != "drape"
    solvers = [Solver(model, frame_dt=frame_dt, substeps=substeps, device="cpu", contact_strain_limit=limit)
               for _ in range(2)]
    solvers[1].colliders.skip_far_points = False
    far = 0
    for frame in range(frames):
        for solver in solvers:
            solver.step_frame()
        assert np.array_equal(solvers[0].positions(), solvers[1].positions()), frame
        state = solvers[0].colliders.contact_state.numpy()[:, 0]
        kept = state < -1
        clearance = (-1 - state[kept]) * 1.0e-6
        assert np.all(clearance <= distances_beyond_margin(solvers[0])[kept] + 1e-7), frame
        far = max(far, kept.mean())
    assert far > 0.3  # most of the run some points were far enough to skip the mesh
    assert (solvers[1].colliders.contact_state.numpy() >= -1).all()  # without skipping: no clearance kept


def test_a_pushed_start_position_drops_the_points_clearances_and_a_jump_forgets_them():
    # A point's clearance bounds the distance from its start position; when a collider
    # pushes that start (a point that started inside an analytic collider), or the state or
    # frame jumps, the bound is gone (-1: none known).
    from usdcloth.kernels.mesh_collide import clearance_code

    model = drape_with_ground(size=8)
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", contact_strain_limit=True)
    solver.step_frame()
    colliders, state = solver.colliders, solver.state
    far = int(clearance_code(0.2))
    colliders.contact_state.fill_(far)
    previous = state.particle_position.numpy().copy()
    previous[0] = [0.8, -0.3, 0.8]  # 5 cm under the ground (y = -0.25), far from the mesh
    state.particle_previous.assign(previous)
    position = previous.copy()
    position[0, 1] += 0.001
    state.particle_position.assign(position)
    colliders.collide(0, solver.device_model, state)  # the first of the substep's two passes
    kept = colliders.contact_state.numpy()[:, 0]
    assert kept[0] == -1 and (kept[1:] == far).all()
    assert state.particle_previous.numpy()[0, 1] > -0.26  # pushed out with the point
    for forget in (lambda: solver.load_state(solver.positions(), solver.velocities()),
                   lambda: solver.set_frame(7)):
        colliders.contact_state.fill_(far)
        forget()
        assert (colliders.contact_state.numpy() == -1).all()
    colliders.contact_state.fill_(far)
    solver.set_frame(7)  # the frame that comes next: kept
    assert (colliders.contact_state.numpy() == far).all()


def test_a_mesh_with_slivers_or_a_deforming_one_is_never_skipped(tmp_path):
    # Warp's closest-point queries pass over sliver faces and its rays do not, so the
    # queries' distance bounds nothing near one: such a mesh keeps every point's pass; so
    # does a deforming mesh (colliders.far_points_may_skip).
    from usdcloth.colliders import far_points_may_skip, has_slivers
    from usdcloth.reader import read_stage

    floors = {deform: read_stage(str(rising_floor_stage(tmp_path, f"floor_{deform}.usda", deform=deform)))
              for deform in (False, True)}
    assert far_points_may_skip(floors[False].colliders[0]) and not far_points_may_skip(floors[True].colliders[0])

    points, counts, indices = box_mesh((0.2, 0.2, 0.2))
    triangles = triangulate(np.asarray(counts), np.asarray(indices))
    assert not has_slivers(points, triangles)
    needle = np.vstack([points, [[0.0, 0.2, 0.0], [1.0, 0.2, 0.0], [0.5, 0.2 + 1e-7, 0.0]]])
    with_needle = np.vstack([triangles, [[len(points), len(points) + 1, len(points) + 2]]])
    assert has_slivers(needle, with_needle)
    kept = {}
    for name, mesh_points, mesh_triangles in (("box", points, triangles), ("box and needle", needle, with_needle)):
        collider = Collider("/Mesh", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5,
                            mesh_points=mesh_points, mesh_triangles=mesh_triangles)
        model = particle_model([[0.0, 1.0, 0.0], [0.5, 1.5, 0.0]], masses=[1.0, 1.0], colliders=[collider])
        solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
        for _ in range(3):
            solver.step_frame()
        kept[name] = solver.colliders.contact_state.numpy()
    assert (kept["box"] < -1).all() and (kept["box and needle"] == -1).all()


def test_far_points_skip_by_default_on_the_cpu_only_and_a_solver_that_does_not_keeps_no_clearance(monkeypatch):
    # On a GPU the skip measured slower (colliders.skips_far_points_by_default): there the
    # mesh pass runs for every point, as with skip_far_points off.
    import types

    import usdcloth.colliders as colliders
    import warp as wp

    assert colliders.skips_far_points_by_default(wp.get_device("cpu"))
    assert not colliders.skips_far_points_by_default(types.SimpleNamespace(is_cpu=False))
    points, counts, indices = box_mesh((0.2, 0.2, 0.2))
    collider = Collider("/Mesh", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5,
                        mesh_points=points, mesh_triangles=triangulate(np.asarray(counts), np.asarray(indices)))
    model = particle_model([[0.0, 1.0, 0.0], [0.5, 1.5, 0.0]], masses=[1.0, 1.0], colliders=[collider])
    states, positions = {}, {}
    for default in (True, False):
        monkeypatch.setattr(colliders, "skips_far_points_by_default", lambda device: default)
        solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
        assert solver.colliders.skip_far_points is default
        assert solver.colliders.mesh_skippable.numpy().tolist() == [int(default)]
        for _ in range(3):
            solver.step_frame()
        states[default], positions[default] = solver.colliders.contact_state.numpy(), solver.positions()
    assert (states[True] < -1).all() and (states[False] == -1).all()
    assert np.array_equal(positions[True], positions[False])


def mirrored_box_collider(tmp_path, scale=(-1.0, 1.0, 1.0)):
    """The unit box mesh under a mirroring transform (rotated 30 degrees about Y, scaled by
    ``scale``), read from a stage as a user's mirrored prop is, and its points in world space
    as USD transforms them."""
    from usdcloth.reader import read_stage

    stage = new_stage(tmp_path / "mirrored.usda")
    add_grid_cloth(stage, columns=2, rows=2, size=0.1)
    box = add_mesh(stage, "/Box", *box_mesh(), cloth=False)
    box.AddRotateYOp().Set(30.0)
    box.AddScaleOp().Set(Gf.Vec3f(*scale))
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    collider, = read_stage(str(tmp_path / "mirrored.usda")).colliders
    to_world = box.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    return collider, np.array([to_world.Transform(Gf.Vec3d(*map(float, p))) for p in box_mesh()[0]])


def test_a_mirrored_mesh_collider_is_the_transformed_mesh_with_its_faces_outward(tmp_path):
    # A negative scale reflects the mesh: the collider is a proper rotation of points that take
    # the reflection, at the positions USD puts them, with the faces wound so that they still
    # face out (a positive enclosed volume), and it holds a falling point on top and pushes one
    # starting inside out through the nearest face, as the box without the mirror does.
    collider, usd_world_points = mirrored_box_collider(tmp_path)
    assert np.linalg.det(collider.rotation) == pytest.approx(1.0)
    world = collider.mesh_points @ collider.rotation.T + collider.translation
    np.testing.assert_allclose(world, usd_world_points, atol=1e-12)
    a, b, c = (world[collider.mesh_triangles[:, k]] for k in range(3))
    assert np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0 == pytest.approx(1.0)  # outward: +volume
    x, _ = settle([0.1, 1.0, -0.2], collider)
    np.testing.assert_allclose(x, [0.1, 0.5 + 0.02, -0.2], atol=2e-4)
    x, _ = settle([0.1, 0.3, 0.0], collider, frames=2, gravity=(0, 0, 0))
    np.testing.assert_allclose(x, [0.1, 0.5 + 0.02, 0.0], atol=1e-5)


def test_a_mirrored_deforming_mesh_collider_is_where_usd_puts_it_at_every_frame(tmp_path):
    # Time-sampled points under a mirroring transform: each frame sample takes the reflection.
    from usdcloth.reader import read_stage

    stage = new_stage(tmp_path / "wave.usda", frames=(1, 3))
    add_grid_cloth(stage, columns=2, rows=2, size=0.1)
    points, counts, indices = quad_grid(3, 3, 1.0, 1.0)
    floor = add_mesh(stage, "/Floor", points, counts, indices, cloth=False)
    for time in (1, 2, 3):
        floor.GetPointsAttr().Set([Gf.Vec3f(x, y, 0.1 * time * x) for x, y, _ in points], time)
    floor.AddRotateXOp().Set(-90.0)
    floor.AddScaleOp().Set(Gf.Vec3f(-2.0, 1.0, 1.0))
    floor.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    collider, = read_stage(str(tmp_path / "wave.usda")).colliders
    assert collider.deforming and np.linalg.det(collider.rotation) == pytest.approx(1.0)
    assert collider.mesh_point_frames.dtype == np.float32  # as the device takes them: half of float64's memory
    to_world = floor.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    for k, time in enumerate((1, 2, 3)):
        expected = [to_world.Transform(Gf.Vec3d(*map(float, p))) for p in floor.GetPointsAttr().Get(time)]
        world = collider.mesh_point_frames[k] @ collider.rotation.T + collider.translation
        np.testing.assert_allclose(world, np.array(expected), atol=1e-12)


def test_a_mesh_collider_with_an_animated_scale_deforms_with_it_and_a_cloth_on_it_rises(tmp_path):
    # Squash and stretch: a box whose scale animates is a deforming mesh (its frame samples
    # where USD puts its points at each frame), with no warning, and cloth lying on it rides up
    # on its rising top at the cloth's thickness, frame by frame.
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    stage = new_stage(tmp_path / "squash.usda", frames=(1, 12))
    cloth = add_grid_cloth(stage, columns=4, rows=4, size=0.2)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.02, 0.0))
    cloth.AddRotateXOp().Set(-90.0)  # level, 2 cm above the top
    box = add_mesh(stage, "/Box", *box_mesh(), cloth=False)
    box.AddTranslateOp().Set(Gf.Vec3d(0.0, -0.5, 0.0))
    grow = box.AddScaleOp()
    grow.Set(Gf.Vec3f(1.0, 1.0, 1.0), 1)
    grow.Set(Gf.Vec3f(1.0, 1.5, 1.0), 12)  # the top rises from y = 0 to 0.25
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    scene = read_stage(str(tmp_path / "squash.usda"))
    collider, = scene.colliders
    assert collider.deforming and not any("animated scale" in w for w in scene.warnings)
    for time in (1, 6, 12):
        to_world = box.ComputeLocalToWorldTransform(time)
        expected = [to_world.Transform(Gf.Vec3d(*map(float, p))) for p in box_mesh()[0]]
        world = collider.mesh_point_frames[time - 1] @ collider.rotation.T + collider.translation
        np.testing.assert_allclose(world, np.array(expected), atol=1e-12)
    solver = Solver(build_model(scene), frame_dt=scene.frame_dt, substeps=10, device="cpu")
    for frame in range(2, 13):
        solver.step_frame()
        top = 0.25 * (frame - 1) / 11
        np.testing.assert_allclose(solver.positions()[:, 1], top + scene.cloths[0].thickness, atol=1e-3)


def test_a_point_instancers_mesh_prototype_collides_at_each_instance(tmp_path):
    # The unit box mesh as a PointInstancer's prototype, at x = -1 and x = 1: one closed mesh
    # collider at each instance, where USD puts its points, holding a point dropped on it.
    from usdcloth.reader import read_stage

    stage = new_stage(tmp_path / "boxes.usda")
    add_grid_cloth(stage, columns=2, rows=2, size=0.1)
    scatter = UsdGeom.PointInstancer.Define(stage, "/Boxes")
    box = add_mesh(stage, "/Boxes/Prototypes/Box", *box_mesh(), cloth=False)
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    scatter.CreatePrototypesRel().SetTargets([box.GetPath()])
    scatter.CreatePositionsAttr([Gf.Vec3f(-1.0, 0.0, 0.0), Gf.Vec3f(1.0, 0.0, 0.0)])
    scatter.CreateProtoIndicesAttr([0, 0])
    stage.GetRootLayer().Save()
    colliders = read_stage(str(tmp_path / "boxes.usda")).colliders
    assert len(colliders) == 2
    for collider, x in zip(colliders, (-1.0, 1.0)):
        world = collider.mesh_points @ collider.rotation.T + collider.translation
        np.testing.assert_allclose(world, np.asarray(box_mesh()[0], dtype=float) + [x, 0.0, 0.0], atol=1e-12)
        rest, model = settle([x + 0.1, 1.0, -0.2], collider)
        assert model.colliders[0].mesh_closed
        np.testing.assert_allclose(rest, [x + 0.1, 0.5 + 0.02, -0.2], atol=2e-4)


def test_a_collider_whose_mirroring_comes_during_the_run_is_an_error_naming_it(tmp_path):
    from usdcloth.errors import UsdClothError
    from usdcloth.reader import read_stage

    stage = new_stage(tmp_path / "flip.usda", frames=(1, 3))
    add_grid_cloth(stage, columns=2, rows=2, size=0.1)
    box = add_mesh(stage, "/Box", *box_mesh(), cloth=False)
    scale = box.AddScaleOp()
    scale.Set(Gf.Vec3f(1.0, 1.0, 1.0), 1)
    scale.Set(Gf.Vec3f(1.0, 1.0, 1.0), 2.999)  # through zero between two substeps' poses
    scale.Set(Gf.Vec3f(-1.0, 1.0, 1.0), 3)
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError) as error:
        read_stage(str(tmp_path / "flip.usda"))
    message = str(error.value)
    assert "flip.usda" in message and "/Box" in message and "xformOpOrder" in message
    assert "starts mirroring" in message


def heights_after_a_drop_onto(tmp_path, points, counts, indices, holes=(), over=(0.0, 0.0)):
    """World heights [m] at 1 s of a 0.5 m cloth of 6 x 6 points, dropped from 0.2 m above the
    floor point ``over`` (x, -z) of a mesh floor collider, its faces (``points``, ``counts``,
    ``indices``) in its x-y plane, turned to lie flat at y = 0, ``holes`` its holeIndices."""
    stage = new_stage(tmp_path / "in.usda", frames=(1, 24))
    cloth = add_grid_cloth(stage, "/Cloth", 6, 6, size=0.5)
    cloth.AddTranslateOp().Set(Gf.Vec3d(over[0], 0.2, -over[1]))
    cloth.AddRotateXOp().Set(-90.0)
    floor = add_mesh(stage, "/Floor", points, counts, indices, cloth=False)
    floor.AddRotateXOp().Set(-90.0)
    floor.GetPrim().ApplyAPI("ClothColliderAPI")
    if len(holes):
        floor.CreateHoleIndicesAttr(list(holes))
    stage.GetRootLayer().Save()
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    mesh = UsdGeom.Mesh(out.GetPrimAtPath("/Cloth"))
    matrix = np.array(mesh.ComputeLocalToWorldTransform(24)).reshape(4, 4)
    return (np.array(mesh.GetPointsAttr().Get(24), dtype=float) @ matrix[:3, :3] + matrix[3, :3])[:, 1]


@pytest.mark.parametrize("hole", [True, False], ids=["over-a-hole", "over-a-face"])
def test_a_cloth_dropped_over_a_mesh_colliders_hole_falls_through_it(tmp_path, hole):
    # A 3 m floor of 3 x 3 quads, its middle quad (1 m square) named in holeIndices, the cloth
    # dropped over that quad's middle. Over the hole it falls on through (1 s of free fall:
    # 4.9 m); without the hole it rests on the floor at the cloth's thickness.
    heights = heights_after_a_drop_onto(tmp_path, *quad_grid(4, 4, 3.0, 3.0), holes=[4] if hole else [])
    if hole:
        assert heights.max() < -3.0
    else:
        np.testing.assert_allclose(heights, 0.005, atol=1e-3)


# An L-shaped floor as one face: a 3 m square without its quadrant x > 0, y > 0. It starts at
# (1.5, 0), a corner that does not see the whole face, so a fan from it covers the triangle
# (1.5, 0), (0, 0), (0, 1.5) of the missing quadrant, and the face is ear-clipped instead.
L_FLOOR = np.array([[1.5, 0, 0], [0, 0, 0], [0, 1.5, 0], [-1.5, 1.5, 0], [-1.5, -1.5, 0], [1.5, -1.5, 0]])


@pytest.mark.parametrize("over, falls", [((0.5, 0.5), True), ((-0.75, 0.75), False), ((0.75, -0.75), False)],
                         ids=["the-missing-quadrant", "one-arm", "the-other-arm"])
def test_a_cloth_dropped_over_an_l_shaped_mesh_face_lands_only_on_the_face(tmp_path, over, falls):
    heights = heights_after_a_drop_onto(tmp_path, L_FLOOR, [6], range(6), over=over)
    if falls:
        assert heights.max() < -3.0
    else:
        np.testing.assert_allclose(heights, 0.005, atol=1e-3)


def tet_cube_stage(path, *, authored_surface: bool = False):
    """A stage with a 1 m cube as a TetMesh collider (six right-handed tetrahedra about its diagonal,
    its top at y = 0.5) and one cloth point 0.2 m above its top's centre; its
    ``surfaceFaceVertexIndices`` authored (as USD computes them) where asked."""
    from pxr import Vt

    stage = new_stage(path, frames=(1, 24))
    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float) - 0.5
    tets = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]])
    for tet in tets:  # right-handed: positive volume
        a, b, c, d = corners[tet]
        if np.dot(np.cross(b - a, c - a), d - a) < 0:
            tet[[1, 2]] = tet[[2, 1]]
    body = UsdGeom.TetMesh.Define(stage, "/Body")
    body.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(corners.astype(np.float32)))
    body.CreateTetVertexIndicesAttr(Vt.Vec4iArray.FromNumpy(tets.astype(np.int32)))
    if authored_surface:
        body.CreateSurfaceFaceVertexIndicesAttr(UsdGeom.TetMesh.ComputeSurfaceFaces(body, Usd.TimeCode.Default()))
    body.GetPrim().ApplyAPI("ClothColliderAPI")
    add_grid_cloth(stage, columns=2, rows=2, size=0.01)
    stage.GetPrimAtPath("/Cloth").GetAttribute("cloth:thickness").Set(0.01)
    UsdGeom.Xformable(stage.GetPrimAtPath("/Cloth")).AddTranslateOp().Set(Gf.Vec3d(0.0, 0.7, 0.0))
    UsdGeom.Xformable(stage.GetPrimAtPath("/Cloth")).AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    return path


@pytest.mark.parametrize("authored_surface", [False, True], ids=["surface-computed", "surface-authored"])
def test_a_tet_mesh_collider_is_its_closed_surface_and_cloth_rests_on_it(tmp_path, authored_surface):
    # A soft body's TetMesh: its 12 surface triangles (of the 6 tetrahedra's 24 faces) make a
    # closed mesh, a solid, wound outward; a small cloth dropped on it rests on its top at the
    # contact distance (its thickness, 1 cm).
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage
    from usdcloth.simulate import simulate

    source = tet_cube_stage(tmp_path / "tets.usda", authored_surface=authored_surface)
    scene = read_stage(str(source))
    collider, = scene.colliders
    assert collider.shape == ColliderShape.MESH and len(collider.mesh_triangles) == 12
    model_collider, = build_model(scene).colliders
    assert model_collider.mesh_closed
    corners = collider.mesh_points[collider.mesh_triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (np.einsum("ij,ij->i", normals, corners.mean(axis=1)) > 0).all()  # every face outward
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    heights = np.array(UsdGeom.Mesh(out.GetPrimAtPath("/Cloth")).GetPointsAttr().Get(24))
    matrix = np.array(UsdGeom.Mesh(out.GetPrimAtPath("/Cloth")).ComputeLocalToWorldTransform(24)).reshape(4, 4)
    world = heights @ matrix[:3, :3] + matrix[3, :3]
    np.testing.assert_allclose(world[:, 1], 0.5 + 0.01, atol=2e-4)


def test_a_tet_mesh_index_out_of_range_is_an_error_naming_its_attribute(tmp_path):
    from pxr import Vt

    from usdcloth.errors import UsdClothError
    from usdcloth.reader import ReadOptions, read_stage

    source = tet_cube_stage(tmp_path / "tets.usda")
    stage = Usd.Stage.Open(str(source))
    UsdGeom.TetMesh(stage.GetPrimAtPath("/Body")).GetTetVertexIndicesAttr().Set(Vt.Vec4iArray([Gf.Vec4i(0, 1, 2, 9)]))
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=r"</Body>\.tetVertexIndices: index 9 at position 3 is out of range for 8"):
        read_stage(str(source), ReadOptions(strict=True))
