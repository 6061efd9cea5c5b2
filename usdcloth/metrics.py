"""Per-frame accuracy metrics, computed on the solver's device.

Each frame: edge strain (mean, max, 99th percentile; edges under 1 um long are
left out, float32 cannot resolve their strain), bending-angle error
(mean, max, against the rest dihedral angles), penetration (count of free
points closer to a collider than the contact thickness, and the deepest), where
cloths have self-collision the edges that pass through one of their triangles,
kinetic and potential energy, and the RMS XPBD constraint residual
C + alpha~ lambda (NaN where the solver keeps no lambdas for its compliant
constraints: one iteration without ``record_lambdas``). ``MetricsProbe.measure`` launches a handful of reduction
kernels (one captured graph where the solver uses graphs) and reads back one small array.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .model import edge_wings

SLOTS = 10
MIN_MEASURABLE_LENGTH = 1e-6  # [m] shorter edges (duplicate points, needles) are left out of strain figures
# Strain histogram: bin 0 for strain <= 1e-7 (and compression), then 24 bins per
# decade up to 1e3 (kernels.metrics.STRAIN_BINS of them; percentiles good to about 10%).
_LOWEST_LOG10, _BINS_PER_DECADE = -7.0, 24.0
# A GPU reduction's lanes take more than one element each only past this many blocks
# (an H100's 132 SMs hold about 8 blocks of 256 threads each).
_GPU_REDUCTION_BLOCKS = 1024
_MOST_PER_THREAD = 32  # elements a GPU lane at most
# Elements a CPU thread (a one-lane block) takes: Warp runs a CPU launch's threads one
# after another, so only each block's set-up and histogram flush (STRAIN_BINS) count.
_CPU_PER_THREAD = 1024


@dataclass
class FrameMetrics:
    frame: int
    strain_mean: float  # [-]
    strain_max: float  # [-]
    strain_p99: float  # [-], upper edge of the histogram bin
    bend_error_mean: float  # [rad]
    bend_error_max: float  # [rad]
    penetration_count: int  # free points closer to a collider than the contact thickness
    penetration_max: float  # [m]
    kinetic_energy: float  # [J]
    potential_energy: float  # [J], -m g . x summed over moving points
    residual_rms: float  # [m]; NaN where the solver kept no lambdas to measure it with
    substeps: int = 0  # the frame's substeps where a run records them (simulate; more where refined)
    self_crossings: int = 0  # edges of the self-colliding cloths through one of their triangles (0 without)

    @property
    def total_energy(self) -> float:
        return self.kinetic_energy + self.potential_energy

    def as_dict(self) -> dict:
        row = asdict(self)
        row["total_energy"] = self.total_energy
        return row


def percentiles_from_histograms(histograms: np.ndarray, fraction: float) -> np.ndarray:
    """For each row of ``histograms`` ((rows, bins) strain counts), the upper edge of the bin
    holding its ``fraction`` quantile: (rows,) float64, 0 where the quantile is in bin 0 or a
    row is empty (one numpy pass for a run's rows, where a call a row cost ~60 us)."""
    cumulative = np.cumsum(histograms, axis=1)
    # The first bin whose running count reaches fraction x total (searchsorted's left side).
    index = (cumulative < fraction * cumulative[:, -1:]).sum(axis=1)
    return np.where(index == 0, 0.0, 10.0 ** (_LOWEST_LOG10 + index / _BINS_PER_DECADE))


def reduction_shape(count: int, lanes: int) -> tuple[int, int]:
    """(threads, per_thread) of a reduction over ``count`` elements in blocks of ``lanes``
    threads (``kernels.metrics.reduction_element``): one element a thread where
    _GPU_REDUCTION_BLOCKS blocks cover them, at most _MOST_PER_THREAD; a one-lane (CPU)
    block takes _CPU_PER_THREAD."""
    if lanes == 1:
        per_thread = _CPU_PER_THREAD
    else:
        per_thread = min(max(-(-count // (lanes * _GPU_REDUCTION_BLOCKS)), 1), _MOST_PER_THREAD)
    blocks = max(-(-count // (lanes * per_thread)), 1)
    return blocks * lanes, per_thread


class MetricsProbe:
    """Measures a Solver's current state into row ``k`` of device tables (``capacity``
    rows), read back together by ``collect``; allocates everything, loads its kernels
    and, where the solver replays a frame graph, captures its own measurement as one
    graph (on the CPU a record of the samples took 0.13-0.32 ms so, 0.42-0.64 ms as
    launches), at construction. ``cpu_lanes``: a CPU reduction block's threads (1; more
    only where ``warp.config.enable_cpu_blocks`` runs them as lanes, as a test does)."""

    cpu_lanes = 1

    def __init__(self, solver, capacity: int = 1):
        from .kernels import block_reduce
        from .kernels import metrics as k

        wp = solver.wp
        wp.load_module(k, device=solver.device)
        wp.load_module(block_reduce, device=solver.device)
        self.solver = solver
        self.wp = wp
        model, device = solver.model, solver.device
        edges, rest = model.stretch_constraints()
        # Edges shorter than float32 can resolve at cloth scale have no meaningful strain.
        measurable = rest >= MIN_MEASURABLE_LENGTH
        edges, rest = edges[measurable], rest[measurable]
        self.edge_count = len(edges)
        self.edge_points = wp.array(edges.astype(np.int32), dtype=wp.vec2i, device=device)
        self.edge_rest = wp.array(rest.astype(np.float32), dtype=float, device=device)
        self.hinge_count = len(model.hinge_points)
        self.hinge_points = wp.array(model.hinge_points.astype(np.int32), dtype=wp.vec4i, device=device)
        self.hinge_rest = wp.array(model.hinge_rest_angle.astype(np.float32), dtype=float, device=device)
        self.mass = wp.array(model.particle_mass.astype(np.float32), dtype=float, device=device)
        self.capacity = int(capacity)
        self.results_table = wp.zeros((self.capacity, SLOTS), dtype=float, device=device)
        self.histogram_table = wp.zeros((self.capacity, k.STRAIN_BINS), dtype=int, device=device)
        # One measurement accumulates here, then goes to the table row that row_index holds
        # (and these are zeroed for the next).
        self.results = wp.zeros(SLOTS, dtype=float, device=device)
        self.histogram = wp.zeros(k.STRAIN_BINS, dtype=int, device=device)
        self.lanes = k.REDUCTION_LANES if device.is_cuda else self.cpu_lanes
        # Each sum's block partials, a row a slot (block_reduce.sum_block_partials adds them in order).
        counts = [self.edge_count, self.hinge_count, model.particle_count, model.constraint_count]
        blocks = max(reduction_shape(count, self.lanes)[0] // self.lanes for count in counts)
        self.block_partials = wp.zeros((SLOTS, blocks), dtype=float, device=device)
        self.sum_slots = wp.array([k.STRAIN_SUM, k.BEND_SUM, k.KINETIC, k.POTENTIAL, k.RESIDUAL_SQUARED], dtype=int,
                                  device=device)
        self.row_index = wp.zeros(1, dtype=int, device=device)
        self.frames = [None] * self.capacity
        # The residual C + alpha~ lambda needs the lambdas of every compliant run.
        runs = solver.constraint_runs
        self.residual_measurable = all(run.lambda_start >= 0 or run.compliance == 0.0 for run in runs)
        self.run_start = None  # the residual's run table, where it is measured and there are runs
        if self.residual_measurable and runs:
            # One launch for every run's constraints, each finding its run among the starts
            # (the runs follow each other from constraint 0; the constraint count last).
            starts = np.array([run.start for run in runs] + [solver.model.constraint_count])
            assert starts[0] == 0 and np.array_equal(starts[1:], starts[:-1] + [run.count for run in runs])
            self.run_start = wp.array(starts.astype(np.int32), dtype=int, device=device)
            self.run_length_start = wp.array(np.array([run.length_start for run in runs], np.int32), dtype=int,
                                             device=device)
            self.run_lambda_start = wp.array(np.array([run.lambda_start for run in runs], np.int32), dtype=int,
                                             device=device)
            self.run_alpha_tilde = wp.array(np.array([run.compliance / solver.dt ** 2 for run in runs], np.float32),
                                            dtype=float, device=device)
        self._graph = None
        if solver.use_graph:
            with wp.ScopedCapture(device=device) as capture:
                self._launch_measurement()
            self._graph = capture.graph

    def measure(self, frame: int) -> FrameMetrics:
        """Measure now and read the result back (waits for the device)."""
        self.record(0, frame)
        return self.collect()[0]

    def record(self, row: int, frame: int):
        """Queue the measurement of the current state into table row ``row`` (no waiting)."""
        self.frames[row] = frame
        self.row_index.fill_(row)
        if self._graph is not None:
            self.wp.capture_launch(self._graph)
        else:
            self._launch_measurement()

    def _launch_measurement(self):
        """The measurement's launches, into ``results`` and ``histogram``, then into the
        tables' row ``row_index[0]``."""
        from .kernels import block_reduce
        from .kernels import metrics as k

        wp, solver = self.wp, self.solver
        s, m, device = solver.state, solver.device_model, solver.device
        results, histogram, lanes, partials = self.results, self.histogram, self.lanes, self.block_partials

        def reduce(kernel, count: int, inputs: list, outputs: list):
            threads, per_thread = reduction_shape(count, lanes)
            wp.launch(kernel, dim=threads, inputs=inputs + [count, lanes, per_thread], outputs=outputs,
                      device=device, block_dim=lanes)

        if self.edge_count:
            reduce(k.stretch_metrics, self.edge_count,
                   [self.edge_points, self.edge_rest, s.particle_position, _LOWEST_LOG10, _BINS_PER_DECADE],
                   [results, partials, histogram])
        if self.hinge_count:
            reduce(k.bending_metrics, self.hinge_count, [self.hinge_points, self.hinge_rest, s.particle_position],
                   [results, partials])
        n = solver.model.particle_count
        reduce(k.energy_metrics, n, [s.particle_position, s.particle_velocity, self.mass, m.particle_inv_mass,
                                     solver.gravity, 0.5 * solver.dt], [partials])
        # Without every compliant run's lambdas the residual is reported as NaN: launch nothing for it.
        if self.run_start is not None:
            reduce(k.residual_metrics, solver.model.constraint_count,
                   [self.run_start, self.run_length_start, self.run_lambda_start, self.run_alpha_tilde,
                    m.constraint_points, m.constraint_rest_length, m.particle_anchor_distance, s.constraint_lambda,
                    s.particle_position], [partials])
        wp.launch(block_reduce.sum_block_partials, dim=self.sum_slots.shape[0] * lanes,
                  inputs=[partials, self.sum_slots, lanes], outputs=[results], device=device, block_dim=lanes)
        colliders, end_pose = solver.colliders, solver.substeps  # the frame's end pose
        if colliders is not None and colliders.analytic:
            wp.launch(k.analytic_penetration, dim=n,
                      inputs=[s.particle_position, m.particle_inv_mass, m.particle_thickness, colliders.shape,
                              colliders.poses.rotation, colliders.poses.translation, colliders.dimensions,
                              colliders.thickness, colliders.particle_cloth, colliders.analytic_ignored, end_pose],
                      outputs=[results], device=device)
        if colliders is not None and colliders.meshes:
            wp.launch(k.mesh_penetration, dim=n,
                      inputs=[s.particle_position, m.particle_inv_mass, m.particle_thickness, colliders.mesh_id,
                              colliders.mesh_closed, colliders.mesh_poses.rotation, colliders.mesh_poses.translation,
                              colliders.mesh_thickness, colliders.particle_cloth, colliders.mesh_ignored, end_pose],
                      outputs=[results], device=device)
        touching = solver.self_collision
        if touching is not None:
            # The triangles' boxes where they are now (the next pass bounds them again anyway).
            touching.boxes.refit(s.particle_position, s.particle_position, 0.0)
            wp.launch(k.self_crossings, dim=len(touching.edge_wings),
                      inputs=[touching.boxes.id, touching.edge_wings, touching.triangle_points, s.particle_position],
                      outputs=[results], device=device)
        wp.launch(k.store_measurement, dim=max(SLOTS, k.STRAIN_BINS), inputs=[self.row_index],
                  outputs=[results, histogram, self.results_table, self.histogram_table], device=device)

    def collect(self, substeps: int = 0) -> list[FrameMetrics]:
        """Read back every recorded row, in row order (each with ``substeps``, the frames'
        substeps where the caller records them). The rows are worked in columns, in float32
        as the device's figures come (a row at a time cost ~100 us on the CPU machine, 25 ms
        over a 240-frame run)."""
        rows = [row for row, frame in enumerate(self.frames) if frame is not None]
        values = self.results_table.numpy()[rows]
        if self.residual_measurable:
            residual = np.sqrt(values[:, 8] / max(self.solver.model.constraint_count, 1)).tolist()
        else:
            residual = [float("nan")] * len(rows)
        columns = zip(
            (self.frames[row] for row in rows),
            (values[:, 1] / max(self.edge_count, 1)).tolist(),
            np.maximum(values[:, 0], 0.0).tolist(),
            percentiles_from_histograms(self.histogram_table.numpy()[rows], 0.99).tolist(),
            (values[:, 3] / max(self.hinge_count, 1)).tolist(),
            values[:, 2].tolist(),
            np.rint(values[:, 4]).astype(np.int64).tolist(),
            values[:, 5].tolist(), values[:, 6].tolist(), values[:, 7].tolist(), residual)
        from .kernels import metrics as k

        crossings = np.rint(values[:, k.SELF_CROSSINGS]).astype(np.int64).tolist()
        return [FrameMetrics(*row, substeps=substeps, self_crossings=crossed)
                for row, crossed in zip(columns, crossings)]


def count_self_crossings(points: np.ndarray, triangles: np.ndarray) -> int:
    """How many (edge, triangle) pairs of the mesh ``triangles`` over ``points`` [m] ((n, 3))
    share no point and cross, on the CPU: ``kernels.metrics.self_crossings``, the figure a
    MetricsProbe reports for self-colliding cloth, for any positions."""
    from .kernels import metrics as k
    from .self_collision import TriangleBvh
    from .warp_runtime import init_warp

    wp = init_warp()
    triangles = np.ascontiguousarray(triangles, dtype=np.int32).reshape(-1, 3)
    positions = wp.array(np.ascontiguousarray(points, dtype=np.float32), dtype=wp.vec3, device="cpu")
    triangle_points = wp.array(triangles, dtype=wp.vec3i, device="cpu")
    boxes = TriangleBvh(wp, triangle_points, positions, "cpu")
    wings = edge_wings(triangles)
    results = wp.zeros(SLOTS, dtype=float, device="cpu")
    wp.launch(k.self_crossings, dim=len(wings),
              inputs=[boxes.id, wp.array(wings, dtype=wp.vec4i, device="cpu"), triangle_points, positions],
              outputs=[results], device="cpu")
    return int(round(float(results.numpy()[k.SELF_CROSSINGS])))
