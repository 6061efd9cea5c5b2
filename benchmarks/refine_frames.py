"""Prototype: refine only the hard frames. Each frame runs at the stage's substeps; when its
end-of-frame max edge strain passes ``--max-strain``, the frame runs again from the same
start at 2x, then 4x the substeps (the last is kept whatever it gives). Prints, per
threshold, the max strain over the run, the substeps a frame on average (as a multiple of
the stage's) and the wall ms/frame, beside the plain run (threshold 100%).

    python benchmarks/refine_frames.py --samples tablecloth,rock,hanging_grid --max-strain 1,0.1,0.05

A frame's start moves between solvers as positions and end-of-substep velocities: the
solvers hold velocities at half steps, v(-dt/2) = v_end - g dt / 2 for free points, so
they are re-based on the target's dt. Each solver reads its collider and attachment poses
at its own substep boundaries, which the reader samples for one substep count only, so
stages with animated colliders or attachments are refused here (the cape sample);
a solver feature would sample the poses at the finest count and share them.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.solver import Solver

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
FACTORS = (1, 2, 4)


def move_frame_start(source: Solver, target: Solver):
    """Positions [m] and velocities [m/s] of ``source`` into ``target``, the half-step
    velocities re-based on target's dt."""
    velocity = source.velocities()
    free = (target.model.particle_inv_mass > 0)[:, None]
    half_step = np.where(free, velocity - 0.5 * target.dt * target.model.gravity.astype(np.float32), 0.0)
    target.state.particle_position.assign(source.positions())
    target.state.particle_velocity.assign(half_step.astype(np.float32))


def refined_run(sample: str, max_strain: float, device: str = "cpu") -> dict:
    """The sample's frames, each refined (FACTORS) while its max strain passes ``max_strain``."""
    scene = read_stage(str(SAMPLES / f"{sample}.usda"))
    if any(c.animated or c.deforming for c in scene.colliders) or any(len(c.attached_points) for c in scene.cloths):
        raise SystemExit(f"refine_frames.py: {sample} has animated colliders or attachments (see the docstring)")
    model, settings = build_model(scene), scene.settings

    def solver(factor: int) -> Solver:
        return Solver(model, frame_dt=scene.frame_dt, substeps=settings.substeps * factor,
                      iterations=settings.iterations, device=device, contact_strain_limit=settings.contact_strain_limit)

    solvers = [solver(f) for f in FACTORS]
    probes = [MetricsProbe(s) for s in solvers]
    frame_start = solver(1)
    frames = scene.stage.frames[1] - scene.stage.frames[0]
    worst, substeps, refined = 0.0, 0, [0] * len(FACTORS)
    started = time.perf_counter()
    for frame in range(frames):
        move_frame_start(solvers[0], frame_start)
        for level, current in enumerate(solvers):
            if level > 0:
                move_frame_start(frame_start, current)
            current._frame_index = frame  # the colliders' (static) frame
            current.step_frame()
            substeps += current.substeps
            strain = probes[level].measure(frame).strain_max
            if strain <= max_strain or level == len(solvers) - 1:
                break
        refined[level] += 1
        if level > 0:
            move_frame_start(current, solvers[0])
        worst = max(worst, strain)
    return {"sample": sample, "max_strain_target": max_strain, "strain_max": worst,
            "substeps_factor": substeps / frames / settings.substeps,
            "ms_per_frame": 1000.0 * (time.perf_counter() - started) / frames,
            "frames_at": dict(zip((f"{f}x" for f in FACTORS), refined))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", default="tablecloth,rock,hanging_grid")
    parser.add_argument("--max-strain", default="1,0.1,0.05", help="thresholds (fractions: 0.05 is 5%%)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    rows = []
    for sample in args.samples.split(","):
        for threshold in (float(t) for t in args.max_strain.split(",")):
            row = refined_run(sample, threshold, args.device)
            rows.append(row)
            print(f"{sample}: max strain target {100 * threshold:g}%: max strain {100 * row['strain_max']:.2f}%, "
                  f"{row['substeps_factor']:.2f}x the substeps, {row['ms_per_frame']:.1f} ms/frame, "
                  f"frames at 1x/2x/4x: {'/'.join(str(n) for n in row['frames_at'].values())}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
