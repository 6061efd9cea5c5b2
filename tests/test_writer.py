"""Cache writer round trip, and the same scene in a cm/Y-up and an m/Z-up stage."""

import hashlib
import os
from time import sleep

import numpy as np
import pytest
from conftest import add_grid_cloth, new_stage, swinging_cloth_stage
from pxr import Gf, Usd, UsdGeom

from usdcloth.errors import UsdClothError
from usdcloth.simulate import simulate
from usdcloth.writer import COMPILED_PASS_MIN_POINTS, COMPILED_PASS_MIN_POINTS_IN_WORLD


def world_points(stage, path, time):
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
    local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    return local @ matrix[:3, :3] + matrix[3, :3]


def landing_stage(path, *, meters_per_unit, up_axis):
    """A flat 1 m cloth 0.3 m above a box whose top is at height 0, authored in the
    stage's units and axes (Z-up maps Y-up (x, y, z) to (x, -z, y)). It lands flat,
    so no buckling makes the two runs part ways."""
    scale = 1.0 / meters_per_unit
    to_stage = (lambda v: Gf.Vec3d(*v)) if up_axis == "Y" else (lambda v: Gf.Vec3d(v[0], -v[2], v[1]))
    stage = new_stage(path, meters_per_unit=meters_per_unit, up_axis=up_axis, frames=(1, 12))
    cloth = add_grid_cloth(stage, "/World/Cloth", 8, 8, size=1.0 * scale)
    cloth.AddTranslateOp().Set(to_stage(np.array([0.0, 0.3, 0.0]) * scale))
    if up_axis == "Y":
        cloth.AddRotateXOp().Set(-90.0)  # the grid's local XY plane lies horizontal
    box = UsdGeom.Cube.Define(stage, "/World/Table")
    box.CreateSizeAttr(2.0 * scale)
    box.AddTranslateOp().Set(to_stage(np.array([0.0, -1.0, 0.0]) * scale))
    box.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    return stage


def test_cm_y_up_and_m_z_up_stages_move_the_same(tmp_path):
    landing_stage(tmp_path / "cm.usda", meters_per_unit=0.01, up_axis="Y")
    landing_stage(tmp_path / "m.usda", meters_per_unit=1.0, up_axis="Z")
    simulate(str(tmp_path / "cm.usda"), str(tmp_path / "cm_out.usdc"), device="cpu")
    simulate(str(tmp_path / "m.usda"), str(tmp_path / "m_out.usdc"), device="cpu")
    cm = Usd.Stage.Open(str(tmp_path / "cm_out.usdc"))
    m = Usd.Stage.Open(str(tmp_path / "m_out.usdc"))
    for time in (1, 4, 8, 12):
        y_up = world_points(cm, "/World/Cloth", time) * 0.01
        z_up = world_points(m, "/World/Cloth", time)
        np.testing.assert_allclose(np.stack([y_up[:, 0], -y_up[:, 2], y_up[:, 1]], axis=1), z_up, atol=2e-5)
    # Landed and resting at the default 5 mm thickness, in both stages.
    np.testing.assert_allclose(world_points(m, "/World/Cloth", 12)[:, 2], 0.005, atol=1e-4)


@pytest.fixture
def small_stage(tmp_path):
    path = tmp_path / "in.usda"
    stage = swinging_cloth_stage(path)
    stage.GetRootLayer().Save()
    return path


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_round_trip_samples_local_points_extents_and_untouched_input(small_stage, tmp_path, suffix):
    digest = hashlib.sha256(small_stage.read_bytes()).hexdigest()
    out = tmp_path / f"cache{suffix}"
    result = simulate(str(small_stage), str(out), device="cpu", write_velocities=True)
    assert hashlib.sha256(small_stage.read_bytes()).hexdigest() == digest
    assert result.frames == 10
    stage = Usd.Stage.Open(str(out))
    layer = stage.GetRootLayer()
    assert list(layer.subLayerPaths) == ["in.usda"]
    assert set(layer.GetPrimAtPath("/World/Cloth").attributes.keys()) == {"points", "extent", "velocities"}
    assert (layer.startTimeCode, layer.endTimeCode, layer.timeCodesPerSecond) == (5, 15, 24)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01 and UsdGeom.GetStageUpAxis(stage) == "Y"
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Cloth"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [float(t) for t in range(5, 16)]
    assert len(mesh.GetVelocitiesAttr().GetTimeSamples()) == 11
    source = Usd.Stage.Open(str(small_stage))
    rest_local = np.array(UsdGeom.Mesh(source.GetPrimAtPath("/World/Cloth")).GetPointsAttr().Get())
    np.testing.assert_allclose(np.array(mesh.GetPointsAttr().Get(5)), rest_local, atol=1e-4)
    for time in (5, 10, 15):
        local = np.array(mesh.GetPointsAttr().Get(time))
        np.testing.assert_allclose(np.array(mesh.GetExtentAttr().Get(time)),
                                   [local.min(axis=0), local.max(axis=0)])
    # The pinned corners stay put in world space while the rest falls.
    first, last = world_points(stage, "/World/Cloth", 5), world_points(stage, "/World/Cloth", 15)
    np.testing.assert_allclose(last[[0, 4]], first[[0, 4]], atol=1e-4)
    assert last[:, 1].min() < first[:, 1].min() - 20.0  # cm


def test_the_cache_blocks_the_rest_shapes_authored_normals_and_leaves_the_input_alone(small_stage, tmp_path):
    # Normals authored on the cloth (an OBJ's vn, a DCC's export) belong to the rest shape; left
    # showing, a renderer would light the moving cloth as if it were flat. The cache blocks them
    # (renderers then compute normals from the points); a cloth without normals gets no block.
    from pxr import Sdf, Vt

    source = Usd.Stage.Open(str(small_stage))
    mesh = UsdGeom.Mesh(source.GetPrimAtPath("/World/Cloth"))
    count = len(mesh.GetFaceVertexIndicesAttr().Get())
    rest = Vt.Vec3fArray([Gf.Vec3f(0.0, 0.0, 1.0)] * count)
    mesh.CreateNormalsAttr(rest)
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray,
                                            UsdGeom.Tokens.faceVarying).Set(rest)
    source.GetRootLayer().Save()
    digest = hashlib.sha256(small_stage.read_bytes()).hexdigest()
    simulate(str(small_stage), str(tmp_path / "cache.usdc"), device="cpu")
    assert hashlib.sha256(small_stage.read_bytes()).hexdigest() == digest
    cache = Usd.Stage.Open(str(tmp_path / "cache.usdc"))
    cached = UsdGeom.Mesh(cache.GetPrimAtPath("/World/Cloth"))
    for time in (5, 15):
        assert cached.GetNormalsAttr().Get(time) is None
        assert UsdGeom.PrimvarsAPI(cached).GetPrimvar("normals").Get(time) is None
    assert len(cached.GetPointsAttr().GetTimeSamples()) == 11


@pytest.mark.parametrize("stream_bytes", [None, 1])
def test_a_failed_run_leaves_no_output_file(small_stage, tmp_path, monkeypatch, stream_bytes):
    # Also where the cache was saved into its temporary file after every frame before the failure.
    from usdcloth import solver as solver_module
    from usdcloth import writer as writer_module

    if stream_bytes is not None:
        monkeypatch.setattr(writer_module, "STREAM_BYTES", stream_bytes)

    calls = {"n": 0}
    real_readback = solver_module.Solver.finish_readback

    def blow_up(self, slot, copy=True):
        calls["n"] += 1
        positions = real_readback(self, slot, copy=True)
        if calls["n"] == 3:
            positions[7] = np.nan
        return positions

    monkeypatch.setattr(solver_module.Solver, "finish_readback", blow_up)
    out = tmp_path / "cache.usdc"
    with pytest.raises(UsdClothError, match=r"frame 8.*</World/Cloth>|</World/Cloth>.*frame 8"):
        simulate(str(small_stage), str(out), device="cpu")
    assert sorted(os.listdir(tmp_path)) == ["in.usda"]


def test_the_kernels_load_before_the_frames_are_timed(small_stage, tmp_path, monkeypatch):
    # Compiling on a fresh machine takes seconds; it is setup, not part of ms/frame.
    from usdcloth import solver as solver_module

    real_prepare = solver_module.Solver.prepare
    loads = []

    def slow_prepare(self, **options):
        if not self._prepared:
            loads.append(self)
            sleep(2.0)
        real_prepare(self, **options)

    monkeypatch.setattr(solver_module.Solver, "prepare", slow_prepare)
    result = simulate(str(small_stage), str(tmp_path / "cache.usdc"), device="cpu")
    assert len(loads) == 1 and result.setup_seconds >= 2.0
    assert result.seconds < 2.0  # the 10 frames of a 5 x 5 cloth, without the 2 s
    assert f"and {result.setup_seconds:.1f} s of setup" in result.summary()


def test_reading_the_scene_and_building_its_model_are_timed_apart_from_set_up(small_stage, tmp_path, monkeypatch):
    # A large cloth's model takes seconds to build (~10 s at 1M points on the CPU machine):
    # the summary says so rather than leaving it out of both figures.
    from usdcloth import simulate as simulate_module

    real_build = simulate_module.build_model

    def slow_build(scene):
        sleep(1.0)
        return real_build(scene)

    monkeypatch.setattr(simulate_module, "build_model", slow_build)
    result = simulate(str(small_stage), str(tmp_path / "cache.usdc"), device="cpu")
    assert result.scene_seconds >= 1.0 and result.seconds < 1.0
    assert f"after {result.scene_seconds:.1f} s reading the scene and " in result.summary()


def test_the_writers_kernel_loads_in_set_up_and_only_for_a_cloth_that_takes_it(small_stage, tmp_path, monkeypatch):
    # The cache's compiled points pass compiles on a fresh machine (~6 s): set-up, and only
    # where a cloth is large enough to take it; the 25-point cloth is not, unless the
    # threshold says so.
    from usdcloth import writer as writer_module

    real_cpu_warp, loads = writer_module._cpu_warp, []

    def slow_cpu_warp():
        if not loads:  # a compile, once a process
            sleep(2.0)
        loads.append(1)
        return real_cpu_warp()

    monkeypatch.setattr(writer_module, "_cpu_warp", slow_cpu_warp)
    simulate(str(small_stage), str(tmp_path / "small.usdc"), device="cpu")
    assert loads == []
    monkeypatch.setattr(writer_module, "COMPILED_PASS_MIN_POINTS", 25)  # its prim has a transform
    result = simulate(str(small_stage), str(tmp_path / "passed.usdc"), device="cpu")
    assert loads and result.setup_seconds >= 2.0 and result.seconds < 2.0


def test_pipelined_readback_hands_over_the_same_frames_as_waiting_for_each(small_stage, tmp_path):
    # Frame k copies back (points, and velocities where asked) while frame k + 1 runs: the
    # handler gets what the live state held after each frame, bit for bit, and a cache
    # with velocities has the same points as one without.
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage
    from usdcloth.solver import Solver

    model = build_model(read_stage(str(small_stage)))
    runs = {True: [], False: []}
    solver = Solver(model, frame_dt=1 / 24, substeps=5, device="cpu")
    solver.step_frames_reading_back(
        6, lambda index, positions, velocities: runs[True].append((index, positions.copy(), velocities)),
        velocities=True)
    solver = Solver(model, frame_dt=1 / 24, substeps=5, device="cpu")
    for index in range(1, 7):  # waiting for each frame, the live state beside it
        solver.step_frame()
        slot = solver.begin_readback(velocities=True)
        positions, velocities = solver.finish_readback(slot), solver.finish_velocities(slot)
        assert np.array_equal(velocities, solver.velocities())
        runs[False].append((index, positions, velocities))
    assert [k for k, _, _ in runs[True]] == list(range(1, 7))
    for (_, x, v), (_, y, w) in zip(runs[True], runs[False]):
        assert np.array_equal(x, y) and np.array_equal(v, w) and np.abs(v).max() > 0.0
    simulate(str(small_stage), str(tmp_path / "points.usdc"), device="cpu")
    simulate(str(small_stage), str(tmp_path / "both.usdc"), device="cpu", write_velocities=True)
    points, both = Usd.Stage.Open(str(tmp_path / "points.usdc")), Usd.Stage.Open(str(tmp_path / "both.usdc"))
    for time in range(5, 16):
        a = np.array(UsdGeom.Mesh(points.GetPrimAtPath("/World/Cloth")).GetPointsAttr().Get(time))
        b = np.array(UsdGeom.Mesh(both.GetPrimAtPath("/World/Cloth")).GetPointsAttr().Get(time))
        assert np.array_equal(a, b), time
    assert UsdGeom.Mesh(both.GetPrimAtPath("/World/Cloth")).GetVelocitiesAttr().GetTimeSamples() == list(
        map(float, range(5, 16)))


@pytest.mark.parametrize("count", [500, COMPILED_PASS_MIN_POINTS + 500, COMPILED_PASS_MIN_POINTS_IN_WORLD + 500])
def test_local_points_match_the_float64_transform_and_the_identity_copies_exactly(count):
    # numpy for small clouds, the compiled pass for large ones (from fewer points under a
    # transform than without one): the same answers, and the pass's recorded launch gives
    # them again for other points, another matrix and another output.
    from usdcloth.writer import local_points

    rng = np.random.default_rng(3)
    world = rng.uniform(-2.0, 2.0, (count, 3)).astype(np.float32)
    angle = 0.7
    world_from_local = np.eye(4)
    world_from_local[:3, :3] = [[np.cos(angle), np.sin(angle), 0.0], [-np.sin(angle), np.cos(angle), 0.0],
                                [0.0, 0.0, 1.0]]
    world_from_local[:3, :3] *= 0.01  # a cm prim
    world_from_local[3, :3] = [0.5, -1.0, 2.0]
    local_from_world = np.linalg.inv(world_from_local)
    expected = (world.astype(np.float64) * 100.0) @ local_from_world[:3, :3] + local_from_world[3, :3]
    local, extent = local_points(world, local_from_world, 100.0)
    assert local.dtype == np.float32 and local.flags.c_contiguous and local.shape == world.shape
    # float32 like the solver: a few float32 ulps of the largest coordinate.
    np.testing.assert_allclose(local, expected, rtol=0, atol=8 * np.finfo(np.float32).eps * np.abs(expected).max())
    np.testing.assert_array_equal(extent, np.stack([local.min(axis=0), local.max(axis=0)]))
    velocity, _ = local_points(world, local_from_world, 100.0, translate=False)
    np.testing.assert_allclose(velocity, (world * 100.0) @ local_from_world[:3, :3], rtol=1e-5, atol=1e-2)
    same, _ = local_points(world, np.eye(4), 1.0)  # metres, identity: the points bit for bit
    assert np.array_equal(same.view(np.uint32), world.view(np.uint32)) and same is not world
    passes = {}
    for turn in (0.7, -1.9):
        world_from_local[:3, :3] = np.array([[np.cos(turn), 0.0, -np.sin(turn)], [0.0, 1.0, 0.0],
                                             [np.sin(turn), 0.0, np.cos(turn)]]) * 0.01
        local_from_world = np.linalg.inv(world_from_local)
        moved = world + np.float32(turn)
        expected = (moved.astype(np.float64) * 100.0) @ local_from_world[:3, :3] + local_from_world[3, :3]
        local, extent = local_points(moved, local_from_world, 100.0, out=np.empty_like(world), passes=passes)
        np.testing.assert_allclose(local, expected, rtol=0, atol=8 * np.finfo(np.float32).eps * np.abs(expected).max())
        np.testing.assert_array_equal(extent, np.stack([local.min(axis=0), local.max(axis=0)]))
    assert len(passes) == (count >= COMPILED_PASS_MIN_POINTS)  # one pass for the size, recorded once


def test_the_compiled_pass_in_slices_on_threads_gives_one_threads_points_bit_for_bit():
    # A large cloth's pass runs in slices on threads (Warp's CPU launch lets go of Python's
    # lock): 1, 2 or 3 slices, ends on whole chunks but the last, give the same points and
    # an extent equal to numpy's, and a NaN in the last slice reaches it.
    from usdcloth.writer import POINTS_PER_PASS_THREAD, LocalPointsPass

    count = 3 * POINTS_PER_PASS_THREAD + 777
    world = np.random.default_rng(8).normal(size=(count, 3)).astype(np.float32)
    turn = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=np.float32) * 100.0
    outputs = []
    for threads in (1, 2, 3):
        compiled = LocalPointsPass(count, threads=threads)
        assert len(compiled.slices) == threads and compiled.slices[-1][1] == count
        out = np.empty_like(world)
        extent = compiled(world, turn, np.array([1.0, 2.0, 3.0], np.float32), False, out)
        np.testing.assert_array_equal(extent, np.stack([out.min(axis=0), out.max(axis=0)]))
        outputs.append(out)
        spoiled = world.copy()
        spoiled[-1, 0] = np.nan
        assert np.isnan(compiled(spoiled, turn, np.zeros(3, np.float32), False, np.empty_like(world))).all()
    assert all(np.array_equal(o.view(np.uint32), outputs[0].view(np.uint32)) for o in outputs)


@pytest.mark.parametrize("count", [0, 1, 1023, 1024, 1025, 5000, COMPILED_PASS_MIN_POINTS_IN_WORLD,
                                   COMPILED_PASS_MIN_POINTS_IN_WORLD + 1, COMPILED_PASS_MIN_POINTS_IN_WORLD + 1023,
                                   400_000])
def test_extents_and_usd_arrays_of_any_count_match_numpy_and_a_point_not_finite_spoils_the_extent(count):
    # The points go into their Vt array by one memory copy after numpy's extent (rows of
    # 1024 points and a remainder), or, from COMPILED_PASS_MIN_POINTS_IN_WORLD on, one compiled pass
    # that also reduces the extent in chunks of 1024 points: both give what plain numpy and
    # Vt.Vec3fArray.FromNumpy give, for counts on either side of a whole row or chunk, and
    # for a large cloth's 400,000 points; a NaN or an infinity anywhere (the last chunk's
    # last point too) leaves the extent not finite, for the blow-up check.
    from pxr import Vt

    from usdcloth.writer import local_points, vec3f_array

    points = np.random.default_rng(count).normal(size=(count, 3)).astype(np.float32)
    array = vec3f_array(points)
    assert isinstance(array, Vt.Vec3fArray) and len(array) == count
    np.testing.assert_array_equal(np.asarray(array).reshape(-1, 3), points)
    assert array == Vt.Vec3fArray.FromNumpy(points)
    if not count:
        return
    filled = Vt.Vec3fArray(count)
    local, extent = local_points(points, np.eye(4), 1.0, out=np.asarray(filled))
    assert filled == array and np.shares_memory(local, np.asarray(filled))
    np.testing.assert_array_equal(extent, np.stack([points.min(axis=0), points.max(axis=0)]))
    for value in (np.nan, np.inf, -np.inf):
        for where in {0, count // 2, count - 1}:
            spoiled = points.copy()
            spoiled[where, 1] = value
            assert not np.isfinite(local_points(spoiled, np.eye(4), 1.0)[1]).all(), (value, where)


def test_a_nan_or_a_runaway_point_stops_the_run_naming_the_prim():
    from usdcloth.errors import BLOW_UP_DISTANCE, UsdClothError
    from usdcloth.model import ClothRange
    from usdcloth.writer import check_finite

    model = type("M", (), {"cloths": [ClothRange("/A", 0, 4), ClothRange("/B", 4, 4)]})()
    fine = np.zeros((8, 3), dtype=np.float32)
    check_finite(fine, model, "scene.usda", 3)
    for value in (np.nan, np.inf, -np.inf, 2 * BLOW_UP_DISTANCE, -2 * BLOW_UP_DISTANCE):
        bad = fine.copy()
        bad[5, 1] = value
        with pytest.raises(UsdClothError, match="frame 3") as caught:
            check_finite(bad, model, "scene.usda", 3)
        assert "/B" in str(caught.value) and "scene.usda" in str(caught.value)


def test_the_extents_bound_every_world_coordinate_and_pass_a_nan_on(tmp_path):
    # simulate's blow-up check takes the frame's extents, mapped back to the world, in place
    # of a pass over the positions: the bound must never be below the largest |coordinate|,
    # and a NaN must reach it as NaN. A cm, Y-up prim turned a quarter about X and moved
    # (the box's image is a box: the bound is the largest coordinate itself), then the same
    # extents under a turn of 0.7 rad about a slanted axis (a parallelepiped: a bound above).
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage
    from usdcloth.writer import CacheWriter, PreparedFrame

    landing_stage(tmp_path / "cm.usda", meters_per_unit=0.01, up_axis="Y")
    scene = read_stage(str(tmp_path / "cm.usda"))
    model = build_model(scene)
    writer = CacheWriter(scene, model, str(tmp_path / "out.usdc"))
    rng = np.random.default_rng(5)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    slanted = np.eye(4)
    slanted[:3, :3] = (np.cos(0.7) * np.eye(3) + np.sin(0.7) * cross + (1 - np.cos(0.7)) * np.outer(axis, axis)) * 3.0
    slanted[3, :3] = [40.0, -7.0, 12.0]  # stage units (cm)
    for scale in (1.0, 50.0, 3e4):
        world = (rng.normal(size=(model.particle_count, 3)) * scale + [0.0, 0.3, 0.0]).astype(np.float32)
        frame = writer.prepare_frame(3, world)
        assert writer.max_world_coordinate(frame) == pytest.approx(float(np.abs(world).max()), rel=1e-5)
        local = frame.local_points[0].astype(np.float64)
        slanted_world = (local @ slanted[:3, :3] + slanted[3, :3]) * 0.01  # [m]
        box = np.stack([frame.local_points[0].min(axis=0), frame.local_points[0].max(axis=0)])
        np.testing.assert_array_equal(frame.extents[0], box)
        bound = writer.max_world_coordinate(PreparedFrame(3, frame.local_points, [box], [slanted],
                                                          [np.linalg.inv(slanted)]))
        assert np.abs(slanted_world).max() <= bound <= 2.0 * np.abs(slanted_world).max()
        # The bound is the largest world coordinate of the box's eight corners.
        extent = box.astype(np.float64)
        corners = np.array([[extent[i, 0], extent[j, 1], extent[k, 2]] for i in (0, 1) for j in (0, 1)
                            for k in (0, 1)])
        assert bound == pytest.approx(np.abs((corners @ slanted[:3, :3] + slanted[3, :3]) * 0.01).max(), rel=1e-12)
    for value in (np.nan, np.inf, -np.inf):
        world[7, 2] = value
        assert np.isnan(writer.max_world_coordinate(writer.prepare_frame(3, world)))


def test_a_usdc_cache_saved_as_it_goes_holds_what_one_saved_at_the_end_holds(small_stage, tmp_path, monkeypatch):
    # A .usdc cache lives in a temporary file beside the output and is saved there as frames
    # come (USD's crate writer appends): saved after every frame, it must hold every time
    # sample of a cache saved once at the end, bit for bit, and leave no temporary file.
    # Each frame after the first refills the array the save before let go of (a saved layer
    # reads its samples from the file), so the frames are the same only if that holds.
    from pxr import Sdf

    from usdcloth import writer as writer_module

    assert writer_module._saved_layer_lets_go_of_arrays()  # this USD's: else nothing is refilled
    whole = simulate(str(small_stage), str(tmp_path / "whole.usdc"), device="cpu")
    saves, refills = [], []
    real_save, real_take = writer_module.CacheWriter._save, writer_module.RefilledArrays.take

    def counted_save(self):
        saves.append(os.path.exists(self._temporary))
        real_save(self)

    def counted_take(self, count):
        spares = {id(spare) for spare in self._spares.get(count, [])}
        array, storage = real_take(self, count)
        refills.append(id(array) in spares)
        return array, storage

    monkeypatch.setattr(writer_module, "STREAM_BYTES", 1)
    monkeypatch.setattr(writer_module.CacheWriter, "_save", counted_save)
    monkeypatch.setattr(writer_module.RefilledArrays, "take", counted_take)
    simulate(str(small_stage), str(tmp_path / "streamed.usdc"), device="cpu")
    assert len(saves) == whole.frames + 2 and all(saves)  # frames 0..n, then the commit's
    assert refills == [False] + [True] * whole.frames
    assert sorted(os.listdir(tmp_path)) == ["in.usda", "streamed.usdc", "whole.usdc"]
    a, b = Sdf.Layer.OpenAsAnonymous(str(tmp_path / "whole.usdc")), Sdf.Layer.OpenAsAnonymous(
        str(tmp_path / "streamed.usdc"))
    assert a.subLayerPaths == b.subLayerPaths and a.endTimeCode == b.endTimeCode
    checked = 0
    for name in ("points", "extent"):
        path = Sdf.Path("/World/Cloth").AppendProperty(name)
        times = a.ListTimeSamplesForPath(path)
        assert times and times == b.ListTimeSamplesForPath(path)
        for time in times:
            assert np.array_equal(np.array(a.QueryTimeSample(path, time)), np.array(b.QueryTimeSample(path, time)))
            checked += 1
    assert checked == 2 * (whole.frames + 1)
