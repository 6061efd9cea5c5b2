"""What the stage reader hands on: cloth meshes, colliders and settings, in SI units.

Everything here is in metres, seconds and kilograms, in the stage's world axes
(the reader converts stage units and derives gravity from upAxis); the stage
units live on only in ``StageInfo`` for the writer to convert back.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class ColliderShape(IntEnum):
    """Analytic collider kinds; the values are the codes the collision kernel reads."""

    PLANE = 0
    SPHERE = 1
    BOX = 2
    CAPSULE = 3
    CYLINDER = 4
    MESH = 5  # a triangle mesh, queried through a BVH (its own kernel)
    FRUSTUM = 6  # a capped cone: USD's Cone, or a Cylinder_1 of two radii
    TAPERED_CAPSULE = 7  # two spheres' convex hull: USD's Capsule_1 of two radii


# cloth:collider:meshVolume's tokens: a closed mesh a solid and an open one a shell; a solid even
# with holes; a shell even when closed.
MESH_VOLUMES = ("auto", "solid", "shell")


class SolverMethod:
    GAUSS_SEIDEL = "gaussSeidel"
    JACOBI = "jacobi"
    ALL = (GAUSS_SEIDEL, JACOBI)


def contact_strain_limit_runs(asked: bool, method: str, has_colliders: bool) -> bool:
    """Whether the contact strain limit (cloth:contactStrainLimit) runs: asked for, with
    colliders to limit against, and Gauss-Seidel (the Jacobi solver has no colours to limit)."""
    return bool(asked) and has_colliders and method != SolverMethod.JACOBI


def started_inside_warning(count: int, collider_path: str) -> str:
    """The warning for ``count`` cloth points that start inside the closed mesh at
    ``collider_path``, read as a solid (``inspect`` before a run, ``simulate`` after its first
    frame): that frame pushes them out, which a cloth meant to lie inside a container (a crate,
    a bag) wants read as a shell instead."""
    return (f"{count} cloth points start inside {collider_path}, a closed mesh read as a solid: the first "
            'frame pushes them out (for cloth inside a container, set cloth:collider:meshVolume = "shell")')


@dataclass
class PinAnimation:
    """Where a cloth's pinned points are at every substep boundary of the run, kept small: the
    points in the prim's space at each frame (``local_frames`` (F, p, 3), stage units, linear
    between frames, as USD interpolates samples at frames; one frame, F = 1, where only the
    transform moves them; float32 where that holds them exactly, as authored point3f values
    are) and the prim's world-from-local matrix at every boundary (``world_from_local``
    (K, 4, 4), row-vector convention, ``substeps`` boundaries a frame)."""

    local_frames: np.ndarray
    world_from_local: np.ndarray
    meters_per_unit: float
    substeps: int

    def positions(self, poses) -> np.ndarray:
        """World positions [m] (len(poses), p, 3) of the pinned points at boundaries ``poses``
        (indices into ``world_from_local``; past the last, the last)."""
        poses = np.minimum(np.asarray(poses, dtype=np.int64), len(self.world_from_local) - 1)
        if len(self.local_frames) == 1:
            local = np.broadcast_to(self.local_frames[0].astype(np.float64), (len(poses),) + self.local_frames.shape[1:])
        else:
            frame = np.minimum(poses // self.substeps, len(self.local_frames) - 2)
            along = ((poses - frame * self.substeps) / self.substeps)[:, None, None]
            first = self.local_frames[frame].astype(np.float64)
            then = self.local_frames[frame + 1].astype(np.float64)
            local = first + along * (then - first)  # exact where the two frames agree
        matrices = self.world_from_local[poses]
        return (np.einsum("kpi,kij->kpj", local, matrices[:, :3, :3]) + matrices[:, None, 3, :3]) * self.meters_per_unit

    def subsampled(self, stride: int) -> PinAnimation:
        """The same animation at every ``stride``-th substep boundary (fewer substeps a frame)."""
        return PinAnimation(self.local_frames, self.world_from_local[::stride], self.meters_per_unit,
                            self.substeps // stride)

    def of_points(self, kept: np.ndarray) -> PinAnimation:
        """The same animation of the pinned points ``kept`` selects (a bool mask or indices
        into its points, in their order)."""
        return PinAnimation(self.local_frames[:, kept], self.world_from_local, self.meters_per_unit, self.substeps)


@dataclass
class ClothMesh:
    """One cloth prim, triangulated and baked to world space at the start frame."""

    path: str
    points: np.ndarray  # (n, 3) float64 world positions [m]
    velocities: np.ndarray  # (n, 3) float64 world velocities [m/s]
    triangles: np.ndarray  # (t, 3) int32 point indices, right-handed winding
    pinned_points: np.ndarray  # (p,) int32 indices of points that do not move
    density: float  # [kg/m^2]
    stretch_compliance: float  # [m/N]
    bend_compliance: float  # [m/N]
    damping: float  # [1/s]
    thickness: float  # [m]
    friction: float  # [-]
    self_collision: bool = False
    # cloth:drag and cloth:lift [-]: its faces' drag and lift in the air (kernels.air).
    drag: float = 0.0
    lift: float = 0.0
    # cloth:weldCoincidentPoints: its points at one position that share no face (and those of other
    # such cloths) are stitched together (stitches.py).
    weld_coincident: bool = False
    # Where ``velocities`` come from: "authored" (the prim's velocities), "animation" (the motion
    # its animated transform or points give it at the start), "attachment" (riding rigidly with
    # its attachment target's motion at the start, where no pin holds it still) or "none" (zero).
    velocities_source: str = "none"
    # What the reader did to its faces, for ``inspect`` ("2 hole faces left out", "1 concave face cut ...").
    face_notes: tuple = ()
    # The prims its UsdPhysics FilteredPairsAPI names (physics:filteredPairs): it collides with no
    # collider at or under one of these paths.
    filtered_paths: tuple = ()
    # The colliders (their paths) that its UsdPhysics collision groups keep it from: a group of
    # its filters one of theirs (physics:filteredGroups).
    group_filtered_paths: tuple = ()
    # Points that follow attachment_target rigidly, with the target's pose
    # (rotation (K, 3, 3), translation (K, 3) [m]) at every substep boundary.
    attached_points: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    attachment_target: str | None = None
    attachment_rotations: np.ndarray = field(default_factory=lambda: np.eye(3)[None])
    attachment_translations: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    # Where the prim's transform or points animate, where its pinned points are over the run:
    # they follow the animation, as a DCC's pins do (None: they stay where they start).
    pin_animation: PinAnimation | None = None
    # Pinned or attached points that let go at the start of run frame release_frame (0-based,
    # never 0: those let go at the start are read as free) and are simulated from then on
    # (cloth:releaseTime, cloth:releasedPoints); None: none let go.
    release_frame: int | None = None
    released_points: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    # World-from-local matrix (row-vector convention, stage units) at each output frame.
    world_from_local: np.ndarray = field(default_factory=lambda: np.eye(4)[None])
    # (name, value type) of the prim's authored normals ("normals", "primvars:normals"): the rest
    # shape's, which the cache blocks so that a renderer shades the moving points.
    authored_normals: tuple = ()


@dataclass
class Collider:
    """A rigid collider in its canonical frame: an analytic shape's axis is local +Z.

    Poses: ``rotations[k]`` has the canonical axes as columns and
    world = R_k @ local + t_k, at every substep boundary k of the run
    (k = frame_offset * substeps + substep), or a single pose for a static collider.
    ``dimensions`` by shape: sphere (radius, 0, 0); box (half extents);
    capsule (radius, half spine length, 0); cylinder (radius, half height, 0);
    frustum (bottom radius, top radius, half height); tapered capsule (bottom sphere's
    radius, top sphere's radius, half spine length), bottom at canonical -Z;
    plane (0, 0, 0), the half-space z <= 0; mesh (0, 0, 0).
    A mesh collider has ``mesh_points`` in its canonical frame (scale baked in)
    and ``mesh_triangles``; ``mesh_closed`` when every edge has two triangles;
    ``mesh_pieces`` each triangle's consistently oriented piece, ``mesh_welded_pieces`` its piece
    before pieces a gap apart are joined (``build_model`` sets all three); ``mesh_volume`` the
    authored reading of its inside (``MESH_VOLUMES``), which ``mesh_closed`` and ``mesh_holes``
    follow.
    """

    path: str
    shape: ColliderShape
    rotations: np.ndarray  # (K, 3, 3)
    translations: np.ndarray  # (K, 3) [m]
    dimensions: np.ndarray  # (3,) [m]
    thickness: float  # [m]
    friction: float  # [-]
    mesh_points: np.ndarray | None = None  # (V, 3) [m]
    mesh_triangles: np.ndarray | None = None  # (T, 3) int32
    mesh_closed: bool = False
    mesh_pieces: np.ndarray | None = None  # (T,) int32
    mesh_welded_pieces: np.ndarray | None = None  # (T,) int32
    # (T,) int32: bit k where a triangle's side from corner k to k + 1 runs along a gap its piece
    # was joined across (``mesh_topology.SeamedMesh.gap_sides``; ``build_model`` sets it).
    mesh_gap_sides: np.ndarray | None = None
    # The gap [m] its pieces were joined across (``mesh_colliders.mesh_join_gap``; ``build_model`` sets it).
    mesh_join_gap: float | None = None
    mesh_volume: str = "auto"  # cloth:collider:meshVolume: auto, solid or shell (MESH_VOLUMES)
    mesh_holes: bool = False  # a solid by mesh_volume whose edges are not all on two faces
    # A deforming mesh: its points (canonical frame, [m]) at every frame of the run,
    # (frames + 1, V, 3) float32, as the device takes them; None when only the pose moves.
    mesh_point_frames: np.ndarray | None = None
    # The mesh prims this collider joins, its own path first: meshes that meet along seams or
    # gaps, merged into one surface when the model is built (``mesh_colliders.joined_mesh_colliders``);
    # empty for a collider of one prim.
    merged_paths: tuple = ()
    # The Skeleton whose UsdSkel skinning gives a mesh its points (``skinning.skinned_mesh``), if any.
    skinned_by: str | None = None
    # What the reader did to a mesh's faces, for ``inspect`` (holes and repeats left out, concave faces cut).
    face_notes: tuple = ()
    # The prims its UsdPhysics FilteredPairsAPI names: no cloth at or under one of these paths collides with it.
    filtered_paths: tuple = ()

    def __post_init__(self):
        # A single pose may be given as (3, 3) and (3,).
        self.rotations = np.asarray(self.rotations, dtype=np.float64).reshape(-1, 3, 3)
        self.translations = np.asarray(self.translations, dtype=np.float64).reshape(-1, 3)

    @property
    def rotation(self) -> np.ndarray:
        """Canonical axes (columns) at the start frame."""
        return self.rotations[0]

    @property
    def translation(self) -> np.ndarray:
        """Canonical origin at the start frame [m]."""
        return self.translations[0]

    @property
    def animated(self) -> bool:
        return len(self.rotations) > 1

    @property
    def label(self) -> str:
        """Its prim path for messages, and, where it merges the meshes of several prims
        (``merged_paths``), how many others it holds."""
        others = len(self.merged_paths) - 1
        return f"{self.path} (and the {others} mesh{'es' if others > 1 else ''} it meets)" if others > 0 else self.path

    @property
    def deforming(self) -> bool:
        return self.mesh_point_frames is not None

    @property
    def mesh_inside_code(self) -> int:
        """What the mesh kernels read of its inside: 0 open, 1 closed, 2 a solid with holes
        (``mesh_collide.query_closed_mesh``)."""
        return 2 if self.mesh_holes else int(self.mesh_closed)


@dataclass
class StageInfo:
    """Stage facts the writer needs to convert results back to stage conventions."""

    path: str
    meters_per_unit: float
    up_axis: str
    time_codes_per_second: float
    frames: tuple[int, int]  # first and last frame (time codes), inclusive


# Multiples of the substeps a frame may run at when SolverSettings.max_strain is on (refine.py).
# 8x reaches 1% on the hanging grid and the cape, where 4x left 1.12% and 1.70% (ACCURACY.md).
REFINE_FACTORS = (1, 2, 4, 8)


@dataclass
class SolverSettings:
    substeps: int = 10
    iterations: int = 1
    method: str = SolverMethod.GAUSS_SEIDEL
    contact_strain_limit: bool = True  # a stretch-limit pass and frictionless collisions after each substep's collisions
    # [-] a frame whose max edge strain passes it runs again at 2x, 4x, then 8x the substeps; 0: off
    max_strain: float = 0.0
    coarse_prolongation: bool = True  # a drape's coarse levels carried down to its points (model.Prolongation)
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, -9.81, 0.0]))  # [m/s^2]
    # Substeps a frame to sample the poses at where runs finer than these settings need them
    # (``usdcloth report``'s reference); 0: the finest these settings run (pose_substeps).
    finest_substeps: int = 0

    @property
    def pose_substeps(self) -> int:
        """Substeps a frame at whose boundaries collider and attachment poses are sampled:
        ``finest_substeps`` where set, else the finest a frame may run at (REFINE_FACTORS'
        last with a max-strain target)."""
        return self.finest_substeps or self.substeps * (REFINE_FACTORS[-1] if self.max_strain > 0 else 1)


@dataclass(frozen=True)
class Turbulence:
    """The wind's eddies (cloth:windTurbulence, cloth:windEddySize, cloth:windSeed): the
    fluctuation's RMS on each axis as a fraction of the wind's speed (0: none), the largest
    eddies' size [m] and the field's seed (``kernels.air.turbulent_wind``)."""

    intensity: float = 0.0
    eddy_size: float = 1.0
    seed: int = 0


@dataclass
class Scene:
    stage: StageInfo
    settings: SolverSettings
    cloths: list[ClothMesh]
    colliders: list[Collider]
    warnings: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # filled only when not strict
    # The air's velocity [m/s] (cloth:wind), (K, 3): at every substep boundary of the run
    # (SolverSettings.pose_substeps a frame) where it is time-sampled, else one row.
    wind: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    turbulence: Turbulence = field(default_factory=Turbulence)

    @property
    def has_air(self) -> bool:
        """Whether some cloth feels the air (cloth:drag or cloth:lift above 0)."""
        return any(cloth.drag > 0 or cloth.lift > 0 for cloth in self.cloths)

    @property
    def frame_dt(self) -> float:
        """Seconds per frame (one time code)."""
        return 1.0 / self.stage.time_codes_per_second

    @property
    def release_frames(self) -> list[int]:
        """The run's frames (0-based, sorted, each once) at whose start some cloth's points let go."""
        return sorted({cloth.release_frame for cloth in self.cloths if cloth.release_frame is not None})

    def released_at(self, frame: int) -> Scene:
        """This scene as it runs from ``frame`` (0-based) on: each cloth whose points let go at
        or before it with those points neither pinned nor attached (and its pins' animation
        of the others alone). The same cloths, points and order, so that a state carries over."""
        def released(cloth: ClothMesh) -> ClothMesh:
            if cloth.release_frame is None or cloth.release_frame > frame:
                return cloth
            pinned_kept = ~np.isin(cloth.pinned_points, cloth.released_points)
            attached_kept = ~np.isin(cloth.attached_points, cloth.released_points)
            animation = cloth.pin_animation
            if animation is not None:
                animation = animation.of_points(pinned_kept) if pinned_kept.any() else None
            return dataclasses.replace(cloth, pinned_points=cloth.pinned_points[pinned_kept],
                                       attached_points=cloth.attached_points[attached_kept],
                                       attachment_target=cloth.attachment_target if attached_kept.any() else None,
                                       pin_animation=animation, release_frame=None,
                                       released_points=np.zeros(0, dtype=np.int32))

        return dataclasses.replace(self, cloths=[released(cloth) for cloth in self.cloths])

    @property
    def thickest_cloth(self) -> float:
        """The largest of the cloths' thicknesses [m] (0 with none)."""
        return max((cloth.thickness for cloth in self.cloths), default=0.0)
