"""Orchestration: read the stage, build the model, step the solver, write the cache."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import UsdClothError
from .metrics import max_stretch
from .model import Model, build_model
from .reader import ReadOptions, read_stage
from .scene import Scene
from .solver import Solver
from .writer import CacheWriter, check_output_path


@dataclass
class SimulationResult:
    output_path: str
    device: str
    frames: int  # simulated frames (the first frame of the range is the rest pose)
    point_count: int
    cloth_count: int
    seconds: float  # wall time of the stepping and writing loop [s]
    max_strain: float  # largest edge stretch over all frames [-]
    max_strain_per_frame: list[float] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ms_per_frame(self) -> float:
        return 1000.0 * self.seconds / max(self.frames, 1)

    def summary(self) -> str:
        return (f"simulated {self.frames} frames of {self.cloth_count} cloth prim"
                f"{'s' if self.cloth_count != 1 else ''} ({self.point_count} points) on {self.device}: "
                f"{self.ms_per_frame:.1f} ms/frame, max strain {100 * self.max_strain:.2f}% -> {self.output_path}")


def _check_finite(positions: np.ndarray, model: Model, scene: Scene, frame: int):
    bad = ~np.isfinite(positions).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        prim = next(c.path for c in model.cloths if c.start <= first < c.start + c.count)
        raise UsdClothError(f"simulation blew up at frame {frame} (NaN or infinite points); "
                            "try more substeps or larger compliance", file=scene.stage.path, prim=prim)


def simulate(input_path: str, output_path: str, *, options: ReadOptions | None = None,
             device: str | None = None, write_velocities: bool = False, progress=None,
             warn=None) -> SimulationResult:
    """Simulate the cloth of ``input_path`` over its frame range into ``output_path``.

    ``warn(message)`` is called for each reader warning before stepping starts,
    ``progress(done, total)`` after each frame. Raises UsdClothError for a
    user's mistake; no output file is left behind on any failure.
    """
    check_output_path(output_path, input_path)
    scene = read_stage(input_path, options)
    for message in scene.warnings if warn is not None else ():
        warn(message)
    model = build_model(scene)
    settings = scene.settings
    solver = Solver(model, frame_dt=scene.frame_dt, substeps=settings.substeps, iterations=settings.iterations,
                    method=settings.method, device=device)
    writer = CacheWriter(scene, model, output_path, write_velocities=write_velocities)
    edges, rest = model.stretch_constraints()
    first, last = scene.stage.frames
    total = last - first
    writer.write_frame(0, model.particle_position, model.particle_velocity if write_velocities else None)
    strains = []
    started = time.perf_counter()
    for index in range(1, total + 1):
        solver.step_frame()
        positions = solver.positions()
        _check_finite(positions, model, scene, first + index)
        strains.append(max_stretch(positions, edges, rest))
        writer.write_frame(index, positions, solver.velocities() if write_velocities else None)
        if progress is not None:
            progress(index, total)
    out = writer.commit()
    seconds = time.perf_counter() - started
    return SimulationResult(output_path=str(out), device=str(solver.device), frames=total,
                            point_count=model.particle_count, cloth_count=len(model.cloths), seconds=seconds,
                            max_strain=max(strains, default=0.0), max_strain_per_frame=strains,
                            warnings=scene.warnings)
