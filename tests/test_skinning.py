"""Meshes that UsdSkel skins, as colliders: read as the points UsdSkel draws at every frame."""

import numpy as np
import pytest
from conftest import add_grid_cloth, add_skinned_mesh, new_stage, skinned_platform_stage
from pxr import Gf, Usd, UsdGeom

from usdcloth.errors import UsdClothError
from usdcloth.reader import read_stage
from usdcloth.simulate import simulate

# A plank 1 m along +x from the arm joint at (0, 1, 0), 0.1 m tall: its bind pose.
PLANK = ([(0, 1, 0), (1, 1, 0), (1, 1.1, 0), (0, 1.1, 0)], [4], [0, 1, 2, 3])


def about_the_arm(points, degrees):
    """``points`` turned by ``degrees`` about +z through the arm joint (0, 1, 0)."""
    angle = np.radians(degrees)
    turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    return (np.asarray(points, float) - [0, 1, 0]) @ turn.T + [0, 1, 0]


def test_a_skinned_collider_reads_the_points_usdskel_draws_at_every_frame(tmp_path):
    # The arm turns 0 -> 90 degrees over frames 1 to 10 (USD interpolates the rotations between),
    # the character 5 m along x. The plank's authored points are its bind pose; UsdSkel turns it
    # with the arm, in the skeleton's space, which the SkelRoot moves.
    stage = new_stage(tmp_path / "in.usda", frames=(1, 10))
    add_grid_cloth(stage, "/Cloth").AddTranslateOp().Set(Gf.Vec3d(5.0, 3.0, 0.0))
    body = add_skinned_mesh(stage, "/Character", *PLANK, joint_translations={1: (0, 1, 0)},
                            joint_rotations={1: 0.0, 10: 90.0}, root_translate=(5, 0, 0))
    body.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    collider, = read_stage(tmp_path / "in.usda").colliders
    assert collider.deforming and collider.mesh_point_frames.shape == (10, 4, 3)
    assert collider.skinned_by == "/Character/Skeleton"
    for frame in range(10):
        world = collider.mesh_point_frames[frame] @ collider.rotations[0].T + collider.translations[0]
        np.testing.assert_allclose(world, about_the_arm(PLANK[0], 10.0 * frame) + [5, 0, 0], atol=1e-6)
    np.testing.assert_allclose(collider.mesh_points, collider.mesh_point_frames[0])  # the start, unturned


def test_a_cloth_dropped_on_a_skinned_platform_rides_up_with_it(tmp_path):
    # A 2 m platform skinned to the arm, which rises 0.3 m over the run; the cloth dropped 5 cm
    # onto it lands and rides up, at its thickness above the platform, as the platform UsdSkel draws.
    simulate(str(skinned_platform_stage(tmp_path / "in.usda")), str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    mesh = UsdGeom.Mesh(out.GetPrimAtPath("/Cloth"))
    matrix = np.array(mesh.ComputeLocalToWorldTransform(24)).reshape(4, 4)
    heights = (np.array(mesh.GetPointsAttr().Get(24), dtype=float) @ matrix[:3, :3] + matrix[3, :3])[:, 1]
    np.testing.assert_allclose(heights, 1.3 + 0.005, atol=2e-3)


def test_inspect_says_which_skeleton_skins_a_collider(tmp_path, run_cli):
    stage = new_stage(tmp_path / "in.usda", frames=(1, 10))
    add_grid_cloth(stage, "/Cloth").AddTranslateOp().Set(Gf.Vec3d(0.0, 3.0, 0.0))
    body = add_skinned_mesh(stage, "/Character", *PLANK, joint_translations={1: (0, 1, 0)},
                            joint_rotations={1: 0.0, 10: 90.0})
    body.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    code, out, err = run_cli("inspect", tmp_path / "in.usda")
    assert code == 0, err
    assert "collider /Character/Body: mesh (deforming, skinned by UsdSkel's /Character/Skeleton) at" in out


def test_a_cloth_that_usdskel_skins_is_an_error_naming_its_skeleton(tmp_path):
    stage = new_stage(tmp_path / "in.usda")
    body = add_skinned_mesh(stage, "/Character", *PLANK, joint_translations={1: (0, 1, 0)},
                            joint_rotations={1: 0.0})
    body.GetPrim().ApplyAPI("ClothAPI")
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=r"is skinned by UsdSkel \(bound to </Character/Skeleton>\), so the "
                                            r"cache's points would be skinned again") as error:
        read_stage(tmp_path / "in.usda")
    assert error.value.prim == "/Character/Body" and error.value.attribute == "skel:skeleton"


@pytest.mark.parametrize("blend_shapes", [False, True], ids=["joints", "joints-and-blend-shapes"])
def test_skinned_points_land_where_usdskels_own_bake_puts_them(tmp_path, blend_shapes):
    # The mesh with a transform of its own, a geomBindTransform that is not the identity, the
    # Skeleton turned within the SkelRoot, the arm moving and turning: each frame's points, carried
    # to world by the mesh's transform, are where UsdSkel.BakeSkinning (on the session layer of a
    # copy, never saved) puts them, to float32 round-off. With blend shapes: one moving two points
    # 0.5 m along z, with an in-between at weight 0.5 that moves them 0.1 m, its weight animated
    # 0 -> 1 (so the in-between counts on the way), and a second shape the animation does not name.
    from pxr import UsdSkel, Vt

    from usdcloth.skinning import skinned_mesh

    stage = new_stage(tmp_path / "in.usda", frames=(1, 10))
    points = [(0, 1, 0), (1, 1, 0), (1, 1.1, 0.2), (0, 1.1, 0)]
    body = add_skinned_mesh(stage, "/Character", points, [4], [0, 1, 2, 3],
                            joint_translations={1: (0, 1, 0), 10: (0.5, 1.2, 0)},
                            joint_rotations={1: 0.0, 10: 70.0}, root_translate=(5, 0, 0))
    body.AddTranslateOp().Set(Gf.Vec3d(0.3, -0.2, 0.1))
    body.AddRotateYOp().Set(20.0)
    UsdSkel.BindingAPI(body.GetPrim()).GetGeomBindTransformAttr().Set(
        Gf.Matrix4d().SetTranslate(Gf.Vec3d(0.3, -0.2, 0.1)))
    UsdGeom.Xformable(stage.GetPrimAtPath("/Character/Skeleton")).AddRotateZOp().Set(15.0)
    if blend_shapes:
        raise_shape = UsdSkel.BlendShape.Define(stage, "/Character/Body/Raise")
        raise_shape.CreateOffsetsAttr([Gf.Vec3f(0, 0, 0.5), Gf.Vec3f(0, 0, 0.5)])
        raise_shape.CreatePointIndicesAttr([1, 2])
        raise_shape.CreateInbetween("half").SetWeight(0.5)
        raise_shape.GetInbetween("half").SetOffsets(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0.1), Gf.Vec3f(0, 0, 0.1)]))
        other = UsdSkel.BlendShape.Define(stage, "/Character/Body/Other")
        other.CreateOffsetsAttr([Gf.Vec3f(1, 0, 0)] * 4)
        binding = UsdSkel.BindingAPI(body.GetPrim())
        binding.CreateBlendShapesAttr(["raise", "other"])
        binding.CreateBlendShapeTargetsRel().SetTargets([raise_shape.GetPath(), other.GetPath()])
        animation = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Skeleton/Animation"))
        animation.CreateBlendShapesAttr(["raise"])
        weights = animation.CreateBlendShapeWeightsAttr()
        weights.Set(Vt.FloatArray([0.0]), 1)
        weights.Set(Vt.FloatArray([1.0]), 10)
    stage.GetRootLayer().Save()

    times = np.arange(1.0, 11.0)

    def world_matrices(mesh):
        return np.array([np.array(UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(t)) for t in times])

    def to_world(local, matrices):
        return np.einsum("kpi,kij->kpj", local, matrices[:, :3, :3]) + matrices[:, None, 3, :3]

    matrices = world_matrices(body)
    ours = to_world(skinned_mesh(body.GetPrim()).local_points(np.array(points), times, matrices), matrices)
    copy = Usd.Stage.Open(str(tmp_path / "in.usda"))
    copy.SetEditTarget(copy.GetSessionLayer())
    assert UsdSkel.BakeSkinning(UsdSkel.Root(copy.GetPrimAtPath("/Character")), Gf.Interval(1, 10))
    baked_mesh = UsdGeom.Mesh(copy.GetPrimAtPath("/Character/Body"))
    baked = to_world(np.array([np.array(baked_mesh.GetPointsAttr().Get(t)) for t in times]),
                     world_matrices(baked_mesh))
    assert np.abs(baked[-1] - baked[0]).max() > 0.5  # it moved
    np.testing.assert_allclose(ours, baked, atol=1e-6)
    # The joints move the points in x and y only; the raise shape adds its full 0.5 m along z by frame 10.
    np.testing.assert_allclose(ours[-1, [1, 2], 2] - ours[0, [1, 2], 2], 0.5 if blend_shapes else 0.0, atol=1e-6)
