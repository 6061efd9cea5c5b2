"""Point layout on the hanging grid: x, y, z in one array and the inverse mass in another
(the solver's layout) against x, y, z, w packed in one 16-byte float4 a point, each with
and without skipping the stores of a constraint that moves nothing (a slack long-range
attachment: Delta lambda = 0).

Every variant runs the frame the solver runs on a grid with no colliders (prediction, a
launch a colour, velocity update; 1 iteration, so no lambdas), from the same math (the
solver's own prediction and velocity kernels for the two arrays; ``damped_velocity``,
``corrected_pair``, ``anchored_rest_from_distances``),
so its positions must equal the solver's bit for bit; the script checks that and
reports the largest difference. On CUDA each variant's frame is one CUDA graph, timed
with CUDA events over ``--frames`` frames (best of ``--repeats``), beside the solver's own
graph ("solver") in the same process, as ratios against it.

    python benchmarks/layout_points.py --sizes 64,256,1024 --device cuda --json layout.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import warp as wp

from usdcloth.bench import build_scene
from usdcloth.kernels.constraints import anchored_rest_from_distances, corrected_pair
from usdcloth.kernels import integrate
from usdcloth.kernels.integrate import damped_velocity
from usdcloth.model import build_model
from usdcloth.solver import Solver

VARIANTS = ("separate", "separate-skip", "packed", "packed-skip")


@wp.func
def xyz(point: wp.vec4):
    """The position of a packed (x, y, z, w) point [m]."""
    return wp.vec3(point[0], point[1], point[2])


@wp.func
def pack(x: wp.vec3, w: float):
    """(x, y, z) [m] and inverse mass w [1/kg] as one float4."""
    return wp.vec4(x[0], x[1], x[2], w)


@wp.kernel
def predict_packed(velocity: wp.array(dtype=wp.vec3), damping: wp.array(dtype=float), gravity: wp.vec3, dt: float,
                   points: wp.array(dtype=wp.vec4), predicted: wp.array(dtype=wp.vec3)):
    """The solver's prediction (``integrate.predict_point`` without colliders) on packed
    points (w the inverse mass)."""
    tid = wp.tid()
    p = points[tid]
    x = xyz(p)
    if p[3] == 0.0:
        predicted[tid] = x
        return
    v = damped_velocity(velocity[tid], gravity, damping[tid], dt)
    velocity[tid] = v
    x = x + v * dt
    predicted[tid] = x
    points[tid] = pack(x, p[3])


@wp.func
def project_separate(ij: wp.vec2i, signed_rest: float, alpha_tilde: float, skip_unmoved: int,
                     inv_mass: wp.array(dtype=float), position: wp.array(dtype=wp.vec3)):
    """``corrected_pair`` on points ij; pins never written, nor anything when dl = 0 and ``skip_unmoved``."""
    wi = inv_mass[ij[0]]
    wj = inv_mass[ij[1]]
    xi, xj, dl = corrected_pair(position[ij[0]], position[ij[1]], wi, wj, signed_rest, alpha_tilde, 0.0)
    if skip_unmoved != 0 and dl == 0.0:
        return
    if wi > 0.0:
        position[ij[0]] = xi
    if wj > 0.0:
        position[ij[1]] = xj


@wp.func
def project_packed(ij: wp.vec2i, signed_rest: float, alpha_tilde: float, skip_unmoved: int,
                   points: wp.array(dtype=wp.vec4)):
    """``project_separate`` on packed points."""
    pi = points[ij[0]]
    pj = points[ij[1]]
    xi, xj, dl = corrected_pair(xyz(pi), xyz(pj), pi[3], pj[3], signed_rest, alpha_tilde, 0.0)
    if skip_unmoved != 0 and dl == 0.0:
        return
    if pi[3] > 0.0:
        points[ij[0]] = pack(xi, pi[3])
    if pj[3] > 0.0:
        points[ij[1]] = pack(xj, pj[3])


@wp.kernel
def colour_separate(start: int, length_start: int, alpha_tilde: float, skip_unmoved: int,
                    constraint_points: wp.array(dtype=wp.vec2i), rest_length: wp.array(dtype=float),
                    inv_mass: wp.array(dtype=float), position: wp.array(dtype=wp.vec3)):
    """One colour with stored signed lengths."""
    tid = wp.tid()
    project_separate(constraint_points[start + tid], rest_length[length_start + tid], alpha_tilde, skip_unmoved,
                     inv_mass, position)


@wp.kernel
def anchored_separate(start: int, skip_unmoved: int, constraint_points: wp.array(dtype=wp.vec2i),
                      anchor_distance: wp.array(dtype=float), inv_mass: wp.array(dtype=float),
                      position: wp.array(dtype=wp.vec3)):
    """One colour of attachments up the tree to an anchor."""
    ij = constraint_points[start + wp.tid()]
    rest = anchored_rest_from_distances(anchor_distance[ij[0]], anchor_distance[ij[1]])
    project_separate(ij, rest, 0.0, skip_unmoved, inv_mass, position)


@wp.kernel
def colour_packed(start: int, length_start: int, alpha_tilde: float, skip_unmoved: int,
                  constraint_points: wp.array(dtype=wp.vec2i), rest_length: wp.array(dtype=float),
                  points: wp.array(dtype=wp.vec4)):
    """``colour_separate`` on packed points."""
    tid = wp.tid()
    project_packed(constraint_points[start + tid], rest_length[length_start + tid], alpha_tilde, skip_unmoved, points)


@wp.kernel
def anchored_packed(start: int, skip_unmoved: int, constraint_points: wp.array(dtype=wp.vec2i),
                    anchor_distance: wp.array(dtype=float), points: wp.array(dtype=wp.vec4)):
    """``anchored_separate`` on packed points."""
    ij = constraint_points[start + wp.tid()]
    rest = anchored_rest_from_distances(anchor_distance[ij[0]], anchor_distance[ij[1]])
    project_packed(ij, rest, 0.0, skip_unmoved, points)


@wp.kernel
def velocities_packed(points: wp.array(dtype=wp.vec4), predicted: wp.array(dtype=wp.vec3), inv_dt: float,
                      velocity: wp.array(dtype=wp.vec3)):
    """The solver's velocity update (``integrate.update_point_velocity``) on packed points."""
    tid = wp.tid()
    velocity[tid] = velocity[tid] + (xyz(points[tid]) - predicted[tid]) * inv_dt


class LayoutFrame:
    """The solver's frame on ``solver``'s model and runs, in one of VARIANTS."""

    def __init__(self, solver: Solver, variant: str):
        self.solver, self.variant = solver, variant
        self.packed = variant.startswith("packed")
        self.skip = int(variant.endswith("skip"))
        m, s, device = solver.device_model, solver.state, solver.device
        n = solver.model.particle_count
        self.velocity = wp.clone(s.particle_velocity)
        self.predicted = wp.zeros(n, dtype=wp.vec3, device=device)
        self.no_previous = wp.zeros(0, dtype=wp.vec3, device=device)  # no colliders: nothing to remember
        x = s.particle_position.numpy()
        w = m.particle_inv_mass.numpy()
        if self.packed:
            self.points = wp.array(np.concatenate([x, w[:, None]], axis=1).astype(np.float32), dtype=wp.vec4,
                                   device=device)
        else:
            self.position = wp.clone(s.particle_position)
        self.graph = None

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.solver.device, block_dim=self.solver.block_dim)

    def _frame(self):
        solver, m = self.solver, self.solver.device_model
        n, dt = solver.model.particle_count, solver.dt
        inv_dt2 = 1.0 / (dt * dt)
        for _ in range(solver.substeps):
            if self.packed:
                self._launch(predict_packed, n, [self.velocity, m.particle_damping, solver.gravity, dt, self.points,
                                                 self.predicted])
            else:  # the solver's own kernel
                self._launch(integrate.predict_positions, n, [self.velocity, m.particle_inv_mass, m.particle_damping,
                                                              solver.gravity, dt, self.position, self.no_previous,
                                                              self.predicted])
            for run in solver.constraint_runs:
                if run.length_start < 0:
                    inputs = [run.start, self.skip, m.constraint_points, m.particle_anchor_distance]
                    kernel = anchored_packed if self.packed else anchored_separate
                else:
                    inputs = [run.start, run.length_start, run.compliance * inv_dt2, self.skip, m.constraint_points,
                              m.constraint_rest_length]
                    kernel = colour_packed if self.packed else colour_separate
                points = [self.points] if self.packed else [m.particle_inv_mass, self.position]
                self._launch(kernel, run.count, inputs + points)
            if self.packed:
                self._launch(velocities_packed, n, [self.points, self.predicted, 1.0 / dt, self.velocity])
            else:
                self._launch(integrate.update_velocities, n, [self.position, self.predicted, 1.0 / dt, self.velocity])

    def step_frame(self):
        """One frame; on CUDA the first call captures it as a graph and every call replays it."""
        device = self.solver.device
        if not device.is_cuda:
            self._frame()
            return
        if self.graph is None:
            for module in (sys.modules[__name__], integrate):
                wp.load_module(module, device=device, block_dim=self.solver.block_dim)
            with wp.ScopedCapture(device=device) as capture:
                self._frame()
            self.graph = capture.graph
        wp.capture_launch(self.graph)

    def positions(self) -> np.ndarray:
        """Positions [m], (n, 3)."""
        return self.points.numpy()[:, :3] if self.packed else self.position.numpy()


def time_frames(step, device, frames: int, repeats: int) -> float:
    """Best ms/frame of ``repeats`` runs of ``frames`` calls of ``step`` (CUDA events on
    CUDA, wall time on the CPU)."""
    best = float("inf")
    for _ in range(repeats):
        if device.is_cuda:
            start, end = wp.Event(device, enable_timing=True), wp.Event(device, enable_timing=True)
            wp.record_event(start)
            for _ in range(frames):
                step()
            wp.record_event(end)
            wp.synchronize_device(device)
            elapsed = wp.get_event_elapsed_time(start, end)
        else:
            tic = time.perf_counter()
            for _ in range(frames):
                step()
            elapsed = 1000.0 * (time.perf_counter() - tic)
        best = min(best, elapsed / frames)
    return best


def measure(size: int, device: str, frames: int, repeats: int, block_dim: int) -> dict:
    """Every variant against the solver on the hanging grid of size^2 points at 10 x 1."""
    scene = build_scene("hanging", size, 0, 10, 1)
    model = build_model(scene)
    solver = Solver(model, frame_dt=scene.frame_dt, substeps=10, iterations=1, device=device, one_block=False,
                    fuse_small_runs=False,
                    block_dim=block_dim)
    if any(run.lambda_start >= 0 for run in solver.constraint_runs):
        raise SystemExit("layout_points.py: the variants keep no lambdas (1 iteration); the solver kept some")
    frames_run = [LayoutFrame(solver, variant) for variant in VARIANTS]
    row = {"size": size, "points": model.particle_count, "constraints": model.constraint_count,
           "launches_per_substep": len(solver.constraint_runs) + 2, "device": solver.device.name}
    # Two frames each (compiles, captures), then the same number of frames for all before comparing.
    for step in [solver.step_frame] + [f.step_frame for f in frames_run]:
        for _ in range(2):
            step()
    row["solver_ms"] = time_frames(solver.step_frame, solver.device, frames, repeats)
    for variant, layout in zip(VARIANTS, frames_run):
        row[f"{variant}_ms"] = time_frames(layout.step_frame, solver.device, frames, repeats)
    reference = solver.positions()
    for variant, layout in zip(VARIANTS, frames_run):
        row[f"{variant}_max_dx"] = float(np.abs(layout.positions() - reference).max())
        row[f"{variant}_speedup"] = row["solver_ms"] / row[f"{variant}_ms"]
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="32,64")
    parser.add_argument("--device", default=None)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--block-dim", type=int, default=256)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    wp.init()
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        row = measure(size, args.device, args.frames, args.repeats, args.block_dim)
        rows.append(row)
        print(f"{size}^2: solver {row['solver_ms']:.3f} ms/frame; "
              + ", ".join(f"{v} {row[v + '_ms']:.3f} ({row[v + '_speedup']:.2f}x, max |dx| {row[v + '_max_dx']:.1e})"
                          for v in VARIANTS), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    bad = [r for r in rows for v in VARIANTS if r[f"{v}_max_dx"] != 0.0]
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
