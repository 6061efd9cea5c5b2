"""Colliders on the device: shape and mesh arrays, per-frame pose tables, and the
collision passes of a substep.

A frame's pose table holds every collider's pose at the frame's substep
boundaries (substeps + 1 rows). Animated colliders refill it from host memory
before each frame, outside the frame's graph; the graph reads it.
"""

from __future__ import annotations

import numpy as np

from .model import cross_rows
from .scene import ColliderShape

# How each mesh collider's BVH is built (wp.Mesh's bvh_constructor and bvh_leaf_size). The
# closest-point queries are most of a draped cloth's collision time; against Warp's choice on
# CUDA (LBVH, 4 triangles a leaf), SAH with 2 a leaf cut them by 19-22% on an H100 (the mesh
# drape, 100k triangles, 256^2 and 1024^2; BENCHMARKS.md), the best of the six tried there and
# within 3% of the best on the CPU. SAH builds on the host: 0.4 s for 1M triangles.
MESH_BVH_OPTIONS = {"bvh_constructor": "sah", "bvh_leaf_size": 2}


class PoseTable:
    """(substeps + 1, items) rotations and translations on the device, for items
    with ``rotations`` (K, 3, 3) and ``translations`` (K, 3) at every substep boundary."""

    def __init__(self, wp, items: list, substeps: int, device):
        self.wp = wp
        self.items = items
        self.substeps = substeps
        self.animated = any(len(item.rotations) > 1 for item in items)
        for item in items:
            if len(item.rotations) > 1 and (len(item.rotations) - 1) % substeps:
                raise ValueError(f"{item.path}: {len(item.rotations)} poses were sampled for another substep "
                                 f"count than {substeps}; read the stage with the solver's substeps")
        rows, count = substeps + 1, len(items)
        # Pageable (not pinned) staging: a copy from pageable memory has read it when
        # it returns, so the next frame may overwrite it while the GPU is still busy.
        self._host_rotation = wp.empty((rows, count), dtype=wp.mat33, device="cpu")
        self._host_translation = wp.empty((rows, count), dtype=wp.vec3, device="cpu")
        self.rotation = wp.zeros((rows, count), dtype=wp.mat33, device=device)
        self.translation = wp.zeros((rows, count), dtype=wp.vec3, device=device)
        self.upload(0)

    def refresh(self, frame_index: int):
        """Poses of frame ``frame_index`` where anything moves (static tables keep row 0's)."""
        if self.animated:
            self.upload(frame_index)

    def upload(self, frame_index: int):
        """Fill the table with the poses of frame ``frame_index`` (0 = the first step)."""
        rows = np.arange(self.substeps + 1) + frame_index * self.substeps
        rotation = self._host_rotation.numpy()
        translation = self._host_translation.numpy()
        for c, item in enumerate(self.items):
            k = np.minimum(rows, len(item.rotations) - 1)
            rotation[:, c] = item.rotations[k]
            translation[:, c] = item.translations[k]
        self.wp.copy(self.rotation, self._host_rotation)
        self.wp.copy(self.translation, self._host_translation)


class PinTable:
    """(substeps + 1, pins) positions [m] on the device of the pins that follow an animation,
    one frame's rows at a time, each ``pin_animations`` entry's pins in turn
    (``PinAnimation.positions``, worked out on the host for that frame's rows only)."""

    def __init__(self, wp, pin_animations: list, substeps: int, device):
        for animation in pin_animations:
            if animation.substeps != substeps:
                raise ValueError(f"the pins' poses were sampled at {animation.substeps} substeps a frame, not "
                                 f"{substeps}; read the stage with the solver's substeps")
        self.wp = wp
        self.animations = pin_animations
        self.substeps = substeps
        count = sum(a.local_frames.shape[1] for a in pin_animations)
        # Pageable staging, as PoseTable's: the copy has read it when it returns.
        self._host = wp.empty((substeps + 1, count), dtype=wp.vec3, device="cpu")
        self.positions = wp.zeros((substeps + 1, count), dtype=wp.vec3, device=device)
        self.upload(0)

    def upload(self, frame_index: int):
        """Fill the table with the positions of frame ``frame_index`` (0 = the first step)."""
        rows = np.arange(self.substeps + 1) + frame_index * self.substeps
        self._host.numpy()[:] = np.concatenate([a.positions(rows) for a in self.animations], axis=1)
        self.wp.copy(self.positions, self._host)


def has_slivers(points: np.ndarray, triangles: np.ndarray) -> bool:
    """Whether a mesh has faces that Warp's closest-point queries pass over as slivers
    (|cross(e0, e1)| / (|e0|^2 + |e1|^2 + |e2|^2) < 1e-6, taken here with 10x to spare
    for round-off; in float32, as the device holds the points): its swept rays still hit
    them, so the queries' distance does not bound a point's distance from them, and far
    points do not skip such a mesh. ~15 ms for 100k triangles on the CPU machine."""
    corners = np.asarray(points, dtype=np.float32)
    a, b, c = (corners[triangles[:, k]] for k in range(3))
    e0, e1, e2 = b - a, c - a, c - b
    normal = cross_rows(e0, e1)

    def squared(v):
        return np.einsum("ij,ij->i", v, v)

    return bool(np.any(squared(normal) < (1.0e-5 * (squared(e0) + squared(e1) + squared(e2))) ** 2))


def far_points_may_skip(collider) -> bool:
    """Whether points far from a mesh collider may skip its pass: a rigid mesh (moving or not)
    without slivers. Not a deforming one: its shape would need checking in every frame sample
    (``has_slivers``' 15 ms for 100k triangles, times the frames), and its clearances run out with its
    surface's move every substep (no gain seen on the wave sample)."""
    return not collider.deforming and not has_slivers(collider.mesh_points, collider.mesh_triangles)


def skips_far_points_by_default(device) -> bool:
    """Whether points far from a mesh skip its pass unless told otherwise
    (``DeviceColliders.skip_far_points``): on the CPU, where each point runs alone and a skip
    saves its queries (the rock sample 1.27x a frame, a 96^2 drape on 100k triangles 1.16x);
    not on a GPU, where a warp waits for its slowest point, the points resting on the mesh
    query anyway, and the clearances' own longer queries cost more than the skips save (H100,
    drape on 100k triangles, 1024^2: 1.13x slower with the contact strain limit, 1.20x without;
    256^2: 1.02x, 1.12x; BENCHMARKS.md, eleventh GPU run)."""
    return bool(device.is_cpu)


def surface_travel_per_substep(collider, substeps: int) -> float:
    """How far any point of a deforming mesh moves in one substep at most, over the whole
    run [m, in the mesh's own frame]: its largest move between two frame samples, split
    evenly over the frame's substeps as the solver interpolates them; 0 for a rigid mesh."""
    frames = collider.mesh_point_frames
    if not collider.deforming or len(frames) < 2:  # deforming: frames are there
        return 0.0
    # A frame pair at a time, in float64: no copy of every frame at once.
    return max(float(np.linalg.norm(frames[k + 1].astype(np.float64) - frames[k], axis=1).max())
               for k in range(len(frames) - 1)) / substeps


class DeviceColliders:
    """Everything the collision passes read; built once per run."""

    def __init__(self, wp, model, substeps: int, device, frame_dt: float, block_dim: int,
                 keep_contact_faces: bool = False):
        """``keep_contact_faces``: for a frictionless second pass (``collide(frictionless=True)``),
        the mesh pass keeps each point's contact face. Each point and mesh has one int of
        contact state (4 B): its contact face, or its clearance from the mesh, with which
        points far from a mesh skip it (``skip_far_points``; ``mesh_collide.far_from_mesh``)."""
        self.wp = wp
        self.block_dim = block_dim
        self.device = device
        self.substeps = substeps
        self.frame_dt = frame_dt
        self.analytic = model.analytic_colliders
        self.meshes = model.mesh_colliders
        self.poses = self.mesh_poses = None  # pose tables of the analytic colliders and the meshes
        self.deforming = []  # (mesh, collider, start points, end points, host staging) per deforming mesh
        self.keep_contact_faces = self.reuse_contact_faces = keep_contact_faces
        # A rigid mesh's contact faces carried from one substep into the next, but for a frame's
        # last substep (off: every substep's first pass queries the BVH for every point, as
        # before the twentieth session).
        self.carry_contact_faces = True
        # An open mesh's pass takes a point's start side from the contact a pass put it in, in
        # the same piece (off: from a second query near every face's edge, as before the
        # thirty-seventh session; ``mesh_collide.open_mesh_sides``). Set before the first step.
        self.start_sides_from_contacts = True
        self.contact_state = wp.zeros((0, 0), dtype=int, device=device)
        # The first frame a solver steps looks for points that start inside a closed mesh
        # (``collide(first_frame=True)``); the solver launches it eagerly, outside its frame graph.
        self.first_frame_pending = bool(self.meshes)
        self._may_skip = None  # per mesh, far_points_may_skip: its sliver check only where skipping is on

        def array(values, dtype):
            return wp.array(np.ascontiguousarray(values), dtype=dtype, device=device)

        def floats(colliders, name):
            return array(np.array([getattr(c, name) for c in colliders], dtype=np.float32), float)

        # Filtered pairs (model.collision_ignored): each point's cloth, and per cloth which
        # analytic colliders and which meshes it ignores; empty where none is filtered.
        ignored = model.collision_ignored
        self.particle_cloth = wp.zeros(0, dtype=int, device=device)
        self.analytic_ignored = wp.zeros((0, 0), dtype=int, device=device)
        self.mesh_ignored = wp.zeros((0, 0), dtype=int, device=device)
        if ignored is not None:
            self.particle_cloth = array(model.point_cloths(), int)
            is_mesh = np.array([c.shape == ColliderShape.MESH for c in model.colliders])
            if self.analytic:
                self.analytic_ignored = array(ignored[:, ~is_mesh].astype(np.int32), int)
            if self.meshes:
                self.mesh_ignored = array(ignored[:, is_mesh].astype(np.int32), int)
        if self.analytic:
            self.shape = array(np.array([int(c.shape) for c in self.analytic], dtype=np.int32), int)
            self.dimensions = array(np.array([c.dimensions for c in self.analytic], dtype=np.float32), wp.vec3)
            self.thickness = floats(self.analytic, "thickness")
            self.friction = floats(self.analytic, "friction")
            self.poses = PoseTable(wp, self.analytic, substeps, device)
        if self.meshes:
            # wp.Mesh objects own the BVHs; keep them (and their point arrays) alive.
            self.mesh_objects = [
                wp.Mesh(points=array(c.mesh_points.astype(np.float32), wp.vec3),
                        indices=array(c.mesh_triangles.astype(np.int32).reshape(-1), wp.int32),
                        velocities=wp.zeros(len(c.mesh_points), dtype=wp.vec3, device=device),
                        support_winding_number=c.mesh_holes, **MESH_BVH_OPTIONS)
                for c in self.meshes
            ]
            self.mesh_deforming = array(np.array([int(c.deforming) for c in self.meshes], dtype=np.int32), int)
            self.mesh_surface_travel = array(np.array([surface_travel_per_substep(c, substeps) for c in self.meshes],
                                                      dtype=np.float32), float)
            # Per deforming mesh: its points at the frame's start and end, staged in pageable host memory.
            self.deforming = [(mesh, c, wp.empty_like(mesh.points), wp.empty_like(mesh.points),
                               wp.empty(len(c.mesh_points), dtype=wp.vec3, device="cpu"))
                              for mesh, c in zip(self.mesh_objects, self.meshes) if c.deforming]
            self.mesh_id = array(np.array([m.id for m in self.mesh_objects], dtype=np.uint64), wp.uint64)
            self.mesh_closed = array(np.array([c.mesh_inside_code for c in self.meshes], dtype=np.int32), int)
            # Every mesh's triangles' pieces in one array, mesh c's from mesh_face_start[c] on (the
            # model's, which build_model and particle_model set with the triangles' orientation),
            # and their pieces before the gaps' joins: the same array where no gap joined any (4 B a
            # collider triangle less: 0.38 B a point on the 1M-point drape over 100k triangles).
            pieces = [c.mesh_pieces for c in self.meshes]
            self.mesh_face_start = array(np.cumsum([0] + [len(p) for p in pieces[:-1]]).astype(np.int32), int)
            self.mesh_face_piece = array(np.concatenate(pieces).astype(np.int32), int)
            # Which sides of those triangles run along such a gap (``mesh_collide.through_a_gap``), read
            # only where two welded pieces differ: the pieces' array stands in where no gap joined any.
            self.mesh_face_welded_piece = self.mesh_face_gap_sides = self.mesh_face_piece
            if any(not np.array_equal(c.mesh_pieces, c.mesh_welded_pieces) for c in self.meshes):
                self.mesh_face_welded_piece = array(np.concatenate([c.mesh_welded_pieces for c in self.meshes])
                                                    .astype(np.int32), int)
                self.mesh_face_gap_sides = array(np.concatenate(
                    [c.mesh_gap_sides if c.mesh_gap_sides is not None else np.zeros(len(c.mesh_pieces))
                     for c in self.meshes]).astype(np.int32), int)
            # The widest gap each mesh's pieces were joined across [m], as the model joined them.
            self.mesh_join_gap = array(np.array([c.mesh_join_gap for c in self.meshes], dtype=np.float32), float)
            # Only a closed mesh has an inside for a point to start in (push_out_started_inside),
            # and how many points its first pass pushed out of each mesh (``started_inside``).
            self.has_closed_mesh = any(c.mesh_closed for c in self.meshes)
            self.mesh_started_inside = wp.zeros(len(self.meshes), dtype=int, device=device)
            self.mesh_skippable = wp.zeros(len(self.meshes), dtype=int, device=device)
            # Bounds over the whole run: where a point can be inside the mesh at all.
            every_pose = [c.mesh_point_frames.reshape(-1, 3) if c.deforming else c.mesh_points for c in self.meshes]
            self.mesh_lower = array(np.array([p.min(axis=0) for p in every_pose], dtype=np.float32), wp.vec3)
            self.mesh_upper = array(np.array([p.max(axis=0) for p in every_pose], dtype=np.float32), wp.vec3)
            self.mesh_thickness = floats(self.meshes, "thickness")
            self.mesh_friction = floats(self.meshes, "friction")
            self.mesh_poses = PoseTable(wp, self.meshes, substeps, device)
            self.contact_state = wp.full((model.particle_count, len(self.meshes)), -1, dtype=int, device=device)
        self.skip_far_points = skips_far_points_by_default(wp.get_device(device))

    @property
    def skip_far_points(self) -> bool:
        """Whether points far from a mesh skip its pass, as a whole pass would leave them
        (``far_points_may_skip`` meshes only; off: every point queries every mesh every pass).
        On by default on the CPU, off on a GPU (``skips_far_points_by_default``). The kernel
        reads it from ``mesh_skippable``, so a frame graph follows a
        change from its next replay."""
        return self._skip_far_points

    @skip_far_points.setter
    def skip_far_points(self, on: bool):
        self._skip_far_points = bool(on)
        if not self.meshes:
            return
        if on and self._may_skip is None:
            self._may_skip = np.array([int(far_points_may_skip(c)) for c in self.meshes], dtype=np.int32)
        self.mesh_skippable.assign(self._may_skip if on else np.zeros(len(self.meshes), dtype=np.int32))

    @property
    def carried_move_share(self) -> float:
        """The share s of the contact distance a point may move a substep and keep its contact
        face into the next: s = 1 / (2 (n - 1)) for n substeps a frame, so that over the n - 1
        substeps between two that query every point it moves less than half the contact
        distance on carried faces."""
        return 0.5 / max(self.substeps - 1, 1)

    def started_inside(self) -> list[tuple[str, int]]:
        """(label, count) for each closed mesh the first frame stepped pushed cloth points out of
        (``Collider.label``: its path, and how many meshes it merged),
        counted at its first pass (``push_out_started_inside``): the points that started inside
        it, read as a solid. Empty before that frame and where none did; reads the device
        counts (a synchronisation)."""
        if not self.meshes or not self.has_closed_mesh:
            return []
        counts = self.mesh_started_inside.numpy()
        return [(c.label, int(k)) for c, k in zip(self.meshes, counts) if k > 0]

    def forget_clearances(self):
        """Drop what the mesh passes know of each point (contact faces and clearances, which
        bound the distance from its last position): call it when the positions or the frame
        change other than by a step."""
        self.contact_state.fill_(-1)

    @property
    def has_deforming(self) -> bool:
        """Deforming meshes refit their BVH every substep (inside a CUDA frame graph; on the
        CPU, whose graphs do not record a refit, the frame runs without one)."""
        return bool(self.deforming)

    def kernel_modules(self) -> list:
        from .kernels import collide, mesh_collide

        return ([collide] if self.analytic else []) + ([mesh_collide] if self.meshes else [])

    def upload_frame(self, frame_index: int):
        """Poses of frame ``frame_index`` for animated colliders (call before the frame runs)."""
        for table in (self.poses, self.mesh_poses):
            if table is not None:
                table.refresh(frame_index)
        for _, collider, start, end, staging in self.deforming:
            last = len(collider.mesh_point_frames) - 1
            for index, target in ((frame_index, start), (frame_index + 1, end)):
                staging.numpy()[:] = collider.mesh_point_frames[min(index, last)]
                self.wp.copy(target, staging)

    def prepare_substep(self, substep: int):
        """Deforming meshes take their shape at the end of substep ``substep`` (interpolated
        between the frame's samples) and refit their BVHs; call it first in the substep."""
        from .kernels import mesh_collide

        for mesh, _, start, end, _ in self.deforming:
            self.wp.launch(mesh_collide.interpolate_mesh_points, dim=len(start),
                           inputs=[start, end, (substep + 1) / self.substeps, 1.0 / self.frame_dt],
                           outputs=[mesh.points, mesh.velocities], device=self.device,
                           block_dim=self.block_dim)
            mesh.refit()

    def collide(self, substep: int, model_arrays, state, frictionless: bool = False, first_frame: bool = False):
        """The collision passes of substep ``substep`` (0-based within the frame);
        ``frictionless`` with every friction coefficient 0; ``first_frame`` (the first frame a
        solver steps, ``first_frame_pending``) first pushes out the points that start inside a
        closed mesh (``mesh_collide.push_out_started_inside``, launched only where a mesh is
        closed) and runs the mesh pass whole for
        every point; built with keep_contact_faces,
        it reuses the faces the pass before found (a point resting on one is pushed off it
        again without a BVH query: ``mesh_collide.kept_face_contact``). With
        ``carry_contact_faces`` (set it before the first step: a frame graph keeps the value it
        was captured with) the substep's first pass starts from the faces the substep before
        ended on, but for the frame's last substep, whose first pass queries every point; a face
        is carried where the point moves at most ``carried_move_share`` of the contact distance
        a substep (``mesh_collide.collide_meshes`` says why)."""
        wp = self.wp
        n = len(state.particle_position)
        outputs = [state.particle_position, state.particle_previous, state.particle_predicted]
        friction_scale = 0.0 if frictionless else 1.0
        particle = [model_arrays.particle_inv_mass, model_arrays.particle_thickness, model_arrays.particle_friction]
        if self.analytic:
            from .kernels import collide

            wp.launch(collide.collide_analytic, dim=n,
                      inputs=particle + [self.shape, self.poses.rotation, self.poses.translation, self.dimensions,
                                         self.thickness, self.friction, self.particle_cloth, self.analytic_ignored,
                                         substep, friction_scale],
                      outputs=outputs + [self.contact_state], device=self.device, block_dim=self.block_dim)
        if self.meshes:
            from .kernels import mesh_collide

            # What both kernels read of each mesh, in their order: its poses, thickness and friction.
            pose_and_contact = [self.mesh_poses.rotation, self.mesh_poses.translation, self.mesh_thickness,
                                self.mesh_friction]
            if first_frame and self.has_closed_mesh:
                wp.launch(mesh_collide.push_out_started_inside, dim=n,
                          inputs=particle + [self.mesh_id, self.mesh_closed, self.mesh_lower, self.mesh_upper,
                                             *pose_and_contact, self.particle_cloth, self.mesh_ignored, substep,
                                             friction_scale,
                                             int(substep == 0 and not frictionless)],
                          outputs=outputs + [self.mesh_started_inside], device=self.device,
                          block_dim=self.block_dim)
            wp.launch(mesh_collide.collide_meshes, dim=n,
                      inputs=particle + [self.mesh_id, self.mesh_closed, self.mesh_face_start, self.mesh_face_piece,
                                         self.mesh_face_welded_piece, self.mesh_face_gap_sides, self.mesh_join_gap,
                                         int(self.start_sides_from_contacts), *pose_and_contact, self.mesh_deforming,
                                         self.mesh_surface_travel, self.mesh_skippable, self.particle_cloth,
                                         self.mesh_ignored, int(first_frame), substep,
                                         self.frame_dt / self.substeps, friction_scale,
                                         int(frictionless and self.reuse_contact_faces),
                                         int(not frictionless and self.carry_contact_faces
                                             and substep < self.substeps - 1),
                                         self.carried_move_share if self.carry_contact_faces else 0.0,
                                         int(frictionless or not self.keep_contact_faces)],
                      outputs=outputs + [self.contact_state], device=self.device, block_dim=self.block_dim)
