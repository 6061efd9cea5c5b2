"""Stage reader: units, axes, transforms, settings and the population mask."""

import math
import re
import types

import numpy as np
import pytest
from conftest import add_grid_cloth, add_instance, add_mesh, new_stage
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from usdcloth.errors import UsdClothError
from usdcloth.shapes import quad_grid
from usdcloth.reader import DEFAULT_CLOTH_THICKNESS_M, DEFAULT_FRAME_COUNT, ReadOptions, read_stage
from usdcloth.polygons import triangulate
from usdcloth.scene import ColliderShape


def test_transforms_are_baked_and_units_converted(tmp_path):
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01)
    parent = UsdGeom.Xform.Define(stage, "/Rig")
    parent.AddTranslateOp().Set(Gf.Vec3d(100.0, 0.0, 0.0))
    parent.AddRotateZOp().Set(90.0)
    cloth = add_grid_cloth(stage, "/Rig/Cloth", 3, 3, size=50.0)
    cloth.AddScaleOp().Set(Gf.Vec3f(2.0, 2.0, 2.0))
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    local = np.array(cloth.GetPointsAttr().Get(), dtype=float)
    # Scale by 2, rotate 90 degrees about Z, then translate 100 cm; then cm -> m.
    expected = (np.stack([-2 * local[:, 1], 2 * local[:, 0], 2 * local[:, 2]], axis=1) + [100.0, 0, 0]) * 0.01
    np.testing.assert_allclose(scene.cloths[0].points, expected, atol=1e-12)
    assert scene.cloths[0].thickness == DEFAULT_CLOTH_THICKNESS_M  # unauthored: 5 mm in a cm stage too


def test_authored_distances_are_in_stage_units(tmp_path):
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01, up_axis="Z")
    add_grid_cloth(stage, thickness=0.5)
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    ball.CreateRadiusAttr(20.0)
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    ball.GetPrim().GetAttribute("cloth:collider:thickness").Set(1.0)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.cloths[0].thickness == pytest.approx(0.005)
    collider = scene.colliders[0]
    assert collider.shape == ColliderShape.SPHERE
    assert collider.dimensions[0] == pytest.approx(0.2) and collider.thickness == pytest.approx(0.01)
    np.testing.assert_allclose(scene.settings.gravity, [0, 0, -9.81])


def test_gravity_comes_from_a_physics_scene_in_stage_units(tmp_path):
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01)
    add_grid_cloth(stage)
    physics = UsdPhysics.Scene.Define(stage, "/Physics")
    physics.CreateGravityDirectionAttr(Gf.Vec3f(1.0, 0.0, 0.0))
    physics.CreateGravityMagnitudeAttr(500.0)  # cm/s^2
    stage.GetRootLayer().Save()
    np.testing.assert_allclose(read_stage(tmp_path / "s.usda").settings.gravity, [5.0, 0, 0])


def test_physics_scene_fallbacks_mean_earth_gravity_down_the_up_axis(tmp_path):
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01, up_axis="Z")
    add_grid_cloth(stage)
    UsdPhysics.Scene.Define(stage, "/Physics")
    stage.GetRootLayer().Save()
    np.testing.assert_allclose(read_stage(tmp_path / "s.usda").settings.gravity, [0, 0, -9.81])


def test_frame_range_and_rate_come_from_the_stage_and_flags_override(tmp_path):
    stage = new_stage(tmp_path / "s.usda", frames=(10, 40), fps=30)
    add_grid_cloth(stage)
    settings = stage.DefinePrim("/Settings", "Scope")
    settings.ApplyAPI("ClothSceneAPI")
    settings.GetAttribute("cloth:substeps").Set(7)
    settings.GetAttribute("cloth:solver").Set("jacobi")
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.stage.frames == (10, 40) and scene.frame_dt == pytest.approx(1 / 30)
    assert (scene.settings.substeps, scene.settings.iterations, scene.settings.method) == (7, 1, "jacobi")
    assert scene.settings.contact_strain_limit and scene.settings.coarse_prolongation  # the schema's fallbacks
    scene = read_stage(tmp_path / "s.usda", ReadOptions(frames=(12, 20), substeps=3, method="gaussSeidel",
                                                        contact_strain_limit=False, coarse_prolongation=False))
    assert scene.stage.frames == (12, 20) and scene.settings.substeps == 3
    assert scene.settings.method == "gaussSeidel" and not scene.settings.contact_strain_limit
    assert not scene.settings.coarse_prolongation
    settings.GetAttribute("cloth:contactStrainLimit").Set(False)
    settings.GetAttribute("cloth:coarseProlongation").Set(False)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert not scene.settings.contact_strain_limit and not scene.settings.coarse_prolongation


@pytest.mark.parametrize("name", ["cloth:contactStrainLimit", "cloth:coarseProlongation"])
def test_a_scene_switch_that_is_not_a_bool_is_one_clear_error(tmp_path, name):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    settings = stage.DefinePrim("/Settings", "Scope")
    settings.ApplyAPI("ClothSceneAPI")
    # Authored in the layer as an int (as a hand-edited file might have it): USD keeps the int.
    spec = Sdf.AttributeSpec(stage.GetRootLayer().GetPrimAtPath("/Settings"), name, Sdf.ValueTypeNames.Int)
    spec.default = 1
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=rf"<\/Settings>\.{name}: must be a bool, got 1"):
        read_stage(tmp_path / "s.usda")


@pytest.mark.parametrize("authored", [(5, 5), (10, 5)], ids=["one-frame", "end-before-start"])
def test_a_time_range_with_no_frame_to_step_to_simulates_the_default_count_with_a_warning(tmp_path, authored):
    stage = new_stage(tmp_path / "s.usda", frames=authored)
    add_grid_cloth(stage)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.stage.frames == (authored[0], authored[0] + DEFAULT_FRAME_COUNT - 1)
    assert scene.warnings == [f"the stage's time range {authored[0]}:{authored[1]} has no frame to step to; "
                              f"simulating {authored[0]}:{authored[0] + DEFAULT_FRAME_COUNT - 1} "
                              f"({DEFAULT_FRAME_COUNT} frames; --frames chooses others)"]
    assert read_stage(tmp_path / "s.usda", ReadOptions(frames=(5, 8))).warnings == []  # chosen: nothing to say


def test_a_stage_without_a_time_range_simulates_the_default_frame_count(tmp_path):
    stage = new_stage(tmp_path / "s.usda", frames=None)
    add_grid_cloth(stage)
    stage.GetRootLayer().Save()
    assert read_stage(tmp_path / "s.usda").stage.frames == (1, DEFAULT_FRAME_COUNT)


def test_physics_collision_api_makes_a_collider_with_the_fallbacks(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.CreateSizeAttr(2.0)
    box.AddScaleOp().Set(Gf.Vec3f(1.0, 0.5, 3.0))
    UsdPhysics.CollisionAPI.Apply(box.GetPrim())
    disabled = UsdGeom.Sphere.Define(stage, "/Disabled")
    UsdPhysics.CollisionAPI.Apply(disabled.GetPrim()).CreateCollisionEnabledAttr(False)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert [c.path for c in scene.colliders] == ["/Box"]
    np.testing.assert_allclose(scene.colliders[0].dimensions, [1.0, 0.5, 3.0])
    assert (scene.colliders[0].thickness, scene.colliders[0].friction) == (0.0, 0.5)


def test_capsule_axis_becomes_the_canonical_z(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    rod = UsdGeom.Capsule.Define(stage, "/Rod")
    rod.CreateAxisAttr("X")
    rod.CreateRadiusAttr(0.1)
    rod.CreateHeightAttr(2.0)
    rod.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    collider = read_stage(tmp_path / "s.usda").colliders[0]
    np.testing.assert_allclose(collider.rotation[:, 2], [1, 0, 0])  # canonical Z is world X
    assert np.linalg.det(collider.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(collider.dimensions[:2], [0.1, 1.0])


def two_radii_stage(tmp_path, define, **attributes):
    """A stage with a cloth and one collider made by ``define(stage, path)``, its attributes set."""
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01)
    add_grid_cloth(stage)
    prim = define(stage, "/Shape").GetPrim()
    for name, value in attributes.items():
        if name == "scale":
            UsdGeom.Xformable(prim).AddScaleOp().Set(Gf.Vec3f(*value))
        else:
            prim.GetAttribute(name).Set(value)
    prim.ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    return tmp_path / "s.usda"


@pytest.mark.parametrize("define, attributes, shape, dimensions", [
    # A Cone: its base (radius) at -height / 2, its apex at +height / 2; a frustum with top radius 0.
    (UsdGeom.Cone.Define, {"radius": 30.0, "height": 80.0}, "FRUSTUM", [0.3, 0.0, 0.4]),
    (UsdGeom.Cylinder_1.Define, {"radiusBottom": 20.0, "radiusTop": 10.0, "height": 50.0}, "FRUSTUM",
     [0.2, 0.1, 0.25]),
    (UsdGeom.Capsule_1.Define, {"radiusBottom": 8.0, "radiusTop": 4.0, "height": 30.0}, "TAPERED_CAPSULE",
     [0.08, 0.04, 0.15]),
    # Two equal radii: the Cylinder and Capsule they are, read as those prims are.
    (UsdGeom.Cylinder_1.Define, {"radiusBottom": 20.0, "radiusTop": 20.0, "height": 50.0}, "CYLINDER",
     [0.2, 0.25, 0.0]),
    (UsdGeom.Capsule_1.Define, {"radiusBottom": 8.0, "radiusTop": 8.0, "height": 30.0}, "CAPSULE",
     [0.08, 0.15, 0.0]),
    # Scaled 2x along its axis (Z) and 3x across it: the radii take the scale across, the height along.
    (UsdGeom.Capsule_1.Define, {"radiusBottom": 8.0, "radiusTop": 4.0, "height": 30.0, "scale": (3.0, 3.0, 2.0)},
     "TAPERED_CAPSULE", [0.24, 0.12, 0.3]),
])
def test_a_cone_and_two_radii_cylinders_and_capsules_are_read_as_their_shapes(tmp_path, define, attributes, shape,
                                                                                dimensions):
    collider = read_stage(two_radii_stage(tmp_path, define, **attributes)).colliders[0]
    assert collider.shape.name == shape
    np.testing.assert_allclose(collider.dimensions, dimensions, rtol=1e-12)
    np.testing.assert_allclose(collider.rotation, np.eye(3), atol=1e-12)  # axis Z: canonical Z
    if shape == "CAPSULE":
        plain = read_stage(two_radii_stage(tmp_path, UsdGeom.Capsule.Define, radius=8.0, height=30.0)).colliders[0]
        assert plain.shape == collider.shape and np.array_equal(plain.dimensions, collider.dimensions)


def test_a_mirrored_cone_points_its_apex_where_the_mirror_puts_it(tmp_path):
    # A Cone along X mirrored along X (scale -1, 1, 1): its apex, at +height / 2 along its axis,
    # lands on world -X, where the frustum's top (canonical +Z) must be too.
    collider = read_stage(two_radii_stage(tmp_path, UsdGeom.Cone.Define, radius=30.0, height=80.0, axis="X",
                                          scale=(-1.0, 1.0, 1.0))).colliders[0]
    assert np.linalg.det(collider.rotation) == pytest.approx(1.0)
    apex = collider.rotation @ [0.0, 0.0, collider.dimensions[2]] + collider.translation
    np.testing.assert_allclose(apex, [-0.4, 0.0, 0.0], atol=1e-12)


def test_capsule_1_with_no_radius_is_an_error(tmp_path):
    with pytest.raises(UsdClothError, match=r"</Shape>\.radiusBottom: radiusBottom and radiusTop are both 0"):
        read_stage(two_radii_stage(tmp_path, UsdGeom.Capsule_1.Define, radiusBottom=0.0, radiusTop=0.0),
                   ReadOptions(strict=True))


def test_mirrored_analytic_colliders_keep_their_shape_under_a_proper_rotation(tmp_path):
    # A negative scale is a reflection, which a box, sphere, capsule or cylinder centred on its
    # origin does not see: the collider keeps its size and axis line, its rotation proper.
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    box = UsdGeom.Cube.Define(stage, "/Box")
    box.CreateSizeAttr(2.0)
    box.AddScaleOp().Set(Gf.Vec3f(-1.0, 0.5, 3.0))
    rod = UsdGeom.Capsule.Define(stage, "/Rod")
    rod.CreateAxisAttr("X")
    rod.CreateRadiusAttr(0.1)
    rod.CreateHeightAttr(2.0)
    rod.AddScaleOp().Set(Gf.Vec3f(-1.0, 1.0, 1.0))  # the reflection along the capsule's own axis
    for prim in (box, rod):
        prim.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    box_collider, rod_collider = read_stage(tmp_path / "s.usda").colliders
    for collider in (box_collider, rod_collider):
        assert np.linalg.det(collider.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(box_collider.dimensions, [1.0, 0.5, 3.0])
    np.testing.assert_allclose(np.abs(box_collider.rotation), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.abs(rod_collider.rotation[:, 2]), [1, 0, 0], atol=1e-12)  # the axis, either way
    np.testing.assert_allclose(rod_collider.dimensions[:2], [0.1, 1.0])


def instanced_props_stage(tmp_path, *, cloth_in_prop=False):
    """A shot that references a prop asset (a Sphere collider, and a cloth Mesh if asked) twice
    as instanceable references, 1 m apart in x, with a cloth of its own."""
    asset = new_stage(tmp_path / "prop.usda")
    UsdGeom.Xform.Define(asset, "/Prop")
    ball = UsdGeom.Sphere.Define(asset, "/Prop/Ball")
    ball.CreateRadiusAttr(0.25)
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    if cloth_in_prop:
        add_grid_cloth(asset, "/Prop/Banner")
    asset.SetDefaultPrim(asset.GetPrimAtPath("/Prop"))
    asset.GetRootLayer().Save()
    shot = new_stage(tmp_path / "shot.usda")
    add_grid_cloth(shot)
    for k in range(2):
        add_instance(shot, f"/Set/Prop{k}", "./prop.usda", translate=(k, 0, 0))
    shot.GetRootLayer().Save()
    return tmp_path / "shot.usda"


def test_colliders_inside_instanceable_references_are_read_where_each_instance_puts_them(tmp_path):
    scene = read_stage(instanced_props_stage(tmp_path))
    assert [c.path for c in scene.colliders] == ["/Set/Prop0/Ball", "/Set/Prop1/Ball"]
    np.testing.assert_allclose([c.translation for c in scene.colliders], [[0, 0, 0], [1, 0, 0]])
    assert [c.dimensions[0] for c in scene.colliders] == [0.25, 0.25]


def test_colliders_inside_nested_instances_are_read_at_every_instance_of_every_level(tmp_path):
    # A block of two instanced props, itself instanced twice: four balls, each where its two
    # levels of instances put it (the prototypes are walked once each, not once an instance).
    instanced_props_stage(tmp_path)  # writes prop.usda (and a shot with two props)
    block = new_stage(tmp_path / "block.usda")
    UsdGeom.Xform.Define(block, "/Block")
    for k in range(2):
        add_instance(block, f"/Block/Prop{k}", "./prop.usda", translate=(k, 0, 0))
    block.SetDefaultPrim(block.GetPrimAtPath("/Block"))
    block.GetRootLayer().Save()
    street = new_stage(tmp_path / "street.usda")
    add_grid_cloth(street)
    for k in range(2):
        add_instance(street, f"/Street/Block{k}", "./block.usda", translate=(0, 0, 10 * k))
    street.GetRootLayer().Save()
    scene = read_stage(tmp_path / "street.usda")
    assert [c.path for c in scene.colliders] == [f"/Street/Block{b}/Prop{p}/Ball" for b in range(2) for p in range(2)]
    np.testing.assert_allclose([c.translation for c in scene.colliders],
                               [[0, 0, 0], [1, 0, 0], [0, 0, 10], [1, 0, 10]])


def test_cloth_inside_an_instance_is_an_error_naming_the_instance(tmp_path):
    with pytest.raises(UsdClothError) as error:
        read_stage(instanced_props_stage(tmp_path, cloth_in_prop=True))
    message = str(error.value)
    assert "shot.usda" in message and "</Set/Prop0/Banner>" in message
    assert "inside the instance </Set/Prop0>" in message and "instanceable = false" in message


def test_an_analytic_collider_keeps_its_start_scale_with_a_warning_where_the_scale_animates(tmp_path):
    # A mesh follows an animated scale (it deforms with it: test_mesh_colliders); a sphere's or
    # box's size is one number a run.
    stage = new_stage(tmp_path / "s.usda", frames=(1, 3))
    add_grid_cloth(stage)
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    ball.CreateRadiusAttr(0.5)
    grow = ball.AddScaleOp()
    grow.Set(Gf.Vec3f(1.0, 1.0, 1.0), 1)
    grow.Set(Gf.Vec3f(2.0, 2.0, 2.0), 3)
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.colliders[0].dimensions[0] == 0.5
    assert scene.warnings == ["/Ball: animated scale; only its start-frame scale is used"]


def point_instancer_stage(tmp_path, *, cloth_prototype=False):
    """Rocks scattered by a PointInstancer lifted 1 m: its prototype an Xform raised 0.5 m
    holding a Sphere collider 0.1 m off its centre; three instances at x = 2 (as is), x = -2
    (turned 90 degrees about y) and x = 5 (deactivated); beside them a Cube collider and a
    cloth; with a cloth prototype too if asked."""
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    UsdGeom.Cube.Define(stage, "/Table").GetPrim().ApplyAPI("ClothColliderAPI")
    scatter = UsdGeom.PointInstancer.Define(stage, "/Scatter")
    scatter.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.0, 0.0))
    asset = UsdGeom.Xform.Define(stage, "/Scatter/Prototypes/RockAsset")
    asset.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.5, 0.0))
    rock = UsdGeom.Sphere.Define(stage, "/Scatter/Prototypes/RockAsset/Rock")
    rock.CreateRadiusAttr(0.25)
    rock.AddTranslateOp().Set(Gf.Vec3d(0.1, 0.0, 0.0))
    rock.GetPrim().ApplyAPI("ClothColliderAPI")
    targets = [asset.GetPath()]
    if cloth_prototype:
        targets.append(add_grid_cloth(stage, "/Scatter/Prototypes/Flag").GetPath())
    scatter.CreatePrototypesRel().SetTargets(targets)
    scatter.CreatePositionsAttr([Gf.Vec3f(2.0, 0.0, 0.0), Gf.Vec3f(-2.0, 0.0, 0.0), Gf.Vec3f(5.0, 0.0, 0.0)])
    turned = Gf.Quath(Gf.Rotation(Gf.Vec3d(0, 1, 0), 90.0).GetQuat())
    scatter.CreateOrientationsAttr([Gf.Quath(1.0), turned, Gf.Quath(1.0)])
    scatter.CreateProtoIndicesAttr([0, 0, 0])
    scatter.DeactivateId(2)
    stage.GetRootLayer().Save()
    return tmp_path / "s.usda"


def test_a_point_instancers_collider_prototype_is_a_collider_at_each_active_instance(tmp_path):
    # The prototype is drawn only at its instances, so that is where its collider is, never where
    # the prototype is defined: the rock's centre through its own offset, the prototype root's,
    # each instance's position and turn, and the instancer's lift. The deactivated instance has none.
    scene = read_stage(point_instancer_stage(tmp_path))
    rock = "/Scatter/Prototypes/RockAsset/Rock"
    assert [c.path for c in scene.colliders] == [
        "/Table", f"{rock} (instance 0 of </Scatter>)", f"{rock} (instance 1 of </Scatter>)"]
    np.testing.assert_allclose([c.translation for c in scene.colliders[1:]], [[2.1, 1.5, 0.0], [-2.0, 1.5, -0.1]],
                               atol=1e-4)  # orientations are half-precision quaternions
    assert [c.dimensions[0] for c in scene.colliders[1:]] == [0.25, 0.25]
    assert scene.warnings == []


@pytest.mark.parametrize("attribute, value, expected", [
    # USD warned and placed no instance ("has 0 instances at time 1, 3 at the start"), or NaN ones
    # (blamed on the prototype's xformOpOrder).
    ("protoIndices", [0, 0, 2], "index 2 is out of range for 1 prototypes at time 1"),
    ("positions", [Gf.Vec3f(0.0)] * 2, "has 2 entries at time 1, for 3 instances (protoIndices)"),
    ("positions", [Gf.Vec3f(0.0), Gf.Vec3f(0.0, float("nan"), 0.0), Gf.Vec3f(0.0)],
     "instance 1 is NaN or infinite at time 1"),
    ("orientations", [Gf.Quath(1.0)] * 2 + [Gf.Quath(float("inf"))], "instance 2 is NaN or infinite at time 1"),
    ("scales", [Gf.Vec3f(1.0), Gf.Vec3f(1.0, 0.0, 1.0), Gf.Vec3f(1.0)], "instance 1 has a zero scale at time 1"),
    ("velocities", [Gf.Vec3f(0.0)] * 2 + [Gf.Vec3f(float("nan"))], "instance 2 is NaN or infinite at time 1"),
])
def test_a_point_instancer_that_cannot_place_its_instances_is_an_error_naming_it(tmp_path, attribute, value,
                                                                                 expected):
    path = point_instancer_stage(tmp_path)
    stage = Usd.Stage.Open(str(path))
    stage.GetPrimAtPath("/Scatter").GetAttribute(attribute).Set(value)
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError) as error:
        read_stage(path)
    assert str(error.value) == f"{path}: </Scatter>.{attribute}: {expected}"


def test_a_point_instancer_inside_instanced_assets_scatters_colliders_in_each(tmp_path):
    # A garden asset (a PointInstancer of two rocks) referenced twice as instances, 5 m apart:
    # four rocks, the instancer and its prototype read through each instance.
    asset = new_stage(tmp_path / "garden.usda")
    UsdGeom.Xform.Define(asset, "/Garden")
    scatter = UsdGeom.PointInstancer.Define(asset, "/Garden/Scatter")
    rock = UsdGeom.Sphere.Define(asset, "/Garden/Scatter/Prototypes/Rock")
    rock.GetPrim().ApplyAPI("ClothColliderAPI")
    scatter.CreatePrototypesRel().SetTargets([rock.GetPath()])
    scatter.CreatePositionsAttr([Gf.Vec3f(1.0, 0.0, 0.0), Gf.Vec3f(-1.0, 0.0, 0.0)])
    scatter.CreateProtoIndicesAttr([0, 0])
    asset.SetDefaultPrim(asset.GetPrimAtPath("/Garden"))
    asset.GetRootLayer().Save()
    shot = new_stage(tmp_path / "shot.usda")
    add_grid_cloth(shot)
    for k in range(2):
        add_instance(shot, f"/World/Garden{k}", "./garden.usda", translate=(0, 0, 5 * k))
    shot.GetRootLayer().Save()
    scene = read_stage(tmp_path / "shot.usda")
    np.testing.assert_allclose([c.translation for c in scene.colliders],
                               [[1, 0, 0], [-1, 0, 0], [1, 0, 5], [-1, 0, 5]])
    assert scene.colliders[2].path == ("/World/Garden1/Scatter/Prototypes/Rock "
                                       "(instance 0 of </World/Garden1/Scatter>)")


@pytest.mark.parametrize("animate", ["nothing", "positions", "velocities", "prototype root"])
def test_a_point_instancers_colliders_follow_whatever_moves_its_instances(tmp_path, animate):
    # Instances read once where nothing can move them (USD's per-time calls were 0.8 s of the
    # stones sample's 0.83 s read), at every substep otherwise: each pose is USD's own.
    stage = new_stage(tmp_path / "s.usda", frames=(1, 4))
    add_grid_cloth(stage)
    scatter = UsdGeom.PointInstancer.Define(stage, "/Pebbles")
    root = UsdGeom.Xform.Define(stage, "/Pebbles/Prototypes/PebbleAsset")
    pebble = UsdGeom.Sphere.Define(stage, "/Pebbles/Prototypes/PebbleAsset/Pebble")
    pebble.GetPrim().ApplyAPI("ClothColliderAPI")
    scatter.CreatePrototypesRel().SetTargets([root.GetPath()])
    scatter.CreateProtoIndicesAttr([0, 0])
    start, end = [Gf.Vec3f(1.0, 0.0, 0.0), Gf.Vec3f(-1.0, 0.0, 0.0)], [Gf.Vec3f(1.0, 2.0, 0.0), Gf.Vec3f(-1.0, 0.0, 3.0)]
    positions = scatter.CreatePositionsAttr(start)
    if animate == "positions":
        positions.Set(start, 1.0)
        positions.Set(end, 4.0)
    elif animate == "velocities":  # static positions carried along their velocities (m/s at 24 fps)
        positions.Set(start, 1.0)
        scatter.CreateVelocitiesAttr().Set([Gf.Vec3f(0.0, 4.0, 0.0), Gf.Vec3f(0.0, 0.0, -8.0)], 1.0)
    elif animate == "prototype root":
        shift = root.AddTranslateOp()
        shift.Set(Gf.Vec3d(0.0, 0.0, 0.0), 1.0)
        shift.Set(Gf.Vec3d(0.0, 0.5, 0.0), 4.0)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    substeps = scene.settings.substeps
    times = 1.0 + np.arange(3 * substeps + 1) / substeps
    expected = []
    for time in times:
        code = Usd.TimeCode(float(time))
        placed = scatter.ComputeInstanceTransformsAtTime(code, Usd.TimeCode(1.0))  # the root's transform in it
        expected.append([np.array(matrix).reshape(4, 4)[3, :3] for matrix in placed])
    expected = np.array(expected)
    assert [c.path for c in scene.colliders] == [f"{pebble.GetPath()} (instance {k} of </Pebbles>)" for k in (0, 1)]
    for k, collider in enumerate(scene.colliders):
        poses = np.broadcast_to(collider.translations, (len(times), 3))
        np.testing.assert_allclose(poses, expected[:, k], atol=1e-6)
    moved = np.abs(expected - expected[:1]).max()
    assert moved == 0.0 if animate == "nothing" else moved > 0.4


def test_world_matrices_at_many_times_are_usds_to_the_bit(tmp_path, monkeypatch):
    # Static prims under an animated rig take the rig's matrices, asked of USD once, times their
    # own transforms: through a Scope, an animated grandchild, a reset of the xform stack, and
    # rotations and scales whose products round.
    import usdcloth.reader as reader

    stage = new_stage(tmp_path / "s.usda", frames=(1, 4))
    rig = UsdGeom.Xform.Define(stage, "/Rig")
    turn = rig.AddRotateXYZOp()
    for time, angles in ((1.0, (0.0, 0.0, 0.0)), (2.5, (10.0, 37.0, -5.0)), (4.0, (30.0, 95.0, 12.0))):
        turn.Set(Gf.Vec3f(*angles), time)
    rig.AddTranslateOp().Set(Gf.Vec3d(0.1, 0.2, 0.3))
    UsdGeom.Scope.Define(stage, "/Rig/Parts")
    arm = UsdGeom.Xform.Define(stage, "/Rig/Parts/Arm")
    arm.AddTranslateOp().Set(Gf.Vec3d(0.7, -0.3, 0.25))
    arm.AddRotateZOp().Set(33.0)
    arm.AddScaleOp().Set(Gf.Vec3f(1.3, 0.7, 1.1))
    hand = UsdGeom.Sphere.Define(stage, "/Rig/Parts/Arm/Hand")
    hand.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.4, 0.0))
    finger = UsdGeom.Xform.Define(stage, "/Rig/Parts/Arm/Hand/Finger")
    bend = finger.AddRotateXOp()
    bend.Set(0.0, 1.0)
    bend.Set(80.0, 4.0)
    tip = UsdGeom.Sphere.Define(stage, "/Rig/Parts/Arm/Hand/Finger/Tip")
    tip.AddTranslateOp().Set(Gf.Vec3d(0.05, 0.0, 0.0))
    apart = UsdGeom.Sphere.Define(stage, "/Rig/Parts/Arm/Apart")  # ignores the rig's transform
    apart.SetResetXformStack(True)
    apart.AddTranslateOp().Set(Gf.Vec3d(2.0, 0.0, 0.0))
    still = UsdGeom.Sphere.Define(stage, "/Still")
    still.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.0, 0.0))
    times = 1.0 + np.arange(3 * 7 + 1) / 7
    asked = []
    sampled = reader._sampled_world_matrices
    monkeypatch.setattr(reader, "_sampled_world_matrices",
                        lambda prim, codes: asked.append(str(prim.GetPath())) or sampled(prim, codes))
    worlds = reader._WorldMatrices()
    for prim in (arm, hand, tip, apart, still, hand):
        expected = np.array([np.array(prim.ComputeLocalToWorldTransform(float(t))) for t in times])
        np.testing.assert_array_equal(worlds(prim.GetPrim(), times), expected)
    # The rig once for the arm and the hand (twice), the finger for its tip, the reset prim its own.
    assert asked == ["/Rig", "/Rig/Parts/Arm/Hand/Finger", "/Rig/Parts/Arm/Apart"]


def test_many_instanced_colliders_are_read_with_a_warning_about_their_cost(tmp_path):
    from usdcloth.reader import MANY_INSTANCED_COLLIDERS

    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    scatter = UsdGeom.PointInstancer.Define(stage, "/Pebbles")
    pebble = UsdGeom.Sphere.Define(stage, "/Pebbles/Prototypes/Pebble")
    pebble.GetPrim().ApplyAPI("ClothColliderAPI")
    scatter.CreatePrototypesRel().SetTargets([pebble.GetPath()])
    count = MANY_INSTANCED_COLLIDERS + 1
    scatter.CreatePositionsAttr([Gf.Vec3f(float(k), 0.0, 0.0) for k in range(count)])
    scatter.CreateProtoIndicesAttr([0] * count)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert len(scene.colliders) == count
    assert scene.warnings == [f"/Pebbles/Prototypes/Pebble: {count} instances from the PointInstancer </Pebbles>, "
                              "each a collider that every cloth point tests in every collision pass (slow)"]


def test_a_cloth_prototype_of_a_point_instancer_is_an_error_naming_it(tmp_path):
    with pytest.raises(UsdClothError) as error:
        read_stage(point_instancer_stage(tmp_path, cloth_prototype=True))
    assert str(error.value) == (f"{tmp_path / 's.usda'}: </Scatter/Prototypes/Flag>: is a prototype of the "
                                "PointInstancer </Scatter>, whose instances cannot be simulated one by one; "
                                "simulate a copy of it outside the instancer")


def test_mesh_colliders_bake_their_scale_and_keep_their_pose(tmp_path):
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01)
    add_grid_cloth(stage)
    points, counts, indices = quad_grid(3, 3, 100.0, 100.0)
    ground = add_mesh(stage, "/Ground", points, counts, indices, cloth=False)
    ground.AddTranslateOp().Set(Gf.Vec3d(0.0, 50.0, 0.0))
    ground.AddRotateXOp().Set(-90.0)
    ground.AddScaleOp().Set(Gf.Vec3f(2.0, 2.0, 1.0))
    ground.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    collider, = read_stage(tmp_path / "s.usda").colliders
    assert collider.shape == ColliderShape.MESH and not collider.animated
    np.testing.assert_allclose(collider.mesh_points, points * [0.02, 0.02, 0.01], atol=1e-12)
    np.testing.assert_allclose(collider.translation, [0, 0.5, 0])
    world = collider.mesh_points @ collider.rotation.T + collider.translation
    np.testing.assert_allclose(world[:, 1], 0.5, atol=1e-12)  # the rotated grid lies flat at 50 cm
    assert len(collider.mesh_triangles) == 8


def test_the_faces_a_mesh_names_as_holes_are_neither_cloth_nor_collider_surface(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    points, counts, indices = quad_grid(4, 4, 1.0, 1.0)  # 16 points, 3 x 3 quads
    add_mesh(stage, "/Cloth", points, counts, indices).CreateHoleIndicesAttr([4, 0])
    ground = add_mesh(stage, "/Ground", points, counts, indices, cloth=False)
    ground.CreateHoleIndicesAttr([4])
    ground.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    quads = np.asarray(indices).reshape(-1, 4)
    kept = lambda *holes: np.delete(quads, holes, axis=0).ravel()  # noqa: E731
    np.testing.assert_array_equal(scene.cloths[0].triangles, triangulate(np.full(7, 4), kept(0, 4)))
    np.testing.assert_array_equal(scene.colliders[0].mesh_triangles, triangulate(np.full(8, 4), kept(4)))
    assert len(scene.cloths[0].points) == 16  # the points stay: the cache writes every one
    # inspect says what became of the faces.
    assert scene.cloths[0].face_notes == ("2 hole faces left out",)
    assert scene.colliders[0].face_notes == ("1 hole face left out",)
    from usdcloth.inspection import inspect_report

    report, ok = inspect_report(str(tmp_path / "s.usda"))
    assert ok and "16 points, 14 triangles (2 hole faces left out)," in report
    assert "16 triangles (1 hole face left out), open" in report


def test_a_mesh_collider_doubled_by_a_reversed_copy_is_read_once(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    points, counts, indices = quad_grid(3, 3, 1.0, 1.0)
    reversed_copy = (np.asarray(indices).reshape(-1, 4)[:, ::-1] + len(points)).ravel()  # its own points
    ground = add_mesh(stage, "/Ground", np.concatenate([points, points]), np.concatenate([counts, counts]),
                      np.concatenate([indices, reversed_copy]), cloth=False).GetPrim()
    ground.ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    collider, = read_stage(tmp_path / "s.usda").colliders
    np.testing.assert_array_equal(collider.mesh_triangles, triangulate(counts, indices))  # the first, as authored
    assert collider.face_notes == ("4 repeated faces left out",)


def test_a_concave_face_is_noted_as_cut(tmp_path):
    # An L-shaped hexagon (2 m square less a quadrant): ear-clipped, not fanned, and noted.
    from conftest import add_mesh as add

    stage = new_stage(tmp_path / "s.usda")
    l_face = [[2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0], [0, 0, 0], [2, 0, 0]]
    add(stage, "/Cloth", np.array(l_face, float), [6], list(range(6)))
    stage.GetRootLayer().Save()
    cloth, = read_stage(tmp_path / "s.usda").cloths
    assert cloth.face_notes == ("1 concave face triangulated inside its outline",) and len(cloth.triangles) == 4


def test_a_mesh_colliders_volume_is_read_and_an_unknown_one_named(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    points, counts, indices = quad_grid(3, 3, 1.0, 1.0)
    ground = add_mesh(stage, "/Ground", points, counts, indices, cloth=False).GetPrim()
    ground.ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    assert read_stage(tmp_path / "s.usda").colliders[0].mesh_volume == "auto"  # the fallback
    for volume in ("solid", "shell"):
        ground.GetAttribute("cloth:collider:meshVolume").Set(volume)
        stage.GetRootLayer().Save()
        assert read_stage(tmp_path / "s.usda").colliders[0].mesh_volume == volume
    ground.GetAttribute("cloth:collider:meshVolume").Set("hollow")
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=r"must be one of auto, solid, shell, got 'hollow'") as error:
        read_stage(tmp_path / "s.usda")
    assert error.value.prim == "/Ground" and error.value.attribute == "cloth:collider:meshVolume"


def test_animated_collider_poses_are_sampled_at_every_substep(tmp_path):
    stage = new_stage(tmp_path / "s.usda", frames=(1, 3))
    add_grid_cloth(stage)
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    move = ball.AddTranslateOp()
    move.Set(Gf.Vec3d(0, 0, 0), 1)
    move.Set(Gf.Vec3d(2.0, 0, 0), 3)
    stage.GetRootLayer().Save()
    collider, = read_stage(tmp_path / "s.usda", ReadOptions(substeps=4)).colliders
    assert collider.animated and len(collider.rotations) == 2 * 4 + 1
    np.testing.assert_allclose(collider.translations[:, 0], np.linspace(0.0, 2.0, 9))


def test_unsupported_collider_types_are_skipped_with_a_warning(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage)
    UsdPhysics.CollisionAPI.Apply(UsdGeom.Xform.Define(stage, "/Group").GetPrim())
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.colliders == [] and any("/Group" in w for w in scene.warnings)


@pytest.mark.parametrize("welded", [False, True])
def test_a_cloth_whose_panels_meet_on_points_of_their_own_is_read_with_a_warning(tmp_path, welded):
    # Two 1 m quads side by side; unwelded, the second has its own points on the first's right edge
    # (an export that splits points at a seam): they share no edge, so the cloth comes apart there.
    stage = new_stage(tmp_path / "s.usda")
    points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)]
    second = [1, 4, 5, 2]
    if not welded:
        points += [(1, 0, 0), (1, 1, 0)]
        second = [6, 4, 5, 7]
    add_mesh(stage, "/Cloth", points, [4, 4], [0, 1, 2, 3] + second)
    stage.GetRootLayer().Save()
    warnings = read_stage(tmp_path / "s.usda").warnings
    if welded:
        assert warnings == []
    else:
        assert warnings == ["/Cloth: 2 of its points lie exactly on others of its points (point 6 on point 1), whose "
                            "faces do not connect to theirs: the cloth is in pieces there and comes apart; weld them "
                            "in the DCC where they are one seam, or set cloth:weldCoincidentPoints to stitch them"]


@pytest.mark.parametrize("pinned", [False, True])
def test_points_on_no_face_are_read_with_a_warning_unless_pinned(tmp_path, pinned):
    # A quad and two points on no face (a modelling leftover): unpinned, they would fall forever.
    stage = new_stage(tmp_path / "s.usda")
    points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (5, 5, 5), (6, 6, 6)]
    add_mesh(stage, "/Cloth", points, [4], [0, 1, 2, 3], **({"pinnedPoints": [4, 5]} if pinned else {}))
    stage.GetRootLayer().Save()
    warnings = read_stage(tmp_path / "s.usda").warnings
    expected = ["/Cloth: 2 of its points are on no face (point 4 first), so they fall as free points of the "
                "cloth's mean mass; delete them in the DCC, or pin them"]
    assert warnings == ([] if pinned else expected)


def test_a_cloth_marked_as_a_collider_too_is_cloth_with_a_warning(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage).GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert [c.path for c in scene.cloths] == ["/Cloth"] and scene.colliders == []
    assert scene.warnings == ["/Cloth: has ClothAPI and ClothColliderAPI; simulated as cloth, not a collider "
                              "(to keep other cloth off it, turn on cloth:selfCollision on both)"]


def test_an_attachment_to_a_cloth_warns_that_only_its_transform_is_followed(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    shirt = add_grid_cloth(stage, "/Shirt", 3, 3)
    button = add_grid_cloth(stage, "/Button", 3, 3, attachedPoints=[0])
    button.GetPrim().GetRelationship("cloth:attachmentTarget").SetTargets([shirt.GetPath()])
    shirt.GetPrim().GetAttribute("cloth:attachedPoints").Set([4])
    shirt.GetPrim().GetRelationship("cloth:attachmentTarget").SetTargets([shirt.GetPath()])
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert sorted(scene.warnings) == [
        "/Button: cloth:attachmentTarget is a cloth; the attached points follow the cloth </Shirt>'s transform, "
        "not its simulated points",
        "/Shirt: cloth:attachmentTarget is a cloth; the attached points follow its own transform, "
        "not its simulated points"]
    assert {c.path: c.attached_points.tolist() for c in scene.cloths} == {"/Shirt": [4], "/Button": [0]}


def test_population_mask_reads_only_the_named_subtrees(tmp_path):
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage, "/A/Cloth")
    add_grid_cloth(stage, "/B/Cloth", density=-1.0)  # broken, but outside the mask
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda", ReadOptions(prim_paths=("/A",)))
    assert [c.path for c in scene.cloths] == ["/A/Cloth"]
    with pytest.raises(UsdClothError, match="cloth:density"):
        read_stage(tmp_path / "s.usda")


@pytest.mark.parametrize("prim_path, message", [
    ("/A/Clth", "</A/Clth>: no such prim on the stage"),
    ("A", "not an absolute prim path: 'A'"),
    ("/A/../B", "not an absolute prim path"),
])
def test_population_mask_names_a_path_that_is_not_a_prim_of_the_stage(tmp_path, prim_path, message):
    # A typo in --prims would otherwise mask every prim out and read as "no cloth on the stage".
    stage = new_stage(tmp_path / "s.usda")
    add_grid_cloth(stage, "/A/Cloth")
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=re.escape(message)) as error:
        read_stage(tmp_path / "s.usda", ReadOptions(prim_paths=("/A/Cloth", prim_path)))
    assert str(error.value).startswith(str(tmp_path / "s.usda"))


@pytest.mark.parametrize("where", ["cloth's parent", "animated sphere", "attachment target"])
def test_a_nan_or_infinite_transform_is_one_error_naming_its_prim_and_time(tmp_path, where):
    # Before, a collider's or a target's reached the solver, which stopped with "blew up at frame 2".
    stage = new_stage(tmp_path / "s.usda", frames=(1, 4))
    cloth = add_grid_cloth(stage, "/Group/Cloth", 3, 3)
    bad, named, time = {"cloth's parent": ("/Group", "/Group/Cloth", 1),
                        "animated sphere": ("/Ball", "/Ball", 2.5),  # the substep interpolating to inf
                        "attachment target": ("/Target", "/Target", 1)}[where]
    if where == "animated sphere":
        ball = UsdGeom.Sphere.Define(stage, "/Ball")
        ball.GetPrim().ApplyAPI("ClothColliderAPI")
        move = ball.AddTranslateOp()
        move.Set(Gf.Vec3d(0, -1, 0), 1)
        move.Set(Gf.Vec3d(0, -1, 0), 2)
        move.Set(Gf.Vec3d(math.inf, -1, 0), 3)
    else:
        UsdGeom.Xform.Define(stage, bad).AddTranslateOp().Set(Gf.Vec3d(0, math.nan, 0))
    if where == "attachment target":
        cloth.GetPrim().GetAttribute("cloth:attachedPoints").Set([0])
        cloth.GetPrim().GetRelationship("cloth:attachmentTarget").SetTargets([bad])
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError) as error:
        read_stage(tmp_path / "s.usda", ReadOptions(substeps=2))
    assert str(error.value) == (f"{tmp_path / 's.usda'}: <{named}>.xformOpOrder: its world transform is NaN or "
                                f"infinite at time {time} (the xformOps of it or an ancestor)")


def test_pinned_points_and_initial_velocities_are_read(tmp_path):
    stage = new_stage(tmp_path / "s.usda", meters_per_unit=0.01)
    cloth = add_grid_cloth(stage, columns=3, rows=3, pinnedPoints=[8, 0, 0])
    cloth.CreateVelocitiesAttr([Gf.Vec3f(0, 100.0, 0)] * 9)
    stage.GetRootLayer().Save()
    cloth = read_stage(tmp_path / "s.usda").cloths[0]
    assert cloth.pinned_points.tolist() == [0, 8]
    np.testing.assert_allclose(cloth.velocities, np.tile([0, 1.0, 0], (9, 1)))


def test_canonical_frames_split_every_pose_into_rotation_scale_and_mirror_at_once():
    # Poses as a rig's collider has them (one a substep): random rotations R, per-axis scales
    # s and translations t, every third one mirrored (its first row negated). Each must come
    # back as a proper rotation, with linear[canonical order] = diag(scale x mirror) rotation^T.
    from usdcloth.reader import _AXIS_ROWS, SHEAR_WARNED, _canonical_frames

    rng = np.random.default_rng(3)
    count = 30
    rotations = np.linalg.qr(rng.normal(size=(count, 3, 3)))[0]
    rotations[np.linalg.det(rotations) < 0, 0] *= -1.0
    scales = rng.uniform(0.2, 3.0, size=(count, 3))
    signs = np.where(np.arange(count) % 3 == 0, -1.0, 1.0)
    matrices = np.zeros((count, 4, 4))
    matrices[:, :3, :3] = scales[:, :, None] * rotations
    matrices[:, 0, :3] *= signs[:, None]
    matrices[:, 3, :3] = rng.normal(size=(count, 3))
    matrices[:, 3, 3] = 1.0
    reader = types.SimpleNamespace(path="/Rig/Arm", error=lambda message, attribute: UsdClothError(message))
    for axis, order in _AXIS_ROWS.items():
        warnings = []
        rotation, translation, scale, mirror = _canonical_frames(matrices, axis, reader, warnings)
        assert warnings == []
        np.testing.assert_allclose(rotation @ rotation.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (count, 3, 3)),
                                   atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(rotation), 1.0, atol=1e-12)
        np.testing.assert_allclose(matrices[:, list(order), :3],
                                   (scale * mirror)[:, :, None] * rotation.transpose(0, 2, 1), atol=1e-12)
        np.testing.assert_allclose(scale, scales[:, list(order)], rtol=1e-14)
        np.testing.assert_array_equal(mirror[:, 0], signs)
        assert (mirror[:, 1:] == 1.0).all()
        np.testing.assert_array_equal(translation, matrices[:, 3, :3])
    # A sheared pose among them: one warning for the prim, its nearest rotation used.
    sheared = matrices.copy()
    sheared[5, 0, :3] += 0.3 * sheared[5, 1, :3]
    warnings = []
    rotation, _, _, _ = _canonical_frames(sheared, "Z", reader, warnings)
    assert warnings == ["/Rig/Arm: sheared transform; the collider uses its nearest rotation"]
    np.testing.assert_allclose(rotation[5] @ rotation[5].T, np.eye(3), atol=1e-12)
    sheared[7, 2, :3] = 0.0
    with pytest.raises(UsdClothError, match="zero scale"):
        _canonical_frames(sheared, "Z", reader, [])
    # Half-precision orientations (a PointInstancer's) skew the rows by up to ~1.2e-3: no
    # warning, and still a rotation.
    half_precision = matrices.copy()
    half_precision[:, :3, :3] = half_precision[:, :3, :3].astype(np.float16)
    assert 1e-4 < _off_orthogonal(half_precision).max() < SHEAR_WARNED
    warnings = []
    rotation, _, _, _ = _canonical_frames(half_precision, "Z", reader, warnings)
    assert warnings == []
    np.testing.assert_allclose(rotation @ rotation.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (count, 3, 3)),
                               atol=1e-12)


def _off_orthogonal(matrices):
    rows = matrices[:, :3, :3] / np.linalg.norm(matrices[:, :3, :3], axis=2)[:, :, None]
    return np.abs(rows @ rows.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))


def test_attributes_read_at_the_start_only_warn_where_their_animation_changes_them(tmp_path):
    # Pins released at frame 10, a ball that grows, a mesh whose topology changes and substeps
    # keyed up: each is taken at the start frame (a warning names it); an attribute sampled at
    # every frame with one value (as exports do) is not warned of.
    from pxr import Vt

    stage = new_stage(tmp_path / "s.usda")
    cloth = add_grid_cloth(stage, "/Cloth", pinnedPoints=Vt.IntArray([30, 35]))
    pins = cloth.GetPrim().GetAttribute("cloth:pinnedPoints")
    pins.Set(Vt.IntArray([30, 35]), 1)
    pins.Set(Vt.IntArray([]), 10)
    for frame in (1, 12, 24):  # one value at every sample
        cloth.GetPrim().GetAttribute("cloth:density").Set(0.2, frame)
        cloth.GetFaceVertexCountsAttr().Set(cloth.GetFaceVertexCountsAttr().Get(), frame)
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    ball.CreateRadiusAttr().Set(0.1, 1)
    ball.GetRadiusAttr().Set(0.3, 24)
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    body = add_mesh(stage, "/Body", *quad_grid(3, 3, 1.0, 1.0), cloth=False)
    body.GetPrim().ApplyAPI("ClothColliderAPI")
    indices = np.array(body.GetFaceVertexIndicesAttr().Get())
    body.GetFaceVertexIndicesAttr().Set(Vt.IntArray(indices.tolist()), 1)
    body.GetFaceVertexIndicesAttr().Set(Vt.IntArray(np.roll(indices, 1).tolist()), 24)
    settings = UsdGeom.Scope.Define(stage, "/Settings").GetPrim()
    settings.ApplyAPI("ClothSceneAPI")
    settings.GetAttribute("cloth:substeps").Set(10, 1)
    settings.GetAttribute("cloth:substeps").Set(40, 12)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    animated = [w for w in scene.warnings if "animated; only" in w]
    assert sorted(animated) == [
        "/Ball: radius is animated; only its value at the start frame (1) is used",
        "/Body: faceVertexIndices is animated; only its value at the start frame (1) is used",
        "/Cloth: cloth:pinnedPoints is animated; only its value at the start frame (1) is used; to let pins go "
        "partway, set cloth:releaseTime (and cloth:releasedPoints)",
        "/Settings: cloth:substeps is animated; only its value at the start frame (1) is used",
    ]
    assert list(scene.cloths[0].pinned_points) == [30, 35] and scene.colliders[0].dimensions[0] == pytest.approx(0.1)
    assert scene.settings.substeps == 10


def test_filtered_pairs_and_collision_groups_are_read(tmp_path):
    # A cloth whose FilteredPairsAPI names a collider, and a collision group holding the cloth that
    # filters the group holding the ball (and one that holds a box, filtering nothing): both read,
    # as the paths of the colliders it does not meet (tests/test_filtering.py runs them), no warning.
    stage = new_stage(tmp_path / "s.usda")
    cloth = add_grid_cloth(stage, "/Cloth").GetPrim()
    ball = UsdGeom.Sphere.Define(stage, "/Ball").GetPrim()
    ball.ApplyAPI("ClothColliderAPI")
    UsdPhysics.FilteredPairsAPI.Apply(cloth).CreateFilteredPairsRel().SetTargets([ball.GetPath()])
    cloths = UsdPhysics.CollisionGroup.Define(stage, "/Groups/Cloths")
    cloths.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets([cloth.GetPath()])
    props = UsdPhysics.CollisionGroup.Define(stage, "/Groups/Props")
    props.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets([ball.GetPath()])
    cloths.CreateFilteredGroupsRel().SetTargets([props.GetPath()])
    box = UsdGeom.Cube.Define(stage, "/Box").GetPrim()
    box.ApplyAPI("ClothColliderAPI")
    UsdPhysics.CollisionGroup.Define(stage, "/Groups/Boxes").GetCollidersCollectionAPI().CreateIncludesRel() \
        .SetTargets([box.GetPath()])
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "s.usda")
    assert scene.warnings == []
    assert scene.cloths[0].group_filtered_paths == ("/Ball",)
    assert scene.cloths[0].filtered_paths == ("/Ball",) and scene.colliders[0].filtered_paths == ()
