"""The frames' device pass (``device_points``), run here on Warp's CPU backend with the
kernel CUDA runs: the local points, extents and blow-up check of the host's pass, and a
cache that composes the same through one layer or value clips."""

import functools
import itertools
import types

import numpy as np
import pytest
from conftest import add_grid_cloth, new_stage
from pxr import Gf, Usd

from usdcloth import device_points, writer as writer_module
from usdcloth.errors import BLOW_UP_DISTANCE, UsdClothError
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.simulate import simulate
from usdcloth.warp_runtime import init_warp
from usdcloth.writer import COMPILED_PASS_MIN_POINTS, CacheWriter


@pytest.fixture
def device_pass_on_cpu(monkeypatch):
    monkeypatch.setattr(CacheWriter, "device_points_on_cpu", True)
    monkeypatch.setattr(CacheWriter, "device_points_min_points", 0)  # the small test scenes too
    monkeypatch.setattr(CacheWriter, "device_points_min_points_moved", 0)


def three_cloths_stage(path, frames=(1, 6)):
    """Metres: /Plain with no transform (the identity), /Big (128 x 128, the host's compiled
    pass) turned and moving a frame, /Small turned and moved, in a group moved up."""
    stage = new_stage(path, frames=frames)
    add_grid_cloth(stage, "/Plain", 4, 3, pinnedPoints=[0])
    big = add_grid_cloth(stage, "/Big", 128, 128, size=2.0, pinnedPoints=list(range(128)))
    translate = big.AddTranslateOp()
    for frame in range(frames[0], frames[1] + 1):
        translate.Set(Gf.Vec3d(0.1 * frame, 1.5, -0.2), frame)
    big.AddRotateYOp().Set(40.0)
    big.AddRotateXOp().Set(-90.0)
    small = add_grid_cloth(stage, "/Group/Small", 5, 4, size=0.5, pinnedPoints=[0, 4])
    stage.DefinePrim("/Group", "Xform")
    small.AddTranslateOp().Set(Gf.Vec3d(-1.0, 2.0, 0.3))
    small.AddRotateZOp().Set(25.0)
    stage.GetRootLayer().Save()
    return path


def test_the_device_pass_puts_points_where_the_host_pass_does_and_finds_a_blow_up(tmp_path):
    scene = read_stage(str(three_cloths_stage(tmp_path / "in.usda")))
    model = build_model(scene)
    assert [c.count for c in model.cloths] == [12, 128 * 128, 20] and 128 * 128 >= COMPILED_PASS_MIN_POINTS
    writer = CacheWriter(scene, model, str(tmp_path / "cache.usdc"))
    wp = init_warp()
    solver = types.SimpleNamespace(wp=wp, device=wp.get_device("cpu"),
                                   scratch_between_frames=wp.empty(model.particle_count, dtype=wp.vec3, device="cpu"))
    # Cloths under a transform with 16k points and more take the device pass on CUDA, not the CPU.
    assert model.particle_count >= writer_module.DEVICE_POINTS_MIN_POINTS_MOVED and writer.takes_device_pass()
    assert writer.prepare_for(solver) is None
    targets = [wp.empty(model.particle_count, dtype=wp.vec3, device="cpu") for _ in range(2)]
    on_device = device_points.DevicePoints(solver, model.cloths, writer._local_from_worlds, writer._keeps_world,
                                           1.0, functools.partial(next, itertools.cycle(enumerate(targets))), 2)
    rng = np.random.default_rng(5)
    spans = [slice(c.start, c.start + c.count) for c in model.cloths]
    for frame in range(6):  # the moving cloth's matrix changes every frame
        world = (model.particle_position + rng.normal(0.0, 0.3, model.particle_position.shape)).astype(np.float32)
        done = on_device.finish(on_device.begin(frame, wp.array(world, dtype=wp.vec3, device="cpu")))
        host = writer.prepare_frame(frame, world)
        assert done.blown is None
        for k, span in enumerate(spans):
            local = done.points[span]
            local_from_world = host.local_from_worlds[k]
            expected = world[span].astype(np.float64) @ local_from_world[:3, :3] + local_from_world[3, :3]
            np.testing.assert_allclose(local, expected, rtol=0, atol=8 * np.finfo(np.float32).eps * np.abs(expected).max())
            np.testing.assert_array_equal(done.extents[k], np.stack([local.min(axis=0), local.max(axis=0)]))
        assert np.array_equal(done.points[spans[0]].view(np.uint32), world[spans[0]].view(np.uint32))  # identity
        # The big cloth's host pass is the same float32 expression, compiled alike: the same bits.
        assert np.array_equal(done.points[spans[1]].view(np.uint32), host.local_points[1].view(np.uint32))
        np.testing.assert_array_equal(done.extents[1], host.extents[1])
    # The run's check, exact: NaN, infinities and a coordinate past BLOW_UP_DISTANCE [m] name
    # their cloth (the first where two blew up); a coordinate at it does not.
    for value in (np.nan, np.inf, -np.inf, 1.5 * BLOW_UP_DISTANCE, -1.5 * BLOW_UP_DISTANCE, BLOW_UP_DISTANCE):
        for cloths in ([1], [2], [2, 1]):
            world = model.particle_position.copy()
            for k in cloths:
                world[spans[k].start + 7, 2] = value
            done = on_device.finish(on_device.begin(2, wp.array(world, dtype=wp.vec3, device="cpu")))
            assert done.blown == (None if value == BLOW_UP_DISTANCE else min(cloths)), (value, cloths)


def test_the_device_pass_is_taken_from_16k_points_under_a_transform_and_512k_in_world(tmp_path):
    """Where the host's pass is its compiled one (``takes_compiled_pass``) the device takes it:
    a cloth's points in world space need no more than a copy up to 512k points."""
    def writer_for(count_side: int, moved: bool, name: str) -> CacheWriter:
        stage = new_stage(tmp_path / f"{name}.usda")
        cloth = add_grid_cloth(stage, "/Cloth", count_side, count_side, pinnedPoints=[0])
        if moved:
            cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.5, 0.0))
        stage.GetRootLayer().Save()
        scene = read_stage(str(tmp_path / f"{name}.usda"))
        return CacheWriter(scene, build_model(scene), str(tmp_path / f"{name}_cache.usdc"))

    moved_least = writer_module.DEVICE_POINTS_MIN_POINTS_MOVED
    assert moved_least == COMPILED_PASS_MIN_POINTS == 128 * 128
    assert writer_module.DEVICE_POINTS_MIN_POINTS == writer_module.COMPILED_PASS_MIN_POINTS_IN_WORLD == 512 * 1024
    assert writer_for(128, True, "moved_128").takes_device_pass()
    assert not writer_for(127, True, "moved_127").takes_device_pass()  # 16129 points
    assert not writer_for(128, False, "world_128").takes_device_pass()
    # Velocities go through the host's pass whatever the size.
    velocities = writer_for(128, True, "velocities")
    velocities.write_velocities = True
    assert velocities.prepare_for(types.SimpleNamespace(device=types.SimpleNamespace(is_cuda=True))) is None


def test_a_device_pass_cache_composes_the_same_through_clips_and_near_the_host_pass(tmp_path, device_pass_on_cpu,
                                                                                   monkeypatch):
    # The pass writes its local points into the solver's predicted positions between frames
    # (Solver.scratch_between_frames): the simulation is the host pass's run bit for bit, which
    # the untransformed /Plain shows, and the other cloths' points within float32 round-off.
    path = three_cloths_stage(tmp_path / "in.usda")
    device = simulate(str(path), str(tmp_path / "device.usdc"), device="cpu")
    clips = simulate(str(path), str(tmp_path / "clips.usdc"), device="cpu", writers=2)
    monkeypatch.setattr(CacheWriter, "device_points_on_cpu", False)
    host = simulate(str(path), str(tmp_path / "host.usdc"), device="cpu")
    assert device.max_strain == clips.max_strain == host.max_strain
    stages = [Usd.Stage.Open(str(tmp_path / f"{name}.usdc")) for name in ("device", "clips", "host")]
    for prim in ("/Plain", "/Big", "/Group/Small"):
        for time in [1.0 + k / 4 for k in range(21)]:
            points, clipped, hosted = (np.array(s.GetPrimAtPath(prim).GetAttribute("points").Get(time))
                                       for s in stages)
            assert np.array_equal(points, clipped), (prim, time)
            if prim == "/Plain":
                assert np.array_equal(points, hosted), time
            np.testing.assert_allclose(points, hosted, rtol=0, atol=8 * np.finfo(np.float32).eps * np.abs(hosted).max())
            extents = [np.array(s.GetPrimAtPath(prim).GetAttribute("extent").Get(time)) for s in stages]
            assert np.array_equal(extents[0], extents[1]), (prim, time)
            if time == int(time):  # an authored frame: the extent is its points' box
                np.testing.assert_array_equal(extents[0], np.stack([points.min(axis=0), points.max(axis=0)]))


def test_a_blow_up_found_on_the_device_stops_the_run_as_the_host_check_does(tmp_path, device_pass_on_cpu,
                                                                           monkeypatch):
    # A cloth 20 cm wide falling free, flat, from y = 0 passes |y| = 0.3 m between its 5th and 6th
    # frame (0.5 g t^2: 0.21 and 0.31 m at 24 fps): with that as the blow-up distance, both checks
    # stop the run at stage frame 1 + 6 and name the prim.
    stage = new_stage(tmp_path / "in.usda", frames=(1, 12))
    add_grid_cloth(stage, "/Falling", 4, 4, size=0.2).AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    monkeypatch.setattr(device_points, "BLOW_UP_DISTANCE", 0.3)
    monkeypatch.setattr(writer_module, "BLOW_UP_DISTANCE", 0.3)
    messages = []
    for on_device, writers in ((True, 1), (True, 2), (False, 1)):
        monkeypatch.setattr(CacheWriter, "device_points_on_cpu", on_device)
        with pytest.raises(UsdClothError) as caught:
            simulate(str(tmp_path / "in.usda"), str(tmp_path / "cache.usdc"), device="cpu", writers=writers)
        messages.append(str(caught.value))
        assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]  # nothing written
    assert messages[0] == messages[1] == messages[2]
    assert "in.usda: </Falling>: simulation blew up at frame 7" in messages[0]


@pytest.mark.parametrize("sample", ["props", "cape"])
def test_the_device_pass_leaves_collisions_and_attachments_as_they_were(sample, tmp_path, device_pass_on_cpu,
                                                                        monkeypatch):
    # The predicted positions the pass writes between frames are read again only after each
    # substep's prediction: with colliders (props: analytic shapes and meshes) and attachments
    # (cape: a moving body) every frame's metrics are the host pass's run exactly.
    import json
    from pathlib import Path

    path = str(Path(__file__).parent.parent / "samples" / f"{sample}.usda")
    simulate(path, str(tmp_path / "device.usdc"), device="cpu", metrics_path=str(tmp_path / "device.json"))
    monkeypatch.setattr(CacheWriter, "device_points_on_cpu", False)
    simulate(path, str(tmp_path / "host.usdc"), device="cpu", metrics_path=str(tmp_path / "host.json"))
    device, host = (json.loads((tmp_path / f"{name}.json").read_text())["frames"] for name in ("device", "host"))
    assert len(device) == len(host) > 40 and device == host
