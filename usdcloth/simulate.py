"""Orchestration: read the stage, build the model, step the solver, write the cache."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from .errors import UsdClothError
from .metrics import FrameMetrics, MetricsProbe
from .model import build_model
from .reader import ReadOptions, read_stage
from .refine import FrameRefiner, refined_summary
from .scene import Scene, started_inside_warning
from .solver import Solver
from .clip_writer import cache_writer, clips_folder_for, remove_earlier_clips
from .writer import check_output_path, move_into_place, write_beside


@dataclass
class SimulationResult:
    output_path: str
    device: str
    frames: int  # simulated frames (the first frame of the range is the rest pose)
    point_count: int
    cloth_count: int
    seconds: float  # wall time of the stepping and writing loop [s]
    setup_seconds: float = 0.0  # before it: device arrays, kernels loaded (compiled where not cached) [s]
    scene_seconds: float = 0.0  # before that: reading the stage and building the model [s]
    metrics: list[FrameMetrics] = field(default_factory=list)  # one per simulated frame
    warnings: list[str] = field(default_factory=list)
    refined: str | None = None  # with a max-strain target: how many frames ran at more substeps
    writers: int = 1  # cache writer processes (> 1: the frames in value clips, ``clip_writer``)

    @property
    def max_strain(self) -> float:
        """Largest edge stretch over all frames [-]."""
        peak = strain_peak(self.metrics)
        return peak.strain_max if peak is not None else 0.0

    @property
    def max_strain_frame(self) -> int | None:
        """The frame of the largest edge stretch (the first of equals); None without metrics."""
        peak = strain_peak(self.metrics)
        return peak.frame if peak is not None else None

    @property
    def max_penetration(self) -> tuple[int, float]:
        """(most points inside a collider's contact distance in any frame, deepest [m])."""
        return (max((m.penetration_count for m in self.metrics), default=0),
                max((m.penetration_max for m in self.metrics), default=0.0))

    @property
    def most_self_crossings(self) -> tuple[int, int | None]:
        """(most edges of the self-colliding cloths through one of their triangles in any frame,
        the first such frame); (0, None) where none crossed or no cloth has self-collision."""
        worst = max(self.metrics, key=lambda m: m.self_crossings, default=None)
        if worst is None or worst.self_crossings == 0:
            return 0, None
        return worst.self_crossings, worst.frame

    @property
    def ms_per_frame(self) -> float:
        return 1000.0 * self.seconds / max(self.frames, 1)

    def summary(self) -> str:
        p99 = max((m.strain_p99 for m in self.metrics), default=0.0)
        count, depth = self.max_penetration
        inside = f", {count} points inside colliders (max {1000 * depth:.2f} mm)" if count else ""
        crossings, crossed_at = self.most_self_crossings
        if crossings:
            # Whether the last frame is clean too: an artist looks at the end of a shot first.
            left = self.metrics[-1].self_crossings
            inside += (f", {crossings} edge{'s' if crossings != 1 else ''} through the cloth at frame {crossed_at}"
                       f" ({left if left else 'none'} at the end)")
        refined = f"; {self.refined}" if self.refined else ""
        clips = ""
        if self.writers > 1:
            clips = f" (value clips by {self.writers} writers in {clips_folder_for(Path(self.output_path)).name})"
        at = f" at frame {self.max_strain_frame}" if self.metrics else ""
        return (f"simulated {self.frames} frame{'s' if self.frames != 1 else ''} of {self.cloth_count} cloth prim"
                f"{'s' if self.cloth_count != 1 else ''} ({self.point_count} points) on {self.device}: "
                f"{self.ms_per_frame:.1f} ms/frame after {self.scene_seconds:.1f} s reading the scene and "
                f"{self.setup_seconds:.1f} s of setup, "
                f"max strain {100 * self.max_strain:.2f}%{at} "
                f"(p99 {100 * p99:.2f}%){inside}{refined} -> {self.output_path}{clips}")


# Edges stretched this much mean the solver is losing the cloth (a drape tearing and
# sliding off its collider): worth a warning, with what to change.
TEARING_STRAIN = 0.5


def strain_peak(metrics: list[FrameMetrics]) -> FrameMetrics | None:
    """The frame metrics with the largest edge stretch (the first of equals); None for none."""
    return max(metrics, key=lambda m: m.strain_max, default=None)


def tearing_warning(metrics: list[FrameMetrics], scene: Scene, started_inside: tuple[str, ...] = ()) -> str | None:
    """A warning when some frame stretched an edge by more than TEARING_STRAIN, naming
    the first such frame, the cloth prims and what to change: the substeps, or first, where
    cloth started inside the closed meshes ``started_inside`` (their paths), its start; else None."""
    worst = next((m for m in metrics if m.strain_max > TEARING_STRAIN), None)
    if worst is None:
        return None
    peak = strain_peak(metrics)
    prims = ", ".join(cloth.path for cloth in scene.cloths)
    remedy = f"raise cloth:substeps (now {scene.settings.substeps})"
    if started_inside:  # pushed out through the mesh in the first frame: no substeps mend that start
        remedy = (f"it started inside {', '.join(started_inside)} (above): move it out, or read the mesh as a "
                  f"shell, before you {remedy}")
    return (f"{scene.stage.path}: {prims}: edges stretched by {100 * worst.strain_max:.0f}% at frame "
            f"{worst.frame} (most {100 * peak.strain_max:.0f}% at frame {peak.frame}); the solver is "
            f"losing the cloth: {remedy}")


def simulate(input_path: str, output_path: str, *, options: ReadOptions | None = None,
             device: str | None = None, write_velocities: bool = False, progress=None,
             warn=None, metrics_path: str | None = None, writers: int = 1) -> SimulationResult:
    """Simulate the cloth of ``input_path`` over its frame range into ``output_path``.

    ``warn(message)`` is called for each reader warning before stepping starts, after the
    first frame for cloth points that started inside a closed mesh read as a solid (which that
    frame pushed out: ``scene.started_inside_warning``), and at the end if the cloth tore
    (``tearing_warning``); ``progress(0, total)`` once the
    stage is read (building the model and set-up follow: seconds for a large cloth), then
    ``progress(done, total)`` after each frame. With ``metrics_path``, the
    per-frame metrics are written there as JSON too. With a max-strain target
    (``cloth:maxStrain``, ``ReadOptions.max_strain``) a frame past it runs again at
    more substeps (``refine.FrameRefiner``). With ``writers`` > 1 the cache is written by
    that many processes as value clips (``clip_writer``). Raises UsdClothError for a user's mistake;
    no output file is left behind on any failure (both outputs are written in full before
    either is renamed; only a failed rename of the metrics file, right after the cache's,
    would leave the cache alone).
    """
    out = check_output_path(output_path, input_path)
    if metrics_path is not None:
        metrics_out = check_output_path(metrics_path, input_path, suffixes=None, what="the metrics file")
        if metrics_out.resolve() == out.resolve():
            raise UsdClothError("the metrics file would overwrite the output; choose another file",
                                file=metrics_path)
    scene_started = time.perf_counter()
    scene = read_stage(input_path, options)
    for message in scene.warnings if warn is not None else ():
        warn(message)
    if progress is not None:
        progress(0, scene.stage.frames[1] - scene.stage.frames[0])
    model = build_model(scene)
    first, last = scene.stage.frames
    total = last - first
    # Where points let go partway (cloth:releaseTime), a model for each part of the run, the
    # points neither pinned nor attached from the part's first frame on: their colouring,
    # long-range attachments and coarse levels change with them, so the part gets its own solver.
    part_starts = [0] + [frame for frame in scene.release_frames if 0 < frame < total]
    part_models = [model] + [build_model(scene.released_at(frame)) for frame in part_starts[1:]]
    scene_seconds = time.perf_counter() - scene_started  # ~12 s for a 1M-point grid on the CPU machine
    settings = scene.settings
    # The sidecar's residual C + alpha~ lambda needs lambdas the one-iteration solve skips.
    solver_options = dict(iterations=settings.iterations, method=settings.method, device=device,
                          record_lambdas=metrics_path is not None, contact_strain_limit=settings.contact_strain_limit)
    # Device arrays, and kernels compiled where not cached (seconds on a fresh machine):
    # timed apart, so that ms/frame is the frames' own.
    setup_started = time.perf_counter()
    parts = [_RunPart(start, end - start, part_model, scene, settings, solver_options)
             for start, end, part_model in zip(part_starts, part_starts[1:] + [total], part_models)]
    solver = parts[0].solver
    # A failure anywhere below (a blow-up, Ctrl-C) removes the cache's temporary file.
    with cache_writer(scene, model, output_path, writers=writers, write_velocities=write_velocities) as writer:
        if parts[0].refiner is None:
            writer.prepare_for(solver)  # the frames' device pass, where they take one
        setup_seconds = time.perf_counter() - setup_started  # the writer's kernel too, where it has one
        writer.write_frame(0, model.particle_position, model.particle_velocity if write_velocities else None)
        started = time.perf_counter()

        def written(index: int):
            if progress is not None:
                progress(index, total)

        started_inside = []  # the closed meshes cloth started inside, with how many points

        def warn_of_starts_inside():
            # After the first frame, whose first pass pushed them out: cloth a TD put inside
            # a container read as a solid, which inspect would have named.
            started_inside.extend(solver.started_inside())
            for path, count in started_inside:
                message = started_inside_warning(count, path)
                scene.warnings.append(message)
                if warn is not None:
                    warn(message)

        metrics = []
        for before, part in zip([None] + parts, parts):
            if before is not None:  # the state the part before ended in, its points let go
                part.load_state(before.positions(), before.solver.velocities())
            begin = part.start + 1  # the part's first frame in the run, 1 the first simulated
            if part.refiner is not None:
                # Each frame's strain decides whether it runs again, so frames are not pipelined.
                for index in range(begin, begin + part.count):
                    frame_metrics, substeps = part.refiner.step_frame(index - 1, first + index)
                    metrics.append(dataclasses.replace(frame_metrics, substeps=substeps))
                    if index == 1:
                        warn_of_starts_inside()
                    writer.write_frame(index, part.refiner.positions(),
                                       part.solver.velocities() if write_velocities else None)
                    written(index)
            else:
                # Metrics stay on the device until the part's end; velocities copy back with the points.
                def after_step(index: int, part=part, begin=begin):
                    part.probe.record(index - begin, first + index)
                    if index == 1:  # one wait for the device, where a closed mesh is, in the whole run
                        warn_of_starts_inside()

                part.solver.set_frame(part.start)
                writer.write_frames(part.solver, part.count, after_step=after_step, progress=written, first=begin)
                metrics += part.probe.collect(substeps=settings.substeps)
        tearing = tearing_warning(metrics, scene, tuple(path for path, _ in started_inside))
        if tearing is not None:
            scene.warnings.append(tearing)
            if warn is not None:
                warn(tearing)
        # Both files are written before either is renamed into place, so that a failure
        # leaves neither (a metrics file from this run beside an old cache, say).
        staged_metrics = None if metrics_path is None else write_beside(
            metrics_path, lambda temporary: _dump_json(temporary, metrics_document(scene, metrics)), "the metrics")
        try:
            out = writer.commit()
            if writers == 1:
                remove_earlier_clips(out, input_path)  # an earlier clip run's, which OUT no longer names
            if staged_metrics is not None:
                move_into_place(staged_metrics, metrics_out, "the metrics")
        finally:
            if staged_metrics is not None and os.path.exists(staged_metrics):
                os.remove(staged_metrics)
    seconds = time.perf_counter() - started
    return SimulationResult(output_path=str(out), device=str(solver.device), frames=total,
                            point_count=model.particle_count, cloth_count=len(model.cloths), seconds=seconds,
                            setup_seconds=setup_seconds, scene_seconds=scene_seconds,
                            metrics=metrics, warnings=scene.warnings,
                            refined=(refined_summary([part.refiner for part in parts])
                                     if parts[0].refiner is not None else None), writers=writers)


class _RunPart:
    """The frames ``start`` .. ``start`` + ``count`` - 1 of a run (0-based) that one model
    steps (``simulate``: a run whose points let go partway has a part from each letting go):
    its solver, and either its frame refiner (a max-strain target) or its metrics probe,
    prepared, the part's first solver's frame graph captured."""

    def __init__(self, start: int, count: int, model, scene: Scene, settings, solver_options: dict):
        self.start, self.count = start, count
        self.refiner = self.probe = None
        if settings.max_strain > 0:
            self.refiner = FrameRefiner(model, max_strain=settings.max_strain, frame_dt=scene.frame_dt,
                                        substeps=settings.substeps, **solver_options)
            self.solver = self.refiner.solver
        else:
            self.solver = Solver(model, frame_dt=scene.frame_dt, substeps=settings.substeps, **solver_options)
            self.probe = MetricsProbe(self.solver, capacity=count)
        # The finer solvers of refined frames capture their graphs when first needed: the tablecloth
        # sample's 4x one never steps, and its capture alone took ~3 s on the CPU.
        for each in self.refiner.solvers if self.refiner is not None else [self.solver]:
            each.prepare(capture=each is self.solver)

    def positions(self):
        """Positions [m] at the end of the part's last frame stepped, (n, 3) float32 host copy."""
        return self.refiner.positions() if self.refiner is not None else self.solver.positions()

    def load_state(self, positions, velocities):
        """Start the part from ``positions`` [m] and ``velocities`` [m/s] (``Solver.load_state``)."""
        (self.refiner or self.solver).load_state(positions, velocities)


def metrics_document(scene: Scene, metrics: list[FrameMetrics]) -> dict:
    """The per-frame metrics as a JSON-ready dict: the run's settings, the units, a dict a
    frame (``FrameMetrics.as_dict``)."""
    return {
        "stage": scene.stage.path,
        "substeps": scene.settings.substeps,
        "iterations": scene.settings.iterations,
        "contact_strain_limit": scene.settings.contact_strain_limit,
        "max_strain_target": scene.settings.max_strain,
        "solver": scene.settings.method,
        "units": {"strain": "-", "bend_error": "rad", "penetration_max": "m", "energy": "J", "residual_rms": "m"},
        "frames": [m.as_dict() for m in metrics],
    }


def _dump_json(path: str, document: dict):
    """Write ``document`` to ``path`` as indented JSON."""
    with open(path, "w") as stream:
        json.dump(document, stream, indent=1)
