"""Cloth points attached to an animated prim follow it."""

import numpy as np
import pytest
from conftest import add_grid_cloth, cape_rig_stage, new_stage
from pxr import Gf, Sdf, Usd, UsdGeom

from usdcloth.errors import UsdClothError
from usdcloth.reader import read_stage
from usdcloth.simulate import simulate


def world(stage, path, time):
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
    local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    return local @ matrix[:3, :3] + matrix[3, :3]


@pytest.mark.parametrize("mirrored", [False, True])
def test_attached_points_follow_their_animated_target_within_a_tenth_of_a_millimetre(tmp_path, mirrored):
    source = cape_rig_stage(tmp_path, mirrored=mirrored)
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    target = UsdGeom.Xformable(out.GetPrimAtPath("/Rig/Shoulders"))
    start = world(out, "/Cape", 1)[90:100]
    start_matrix = np.array(target.ComputeLocalToWorldTransform(1)).reshape(4, 4)
    local = (np.c_[start, np.ones(10)] @ np.linalg.inv(start_matrix))[:, :3]
    for time in range(1, 13):
        matrix = np.array(target.ComputeLocalToWorldTransform(time)).reshape(4, 4)
        expected = local @ matrix[:3, :3] + matrix[3, :3]
        # cm stage: 1e-4 m is 0.01 cm.
        np.testing.assert_allclose(world(out, "/Cape", time)[90:100], expected, atol=0.01)
    free = world(out, "/Cape", 12)[:90]
    assert np.linalg.norm(free - world(out, "/Cape", 1)[:90], axis=1).min() > 5.0  # the rest was carried along


def test_attached_points_without_a_target_are_an_error(tmp_path):
    with pytest.raises(UsdClothError, match=r"</Cape>\.cloth:attachmentTarget: .*exactly one target"):
        read_stage(cape_rig_stage(tmp_path, target=None))


def test_an_attachment_target_must_exist(tmp_path):
    with pytest.raises(UsdClothError, match=r"target </Nowhere> is not an xformable prim"):
        read_stage(cape_rig_stage(tmp_path, target="/Nowhere"))


def test_attached_point_indices_are_checked(tmp_path):
    with pytest.raises(UsdClothError, match=r"cloth:attachedPoints: index 100 is out of range for 100 points"):
        read_stage(cape_rig_stage(tmp_path, attached=[5, 100]))


def test_points_attached_to_a_deforming_mesh_follow_its_surface(tmp_path):
    """A cloth lying on a box mesh whose points stretch 1.5x along x and rise 0.2 m:
    the attached row, bound to the top face by barycentrics, stretches and rises with it."""
    from conftest import add_mesh
    from usdcloth.shapes import box_mesh

    stage = new_stage(tmp_path / "in.usda", frames=(1, 7))
    points, counts, indices = box_mesh((0.5, 0.1, 0.5))
    body = add_mesh(stage, "/Body", points, counts, indices, cloth=False)
    body.GetPrim().ApplyAPI("ClothColliderAPI")
    for time in range(1, 8):
        s = (time - 1) / 6
        moved = points * [1 + 0.5 * s, 1, 1] + [0, 0.2 * s, 0]
        body.GetPointsAttr().Set([Gf.Vec3f(*p) for p in moved], time)
    cloth = add_grid_cloth(stage, "/Cloth", 5, 5, size=0.8)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.1, 0.0))  # lying on the top face, y = 0.1
    cloth.AddRotateXOp().Set(-90.0)
    prim = cloth.GetPrim()
    prim.GetAttribute("cloth:attachedPoints").Set(list(range(20, 25)))
    prim.GetRelationship("cloth:attachmentTarget").SetTargets([Sdf.Path("/Body")])
    stage.GetRootLayer().Save()
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    start = world(out, "/Cloth", 1)[20:25]
    for time in range(1, 8):
        s = (time - 1) / 6
        expected = start * [1 + 0.5 * s, 1, 1] + [0, 0.2 * s, 0]
        np.testing.assert_allclose(world(out, "/Cloth", time)[20:25], expected, atol=1e-4)
