"""Cloth points attached to an animated prim follow it."""

import numpy as np
import pytest
from conftest import add_grid_cloth, cape_rig_stage, new_stage
from pxr import Gf, Sdf, Usd, UsdGeom

from usdcloth.errors import UsdClothError
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.reference import ReferenceSolver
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


def test_a_cloth_attached_to_a_moving_target_starts_riding_with_it(tmp_path):
    # The rig turns about the world's y axis at 9 degrees a frame (omega 216 deg/s) and hops at
    # 6 cm a frame (1.44 m/s) from the first frame: every cape point starts at
    # omega y x p + (0, 1.44, 0) m/s, to the difference over a hundredth of a frame (about
    # omega^2 h |p| / 2 = 4e-3 m/s at the cape's 1.4 m from the axis). Started so, the first
    # frame stretches it 0.21%, against 3.03% from rest, where its attached row jerks it along.
    source = cape_rig_stage(tmp_path)
    cloth = read_stage(source).cloths[0]
    assert cloth.velocities_source == "attachment"
    p, omega = cloth.points, np.radians(9.0 * 24)
    expected = omega * np.stack([p[:, 2], np.zeros(len(p)), -p[:, 0]], axis=1) + [0.0, 1.44, 0.0]
    np.testing.assert_allclose(cloth.velocities, expected, atol=6e-3)
    first = simulate(str(source), str(tmp_path / "out.usdc"), device="cpu").metrics[0].strain_max
    stage = Usd.Stage.Open(str(source))
    UsdGeom.Mesh(stage.GetPrimAtPath("/Cape")).CreateVelocitiesAttr([Gf.Vec3f(0.0)] * 100)
    stage.GetRootLayer().Save()
    assert read_stage(source).cloths[0].velocities_source == "authored"
    from_rest = simulate(str(source), str(tmp_path / "rest.usdc"), device="cpu").metrics[0].strain_max
    assert first < 0.005 < 0.02 < from_rest, (first, from_rest)


def test_a_cloth_that_a_pin_holds_still_does_not_ride_with_its_attachment_target(tmp_path):
    # A still pin holds part of the cloth where it is, so its attachment's motion is no motion
    # of the whole cloth: it starts at rest.
    stage = Usd.Stage.Open(str(cape_rig_stage(tmp_path)))
    stage.GetPrimAtPath("/Cape").GetAttribute("cloth:pinnedPoints").Set([0])
    stage.GetRootLayer().Save()
    cloth = read_stage(tmp_path / "in.usda").cloths[0]
    assert cloth.velocities_source == "none" and not cloth.velocities.any()


def test_attached_points_without_a_target_are_an_error(tmp_path):
    with pytest.raises(UsdClothError, match=r"</Cape>\.cloth:attachmentTarget: .*exactly one target"):
        read_stage(cape_rig_stage(tmp_path, target=None))


def test_an_attachment_target_must_exist(tmp_path):
    with pytest.raises(UsdClothError, match=r"target </Nowhere> is not an xformable prim"):
        read_stage(cape_rig_stage(tmp_path, target="/Nowhere"))


def test_attached_point_indices_are_checked(tmp_path):
    with pytest.raises(UsdClothError, match=r"cloth:attachedPoints: index 100 is out of range for 100 points"):
        read_stage(cape_rig_stage(tmp_path, attached=[5, 100]))


def deforming_body_stage(tmp_path, *, collider: bool = True):
    """A cloth lying on a box mesh /Body whose points stretch 1.5x along x and rise 0.2 m over
    frames 1 to 7, its row 20-24 attached to the box (a collider, or not)."""
    from conftest import add_mesh
    from usdcloth.shapes import box_mesh

    stage = new_stage(tmp_path / "in.usda", frames=(1, 7))
    points, counts, indices = box_mesh((0.5, 0.1, 0.5))
    body = add_mesh(stage, "/Body", points, counts, indices, cloth=False)
    if collider:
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
    return tmp_path / "in.usda"


def test_points_attached_to_a_deforming_mesh_follow_its_surface(tmp_path):
    """The attached row, bound to the box's top face by barycentrics, stretches and rises with it."""
    assert read_stage(deforming_body_stage(tmp_path)).warnings == []
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "out.usdc"), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    start = world(out, "/Cloth", 1)[20:25]
    for time in range(1, 8):
        s = (time - 1) / 6
        expected = start * [1 + 0.5 * s, 1, 1] + [0, 0.2 * s, 0]
        np.testing.assert_allclose(world(out, "/Cloth", time)[20:25], expected, atol=1e-4)


def test_a_cloth_attached_to_a_deforming_mesh_starts_with_its_surfaces_motion(tmp_path):
    # The box stretches 1.5x along x about its centre and rises 0.2 m over 6 frames: the row's
    # nearest vertices (the top face's) move up 0.2 / 6 m a frame and apart symmetrically, so the
    # best rigid fit is the rise alone, 0.8 m/s, for every cloth point.
    cloth = read_stage(deforming_body_stage(tmp_path)).cloths[0]
    assert cloth.velocities_source == "attachment"
    np.testing.assert_allclose(cloth.velocities, np.tile([0.0, 0.8, 0.0], (25, 1)), atol=1e-6)


def test_a_cloth_attached_to_a_turning_deforming_mesh_rides_its_rigid_motion(tmp_path):
    # A box mesh whose authored points turn 6 degrees a frame about the vertical through (0.3, 0, 0)
    # and slide 5 cm a frame along z (a skinned or simulated body's, baked): the rigid fit of the
    # first frame's motion is that motion, so each cloth point starts at (R (p - c) + c + dz - p) /
    # frame_dt, the first frame's chord, exactly as the solver moves the surface; the cloth's
    # first frame then stretches it far less than from rest.
    from conftest import add_mesh

    from usdcloth.shapes import box_mesh

    stage = new_stage(tmp_path / "in.usda", frames=(1, 4))
    points, counts, indices = box_mesh((0.5, 0.1, 0.5))
    body = add_mesh(stage, "/Body", points, counts, indices, cloth=False)
    body.GetPrim().ApplyAPI("ClothColliderAPI")
    centre = np.array([0.3, 0.0, 0.0])

    def turned(frame):
        angle = np.radians(6.0 * (frame - 1))
        turn = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
        return (points - centre) @ turn.T + centre + [0.0, 0.0, 0.05 * (frame - 1)], turn

    for frame in range(1, 5):
        body.GetPointsAttr().Set([Gf.Vec3f(*p) for p in turned(frame)[0]], frame)
    cloth = add_grid_cloth(stage, "/Cloth", 5, 5, size=0.8)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.1, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    cloth.GetPrim().GetAttribute("cloth:attachedPoints").Set(list(range(20, 25)))
    cloth.GetPrim().GetRelationship("cloth:attachmentTarget").SetTargets([Sdf.Path("/Body")])
    stage.GetRootLayer().Save()
    cloth = read_stage(tmp_path / "in.usda").cloths[0]
    _, turn = turned(2)
    expected = ((cloth.points - centre) @ turn.T + centre + [0.0, 0.0, 0.05] - cloth.points) * 24
    assert cloth.velocities_source == "attachment"
    np.testing.assert_allclose(cloth.velocities, expected, atol=1e-4)  # float32 frames: 1e-7 m over 1/24 s
    # Riding, the first frame stretches it 0.05%; from rest (velocities authored as zero), 0.75%.
    riding = simulate(str(tmp_path / "in.usda"), str(tmp_path / "riding.usdc"), device="cpu").metrics[0].strain_max
    UsdGeom.Mesh(stage.GetPrimAtPath("/Cloth")).CreateVelocitiesAttr([Gf.Vec3f(0.0)] * 25)
    stage.GetRootLayer().Save()
    from_rest = simulate(str(tmp_path / "in.usda"), str(tmp_path / "rest.usdc"), device="cpu").metrics[0].strain_max
    assert riding < 0.002 < 0.005 < from_rest, (riding, from_rest)


def test_points_attached_to_a_deforming_mesh_that_is_no_collider_follow_its_transform_with_a_warning(tmp_path):
    scene = read_stage(deforming_body_stage(tmp_path, collider=False))
    assert scene.warnings == ["/Cloth: cloth:attachmentTarget </Body> is a mesh whose points animate (or that "
                              "UsdSkel skins) but not a collider, so the attached points follow its transform only, "
                              "not its surface; apply ClothColliderAPI to it to follow its surface"]
    assert len(scene.cloths[0].attachment_rotations) == 1  # the box's transform does not move


def pinned_cloth_stage(tmp_path, *, moving_parent=False, deforming=False, frames=(1, 24)):
    """A 0.5 m cloth of 6 x 6 points hanging in the x-y plane, its top row pinned, under /Car.
    ``moving_parent``: /Car drives along +x at 2.4 m/s (0.1 m a frame) and turns about y by
    3 degrees a frame; ``deforming``: the cloth's own points, authored at the first and last
    frames only, rise 0.5 m over the run (USD interpolates the frames between)."""
    from pxr import Vt

    stage = new_stage(tmp_path / "in.usda", frames=frames)
    car = UsdGeom.Xform.Define(stage, "/Car")
    if moving_parent:
        translate, rotate = car.AddTranslateOp(), car.AddRotateYOp()
        for frame in range(frames[0], frames[1] + 1):
            translate.Set(Gf.Vec3d(0.1 * (frame - frames[0]), 0.0, 0.0), frame)
            rotate.Set(3.0 * (frame - frames[0]), frame)
    cloth = add_grid_cloth(stage, "/Car/Flag", 6, 6, size=0.5, pinnedPoints=Vt.IntArray(list(range(30, 36))))
    if deforming:
        points = np.array(cloth.GetPointsAttr().Get(), dtype=float)
        for frame in frames:
            risen = points + [0.0, 0.5 * (frame - frames[0]) / (frames[1] - frames[0]), 0.0]
            cloth.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(risen.astype(np.float32)), frame)
    stage.GetRootLayer().Save()
    return tmp_path / "in.usda"


@pytest.mark.parametrize("moving_parent, deforming", [(True, False), (False, True), (True, True)],
                         ids=["parent-moves", "points-animate", "both"])
def test_pinned_points_follow_the_animation_of_their_prim_and_its_points(tmp_path, moving_parent, deforming):
    # Pins are where the animation puts them, as in a DCC (a flag on a moving car, a skinned
    # garment's waistband): at every frame, the authored points (interpolated between the two
    # authored frames) through the prim's world transform, to float32 round-off.
    source = pinned_cloth_stage(tmp_path, moving_parent=moving_parent, deforming=deforming)
    scene = read_stage(source)
    animation = scene.cloths[0].pin_animation
    assert animation.world_from_local.shape == (23 * 10 + 1, 4, 4)  # every substep boundary
    # Every frame's points where they animate, one frame where only the transform moves them; float32, as authored.
    assert animation.local_frames.shape == ((24 if deforming else 1), 6, 3)
    assert animation.local_frames.dtype == np.float32
    assert not ReferenceSolver.mirrors(build_model(scene))  # the float64 mirror's pins stay still
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu")
    out, authored = Usd.Stage.Open(str(tmp_path / "out.usdc")), Usd.Stage.Open(str(source))
    start = np.array(UsdGeom.Mesh(authored.GetPrimAtPath("/Car/Flag")).GetPointsAttr().Get(1), dtype=float)
    for time in range(1, 25):
        rise = 0.5 * (time - 1) / 23 if deforming else 0.0
        angle = np.radians(3.0 * (time - 1)) if moving_parent else 0.0
        turn = np.array([[np.cos(angle), 0, -np.sin(angle)], [0, 1, 0], [np.sin(angle), 0, np.cos(angle)]])
        expected = (start[30:36] + [0, rise, 0]) @ turn + [0.1 * (time - 1) if moving_parent else 0.0, 0, 0]
        np.testing.assert_allclose(world(out, "/Car/Flag", time)[30:36], expected, atol=2e-6)
    hem = world(out, "/Car/Flag", 24)[:6]
    pins = world(out, "/Car/Flag", 24)[30:36]
    assert np.abs(hem.mean(axis=0)[[0, 2]] - pins.mean(axis=0)[[0, 2]]).max() < 0.25  # the rest carried along
    assert 0.4 < pins[:, 1].mean() - hem[:, 1].mean() < 0.55  # hanging below the pins, as long as the cloth


@pytest.mark.parametrize("moving_parent, deforming", [(True, False), (False, True), (True, True)],
                         ids=["parent-moves", "points-animate", "both"])
def test_a_cloth_starts_with_the_velocity_its_animation_has_at_the_start(tmp_path, moving_parent, deforming):
    # The car drives along +x at 0.1 m a frame (2.4 m/s) and turns about +y at 3 degrees a frame
    # (omega 72 deg/s); the cloth's points rise 0.5 m over 23 frames. At the start the rotation
    # is the identity, so every point p moves at (2.4, 0, 0) + omega y x p + (0, 0.5 * 24 / 23, 0)
    # m/s. The reader's difference over a hundredth of a frame (1/2400 s) is off that
    # derivative by about omega^2 h |p| / 2 = 1.6e-4 m/s at the cloth's 0.5 m.
    scene = read_stage(pinned_cloth_stage(tmp_path, moving_parent=moving_parent, deforming=deforming))
    cloth = scene.cloths[0]
    assert cloth.velocities_source == "animation"
    omega = np.radians(3.0 * 24) if moving_parent else 0.0
    p = cloth.points
    expected = np.zeros_like(p)
    expected[:, 0] += 2.4 if moving_parent else 0.0
    expected += omega * np.stack([p[:, 2], np.zeros(len(p)), -p[:, 0]], axis=1)  # omega y x p
    expected[:, 1] += 0.5 * 24 / 23 if deforming else 0.0
    np.testing.assert_allclose(cloth.velocities, expected, atol=4e-4)
    # The same at any substeps: a finer run (refinement, a report's reference) starts the same.
    from usdcloth.reader import ReadOptions

    finer = read_stage(tmp_path / "in.usda", ReadOptions(substeps=40)).cloths[0]
    assert np.array_equal(finer.velocities, cloth.velocities)


def test_a_cloth_starts_at_rest_where_nothing_animates_it_or_its_velocities_say_so(tmp_path):
    # A still stage; a transform time-sampled to the same place at every frame; and the moving
    # car with the cloth's velocities authored as zero, which win over its animation.
    from pxr import Vt

    assert read_stage(pinned_cloth_stage(tmp_path)).cloths[0].velocities_source == "none"
    stage = Usd.Stage.Open(str(tmp_path / "in.usda"))
    still = UsdGeom.Xform(stage.GetPrimAtPath("/Car")).AddTranslateOp()
    for frame in (1, 12, 24):
        still.Set(Gf.Vec3d(0.3, 0.0, 0.0), frame)
    stage.GetRootLayer().Save()
    cloth = read_stage(tmp_path / "in.usda").cloths[0]
    assert cloth.velocities_source == "none" and not cloth.velocities.any()
    (tmp_path / "moving").mkdir()
    moving = pinned_cloth_stage(tmp_path / "moving", moving_parent=True)
    stage = Usd.Stage.Open(str(moving))
    UsdGeom.Mesh(stage.GetPrimAtPath("/Car/Flag")).CreateVelocitiesAttr(Vt.Vec3fArray(36))
    stage.GetRootLayer().Save()
    cloth = read_stage(moving).cloths[0]
    assert cloth.velocities_source == "authored" and not cloth.velocities.any()


@pytest.mark.parametrize("meters_per_unit", [1.0, 0.01])
def test_a_pinned_cloth_on_a_prim_moving_at_5_m_per_s_from_the_start_is_not_yanked(tmp_path, meters_per_unit):
    # A 0.75 x 0.75 m cloth pinned along its top edge under a prim that drives at 5 m/s from the
    # first frame, undamped (damping acts on world velocity, as air drag, which would swing it
    # back). Started at rest (its velocities authored as zero, as before the reader took them
    # from the animation), the pins yank it to 5 m/s in one substep and it stretches by tens of
    # percent; starting with the animation's velocity, it rides along as unstretched as the same
    # cloth hanging from a prim that stands still.
    from pxr import Vt

    unit = 1.0 / meters_per_unit  # stage units a metre
    strains = {}
    for case in ("still", "at rest", "moving with it"):
        path = tmp_path / f"{case.replace(' ', '_')}.usda"
        stage = new_stage(path, meters_per_unit=meters_per_unit, frames=(1, 12))
        drive = UsdGeom.Xform.Define(stage, "/Float").AddTranslateOp()
        for frame in range(1, 13):
            drive.Set(Gf.Vec3d(0.0 if case == "still" else 5.0 * unit * (frame - 1) / 24, 0.0, 0.0), frame)
        cloth = add_grid_cloth(stage, "/Float/Banner", 16, 16, size=0.75 * unit,
                               pinnedPoints=Vt.IntArray(list(range(240, 256))), damping=0.0)
        if case == "at rest":
            cloth.CreateVelocitiesAttr(Vt.Vec3fArray(256))
        stage.GetRootLayer().Save()
        speeds = np.linalg.norm(read_stage(path).cloths[0].velocities, axis=1)
        np.testing.assert_allclose(speeds, 5.0 if case == "moving with it" else 0.0, rtol=1e-6)
        strains[case] = simulate(str(path), str(tmp_path / f"{path.stem}.usdc"), device="cpu").max_strain
    assert strains["still"] < 1e-4 and strains["moving with it"] < 1e-4 and strains["at rest"] > 0.1, strains


def test_pins_of_a_prim_that_nothing_animates_stay_and_an_animation_that_misses_them_is_no_animation(tmp_path):
    from pxr import Vt

    assert read_stage(pinned_cloth_stage(tmp_path)).cloths[0].pin_animation is None
    stage = Usd.Stage.Open(str(tmp_path / "in.usda"))
    points = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Car/Flag")).GetPointsAttr().Get(), dtype=float)
    for frame in (1, 24):  # only the free hem moves
        moved = points.copy()
        moved[:6, 2] += 0.01 * frame
        UsdGeom.Mesh(stage.GetPrimAtPath("/Car/Flag")).GetPointsAttr().Set(
            Vt.Vec3fArray.FromNumpy(moved.astype(np.float32)), frame)
    stage.GetRootLayer().Save()
    assert read_stage(tmp_path / "in.usda").cloths[0].pin_animation is None


def test_a_cloth_whose_point_count_changes_is_an_error_naming_the_time(tmp_path):
    from pxr import Vt

    source = pinned_cloth_stage(tmp_path, deforming=True)
    stage = Usd.Stage.Open(str(source))
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/Car/Flag")).GetPointsAttr()
    points.Set(Vt.Vec3fArray(list(points.Get(24))[:20]), 24)
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=r"the point count changes at time 24 \(36 -> 20\)") as error:
        read_stage(source)
    assert error.value.attribute == "points"


def test_pinned_points_follow_their_animation_when_hard_frames_run_again_at_more_substeps(tmp_path):
    # A max-strain target so low that every frame climbs to 8x: the finer solvers take the
    # pins' positions subsampled from the finest substeps' (refine.model_at).
    from usdcloth.reader import ReadOptions

    source = pinned_cloth_stage(tmp_path, moving_parent=True, frames=(1, 6))
    scene = read_stage(source, ReadOptions(max_strain=1e-9))
    assert scene.cloths[0].pin_animation.substeps == 80
    simulate(str(source), str(tmp_path / "out.usdc"), options=ReadOptions(max_strain=1e-9), device="cpu")
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    for time in range(1, 7):
        np.testing.assert_allclose(world(out, "/Car/Flag", time)[30:36],
                                   scene.cloths[0].pin_animation.positions([(time - 1) * 80])[0], atol=2e-6)


def test_a_pin_animation_subsampled_keeps_its_positions_at_the_coarser_boundaries():
    # Two frames of three pins, a frame of 4 substeps of a turn about z and a slide along x: the
    # positions are the frames' points interpolated and carried by each boundary's matrix; at
    # every other boundary, the animation at 2 substeps gives the same.
    from usdcloth.scene import PinAnimation

    local = np.array([[[1.0, 0, 0], [0, 1, 0], [0, 0, 1]], [[1.0, 0, 2], [0, 1, 2], [0, 0, 3]]])
    matrices = np.tile(np.eye(4), (5, 1, 1))
    for k in range(5):
        angle = 0.1 * k
        matrices[k, :2, :2] = [[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]]  # row vectors
        matrices[k, 3, 0] = 0.5 * k
    animation = PinAnimation(local, matrices, meters_per_unit=0.01, substeps=4)
    assert animation.substeps == 4
    halfway = animation.positions([2])[0]
    expected = (0.5 * (local[0] + local[1])) @ matrices[2, :3, :3] + matrices[2, 3, :3]
    np.testing.assert_allclose(halfway, expected * 0.01, rtol=1e-12)
    coarse = animation.subsampled(2)
    assert coarse.substeps == 2
    np.testing.assert_array_equal(coarse.positions(range(3)), animation.positions([0, 2, 4]))
