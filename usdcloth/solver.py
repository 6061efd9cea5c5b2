"""XPBD solver: the static ``Model`` on a Warp device, the per-step ``State``,
and the substep loop (predict, coloured constraint passes, collisions,
velocities). Nothing is allocated inside a step; on CUDA one frame is captured
as a CUDA graph and replayed.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from .colliders import DeviceColliders, PinTable, PoseTable
from .launch_plan import DEFAULT_BLOCK_DIM, ConstraintRun, launch_plan, prolongation_points, solver_runs
from .model import STITCH, STRETCH, Model, is_unilateral
from .scene import SolverMethod, contact_strain_limit_runs
from .warp_runtime import init_warp, resolve_device


@dataclass
class DeviceModel:
    """The Model's arrays on a Warp device (read-only during a run)."""

    particle_inv_mass: object
    particle_damping: object
    particle_thickness: object | None  # [m]; with colliders or self-collision only
    particle_friction: object | None  # with colliders or self-collision only
    constraint_points: object
    constraint_rest_length: object  # [m], as ConstraintRun.length_start says; -L for unilateral ones
    particle_anchor_distance: object  # [m] path length to the anchor; empty without long-range attachments
    constraint_compliance: object | None  # [m/N] per constraint: Jacobi only (Gauss-Seidel has one per colour)


@dataclass
class State:
    """Per-step data: positions and (half-step) velocities, plus solver scratch."""

    particle_position: object
    particle_velocity: object
    particle_previous: object  # positions at the substep's start (for contacts; empty without)
    particle_predicted: object  # positions after prediction, before constraints
    constraint_lambda: object  # of compliant constraints iterated or measured only (see ConstraintRun)


class Solver:
    """Steps a Model frame by frame.

    ``frame_dt`` [s] is split into ``substeps`` substeps of ``iterations``
    constraint passes each. ``method`` is gaussSeidel (coloured passes) or
    jacobi (atomic accumulation and averaging). ``record_lambdas`` keeps the compliant
    constraints' lambdas even at one iteration, where the solve does not need them, for
    the residual metric (C + alpha~ lambda). ``one_block`` runs each Gauss-Seidel substep
    as one launch of one thread block (``kernels.one_block``: same positions, no launch a
    colour); None picks it on CUDA where ``one_block_suits`` the model (small colours,
    whose launches cost more than their work). ``contact_strain_limit`` (with colliders)
    follows each substep's collisions with a pass over the stretch colours as limits
    (an edge is only shortened) and the collisions again without friction, for stretch
    that static friction would hold (cloth:contactStrainLimit). ``fuse_small_runs``
    runs each stretch of consecutive small runs (``small_run_groups``: a drape's coarsest
    levels) as one launch of one block on the points they touch (same positions); None
    picks it on CUDA where a substep is not one block already. ``tile_mesh_runs`` solves
    the mesh's stretch and bending colours in tiles of neighbouring points (``tiles``: one
    launch for the constraints inside a tile, then the colours' own launches for the rest;
    the same sweep in another order, so not the same positions); off unless asked.
    ``prolong_coarse_levels`` (Gauss-Seidel) carries each coarse level of free cloth down to
    the finer points after its colours (``model.Prolongation``); off, only the levels'
    representatives move (the measurements before it).
    """

    def __init__(self, model: Model, *, frame_dt: float, substeps: int = 10, iterations: int = 1,
                 method: str = SolverMethod.GAUSS_SEIDEL, device: str | None = None, use_graph: bool = True,
                 block_dim: int = DEFAULT_BLOCK_DIM, record_lambdas: bool = False, one_block: bool | None = None,
                 contact_strain_limit: bool = False, fuse_small_runs: bool | None = None,
                 tile_mesh_runs: bool | None = False, prolong_coarse_levels: bool = True):
        wp = init_warp()
        self.wp = wp
        self.model = model
        self.device = wp.get_device(resolve_device(device))
        self.substeps = int(substeps)
        self.iterations = int(iterations)
        self.method = method
        self.dt = frame_dt / self.substeps
        self.gravity = wp.vec3(*model.gravity.astype(np.float32))
        self.constraint_runs, self.lambda_count, self._stored_lengths = solver_runs(
            model, method, lambdas=record_lambdas or self.iterations > 1)
        self.has_anchored = any(run.length_start < 0 for run in self.constraint_runs)
        plan = launch_plan(model, self.constraint_runs, method, self.device.is_cuda, one_block, fuse_small_runs,
                           tile_mesh_runs, prolong_coarse_levels)
        self.one_block, self.small_run_groups, self.tiles = plan.one_block, plan.groups, plan.tiles
        # Level l of model.prolongation goes before run prolong_before[l].
        self.prolong_before = plan.prolong_before
        self._plan = plan
        self.launch_runs = plan.runs  # constraint_runs, the tiled ones cut down to their boundary constraints
        # Where each launched run starts among the launched constraints packed one run after
        # another (RunTable.packed_start; a fused group's arrays hold them so), and their total.
        self._packed_starts = np.concatenate([[0], np.cumsum([run.count for run in self.launch_runs])]).astype(np.int32)
        self._constraint_points = plan.constraint_points  # in the device's storage order
        if self.tiles is not None:  # the tiled runs' constraints reordered inside each run
            self._stored_lengths = self.tiles.order[self._stored_lengths]
        if model.has_moving_poses and model.pose_substeps not in (None, self.substeps):
            raise ValueError(f"the model's poses were sampled at {model.pose_substeps} substeps a frame, not "
                             f"{self.substeps}: read the stage with the solver's substeps (or use refine.py's models)")
        self.has_colliders = len(model.colliders) > 0
        self.has_self_collision = len(model.self_collision_triangles) > 0
        self.has_contacts = self.has_colliders or self.has_self_collision  # a pass needs each substep's start
        self.contact_strain_limit = contact_strain_limit_runs(contact_strain_limit, method, self.has_colliders)
        self.has_attachments = len(model.attachment_point) > 0
        self.has_surface_attachments = len(model.surface_attachment_point) > 0
        self.has_animated_pins = len(model.animated_pin_point) > 0
        # Kinematic points moved onto their place between the prediction and the constraints.
        self._follows = self.has_attachments or self.has_surface_attachments or self.has_animated_pins
        self.has_air = model.has_air  # a drag pass before each prediction (kernels.air)
        self._graph = None
        self._prepared = False  # prepare() has loaded the kernel modules
        self.use_graph = use_graph
        # A graph a substep, replayed after the substep's deforming-mesh refit (CPU; _allocate).
        self.use_substep_graphs = False
        self._substep_graphs = None
        self.block_dim = int(block_dim)  # threads per block of every step launch (CUDA)
        # A substep's velocity update and the next one's prediction in one launch (``_fuses_next_prediction``;
        # off: two, as before the thirty-ninth session; the same positions either way). Set before the first step.
        self.fuse_velocities_and_prediction = True
        self.stage_clock = None  # set by the benchmark: times each stage of a substep
        self._allocate()

    # ---- set-up (allocates; never called from a step) ------------------------
    def _allocate(self):
        wp, model, device = self.wp, self.model, self.device

        def array(values, dtype):
            return wp.array(np.ascontiguousarray(values), dtype=dtype, device=device)

        # Signed: -L for unilateral constraints (constraints.py), in ConstraintRun.length_start order.
        stored_lengths = ((np.where(is_unilateral(model.constraint_kind), -1.0, 1.0) * model.constraint_rest_length)
                          [self._stored_lengths].astype(np.float32))
        self.device_model = DeviceModel(
            particle_inv_mass=array(model.particle_inv_mass.astype(np.float32), float),
            particle_damping=array(model.particle_damping.astype(np.float32), float),
            particle_thickness=(array(model.particle_thickness.astype(np.float32), float)
                                if self.has_contacts else None),
            particle_friction=(array(model.particle_friction.astype(np.float32), float)
                               if self.has_contacts else None),
            constraint_points=array(self._constraint_points.astype(np.int32).reshape(-1, 2), wp.vec2i),
            constraint_rest_length=array(stored_lengths, float),
            particle_anchor_distance=array(model.particle_anchor_distance.astype(np.float32)
                                           if self.has_anchored else np.zeros(0, dtype=np.float32), float),
            constraint_compliance=(array(model.constraint_compliance.astype(np.float32), float)
                                   if self.method == SolverMethod.JACOBI else None),
        )
        n = model.particle_count
        # Kinematic points that move onto a pin's animation or a target every substep (the others stand still).
        self._followed = np.zeros(n, dtype=bool)
        for points in (model.attachment_point, model.surface_attachment_point, model.animated_pin_point):
            self._followed[points] = True
        self.state = State(
            particle_position=array(model.particle_position.astype(np.float32), wp.vec3),
            particle_velocity=array(self._half_step_velocities(model.particle_velocity), wp.vec3),
            particle_previous=wp.zeros(n if self.has_contacts else 0, dtype=wp.vec3, device=device),
            particle_predicted=wp.zeros(n, dtype=wp.vec3, device=device),
            constraint_lambda=wp.zeros(self.lambda_count, dtype=float, device=device),
        )
        if self.method == SolverMethod.JACOBI:
            from .kernels import fixed_point

            self.particle_delta = wp.zeros(n, dtype=fixed_point.vec3l, device=device)
            # A point's summed correction in steps of 2^-40 of the longest rest length or finer.
            self.delta_scale = fixed_point.scale_for(float(model.constraint_rest_length.max(initial=0.0)))
            counts = np.bincount(model.constraint_points.reshape(-1), minlength=n).astype(np.float32)
            self.particle_constraint_count = array(np.maximum(counts, 1.0), float)
        self.colliders = DeviceColliders(wp, model, self.substeps, device, self.dt * self.substeps,
                                         self.block_dim, keep_contact_faces=self.contact_strain_limit
                                         ) if self.has_colliders else None
        if self.contact_strain_limit:
            # The stretch runs once more, as limits (solve_colour_as_limits: their own lengths, no copy).
            kind = model.constraint_kind if self.tiles is None else model.constraint_kind[self.tiles.order]
            self.stretch_limit_runs = [run for run in self.constraint_runs
                                       if run.length_start >= 0 and kind[run.start] in (STRETCH, STITCH)]
        self.self_collision = None
        if self.has_self_collision:
            from .self_collision import DeviceSelfCollision

            self.self_collision = DeviceSelfCollision(wp, model, device, self.block_dim)
        if self.colliders is not None and self.colliders.has_deforming and not self.device.is_cuda:
            # Warp's CPU graph does not record a mesh's BVH refit; a CUDA graph captures its
            # kernels (benchmarks/deforming_graph.py, H100: the eager launches' positions bit
            # for bit, 2.4-2.9x faster a frame). On the CPU each substep after its refit is a
            # graph of its own instead (the wave sample: 126-130 -> 54-59 ms a frame).
            self.use_substep_graphs, self.use_graph = self.use_graph, False
        if self.has_attachments:
            self.attachment_point = array(model.attachment_point, int)
            self.attachment_local = array(model.attachment_local.astype(np.float32), wp.vec3)
            self.attachment_target = array(model.attachment_target, int)
            self.attachment_poses = PoseTable(wp, model.attachment_targets, self.substeps, device)
        if self.has_surface_attachments:
            self._bind_surface_attachments(array)
        if self.has_animated_pins:
            self.animated_pin_point = array(model.animated_pin_point, int)
            self.animated_pins = PinTable(wp, model.pin_animations, self.substeps, device)
        if self.has_air:
            self._allocate_air(array)
        if self.one_block or self.small_run_groups or self.tiles is not None:
            self._allocate_run_table(array)
        if self.tiles is not None:
            self._allocate_tiles(array)
        # The prolongation levels each fused group runs itself (LaunchPlan).
        self._group_levels = {begin: self._plan.levels_inside(begin, end) for begin, end in self.small_run_groups}
        self._allocate_prolongation(array)
        self._small_run_group_launches = self._allocate_small_run_groups(array, stored_lengths)
        self._frame_index = 0
        # Two pinned host buffers: a frame's positions copy back while the host writes the one before.
        self._host_positions = [wp.empty(n, dtype=wp.vec3, device="cpu", pinned=self.device.is_cuda)
                                for _ in range(2)]
        self._readback_events = [None, None]
        self._readback_slot = 0
        self._host_velocities = None  # the same for velocities, made when first read back

    def _half_step_velocities(self, velocities: np.ndarray) -> np.ndarray:
        """End-of-substep ``velocities`` [m/s], (n, 3), as the half-step velocities the
        solver holds, float32: v(-dt/2) = v - g dt / 2 for free points (free fall is then
        exact), as given for pinned and attached ones that follow an animation or target (their
        motion, which each substep sets anew: ``attachments.held_motion``), 0 for those that
        stand still; g at the velocities' own precision (a model's float64, or
        ``velocities``' float32, whose g dt / 2 this undoes)."""
        free = (self.model.particle_inv_mass > 0)[:, None]
        gravity = self.model.gravity.astype(velocities.dtype)
        held = np.where(self._followed[:, None], velocities, 0.0)
        return np.where(free, velocities - 0.5 * self.dt * gravity, held).astype(np.float32)

    def _allocate_air(self, array):
        """The air's tables (``kernels.air``): each point's faces as their other two corners, its
        patch (``air.air_patches``) and the patches' points in chunks (``air.patch_chunks``), the
        scratch of area vectors [m^2], chunk sums and patch normals each substep writes, the points'
        (cloth:drag, cloth:lift) and the wind table with its eddies (``air.WindTable``)."""
        from .air import WindTable, air_patches, patch_chunks, point_face_rings

        wp, model, n = self.wp, self.model, self.model.particle_count
        face_start, face_others = point_face_rings(model.air_triangles, n)
        self.point_face_start = array(face_start, int)
        self.point_faces = array(face_others, wp.vec2i)
        patch = air_patches(model.particle_position, model.air_triangles, model.point_cloths())
        self.particle_patch = array(patch, int)
        chunks = patch_chunks(patch)
        self.patch_points = array(chunks.points, int)
        self.chunk_start = array(chunks.chunk_start, int)
        self.patch_chunk_start = array(chunks.patch_chunk_start, int)
        self.chunk_area = wp.zeros(len(chunks.chunk_start) - 1, dtype=wp.vec3, device=self.device)
        self.patch_normal = wp.zeros(len(chunks.patch_chunk_start) - 1, dtype=wp.vec3, device=self.device)
        self.particle_area = wp.zeros(n, dtype=wp.vec3, device=self.device)
        self.particle_air = array(model.particle_air.astype(np.float32), wp.vec2)
        self.wind = WindTable(wp, model.wind, self.substeps, self.device, self.dt, model.turbulence)

    def _allocate_run_table(self, array):
        """The constraint runs as a ``one_block.RunTable`` for the one-block kernels
        (alpha~ = compliance / dt^2 [1/kg])."""
        from .kernels import one_block

        runs = self.launch_runs
        ends = np.array([run.start + run.count for run in self.constraint_runs])  # a cut-down run ends its colour too
        table = one_block.RunTable()
        table.start = array([run.start for run in runs], int)
        table.count = array([run.count for run in runs], int)
        table.packed_start = array(self._packed_starts[:-1], int)
        table.length_start = array([run.length_start for run in runs], int)
        table.lambda_start = array([run.lambda_start for run in runs], int)
        table.alpha_tilde = array([run.compliance / (self.dt * self.dt) for run in runs], float)
        table.ends_colour = array(np.isin(ends, self.model.colour_offsets).astype(np.int32), int)
        self.run_table = table
        # CUDA: one full block; the CPU runs a block as one thread, which then does everything in order.
        self.one_block_threads = one_block.THREADS if self.device.is_cuda else 1

    def _allocate_tiles(self, array):
        """The ``TilePlan``'s arrays on the device (``solve_runs_in_tiles``)."""
        from .kernels import one_block

        tiles = self.tiles
        self._tile_arrays = {
            "slice_first": array(tiles.slice_first.reshape(-1).astype(np.int32), int),
            "slice_count": array(tiles.slice_count.reshape(-1).astype(np.int32), int),
            "tile_point_offsets": array(tiles.tile_point_offsets.astype(np.int32), int),
            "tile_points": array(tiles.tile_points.astype(np.int32), int),
            "point_place": array(tiles.point_place, int),
        }
        # CUDA: a block a tile; the CPU runs each tile as one thread, in order.
        self.tile_threads = one_block.TILE_THREADS if self.device.is_cuda else 1

    def _allocate_prolongation(self, array):
        """The prolongation levels launched on their own, or run by one block a substep, as a
        ``kernels.prolongation.ProlongationTable`` (an empty one without), and the positions
        where a pass began."""
        self._own_levels = self._plan.own_levels()
        # Where each own level's targets start in the table (host side, for the launches).
        self.prolongation_table, self._own_level_start = self._prolongation_table(array, self._own_levels)
        # Where a pass began: at one iteration a substep, the predicted positions, which the
        # solver keeps anyway (attachments move only attached points after the prediction, and
        # a cloth with those has no levels to carry down); else a copy at each pass's start.
        # One block writes its own (it may hold attached points of another cloth).
        self._copies_pass_start = self._plan.copies_pass_start(self.iterations)
        self._pass_start_position = (self.state.particle_predicted if self.prolong_before and not self._copies_pass_start
                                     else self.wp.zeros(self.model.particle_count if self.prolong_before else 0,
                                                        dtype=self.wp.vec3, device=self.device))
        self._no_block_points = self.wp.zeros(0, dtype=int, device=self.device)

    def _prolongation_table(self, array, levels: list[int], block_point: np.ndarray | None = None):
        """A ``ProlongationTable`` of the model's prolongation ``levels`` (in order), their
        targets and corners as places in ``block_point`` where given, and where each level's
        targets start in it (levels + 1 ints)."""
        from .kernels.prolongation import ProlongationTable

        p = self.model.prolongation
        before, level_start, points, corner_start, corners, weights = [], [0], [], [np.zeros(1, np.int64)], [], []
        for level in levels:
            first, end = int(p.level_start[level]), int(p.level_start[level + 1])
            lo, hi = int(p.corner_start[first]), int(p.corner_start[end])
            before.append(self.prolong_before[level])
            level_start.append(level_start[-1] + end - first)
            corner_start.append(p.corner_start[first + 1:end + 1] - lo + corner_start[-1][-1])
            points.append(p.point[first:end])
            corners.append(p.corner[lo:hi])
            weights.append(p.weight[lo:hi])
        points = np.concatenate(points) if levels else np.zeros(0, np.int64)
        corners = np.concatenate(corners) if levels else np.zeros(0, np.int64)
        if block_point is not None:
            points, corners = np.searchsorted(block_point, points), np.searchsorted(block_point, corners)
        table = ProlongationTable()
        for name, values in (("before_run", before), ("level_start", level_start if levels else []),
                             ("point", points), ("corner_start", np.concatenate(corner_start) if levels else []),
                             ("corner", corners)):
            setattr(table, name, array(np.asarray(values, dtype=np.int32), int))
        table.weight = array((np.concatenate(weights) if levels else np.zeros(0)).astype(np.float32), float)
        return table, level_start

    def _allocate_small_run_groups(self, array, stored_lengths: np.ndarray):
        """For each of ``small_run_groups``, by its first run: its end run, its first
        constraint, its constraints' points as places in its point list, their signed
        lengths (from ``stored_lengths``; 0 for attachments to anchors, whose limits come
        from anchor distances), the point list (global indices) and the prolongation levels
        that go inside it (``LaunchPlan``), as a ProlongationTable of places in the list."""
        launches = {}
        for begin, end in self.small_run_groups:
            runs = self.launch_runs[begin:end]
            first = int(self._packed_starts[begin])  # the group's first constraint, packed
            points = np.concatenate([self._constraint_points[run.start:run.start + run.count] for run in runs])
            levels = self._group_levels[begin]
            block_point = np.unique(np.concatenate([points.reshape(-1)] + [
                prolongation_points(self.model.prolongation, level) for level in levels]))
            local = np.searchsorted(block_point, points).astype(np.int32)
            lengths = np.concatenate([stored_lengths[run.length_start:run.length_start + run.count]
                                      if run.length_start >= 0 else np.zeros(run.count, np.float32) for run in runs])
            launches[begin] = (end, first, array(local, self.wp.vec2i), array(lengths.astype(np.float32), float),
                               array(block_point.astype(np.int32), int),
                               self._prolongation_table(array, levels, block_point)[0])
        return launches

    def _bind_surface_attachments(self, array):
        from .kernels import attachments

        wp, c, model = self.wp, self.colliders, self.model
        count = len(model.surface_attachment_point)
        self.surface_point = array(model.surface_attachment_point, int)
        self.surface_slot = array(model.surface_attachment_mesh, int)
        self.binding_face = wp.zeros(count, dtype=int, device=self.device)
        self.binding_uv = wp.zeros(count, dtype=wp.vec2, device=self.device)
        self.binding_offset = wp.zeros(count, dtype=float, device=self.device)
        wp.launch(attachments.bind_to_surfaces, dim=count,
                  inputs=[self.surface_point, self.surface_slot, c.mesh_id, c.mesh_poses.rotation,
                          c.mesh_poses.translation, self.state.particle_position],
                  outputs=[self.binding_face, self.binding_uv, self.binding_offset], device=self.device)

    # ---- the substep ---------------------------------------------------------
    def _stage(self, name: str):
        """A context that times stage ``name`` when a benchmark set a stage clock."""
        return self.stage_clock(name) if self.stage_clock is not None else contextlib.nullcontext()

    def _solve_constraints(self, inv_dt2: float):
        m, s = self.device_model, self.state
        if self.method == SolverMethod.JACOBI:
            from .kernels import jacobi

            self._launch(jacobi.accumulate_distance, self.model.constraint_count,
                         [m.constraint_points, m.constraint_rest_length, m.constraint_compliance,
                          m.particle_inv_mass, self.particle_constraint_count,
                          s.particle_position, inv_dt2, self.delta_scale],
                         [s.constraint_lambda, self.particle_delta])
            self._launch(jacobi.apply_delta, self.model.particle_count, [self.particle_delta, self.delta_scale],
                         [s.particle_position])
            return
        if self._copies_pass_start:
            self.wp.copy(self._pass_start_position, s.particle_position)
        level = 0  # the next prolongation level
        k = 0
        while k < len(self.launch_runs):
            level = self._prolong_levels_before(k, level)
            if self.tiles is not None and k == self.tiles.run_begin:
                self._solve_tiles()
            if k in self._small_run_group_launches:
                k = self._solve_small_runs_in_one_block(k)
                continue
            self._launch(*self.constraint_launch(self.launch_runs[k], inv_dt2))
            k += 1
        self._prolong_levels_before(len(self.launch_runs), level)

    def _prolong_levels_before(self, run: int, level: int) -> int:
        """Launch the prolongation levels of their own (``_own_levels``) from place ``level`` in
        that list on that go before ``run``; returns the next place."""
        from .kernels import prolongation

        levels, starts = self._own_levels, self._own_level_start
        while level < len(levels) and self.prolong_before[levels[level]] <= run:
            first, count = starts[level], starts[level + 1] - starts[level]
            if count:
                self._launch(prolongation.prolong_level, count,
                             [first, self.prolongation_table, self._pass_start_position],
                             [self.state.particle_position])
            level += 1
        return level

    def _solve_tiles(self):
        """The tiled runs' interior constraints: one launch, one block a tile."""
        from .kernels import one_block

        m, s, t = self.device_model, self.state, self._tile_arrays
        tiles = self.tiles
        self.wp.launch(one_block.solve_runs_in_tiles, dim=tiles.tile_count * self.tile_threads,
                       inputs=[self.tile_threads, tiles.run_begin, tiles.run_end - tiles.run_begin, self.run_table,
                               t["slice_first"], t["slice_count"], t["tile_point_offsets"], t["tile_points"],
                               t["point_place"], m.constraint_points, m.constraint_rest_length,
                               m.particle_inv_mass],
                       outputs=[s.constraint_lambda, s.particle_position], device=self.device,
                       block_dim=self.tile_threads)

    def _solve_small_runs_in_one_block(self, begin: int) -> int:
        """The small run group starting at run ``begin`` as one launch of one block; returns its end run."""
        from .kernels import one_block

        m, s = self.device_model, self.state
        end, first, local, lengths, block_point, levels = self._small_run_group_launches[begin]
        self.wp.launch(one_block.solve_small_runs_in_one_block, dim=self.one_block_threads,
                       inputs=[self.one_block_threads, begin, end, self.run_table, first, local, lengths, block_point,
                               m.particle_anchor_distance, m.particle_inv_mass, levels, self._pass_start_position],
                       outputs=[s.constraint_lambda, s.particle_position], device=self.device,
                       block_dim=self.one_block_threads)
        return end

    def constraint_launch(self, run: ConstraintRun, inv_dt2: float):
        """(kernel, threads, inputs, outputs) of one Gauss-Seidel run's launch at
        1 / dt^2 = ``inv_dt2`` [1/s^2]: attachments to anchors, lambda-free, or with lambdas."""
        from .kernels import constraints

        m, s = self.device_model, self.state
        if run.length_start < 0:
            return (constraints.solve_anchored_colour, run.count,
                    [run.start, m.constraint_points, m.particle_anchor_distance, m.particle_inv_mass],
                    [s.particle_position])
        if run.lambda_start < 0:
            return (constraints.solve_colour, run.count,
                    [run.start, run.length_start, run.compliance * inv_dt2, m.constraint_points,
                     m.constraint_rest_length, m.particle_inv_mass],
                    [s.particle_position])
        return (constraints.solve_compliant_colour, run.count,
                [run.start, run.length_start, run.lambda_start, run.compliance * inv_dt2,
                 m.constraint_points, m.constraint_rest_length, m.particle_inv_mass],
                [s.constraint_lambda, s.particle_position])

    def _launch(self, kernel, dim: int, inputs, outputs):
        self.wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=self.device, block_dim=self.block_dim)

    def _predict(self, substep: int, predicted: bool = False):
        """Prediction (but where the substep before ``predicted`` it, in its velocity update's
        launch: ``_fuses_next_prediction``), after the air's drag where a cloth feels it
        (``_drag_in_air``), then the attached points moved onto their targets' poses."""
        from .kernels import attachments, integrate

        m, s = self.device_model, self.state
        if not predicted:
            self._drag_in_air(substep)
            self._launch(integrate.predict_positions, self.model.particle_count,
                         [s.particle_velocity, m.particle_inv_mass, m.particle_damping, self.gravity, self.dt],
                         [s.particle_position, s.particle_previous, s.particle_predicted])
        if self.has_attachments:
            self._launch(attachments.follow_targets, len(self.model.attachment_point),
                         [self.attachment_point, self.attachment_local, self.attachment_target,
                          self.attachment_poses.rotation, self.attachment_poses.translation, substep + 1],
                         [s.particle_position, s.particle_velocity])
        if self.has_surface_attachments:
            c = self.colliders
            self._launch(attachments.follow_surfaces, len(self.model.surface_attachment_point),
                         [self.surface_point, self.surface_slot, c.mesh_id, self.binding_face, self.binding_uv,
                          self.binding_offset, c.mesh_poses.rotation, c.mesh_poses.translation, substep + 1],
                         [s.particle_position, s.particle_velocity])
        if self.has_animated_pins:
            self._launch(attachments.follow_animation, len(self.model.animated_pin_point),
                         [self.animated_pin_point, self.animated_pins.positions, substep + 1],
                         [s.particle_position, s.particle_velocity])

    def _drag_in_air(self, substep: int):
        """The air's drag and lift on the velocities before the prediction (``kernels.air``), where a
        cloth feels them."""
        if not self.has_air:
            return
        from .kernels import air

        s, n = self.state, self.model.particle_count
        self._launch(air.area_vectors, n, [self.point_face_start, self.point_faces, s.particle_position],
                     [self.particle_area])
        self._launch(air.chunk_areas, self.chunk_area.shape[0], [self.chunk_start, self.patch_points,
                                                                  self.particle_area], [self.chunk_area])
        self._launch(air.patch_normals, self.patch_normal.shape[0], [self.patch_chunk_start, self.chunk_area],
                     [self.patch_normal])
        self._launch(air.drag_in_air, n,
                     [self.point_face_start, self.point_faces, self.particle_patch, self.patch_normal,
                      self.particle_area, self.particle_air, self.device_model.particle_inv_mass,
                      s.particle_position, self.wind.values, self.wind.eddies, *self.wind.eddy_arguments, substep,
                      self.gravity, self.dt], [s.particle_velocity])

    def _project(self):
        """``iterations`` passes of the distance constraints."""
        s = self.state
        if self.lambda_count:
            s.constraint_lambda.zero_()
        for _ in range(self.iterations):
            self._solve_constraints(1.0 / (self.dt * self.dt))

    def _solve_substep_in_one_block(self, predict: bool, update_velocities: bool):
        """Prediction (``predict``), the constraint passes and the velocity update
        (``update_velocities``) of a substep in one launch of one block."""
        from .kernels import one_block

        m, s = self.device_model, self.state
        self.wp.launch(one_block.solve_substep_in_one_block, dim=self.one_block_threads,
                       inputs=[self.one_block_threads, int(predict), int(update_velocities), self.iterations,
                               self.gravity, self.dt, 1.0 / self.dt, self.run_table, m.constraint_points,
                               m.constraint_rest_length, m.particle_anchor_distance, m.particle_inv_mass,
                               m.particle_damping, self.prolongation_table, self._no_block_points],
                       outputs=[s.constraint_lambda, s.particle_velocity, s.particle_position, s.particle_previous,
                                s.particle_predicted, self._pass_start_position],
                       device=self.device, block_dim=self.one_block_threads)

    def _substep(self, substep: int, first_frame: bool = False):
        if self.has_colliders:
            with self._stage("collider update"):
                self.colliders.prepare_substep(substep)
        self._substep_after_colliders(substep, first_frame)

    def _substep_after_colliders(self, substep: int, first_frame: bool = False):
        """A substep once its colliders have taken their shape (``_substep``); ``first_frame``:
        of the first frame stepped (``DeviceColliders.first_frame_pending``)."""
        if self.one_block:
            # Attachments move their points between the prediction and the constraints.
            if self._follows or self.has_air:
                with self._stage("prediction"):
                    if self._follows:
                        self._predict(substep)
                    else:
                        self._drag_in_air(substep)  # the block predicts after it
            with self._stage("constraints"):
                self._solve_substep_in_one_block(predict=not self._follows, update_velocities=not self.has_contacts)
            if self.has_contacts:
                self._collide_and_update_velocities(substep, first_frame)
            return
        with self._stage("prediction"):
            self._predict(substep, predicted=self._fuses_next_prediction(substep - 1))
        if self.model.constraint_count:
            with self._stage("constraints"):
                self._project()
        self._collide_and_update_velocities(substep, first_frame)

    def _fuses_next_prediction(self, substep: int) -> bool:
        """Whether substep ``substep``'s velocity update also predicts the next substep (one
        launch, ``integrate.update_velocities_then_predict``): within a frame (its last substep
        ends with the velocities alone, for the frame's readback), off one block (which predicts
        inside its own launch), without the air (whose drag comes between) and where
        ``fuse_velocities_and_prediction`` is on."""
        return (self.fuse_velocities_and_prediction and not self.one_block and not self.has_air
                and 0 <= substep < self.substeps - 1)

    def _collide_and_update_velocities(self, substep: int, first_frame: bool = False):
        """The collisions (cloth against cloth first, where a cloth asks for it; then the
        colliders, whose push has the last word) and the velocity update: the substep's end."""
        from .kernels import integrate

        s = self.state
        if self.has_self_collision:
            with self._stage("collisions"):
                self.self_collision.collide(self.device_model, s, substep)
        if self.has_colliders:
            with self._stage("collisions"):
                self.colliders.collide(substep, self.device_model, s, first_frame=first_frame)
        if self.contact_strain_limit:
            from .kernels import constraints

            m = self.device_model
            with self._stage("constraints"):
                for run in self.stretch_limit_runs:
                    self._launch(constraints.solve_colour_as_limits, run.count,
                                 [run.start, run.length_start, m.constraint_points, m.constraint_rest_length,
                                  m.particle_inv_mass], [s.particle_position])
            with self._stage("collisions"):
                self.colliders.collide(substep, m, s, frictionless=True, first_frame=first_frame)
        with self._stage("velocities"):
            if self._fuses_next_prediction(substep):
                m = self.device_model
                self._launch(integrate.update_velocities_then_predict, self.model.particle_count,
                             [m.particle_inv_mass, m.particle_damping, self.gravity, self.dt, 1.0 / self.dt],
                             [s.particle_position, s.particle_previous, s.particle_predicted, s.particle_velocity])
            else:
                self._launch(integrate.update_velocities, self.model.particle_count,
                             [s.particle_position, s.particle_predicted, 1.0 / self.dt], [s.particle_velocity])

    def _simulate_frame(self, first_frame: bool = False):
        for substep in range(self.substeps):
            self._substep(substep, first_frame)

    def kernel_modules(self) -> list:
        """The Warp modules this scene needs (only the features it uses)."""
        from .kernels import air, attachments, constraints, integrate, jacobi, one_block

        # One block predicts and updates velocities itself, unless attachments or contacts come between.
        modules = [integrate] if not self.one_block or self._follows or self.has_contacts else []
        if self.one_block or self.small_run_groups or self.tiles is not None:
            modules.append(one_block)
        if not self.one_block and self.model.constraint_count:
            modules.append(jacobi if self.method == SolverMethod.JACOBI else constraints)
        if self.contact_strain_limit and constraints not in modules:
            modules.append(constraints)
        if self._own_levels and not self.one_block:  # else fused groups or one block carry them down
            from .kernels import prolongation

            modules.append(prolongation)
        if self._follows:
            modules.append(attachments)
        if self.has_air:
            modules.append(air)
        if self.has_colliders:
            modules.extend(self.colliders.kernel_modules())
        if self.has_self_collision:
            from .kernels import self_collide

            modules.append(self_collide)
        return modules

    # ---- public --------------------------------------------------------------
    def prepare(self, capture: bool = True):
        """Load the Warp modules this scene needs, compiling those the kernel cache lacks
        (seconds on a fresh machine), each for the block size it is launched with, then,
        with ``capture``, capture the frame graph (``use_graph``; capturing records the
        launches without running them: on the CPU ~0.5 ms a launch, 130 ms for a 32^2
        grid's 10 substeps). The first ``step_frame`` calls it; call it first to keep that
        time out of a frame's (without ``capture`` for a solver that may never step)."""
        if not self._prepared:
            from .kernels import one_block

            for module in self.kernel_modules():
                self.wp.load_module(module, device=self.device,
                                    block_dim=self.one_block_threads if module is one_block else self.block_dim)
            self._prepared = True
        if capture and self.use_graph and self._graph is None:  # after the modules: none compiles inside it
            with self.wp.ScopedCapture(device=self.device) as recording:
                self._simulate_frame()
            self._graph = recording.graph
        if capture and self.use_substep_graphs and self._substep_graphs is None:
            self._substep_graphs = []
            for substep in range(self.substeps):
                with self.wp.ScopedCapture(device=self.device) as recording:
                    self._substep_after_colliders(substep)
                self._substep_graphs.append(recording.graph)

    def step_frame(self):
        """Advance one frame (all substeps): a replay of the frame graph that ``prepare``
        captured (a CUDA graph on the GPU; Warp's CPU graph on the CPU where Warp has one;
        the first call prepares where nothing has), or the launches themselves without a
        graph; nothing is allocated per frame. The first frame stepped with mesh colliders
        launches eagerly, looking for points that start inside a closed mesh
        (``DeviceColliders.first_frame_pending``), so that the graph every other frame replays
        carries no such check."""
        wp = self.wp
        if self.has_colliders:
            self.colliders.upload_frame(self._frame_index)
        if self.has_attachments:
            self.attachment_poses.refresh(self._frame_index)
        if self.has_animated_pins:
            self.animated_pins.upload(self._frame_index)
        if self.has_air and self.wind.animated:
            self.wind.upload(self._frame_index)
        self._frame_index += 1
        if self.awaits_capture:
            self.prepare()
        if self.has_colliders and self.colliders.first_frame_pending:
            self._simulate_frame(first_frame=True)
            self.colliders.first_frame_pending = False
        elif self._graph is not None:
            wp.capture_launch(self._graph)
        elif self._substep_graphs is not None:
            for substep, graph in enumerate(self._substep_graphs):
                self.colliders.prepare_substep(substep)  # the refit, which a CPU graph does not record
                wp.capture_launch(graph)
        else:
            self._simulate_frame()

    def begin_readback(self, velocities: bool = False) -> int:
        """Queue a copy of the current positions (and, with ``velocities``, velocities) into
        pinned host buffers and return their slot for ``finish_readback`` (and
        ``finish_velocities``). On CUDA it does not wait: the host can write the previous
        frame while this one is copied and the next one runs."""
        wp = self.wp
        slot = self._readback_slot
        self._readback_slot ^= 1
        wp.copy(self._host_positions[slot], self.state.particle_position)
        if velocities:
            if self._host_velocities is None:
                self._host_velocities = [wp.empty_like(self._host_positions[0], pinned=self.device.is_cuda)
                                         for _ in range(2)]
            wp.copy(self._host_velocities[slot], self.state.particle_velocity)
        if self.device.is_cuda:
            self._readback_events[slot] = wp.record_event()
        return slot

    def finish_readback(self, slot: int, copy: bool = True) -> np.ndarray:
        """Positions [m] of the frame queued in ``slot``, (n, 3) float32 host copy; with
        ``copy`` False, a view of the slot's pinned buffer instead, valid until the
        second ``begin_readback`` after this one reuses the slot (for a writer that
        copies it at once: 12 MB less to copy a frame at 1M points)."""
        if self.device.is_cuda:
            self.wp.synchronize_event(self._readback_events[slot])
        positions = self._host_positions[slot].numpy()
        return positions.copy() if copy else positions

    def finish_velocities(self, slot: int) -> np.ndarray:
        """Velocities [m/s] at the end of the frame queued in ``slot`` with ``velocities``
        (after its ``finish_readback``), as ``velocities`` gives them: (n, 3) float32, a
        new array."""
        return self._frame_end_velocities(self._host_velocities[slot].numpy())

    def step_frames_reading_back(self, frames: int, handle_frame, *, after_step=None, velocities: bool = False,
                                 readback=None, first: int = 1):
        """Step ``frames`` frames and hand frame k's positions [m] to ``handle_frame(k,
        positions)`` (with ``velocities``, ``handle_frame(k, positions, velocities)``, the
        velocities [m/s] as ``velocities`` gives them), k = ``first`` .. ``first`` + frames - 1
        (the frames' numbers in the run, 1 its first simulated frame): positions a view
        of a pinned host buffer, valid during the call (copy what is kept). ``after_step(k)``
        runs once frame k is queued. Pipelined: frame k copies back while frame k + 1 runs
        and the host handles frame k - 1. ``readback``, where given, takes the copy's place: ``readback.begin(k, device
        positions)`` queues what frame k needs copied back and returns a token, and
        ``handle_frame(k, readback.finish(token))`` gets what it returns
        (``device_points.DevicePoints``)."""

        def handle(index: int, slot):
            if readback is not None:
                handle_frame(index, readback.finish(slot))
                return
            positions = self.finish_readback(slot, copy=False)
            if velocities:
                handle_frame(index, positions, self.finish_velocities(slot))
            else:
                handle_frame(index, positions)

        pending = None
        for index in range(first, first + frames):
            self.step_frame()
            if after_step is not None:
                after_step(index)
            slot = (self.begin_readback(velocities) if readback is None
                    else readback.begin(index, self.state.particle_position))
            if pending is not None:
                handle(*pending)
            pending = (index, slot)
        if pending is not None:
            handle(*pending)

    @property
    def scratch_between_frames(self):
        """An (n,) vec3 device array that is free between frames: nothing reads it from a
        frame's end until the next frame's first prediction writes it (the predicted
        positions), so work queued after ``step_frame`` may write it (``device_points``: a
        frame's local points), without 12 B a point of its own on the device."""
        return self.state.particle_predicted

    def set_frame(self, index: int):
        """The next ``step_frame`` runs frame ``index`` of the run (0-based): the collider
        and attachment poses and the animated pins' positions it reads."""
        if self.colliders is not None and int(index) != self._frame_index:
            self.colliders.forget_clearances()  # they hold for the frame that follows only
        self._frame_index = int(index)

    @property
    def awaits_capture(self) -> bool:
        """Whether the next ``step_frame`` would capture a graph first (the solver uses
        graphs and has not captured them yet)."""
        return (self.use_graph and self._graph is None) or (self.use_substep_graphs and self._substep_graphs is None)

    @contextlib.contextmanager
    def launching_eagerly(self):
        """Frames stepped inside launch each kernel (for timing them one by one): no graph
        is replayed or captured; on leaving, the graphs and the choice to use them are as
        they were."""
        kept = self.use_graph, self._graph, self.use_substep_graphs, self._substep_graphs
        self.use_graph, self._graph, self.use_substep_graphs, self._substep_graphs = False, None, False, None
        try:
            yield self
        finally:
            self.use_graph, self._graph, self.use_substep_graphs, self._substep_graphs = kept

    def load_state(self, positions: np.ndarray, velocities: np.ndarray):
        """Start the next frame from ``positions`` [m] and end-of-substep ``velocities``
        [m/s] (as ``velocities`` returns them), (n, 3) each: the half-step velocities
        this solver holds are v - g dt / 2 for free points (so a state moves between
        solvers of different substeps; free fall carries on to float32 round-off)."""
        self.state.particle_position.assign(np.ascontiguousarray(positions, dtype=np.float32))
        self.state.particle_velocity.assign(self._half_step_velocities(velocities))
        if self.colliders is not None:
            self.colliders.forget_clearances()

    def started_inside(self) -> list[tuple[str, int]]:
        """(collider path, count) for each closed mesh, read as a solid, that the first frame
        stepped pushed cloth points out of: the points that started inside it
        (``DeviceColliders.started_inside``; waits for the device)."""
        return self.colliders.started_inside() if self.colliders is not None else []

    def positions(self) -> np.ndarray:
        """Current positions [m], (n, 3) float32 host copy (waits for the device)."""
        return self.finish_readback(self.begin_readback())

    def velocities(self) -> np.ndarray:
        """Current velocities [m/s] at the frame's end, (n, 3) float32 host copy.

        The solver holds half-step velocities; adding g dt / 2 for free points
        gives the end-of-substep velocity."""
        return self._frame_end_velocities(self.state.particle_velocity.numpy())

    def _frame_end_velocities(self, velocity: np.ndarray) -> np.ndarray:
        """End-of-substep velocities [m/s] from those the solver holds (n, 3): v + g dt / 2
        for free points (held at half steps), as held for pinned and attached ones (their
        last substep's motion, ``attachments.held_motion``; 0 where they stand still); float32."""
        free = (self.model.particle_inv_mass > 0)[:, None]
        return np.where(free, velocity + 0.5 * self.dt * self.model.gravity.astype(np.float32), velocity).astype(
            np.float32)
