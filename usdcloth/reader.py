"""Stage reader: a USD file -> a ``Scene`` of cloth meshes and colliders in SI units.

Reads the composed stage at the start frame. Only prims the schema marks are
converted (triangulated, baked to world space, scaled to metres); everything
else is left alone. ``prim_paths`` restricts the stage to a population mask so
that unrelated heavy subtrees are not even composed.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from . import register_schema
from .coincidence import first_at_each_position
from .errors import UsdClothError, tf_error_detail
from .model import triangle_areas
from .mesh_reading import read_mesh_geometry
from .scene import (MESH_VOLUMES, ClothMesh, Collider, ColliderShape, PinAnimation, Scene, SolverMethod,
                    SolverSettings, StageInfo, Turbulence)
from .skinning import skinned_mesh
from .stitches import cloths_meeting_unstitched

CLOTH_API = "ClothAPI"
COLLIDER_API = "ClothColliderAPI"
SCENE_API = "ClothSceneAPI"
PHYSICS_COLLISION_API = "PhysicsCollisionAPI"

DEFAULT_CLOTH_THICKNESS_M = 0.005
EARTH_GRAVITY = 9.81  # [m/s^2]
DEFAULT_FRAME_COUNT = 48  # frames simulated when the stage authors no time range
_COLLIDER_TYPES = {
    "Plane": ColliderShape.PLANE,
    "Sphere": ColliderShape.SPHERE,
    "Cube": ColliderShape.BOX,
    "Capsule": ColliderShape.CAPSULE,
    "Cylinder": ColliderShape.CYLINDER,
    "Mesh": ColliderShape.MESH,
    "Cone": ColliderShape.FRUSTUM,
    # Two radii (USD 24.03 on); equal ones read as the Capsule and Cylinder they are.
    "Capsule_1": ColliderShape.TAPERED_CAPSULE,
    "Cylinder_1": ColliderShape.FRUSTUM,
    "TetMesh": ColliderShape.MESH,  # its surface triangles (a soft body's, a simulation's cache)
}
# Row order that turns the shape's own axis into the canonical frame's Z, keeping it right-handed.
_AXIS_ROWS = {"X": (1, 2, 0), "Y": (2, 0, 1), "Z": (0, 1, 2)}


@dataclass
class ReadOptions:
    """Command-line overrides; None means "take it from the stage"."""

    frames: tuple[int, int] | None = None
    substeps: int | None = None
    iterations: int | None = None
    method: str | None = None
    contact_strain_limit: bool | None = None
    max_strain: float | None = None
    self_collision: bool | None = None  # every cloth's cloth:selfCollision, over what each authors
    coarse_prolongation: bool | None = None
    prim_paths: tuple[str, ...] | None = None
    finest_substeps: int | None = None  # SolverSettings.finest_substeps: poses for finer runs than the stage's
    strict: bool = True  # raise on the first problem; else record it and skip the prim


def open_stage(path: str, prim_paths=None):
    """Open ``path`` as a USD stage, or raise UsdClothError with one clear line."""
    from pxr import Sdf, Tf, Usd

    register_schema()
    if not os.path.exists(path):
        raise UsdClothError("no such file", file=path)
    if os.path.isdir(path):
        raise UsdClothError("is a folder, not a USD file", file=path)
    try:
        if prim_paths:
            mask = Usd.StagePopulationMask()
            for prim_path in prim_paths:
                if not (Sdf.Path.IsValidPathString(prim_path) and Sdf.Path(prim_path).IsAbsolutePath()
                        and Sdf.Path(prim_path).IsPrimPath()):
                    raise UsdClothError(f"not an absolute prim path: {prim_path!r} (such as /World/Cloth)",
                                        file=path)
                mask.Add(Sdf.Path(prim_path))
            stage = Usd.Stage.OpenMasked(path, mask)
        else:
            stage = Usd.Stage.Open(path)
    except Tf.ErrorException as exc:
        raise UsdClothError(f"cannot open as USD ({tf_error_detail(exc)})", file=path) from None
    if stage is None:
        raise UsdClothError("cannot open as USD", file=path)
    for prim_path in prim_paths or ():
        # A mistyped path masks everything out; say which one, not "no cloth".
        if not stage.GetPrimAtPath(prim_path):
            raise UsdClothError("no such prim on the stage (a --prims path)", file=path, prim=prim_path)
    return stage


def _matrix(gf_matrix) -> np.ndarray:
    return np.array(gf_matrix, dtype=np.float64).reshape(4, 4)


def _transform_points(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Row-vector USD convention: p' = [p, 1] @ M."""
    return points @ matrix[:3, :3] + matrix[3, :3]


class _PrimReader:
    """Reads and validates one prim's attributes, naming file, prim and attribute on error."""

    def __init__(self, file: str, prim, time, worlds: _WorldMatrices | None = None):
        self.file = file
        self.prim = prim
        self.path = str(prim.GetPath())
        self.time = time
        self.worlds = worlds or _WorldMatrices()  # one a stage's read, shared by its prims' readers

    def error(self, message: str, attribute: str | None = None) -> UsdClothError:
        return UsdClothError(message, file=self.file, prim=self.path, attribute=attribute)

    def value(self, name: str):
        attr = self.prim.GetAttribute(name)
        return attr.Get(self.time) if attr else None

    def number(self, name: str, *, minimum: float | None = None, exclusive: bool = False) -> float:
        value = self.value(name)
        if value is None:
            raise self.error("has no value", name)
        value = float(value)
        if not math.isfinite(value):
            raise self.error(f"must be finite, got {value}", name)
        if minimum is not None and (value <= minimum if exclusive else value < minimum):
            relation = ">" if exclusive else ">="
            raise self.error(f"must be {relation} {minimum:g}, got {value:g}", name)
        return value

    def flag(self, name: str) -> bool:
        """A bool attribute's value; anything else (no value, another type) is an error naming it."""
        value = self.value(name)
        if not isinstance(value, bool):
            raise self.error(f"must be a bool, got {value!r}", name)
        return value


def _transform_might_vary(prim) -> bool:
    """Whether the prim's or any ancestor's xformOps are time-sampled."""
    from pxr import UsdGeom

    while prim and not prim.IsPseudoRoot():
        xformable = UsdGeom.Xformable(prim)
        if xformable and xformable.TransformMightBeTimeVarying():
            return True
        prim = prim.GetParent()
    return False


def _sampled_world_matrices(prim, time_codes) -> np.ndarray:
    """World-from-local matrices (K, 4, 4) at each of ``time_codes``, from USD."""
    from pxr import Usd, UsdGeom, Vt

    # One XformCache moved from time to time, and one conversion of all the matrices: the same
    # matrices as ComputeLocalToWorldTransform at each time, about 2x faster (a rig's prim at
    # 15k substep times: 0.40 -> 0.21 s). Through a Vt array, whose buffer numpy copies at once:
    # 6x faster than numpy reading each Gf.Matrix4d (40k matrices 95 -> 14 ms).
    cache = UsdGeom.XformCache()
    matrices = []
    for time in time_codes:
        cache.SetTime(Usd.TimeCode(float(time)))
        matrices.append(cache.GetLocalToWorldTransform(prim))
    return np.array(Vt.Matrix4dArray(matrices), dtype=np.float64).reshape(len(time_codes), 4, 4)


def _times_each(local: np.ndarray, worlds: np.ndarray) -> np.ndarray:
    """local (4, 4) x worlds[k] (K, 4, 4) for each k, the products summed in Gf.Matrix4d's order
    (row i of the result: local[i, 0] worlds[k, 0] + ... + local[i, 3] worlds[k, 3], left to
    right), so that they are XformCache's matrices to the bit."""
    out = np.empty_like(worlds)
    for i in range(4):
        out[:, i] = (local[i, 0] * worlds[:, 0] + local[i, 1] * worlds[:, 1] + local[i, 2] * worlds[:, 2]
                     + local[i, 3] * worlds[:, 3])
    return out


class _WorldMatrices:
    """World-from-local matrices of one stage's prims at many times (one, repeated, for a prim
    that nothing animates), for one read. A prim whose
    own xformOps are static, under an animated ancestor (a rig's colliders under its animated
    root), takes that ancestor's matrices, asked of USD once for all the prims under it, times
    its own static local transforms, multiplied as XformCache multiplies them: the same bits,
    for one call to USD a time instead of one a prim and a time (the cape's three colliders and
    attachment target: the read 0.81 -> 0.48 s at 160 substeps, 3.3 -> 1.2 s at 640)."""

    def __init__(self):
        self._sampled = {}  # (prim path, the times' bytes) -> (K, 4, 4)

    def __call__(self, prim, time_codes) -> np.ndarray:
        from pxr import Usd, UsdGeom

        time_codes = np.asarray(time_codes, dtype=np.float64)
        if not _transform_might_vary(prim):
            still = _matrix(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(float(time_codes[0])))
            return np.repeat(still[None], len(time_codes), 0)
        static_chain = []  # the prim and its static ancestors below the nearest animated one
        animated = prim
        while True:
            xformable = UsdGeom.Xformable(animated)
            if xformable and xformable.TransformMightBeTimeVarying():
                break
            if xformable and xformable.GetResetXformStack():  # its parents' transforms do not reach it
                return self._sample(prim, time_codes)
            static_chain.append(animated)
            animated = animated.GetParent()
        world = self._sample(animated, time_codes)
        start = Usd.TimeCode(float(time_codes[0]))
        for below in reversed(static_chain):
            xformable = UsdGeom.Xformable(below)
            if xformable:  # a prim that is not xformable (a Scope) passes its parent's transform on
                world = _times_each(_matrix(xformable.GetLocalTransformation(start)), world)
        return world

    def _sample(self, prim, time_codes: np.ndarray) -> np.ndarray:
        key = (str(prim.GetPath()), time_codes.tobytes())
        if key not in self._sampled:
            self._sampled[key] = _sampled_world_matrices(prim, time_codes)
        return self._sampled[key]


def _point_indices(reader: _PrimReader, name: str, point_count: int) -> np.ndarray:
    indices = np.asarray(reader.value(name) or [], dtype=np.int64)
    bad = indices[(indices < 0) | (indices >= point_count)]
    if bad.size:
        raise reader.error(f"index {bad[0]} is out of range for {point_count} points", name)
    return np.unique(indices).astype(np.int32)


def _require_finite_transforms(matrices: np.ndarray, times, reader: _PrimReader) -> None:
    """Raise, naming the prim and the first time, where a world matrix (K, 4, 4, at ``times``)
    holds a NaN or an infinity: it would otherwise reach the solver as runaway points."""
    finite = np.isfinite(matrices.reshape(len(matrices), -1)).all(axis=1)
    if not finite.all():
        first = times[int(np.flatnonzero(~finite)[0])]
        raise reader.error(f"its world transform is NaN or infinite at time {float(first):g} "
                           "(the xformOps of it or an ancestor)", "xformOpOrder")


def _rigid_poses(matrices: np.ndarray, pose_times, meters_per_unit: float, reader: _PrimReader,
                 warnings: list[str], axis: str = "Z", follows_scale: bool = False):
    """(rotations (K, 3, 3), translations (K, 3) [m], per-axis scale at the start [m per unit],
    mirror (3,): -1 on the canonical axis a mirroring transform reflects, else 1) of a prim's
    canonical frame (``axis`` on +Z) from its world ``matrices`` at ``pose_times`` (K, 4, 4:
    ``_WorldMatrices``); a single pose when it does not move. An
    animated scale is not followed (a warning says so) unless the caller does (``follows_scale``:
    a mesh takes it into its points, ``_frame_scales``); a mirroring that comes or goes during
    the run (a scale through zero) is an error, as is a NaN or infinite transform."""
    _require_finite_transforms(matrices, pose_times, reader)
    if np.abs(matrices - matrices[0]).max() == 0.0:
        matrices = matrices[:1]
    rotations, translations, scales, mirrors = _canonical_frames(matrices, axis, reader, warnings)
    scale = scales[0] * meters_per_unit
    if not follows_scale and (np.abs(scales * meters_per_unit - scale).max() > 1e-6 * scale.max()):
        warnings.append(f"{reader.path}: animated scale; only its start-frame scale is used")
    mirror = mirrors[0]
    changes = np.flatnonzero(mirrors[:, 0] != mirror[0])  # only the canonical X axis is ever reflected
    if changes.size:
        raise reader.error(f"its transform {'stops' if mirror[0] < 0 else 'starts'} mirroring (a negative scale) "
                           f"at time {pose_times[changes[0]]:g}; a collider or attachment target must keep one "
                           "handedness over the run",
                           "xformOpOrder")
    return rotations, translations * meters_per_unit, scale, mirror


def _read_release(reader: _PrimReader, pinned: np.ndarray, point_count: int, time_codes: np.ndarray,
                  warnings: list[str]) -> tuple[int | None, np.ndarray]:
    """When and which of a cloth's pinned and attached points let go (cloth:releaseTime,
    cloth:releasedPoints): the index of the first frame of the run (``time_codes``; frame k
    runs from time_codes[k] to time_codes[k + 1]) that starts at or after the release time,
    0 where that is the start, and the points' indices (int32, sorted); (None, no points)
    where none let go within the run. A released point neither pinned nor attached is an
    error; a release after the last frame's start, or of a cloth that nothing holds, a
    warning."""
    none = (None, np.zeros(0, dtype=np.int32))
    time = reader.value("cloth:releaseTime")
    time = math.inf if time is None else float(time)
    if math.isnan(time):
        raise reader.error("must be a time code, or inf for never, got nan", "cloth:releaseTime")
    held = np.union1d(pinned, _point_indices(reader, "cloth:attachedPoints", point_count)).astype(np.int32)
    released = _point_indices(reader, "cloth:releasedPoints", point_count)
    loose = np.setdiff1d(released, held)
    if loose.size:
        raise reader.error(f"point {loose[0]} is neither in cloth:pinnedPoints nor in cloth:attachedPoints, so it "
                           "has nothing to let go of", "cloth:releasedPoints")
    if time == math.inf:
        if released.size:
            warnings.append(f"{reader.path}: cloth:releasedPoints is set but cloth:releaseTime is not, so its "
                            "points never let go")
        return none
    if not held.size:
        warnings.append(f"{reader.path}: cloth:releaseTime is set but no point is pinned or attached, so nothing "
                        "lets go")
        return none
    frame = int(np.searchsorted(time_codes[:-1], time, side="left"))
    if frame == len(time_codes) - 1:
        warnings.append(f"{reader.path}: cloth:releaseTime {time:g} is after the last frame's start "
                        f"({time_codes[-2]:g}), so its points never let go")
        return none
    return frame, (released if released.size else held)


def _read_attachment(reader: _PrimReader, point_count: int, pose_times, meters_per_unit: float,
                     warnings: list[str], let_go: np.ndarray | None = None):
    """(attached points, target path, rotations, translations) of a cloth prim, or None;
    ``let_go``: points left out of the attached ones (released at the start)."""
    from pxr import UsdGeom

    attached = _point_indices(reader, "cloth:attachedPoints", point_count)
    if let_go is not None:
        attached = np.setdiff1d(attached, let_go).astype(np.int32)
    relationship = reader.prim.GetRelationship("cloth:attachmentTarget")
    targets = relationship.GetForwardedTargets() if relationship else []
    if attached.size == 0:
        return None
    if len(targets) != 1:
        raise reader.error(f"cloth:attachedPoints needs exactly one target here, found {len(targets)}",
                           "cloth:attachmentTarget")
    target = reader.prim.GetStage().GetPrimAtPath(targets[0])
    if not target or not target.IsA(UsdGeom.Xformable):
        raise reader.error(f"target <{targets[0]}> is not an xformable prim on the stage", "cloth:attachmentTarget")
    if target.HasAPI(CLOTH_API):
        # Cloth-to-cloth attachment (a button on a shirt) would follow the other cloth's simulated
        # surface; only the target prim's transform is followed.
        whose = "its own" if target == reader.prim else f"the cloth <{target.GetPath()}>'s"
        warnings.append(f"{reader.path}: cloth:attachmentTarget is a cloth; the attached points follow {whose} "
                        "transform, not its simulated points")
    applied = target.GetAppliedSchemas()
    if (target.IsA(UsdGeom.PointBased) and COLLIDER_API not in applied and PHYSICS_COLLISION_API not in applied
            and (UsdGeom.Mesh(target).GetPointsAttr().GetNumTimeSamples() > 1 or skinned_mesh(target))):
        # Only a collider's surface is on the device to follow (kernels.attachments.follow_surfaces).
        warnings.append(f"{reader.path}: cloth:attachmentTarget <{target.GetPath()}> is a mesh whose points animate "
                        f"(or that UsdSkel skins) but not a collider, so the attached points follow its transform "
                        f"only, not its surface; apply {COLLIDER_API} to it to follow its surface")
    target_reader = _PrimReader(reader.file, target, reader.time, reader.worlds)
    rotations, translations, _, _ = _rigid_poses(reader.worlds(target, pose_times), pose_times, meters_per_unit,
                                                 target_reader, warnings)
    return attached, str(target.GetPath()), rotations, translations


# What the reader takes at the start frame only, besides the cloth: namespace: a shape's size and
# a mesh's topology. (Points, transforms and velocities are read where they animate.)
_START_FRAME_ATTRIBUTES = ("radius", "radiusTop", "radiusBottom", "height", "size", "axis", "faceVertexCounts",
                           "faceVertexIndices", "holeIndices", "orientation", "tetVertexIndices",
                           "surfaceFaceVertexIndices")
# The cloth: attributes read at every substep, time samples and all.
_ANIMATED_ATTRIBUTES = ("cloth:wind",)


def _warn_of_animated_attributes(reader: _PrimReader, warnings: list[str]) -> None:
    """Warn, naming them, of the prim's attributes that the reader takes at the start frame
    only (the cloth: namespace's and _START_FRAME_ATTRIBUTES) but whose time samples differ
    from that value: an animated cloth:pinnedPoints releasing pins (pointed to cloth:releaseTime),
    a growing sphere's radius, a mesh whose topology changes. (An export that samples every attribute at every frame with
    one value is not warned of.)"""
    changing = []
    for attribute in reader.prim.GetAttributes():
        name = attribute.GetName()
        if name in _ANIMATED_ATTRIBUTES:
            continue
        if not (name.startswith("cloth:") or name in _START_FRAME_ATTRIBUTES) or attribute.GetNumTimeSamples() < 2:
            continue
        start = attribute.Get(reader.time)
        samples = attribute.GetTimeSamples()
        as_array = hasattr(start, "__len__") and not isinstance(start, str)
        for time in samples:
            value = attribute.Get(time)
            same = (np.array_equal(np.asarray(value), np.asarray(start)) if as_array else value == start)
            if not same:
                changing.append(name)
                break
    if changing:
        names = ", ".join(changing)
        verb, value = ("is", "its value") if len(changing) == 1 else ("are", "their values")
        hint = ""
        if {"cloth:pinnedPoints", "cloth:attachedPoints"} & set(changing):
            hint = "; to let pins go partway, set cloth:releaseTime (and cloth:releasedPoints)"
        warnings.append(f"{reader.path}: {names} {verb} animated; only {value} at the start frame "
                        f"({float(reader.time):g}) {'is' if len(changing) == 1 else 'are'} used{hint}")


def _beyond_round_off(change: np.ndarray, magnitude: float) -> bool:
    """Whether ``change`` (stage units) passes 4 float32 steps at ``magnitude``: USD
    interpolates point3f values in float32, so an animation that stands still may move its
    points by a few steps."""
    return bool(change.size and np.abs(change).max() > 4 * float(np.spacing(np.float32(magnitude))))


def _pin_animation(reader: _PrimReader, pinned: np.ndarray, local_points: np.ndarray, time_codes, pose_times,
                   meters_per_unit: float) -> PinAnimation | None:
    """Where a cloth's pinned points are over the run (``PinAnimation``), where their authored
    place moves (the prim's or an ancestor's transform, or its points, animate): pins follow
    the animation, as a DCC's pins follow a moved or skinned mesh. None where nothing moves
    them beyond float32 round-off. The points are read at each frame of ``time_codes``, the
    transform at every one of ``pose_times``; the point count must stay the same."""
    from pxr import UsdGeom

    if pinned.size == 0:
        return None
    attribute = UsdGeom.Mesh(reader.prim).GetPointsAttr()
    points_animate = attribute.GetNumTimeSamples() > 1
    if not points_animate and not _transform_might_vary(reader.prim):
        return None
    frames = [local_points[pinned]]  # one frame where only the transform moves them
    if points_animate:
        frames = []
        for time, points in _points_each_frame(reader, time_codes, "a cloth"):
            if not np.isfinite(points[pinned]).all():
                raise reader.error(f"a pinned point is NaN or infinite at time {time:g}", "points")
            frames.append(points[pinned])
    matrices = reader.worlds(reader.prim, pose_times)
    _require_finite_transforms(matrices, pose_times, reader)
    local_frames = np.stack(frames)

    def moves(values: np.ndarray) -> bool:
        return _beyond_round_off(values - values[0], np.abs(values).max())

    if not moves(local_frames) and not moves(matrices):
        return None
    if not moves(local_frames):
        local_frames = local_frames[:1]
    as_float32 = local_frames.astype(np.float32)
    if np.array_equal(as_float32, local_frames):  # authored point3f: half the memory, the same values
        local_frames = as_float32
    return PinAnimation(local_frames, matrices, meters_per_unit, (len(pose_times) - 1) // (len(time_codes) - 1))


# How far past the start a cloth's starting velocity is read from its animation [frames]: a
# forward difference, the same at any substeps (a finer run, or a report's reference, starts
# the same); over a hundredth of a frame a turn of 216 deg/s is off its derivative by
# omega^2 h r / 2 = 4 mm/s at 1.4 m, and USD's float32 interpolation of points by 1e-3 of
# a motion of 0.05 m/s at 1 m.
START_VELOCITY_FRAMES = 0.01


def _start_velocities(reader: _PrimReader, local_points: np.ndarray, start_matrix: np.ndarray,
                      meters_per_unit: float, time_codes_per_second: float) -> tuple[np.ndarray, str]:
    """A cloth's world velocities [m/s] at the start and where they come from: its authored
    ``velocities`` ("authored"); else, where its transform (or an ancestor's) or its points
    animate, the motion that animation gives each point at the start ("animation"): its place
    START_VELOCITY_FRAMES after the start (USD interpolating the transform and the points)
    less its place at the start, over that time. So a cloth that rides a moving prim (a banner
    pinned under a driving float, a garment on a running character) starts moving with it,
    not at rest for its pins to yank; authored velocities of zero start it at rest. Else zero
    ("none")."""
    from pxr import UsdGeom

    authored = UsdGeom.Mesh(reader.prim).GetVelocitiesAttr().Get(reader.time)
    if authored is not None and len(authored) == len(local_points):
        local_velocities = np.asarray(authored, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(local_velocities).all():
            raise reader.error("velocities are NaN or infinite", "velocities")
        return local_velocities @ start_matrix[:3, :3] * meters_per_unit, "authored"
    still = np.zeros_like(local_points)
    points_animate = UsdGeom.Mesh(reader.prim).GetPointsAttr().GetNumTimeSamples() > 1
    if not (points_animate or _transform_might_vary(reader.prim)):
        return still, "none"
    then = float(reader.time) + START_VELOCITY_FRAMES
    later_local = local_points
    if points_animate:
        (_, _), (_, later_local) = _points_each_frame(reader, [reader.time, then], "a cloth")
    later_matrix = reader.worlds(reader.prim, np.array([then]))[0]
    _require_finite_transforms(later_matrix[None], [then], reader)
    start, later = _transform_points(local_points, start_matrix), _transform_points(later_local, later_matrix)
    moved = later - start
    if not _beyond_round_off(moved, max(np.abs(start).max(), np.abs(later).max())):
        return still, "none"  # an animation that stands still, not a velocity
    return moved * meters_per_unit * time_codes_per_second / START_VELOCITY_FRAMES, "animation"


def _riding_velocities(reader: _PrimReader, points: np.ndarray, target_path: str, meters_per_unit: float,
                       time_codes_per_second: float) -> tuple[np.ndarray, str]:
    """World velocities [m/s] of a cloth's ``points`` [m] (n, 3) riding rigidly with its
    attachment target (the rotation and translation of its canonical frame, as the attached
    points follow it): each point's place START_VELOCITY_FRAMES after the start less its
    place now, over that time, and "attachment"; zero and "none" where the target stands
    still then. So a cape attached to a character already turning at the start rides along
    instead of being yanked from rest by its attached points."""
    target = reader.prim.GetStage().GetPrimAtPath(target_path)
    times = np.array([float(reader.time), float(reader.time) + START_VELOCITY_FRAMES])
    target_reader = _PrimReader(reader.file, target, reader.time, reader.worlds)
    rotations, translations, _, _ = _rigid_poses(reader.worlds(target, times), times, meters_per_unit, target_reader,
                                                 [])  # its warnings are the attachment's, given once already
    still = np.zeros_like(points)
    if len(rotations) < 2:
        return still, "none"
    local = (points - translations[0]) @ rotations[0]  # R0^T (p - t0), row by row
    moved = local @ rotations[1].T + translations[1] - points
    if not _beyond_round_off(moved, np.abs(points).max()):
        return still, "none"
    return moved * time_codes_per_second / START_VELOCITY_FRAMES, "attachment"


# Attached points whose nearest surface vertices fit a deforming target's start motion (evenly
# spaced among them): enough for a rigid fit, few enough to search every vertex for each.
RIDING_FIT_POINTS = 64
RIDING_FIT_NEIGHBOURS = 4  # the surface vertices nearest each of them that the fit takes


def _ride_a_deforming_target(cloth: ClothMesh, colliders: list[Collider], pose_substeps: int, frame_dt: float):
    """Where ``cloth`` is attached to a deforming mesh collider (a UsdSkel-skinned character, a
    soft body) and nothing else sets its start (no velocities, no animation of its own, no pin):
    its ``velocities`` [m/s] riding with the rigid motion that best fits the first frame's motion
    of the RIDING_FIT_NEIGHBOURS surface vertices nearest each of its attached points (Kabsch; a
    translation alone where those vertices lie on a line), as the solver moves the surface, linearly over the frame
    (``frame_dt`` [s]); "attachment" (in place of the target transform's alone). A cape attached
    to a skinned character already walking at the start rides along instead of being yanked
    from rest."""
    # "attachment" from the target's transform alone (``_riding_velocities``) gives way to the surface's motion.
    if cloth.velocities_source not in ("none", "attachment") or len(cloth.pinned_points) \
            or not len(cloth.attached_points):
        return
    target = next((c for c in colliders if c.path == cloth.attachment_target and c.deforming), None)
    if target is None or len(target.mesh_point_frames) < 2:
        return

    def world(frame: int) -> np.ndarray:
        pose = min(frame * pose_substeps, len(target.rotations) - 1)
        return target.mesh_point_frames[frame].astype(np.float64) @ target.rotations[pose].T + target.translations[pose]

    start, then = world(0), world(1)
    attached = cloth.points[cloth.attached_points]
    attached = attached[np.linspace(0, len(attached) - 1, min(len(attached), RIDING_FIT_POINTS)).astype(int)]
    # Each attached point's few nearest vertices: a surface patch, not a line, even on a coarse mesh.
    near = min(RIDING_FIT_NEIGHBOURS, len(start))
    nearest = np.unique(np.concatenate([np.argpartition(((start - p) ** 2).sum(axis=1), near - 1)[:near]
                                        for p in attached]))
    before, after = start[nearest], then[nearest]
    centre_before, centre_after = before.mean(axis=0), after.mean(axis=0)
    u, singular, vt = np.linalg.svd((before - centre_before).T @ (after - centre_after))
    rotation = np.eye(3)
    if len(nearest) >= 3 and singular[1] > 1e-9 * singular[0]:  # not on a line: a rotation is fixed too
        flip = np.sign(np.linalg.det(vt.T @ u.T))
        rotation = vt.T @ np.diag([1.0, 1.0, flip]) @ u.T
    moved = (cloth.points - centre_before) @ rotation.T + centre_after - cloth.points
    if _beyond_round_off(moved, np.abs(cloth.points).max()):
        cloth.velocities, cloth.velocities_source = moved / frame_dt, "attachment"
    else:
        cloth.velocities, cloth.velocities_source = np.zeros_like(cloth.points), "none"


def _read_cloth(reader: _PrimReader, meters_per_unit: float, time_codes, pose_times, time_codes_per_second: float,
                warnings: list[str], prototype=None, self_collision: bool | None = None) -> ClothMesh:
    """Read a cloth prim (``prototype``: the (root, PointInstancer) pair whose prototype it is,
    ``_prototype_of``, if any: an error; ``self_collision``: over its cloth:selfCollision
    where not None)."""
    from pxr import UsdGeom

    if not reader.prim.IsA(UsdGeom.Mesh):
        type_name = reader.prim.GetTypeName() or "typeless prim"
        raise reader.error(f"{CLOTH_API} is applied to a {type_name}; cloth must be a Mesh")
    if prototype is not None:
        raise reader.error(f"is a prototype of the PointInstancer <{prototype[1]}>, whose instances cannot be "
                           "simulated one by one; simulate a copy of it outside the instancer")
    if reader.prim.IsInstanceProxy():
        instance = reader.prim.GetParent()
        while not instance.IsInstance():
            instance = instance.GetParent()
        raise reader.error(f"is inside the instance <{instance.GetPath()}>, whose prims no layer can override, so "
                           f"its simulated points could not be written; make <{instance.GetPath()}> not "
                           "instanceable (instanceable = false) to simulate this cloth")
    skin = skinned_mesh(reader.prim)
    if skin is not None:
        raise reader.error(f"is skinned by UsdSkel (bound to <{skin.skeleton_prim.GetPath()}>), so the cache's points "
                           "would be skinned again when it plays; simulate a copy without the skel binding, or bake "
                           "its skinning into points", "skel:skeleton")
    _warn_of_animated_attributes(reader, warnings)
    face_notes = []
    local_points, triangles = read_mesh_geometry(reader, notes=face_notes)
    world_from_local = reader.worlds(reader.prim, time_codes)
    _require_finite_transforms(world_from_local, time_codes, reader)
    start_matrix = world_from_local[0]
    points = _transform_points(local_points, start_matrix) * meters_per_unit
    velocities, velocities_source = _start_velocities(reader, local_points, start_matrix, meters_per_unit,
                                                      time_codes_per_second)

    pinned = _point_indices(reader, "cloth:pinnedPoints", len(points))
    release_frame, released = _read_release(reader, pinned, len(points), time_codes, warnings)
    if release_frame == 0:  # let go at or before the start: simulated from it
        pinned = np.setdiff1d(pinned, released).astype(np.int32)
        release_frame, released = None, np.zeros(0, dtype=np.int32)
    pin_animation = _pin_animation(reader, pinned, local_points, time_codes, pose_times, meters_per_unit)
    attachment = _read_attachment(reader, len(points), pose_times, meters_per_unit, warnings,
                                  let_go=released if release_frame is None else None)
    if velocities_source == "none" and attachment is not None and pinned.size == 0:
        velocities, velocities_source = _riding_velocities(reader, points, attachment[1], meters_per_unit,
                                                           time_codes_per_second)
    thickness = reader.number("cloth:thickness")
    cloth = ClothMesh(
        path=reader.path,
        points=points,
        velocities=velocities,
        velocities_source=velocities_source,
        face_notes=tuple(face_notes),
        filtered_paths=_filtered_paths(reader.prim),
        triangles=triangles,
        pinned_points=pinned,
        pin_animation=pin_animation,
        density=reader.number("cloth:density", minimum=0.0, exclusive=True),
        stretch_compliance=reader.number("cloth:stretchCompliance", minimum=0.0),
        bend_compliance=reader.number("cloth:bendCompliance", minimum=0.0),
        damping=reader.number("cloth:damping", minimum=0.0),
        thickness=DEFAULT_CLOTH_THICKNESS_M if thickness < 0 else thickness * meters_per_unit,
        friction=reader.number("cloth:friction", minimum=0.0),
        drag=reader.number("cloth:drag", minimum=0.0),
        lift=reader.number("cloth:lift", minimum=0.0),
        self_collision=bool(reader.value("cloth:selfCollision")) if self_collision is None else self_collision,
        weld_coincident=bool(reader.value("cloth:weldCoincidentPoints")),
        release_frame=release_frame,
        released_points=released,
        world_from_local=world_from_local,
        authored_normals=tuple((attribute.GetName(), str(attribute.GetTypeName()))
                               for attribute in map(reader.prim.GetAttribute, ("normals", "primvars:normals"))
                               if attribute and attribute.HasAuthoredValue()),
    )
    if attachment is not None:
        (cloth.attached_points, cloth.attachment_target, cloth.attachment_rotations,
         cloth.attachment_translations) = attachment
    if cloth.self_collision:
        _warn_of_a_thick_self_collision(cloth, warnings)
    _warn_of_loose_points(reader.path, local_points, triangles, pinned, warnings, cloth.weld_coincident)
    return cloth


def _warn_of_loose_points(path: str, points: np.ndarray, triangles: np.ndarray, pinned: np.ndarray,
                          warnings: list[str], welded: bool = False) -> None:
    """Warn where a cloth's points are on no face (hole faces left out) and not pinned: they
    fall as free points, taking the extent with them (leftovers of modelling). And, unless
    ``welded`` (cloth:weldCoincidentPoints stitches them), where its faces use two points at
    exactly one position: they share no edge, so the cloth is in pieces there and its panels
    come apart (a seam left unwelded, as an export that splits points at UV seams or a set of
    panels combined into one mesh leaves it)."""
    used = np.zeros(len(points), dtype=bool)
    used[triangles.ravel()] = True
    unheld = ~used
    unheld[pinned] = False
    loose = np.flatnonzero(unheld)
    if loose.size:
        warnings.append(f"{path}: {loose.size} of its points are on no face (point {loose[0]} first), so they fall as "
                        "free points of the cloth's mean mass; delete them in the DCC, or pin them")
    first = first_at_each_position(points)
    unwelded = np.flatnonzero(used & used[first] & (first != np.arange(len(points))))
    if unwelded.size and not welded:
        k = unwelded[0]
        warnings.append(f"{path}: {unwelded.size} of its points lie exactly on others of its points (point {k} on "
                        f"point {first[k]}), whose faces do not connect to theirs: the cloth is in pieces there and "
                        "comes apart; weld them in the DCC where they are one seam, or set "
                        "cloth:weldCoincidentPoints to stitch them")


# Self-collision's contact distance (twice the thickness, cloth against cloth) past this many of
# a cloth's typical edges gets a warning: each point then tests every triangle within it, so
# the cost grows with its square (an H200: 3x a frame at 0.6 edges, 13x at 2.6, 73x at 5).
THICK_SELF_COLLISION_EDGES = 2.0


def _warn_of_a_thick_self_collision(cloth: ClothMesh, warnings: list[str]) -> None:
    """Warn where a self-colliding cloth's contact distance spans more than
    THICK_SELF_COLLISION_EDGES of its typical edges (sqrt(2 A) of its median triangle area A,
    a grid's edge)."""
    areas = triangle_areas(cloth.points, cloth.triangles)
    edge = float(np.sqrt(2.0 * np.median(areas))) if len(areas) else 0.0
    contact = 2.0 * cloth.thickness
    if edge > 0.0 and contact > THICK_SELF_COLLISION_EDGES * edge:
        warnings.append(f"{cloth.path}: cloth:selfCollision keeps {1000 * contact:.3g} mm between layers, "
                        f"{contact / edge:.1f}x its edges ({1000 * edge:.3g} mm): each point tests every triangle "
                        f"that near (slow); a cloth:thickness near half an edge keeps it cheap")


# A transform's rows (normalised) further than ORTHOGONAL_ROWS from orthogonal are replaced by
# their nearest rotation; further than SHEAR_WARNED, the prim is warned of as sheared. A
# PointInstancer's half-precision orientations alone leave rows up to 1.2e-3 from orthogonal
# (the worst of 20,000 random ones; 0.5e-6 to 3.5e-4 for the stones sample's 14), a shear no
# one authored; double-precision rotations stay within ~1e-15.
ORTHOGONAL_ROWS = 1e-7
SHEAR_WARNED = 3e-3


def _canonical_frames(matrices: np.ndarray, axis: str, reader: _PrimReader, warnings: list[str]):
    """Split world matrices (K, 4, 4) into rotations (K, 3, 3: columns = canonical axes),
    translations (K, 3), per-axis scales (K, 3) and mirrors (K, 3: canonical order, -1 on a
    reflected axis), all K at once (a pose a substep: an animated rig's collider has
    thousands, at ~160 us each one by one).

    The canonical frame puts the shape's ``axis`` on +Z. Shear is not supported. A mirroring
    transform (a negative determinant, as a rig's mirrored prop has) becomes a proper rotation
    and a reflection of the canonical X axis, which every analytic shape is symmetric in (each
    is centred on its origin, and X is never its ``axis``) and a mesh's points take
    (``_read_collider``).
    """
    linear = matrices[:, :3, :3]
    scales = np.linalg.norm(linear, axis=2)
    if np.any(scales < 1e-12):
        raise reader.error("has a zero scale", "xformOpOrder")
    rows = linear / scales[:, :, None]
    off_orthogonal = np.abs(rows @ rows.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    skewed = off_orthogonal > ORTHOGONAL_ROWS
    if skewed.any():
        u, _, vt = np.linalg.svd(rows[skewed])
        rows[skewed] = u @ vt
    if (off_orthogonal > SHEAR_WARNED).any():
        warnings.append(f"{reader.path}: sheared transform; the collider uses its nearest rotation")
    order = list(_AXIS_ROWS[axis])
    mirrors = np.ones((len(matrices), 3))
    mirrored = np.linalg.det(rows) < 0
    rows[mirrored, order[0]] *= -1.0
    mirrors[mirrored, 0] = -1.0
    return rows[:, order].transpose(0, 2, 1).copy(), matrices[:, 3, :3].copy(), scales[:, order], mirrors


def _frame_scales(frame_matrices: np.ndarray, meters_per_unit: float, mirror: np.ndarray) -> np.ndarray:
    """A mesh collider's per-axis scale at each frame [m per unit] (F, 3), negative on a
    mirrored axis: the lengths of the rows of its world matrix at each frame (F, 4, 4), as
    ``_canonical_frames`` takes them."""
    return np.linalg.norm(frame_matrices[:, :3, :3], axis=2) * (meters_per_unit * mirror)


def _skinned_frames(reader: _PrimReader, rest_points: np.ndarray, frame_times: np.ndarray,
                    frame_matrices: np.ndarray):
    """(a mesh collider's points (F, n, 3) at every frame, in its own space [stage units], its
    blend shapes applied, the path of the Skeleton that skins it) where UsdSkel skins it
    (``skinning.skinned_mesh``: a character's body, its ``points`` the bind pose); (None, None)
    where it does not."""
    skin = skinned_mesh(reader.prim)
    if skin is None:
        return None, None
    try:
        frames = skin.local_points(rest_points, frame_times, frame_matrices)
    except ValueError as exc:
        raise reader.error(str(exc), "skel:skeleton") from None
    if not np.isfinite(frames).all():
        raise reader.error("its skinned points are NaN or infinite (its Skeleton's or SkelAnimation's transforms)",
                           "skel:skeleton")
    return frames, str(skin.skeleton_prim.GetPath())


def _deforming_points(reader: _PrimReader, frame_times: np.ndarray, frame_scales: np.ndarray,
                      skinned: np.ndarray | None = None):
    """A mesh collider's points at every frame ([m], canonical frame: each frame's points times
    that frame's ``frame_scales``, ``_frame_scales``), or None when neither its points nor its
    scale is animated. ``skinned``: its points at every frame where UsdSkel skins it
    (``_skinned_frames``), which then deform it where they move. The topology must not change.
    Kept in float32, as the device takes them (half the host memory of float64: a 200k-point
    character over 240 frames 576 MB instead of 1.15 GB), each frame rounded once from float64."""
    from pxr import UsdGeom

    attribute = UsdGeom.Mesh(reader.prim).GetPointsAttr()
    scale_animates = np.abs(frame_scales - frame_scales[0]).max() > 1e-6 * np.abs(frame_scales[0]).max()
    if skinned is not None:
        moves = np.abs(skinned - skinned[0]).max() > 1e-6 * max(np.abs(skinned[0]).max(), 1e-30)
        return (skinned * frame_scales[:, None, :]).astype(np.float32) if moves or scale_animates else None
    if attribute.GetNumTimeSamples() < 2 and not scale_animates:
        return None
    frames = None
    for k, ((time, points), scale) in enumerate(zip(_points_each_frame(reader, frame_times, "a deforming collider"),
                                                    frame_scales)):
        if not np.isfinite(points).all():
            raise reader.error(f"NaN or infinite points at time {time:g}", "points")
        if frames is None:
            frames = np.empty((len(frame_times),) + points.shape, dtype=np.float32)
        frames[k] = points * scale
    return frames


def _points_each_frame(reader: _PrimReader, frame_times, what: str):
    """(time, the mesh's points (n, 3) float64, stage units, its own space) at each of
    ``frame_times``, as USD interpolates them; a point count other than the first frame's is
    an error naming the time (``what``, "a deforming collider" or "a cloth", needs a fixed
    topology)."""
    from pxr import UsdGeom

    attribute = UsdGeom.Mesh(reader.prim).GetPointsAttr()
    count = None
    for time in frame_times:
        points = attribute.Get(float(time))
        points = np.asarray(points if points is not None else [], dtype=np.float64).reshape(-1, 3)
        if count is not None and len(points) != count:
            raise reader.error(f"the point count changes at time {time:g} ({count} -> {len(points)}); "
                               f"{what} needs a fixed topology", "points")
        count = len(points)
        yield time, points


def _at_frames(pose_values: np.ndarray, pose_times: np.ndarray, frame_times: np.ndarray) -> np.ndarray:
    """The rows of ``pose_values`` (one a time of ``pose_times``) at ``frame_times``: every
    frame is a pose time (``read_stage``: the run's whole frames, pose times a whole number of
    substeps apart), so this reads them off rather than asking USD again."""
    return pose_values[::(len(pose_times) - 1) // (len(frame_times) - 1)]


def _read_collider(reader: _PrimReader, meters_per_unit: float, pose_times: np.ndarray,
                   warnings: list[str], frame_times: np.ndarray, instance=None) -> Collider | None:
    """Read a collider; its pose is sampled at every substep boundary in
    ``pose_times`` (USD interpolates between time samples) and kept as one pose
    when it does not move; a mesh's points, where they or its scale animate, at
    every frame of ``frame_times``. ``instance``: (name, world matrices at ``pose_times``)
    of one instance of a PointInstancer's prototype (the prim read is the prototype's),
    instead of the prim's own path and transform."""
    type_name = reader.prim.GetTypeName()
    shape = _COLLIDER_TYPES.get(type_name)
    if shape is None:
        warnings.append(f"{reader.path}: {type_name or 'typeless prim'} colliders are not supported; skipped")
        return None
    _warn_of_animated_attributes(reader, warnings)
    mesh_volume = "auto"
    if reader.prim.HasAPI(COLLIDER_API):
        thickness = reader.number("cloth:collider:thickness", minimum=0.0)
        friction = reader.number("cloth:collider:friction", minimum=0.0)
        if shape == ColliderShape.MESH:
            mesh_volume = reader.value("cloth:collider:meshVolume") or "auto"
            if mesh_volume not in MESH_VOLUMES:
                raise reader.error(f"must be one of {', '.join(MESH_VOLUMES)}, got {mesh_volume!r}",
                                   "cloth:collider:meshVolume")
    else:  # UsdPhysics CollisionAPI alone: the schema's fallbacks
        thickness, friction = 0.0, 0.5
    axis = "Z" if shape in (ColliderShape.BOX, ColliderShape.MESH) else (reader.value("axis") or "Z")
    name, pose_matrices = instance or (reader.path, reader.worlds(reader.prim, pose_times))
    rotations, translations, scale, mirror = _rigid_poses(pose_matrices, pose_times, meters_per_unit, reader,
                                                          warnings, axis, follows_scale=shape == ColliderShape.MESH)

    # Scales within this share of each other count as one: a PointInstancer's half-precision
    # orientations alone make them differ by ~2e-4.
    uniform = 1e-3

    def radial_scale():
        if abs(scale[0] - scale[1]) > uniform * max(scale[0], scale[1]):
            warnings.append(f"{reader.path}: non-uniform scale across the axis; the radius uses the larger one")
        return max(scale[0], scale[1])

    mesh_points = mesh_triangles = mesh_point_frames = skinned_by = None
    face_notes = []
    if shape == ColliderShape.SPHERE:
        if np.ptp(scale) > uniform * scale.max():
            warnings.append(f"{reader.path}: non-uniform scale on a Sphere; the radius uses the largest")
        dimensions = (reader.number("radius", minimum=0.0, exclusive=True) * scale.max(), 0.0, 0.0)
    elif shape == ColliderShape.BOX:
        dimensions = 0.5 * reader.number("size", minimum=0.0, exclusive=True) * scale
    elif shape in (ColliderShape.CAPSULE, ColliderShape.CYLINDER):
        radius = reader.number("radius", minimum=0.0, exclusive=True)
        height = reader.number("height", minimum=0.0)
        dimensions = (radius * radial_scale(), 0.5 * height * scale[2], 0.0)
    elif shape in (ColliderShape.FRUSTUM, ColliderShape.TAPERED_CAPSULE):
        shape, dimensions = _two_radii_shape(reader, type_name, radial_scale(), scale[2])
    elif shape == ColliderShape.MESH:
        local_points, mesh_triangles = read_mesh_geometry(reader, drop_repeated_faces=True, notes=face_notes)
        frame_matrices = _at_frames(pose_matrices, pose_times, frame_times)
        skinned, skinned_by = (None, None) if instance else _skinned_frames(reader, local_points, frame_times,
                                                                             frame_matrices)
        if skinned is not None:
            local_points = skinned[0]  # the start frame's pose, not the bind pose
        # Canonical frame = local axes, scale and mirroring baked in; a reflection turns the
        # faces inside out, so they are wound the other way to keep their normals outward.
        mesh_points = local_points * scale * mirror
        if mirror[0] < 0:
            mesh_triangles = mesh_triangles[:, [0, 2, 1]]
        # An animated scale makes a deforming mesh, as animated or skinned points do.
        frame_scales = _frame_scales(frame_matrices, meters_per_unit, mirror)
        mesh_point_frames = _deforming_points(reader, frame_times, frame_scales, skinned)
        dimensions = (0.0, 0.0, 0.0)
    else:
        dimensions = (0.0, 0.0, 0.0)
    return Collider(
        path=name,
        shape=shape,
        rotations=rotations,
        translations=translations,
        dimensions=np.asarray(dimensions, dtype=np.float64),
        thickness=thickness * meters_per_unit,
        friction=friction,
        mesh_points=mesh_points,
        mesh_triangles=mesh_triangles,
        mesh_point_frames=mesh_point_frames,
        mesh_volume=mesh_volume,
        skinned_by=skinned_by,
        face_notes=tuple(face_notes),
        filtered_paths=_filtered_paths(reader.prim),
    )


def _two_radii_shape(reader: _PrimReader, type_name: str, radial_scale: float, axial_scale: float):
    """(shape, dimensions [m]) of a Cone, Cylinder_1 or Capsule_1: a frustum or tapered capsule
    (bottom radius, top radius, half height or spine), the bottom at -height / 2 along its axis;
    the Cylinder or Capsule it is where its two radii are equal (radius, half height, 0); a Cone
    is a frustum whose top radius is 0. Scales [m per unit] across and along the axis (a
    tapered capsule's ends stay spheres under an uneven one, as a Capsule's do)."""
    height = reader.number("height", minimum=0.0)
    if type_name == "Cone":
        bottom, top = reader.number("radius", minimum=0.0, exclusive=True), 0.0
    else:
        bottom, top = reader.number("radiusBottom", minimum=0.0), reader.number("radiusTop", minimum=0.0)
        if max(bottom, top) <= 0.0:
            raise reader.error("radiusBottom and radiusTop are both 0; one must be > 0", "radiusBottom")
        if bottom == top:
            round_ends = type_name == "Capsule_1"
            return (ColliderShape.CAPSULE if round_ends else ColliderShape.CYLINDER,
                    (bottom * radial_scale, 0.5 * height * axial_scale, 0.0))
    shape = ColliderShape.TAPERED_CAPSULE if type_name == "Capsule_1" else ColliderShape.FRUSTUM
    return shape, (bottom * radial_scale, top * radial_scale, 0.5 * height * axial_scale)


def _resolve_frames(stage, file: str, options: ReadOptions, warnings: list[str]) -> tuple[int, int]:
    """The run's first and last frames: ``--frames``, else the stage's authored range, else
    DEFAULT_FRAME_COUNT frames from the start (from 1 where none is authored). An authored
    range of one frame (a layout's) or one whose end comes before its start gets the default
    count too, with a warning, since a run needs frames to step."""
    if options.frames is not None:
        first, last = options.frames
    elif stage.HasAuthoredTimeCodeRange() and stage.GetEndTimeCode() > stage.GetStartTimeCode():
        first, last = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    else:
        first = stage.GetStartTimeCode() if stage.HasAuthoredTimeCodeRange() else 1
        last = first + DEFAULT_FRAME_COUNT - 1
        if stage.HasAuthoredTimeCodeRange():
            authored = f"{stage.GetStartTimeCode():g}:{stage.GetEndTimeCode():g}"
            warnings.append(f"the stage's time range {authored} has no frame to step to; simulating "
                            f"{first:g}:{last:g} ({DEFAULT_FRAME_COUNT} frames; --frames chooses others)")
    if int(first) != first or int(last) != last:
        raise UsdClothError(f"frame range {first}:{last} must be whole time codes", file=file)
    if last <= first:
        raise UsdClothError(f"frame range {first:g}:{last:g} is empty; the last frame must follow the first",
                            file=file)
    return int(first), int(last)


def _resolve_gravity(physics_scene_prim, file: str, meters_per_unit: float, up_axis: str) -> np.ndarray:
    """Gravity [m/s^2] of a PhysicsScene prim, or earth gravity against upAxis when there is none."""
    from pxr import UsdPhysics

    up = np.array([0.0, 1.0, 0.0]) if up_axis == "Y" else np.array([0.0, 0.0, 1.0])
    if physics_scene_prim is None:
        return -up * EARTH_GRAVITY + 0.0
    physics_scene = UsdPhysics.Scene(physics_scene_prim)
    prim_path = str(physics_scene_prim.GetPath())
    direction = np.array(physics_scene.GetGravityDirectionAttr().Get(), dtype=np.float64)
    magnitude = physics_scene.GetGravityMagnitudeAttr().Get()
    if not np.isfinite(direction).all():
        raise UsdClothError("must be finite", file=file, prim=prim_path, attribute="physics:gravityDirection")
    norm = np.linalg.norm(direction)
    unit = direction / norm if norm > 0 else -up
    # -inf is UsdPhysics' sentinel for "earth gravity".
    if magnitude is None or (math.isinf(magnitude) and magnitude < 0):
        magnitude_si = EARTH_GRAVITY
    elif not math.isfinite(magnitude):
        raise UsdClothError("must be finite", file=file, prim=prim_path, attribute="physics:gravityMagnitude")
    else:
        magnitude_si = magnitude * meters_per_unit
    return unit * magnitude_si + 0.0  # + 0.0: no negative zeros in reports


def _resolve_settings(stage, file: str, options: ReadOptions, scene_prims, gravity,
                      warnings: list[str]) -> SolverSettings:
    settings = SolverSettings(gravity=gravity)
    if len(scene_prims) > 1:
        raise UsdClothError(f"{SCENE_API} is applied to {len(scene_prims)} prims "
                            f"({', '.join(str(p.GetPath()) for p in scene_prims[:3])}); apply it to one",
                            file=file)
    if scene_prims:
        reader = _PrimReader(file, scene_prims[0], stage.GetStartTimeCode())
        _warn_of_animated_attributes(reader, warnings)
        settings.substeps = int(reader.number("cloth:substeps", minimum=1))
        settings.iterations = int(reader.number("cloth:iterations", minimum=1))
        method = reader.value("cloth:solver")
        if method not in SolverMethod.ALL:
            raise reader.error(f"must be one of {', '.join(SolverMethod.ALL)}, got {method!r}", "cloth:solver")
        settings.method = str(method)
        settings.contact_strain_limit = reader.flag("cloth:contactStrainLimit")
        settings.coarse_prolongation = reader.flag("cloth:coarseProlongation")
        settings.max_strain = reader.number("cloth:maxStrain", minimum=0.0)
    for name in ("substeps", "iterations", "method", "contact_strain_limit", "max_strain", "coarse_prolongation",
                 "finest_substeps"):
        override = getattr(options, name)
        if override is not None:
            setattr(settings, name, override)
    return settings


def _read_air(stage, file: str, scene_prims, pose_times: np.ndarray, meters_per_unit: float):
    """The air on the ClothSceneAPI prim: its velocity [m/s] (cloth:wind, stage units per second),
    (K, 3), at each of ``pose_times`` where it is time-sampled, else one row (zeros without the
    prim), and its eddies (cloth:windTurbulence, cloth:windEddySize [stage units], cloth:windSeed)
    as a ``Turbulence``."""
    if not scene_prims:
        return np.zeros((1, 3)), Turbulence()
    reader = _PrimReader(file, scene_prims[0], stage.GetStartTimeCode())
    return _read_wind(reader, pose_times, meters_per_unit), _read_turbulence(reader, meters_per_unit)


def _read_wind(reader: _PrimReader, pose_times: np.ndarray, meters_per_unit: float) -> np.ndarray:
    """cloth:wind [m/s], (K, 3) (``_read_air``)."""
    attribute = reader.prim.GetAttribute("cloth:wind")
    if not attribute:
        return np.zeros((1, 3))
    for time in attribute.GetTimeSamples():  # the authored samples, named by their own times
        value = np.array(attribute.Get(time), dtype=np.float64)
        if not np.isfinite(value).all():
            raise reader.error(f"must be finite, got ({', '.join(f'{v:g}' for v in value)}) at time {time:g}",
                               "cloth:wind")
    times = pose_times if attribute.ValueMightBeTimeVarying() else pose_times[:1]
    values = [attribute.Get(float(time)) for time in times]
    if any(value is None for value in values):
        raise reader.error("has no value", "cloth:wind")
    wind = np.array(values, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(wind).all():  # an unsampled default value
        raise reader.error(f"must be finite, got ({', '.join(f'{v:g}' for v in wind[0])})", "cloth:wind")
    if len(wind) > 1 and (wind == wind[0]).all():
        wind = wind[:1]
    return wind * meters_per_unit + 0.0  # + 0.0: no negative zeros in reports


# [m] The wind's largest eddies where cloth:windEddySize is negative (its fallback).
DEFAULT_EDDY_SIZE = 1.0


def _read_turbulence(reader: _PrimReader, meters_per_unit: float) -> Turbulence:
    """cloth:windTurbulence, cloth:windEddySize (in metres) and cloth:windSeed (``_read_air``);
    a stage written before them has none."""
    if not reader.prim.GetAttribute("cloth:windTurbulence"):
        return Turbulence()
    intensity = reader.number("cloth:windTurbulence", minimum=0.0)
    size = reader.number("cloth:windEddySize")
    if size == 0.0:
        raise reader.error("must not be 0 (a size in stage units, or negative for 1 m)", "cloth:windEddySize")
    seed = reader.value("cloth:windSeed")
    return Turbulence(intensity=intensity, eddy_size=DEFAULT_EDDY_SIZE if size < 0 else size * meters_per_unit,
                      seed=int(seed or 0))


def _warn_of_air_that_moves_nothing(scene: Scene, scene_prims, warnings: list[str]) -> None:
    """Warn where the wind blows but no cloth feels it (no cloth:drag or cloth:lift), and where
    eddies are asked of no wind."""
    if scene.cloths and np.any(scene.wind != 0) and not scene.has_air:
        warnings.append(f"{scene_prims[0].GetPath()}: cloth:wind blows, but no cloth has cloth:drag or cloth:lift, "
                        "so it moves nothing; set cloth:drag (about 1 for a sheet) on the cloth that should catch it")
    if scene.turbulence.intensity > 0 and not np.any(scene.wind != 0):
        warnings.append(f"{scene_prims[0].GetPath()}: cloth:windTurbulence is a fraction of cloth:wind's speed, "
                        "and no wind blows, so it stirs nothing; set cloth:wind")


# More instances than this of a PointInstancer's colliders get a warning: each is a collider of
# its own, which every cloth point tests in every collision pass.
MANY_INSTANCED_COLLIDERS = 64


def _instances(prim, prototype, pose_times: np.ndarray, reader: _PrimReader):
    """(name, world matrices at ``pose_times``) of each instance that a PointInstancer makes
    of the prototype ``prim`` lies in (``prototype``: (prototype root path, instancer path),
    ``_prototype_of``): the prim's transform relative to its prototype root, then the
    instance's (the root's own transform included, as the instancer composes it), then the
    instancer's world transform. Instances the instancer's mask turns off at the start are
    left out; the instances must not change in number during the run."""
    from pxr import Usd, UsdGeom

    root_path, instancer_path = prototype
    instancer = UsdGeom.PointInstancer(prim.GetStage().GetPrimAtPath(instancer_path))
    prototype_paths = list(instancer.GetPrototypesRel().GetForwardedTargets())
    index = prototype_paths.index(root_path)
    root = prim.GetStage().GetPrimAtPath(root_path)
    start = Usd.TimeCode(float(pose_times[0]))
    _check_instancer(instancer, len(prototype_paths), start, reader.file)
    indices = np.asarray(instancer.GetProtoIndicesAttr().Get(start) or [], dtype=np.int64)
    mask = instancer.ComputeMaskAtTime(start)
    chosen = [j for j in range(len(indices)) if indices[j] == index and (not mask or mask[j])]

    def world(times):
        # The prim's, its prototype root's and the instancer's world matrices from the read's
        # shared _WorldMatrices (the same matrices as ComputeLocalToWorldTransform at each time).
        prim_world, root_world, instancer_world = (reader.worlds(p, times) for p in (prim, root, instancer.GetPrim()))
        per_time = []
        for k, time in enumerate(times):
            code = Usd.TimeCode(float(time))
            placed = instancer.ComputeInstanceTransformsAtTime(code, start, UsdGeom.PointInstancer.IncludeProtoXform,
                                                                 UsdGeom.PointInstancer.IgnoreMask)
            if len(placed) != len(indices):
                raise reader.error(f"the PointInstancer <{instancer_path}> has {len(placed)} instances at time "
                                   f"{time:g}, {len(indices)} at the start; instanced colliders need a fixed count")
            in_root = prim_world[k] @ np.linalg.inv(root_world[k])
            per_time.append([in_root @ _matrix(placed[j]) @ instancer_world[k] for j in chosen])
        return np.asarray(per_time).reshape(len(times), len(chosen), 4, 4)

    if _instancing_might_vary(instancer, prim, root):
        at_poses = world(pose_times)
    else:  # USD called once, not at each substep time: the stones sample's read 0.80 -> 0.03 s
        at_poses = np.repeat(world(pose_times[:1]), len(pose_times), axis=0)
    return [(f"{prim.GetPath()} (instance {j} of <{instancer_path}>)", at_poses[:, k]) for k, j in enumerate(chosen)]


def _check_instancer(instancer, prototype_count: int, start, file: str) -> None:
    """Raise, naming the PointInstancer and its attribute, where its instances cannot be placed:
    a prototype index out of range, a per-instance array (placement or motion) of another
    length than protoIndices, a NaN or infinite value, or a zero scale (at the start and at
    each authored time sample).
    USD would print a warning and place no instance, or NaN ones."""
    from pxr import Usd

    def error(message: str, attribute) -> UsdClothError:
        return UsdClothError(message, file=file, prim=str(instancer.GetPath()), attribute=attribute.GetName())

    def values(attribute):
        for time in [start] + [Usd.TimeCode(t) for t in attribute.GetTimeSamples()]:
            value = attribute.Get(time)
            if value is not None:
                array = np.asarray(value, dtype=np.float64)
                yield time, array[:, None] if array.ndim == 1 else array

    count_attribute = instancer.GetProtoIndicesAttr()
    for time, indices in values(count_attribute):
        bad = indices[(indices < 0) | (indices >= prototype_count)]
        if bad.size:
            raise error(f"index {int(bad[0])} is out of range for {prototype_count} prototypes "
                        f"at time {time.GetValue():g}", count_attribute)
    count = len(count_attribute.Get(start) or [])
    placing, motion = _per_instance_attributes(instancer)
    for attribute in placing + motion:
        if attribute.GetName() == "protoIndices" or not attribute.HasAuthoredValue():
            continue
        for time, array in values(attribute):
            if len(array) != count:
                raise error(f"has {len(array)} entries at time {time.GetValue():g}, for {count} instances "
                            "(protoIndices)", attribute)
            if not np.isfinite(array).all():
                raise error(f"instance {int(np.flatnonzero(~np.isfinite(array).all(axis=1))[0])} is NaN or infinite "
                            f"at time {time.GetValue():g}", attribute)
            if attribute.GetName() == "scales" and (array == 0.0).any():
                raise error(f"instance {int(np.flatnonzero((array == 0.0).any(axis=1))[0])} has a zero scale "
                            f"at time {time.GetValue():g}", attribute)


def _per_instance_attributes(instancer) -> tuple[tuple, tuple]:
    """A PointInstancer's per-instance attributes that place its instances (protoIndices among
    them), and those that move them from their samples (velocities extrapolate the positions)."""
    placing = (instancer.GetPositionsAttr(), instancer.GetOrientationsAttr(), instancer.GetOrientationsfAttr(),
               instancer.GetScalesAttr(), instancer.GetProtoIndicesAttr())
    motion = (instancer.GetVelocitiesAttr(), instancer.GetAngularVelocitiesAttr(), instancer.GetAccelerationsAttr())
    return placing, motion


def _instancing_might_vary(instancer, prim, root) -> bool:
    """Whether the instances' transforms may change with time: the instancer's per-instance
    attributes time-sampled, or motion authored at all (velocities extrapolate the positions),
    or the transform of the prim, its prototype root or the instancer."""
    placing, motion = _per_instance_attributes(instancer)
    return (any(attribute.ValueMightBeTimeVarying() for attribute in placing)
            or any(attribute.HasAuthoredValue() for attribute in motion)
            or any(_transform_might_vary(p) for p in (prim, root, instancer.GetPrim())))


def _prototype_of(prim, prototypes: list):
    """The (prototype root path, PointInstancer path) pair of ``prototypes`` whose prototype
    ``prim`` is (or lies in), or None. A prototype stands for its instances and is not drawn
    where it is defined."""
    return next((pair for pair in prototypes if prim.GetPath().HasPrefix(pair[0])), None)


def _filtered_paths(prim) -> tuple:
    """The prims a cloth's or collider's UsdPhysics FilteredPairsAPI names (physics:filteredPairs),
    as paths: the pairs that do not collide."""
    if "PhysicsFilteredPairsAPI" not in prim.GetAppliedSchemas():
        return ()
    relationship = prim.GetRelationship("physics:filteredPairs")
    return tuple(str(path) for path in relationship.GetForwardedTargets()) if relationship else ()


def _collision_group_filters(group_prims, cloths: list[ClothMesh], cloth_prims, collider_sources) -> None:
    """Follow UsdPhysics collision groups (``group_prims``, PhysicsCollisionGroup prims): a cloth
    and a collider do not collide where a group holding one (its collection:colliders) filters a
    group holding the other. A group filters those its physics:filteredGroups names, or, with
    physics:invertFilteredGroups, every group but those; groups of one physics:mergeGroup name
    act as one group (their members and filters together; inverted where any of them is). Sets
    each cloth's ``group_filtered_paths`` to the paths of the colliders its groups keep it from.
    ``collider_sources``: (collider, the prim read for it), a PointInstancer's instances by their
    prototype's prim. A prim in no group collides with everything. (Read here, not through
    UsdPhysics.CollisionGroup.ComputeCollisionGroupTable: usd-core 26.11's table misplaces merged
    groups, giving a filter against one merged group to an unrelated group.)"""
    from pxr import UsdPhysics

    groups = [UsdPhysics.CollisionGroup(prim) for prim in group_prims]
    # Each group prim's logical group: its merge name, or its own path.
    logical = {str(g.GetPath()): (g.GetMergeGroupNameAttr().Get() or str(g.GetPath())) for g in groups}
    filtered, inverted = {}, {}
    for group in groups:
        key = logical[str(group.GetPath())]
        targets = {logical[str(t)] for t in group.GetFilteredGroupsRel().GetTargets() if str(t) in logical}
        filtered[key] = filtered.get(key, set()) | targets
        inverted[key] = inverted.get(key, False) or bool(group.GetInvertFilteredGroupsAttr().Get())
    members = [(logical[str(g.GetPath())], g.GetCollidersCollectionAPI().ComputeMembershipQuery()) for g in groups]

    def groups_of(prim) -> set[str]:
        return {key for key, query in members if query.IsPathIncluded(prim.GetPath())}

    def blocks(a: str, b: str) -> bool:
        return (b in filtered[a]) != inverted[a]

    collider_groups = [(collider, groups_of(prim)) for collider, prim in collider_sources]
    prims = {str(prim.GetPath()): prim for prim in cloth_prims}
    for cloth in cloths:
        mine = groups_of(prims[cloth.path])
        cloth.group_filtered_paths = tuple(
            collider.path for collider, theirs in collider_groups
            if any(blocks(a, b) or blocks(b, a) for a in mine for b in theirs))


def _prims_the_reader_needs(stage):
    """Every prim with a schema the reader reads (cloth, colliders, settings, physics scenes,
    point instancers), in traversal order, inside instances too: a set's props are often
    instanceable references, and their colliders count. Each instance prototype is walked
    once and its finds repeated under every instance of it (as instance proxies), where
    walking every instance proxy took 1.4 s for 2,000 instances of 51 prims, against 0.1 s."""
    from pxr import Usd, UsdGeom, UsdPhysics

    wanted = {SCENE_API, CLOTH_API, COLLIDER_API, PHYSICS_COLLISION_API}

    def needed(prim):
        return (prim.IsA(UsdPhysics.Scene) or prim.IsA(UsdGeom.PointInstancer) or prim.IsA(UsdPhysics.CollisionGroup)
                or not wanted.isdisjoint(prim.GetAppliedSchemas()))

    found_in = {}  # prototype path -> the needed prims' paths relative to it, nested instances included

    def in_prototype(prototype):
        if prototype.GetPath() not in found_in:
            relative = []
            for prim in Usd.PrimRange(prototype):
                if prim == prototype:  # the instance prim itself stands for it, with its own schemas
                    continue
                here = prim.GetPath().MakeRelativePath(prototype.GetPath())
                if prim.IsInstance():
                    relative += [here.AppendPath(below) for below in in_prototype(prim.GetPrototype())]
                elif needed(prim):
                    relative.append(here)
            found_in[prototype.GetPath()] = relative
        return found_in[prototype.GetPath()]

    for prim in stage.Traverse():
        if needed(prim):
            yield prim
        if prim.IsInstance():
            for below in in_prototype(prim.GetPrototype()):
                yield stage.GetPrimAtPath(prim.GetPath().AppendPath(below))


def read_stage(path: str, options: ReadOptions | None = None) -> Scene:
    """Read the cloth scene of the USD file at ``path``.

    Raises UsdClothError naming the file, prim and attribute of the first problem,
    or, with ``options.strict`` off, records each problem in ``Scene.problems``
    and skips that prim.
    """
    from pxr import UsdGeom, UsdPhysics

    options = options or ReadOptions()
    path = str(path)
    stage = open_stage(path, options.prim_paths)
    meters_per_unit = UsdGeom.GetStageMetersPerUnit(stage)
    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    if not (meters_per_unit > 0 and math.isfinite(meters_per_unit)):
        raise UsdClothError(f"metersPerUnit must be > 0, got {meters_per_unit}", file=path)
    frame_warnings: list[str] = []
    frames = _resolve_frames(stage, path, options, frame_warnings)
    time_codes_per_second = stage.GetTimeCodesPerSecond()
    if not time_codes_per_second > 0:
        raise UsdClothError(f"timeCodesPerSecond must be > 0, got {time_codes_per_second}", file=path)
    time_codes = np.arange(frames[0], frames[1] + 1, dtype=np.float64)
    start = float(frames[0])

    cloth_prims, collider_prims, scene_prims, physics_scenes, prototypes, both_apis = [], [], [], [], [], []
    collision_groups = []
    for prim in _prims_the_reader_needs(stage):
        if prim.IsA(UsdPhysics.Scene):
            physics_scenes.append(prim)
        if prim.IsA(UsdPhysics.CollisionGroup):
            collision_groups.append(prim)
        if prim.IsA(UsdGeom.PointInstancer):
            prototypes += [(target, prim.GetPath())
                           for target in UsdGeom.PointInstancer(prim).GetPrototypesRel().GetForwardedTargets()]
        applied = prim.GetAppliedSchemas()
        if SCENE_API in applied:
            scene_prims.append(prim)
        if CLOTH_API in applied:
            cloth_prims.append(prim)
            if COLLIDER_API in applied:
                both_apis.append(str(prim.GetPath()))
        elif COLLIDER_API in applied or PHYSICS_COLLISION_API in applied:
            if PHYSICS_COLLISION_API in applied and COLLIDER_API not in applied:
                enabled = prim.GetAttribute("physics:collisionEnabled")
                if enabled and enabled.Get() is False:
                    continue
            collider_prims.append(prim)

    warnings: list[str] = [f"{prim_path}: has {CLOTH_API} and {COLLIDER_API}; simulated as cloth, not a collider "
                           "(to keep other cloth off it, turn on cloth:selfCollision on both)"
                           for prim_path in both_apis]
    warnings += frame_warnings
    problems: list[str] = []

    def attempt(read):
        try:
            return read()
        except UsdClothError as exc:
            if options.strict:
                raise
            problems.append(str(exc))
            return None

    gravity = _resolve_gravity(physics_scenes[0] if physics_scenes else None, path, meters_per_unit, up_axis)
    settings = attempt(lambda: _resolve_settings(stage, path, options, scene_prims, gravity, warnings)) or SolverSettings(
        gravity=gravity)
    # Collider and attachment poses at every substep boundary of the run: of the finest
    # substeps a frame may run at (refine.py subsamples them for the others).
    pose_substeps = settings.pose_substeps
    pose_times = frames[0] + np.arange((frames[1] - frames[0]) * pose_substeps + 1) / pose_substeps
    worlds = _WorldMatrices()
    cloths = [c for c in (attempt(lambda: _read_cloth(_PrimReader(path, prim, start, worlds), meters_per_unit,
                                                      time_codes, pose_times, time_codes_per_second, warnings,
                                                      _prototype_of(prim, prototypes), options.self_collision))
                          for prim in cloth_prims) if c is not None]
    collider_sources = []  # (collider or None, the prim read for it)
    for prim in collider_prims:
        reader = _PrimReader(path, prim, start, worlds)
        prototype = _prototype_of(prim, prototypes)
        if prototype is None:
            collider_sources.append((attempt(lambda: _read_collider(reader, meters_per_unit, pose_times, warnings,
                                                                    time_codes)), prim))
            continue
        # A prototype is drawn only at its instances: each is a collider; where it is defined, none.
        instances = attempt(lambda: _instances(prim, prototype, pose_times, reader)) or []
        if len(instances) > MANY_INSTANCED_COLLIDERS:
            warnings.append(f"{prim.GetPath()}: {len(instances)} instances from the PointInstancer <{prototype[1]}>, "
                            "each a collider that every cloth point tests in every collision pass (slow)")
        collider_sources += [(attempt(lambda: _read_collider(reader, meters_per_unit, pose_times, warnings,
                                                             time_codes, instance)), prim) for instance in instances]
    collider_sources = [(c, prim) for c, prim in collider_sources if c is not None]
    colliders = [c for c, _ in collider_sources]
    if collision_groups:
        _collision_group_filters(collision_groups, cloths, cloth_prims, collider_sources)
    for cloth in cloths:
        _ride_a_deforming_target(cloth, colliders, pose_substeps, 1.0 / time_codes_per_second)
    warnings += [f"{path}: {count} of its boundary points lie on {other}'s, but the two are not stitched: they "
                 "come apart there; set cloth:weldCoincidentPoints on both to sew them"
                 for path, other, count in cloths_meeting_unstitched(cloths)]

    warnings[:] = dict.fromkeys(warnings)  # a prototype's instances repeat its warnings word for word
    if not cloths and not problems:
        message = f"no prim has {CLOTH_API}; apply it to a Mesh to simulate it as cloth"
        if options.strict:
            raise UsdClothError(message, file=path)
        problems.append(f"{path}: {message}")

    info = StageInfo(path=path, meters_per_unit=meters_per_unit, up_axis=up_axis,
                     time_codes_per_second=time_codes_per_second, frames=frames)
    wind, turbulence = attempt(lambda: _read_air(stage, path, scene_prims, pose_times, meters_per_unit)) or (
        np.zeros((1, 3)), Turbulence())
    scene = Scene(stage=info, settings=settings, cloths=cloths, colliders=colliders, warnings=warnings,
                  problems=problems, wind=wind, turbulence=turbulence)
    _warn_of_air_that_moves_nothing(scene, scene_prims, warnings)
    return scene
