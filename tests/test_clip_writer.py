"""The cache written by several processes as value clips (``--writers``): what USD composes
from it equals the single-layer cache bit for bit, at the frames and between them; it
replaces only an earlier clip cache; a failure leaves nothing behind."""

import functools
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import add_grid_cloth, new_stage, swinging_cloth_stage
from pxr import Gf, Sdf, Usd, UsdGeom

from usdcloth import clip_writer
from usdcloth.bench import build_scene
from usdcloth.clip_writer import ClipCacheWriter, SharedFrames, blocks_of_frame, clips_folder_for
from usdcloth.errors import UsdClothError
from usdcloth.model import build_model
from usdcloth.simulate import simulate


def test_a_frame_that_starts_a_block_ends_the_one_before_too():
    # Blocks of 4 frames over frames 0..12: clip j holds frames 4j .. 4j + 4, so that a time
    # between two frames always finds both in one clip; the last frame starts no block.
    held = {f: blocks_of_frame(f, 4, last_frame=12) for f in range(13)}
    assert held[0] == [0] and held[3] == [0] and held[4] == [0, 1] and held[5] == [1]
    assert held[8] == [1, 2] and held[11] == [2] and held[12] == [2]
    for block in range(3):
        assert [f for f, blocks in held.items() if block in blocks] == list(range(4 * block, 4 * block + 5))
    assert blocks_of_frame(12, 4) == [2, 3]  # no last frame given: it starts one


@pytest.fixture
def two_cloths(tmp_path):
    """Two cloths 10 frames long, one under a moved group in cm with authored normals."""
    path = tmp_path / "in.usda"
    stage = swinging_cloth_stage(path)
    UsdGeom.Mesh.Get(stage, "/World/Cloth").CreateNormalsAttr([Gf.Vec3f(0, 0, 1)] * 25)
    add_grid_cloth(stage, "/Flag", 4, 6, size=30.0, pinnedPoints=[0, 1, 2, 3])
    stage.GetRootLayer().Save()
    return path


def composed(stage, prim: str, name: str, time):
    value = stage.GetPrimAtPath(prim).GetAttribute(name).Get(time)
    return None if value is None else np.array(value)


@pytest.mark.parametrize("memory_file", [True, False], ids=["memory-file", "shared-memory"])
def test_clips_compose_to_the_single_layer_cache_at_and_between_frames(two_cloths, tmp_path, monkeypatch,
                                                                       memory_file):
    single = simulate(str(two_cloths), str(tmp_path / "single.usdc"), device="cpu", write_velocities=True)
    # Blocks of 3 frames, so that 10 frames make 4 blocks on 3 writers (one writer takes two).
    monkeypatch.setattr(clip_writer, "STREAM_BYTES", 1)
    monkeypatch.setattr(clip_writer, "MIN_BLOCK_FRAMES", 3)
    monkeypatch.setattr(clip_writer, "SharedFrames", functools.partial(SharedFrames, memory_file=memory_file))
    clipped = simulate(str(two_cloths), str(tmp_path / "clipped.usda"), device="cpu", write_velocities=True,
                       writers=3)
    assert clipped.max_strain == single.max_strain
    assert sorted(os.listdir(tmp_path)) == ["clipped.clips", "clipped.usda", "in.usda", "single.usdc"]
    assert sorted(os.listdir(tmp_path / "clipped.clips")) == ["clip_0.usdc", "clip_1.usdc", "clip_2.usdc",
                                                              "manifest.usda"]
    top = Sdf.Layer.FindOrOpen(str(tmp_path / "clipped.usda"))
    clips = top.GetPrimAtPath("/World/Cloth").GetInfo("clips")["usdcloth"]
    assert [tuple(a) for a in clips["active"]] == [(5, 0), (8, 1), (11, 2), (14, 0)]
    assert clips["primPath"] == "/World/Cloth"
    assert not top.ListTimeSamplesForPath("/World/Cloth.points")  # all in the clips
    stage = Usd.Stage.Open(str(tmp_path / "clipped.usda"))
    attribute = stage.GetPrimAtPath("/World/Cloth").GetAttribute("points")
    assert attribute.GetResolveInfo(7).GetSource() == Usd.ResolveInfoSourceValueClips
    assert attribute.GetTimeSamples() == list(map(float, range(5, 16)))
    assert stage.GetPrimAtPath("/World/Cloth").GetAttribute("normals").Get() is None  # blocked, as in one layer
    times = [5.0 + k / 4 for k in range(41)] + [Usd.TimeCode.Default(), 16.5]  # quarter frames, past the end
    reference = Usd.Stage.Open(str(tmp_path / "single.usdc"))
    for prim in ("/World/Cloth", "/Flag"):
        for name in ("points", "extent", "velocities"):
            for time in times:
                a, b = composed(reference, prim, name, time), composed(stage, prim, name, time)
                assert (a is None) == (b is None) and (a is None or np.array_equal(a, b)), (prim, name, time)


def test_a_second_run_replaces_the_clip_cache_and_nothing_else(two_cloths, tmp_path, run_cli):
    out = tmp_path / "cache.usdc"
    for writers in (3, 2):
        code, stdout, _ = run_cli("simulate", str(two_cloths), "-o", str(out), "--writers", str(writers),
                                  "--device", "cpu", "--no-progress")
        assert code == 0 and "by " + str(writers) + " writers" in stdout
        assert sorted(os.listdir(tmp_path / "cache.clips")) == [f"clip_{k}.usdc" for k in range(writers)] + [
            "manifest.usda"]
    assert sorted(os.listdir(tmp_path)) == ["cache.clips", "cache.usdc", "in.usda"]  # nothing staged left
    assert composed(Usd.Stage.Open(str(out)), "/Flag", "points", 15).shape == (24, 3)
    # A folder of the clips' name that a clip cache did not make stays as it is.
    (tmp_path / "other.clips").mkdir()
    (tmp_path / "other.clips" / "notes.txt").write_text("mine")
    code, _, stderr = run_cli("simulate", str(two_cloths), "-o", str(tmp_path / "other.usdc"), "--writers", "2",
                              "--device", "cpu", "--no-progress")
    assert code != 0 and "other.clips: exists and is not a usdcloth clips folder" in stderr
    assert len(stderr.strip().splitlines()) == 1
    assert os.listdir(tmp_path / "other.clips") == ["notes.txt"] and not (tmp_path / "other.usdc").exists()
    # Nor are the clips of another output of the same stem (cache.usda would take cache.clips).
    code, _, stderr = run_cli("simulate", str(two_cloths), "-o", str(tmp_path / "cache.usda"), "--writers", "2",
                              "--device", "cpu", "--no-progress")
    assert code != 0 and "cache.clips: holds the clips of cache.usdc; choose another output name" in stderr
    assert len(os.listdir(tmp_path / "cache.clips")) == 3 and not (tmp_path / "cache.usda").exists()
    # A one-layer run to OUT removes the clips its earlier clip run left (OUT no longer names
    # them), and leaves a folder of that name it did not make.
    for name in ("cache", "other"):
        code, _, _ = run_cli("simulate", str(two_cloths), "-o", str(tmp_path / f"{name}.usdc"), "--device", "cpu",
                             "--no-progress")
        assert code == 0
    assert sorted(os.listdir(tmp_path)) == ["cache.usdc", "in.usda", "other.clips", "other.usdc"]
    assert os.listdir(tmp_path / "other.clips") == ["notes.txt"]


def test_a_writer_that_stops_ends_the_run_with_one_line_and_leaves_nothing(tmp_path):
    scene = build_scene("hanging", 8, 0, 10, 1)
    model = build_model(scene)
    positions = model.particle_position
    writer = ClipCacheWriter(scene, model, str(tmp_path / "cache.usdc"), writers=2, block_frames=2)
    staged = [name for name in os.listdir(tmp_path) if name.startswith(".cache.clips.")]
    assert len(staged) == 1 and clips_folder_for(tmp_path / "cache.usdc") == tmp_path / "cache.clips"
    processes = list(writer._processes)
    writer.write_frame(0, positions)
    processes[1].kill()  # as the system's out-of-memory killer would
    processes[1].join()
    with pytest.raises(UsdClothError, match=r"cache\.usdc: a cache writer process stopped \(exit code -9\)"):
        for frame in range(1, 20):  # frames 2 and 3 are the stopped writer's
            writer.write_frame(frame, positions)
        writer.drain()
    assert all(process.exitcode is not None for process in processes)
    assert os.listdir(tmp_path) == []
    writer.discard()  # again: nothing left to do


def test_a_failed_run_leaves_no_clips(two_cloths, tmp_path, monkeypatch):
    # The run's blow-up check raises in the middle of the frames: the writers stop, and
    # neither the output nor its clips, staged or earlier, are left.
    from usdcloth import writer as writer_module

    calls = []
    real_check = writer_module.check_finite

    def failing_check(positions, model, stage_path, frame, bound=None):
        calls.append(frame)
        if len(calls) == 6:
            raise UsdClothError("simulation blew up at frame 11", file=stage_path)
        real_check(positions, model, stage_path, frame, bound)

    monkeypatch.setattr(writer_module, "check_finite", failing_check)
    with pytest.raises(UsdClothError, match="blew up"):
        simulate(str(two_cloths), str(tmp_path / "cache.usdc"), device="cpu", writers=2)
    assert os.listdir(tmp_path) == ["in.usda"]


def test_clips_refuse_the_input_folder_and_one_writer(tmp_path):
    folder = tmp_path / "cache.clips"
    folder.mkdir()
    stage = new_stage(folder / "in.usda", frames=(1, 3))
    add_grid_cloth(stage, "/Cloth", 3, 3)
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match="folder of the input"):
        simulate(str(folder / "in.usda"), str(tmp_path / "cache.usdc"), device="cpu", writers=2)
    assert os.listdir(folder) == ["in.usda"] and os.listdir(tmp_path) == ["cache.clips"]
    scene = build_scene("hanging", 4, 0, 10, 1)
    with pytest.raises(ValueError, match="at least 2 writers"):
        ClipCacheWriter(scene, build_model(scene), str(tmp_path / "x.usdc"), writers=1)


def test_a_large_cloth_goes_into_its_space_in_the_compiled_pass_and_reaches_the_clips_as_it_is(tmp_path):
    # 16,384 points under a transform take the compiled points pass (writer.takes_compiled_pass),
    # here into a slot of the writers' shared buffer: the clips hold what the one-layer cache's
    # pass wrote into its Vt arrays, bit for bit.
    from usdcloth.writer import COMPILED_PASS_MIN_POINTS

    stage = new_stage(tmp_path / "in.usda", meters_per_unit=0.01, frames=(1, 4))
    cloth = add_grid_cloth(stage, "/Big", 128, 128, size=100.0, pinnedPoints=list(range(128)))
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 150.0, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    assert 128 * 128 >= COMPILED_PASS_MIN_POINTS
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "one.usdc"), device="cpu")
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "clips.usdc"), device="cpu", writers=2)
    one, clips = Usd.Stage.Open(str(tmp_path / "one.usdc")), Usd.Stage.Open(str(tmp_path / "clips.usdc"))
    for time in (1, 2, 2.5, 3, 4):
        for name in ("points", "extent"):
            a, b = composed(one, "/Big", name, time), composed(clips, "/Big", name, time)
            assert np.array_equal(a, b), (name, time)
    assert not np.array_equal(composed(clips, "/Big", "points", 4), composed(clips, "/Big", "points", 1))


def test_a_script_without_the_main_guard_is_told_so_and_leaves_nothing(two_cloths, tmp_path):
    # Writers are spawned: each imports the script again, which without the guard runs
    # simulate again in the writer, and that writer stops before it could start.
    script = tmp_path / "run.py"
    script.write_text("from usdcloth.simulate import simulate\n"
                      f"simulate({str(two_cloths)!r}, {str(tmp_path / 'cache.usdc')!r}, device='cpu', writers=2)\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode != 0
    assert "before it could start (a script that calls simulate with writers needs the" in done.stderr
    assert sorted(os.listdir(tmp_path)) == ["in.usda", "run.py"]
