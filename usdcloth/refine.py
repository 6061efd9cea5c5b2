"""Frames run again at more substeps when they stretch the cloth too far
(``cloth:maxStrain``, ``--max-strain``).

Most of a drape's strain comes in a few frames (a landing on a table's rim), so
instead of more substeps for every frame, a frame whose end-of-frame max edge
strain passes the target runs again from its start at 2x, 4x, then 8x the substeps
(REFINE_FACTORS), and the last is kept whatever it gives. Hard frames come in runs (a
gust, a landing, a hop), so a frame starts where the frame before ended: at the factor
it kept if it had to climb to it (or failed at the finest), one factor lower if it
passed at its first attempt. That skips the attempts that would fail and steps down
one factor a frame once the run is over: at a 1% target 23-38% fewer substeps run on
the hanging grid, cape and flag than from 1x each frame (ACCURACY.md). One solver per factor
shares the host model; the collider and attachment poses, sampled at the finest
factor's substep boundaries (``SolverSettings.pose_substeps``), are subsampled for
the others. On the CPU a finer solver steps its first EAGER_FRAMES_BEFORE_CAPTURE
frames launch by launch and captures its frame graph at the frame after those: a
capture costs about three eager frames there (the tablecloth's 80-substep solver: 573
against 180 ms), so a factor that two landing frames need never pays for one. Deciding
needs the frame's strain on the host: one synchronisation a
frame (a run without a target keeps its pipelined readback).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .metrics import FrameMetrics, MetricsProbe
from .model import Model
from .scene import REFINE_FACTORS
from .solver import Solver

# Frames a finer solver steps launch by launch on the CPU before it captures its frame graph:
# a capture costs about three eager frames there (ACCURACY.md), so a factor used at most this
# often never pays for one, and one used more pays at most twice what it would have.
EAGER_FRAMES_BEFORE_CAPTURE = 3


def model_at(model: Model, substeps: int) -> Model:
    """``model`` with its moving poses subsampled from model.pose_substeps to
    ``substeps`` a frame (a divisor of it); static poses and everything else shared."""
    if not model.has_moving_poses or model.pose_substeps is None:
        return dataclasses.replace(model, pose_substeps=substeps)  # nothing to subsample
    stride = model.pose_substeps // substeps
    if stride * substeps != model.pose_substeps:
        raise ValueError(f"{substeps} substeps a frame do not divide the {model.pose_substeps} the poses have")

    def subsampled(item):
        if len(item.rotations) <= 1:
            return item
        return dataclasses.replace(item, rotations=item.rotations[::stride], translations=item.translations[::stride])

    return dataclasses.replace(model, colliders=[subsampled(c) for c in model.colliders],
                               attachment_targets=[subsampled(t) for t in model.attachment_targets],
                               pin_animations=[a.subsampled(stride) for a in model.pin_animations],
                               wind=model.wind[::stride], pose_substeps=substeps)


def solver_at(model: Model, substeps: int, **solver_options) -> Solver:
    """A ``Solver`` of ``model`` at ``substeps`` a frame (a divisor of model.pose_substeps),
    its moving poses subsampled to them (``model_at``)."""
    return Solver(model_at(model, substeps), substeps=substeps, **solver_options)


class FrameRefiner:
    """Steps ``model`` frame by frame at ``substeps``, running a frame again at each of
    REFINE_FACTORS' multiples while its max edge strain passes ``max_strain`` [-],
    starting where the frame before ended (``_first_level``)."""

    def __init__(self, model: Model, *, max_strain: float, frame_dt: float, substeps: int, **solver_options):
        self.max_strain = float(max_strain)
        self.solvers = [solver_at(model, substeps * factor, frame_dt=frame_dt, **solver_options)
                        for factor in REFINE_FACTORS]
        self.probes = [MetricsProbe(solver) for solver in self.solvers]
        self.frames_at = {factor: 0 for factor in REFINE_FACTORS}  # frames kept at each factor
        self._frames_stepped = [0] * len(REFINE_FACTORS)  # attempts each solver has run
        # Where the next frame starts, an index in REFINE_FACTORS: the last frame's kept
        # factor if it climbed to it or failed at the finest, one lower if it passed at once.
        self._first_level = 0
        # The state ``solver`` holds, on the host: the next frame's start and this one's output.
        self._state = (self.solver.positions(), self.solver.velocities())

    @property
    def solver(self) -> Solver:
        """The solver at the stage's substeps: it holds the state between frames."""
        return self.solvers[0]

    def positions(self) -> np.ndarray:
        """Positions [m] at the end of the last frame run, (n, 3) float32 (a host copy)."""
        return self._state[0]

    def load_state(self, positions: np.ndarray, velocities: np.ndarray):
        """Start the next frame from ``positions`` [m] and ``velocities`` [m/s] (as
        ``Solver.velocities`` gives them; another model's of the same points: a run whose
        points let go partway, ``simulate``)."""
        self.solver.load_state(positions, velocities)
        self._state = (self.solver.positions(), self.solver.velocities())

    def step_frame(self, index: int, frame: int) -> tuple[FrameMetrics, int]:
        """Run frame ``index`` (0-based in the run; ``frame`` its time code for the
        metrics) and leave its end state in ``solver`` (and ``positions``). Returns the
        kept attempt's metrics and substeps."""
        start = self._state
        first = self._first_level
        for level in range(first, len(self.solvers)):
            solver, probe = self.solvers[level], self.probes[level]
            if level > 0:
                solver.load_state(*start)
            solver.set_frame(index)
            if self._steps_eagerly(level):
                with solver.launching_eagerly():
                    solver.step_frame()
            else:
                solver.step_frame()
            self._frames_stepped[level] += 1
            metrics = probe.measure(frame)
            passed = metrics.strain_max <= self.max_strain
            if passed:
                break
        self._first_level = max(0, level - 1) if passed and level == first else level
        self.frames_at[REFINE_FACTORS[level]] += 1
        positions = solver.positions()
        if level > 0:
            self.solver.load_state(positions, solver.velocities())
        # The velocities as the base solver holds them (re-based on its dt: the next
        # frame starts from exactly those).
        self._state = (positions, self.solver.velocities())
        return metrics, solver.substeps

    @property
    def substeps_run(self) -> int:
        """Substeps stepped so far, every attempt counted, those not kept included."""
        return sum(count * solver.substeps for count, solver in zip(self._frames_stepped, self.solvers))

    def _steps_eagerly(self, level: int) -> bool:
        """Whether the solver of ``level`` runs its next frame launch by launch: a finer
        one on the CPU, for its first EAGER_FRAMES_BEFORE_CAPTURE frames, while uncaptured."""
        solver = self.solvers[level]
        return (level > 0 and not solver.device.is_cuda and solver.awaits_capture
                and self._frames_stepped[level] < EAGER_FRAMES_BEFORE_CAPTURE)

    def summary(self) -> str:
        """How many frames were kept at each factor and what the attempts cost, e.g. "9
        frames at 2x, 1 frame at 4x the substeps (max strain 5%; 1.40x the substeps run)"."""
        return refined_summary([self])


def refined_summary(refiners: list[FrameRefiner]) -> str:
    """``FrameRefiner.summary`` over the frames of ``refiners`` together (one target and
    substeps; a run whose points let go partway has a refiner for each part)."""
    frames_at = {factor: sum(refiner.frames_at[factor] for refiner in refiners) for factor in REFINE_FACTORS}
    max_strain = refiners[0].max_strain
    refined = [(factor, count) for factor, count in frames_at.items() if factor > 1 and count]
    if not refined:
        return f"no frame past max strain {100 * max_strain:g}%"
    parts = [f"{count} frame{'s' if count != 1 else ''} at {factor}x" for factor, count in refined]
    plain = refiners[0].solver.substeps * sum(frames_at.values())  # what the run costs without a target
    substeps_run = sum(refiner.substeps_run for refiner in refiners)
    return (f"{', '.join(parts)} the substeps (max strain {100 * max_strain:g}%; "
            f"{substeps_run / plain:.2f}x the substeps run)")
