"""The float64 reference and ``usdcloth report``."""

import json

import numpy as np
import pytest
from conftest import add_grid_cloth, cape_rig_stage, new_stage
from pxr import Usd, UsdGeom

from usdcloth.errors import UsdClothError
from usdcloth.model import build_model
from usdcloth.reader import ReadOptions, read_stage
from usdcloth.reference import ReferenceSolver
from usdcloth.refine import FrameRefiner
from usdcloth.report import (SettingResult, default_reference_substeps, markdown_table, pareto_front, run_report,
                             setting_label, write_report)
from usdcloth.scene import REFINE_FACTORS
from usdcloth.solver import Solver


def swinging_stage(tmp_path, columns=8, frames=(1, 13)):
    stage = new_stage(tmp_path / "grid.usda", frames=frames)
    cloth = add_grid_cloth(stage, "/Cloth", columns, columns, size=0.5, pinnedPoints=list(range(columns)))
    cloth.AddRotateXOp().Set(90.0)
    stage.GetRootLayer().Save()
    return tmp_path / "grid.usda"


def test_the_float64_reference_mirrors_the_solver_to_float32_round_off(tmp_path):
    model = build_model(read_stage(swinging_stage(tmp_path)))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=2, device="cpu")
    reference = ReferenceSolver(model, frame_dt=1 / 24, substeps=10, iterations=2)
    for _ in range(12):
        solver.step_frame()
        reference.step_frame()
    np.testing.assert_allclose(solver.positions(), reference.positions(), atol=1e-4)


def trajectory(source, substeps, **read):
    """Positions at every frame end of ``source`` read and stepped at ``substeps`` as simulate would."""
    scene = read_stage(str(source), ReadOptions(substeps=substeps, **read))
    solver = Solver(build_model(scene), frame_dt=scene.frame_dt, substeps=substeps, device="cpu",
                    contact_strain_limit=scene.settings.contact_strain_limit)
    frames = []
    for _ in range(scene.stage.frames[1] - scene.stage.frames[0]):
        solver.step_frame()
        frames.append(solver.positions().astype(np.float64))
    return frames


def test_a_stage_with_a_moving_collider_and_an_attachment_is_measured_against_the_float32_solver(tmp_path):
    source = cape_rig_stage(tmp_path)
    results, facts = run_report(str(source), [4, 16], [1], device="cpu", reference_substeps=16)
    assert facts["reference_precision"] == "float32" and facts["colliders"] == 1
    coarse, same = results
    # The reference is the solver itself at 16 substeps, its poses sampled at 16: the same run to the bit.
    assert same.rms_error_m == 0.0 and same.max_error_m == 0.0
    # The 4-substep run takes every 4th pose of those: the same as the stage read at 4 substeps.
    truth, run = trajectory(source, 16), trajectory(source, 4)
    distances = np.concatenate([np.linalg.norm(a - b, axis=1) for a, b in zip(run, truth)])
    assert coarse.rms_error_m == pytest.approx(np.sqrt(np.mean(distances ** 2)), rel=1e-12)
    assert coarse.max_error_m == pytest.approx(distances.max(), rel=1e-12) and coarse.max_error_m > 1e-3
    assert coarse.penetration_max_m == 0.0 and same.penetration_max_m == 0.0
    # The reference's own uncertainty: the same solver at 8 substeps against it.
    half = trajectory(source, 8)
    distances = np.concatenate([np.linalg.norm(a - b, axis=1) for a, b in zip(half, truth)])
    assert facts["reference_half_rms_percent"] == pytest.approx(
        100 * np.sqrt(np.mean(distances ** 2)) / facts["cloth_size_m"], rel=1e-9)
    assert 0 < facts["reference_half_rms_percent"] < coarse.rms_error_percent


def test_moving_poses_need_substeps_that_divide_the_references(tmp_path):
    with pytest.raises(UsdClothError, match=r"in.usda: the colliders, attachments or wind move.*16 substeps a frame, "
                                            r"which 3, 6 \(swept"):
        run_report(str(cape_rig_stage(tmp_path)), [3, 4, 6], [1], device="cpu", reference_substeps=16)


@pytest.mark.parametrize("substeps, max_strains, reference, finest", [
    ([4, 16], [0.0], 8, 16),
    ([2], [0.0, 0.03], 8, 16),  # a target's frames are refined at up to REFINE_FACTORS[-1] x 2
])
def test_a_reference_coarser_than_a_swept_count_is_refused(tmp_path, substeps, max_strains, reference, finest):
    # It ran, and measured each setting against a trajectory less converged than the setting.
    assert max(REFINE_FACTORS) * 2 == 16
    with pytest.raises(UsdClothError, match=rf"grid.usda: the reference's {reference} substeps a frame are coarser "
                                            rf"than the {finest} the sweep runs"):
        run_report(str(swinging_stage(tmp_path)), substeps, [1], device="cpu", reference_substeps=reference,
                   max_strains=max_strains)


def test_a_report_folder_that_is_a_file_is_refused_before_the_sweep(tmp_path, run_cli):
    taken = tmp_path / "report"
    taken.write_text("notes")
    code, out, err = run_cli("report", swinging_stage(tmp_path), "--substeps", "2", "--iterations", "1",
                             "--device", "cpu", "-o", taken)
    assert code == 2 and out == ""
    line, = err.strip().splitlines()  # no "reference: ..." progress line: nothing ran
    assert line.endswith("report: the report's folder is a file; name a folder")
    assert taken.read_text() == "notes"


def test_a_report_that_cannot_be_written_is_one_error_naming_the_folder(tmp_path):
    results, facts = run_report(str(swinging_stage(tmp_path, frames=(1, 4))), [2], [1], device="cpu",
                                reference_substeps=4)
    (tmp_path / "taken").write_text("a file where a folder would go")
    with pytest.raises(UsdClothError, match=r"taken/report: cannot write the report: Not a directory"):
        write_report(results, facts, str(tmp_path / "taken" / "report"))


def test_moving_poses_sampled_at_an_odd_count_give_no_half_substeps_figure(tmp_path):
    results, facts = run_report(str(cape_rig_stage(tmp_path)), [3], [1], device="cpu", reference_substeps=9,
                                frames=(1, 4))
    assert facts["reference_half_rms_percent"] is None and results[0].rms_error_m > 0
    assert "half its substeps" not in markdown_table(results, facts)


def test_the_float64_reference_is_refused_for_colliders_with_the_file_named(tmp_path, run_cli):
    code, _, err = run_cli("report", cape_rig_stage(tmp_path), "--reference-precision", "float64", "--device", "cpu",
                           "-o", tmp_path / "report")
    assert code == 2 and "in.usda: the float64 reference handles cloth and pins only" in err
    assert not (tmp_path / "report").exists()


def test_float32_and_float64_references_give_the_same_errors_on_a_pinned_grid(tmp_path):
    source = swinging_stage(tmp_path)
    float64, facts64 = run_report(str(source), [1, 4, 16], [1], device="cpu", reference_substeps=64)
    float32, facts32 = run_report(str(source), [1, 4, 16], [1], device="cpu", reference_substeps=64,
                                  reference_precision="float32")
    assert (facts64["reference_precision"], facts32["reference_precision"]) == ("float64", "float32")
    for a, b in zip(float64, float32):
        assert b.rms_error_m == pytest.approx(a.rms_error_m, rel=2e-3)
    assert facts32["reference_half_rms_percent"] == pytest.approx(facts64["reference_half_rms_percent"], rel=1e-2)


@pytest.mark.parametrize("substeps, targets, expected", [
    ([1, 2, 5, 10, 20], [0.0], 320),  # 16 x 20 is a multiple of 20 already
    ([3, 7], [0.0], 126),  # lcm 21: 112 rounded up
    ([2], [0.0, 0.03], 32),  # runs 2, 4, 8 and 16
    ([3], [0.01], 48),  # runs 3, 6, 12 and 24
    ([3, 7, 11, 13], [0.0], 208),  # lcm 3003 > 64 x 13: 16 x 13 unrounded
])
def test_the_default_reference_substeps(substeps, targets, expected):
    assert default_reference_substeps(substeps, targets) == expected


def test_the_stages_own_setting_is_marked(tmp_path):
    source = swinging_stage(tmp_path)
    stage = Usd.Stage.Open(str(source))
    scene = UsdGeom.Scope.Define(stage, "/Settings").GetPrim()
    scene.ApplyAPI("ClothSceneAPI")
    scene.GetAttribute("cloth:substeps").Set(4)
    scene.GetAttribute("cloth:maxStrain").Set(0.03)  # a float: 0.029999999329447746
    stage.GetRootLayer().Save()
    results, facts = run_report(str(source), [2, 4], [1], device="cpu", reference_substeps=32,
                                max_strains=[0.0, 0.03])
    assert [(r.substeps, r.max_strain_target, r.default) for r in results] == [
        (2, 0.0, False), (2, 0.03, False), (4, 0.0, False), (4, 0.03, True)]
    assert facts["stage_setting"] == {"substeps": 4, "iterations": 1, "max_strain": pytest.approx(0.03)}


def result(ms, error, s=1, i=1):
    return SettingResult(s, i, ms, error, error, error, error, 0, 0, 0, 0, 0)


def test_pareto_front_keeps_only_the_undominated_settings():
    results = [result(1.0, 5.0), result(2.0, 3.0), result(2.5, 4.0), result(4.0, 1.0), result(4.0, 2.0)]
    pareto_front(results)
    assert [r.pareto for r in results] == [True, True, False, True, False]


def test_report_errors_fall_with_substeps_and_files_are_written(tmp_path, run_cli):
    code, out, err = run_cli("report", swinging_stage(tmp_path), "--substeps", "1,4,16", "--iterations", "1",
                             "--reference-substeps", "64", "--device", "cpu", "-o", tmp_path / "report")
    assert code == 0, err
    document = json.loads((tmp_path / "report" / "report.json").read_text())
    errors = [s["rms_error_m"] for s in document["settings"]]
    assert errors[0] > errors[1] > errors[2] > 0
    assert document["facts"]["reference_substeps"] == 64
    # The reference's own lines come first: it runs before every setting.
    lines = err.splitlines()
    assert lines[0] == "reference: float64, 64 substeps x 1 iterations, 12 frames, then at half the substeps"
    half = document["facts"]["reference_half_rms_percent"]
    assert lines[1].endswith(f"at half its substeps {half:.3f}% RMS of size from it") and lines[2].startswith("1 x 1:")
    assert "| 16 x 1 |" in out and (tmp_path / "report" / "report.md").read_text().count("\n| ") >= 4
    png = tmp_path / "report" / "report.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_max_strain_target_refines_frames_and_lowers_their_strain(tmp_path, monkeypatch):
    # 8 x 8 cloth pinned along an edge at 2 substeps: the swing passes 3% in some frames.
    source = swinging_stage(tmp_path)
    events = []  # the frames' timing must not hold a finer solver's first capture
    real_prepare, real_step = Solver.prepare, FrameRefiner.step_frame

    def recording_prepare(self, capture=True):
        events.append("capture" if capture else "load")
        real_prepare(self, capture=capture)

    def recording_step(self, *args):
        events.append("frame")
        return real_step(self, *args)

    monkeypatch.setattr(Solver, "prepare", recording_prepare)
    monkeypatch.setattr(FrameRefiner, "step_frame", recording_step)
    results, _ = run_report(str(source), [2], [1], device="cpu", reference_substeps=32, max_strains=[0.0, 0.03])
    assert events.count("frame") == 12 and "capture" not in events[events.index("frame"):]
    plain, refined = results
    assert plain.max_strain_target == 0.0 and plain.refined_frames == 0 and plain.default is False
    assert refined.max_strain_target == 0.03 and 1 <= refined.refined_frames <= 12
    # A frame kept at 1x ran 2 substeps, a refined one 4 at least (2x, where the frame before
    # climbed to it), every factor's at most.
    assert plain.substeps_run == 2
    assert 2 + 2 * refined.refined_frames / 12 <= refined.substeps_run <= 2 * sum(REFINE_FACTORS)
    assert f"max 3% ({refined.refined_frames} refined, {refined.substeps_run / 2:.2f}x the substeps)" in \
        setting_label(refined)
    assert refined.strain_max < plain.strain_max and plain.strain_max > 0.03
    assert refined.rms_error_m < plain.rms_error_m  # the refined frames move closer to the reference


@pytest.mark.parametrize("flags, expected", [
    (["--substeps", "1,zero"], "argument --substeps: expected a whole number >= 1, got 'zero'"),
    # An empty list or item was read as fewer settings: "" swept none and died in max() with a traceback.
    (["--substeps", ""], "argument --substeps: expected comma-separated whole numbers >= 1, got ''"),
    (["--iterations", "1,,2"], "argument --iterations: expected comma-separated whole numbers >= 1, got '1,,2'"),
    (["--max-strain", ""], "argument --max-strain: expected comma-separated strains >= 0, got ''"),
    (["--max-strain", "0.01,-1"], "argument --max-strain: expected a finite strain >= 0 (0.05 for 5%), got '-1'"),
])
def test_report_flags_are_checked(tmp_path, run_cli, flags, expected):
    code, out, err = run_cli("report", swinging_stage(tmp_path), *flags, "-o", tmp_path / "report")
    assert code == 2 and out == ""
    line, = err.strip().splitlines()
    assert expected in line
    assert not (tmp_path / "report").exists()


def test_a_report_of_one_frame_is_refused_since_only_frames_after_the_first_are_timed(tmp_path, run_cli):
    # It printed 0.00 ms/frame for every setting and could not draw its log-scaled plot.
    code, out, err = run_cli("report", swinging_stage(tmp_path), "--frames", "5:6", "--device", "cpu",
                             "-o", tmp_path / "report")
    assert code == 2 and out == ""
    assert err.strip().endswith("grid.usda: frames 5:6 step 1 frame; the report times every frame after the first, "
                                "so it needs at least 2 (--frames A:B with B >= A + 2)")
    assert not (tmp_path / "report").exists()


def test_the_report_gives_the_last_frames_max_strain_beside_the_runs(tmp_path):
    source = swinging_stage(tmp_path)
    results, _ = run_report(str(source), [2], [1], device="cpu", reference_substeps=8)
    model = build_model(read_stage(source))
    solver = Solver(model, frame_dt=1 / 24, substeps=2, iterations=1, device="cpu")
    for _ in range(12):
        solver.step_frame()
    edges, rest = model.stretch_constraints()
    positions = solver.positions()
    last = np.max(np.abs(np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1) - rest) / rest)
    assert results[0].strain_end == pytest.approx(last, rel=1e-3)
    assert 0 < results[0].strain_end < results[0].strain_max  # the swing's worst frame is not its last
