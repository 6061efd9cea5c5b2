"""The command line: end-to-end runs, and one clear line for every bad input."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLES, add_grid_cloth, add_instance, add_mesh, new_stage
from pxr import Gf, Usd, UsdGeom


def good_stage(tmp_path):
    stage = new_stage(tmp_path / "in.usda", frames=(1, 4))
    add_grid_cloth(stage, "/World/Cloth", 4, 4, pinnedPoints=[0])
    stage.GetRootLayer().Save()
    return tmp_path / "in.usda"


def test_simulate_prints_a_one_line_summary(tmp_path, run_cli):
    code, out, err = run_cli("simulate", good_stage(tmp_path), "-o", tmp_path / "out.usdc", "--device", "cpu")
    assert code == 0, err
    line, = out.strip().splitlines()
    assert line.startswith("simulated 3 frames of 1 cloth prim (16 points) on cpu:")
    assert "ms/frame" in line and "max strain" in line and line.endswith("out.usdc")
    assert (tmp_path / "out.usdc").is_file()
    code, out, err = run_cli("simulate", good_stage(tmp_path), "-o", tmp_path / "one.usdc", "--device", "cpu",
                             "--frames", "1:2")
    assert code == 0 and out.startswith("simulated 1 frame of 1 cloth prim (16 points) on cpu:"), err


def test_summary_names_the_frame_of_the_largest_strain(tmp_path, run_cli):
    code, out, err = run_cli("simulate", good_stage(tmp_path), "-o", tmp_path / "out.usdc", "--device", "cpu",
                             "--metrics", tmp_path / "metrics.json")
    assert code == 0, err
    frames = json.loads((tmp_path / "metrics.json").read_text())["frames"]
    peak = max(frames, key=lambda row: row["strain_max"])
    assert f"max strain {100 * peak['strain_max']:.2f}% at frame {peak['frame']} (p99" in out


def test_flags_override_the_stage(tmp_path, run_cli):
    code, out, _ = run_cli("simulate", good_stage(tmp_path), "-o", tmp_path / "out.usda", "--frames", "2:9",
                           "--substeps", "3", "--iterations", "2", "--solver", "jacobi", "--device", "cpu")
    assert code == 0 and out.startswith("simulated 7 frames")
    from pxr import Usd

    stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    samples = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Cloth")).GetPointsAttr().GetTimeSamples()
    assert samples == [float(t) for t in range(2, 10)]


def test_inspect_lists_cloth_colliders_and_settings(tmp_path, run_cli):
    code, out, _ = run_cli("inspect", SAMPLES / "tablecloth.usda")
    assert code == 0
    assert "cloth /World/Tablecloth: 2304 points" in out
    assert "collider /World/Table: box" in out and "collider /World/Ball: sphere" in out
    assert "40 substeps x 1 iterations (gaussSeidel, max strain 10%: frames past it run again at 2x, 4x, 8x the " \
           "substeps)" in out and "0 problems" in out
    # 48 x 48 points: 3 x 47^2 + 2 x 47 edges, one bending pair per interior edge, the rest
    # coarse stretch limits (the tablecloth is pinned nowhere).
    edges, interior = 3 * 47 * 47 + 2 * 47, 3 * 47 * 47 - 2 * 47
    coarse = re.search(rf"constraints \({edges} stretch, {interior} bending, 0 long-range up to anchors, "
                       r"0 tethers, (\d+) coarse-level\) in ", out)
    assert coarse and int(coarse.group(1)) > 0
    # 2,304 points and at most 1,121 constraints a colour: one block a substep on a GPU.
    assert "on CUDA: one launch of one block a substep (2304 points, largest colour 1121 constraints)" in out
    # The contact strain limit is on unless a stage or a flag turns it off; the line says when it is off.
    code, out, _ = run_cli("inspect", SAMPLES / "rock.usda")
    assert code == 0 and "20 substeps x 1 iterations (gaussSeidel); gravity" in out
    code, out, _ = run_cli("inspect", SAMPLES / "tablecloth.usda", "--no-contact-strain-limit", "--max-strain", "0")
    assert code == 0 and "40 substeps x 1 iterations (gaussSeidel, no contact strain limit)" in out
    code, out, _ = run_cli("inspect", SAMPLES / "tablecloth.usda", "--solver", "jacobi", "--max-strain", "0")
    assert code == 0 and "40 substeps x 1 iterations (jacobi, no contact strain limit)" in out  # no colours
    code, out, _ = run_cli("inspect", SAMPLES / "tablecloth.usda", "--no-coarse-prolongation", "--max-strain", "0")
    assert code == 0 and "40 substeps x 1 iterations (gaussSeidel, coarse levels not carried down)" in out
    # A pinned grid's edges and hinges go one direction at a time; a drape's stay mixed.
    assert "coloured one grid direction at a time" not in out
    code, out, _ = run_cli("inspect", SAMPLES / "curtain.usda")
    assert code == 0 and "edges and hinges coloured one grid direction at a time: /World/Curtain" in out


def test_inspect_says_whether_a_mesh_collider_is_closed_or_open_and_in_how_many_pieces(tmp_path, run_cli):
    code, out, _ = run_cli("inspect", SAMPLES / "rock.usda")
    assert code == 0 and "collider /World/Rock: mesh at (0, 0.55, 0) m, 11760 triangles, closed; " in out
    code, out, _ = run_cli("inspect", SAMPLES / "wave.usda")
    assert code == 0 and "collider /World/Floor: mesh (deforming) at (0, 0, 0) m, 800 triangles, open; " in out
    # A floor of two panels 1 cm apart, the second facing down: two fronts. 1 mm apart, inside the
    # cloth's 5 mm contact distance, they are one surface (mesh_topology.joined_across_gaps).
    for gap, form in [(0.01, "open, 2 pieces, each with a front of its own; "),
                      (0.001, "open (2 panels joined across gaps under 5 mm); ")]:
        stage = new_stage(tmp_path / f"in_{gap}.usda", frames=(1, 4))
        add_grid_cloth(stage, "/World/Cloth", 4, 4)
        flat = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], dtype=float)
        points = np.concatenate([flat, flat + [1.0 + gap, 0, 0]])
        add_mesh(stage, "/World/Floor", points, [4, 4], [0, 3, 2, 1, 4, 5, 6, 7], cloth=False).GetPrim().ApplyAPI(
            "ClothColliderAPI")
        stage.GetRootLayer().Save()
        code, out, _ = run_cli("inspect", tmp_path / f"in_{gap}.usda")
        assert code == 0 and f"4 triangles, {form}" in out, gap
    # The floor read as a solid, its edges taken as closed; the rock read as a shell.
    stage.GetPrimAtPath("/World/Floor").GetAttribute("cloth:collider:meshVolume").Set("solid")
    stage.GetRootLayer().Save()
    code, out, _ = run_cli("inspect", tmp_path / "in_0.001.usda")
    assert code == 0 and "4 triangles, open, a solid with its holes taken as closed (cloth:collider:meshVolume); " in out
    rock = Usd.Stage.Open(str(SAMPLES / "rock.usda"))
    rock.SetEditTarget(rock.GetSessionLayer())  # the sample itself is left as it is: a flattened copy
    rock.GetPrimAtPath("/World/Rock").GetAttribute("cloth:collider:meshVolume").Set("shell")
    rock.Export(str(tmp_path / "rock_shell.usda"))
    code, out, _ = run_cli("inspect", tmp_path / "rock_shell.usda")
    assert code == 0 and "11760 triangles, closed, a shell with no inside (cloth:collider:meshVolume); " in out


def test_inspect_says_which_mesh_prims_meet_as_one_surface(tmp_path, run_cli):
    # The corrugated roof built as a prim a slope: each line says "open" of its own panel, and
    # the model merges the 16 into one surface (mesh_colliders.joined_mesh_colliders); a roof of one prim
    # has no such line.
    from conftest import corrugated_roof_stage

    code, out, _ = run_cli("inspect", corrugated_roof_stage(tmp_path / "prims.usda", panels=True, prims=True))
    panels = ", ".join(f"/Roof/Panel{k}" for k in range(16))
    assert code == 0 and f"  one surface, meshes that meet along seams or gaps: {panels}\n" in out
    assert "collider /Roof/Panel3: mesh at (0, 0, 0) m, 32 triangles, open; " in out
    code, out, _ = run_cli("inspect", corrugated_roof_stage(tmp_path / "one.usda", panels=True))
    assert code == 0 and "one surface" not in out


def test_inspect_and_simulate_warn_of_cloth_that_starts_inside_a_closed_mesh_read_as_a_solid(tmp_path, run_cli):
    # The crate sample's cloth lies inside its closed crate, which it reads as a shell; read as a
    # solid (auto, a closed mesh's fallback), the first frame would push the whole cloth out.
    # inspect says so from the start positions (on the CPU); simulate after the first frame,
    # from what that frame pushed out, before the frames after it.
    code, out, _ = run_cli("inspect", SAMPLES / "crate.usda")
    assert code == 0 and "start inside" not in out
    code, _, err = run_cli("simulate", SAMPLES / "crate.usda", "-o", tmp_path / "shell.usdc", "--device", "cpu",
                           "--frames", "1:2", "--no-progress")
    assert code == 0 and "start inside" not in err
    crate = Usd.Stage.Open(str(SAMPLES / "crate.usda"))
    crate.SetEditTarget(crate.GetSessionLayer())  # the sample itself is left as it is: a flattened copy
    crate.GetPrimAtPath("/World/Crate").GetAttribute("cloth:collider:meshVolume").Set("auto")
    crate.Export(str(tmp_path / "crate_solid.usda"))
    warning = ("warning: 1024 cloth points start inside /World/Crate, a closed mesh read as a solid: the first "
               'frame pushes them out (for cloth inside a container, set cloth:collider:meshVolume = "shell")')
    code, out, _ = run_cli("inspect", tmp_path / "crate_solid.usda")
    assert code == 0 and warning in out
    for extra in ([], ["--max-strain", "0.5"]):  # frame by frame, or pipelined
        code, _, err = run_cli("simulate", tmp_path / "crate_solid.usda", "-o", tmp_path / "solid.usdc",
                               "--device", "cpu", "--frames", "1:3", "--no-progress", *extra)
        assert code == 0 and err.count(warning) == 1, err


def test_inspect_reports_every_problem_without_simulating(tmp_path, run_cli):
    stage = new_stage(tmp_path / "bad.usda")
    add_grid_cloth(stage, "/A", density=0.0)
    add_grid_cloth(stage, "/B", pinnedPoints=[99])
    stage.GetRootLayer().Save()
    code, out, _ = run_cli("inspect", tmp_path / "bad.usda")
    assert code == 1
    assert "problem: " in out and "</A>.cloth:density" in out and "</B>.cloth:pinnedPoints" in out
    assert "2 problems" in out


def test_the_console_script_runs_a_sample_end_to_end(tmp_path):
    out = tmp_path / "curtain.usdc"
    result = subprocess.run([sys.executable, "-m", "usdcloth", "simulate", str(SAMPLES / "curtain.usda"), "-o",
                             str(out), "--frames", "1:6", "--device", "cpu"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("simulated 5 frames") and out.is_file()
    assert result.stderr == ""


def write(path, text):
    path.write_text(text)
    return path


def bad_stage(tmp_path, make):
    stage = new_stage(tmp_path / "in.usda")
    make(stage)
    stage.GetRootLayer().Save()
    return tmp_path / "in.usda"


def sphere_with_cloth_api(stage):
    UsdGeom.Sphere.Define(stage, "/Ball").GetPrim().AddAppliedSchema("ClothAPI")


def mesh_without_faces(stage):
    add_mesh(stage, "/Cloth", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])


def mesh_with_nan(stage):
    add_mesh(stage, "/Cloth", [(0, 0, 0), (1, 0, 0), (float("nan"), 1, 0)], [3], [0, 1, 2])


def mesh_with_bad_index(stage):
    add_mesh(stage, "/Cloth", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [3], [0, 1, 7])


def mesh_with_a_hole_that_names_no_face(stage):
    add_grid_cloth(stage, "/Cloth", 3, 3).CreateHoleIndicesAttr([1, 4])


def mesh_with_every_face_a_hole(stage):
    add_grid_cloth(stage, "/Cloth", 3, 2).CreateHoleIndicesAttr([1, 0])


def mesh_with_zero_density(stage):
    add_grid_cloth(stage, "/Cloth", density=0.0)


def mesh_with_inf_velocity(stage):
    cloth = add_grid_cloth(stage, "/Cloth", 2, 2)
    cloth.CreateVelocitiesAttr([Gf.Vec3f(0, float("inf"), 0)] * 4)


def no_cloth(stage):
    UsdGeom.Sphere.Define(stage, "/Ball")


def test_cloth_lands_on_instanced_props_one_of_them_mirrored(tmp_path, run_cli):
    # A set's props: two instanceable references to one asset, a 1 m table (a Cube collider,
    # top at 0.5 m), the second under a mirroring scale. The cloth over them comes to rest on
    # both tops at its thickness (nothing of it inside either).
    from pxr import Usd

    asset = new_stage(tmp_path / "table.usda")
    UsdGeom.Xform.Define(asset, "/Table")
    top = UsdGeom.Cube.Define(asset, "/Table/Top")
    top.CreateSizeAttr(1.0)
    top.GetPrim().ApplyAPI("ClothColliderAPI")
    asset.SetDefaultPrim(asset.GetPrimAtPath("/Table"))
    asset.GetRootLayer().Save()
    shot = new_stage(tmp_path / "set.usda", frames=(1, 24))
    cloth = add_grid_cloth(shot, "/Cloth", 12, 4, size=1.0)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.6, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    cloth.AddScaleOp().Set(Gf.Vec3f(2.0, 0.5, 1.0))  # 2 m by 0.5 m, level, 10 cm above the tops
    for k, x in enumerate((-0.6, 0.6)):
        add_instance(shot, f"/Set/Table{k}", "./table.usda", translate=(x, 0, 0), scale=(-1, 1, 1) if k else None)
    shot.GetRootLayer().Save()
    code, out, err = run_cli("simulate", tmp_path / "set.usda", "-o", tmp_path / "out.usdc", "--device", "cpu")
    assert code == 0, err
    result = Usd.Stage.Open(str(tmp_path / "out.usdc"))
    mesh = UsdGeom.Mesh(result.GetPrimAtPath("/Cloth"))
    matrix = np.array(mesh.ComputeLocalToWorldTransform(24)).reshape(4, 4)
    world = np.array(mesh.GetPointsAttr().Get(24), dtype=float) @ matrix[:3, :3] + matrix[3, :3]
    over_a_top = (np.abs(np.abs(world[:, 0]) - 0.6) < 0.4) & (np.abs(world[:, 2]) < 0.4)
    assert over_a_top.sum() >= 10 and (world[over_a_top, 0] < 0).any() and (world[over_a_top, 0] > 0).any()
    np.testing.assert_allclose(world[over_a_top, 1], 0.5 + 0.005, atol=2e-3)


def test_a_cloth_inside_an_instance_gets_one_line_and_no_output(tmp_path, run_cli):
    asset = new_stage(tmp_path / "banner.usda")
    UsdGeom.Xform.Define(asset, "/Prop")
    add_grid_cloth(asset, "/Prop/Banner")
    asset.SetDefaultPrim(asset.GetPrimAtPath("/Prop"))
    asset.GetRootLayer().Save()
    shot = new_stage(tmp_path / "in.usda")
    add_instance(shot, "/Set/Prop", "./banner.usda")
    shot.GetRootLayer().Save()
    code, out, err = run_cli("simulate", tmp_path / "in.usda", "-o", tmp_path / "out.usdc", "--device", "cpu")
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    assert line.startswith("usdcloth: error: ") and "in.usda: </Set/Prop/Banner>: is inside the instance" in line
    assert not (tmp_path / "out.usdc").exists()


@pytest.mark.parametrize("make, expected", [
    (sphere_with_cloth_api, "in.usda: </Ball>: ClothAPI is applied to a Sphere; cloth must be a Mesh"),
    (mesh_without_faces, "in.usda: </Cloth>.faceVertexCounts: mesh has no faces"),
    (mesh_with_nan, "in.usda: </Cloth>.points: point 2 is NaN or infinite"),
    (mesh_with_bad_index, "in.usda: </Cloth>.faceVertexIndices: index 7 at position 2 is out of range for 3 points"),
    (mesh_with_a_hole_that_names_no_face,
     "in.usda: </Cloth>.holeIndices: hole 4 at position 1 names no face of the 4 faces"),
    (mesh_with_every_face_a_hole,
     "in.usda: </Cloth>.holeIndices: every one of the 2 faces is a hole, so the mesh has no surface"),
    (mesh_with_zero_density, "in.usda: </Cloth>.cloth:density: must be > 0, got 0"),
    (mesh_with_inf_velocity, "in.usda: </Cloth>.velocities: velocities are NaN or infinite"),
    (no_cloth, "in.usda: no prim has ClothAPI"),
])
def test_bad_stage_gets_one_line_and_no_output(tmp_path, run_cli, make, expected):
    path = bad_stage(tmp_path, make)
    code, out, err = run_cli("simulate", path, "-o", tmp_path / "out.usdc", "--device", "cpu")
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    assert line.startswith("usdcloth: error: ") and expected in line
    assert not (tmp_path / "out.usdc").exists()


@pytest.mark.parametrize("input_name, content, expected", [
    ("missing.usda", None, "missing.usda: no such file"),
    # USD's root cause with its line, not the outer "Failed to open layer"
    ("garbage.usda", "#usda 1.0\ndef Mesh \"A\" {{{ oops\n", "garbage.usda: cannot open as USD ("),
    ("empty.usdc", "", "empty.usdc: cannot open as USD"),
])
def test_unreadable_files_get_one_line(tmp_path, run_cli, input_name, content, expected):
    if content is not None:
        write(tmp_path / input_name, content)
    code, out, err = run_cli("simulate", tmp_path / input_name, "-o", tmp_path / "out.usdc")
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    assert expected in line and "pxrInternal" not in line and "Failed to open layer" not in line
    if input_name == "garbage.usda":
        assert f"{tmp_path / input_name}:2:" in line  # where in the file the parse failed
    assert not (tmp_path / "out.usdc").exists()


def test_tf_error_detail_is_the_root_cause_without_usds_source_and_namespace():
    from usdcloth.errors import tf_error_detail

    text = ("\n\tError in 'pxrInternal_v0_26_11__pxrReserved__::Sdf_TextFileFormatParser::_Raise' at line 48 "
            "in file /opt/USD/pxr/usd/sdf/textParserHelpers.h : '/a.usda:4:1: parse error matching "
            "pxrInternal_v0_26_11__pxrReserved__::Sdf_TextFileFormatParser::ListValueClose at '}' in </A.points>\n'"
            "\n\tError in 'pxrInternal_v0_26_11__pxrReserved__::UsdStage::Open' at line 1287 in file "
            "/opt/USD/pxr/usd/usd/stage.cpp : 'Failed to open layer @a.usda@'")
    assert tf_error_detail(RuntimeError(text)) == (
        "/a.usda:4:1: parse error matching Sdf_TextFileFormatParser::ListValueClose at '}' in </A.points>")
    assert tf_error_detail(RuntimeError("first\nlast line")) == "last line"
    assert tf_error_detail(RuntimeError("")) == "unknown error"


@pytest.mark.parametrize("flags, expected", [
    (["--substeps", "0"], "argument --substeps: expected a whole number >= 1, got '0'"),
    (["--iterations", "many"], "argument --iterations: expected a whole number >= 1, got 'many'"),
    (["--frames", "9:3"], "argument --frames: the last frame must follow the first, got '9:3'"),
    (["--frames", "1-10"], "argument --frames: expected FIRST:LAST whole frames, got '1-10'"),
    (["--solver", "newton"], "argument --solver: invalid choice: 'newton'"),
    (["--device", "tpu"], "--device must be cpu, cuda or cuda:N, got 'tpu'"),
    (["--wind", "3"], "unrecognized arguments: --wind 3"),
    (["--prims", ""], "argument --prims: expected comma-separated prim paths, got ''"),  # was no mask at all
    (["--prims", "/World/Cloth,,/World/Rock"], "argument --prims: expected comma-separated prim paths"),
])
def test_nonsense_flags_get_one_line_and_no_output(tmp_path, run_cli, flags, expected):
    code, out, err = run_cli("simulate", good_stage(tmp_path), "-o", tmp_path / "out.usdc", *flags)
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    assert expected in line
    assert not (tmp_path / "out.usdc").exists()


@pytest.mark.parametrize("output, metrics, expected", [
    ("out.txt", None, "out.txt: output must end in .usda, .usdc, .usd"),
    ("nowhere/out.usdc", None, "nowhere does not exist"),
    ("in.usda", None, "output would overwrite the input"),
    ("a_folder.usdc", None, "a_folder.usdc: output is a folder; name a file"),
    ("out.usdc", "nowhere/m.json", "nowhere/m.json: folder"),
    ("out.usdc", "a_folder.usdc", "a_folder.usdc: the metrics file is a folder; name a file"),
    ("out.usdc", "in.usda", "in.usda: the metrics file would overwrite the input"),
    ("out.usdc", "out.usdc", "out.usdc: the metrics file would overwrite the output"),
])
def test_bad_output_paths_get_one_line_before_any_work(tmp_path, run_cli, output, metrics, expected):
    source = good_stage(tmp_path)
    (tmp_path / "a_folder.usdc").mkdir()
    before = source.read_bytes()
    flags = [] if metrics is None else ["--metrics", tmp_path / metrics]
    code, out, err = run_cli("simulate", source, "-o", tmp_path / output, "--device", "cpu", *flags)
    assert code == 2 and out == "" and expected in err and len(err.strip().splitlines()) == 1
    assert source.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_folder.usdc", "in.usda"]


@pytest.mark.parametrize("flag", ["-o", "--metrics"])
def test_a_folder_that_takes_no_files_is_said_before_any_work(tmp_path, run_cli, monkeypatch, flag):
    """A read-only folder (os.access says so even to root on a read-only file system; the test
    fakes it, since CI runs as root)."""
    import os

    import usdcloth.simulate
    import usdcloth.writer

    source = good_stage(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(usdcloth.writer.os, "access",
                        lambda path, mode: False if Path(path) == locked.resolve() else real_access(path, mode))

    def never(*_args, **_kwargs):
        raise AssertionError("the stage was read before the output paths were checked")

    monkeypatch.setattr(usdcloth.simulate, "read_stage", never)
    paths = {"-o": tmp_path / "out.usdc", "--metrics": tmp_path / "m.json"}
    paths[flag] = locked / paths[flag].name
    code, out, err = run_cli("simulate", source, "-o", paths["-o"], "--metrics", paths["--metrics"], "--device", "cpu")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert f"cannot write in folder {locked} (read-only or not yours)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda", "locked"] and not any(locked.iterdir())


def test_warnings_name_the_prim_and_do_not_stop_the_run(tmp_path, run_cli):
    stage = new_stage(tmp_path / "in.usda", frames=(1, 3))
    add_grid_cloth(stage, "/World/Cloth", 3, 3)
    UsdGeom.BasisCurves.Define(stage, "/World/Hair").GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    code, out, err = run_cli("simulate", tmp_path / "in.usda", "-o", tmp_path / "out.usda", "--device", "cpu")
    assert code == 0 and out.startswith("simulated 2 frames")
    assert err.strip() == "usdcloth: warning: /World/Hair: BasisCurves colliders are not supported; skipped"


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGHUP"])
def test_a_run_stopped_by_a_signal_removes_its_streamed_cache(tmp_path, signal_name):
    """A farm's timeout or the Blender add-on's Esc (Popen.terminate) mid-run: the hidden
    temporary .usdc the frames stream into goes too, and the exit status says the signal."""
    import signal

    stage = new_stage(tmp_path / "in.usda", frames=(1, 20000))  # far more frames than the test waits for
    add_grid_cloth(stage, "/World/Cloth", 4, 4, pinnedPoints=[0])
    stage.GetRootLayer().Save()
    process = subprocess.Popen([sys.executable, "-m", "usdcloth", "simulate", str(tmp_path / "in.usda"), "-o",
                                str(tmp_path / "out.usdc"), "--device", "cpu", "--progress-lines"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first, second = process.stderr.readline(), process.stderr.readline()
        assert first.startswith("progress 0/19999"), first + process.stderr.read()  # the stage read
        assert second.startswith("progress 1/19999"), second + process.stderr.read()
        temporary, = (p.name for p in tmp_path.iterdir() if p.name.startswith(".out."))
        assert temporary.endswith(".usdc")
        process.send_signal(getattr(signal, signal_name))
        out, err = process.communicate(timeout=60)
    finally:
        process.kill()
    number = getattr(signal, signal_name)
    assert process.returncode == 128 + number and out == ""
    last = err.strip().splitlines()[-1]
    assert last == f"usdcloth: stopped by {signal_name}; no output written"
    assert not any(line.startswith("Traceback") for line in err.splitlines())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda"]


def test_progress_starts_at_zero_once_the_stage_is_read_then_counts_each_frame(tmp_path):
    from usdcloth.simulate import simulate

    calls = []
    simulate(str(good_stage(tmp_path)), str(tmp_path / "out.usdc"), device="cpu",
             progress=lambda done, total: calls.append((done, total)))
    total = calls[0][1]
    assert total >= 2 and calls == [(done, total) for done in range(total + 1)]


def test_the_terminal_bar_moves_to_each_count_it_is_given(monkeypatch):
    # tqdm's bar is moved to the count, not one a call: the first call (0) only shows it.
    from usdcloth.cli import _Progress

    class Bar:
        def __init__(self, total, **options):
            self.n, self.total = 0, total

        def update(self, count):
            self.n += count

        def close(self):
            pass

    monkeypatch.setitem(sys.modules, "tqdm", type(sys)("tqdm"))
    sys.modules["tqdm"].tqdm = Bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    progress = _Progress(True)
    progress(0, 5)
    assert progress.bar.n == 0 and progress.bar.total == 5
    for done in range(1, 6):
        progress(done, 5)
    assert progress.bar.n == 5


def test_each_progress_line_is_one_write_with_its_newline(monkeypatch):
    # A plugin reads stderr by lines; print() writes a line's end apart, and a SIGTERM that
    # landed between the two writes put the stop message on the last progress line.
    from usdcloth.cli import _Progress

    writes = []

    class Recorder:
        def write(self, text):
            writes.append(text)

        def flush(self):
            pass

        def isatty(self):
            return False

    monkeypatch.setattr(sys, "stderr", Recorder())
    progress = _Progress(True, lines=True)
    progress(1, 20)
    progress(2, 20)
    assert writes == ["progress 1/20\n", "progress 2/20\n"]


@pytest.mark.parametrize("output", ["out.usdc", "out.usda"])
def test_a_cache_that_cannot_be_put_in_place_leaves_no_metrics_file_either(tmp_path, output):
    from usdcloth.errors import UsdClothError
    from usdcloth.simulate import simulate

    source = good_stage(tmp_path)
    blocker = tmp_path / output

    def block_the_output(done, total):
        if done == total:  # a folder where the file should go, made after the checks: the final rename fails
            blocker.mkdir()

    with pytest.raises(UsdClothError, match=f"{output}: could not write the file"):
        simulate(str(source), str(blocker), device="cpu", metrics_path=str(tmp_path / "metrics.json"),
                 progress=block_the_output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.usda", output]
    assert not any(blocker.iterdir())
