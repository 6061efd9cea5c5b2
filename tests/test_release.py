"""Pinned and attached points that let go partway through the run (cloth:releaseTime,
cloth:releasedPoints): before it they follow their pin or target, from the first frame
that starts at or after it they are simulated, carrying on with their motion's velocity."""

import numpy as np
import pytest
from conftest import add_grid_cloth, cape_rig_stage, new_stage
from pxr import Gf, Usd, UsdGeom, Vt

from usdcloth.errors import UsdClothError
from usdcloth.model import build_model
from usdcloth.reader import ReadOptions, read_stage
from usdcloth.simulate import simulate

DRIVE = 0.05  # [m a frame]: 1.2 m/s at 24 frames a second


def world(stage, path, time):
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
    local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    return local @ matrix[:3, :3] + matrix[3, :3]


def carried_sheet_stage(tmp_path, *, release_time=10.0, released=None, pinned=None, frames=(1, 24), **attributes):
    """A 0.4 m 5 x 5 sheet, undamped, every point pinned (``pinned``: these only) under /Rig,
    which drives along +x at DRIVE a frame; it lets go at ``release_time`` (None: never)."""
    stage = new_stage(tmp_path / "in.usda", frames=frames)
    drive = UsdGeom.Xform.Define(stage, "/Rig").AddTranslateOp()
    for frame in frames:
        drive.Set(Gf.Vec3d(DRIVE * (frame - frames[0]), 1.0, 0.0), frame)
    sheet = add_grid_cloth(stage, "/Rig/Sheet", 5, 5, size=0.4, damping=0.0,
                           pinnedPoints=Vt.IntArray(list(range(25)) if pinned is None else list(pinned)),
                           **attributes)
    if release_time is not None:
        sheet.GetPrim().GetAttribute("cloth:releaseTime").Set(float(release_time))
    if released is not None:
        sheet.GetPrim().GetAttribute("cloth:releasedPoints").Set(Vt.IntArray(list(released)))
    stage.GetRootLayer().Save()
    return tmp_path / "in.usda"


@pytest.mark.parametrize("max_strain", [0.0, 0.01], ids=["plain", "refined"])
def test_a_carried_sheet_let_go_flies_on_with_its_carriers_velocity_and_falls(tmp_path, max_strain):
    # Every point rides /Rig at u = 1.2 m/s along +x until time 10, then lets go: from there
    # x(t) = x(10) + u s + g s^2 / 2 with s = (t - 10) / 24 s, a rigid throw that no constraint
    # bends, so it holds to float32 round-off (each point's carried velocity is its last
    # substep's motion over dt, off by about 1e-7 m / (1/240 s) = 2.4e-5 m/s).
    source = carried_sheet_stage(tmp_path)
    scene = read_stage(source)
    assert scene.cloths[0].release_frame == 9  # the frame from time 10 to 11
    assert scene.release_frames == [9]
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu", options=ReadOptions(max_strain=max_strain))
    out, authored = Usd.Stage.Open(str(tmp_path / "out.usdc")), Usd.Stage.Open(str(source))
    start = world(authored, "/Rig/Sheet", 1)
    gravity = np.array([0.0, -9.81, 0.0])
    for time in range(1, 25):
        if time <= 10:
            expected = start + [DRIVE * (time - 1), 0.0, 0.0]
        else:
            s = (time - 10) / 24.0
            expected = start + [DRIVE * 9, 0.0, 0.0] + np.array([1.2, 0.0, 0.0]) * s + 0.5 * gravity * s * s
        np.testing.assert_allclose(world(out, "/Rig/Sheet", time), expected, atol=2e-4, err_msg=f"time {time}")
    # Let go, it is 14 frames behind the rig's own drive by the fall alone: 0.7 m below it.
    assert world(out, "/Rig/Sheet", 24)[:, 1].mean() < start[:, 1].mean() - 0.65


def test_released_points_let_go_and_the_others_keep_holding(tmp_path):
    # A sheet held by two corners of its top row (points 20 and 24) that lets go of one of
    # them (24) at time 6: it swings down from the corner that holds, which stays where the rig
    # carries it; the corner let go falls away from its rig position.
    source = carried_sheet_stage(tmp_path, release_time=6, released=[24], pinned=[20, 24])
    scene = read_stage(source)
    model = build_model(scene.released_at(scene.cloths[0].release_frame))
    assert model.particle_inv_mass[20] == 0.0 and model.particle_inv_mass[24] > 0.0
    assert build_model(scene).particle_inv_mass[24] == 0.0
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu")
    out, authored = Usd.Stage.Open(str(tmp_path / "out.usdc")), Usd.Stage.Open(str(source))
    start = world(authored, "/Rig/Sheet", 1)
    for time in (1, 6, 12, 24):
        rig = np.array([DRIVE * (time - 1), 0.0, 0.0])
        np.testing.assert_allclose(world(out, "/Rig/Sheet", time)[20], start[20] + rig, atol=1e-6)
        if time <= 6:
            np.testing.assert_allclose(world(out, "/Rig/Sheet", time)[24], start[24] + rig, atol=1e-6)
    last = world(out, "/Rig/Sheet", 24)
    assert np.linalg.norm(last[24] - (start[24] + [DRIVE * 23, 0.0, 0.0])) > 0.2  # swung away
    assert np.linalg.norm(last[24] - last[20]) < 0.4 * 1.02  # held to the other corner by the sheet


def test_attached_points_let_go_and_the_cape_comes_off_its_rig(tmp_path):
    # The cape rig's top row (attached to the turning, hopping shoulders) lets go at time 6,
    # the top of the hop: until then it follows the shoulders as the same cape held all the
    # way does; after, it flies on up with the hop's 1.44 m/s and falls, 6 frames later
    # (1.44 m/s x 0.25 s - g (0.25 s)^2 / 2) about 5 cm above where it let go, while the
    # shoulders come 30 cm down.
    (tmp_path / "held").mkdir()
    held_source = cape_rig_stage(tmp_path / "held")
    source = cape_rig_stage(tmp_path)
    stage = Usd.Stage.Open(str(source))
    stage.GetPrimAtPath("/Cape").GetAttribute("cloth:releaseTime").Set(6.0)
    stage.GetRootLayer().Save()
    simulate(str(held_source), str(tmp_path / "held.usdc"), device="cpu")
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu")
    held, released = Usd.Stage.Open(str(tmp_path / "held.usdc")), Usd.Stage.Open(str(tmp_path / "out.usdc"))
    top = list(range(90, 100))
    for time in range(1, 7):
        np.testing.assert_array_equal(world(released, "/Cape", time), world(held, "/Cape", time))
    let_go = world(released, "/Cape", 6)[top, 1].mean()  # [cm], as the stage
    rise = world(released, "/Cape", 12)[top, 1].mean() - let_go
    assert 3.0 < rise < 6.0, rise  # 1.44 m/s x 0.25 s - g (0.25 s)^2 / 2 = 5.3 cm, less the drag of the cape below
    assert let_go - world(held, "/Cape", 12)[top, 1].mean() > 25.0  # the held top row came down with the hop


def test_written_velocities_of_carried_pins_are_their_motion(tmp_path):
    # Pinned points riding a driving prim move at 1.2 m/s: the cache's velocities (motion
    # blur) say so, where they were zero before the solver kept a pinned point's motion.
    source = carried_sheet_stage(tmp_path, release_time=None)
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu", write_velocities=True)
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    for time in (2, 12, 24):
        velocities = np.array(UsdGeom.Mesh(out.GetPrimAtPath("/Rig/Sheet")).GetVelocitiesAttr().Get(time))
        np.testing.assert_allclose(velocities, np.tile([1.2, 0.0, 0.0], (25, 1)), atol=1e-4)


def test_a_release_at_or_before_the_start_reads_the_points_as_free(tmp_path):
    # Released at the start frame, the points are simulated from the first frame: a sheet that
    # starts with its carrier's velocity, nothing pinned, no later part.
    scene = read_stage(carried_sheet_stage(tmp_path, release_time=1, released=range(10)))
    cloth = scene.cloths[0]
    assert cloth.release_frame is None and scene.release_frames == []
    np.testing.assert_array_equal(cloth.pinned_points, np.arange(10, 25))
    np.testing.assert_allclose(cloth.velocities[:, 0], 1.2, rtol=1e-5)


def test_a_release_is_at_the_first_frame_that_starts_at_or_after_it(tmp_path):
    for release_time, frame in ((2.0, 1), (9.5, 9), (23.0, 22)):
        (tmp_path / str(release_time)).mkdir()
        scene = read_stage(carried_sheet_stage(tmp_path / str(release_time), release_time=release_time))
        assert scene.cloths[0].release_frame == frame, release_time


def test_a_release_nothing_lets_go_of_is_warned_of(tmp_path):
    cases = {"after the end": dict(release_time=23.5), "no time": dict(release_time=None, released=[0]),
             "nothing held": dict(release_time=5, pinned=[])}
    warned = {}
    for case, attributes in cases.items():
        (tmp_path / case).mkdir()
        scene = read_stage(carried_sheet_stage(tmp_path / case, **attributes))
        assert scene.cloths[0].release_frame is None
        warned[case] = [w for w in scene.warnings if "let" in w]
    assert "cloth:releaseTime 23.5 is after the last frame's start (23)" in warned["after the end"][0]
    assert "cloth:releasedPoints is set but cloth:releaseTime is not" in warned["no time"][0]
    assert "no point is pinned or attached" in warned["nothing held"][0]


def test_letting_go_of_a_point_that_nothing_holds_is_an_error(tmp_path):
    source = carried_sheet_stage(tmp_path, released=[3, 24], pinned=[24])
    with pytest.raises(UsdClothError, match="point 3 is neither in cloth:pinnedPoints nor in cloth:attachedPoints"):
        read_stage(source)


def test_a_release_in_the_cli_names_nothing_half_written(tmp_path, run_cli):
    source = carried_sheet_stage(tmp_path, released=[3], pinned=[24])
    code, _, err = run_cli("simulate", source, "-o", tmp_path / "out.usdc")
    assert code != 0 and "cloth:releasedPoints" in err and "/Rig/Sheet" in err and "Traceback" not in err
    assert not (tmp_path / "out.usdc").exists()


def test_inspect_says_when_how_many_points_let_go(tmp_path, run_cli):
    code, out, _ = run_cli("inspect", carried_sheet_stage(tmp_path, release_time=9.5, released=[0, 4], pinned=[0, 4, 8]))
    assert code == 0
    assert "3 pinned (following the prim's animation)" in out and "; 2 of them let go at frame 10" in out


@pytest.mark.parametrize("writers", [1, 2], ids=["one-layer", "value-clips"])
def test_a_run_that_lets_go_writes_the_same_points_through_the_device_pass(tmp_path, monkeypatch, writers):
    # The frames' device pass (CUDA's, run here on the CPU) works in the first part's free buffer
    # while the later part steps: the same points as the host's pass, frame for frame.
    from usdcloth.writer import CacheWriter

    source = carried_sheet_stage(tmp_path, released=[0, 4, 12], pinned=[0, 4, 12, 20, 24])
    simulate(str(source), str(tmp_path / "host.usdc"), device="cpu")
    monkeypatch.setattr(CacheWriter, "device_points_on_cpu", True)
    monkeypatch.setattr(CacheWriter, "device_points_min_points", 0)
    monkeypatch.setattr(CacheWriter, "device_points_min_points_moved", 0)
    simulate(str(source), str(tmp_path / "device.usdc"), device="cpu", writers=writers)
    host, device = Usd.Stage.Open(str(tmp_path / "host.usdc")), Usd.Stage.Open(str(tmp_path / "device.usdc"))
    for time in range(1, 25):
        np.testing.assert_array_equal(world(device, "/Rig/Sheet", time), world(host, "/Rig/Sheet", time))


def test_report_refuses_a_run_that_lets_go_and_takes_the_frames_before_it(tmp_path, run_cli):
    # The report's sweep steps one model over every frame: letting go partway is not followed, so it
    # says so and names the frames it can report (their end the release: nothing lets go in them).
    source = carried_sheet_stage(tmp_path, release_time=10, pinned=range(20, 25))  # its top row: it swings
    code, _, err = run_cli("report", source, "-o", tmp_path / "report", "--substeps", "2", "--iterations", "1")
    assert code != 0 and "Traceback" not in err
    assert "/Rig/Sheet: its points let go at frame 10 (cloth:releaseTime)" in err and "--frames 1:10" in err
    assert not (tmp_path / "report").exists()
    code, _, err = run_cli("report", source, "-o", tmp_path / "report", "--substeps", "2", "--iterations", "1",
                           "--frames", "1:10", "--reference-substeps", "4")
    assert code == 0, err


def test_two_cloths_letting_go_at_two_frames_run_in_three_parts(tmp_path):
    # Two carried sheets side by side, one let go at time 6, the other at 14: three models (both
    # held, one held, none), each sheet's points riding the rig until its own release and in a
    # rigid throw after it, as the one-sheet closed form says; the metrics run frame by frame.
    stage = new_stage(tmp_path / "in.usda", frames=(1, 24))
    drive = UsdGeom.Xform.Define(stage, "/Rig").AddTranslateOp()
    for frame in (1, 24):
        drive.Set(Gf.Vec3d(DRIVE * (frame - 1), 1.0, 0.0), frame)
    for name, x, release_time in (("Early", -0.5, 6.0), ("Late", 0.5, 14.0)):
        sheet = add_grid_cloth(stage, f"/Rig/{name}", 5, 5, size=0.4, damping=0.0,
                               pinnedPoints=Vt.IntArray(list(range(25))))
        sheet.AddTranslateOp().Set(Gf.Vec3d(x, 0.0, 0.0))
        sheet.GetPrim().GetAttribute("cloth:releaseTime").Set(release_time)
    stage.GetRootLayer().Save()
    scene = read_stage(tmp_path / "in.usda")
    assert scene.release_frames == [5, 13]
    result = simulate(str(tmp_path / "in.usda"), str(tmp_path / "out.usdc"), device="cpu")
    assert [m.frame for m in result.metrics] == list(range(2, 25))
    out, authored = Usd.Stage.Open(str(tmp_path / "out.usdc")), Usd.Stage.Open(str(tmp_path / "in.usda"))
    gravity = np.array([0.0, -9.81, 0.0])
    for name, release in (("Early", 6), ("Late", 14)):
        start = world(authored, f"/Rig/{name}", 1)
        for time in (release - 1, release, release + 1, 24):
            carried = DRIVE * (min(time, release) - 1)
            s = max(time - release, 0) / 24.0
            expected = start + [carried, 0.0, 0.0] + np.array([1.2, 0.0, 0.0]) * s + 0.5 * gravity * s * s
            np.testing.assert_allclose(world(out, f"/Rig/{name}", time), expected, atol=2e-4,
                                       err_msg=f"{name} at {time}")


def test_points_attached_to_a_deforming_surface_carry_its_motion_and_let_go_of_it(tmp_path):
    # The attachments test's box stretches 1.5x along x and rises 0.2 m over frames 1 to 7: a
    # surface point starting at x0 moves at (0.5 x0, 0.2, 0) per 6 frames, (2 x0, 0.8, 0) m/s.
    # Attached, the cloth's row 20-24 is written with that velocity; let go at time 4, it is
    # simulated from there: by time 7 it is off the place the surface would have carried it to,
    # tossed up by the box that keeps rising under it, and on or over its top.
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_attachments import deforming_body_stage

    source = deforming_body_stage(tmp_path)
    stage = Usd.Stage.Open(str(source))
    stage.GetPrimAtPath("/Cloth").GetAttribute("cloth:releaseTime").Set(4.0)
    stage.GetRootLayer().Save()
    simulate(str(source), str(tmp_path / "out.usdc"), device="cpu", write_velocities=True)
    out = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    start = world(out, "/Cloth", 1)[20:25]
    mesh = UsdGeom.Mesh(out.GetPrimAtPath("/Cloth"))
    to_world = np.array(mesh.ComputeLocalToWorldTransform(1)).reshape(4, 4)[:3, :3]  # velocities are local
    for time in (2, 3, 4):
        expected = np.stack([2.0 * start[:, 0], np.full(5, 0.8), np.zeros(5)], axis=1)
        written = np.array(mesh.GetVelocitiesAttr().Get(time))[20:25] @ to_world
        np.testing.assert_allclose(written, expected, atol=1e-3, err_msg=str(time))
        surface = start * [1 + 0.5 * (time - 1) / 6, 1, 1] + [0, 0.2 * (time - 1) / 6, 0]
        np.testing.assert_allclose(world(out, "/Cloth", time)[20:25], surface, atol=1e-4)
    carried = start * [1.5, 1, 1] + [0, 0.2, 0]  # where the surface would have carried it by time 7
    row = world(out, "/Cloth", 7)[20:25]
    assert np.linalg.norm(row - carried, axis=1).max() > 0.01
    assert row[:, 1].min() > 0.3 + 0.005 - 1e-4  # on or over the box's top, its contact distance away
