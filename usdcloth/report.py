"""``usdcloth report``: speed against error for a sweep of solver settings.

For each (substeps, iterations) and max-strain target (0: none; else the frames
past it run again at 2x, 4x, then 8x the substeps, ``refine.FrameRefiner``) the scene
runs on the chosen device, timed per frame after a warm-up frame, with its metrics; its
trajectory is compared with a converged reference of the same model (many more substeps)
as RMS and max position error over the run, in metres and as a percentage of the cloth's
size (its rest bounding-box diagonal). The reference is ``reference.ReferenceSolver``
(float64) where the scene has only cloth and pins and solves Gauss-Seidel; with colliders
or attachments (which that mirror lacks) it is the solver itself in float32, colliders,
attachments and contact strain limit as the sweep runs them (~25x faster on the CPU; on
the hanging grid sample the two land 1.5% of its size apart over the run, RMS, as far as
the float64 one lands from itself at half its substeps, 1.3%: the swing amplifies any
difference, round-off or substeps; ACCURACY.md). The stage's own
method and contact strain limit are used throughout, and its poses are sampled at the
reference's substeps, which every swept count divides. Writes report.md, report.json
and, with matplotlib, report.png (the speed-against-error plot with the Pareto front
and the stage's own setting marked).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .metrics import MetricsProbe
from .model import Model, build_model
from .reader import ReadOptions, read_stage
from .reference import REFERENCE_PRECISIONS, ReferenceSolver
from .refine import FrameRefiner, solver_at
from .scene import REFINE_FACTORS, SolverMethod
from .warp_runtime import init_warp, resolve_device

# The reference's substeps by default: this many times the largest count swept, or more
# (default_reference_substeps), never past REFERENCE_SUBSTEPS_MAX_FACTOR times it.
REFERENCE_SUBSTEPS_FACTOR = 16
REFERENCE_SUBSTEPS_MAX_FACTOR = 64


@dataclass
class SettingResult:
    substeps: int
    iterations: int
    ms_per_frame: float
    rms_error_m: float
    max_error_m: float
    rms_error_percent: float
    max_error_percent: float
    strain_max: float
    strain_p99_max: float
    bend_error_max: float
    penetration_max_m: float
    energy_change_percent: float  # (E_end - E_start) / |E_start|
    max_strain_target: float = 0.0  # [-] 0: every frame at ``substeps``
    refined_frames: int = 0  # frames that ran again at more substeps
    substeps_run: float = 0.0  # substeps a frame, every attempt of a refined frame counted (the work)
    strain_end: float = 0.0  # max edge strain at the last frame [-] (what a settling scene keeps)
    pareto: bool = False
    default: bool = False  # the stage's own setting: what ``usdcloth simulate`` runs


def pareto_front(results: list[SettingResult]) -> None:
    """Mark the settings no other setting beats on both time and RMS error."""
    for r in results:
        r.pareto = not any(o is not r and o.ms_per_frame <= r.ms_per_frame and o.rms_error_m <= r.rms_error_m
                           and (o.ms_per_frame < r.ms_per_frame or o.rms_error_m < r.rms_error_m) for o in results)


def substep_counts_run(substeps: list[int], max_strains: list[float]) -> list[int]:
    """Every substep count a frame of the sweep may run at: each of ``substeps``, and its
    REFINE_FACTORS multiples where a max-strain target is swept."""
    factors = REFINE_FACTORS if any(target > 0 for target in max_strains) else (1,)
    return sorted({count * factor for count in substeps for factor in factors})


def default_reference_substeps(substeps: list[int], max_strains: list[float]) -> int:
    """REFERENCE_SUBSTEPS_FACTOR x the largest of ``substeps``, rounded up to a common multiple
    of every count the sweep runs (``substep_counts_run``: poses sampled at the reference's
    substeps then serve them all), unless that passes REFERENCE_SUBSTEPS_MAX_FACTOR x the
    largest (counts with no small common multiple, as 3, 7, 11 and 13): then unrounded."""
    least = REFERENCE_SUBSTEPS_FACTOR * max(substeps)
    multiple = math.lcm(*substep_counts_run(substeps, max_strains))
    rounded = multiple * -(-least // multiple)
    return rounded if rounded <= REFERENCE_SUBSTEPS_MAX_FACTOR * max(substeps) else least


def reference_precision_for(model: Model, method: str, requested: str, path: str) -> str:
    """"float64" or "float32" for ``requested`` (one of REFERENCE_PRECISIONS): "auto" is float64
    where ``ReferenceSolver`` mirrors the model (cloth and pins only, Gauss-Seidel), else float32.
    Raises UsdClothError for float64 where it does not."""
    if requested not in REFERENCE_PRECISIONS:
        raise ValueError(f"reference precision must be one of {', '.join(REFERENCE_PRECISIONS)}, not {requested!r}")
    mirrored = ReferenceSolver.mirrors(model) and method == SolverMethod.GAUSS_SEIDEL
    if requested == "auto":
        return "float64" if mirrored else "float32"
    if requested == "float64" and not mirrored:
        raise UsdClothError("the float64 reference handles cloth and pins only, solved Gauss-Seidel (this stage "
                            "has colliders, attachments, air drag or cloth:solver jacobi): use --reference-precision float32 "
                            "or auto", file=path)
    return requested


def reference_trajectory(model: Model, frame_dt: float, substeps: int, iterations: int, frame_count: int,
                         solver_options: dict, precision: str) -> list[np.ndarray]:
    """The converged reference: positions at the end of each of ``frame_count`` frames [m].
    ``precision`` "float64": ``ReferenceSolver`` on the host (cloth and pins only, Gauss-Seidel);
    "float32": ``Solver`` with ``solver_options`` (the sweep's method, contact strain limit and
    device), colliders and attachments included."""
    if precision == "float64":
        reference = ReferenceSolver(model, frame_dt=frame_dt, substeps=substeps, iterations=iterations)
    else:
        reference = solver_at(model, substeps, frame_dt=frame_dt, iterations=iterations, **solver_options)
    truth = []
    for _ in range(frame_count):
        reference.step_frame()
        truth.append(reference.positions().astype(np.float64))
    return truth


def rms_and_max(distances: list[np.ndarray]) -> tuple[float, float]:
    """RMS and largest of every point's distance in every frame [m]."""
    every = np.concatenate(distances)
    return float(np.sqrt(np.mean(every ** 2))), float(every.max())


def run_report(path: str, substeps: list[int], iterations: list[int], *, device: str | None = None,
               reference_substeps: int | None = None, frames: tuple[int, int] | None = None,
               max_strains: list[float] = (0.0,), reference_precision: str = "auto",
               progress=None) -> tuple[list[SettingResult], dict]:
    """Sweep the settings on the stage at ``path``; returns (results, facts about the run).
    The reference runs at ``reference_substeps`` and, for its own uncertainty, at half of
    them: their RMS and max distance over the run (``reference_half_*`` facts) is what the
    reference itself does not settle (the swing of the hanging grid sample amplifies any
    difference: 1.3% of its size there in float64, 320 against 160 substeps), so errors
    near it tell settings apart no further. Raises UsdClothError where
    ``reference_substeps`` is below a count the sweep runs, and where the stage's colliders
    or attachments move and a swept substep count does not divide it (their poses are
    sampled at it)."""
    reference_substeps = reference_substeps or default_reference_substeps(substeps, max_strains)
    counts_run = substep_counts_run(substeps, max_strains)
    finest_swept = max(counts_run)
    if reference_substeps < finest_swept:
        raise UsdClothError(f"the reference's {reference_substeps} substeps a frame are coarser than the "
                            f"{finest_swept} the sweep runs (a max-strain target's multiples included): pass "
                            f"--reference-substeps {finest_swept} or more, or leave it to its default", file=path)
    scene = read_stage(path, ReadOptions(frames=frames, finest_substeps=reference_substeps))
    first, last = scene.stage.frames
    frame_count = last - first
    if frame_count < 2:  # the first frame compiles and captures, so it is never timed
        raise UsdClothError(f"frames {first}:{last} step {frame_count} frame; the report times every frame after "
                            "the first, so it needs at least 2 (--frames A:B with B >= A + 2)", file=path)
    if scene.release_frames:
        letting_go = next(cloth for cloth in scene.cloths if cloth.release_frame is not None)
        at = first + scene.release_frames[0]
        raise UsdClothError(f"{letting_go.path}: its points let go at frame {at} (cloth:releaseTime), which the "
                            f"report's runs do not follow: pass --frames {first}:{at} for the frames before it",
                            file=path)
    model = build_model(scene)
    if model.has_moving_poses:
        undivided = [count for count in counts_run if reference_substeps % count]
        if undivided:
            raise UsdClothError(f"the colliders, attachments or wind move, and their poses are sampled at the "
                                f"reference's {reference_substeps} substeps a frame, which {', '.join(map(str, undivided))} "
                                "(swept, or a max-strain target's multiples) do not divide: pass "
                                "--reference-substeps a common multiple", file=path)
    settings = scene.settings
    precision = reference_precision_for(model, settings.method, reference_precision, path)
    solver_options = dict(method=settings.method, contact_strain_limit=settings.contact_strain_limit, device=device)
    # Moving poses sampled at an odd count have no half of them to run the reference at.
    runs_half = reference_substeps >= 2 and (reference_substeps % 2 == 0 or not model.has_moving_poses)
    if progress is not None:  # the reference alone can take minutes (the tablecloth's: 2 on the CPU)
        progress(f"reference: {precision}, {reference_substeps} substeps x {max(iterations)} iterations, "
                 f"{frame_count} frames" + (", then at half the substeps" if runs_half else ""))
    started = time.perf_counter()
    truth = reference_trajectory(model, scene.frame_dt, reference_substeps, max(iterations), frame_count,
                                 solver_options, precision)
    reference_seconds = time.perf_counter() - started
    extent = model.particle_position.max(axis=0) - model.particle_position.min(axis=0)
    size = float(np.linalg.norm(extent))
    half_rms = half_max = None
    if runs_half:
        half = reference_trajectory(model, scene.frame_dt, reference_substeps // 2, max(iterations), frame_count,
                                    solver_options, precision)
        half_rms, half_max = (100 * value / size for value in
                              rms_and_max([np.linalg.norm(a - b, axis=1) for a, b in zip(half, truth)]))
        if progress is not None:
            progress(f"reference: {reference_seconds:.1f} s; at half its substeps {half_rms:.3f}% RMS of size "
                     "from it")
    stage_setting = (settings.substeps, settings.iterations, settings.max_strain)
    results = []
    for s in substeps:
        for i in iterations:
            for target in max_strains:
                results.append(_run_setting(model, scene.frame_dt, s, i, target, solver_options, truth, size))
                r = results[-1]
                # cloth:maxStrain is a float attribute: 0.1 there is 0.1 to float32's round-off only.
                r.default = (s, i) == stage_setting[:2] and math.isclose(target, stage_setting[2], rel_tol=1e-6)
                if progress is not None:
                    refined = f", target {100 * target:g}% ({r.refined_frames} frames refined)" if target else ""
                    progress(f"{s} x {i}{refined}: {r.ms_per_frame:.2f} ms/frame, RMS error "
                             f"{r.rms_error_percent:.3f}% of size")
    pareto_front(results)
    facts = {"stage": str(path), "frames": frame_count, "points": model.particle_count,
             "device": str(init_warp().get_device(resolve_device(device))), "cloth_size_m": size,
             "reference_substeps": reference_substeps, "reference_iterations": max(iterations),
             "reference_precision": precision, "reference_seconds": reference_seconds,
             "reference_half_rms_percent": half_rms, "reference_half_max_percent": half_max,
             "stage_setting": {"substeps": settings.substeps, "iterations": settings.iterations,
                               "max_strain": settings.max_strain},
             "colliders": len(model.colliders)}
    return results, facts


def _run_setting(model, frame_dt: float, substeps: int, iterations: int, target: float, solver_options: dict,
                 truth, size: float) -> SettingResult:
    """One row of the report: ``model`` run at substeps x iterations (refined past ``target``)
    with ``solver_options`` against the reference trajectory ``truth`` (positions a frame),
    cloth size ``size`` [m]."""
    refiner = None
    if target > 0:
        refiner = FrameRefiner(model, max_strain=target, frame_dt=frame_dt, substeps=substeps,
                               iterations=iterations, **solver_options)
        solver = refiner.solver
        for each in refiner.solvers:  # captured here, not inside the first frame each refines
            each.prepare()
    else:
        solver = solver_at(model, substeps, frame_dt=frame_dt, iterations=iterations, **solver_options)
    probe = MetricsProbe(solver)
    start_energy = probe.measure(0).total_energy
    errors, metrics, seconds = [], [], 0.0
    for frame in range(len(truth)):
        solver.wp.synchronize_device(solver.device)
        tic = time.perf_counter()
        if refiner is not None:
            metrics.append(refiner.step_frame(frame, frame + 1)[0])
        else:
            solver.step_frame()
        solver.wp.synchronize_device(solver.device)
        if frame > 0:  # the first frame compiles and captures
            seconds += time.perf_counter() - tic
        errors.append(np.linalg.norm(solver.positions() - truth[frame], axis=1))
        if refiner is None:
            metrics.append(probe.measure(frame + 1))
    rms, worst = rms_and_max(errors)
    frame_count = len(truth)
    return SettingResult(
        substeps=substeps, iterations=iterations, ms_per_frame=1000 * seconds / max(frame_count - 1, 1),
        rms_error_m=rms, max_error_m=worst, rms_error_percent=100 * rms / size,
        max_error_percent=100 * worst / size, strain_max=max(m.strain_max for m in metrics),
        strain_p99_max=max(m.strain_p99 for m in metrics), bend_error_max=max(m.bend_error_max for m in metrics),
        penetration_max_m=max(m.penetration_max for m in metrics),
        energy_change_percent=100 * (metrics[-1].total_energy - start_energy) / max(abs(start_energy), 1e-30),
        max_strain_target=target, refined_frames=frame_count - refiner.frames_at[1] if refiner else 0,
        substeps_run=refiner.substeps_run / frame_count if refiner else float(substeps),
        strain_end=metrics[-1].strain_max)


def setting_label(r: SettingResult) -> str:
    """ "10 x 1", or "10 x 1, max 3% (2 refined, 1.08x the substeps)" with a max-strain
    target (the substeps run a frame, every attempt counted, over ``substeps``)."""
    label = f"{r.substeps} x {r.iterations}"
    if r.max_strain_target > 0:
        label += (f", max {100 * r.max_strain_target:g}% ({r.refined_frames} refined, "
                  f"{r.substeps_run / r.substeps:.2f}x the substeps)")
    return label


def reference_check(facts: dict) -> str:
    """The sentence on the reference's own uncertainty (run_report's half-substeps run), or ""."""
    if facts.get("reference_half_rms_percent") is None:
        return ""
    return (f" The reference at half its substeps is {facts['reference_half_rms_percent']:.3f}% RMS "
            f"({facts['reference_half_max_percent']:.3f}% max) of the size from it: errors near that are the "
            "reference's own.")


def markdown_table(results: list[SettingResult], facts: dict) -> str:
    lines = [
        f"Stage `{facts['stage']}`: {facts['points']} points, {facts['frames']} frames, device {facts['device']}; "
        f"reference: {facts['reference_precision']}, {facts['reference_substeps']} substeps x {facts['reference_iterations']} iterations; "
        f"cloth size {facts['cloth_size_m']:.3g} m.{reference_check(facts)}",
        "",
        "| substeps x iterations | ms/frame | RMS error (% size) | max error (% size) | max strain | p99 strain "
        "| max strain, last frame | max bend error (deg) | deepest inside a contact thickness (mm) | energy change | |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in sorted(results, key=lambda r: r.ms_per_frame):
        marks = ", ".join(m for m, on in (("Pareto", r.pareto), ("the stage's", r.default)) if on)
        lines.append(f"| {setting_label(r)} | {r.ms_per_frame:.2f} | {r.rms_error_percent:.3f} | "
                     f"{r.max_error_percent:.3f} | {100 * r.strain_max:.2f}% | {100 * r.strain_p99_max:.2f}% | "
                     f"{100 * r.strain_end:.2f}% | {np.degrees(r.bend_error_max):.1f} | {1000 * r.penetration_max_m:.2f} | "
                     f"{r.energy_change_percent:+.2f}% | {marks} |")
    return "\n".join(lines) + "\n"


def plot(results: list[SettingResult], facts: dict, path: Path) -> bool:
    """Speed against error (log-log), Pareto front joined, default ringed. False without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    figure, axes = plt.subplots(figsize=(7, 5))
    for r in results:
        axes.scatter(r.ms_per_frame, r.rms_error_percent, color="tab:blue" if r.pareto else "tab:gray", zorder=3)
        axes.annotate(setting_label(r).replace(" ", ""), (r.ms_per_frame, r.rms_error_percent),
                      textcoords="offset points", xytext=(4, 4), fontsize=8)
        if r.default:
            axes.scatter(r.ms_per_frame, r.rms_error_percent, s=160, facecolors="none", edgecolors="tab:red",
                         zorder=4, label="the stage's setting")
    front = sorted((r for r in results if r.pareto), key=lambda r: r.ms_per_frame)
    axes.plot([r.ms_per_frame for r in front], [r.rms_error_percent for r in front], color="tab:blue",
              label="Pareto front")
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel(f"ms per frame ({facts['device']})")
    axes.set_ylabel("RMS position error over the run (% of cloth size)")
    axes.set_title(f"{Path(facts['stage']).name}: substeps x iterations, {facts['points']} points")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return True


def write_report(results: list[SettingResult], facts: dict, folder: str) -> list[Path]:
    """Write report.md, report.json and report.png (if matplotlib is installed) into ``folder``."""
    out = Path(folder)
    written = [out / "report.md", out / "report.json"]
    try:
        out.mkdir(parents=True, exist_ok=True)
        written[0].write_text(markdown_table(results, facts))
        written[1].write_text(json.dumps({"facts": facts, "settings": [asdict(r) for r in results]}, indent=1))
        if plot(results, facts, out / "report.png"):
            written.append(out / "report.png")
    except OSError as error:  # a full disk, or a folder the checks before the sweep could not foresee
        raise UsdClothError(f"cannot write the report: {error.strerror or error}", file=folder) from None
    return written
