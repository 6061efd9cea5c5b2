"""The Blender extension, headless in real Blender (the bpy package in its own virtual
environment: it needs numpy < 2 and bundles a USD that clashes with usd-core).

Runs when USDCLOTH_BPY_PYTHON names that environment's Python (.ci/run sets it up);
skipped otherwise. Blender's user folders go to a temporary directory, so no real
Blender configuration is touched.
"""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO_ROOT

BPY_PYTHON = os.environ.get("USDCLOTH_BPY_PYTHON")
pytestmark = pytest.mark.skipif(not BPY_PYTHON, reason="USDCLOTH_BPY_PYTHON (a Python with bpy) is not set")


def usdcloth_executable() -> str:
    found = shutil.which("usdcloth", path=os.path.dirname(sys.executable)) or shutil.which("usdcloth")
    assert found, "the usdcloth console script is not installed"
    return found


def test_the_extension_simulates_a_pinned_plane_over_a_sphere(tmp_path):
    sys.path.insert(0, str(REPO_ROOT / "plugins" / "blender"))
    from build_extension import build

    archive = build(tmp_path / "usdcloth_blender.zip")
    report = tmp_path / "report.json"
    environment = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender_user"))
    result = subprocess.run([BPY_PYTHON, str(REPO_ROOT / "tests" / "blender" / "run_addon.py"), str(archive),
                             usdcloth_executable(), str(report)], cwd=tmp_path, env=environment,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    data = json.loads(report.read_text())
    assert data["result"] == ["FINISHED"] and data["object_path"] == "/root/Grid/Grid"
    assert data["again"] == ["FINISHED"]  # simulating again replaces the cache
    assert data["input_max_strain"] == pytest.approx(0.2)  # the panel's max strain reached the stage
    assert data["input_prolongation"] is False  # and its coarse-levels switch
    assert data["input_strain_limit"] is False  # and its contact strain limit
    assert data["input_self_collision"] is True  # and its self-collision box
    assert data["input_collider_volume"] == "solid"  # and the collider's volume
    assert data["modifiers_after_second_run"] == ["usdcloth"] and data["cache_files_after_second_run"] == 1
    for frame in ("1", "12", "24"):  # the timeline plays exactly the cached samples
        np.testing.assert_allclose(np.array(data["evaluated"][frame]), np.array(data["cached"][frame]), atol=1e-6)
    start, end = np.array(data["world"]["1"]), np.array(data["world"]["24"])
    pinned = data["pinned"]
    np.testing.assert_allclose(end[pinned], start[pinned], atol=1e-5)
    assert end[:, 2].min() < start[:, 2].min() - 0.2  # it draped down
    distance = np.linalg.norm(end - np.array(data["sphere_centre"]), axis=1)
    # Blender's UV sphere is faceted: its faces lie up to r (1 - cos(pi / 16)) = 5 mm inside the radius.
    assert distance.min() > data["sphere_radius"] - 0.006  # nothing inside the sphere
    assert distance.min() < data["sphere_radius"] + 0.02  # but lying on it
    assert data["cleared"] == ["FINISHED"] and data["modifiers_after_clear"] == []
    # The second run's files replaced the first's; Clear Cache removed them too.
    assert data["files_before_clear"] == ["Scene_0002_cloth.usdc", "Scene_0002_input.usdc"]
    assert data["files_after_clear"] == []
    # The run's warnings reach Blender's reports (printed when headless), only where there are any:
    # the third run's sphere, moved onto the plane, has cloth start inside it.
    before, third = result.stdout.split("usdcloth test: the third run")
    assert data["third"] == ["FINISHED"] and "usdcloth: warning:" not in before
    assert re.search(r"^Warning: usdcloth: warning: \d+ cloth points start inside /root/Sphere/Sphere, a closed mesh "
                     "read as a solid", third, re.MULTILINE), third[-2000:]
    # The fourth run's plane moves 0.3 m along x over frames 1 to 3: its pin group goes with it.
    assert data["fourth"] == ["FINISHED"]
    moved_start, moved_end = np.array(data["moved_world"]["1"]), np.array(data["moved_world"]["3"])
    np.testing.assert_allclose(moved_end[pinned], moved_start[pinned] + [0.3, 0.0, 0.0], atol=1e-5)
    # Its sphere's shape key reaches the stage as time-sampled points (a deforming collider), not
    # as a UsdSkel blend shape, which the reader would not apply.
    assert data["sphere_point_samples"] == 3 and data["sphere_skel_bound"] is False
    # The fifth run's Mirror makes the mesh that is simulated: the plane and its copy beyond its
    # right edge, 31 x 16 points (the 16 on the mirror line merged), the pinned edge's 16 + 15 of
    # them pinned; its Subdivision Surface, last, applies to the simulated mesh: the cache sits
    # before it, and it subdivides the 30 x 15 quads to 61 x 31 points.
    assert data["fifth"] == ["FINISHED"] and data["fifth_stack"] == ["Mirror", "usdcloth", "Subdivision"]
    assert data["cage_points"] == 256 and data["exported_cloth_points"] == 31 * 16 and data["exported_pins"] == 31
    assert data["subdivided_points"] == 61 * 31
    # Its sphere's Subdivision Surface is baked into the collider's points (not its cage marked catmullClark).
    assert data["exported_sphere_points"] > 3 * data["sphere_points"] and data["exported_sphere_scheme"] == "none"
    assert data["exported_materials"] == 0  # its material left out of the export
    # Hidden from renders, as a proxy collider is, the sphere is exported (and hidden again after).
    assert data["colliders_exported"] == 1 and data["sphere_still_hidden"] is True
    # The sixth run's plane collides only with its Collide With collection, left empty: the sphere
    # is its filtered pair in the export (no run before it had one).
    assert data["fifth_filtered"] is False and data["sixth"] == ["FINISHED"]
    assert data["sixth_applied"] and data["sixth_filtered"] == [data["sixth_collider"]]
    # Its pins let go at frame 2 (of the 3 the fourth run left): held where the plane puts them
    # until then (fixed in the plane's space), free for the last frame: flying on with the plane,
    # which its keyframes still move, they fall from it by 0.5 g (1/24 s)^2 = 8.5 mm, a little
    # more with the cloth hanging from them.
    places = {frame: np.array(points) for frame, points in data["sixth_pin_places"].items()}
    assert data["sixth_release"] == 2.0 and len(places["1"]) > 0
    assert data["fifth_weld"] is False and data["sixth_weld"] is True  # its Stitch seams box reached the stage
    np.testing.assert_allclose(places["2"], places["1"], atol=1e-5)
    fall = places["1"][:, 2] - places["3"][:, 2]  # the stage's up is z, as Blender's
    assert 0.008 < fall.min() and fall.max() < 0.012  # 9.1-9.3 mm when measured
    # The seventh run's keyframed Wind reaches the stage at every frame as Blender evaluates it,
    # and its plane's Air drag and Air lift as cloth:drag and cloth:lift, with the Wind's eddies.
    assert data["seventh"] == ["FINISHED"] and data["seventh_drag"] == pytest.approx([1.0, 0.25])
    assert sorted(data["exported_wind"]) == ["1.0", "2.0", "3.0"]
    for frame in (1, 2, 3):
        np.testing.assert_allclose(data["exported_wind"][f"{frame}.0"], data["blender_wind"][str(frame)], atol=1e-6)
    assert data["exported_wind"]["3.0"] == pytest.approx([0.0, 0.0, 3.0]) and data["exported_wind"]["1.0"] == [0, 0, 0]
    assert data["exported_eddies"] == pytest.approx([0.3, 0.5, 4])  # Turbulence, Eddy size, Seed

def test_blender_plays_a_clip_cache_as_it_plays_one_layer(tmp_path, monkeypatch):
    # ``simulate --writers``' value clips, in blocks of 3 frames over 2 writers: Blender's own
    # USD importer plays the same points as from the one-layer cache, at every frame.
    from conftest import add_grid_cloth, new_stage

    from usdcloth import clip_writer
    from usdcloth.simulate import simulate

    stage = new_stage(tmp_path / "in.usda", frames=(1, 10))
    flag = add_grid_cloth(stage, "/Flag", 6, 6, pinnedPoints=[0, 1, 2, 3, 4, 5])
    flag.AddRotateXOp().Set(-90.0)  # horizontal: it swings down from its pinned edge
    stage.GetRootLayer().Save()
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "one.usdc"), device="cpu")
    monkeypatch.setattr(clip_writer, "STREAM_BYTES", 1)
    monkeypatch.setattr(clip_writer, "MIN_BLOCK_FRAMES", 3)
    simulate(str(tmp_path / "in.usda"), str(tmp_path / "clips.usdc"), device="cpu", writers=2)
    report = tmp_path / "report.json"
    frames = list(range(1, 11))
    result = subprocess.run([BPY_PYTHON, str(REPO_ROOT / "tests" / "blender" / "read_cache.py"), str(report), "Flag",
                             ",".join(map(str, frames)), str(tmp_path / "one.usdc"), str(tmp_path / "clips.usdc")],
                            cwd=tmp_path, env=dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender_user")),
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    data = json.loads(report.read_text())
    one, clips = data[str(tmp_path / "one.usdc")], data[str(tmp_path / "clips.usdc")]
    assert one["modifiers"] == clips["modifiers"] == ["MESH_SEQUENCE_CACHE"]
    for frame in map(str, frames):
        assert np.array_equal(np.array(one["evaluated"][frame]), np.array(clips["evaluated"][frame])), frame
    assert np.abs(np.array(clips["evaluated"]["10"]) - np.array(clips["evaluated"]["1"])).max() > 0.1  # it fell
