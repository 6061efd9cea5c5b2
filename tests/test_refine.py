"""Frames run again at more substeps past a max-strain target (usdcloth.refine)."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import SAMPLES

from usdcloth.errors import UsdClothError
from usdcloth.model import build_model, particle_model
from usdcloth.reader import ReadOptions, read_stage
from usdcloth.refine import EAGER_FRAMES_BEFORE_CAPTURE, FrameRefiner, model_at
from usdcloth.scene import REFINE_FACTORS
from usdcloth.solver import Solver

FLOAT32_EPS = float(np.finfo(np.float32).eps)
G = np.array([0.0, -9.81, 0.0])


def test_a_state_moved_between_substep_counts_keeps_free_fall_to_round_off():
    # Velocities live at half steps, v(-dt/2); load_state re-bases them on the target's dt.
    x0, v0 = np.array([[0.0, 2.0, 0.0]]), np.array([[1.0, 4.0, 0.0]])
    model = particle_model(x0, masses=[1.0], velocities=v0, gravity=G)
    coarse, fine = (Solver(model, frame_dt=1 / 24, substeps=n, device="cpu") for n in (10, 40))
    for _ in range(6):
        coarse.step_frame()
    fine.load_state(coarse.positions(), coarse.velocities())
    for _ in range(6):
        fine.step_frame()
    t = 12 / 24
    expected = x0 + v0 * t + 0.5 * G * t * t
    tolerance = (6 * 10 + 6 * 40) * FLOAT32_EPS * np.abs(expected).max() * 4
    np.testing.assert_allclose(fine.positions(), expected, atol=tolerance)
    np.testing.assert_allclose(fine.velocities(), v0 + G * t, atol=1e-4)


def test_poses_sampled_for_the_finest_substeps_subsample_to_the_stages_own():
    # The cape's rig turns and hops: its poses at 8x the substeps, taken every 8th,
    # are the poses read at the stage's substeps, bit for bit.
    plain = build_model(read_stage(str(SAMPLES / "cape.usda")))
    fine = build_model(read_stage(str(SAMPLES / "cape.usda"), ReadOptions(max_strain=0.05)))
    substeps = plain.pose_substeps
    assert fine.pose_substeps == REFINE_FACTORS[-1] * substeps
    coarse = model_at(fine, substeps)
    moving = [k for k, c in enumerate(plain.colliders) if c.animated]
    assert moving
    for k in moving:
        assert np.array_equal(coarse.colliders[k].rotations, plain.colliders[k].rotations)
        assert np.array_equal(coarse.colliders[k].translations, plain.colliders[k].translations)
    for mine, theirs in zip(coarse.attachment_targets, plain.attachment_targets):
        assert np.array_equal(mine.translations, theirs.translations)
    with pytest.raises(ValueError, match="sampled at"):
        Solver(fine, frame_dt=1 / 24, substeps=substeps, device="cpu")  # would read the wrong poses


def test_the_cape_refined_never_or_always_matches_plain_runs_at_1x_and_the_finest():
    # Moving colliders and attachments: a target never reached is the plain run bit for
    # bit; a target always passed runs every frame at the finest factor (8x), as a plain
    # run at that many substeps does (the state moves between solvers each frame:
    # float32 round-off apart).
    frames = (1, 13)
    scene = read_stage(str(SAMPLES / "cape.usda"), ReadOptions(frames=frames, max_strain=1.0))
    substeps = scene.settings.substeps
    options = dict(frame_dt=scene.frame_dt, substeps=substeps, device="cpu")
    refined_model = build_model(scene)
    never = FrameRefiner(refined_model, max_strain=1e6, **options)
    always = FrameRefiner(refined_model, max_strain=1e-9, **options)
    plain = Solver(build_model(read_stage(str(SAMPLES / "cape.usda"), ReadOptions(frames=frames))), **options)
    finest = REFINE_FACTORS[-1]
    options["substeps"] = finest * substeps
    plain_finest = Solver(build_model(read_stage(str(SAMPLES / "cape.usda"),
                                                 ReadOptions(frames=frames, substeps=finest * substeps))),
                          **options)
    for index in range(12):
        never.step_frame(index, frames[0] + 1 + index)
        always.step_frame(index, frames[0] + 1 + index)
        plain.step_frame()
        plain_finest.step_frame()
    assert never.frames_at == {1: 12, 2: 0, 4: 0, 8: 0} and always.frames_at == {1: 0, 2: 0, 4: 0, 8: 12}
    # The first frame tries every factor; the others start at the finest, where it failed.
    assert never.substeps_run == 12 * substeps
    assert always.substeps_run == substeps * (sum(REFINE_FACTORS) + 11 * finest)
    assert np.array_equal(never.solver.positions(), plain.positions())
    moved = np.abs(plain_finest.positions() - refined_model.particle_position).max()
    assert moved > 0.01  # [m] the rig carried the cape
    assert np.abs(always.solver.positions() - plain_finest.positions()).max() < 1e-4 * moved


def test_a_frame_starts_where_the_frame_before_ended(monkeypatch):
    # Scripted strains: frame 2 passes only at the finest factor, frame 4 only from 4x, the
    # others at any. A frame that climbed starts the next at its factor; one that passed
    # at its first attempt lets the next start a factor lower, down to 1x.
    scene = read_stage(str(SAMPLES / "cape.usda"), ReadOptions(frames=(1, 8), max_strain=0.01))
    refiner = FrameRefiner(build_model(scene), max_strain=0.01, frame_dt=scene.frame_dt,
                           substeps=scene.settings.substeps, device="cpu")
    finest = len(REFINE_FACTORS) - 1
    attempts = []
    for level, probe in enumerate(refiner.probes):
        def scripted(frame, level=level, measure=probe.measure):
            attempts.append((frame, REFINE_FACTORS[level]))
            strain = 0.02 if (frame == 2 and level < finest) or (frame == 5 and level < 2) else 0.0
            return dataclasses.replace(measure(frame), strain_max=strain)

        monkeypatch.setattr(probe, "measure", scripted)
    for index in range(7):
        refiner.step_frame(index, 2 + index)
    assert attempts == [(2, 1), (2, 2), (2, 4), (2, 8), (3, 8), (4, 4), (5, 2), (5, 4), (6, 4), (7, 2), (8, 1)]
    assert refiner.frames_at == {1: 1, 2: 1, 4: 3, 8: 2}


def test_a_finer_solver_on_the_cpu_runs_eagerly_before_it_captures_and_gives_the_same_frames():
    # Every frame fails its target, so from the second on each starts at the finest factor;
    # that solver launches eagerly for its first frames, then captures. The positions match a
    # refiner whose solvers were all captured first, bit for bit.
    scene = read_stage(str(SAMPLES / "cape.usda"), ReadOptions(frames=(1, 7), max_strain=0.01))
    options = dict(max_strain=1e-9, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cpu")
    model = build_model(scene)
    lazy, captured = FrameRefiner(model, **options), FrameRefiner(model, **options)
    for solver in captured.solvers:
        solver.prepare()
    finest = lazy.solvers[-1]
    awaited = []
    for index in range(6):
        awaited.append(finest.awaits_capture)
        lazy.step_frame(index, 2 + index)
        captured.step_frame(index, 2 + index)
        assert np.array_equal(lazy.positions(), captured.positions())
    # Stepped eagerly in its first EAGER_FRAMES_BEFORE_CAPTURE frames, captured in the next.
    assert awaited == [True] * (EAGER_FRAMES_BEFORE_CAPTURE + 1) + [False] * (5 - EAGER_FRAMES_BEFORE_CAPTURE)
    assert not finest.awaits_capture


def test_simulate_reruns_only_the_frames_past_the_target(tmp_path, run_cli):
    # The tablecloth's landing on the table's rim: 17.98% max strain at 40 substeps
    # (samples/README.md); with a 10% target a few frames run again at 80.
    metrics = tmp_path / "metrics.json"
    code, out, err = run_cli("simulate", SAMPLES / "tablecloth.usda", "-o", tmp_path / "out.usdc",
                             "--max-strain", "0.1", "--metrics", metrics, "--no-progress")
    assert code == 0, err
    document = json.loads(metrics.read_text())
    assert document["max_strain_target"] == 0.1
    substeps = [row["substeps"] for row in document["frames"]]
    refined = sum(s == 80 for s in substeps)
    assert set(substeps) <= {40, 80, 160, 320} and 1 <= refined <= len(substeps) // 4
    assert max(row["strain_max"] for row in document["frames"]) <= 0.1
    # What the attempts cost, from the factors kept: a frame runs every factor from where
    # it starts up to the one it keeps (below the target, it never fails at the finest).
    run, first = 0, 0
    for kept in (REFINE_FACTORS.index(s // 40) for s in substeps):
        run += sum(REFINE_FACTORS[first:kept + 1])
        first = kept if kept > first else max(0, kept - 1)
    cost = run / len(substeps)
    assert f"{refined} frames at 2x the substeps (max strain 10%; {cost:.2f}x the substeps run)" in out


def test_after_a_refined_frame_the_base_solver_holds_the_kept_attempts_state():
    # What the cache (and --velocities) reads after a frame: the kept attempt's positions
    # bit for bit, its velocities to the float32 round-off of re-basing them on dt.
    scene = read_stage(str(SAMPLES / "tablecloth.usda"), ReadOptions(frames=(1, 12)))
    refiner = FrameRefiner(build_model(scene), max_strain=scene.settings.max_strain, frame_dt=scene.frame_dt,
                           substeps=scene.settings.substeps, device="cpu")
    checked = 0
    for index in range(11):
        before = dict(refiner.frames_at)
        refiner.step_frame(index, 2 + index)
        kept = next(factor for factor in REFINE_FACTORS if refiner.frames_at[factor] > before[factor])
        if kept == 1:
            continue
        attempt = refiner.solvers[REFINE_FACTORS.index(kept)]
        assert np.array_equal(refiner.solver.positions(), attempt.positions())
        np.testing.assert_allclose(refiner.solver.velocities(), attempt.velocities(), atol=1e-5)
        checked += 1
    assert checked >= 1  # the landing frames ran again


def test_a_negative_max_strain_is_one_clear_error(tmp_path, run_cli):
    code, _, err = run_cli("simulate", SAMPLES / "tablecloth.usda", "-o", tmp_path / "out.usdc", "--max-strain",
                           "-0.1")
    assert code == 2 and "--max-strain" in err and "Traceback" not in err
    from pxr import Usd

    layer_path = tmp_path / "negative.usda"
    Usd.Stage.Open(str(SAMPLES / "tablecloth.usda")).Export(str(layer_path))
    edited = Usd.Stage.Open(str(layer_path))
    edited.GetPrimAtPath("/World/ClothSettings").GetAttribute("cloth:maxStrain").Set(-0.5)
    edited.Save()
    with pytest.raises(UsdClothError, match="cloth:maxStrain.*must be >= 0"):
        read_stage(str(layer_path))


def test_only_the_stages_own_solver_captures_its_graph_before_the_frames(tmp_path, monkeypatch):
    # Capturing costs ~0.5 ms a launch on the CPU: the finer solvers of refined frames
    # capture theirs when a frame first needs them (the 8x one of a run that never
    # refines that far would cost seconds for nothing).
    from usdcloth.simulate import simulate

    real_prepare = Solver.prepare
    prepared = []

    def recording_prepare(self, capture=True):
        prepared.append((self.substeps, capture))
        real_prepare(self, capture=capture)

    monkeypatch.setattr(Solver, "prepare", recording_prepare)
    scene = read_stage(str(SAMPLES / "cape.usda"))
    base = scene.settings.substeps
    result = simulate(str(SAMPLES / "cape.usda"), str(tmp_path / "out.usdc"), device="cpu",
                      options=ReadOptions(frames=(1, 4), max_strain=1.0))  # 100%: no frame refines
    assert sorted(prepared) == sorted([(base * f, f == 1) for f in REFINE_FACTORS])
    assert "no frame past max strain" in result.refined
