"""``usdcloth report``: speed against error for a sweep of solver settings.

For each (substeps, iterations) and max-strain target (0: none; else the frames
past it run again at 2x, 4x, then 8x the substeps, ``refine.FrameRefiner``) the scene
runs on the chosen device, timed per frame after a warm-up frame, with its metrics; its trajectory is compared
with a converged reference of the same model (``reference.ReferenceSolver``:
float64, many more substeps) as RMS and max position error over the run, in
metres and as a percentage of the cloth's size (its rest bounding-box
diagonal). Writes report.md, report.json and, with matplotlib, report.png (the
speed-against-error plot with the Pareto front and the default marked).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .metrics import MetricsProbe
from .model import build_model
from .reader import ReadOptions, read_stage
from .reference import ReferenceSolver
from .refine import FrameRefiner
from .scene import SolverSettings
from .solver import Solver
from .warp_runtime import init_warp, resolve_device

DEFAULT = (SolverSettings.substeps, SolverSettings.iterations)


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
    default: bool = False


def pareto_front(results: list[SettingResult]) -> None:
    """Mark the settings no other setting beats on both time and RMS error."""
    for r in results:
        r.pareto = not any(o is not r and o.ms_per_frame <= r.ms_per_frame and o.rms_error_m <= r.rms_error_m
                           and (o.ms_per_frame < r.ms_per_frame or o.rms_error_m < r.rms_error_m) for o in results)


def run_report(path: str, substeps: list[int], iterations: list[int], *, device: str | None = None,
               reference_substeps: int | None = None, frames: tuple[int, int] | None = None,
               max_strains: list[float] = (0.0,), progress=None) -> tuple[list[SettingResult], dict]:
    """Sweep the settings on the stage at ``path``; returns (results, facts about the run)."""
    scene = read_stage(path, ReadOptions(frames=frames))
    if scene.colliders:
        raise UsdClothError("report needs a scene without colliders: the float64 reference does not collide yet",
                            file=path)
    model = build_model(scene)
    if len(model.attachment_point) or len(model.surface_attachment_point):
        raise UsdClothError("report needs a scene without attachments (the float64 reference has none)", file=path)
    frame_count = scene.stage.frames[1] - scene.stage.frames[0]
    reference_substeps = reference_substeps or 16 * max(substeps)
    started = time.perf_counter()
    reference = ReferenceSolver(model, frame_dt=scene.frame_dt, substeps=reference_substeps,
                                iterations=max(iterations))
    truth = []
    for _ in range(frame_count):
        reference.step_frame()
        truth.append(reference.positions())
    reference_seconds = time.perf_counter() - started
    extent = model.particle_position.max(axis=0) - model.particle_position.min(axis=0)
    size = float(np.linalg.norm(extent))
    results = []
    for s in substeps:
        for i in iterations:
            for target in max_strains:
                results.append(_run_setting(model, scene.frame_dt, s, i, target, device, truth, size))
                r = results[-1]
                if progress is not None:
                    refined = f", target {100 * target:g}% ({r.refined_frames} frames refined)" if target else ""
                    progress(f"{s} x {i}{refined}: {r.ms_per_frame:.2f} ms/frame, RMS error "
                             f"{r.rms_error_percent:.3f}% of size")
    pareto_front(results)
    facts = {"stage": str(path), "frames": frame_count, "points": model.particle_count,
             "device": str(init_warp().get_device(resolve_device(device))), "cloth_size_m": size,
             "reference_substeps": reference_substeps,
             "reference_iterations": max(iterations), "reference_seconds": reference_seconds}
    return results, facts


def _run_setting(model, frame_dt: float, substeps: int, iterations: int, target: float, device, truth,
                 size: float) -> SettingResult:
    """One row of the report: ``model`` run at substeps x iterations (refined past ``target``)
    against the reference trajectory ``truth`` (positions a frame), cloth size ``size`` [m]."""
    refiner = None
    if target > 0:
        refiner = FrameRefiner(model, max_strain=target, frame_dt=frame_dt, substeps=substeps,
                               iterations=iterations, device=device)
        solver = refiner.solver
        for each in refiner.solvers:  # captured here, not inside the first frame each refines
            each.prepare()
    else:
        solver = Solver(model, frame_dt=frame_dt, substeps=substeps, iterations=iterations, device=device)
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
    errors = np.concatenate(errors)
    rms, worst = float(np.sqrt(np.mean(errors ** 2))), float(errors.max())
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
        strain_end=metrics[-1].strain_max,
        default=(substeps, iterations) == DEFAULT and target == 0)


def setting_label(r: SettingResult) -> str:
    """ "10 x 1", or "10 x 1, max 3% (2 refined, 1.08x the substeps)" with a max-strain
    target (the substeps run a frame, every attempt counted, over ``substeps``)."""
    label = f"{r.substeps} x {r.iterations}"
    if r.max_strain_target > 0:
        label += (f", max {100 * r.max_strain_target:g}% ({r.refined_frames} refined, "
                  f"{r.substeps_run / r.substeps:.2f}x the substeps)")
    return label


def markdown_table(results: list[SettingResult], facts: dict) -> str:
    lines = [
        f"Stage `{facts['stage']}`: {facts['points']} points, {facts['frames']} frames, device {facts['device']}; "
        f"reference: float64, {facts['reference_substeps']} substeps x {facts['reference_iterations']} iterations; "
        f"cloth size {facts['cloth_size_m']:.3g} m.",
        "",
        "| substeps x iterations | ms/frame | RMS error (% size) | max error (% size) | max strain | p99 strain "
        "| max strain, last frame | max bend error (deg) | energy change | |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in sorted(results, key=lambda r: r.ms_per_frame):
        marks = ", ".join(m for m, on in (("Pareto", r.pareto), ("default", r.default)) if on)
        lines.append(f"| {setting_label(r)} | {r.ms_per_frame:.2f} | {r.rms_error_percent:.3f} | "
                     f"{r.max_error_percent:.3f} | {100 * r.strain_max:.2f}% | {100 * r.strain_p99_max:.2f}% | "
                     f"{100 * r.strain_end:.2f}% | {np.degrees(r.bend_error_max):.1f} | {r.energy_change_percent:+.2f}% | {marks} |")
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
                         zorder=4, label="default")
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
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "report.md", out / "report.json"]
    written[0].write_text(markdown_table(results, facts))
    written[1].write_text(json.dumps({"facts": facts, "settings": [asdict(r) for r in results]}, indent=1))
    if plot(results, facts, out / "report.png"):
        written.append(out / "report.png")
    return written
