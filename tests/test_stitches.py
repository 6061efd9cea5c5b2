"""Seam stitches (cloth:weldCoincidentPoints): cloth points at one position that share no face,
in one prim or in two, held together by zero-length distance constraints."""

import numpy as np
import pytest
from conftest import add_grid_cloth, add_mesh, new_stage
from pxr import Gf, Usd, UsdGeom, Vt

from usdcloth.model import STITCH, build_model
from usdcloth.reader import read_stage
from usdcloth.simulate import simulate
from usdcloth.stitches import boundary_points, seam_stitches


def two_panels_stage(path, *, weld_top=True, weld_bottom=True):
    """A curtain of two 0.5 x 0.25 m panel prims, 11 x 6 points each, one above the other in the
    x-y plane: /Top pinned along its top row, /Bottom's top row on /Top's bottom row (each under
    a transform of its own, so the seam meets after round-off)."""
    stage = new_stage(path, frames=(1, 24))
    for name, y, weld in (("Top", 1.125, weld_top), ("Bottom", 0.875, weld_bottom)):
        panel = add_grid_cloth(stage, f"/{name}", 11, 6, size=0.5, weldCoincidentPoints=weld)
        points = np.array(panel.GetPointsAttr().Get(), dtype=float)
        points[:, 1] *= 0.5  # 0.25 m tall
        panel.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
        panel.AddTranslateOp().Set(Gf.Vec3d(0.3, y, 0.0))
        if name == "Top":
            panel.GetPrim().GetAttribute("cloth:pinnedPoints").Set(Vt.IntArray(list(range(55, 66))))
    stage.GetRootLayer().Save()
    return path


def world(stage, path, time):
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
    local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    return local @ matrix[:3, :3] + matrix[3, :3]


def test_two_panel_prims_stitched_along_their_seam_hang_as_one_curtain(tmp_path):
    # Welded, /Bottom's top row stays on /Top's bottom row at every frame (the stitches solved
    # last in each pass; mixed in with the stretch the seam opened by up to 3.3 mm, 2.2 mm at
    # rest) and the curtain hangs from /Top's pins as one mesh would: the long-range attachments
    # run across the seam to /Bottom's points (with them per prim, /Bottom hanging by the seam
    # alone, its edges stretched 2.6%); unwelded (either panel off), /Bottom falls free: 1 s of
    # fall is 4.9 m.
    source = two_panels_stage(tmp_path / "welded.usda")
    model = build_model(read_stage(str(source)))
    stitches = model.constraint_points[model.constraint_kind == STITCH]
    assert len(stitches) == 11
    bottom = model.particle_anchor_distance[66:]
    np.testing.assert_allclose(bottom.max(), 0.5, atol=1e-6)  # its hem, 0.25 + 0.25 m below the pins
    assert sorted(stitches[:, 0].tolist()) == list(range(0, 11))  # /Top's bottom row, stitched to by
    assert sorted(stitches[:, 1].tolist()) == list(range(66 + 55, 66 + 66))  # /Bottom's top row
    result = simulate(str(source), str(tmp_path / "welded.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "welded.usdc"))
    for time in range(1, 25):
        gap = np.linalg.norm(world(out, "/Top", time)[:11] - world(out, "/Bottom", time)[55:66], axis=1)
        assert gap.max() < 1e-5, time
    assert world(out, "/Bottom", 24)[:, 1].min() > 0.6  # hanging, not fallen
    assert result.max_strain < 1e-4  # it hangs as it starts (the seam's zero-length stitches no edges of the strain)
    assert read_stage(str(source)).warnings == []
    for weld_top, weld_bottom in ((True, False), (False, True)):
        loose = two_panels_stage(tmp_path / f"loose_{weld_top}.usda", weld_top=weld_top, weld_bottom=weld_bottom)
        scene = read_stage(str(loose))
        assert not (build_model(scene).constraint_kind == STITCH).any()
        assert scene.warnings == ["/Top: 11 of its boundary points lie on /Bottom's, but the two are not stitched: "
                                  "they come apart there; set cloth:weldCoincidentPoints on both to sew them"]
        simulate(str(loose), str(tmp_path / f"loose_{weld_top}.usdc"), device="cpu")
        fallen = Usd.Stage.Open(str(tmp_path / f"loose_{weld_top}.usdc"))
        assert world(fallen, "/Bottom", 24)[:, 1].max() < -3.0


def test_an_unwelded_seam_inside_one_prim_is_stitched_without_a_warning(tmp_path):
    # Two quads side by side, the second on points of its own along the first's right edge (an
    # export that splits points at a UV seam): with cloth:weldCoincidentPoints, two stitches (6 on 1,
    # 7 on 2) and no warning that the cloth comes apart.
    stage = new_stage(tmp_path / "s.usda")
    points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0), (1, 0, 0), (1, 1, 0)]
    add_mesh(stage, "/Cloth", points, [4, 4], [0, 1, 2, 3, 6, 4, 5, 7], weldCoincidentPoints=True)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.warnings == []
    model = build_model(scene)
    assert sorted(map(tuple, model.constraint_points[model.constraint_kind == STITCH].tolist())) == [(1, 6), (2, 7)]


def test_inspect_counts_the_seam_stitches_and_names_what_they_join(tmp_path, run_cli):
    code, out, _ = run_cli("inspect", two_panels_stage(tmp_path / "s.usda"))
    assert code == 0 and "coarse-level, 11 seam stitches)" in out
    assert "  seam: /Top stitched to /Bottom at 11 points" in out
    stage = new_stage(tmp_path / "one.usda")
    points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0), (1, 0, 0), (1, 1, 0)]
    add_mesh(stage, "/Cloth", points, [4, 4], [0, 1, 2, 3, 6, 4, 5, 7], weldCoincidentPoints=True)
    stage.GetRootLayer().Save()
    code, out, _ = run_cli("inspect", tmp_path / "one.usda")
    assert code == 0 and "  seam: /Cloth stitched to itself at 2 points" in out


def test_seam_stitches_join_points_within_the_tolerance_each_to_the_first_of_its_place():
    # Three points at one place (within 1e-7 m, off cell boundaries alike), a pair 2e-6 m apart
    # (beyond a 1e-6 tolerance), and an edge already joining two coincident points.
    points = np.array([[0.0, 0.0, 0.0], [1e-7, 0.0, 0.0], [-1e-7, 0.0, 0.0], [1.0, 1.0, 1.0],
                       [1.0 + 2e-6, 1.0, 1.0], [5.0, 5.0, 5.0], [5.0, 5.0, 5.0]])
    pairs = seam_stitches(points, np.arange(7), 1e-6, connected={(5, 6)})
    assert pairs.tolist() == [[0, 1], [0, 2]]


@pytest.mark.parametrize("columns, rows", [(3, 3), (5, 2)])
def test_boundary_points_are_the_points_on_edges_of_one_triangle(columns, rows):
    from usdcloth.polygons import triangulate
    from usdcloth.shapes import quad_grid

    _, counts, indices = quad_grid(columns, rows, 1.0, 1.0)
    triangles = triangulate(counts, indices)
    inner = {r * columns + c for r in range(1, rows - 1) for c in range(1, columns - 1)}
    assert set(boundary_points(triangles).tolist()) == set(range(columns * rows)) - inner


def test_stitched_panels_with_self_collision_meet_as_one_surface(tmp_path):
    # The panels sample with cloth:selfCollision on both panels: their seam is one surface for the
    # self-collision, the stitched points' triangles sharing the points they are stitched to. With
    # each panel's own corners (before), the points beside the seam met the other panel's
    # triangles as another layer's: 57.6% max strain and 143 edges through the cloth.
    from conftest import SAMPLES

    stage = Usd.Stage.Open(str(SAMPLES / "panels.usda"))
    stage.GetRootLayer().Export(str(tmp_path / "s.usda"))
    stage = Usd.Stage.Open(str(tmp_path / "s.usda"))
    for path in ("/World/Curtain/Voile", "/World/Curtain/Border"):
        stage.GetPrimAtPath(path).GetAttribute("cloth:selfCollision").Set(True)
    stage.GetRootLayer().Save()
    model = build_model(read_stage(str(tmp_path / "s.usda")))
    border_top = np.arange(600 + 300, 600 + 330)  # stitched to the voile's bottom row
    assert not np.isin(model.self_collision_triangles, border_top).any()
    result = simulate(str(tmp_path / "s.usda"), str(tmp_path / "s.usdc"), device="cpu")
    assert result.most_self_crossings == (0, None)
    assert result.max_strain < 0.008  # 0.52%, as without self-collision


def test_a_seam_stays_closed_where_colliders_bring_the_contact_strain_limit(tmp_path):
    # The panels sample with a ground Plane far below it: with a collider, each substep ends with the
    # stretch limits and the colliders again (cloth:contactStrainLimit), and the seam's stitches run
    # among those limits too. Without them there, the limits moved a stitched pair's two points
    # apart: this swinging seam stood open by up to 0.15 mm at frame ends, and the same curtain
    # let go onto the ground by 5.3 mm.
    from conftest import SAMPLES

    stage = Usd.Stage.Open(str(SAMPLES / "panels.usda"))
    stage.GetRootLayer().Export(str(tmp_path / "s.usda"))
    stage = Usd.Stage.Open(str(tmp_path / "s.usda"))
    ground = UsdGeom.Plane.Define(stage, "/World/Ground")
    ground.CreateAxisAttr("Y")
    ground.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    result = simulate(str(tmp_path / "s.usda"), str(tmp_path / "s.usdc"), device="cpu")
    assert result.max_strain < 0.008
    out = Usd.Stage.Open(str(tmp_path / "s.usdc"))
    for time in range(1, 73):
        gap = world(out, "/World/Curtain/Voile", time)[:30] - world(out, "/World/Curtain/Border", time)[300:330]
        assert np.linalg.norm(gap, axis=1).max() < 1e-5, time
