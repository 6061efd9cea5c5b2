"""Cache writer: simulated frames -> a new USD layer of time samples.

The layer sublayers the input and authors ``over``s on each cloth prim:
time-sampled ``points`` (prim-local space, stage units), ``extent`` and,
optionally, ``velocities``. The input file is never touched, and the output is
written to a temporary file beside it and renamed, so a failed run leaves none.
A ``.usdc`` cache is saved into that temporary file as the frames come
(``STREAM_BYTES``): USD's crate writer appends what is new to a file it saved
before, so the frames' data leaves memory during the run instead of all of it
being held, and exported, at the end.
"""

from __future__ import annotations

import ctypes
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .model import Model
from .scene import Scene

OUTPUT_SUFFIXES = (".usda", ".usdc", ".usd")
# A .usdc cache is saved once this much new point data [bytes] has been authored since the
# last save. Each save appends the new frames (~12 ms a 1M-point frame on the CPU machine,
# whatever the file's size) and writes the small structural sections again, so saves of
# 64 MB keep that fixed part small; the samples' frames (tens of kB) save once, at the end.
STREAM_BYTES = 64 << 20
# Root-layer metadata that must carry over for the output stage to mean the same.
_CARRIED_METADATA = ("metersPerUnit", "upAxis", "kilogramsPerUnit", "defaultPrim")


def check_output_path(output_path: str, input_path: str, suffixes: tuple[str, ...] | None = OUTPUT_SUFFIXES,
                      what: str = "output") -> Path:
    """Validate where a file goes before any work is done: one of ``suffixes`` (any, for
    None), in an existing folder that takes new files, not a folder itself, not the input."""
    out = Path(output_path)
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise UsdClothError(f"{what} must end in {', '.join(suffixes)}", file=output_path)
    if not out.parent.resolve().is_dir():
        raise UsdClothError(f"folder {out.parent} does not exist", file=output_path)
    # The file is written beside its final place and renamed, so the folder must take new
    # files (a read-only folder or file system): said now, not after simulating every frame.
    if not os.access(out.parent.resolve(), os.W_OK | os.X_OK):
        raise UsdClothError(f"cannot write in folder {out.parent} (read-only or not yours)", file=output_path)
    if out.is_dir():
        raise UsdClothError(f"{what} is a folder; name a file", file=output_path)
    if out.exists() and out.resolve() == Path(input_path).resolve():
        raise UsdClothError(f"{what} would overwrite the input; choose another file", file=output_path)
    return out


def leaves_as_is(local_from_world: np.ndarray, to_units: float, translate: bool = True) -> bool:
    """Whether ``to_local`` with these arguments is the identity (metres in a prim whose
    local space is the world's), so that it hands back its input."""
    offset_is_zero = not translate or not local_from_world[3, :3].any()
    return offset_is_zero and np.array_equal(local_from_world[:3, :3] * to_units, np.eye(3))


def to_local(world: np.ndarray, local_from_world: np.ndarray, to_units: float, translate: bool = True) -> np.ndarray:
    """World vectors [m or m/s] (n, 3) -> the prim's local space in stage units, float32:
    x_local = (to_units x) L + t for the row-vector matrix ``local_from_world`` (L its
    3 x 3 part, t its translation; no t for velocities). In float32, like the solver's
    own positions; where that is the identity (``leaves_as_is``), the input itself (no copy)."""
    world = np.ascontiguousarray(world, dtype=np.float32)
    if leaves_as_is(local_from_world, to_units, translate):
        return world
    linear = local_from_world[:3, :3] * to_units
    offset = local_from_world[3, :3] if translate else np.zeros(3)
    # An infinite point (a run blowing up, which the check after names) gives NaNs here: no warning.
    with np.errstate(invalid="ignore", over="ignore"):
        return np.ascontiguousarray(world @ linear.astype(np.float32) + offset.astype(np.float32))


_EXTENT_BLOCK = 1024  # points a row when reducing for the extent


def _column_reduce(reduce, points: np.ndarray) -> np.ndarray:
    """``reduce`` (np.minimum or np.maximum) of (n, 3) float32 points over n: (3,).

    numpy reduces an (n, 3) array along axis 0 ~40x slower than a wide one (~10 ns a
    value), so whole rows of 1024 points (3072 values) are reduced first, and the 1024
    per-axis results with the remainder then as three contiguous rows."""
    whole = len(points) // _EXTENT_BLOCK * _EXTENT_BLOCK
    parts = [points[whole:]]
    if whole:
        parts.append(reduce.reduce(points[:whole].reshape(-1, 3 * _EXTENT_BLOCK), axis=0).reshape(-1, 3))
    candidates = np.concatenate(parts) if len(parts) > 1 else parts[0]
    return reduce.reduce(np.ascontiguousarray(candidates.T), axis=1)


def extent_of(points: np.ndarray) -> np.ndarray:
    """[[min x, min y, min z], [max x, max y, max z]] of (n, 3) points, float32 (n >= 1),
    in two passes (``_column_reduce``)."""
    points = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
    return np.array([_column_reduce(np.minimum, points), _column_reduce(np.maximum, points)], dtype=np.float32)


_buffer_is_storage = None


def _vt_buffer_is_storage() -> bool:
    """Whether a new Vt.Vec3fArray's buffer (``np.asarray``) is the array's own storage, so
    that writing it fills the array: checked once, on a small array, through the array's
    own element access."""
    global _buffer_is_storage
    if _buffer_is_storage is None:
        from pxr import Vt

        probe = Vt.Vec3fArray(2)
        storage = np.asarray(probe)
        values = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=np.float32)
        _buffer_is_storage = bool(storage.dtype == np.float32 and storage.shape == (2, 3)
                                  and storage.__array_interface__["data"][0]
                                  == np.asarray(probe).__array_interface__["data"][0])
        if _buffer_is_storage:
            ctypes.memmove(storage.ctypes.data, values.ctypes.data, values.nbytes)
            _buffer_is_storage = list(probe[0]) == [1.0, 2.0, 3.0] and list(probe[1]) == [4.0, 5.0, 6.0]
    return _buffer_is_storage


def vec3f_array(points: np.ndarray):
    """A Vt.Vec3fArray holding (n, 3) float32 ``points``.

    Vt.Vec3fArray.FromNumpy converts element by element (~10 ms for 1M points here); a
    new array's storage, reached through its buffer, takes one memory copy (~2 ms). Where
    that buffer is not the array's own storage (``_vt_buffer_is_storage``) it falls back
    to FromNumpy."""
    from pxr import Vt

    points = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
    if not len(points):
        return Vt.Vec3fArray(0)
    if not _vt_buffer_is_storage():
        return Vt.Vec3fArray.FromNumpy(points)
    array = Vt.Vec3fArray(len(points))
    ctypes.memmove(np.asarray(array).ctypes.data, points.ctypes.data, points.nbytes)
    return array


@dataclass
class PreparedFrame:
    """One frame for ``CacheWriter.author_frame``: each cloth prim's points in its local
    space [stage units] (float32 (n, 3)), their extents ((2, 3): min and max) and the
    prim's world_from_local matrix that frame and its inverse (row vectors, stage units)."""

    frame_index: int
    local_points: list
    extents: list
    world_from_locals: list
    local_from_worlds: list


class CacheWriter:
    """Collects frames into a layer; ``commit`` puts it at the output path atomically, and
    ``discard`` (after a failure) leaves nothing behind. A ``.usdc`` layer lives in a
    temporary file beside the output from the start and is saved there every
    ``stream_bytes`` of new points [bytes] (``STREAM_BYTES`` by default); other formats stay
    in memory until ``commit`` exports them."""

    def __init__(self, scene: Scene, model: Model, output_path: str, *, write_velocities: bool = False,
                 stream_bytes: int | None = None):
        from pxr import Sdf

        self.scene = scene
        self.model = model
        self.output_path = check_output_path(output_path, scene.stage.path)
        self.write_velocities = write_velocities
        self.stream_bytes = STREAM_BYTES if stream_bytes is None else stream_bytes
        self._unsaved_bytes = 0
        self._temporary = None
        if self.output_path.suffix.lower() == ".usdc":
            self._temporary = temporary_beside(self.output_path)
            self.layer = Sdf.Layer.CreateNew(self._temporary)
            if self.layer is None:
                self.discard()
                raise UsdClothError("cannot write there (no layer could be made)", file=str(self.output_path))
        else:
            self.layer = Sdf.Layer.CreateAnonymous(self.output_path.suffix)
        self._author_layer_metadata()
        self._attributes = [self._author_prim(cloth) for cloth in scene.cloths]
        # Each cloth's local_from_world for each of its matrices, and whether it leaves the points
        # as they are: inverted and tested once, not every frame (~35 us a frame and cloth).
        to_units = 1.0 / scene.stage.meters_per_unit
        self._local_from_worlds = [[np.linalg.inv(m) for m in cloth.world_from_local] for cloth in scene.cloths]
        self._keeps_world = [[leaves_as_is(m, to_units) for m in inverses] for inverses in self._local_from_worlds]

    def _author_layer_metadata(self):
        from pxr import Sdf

        info = self.scene.stage
        source = Sdf.Layer.FindOrOpen(info.path)
        for key in _CARRIED_METADATA:
            if source is not None and source.pseudoRoot.HasInfo(key):
                self.layer.pseudoRoot.SetInfo(key, source.pseudoRoot.GetInfo(key))
        self.layer.pseudoRoot.SetInfo("metersPerUnit", info.meters_per_unit)
        self.layer.pseudoRoot.SetInfo("upAxis", info.up_axis)
        relative = os.path.relpath(os.path.abspath(info.path), os.path.abspath(self.output_path.parent))
        self.layer.subLayerPaths.append(Path(relative).as_posix())
        self.layer.startTimeCode, self.layer.endTimeCode = info.frames
        self.layer.timeCodesPerSecond = info.time_codes_per_second
        self.layer.framesPerSecond = info.time_codes_per_second
        self.layer.comment = "usdcloth simulation cache"

    def _author_prim(self, cloth):
        """The cloth prim's over: its animated attributes' paths, by name; and a block on its
        authored normals, the rest shape's, so that renderers shade the moving points (Hydra
        and Blender compute normals where none are authored)."""
        from pxr import Sdf

        prim_spec = Sdf.CreatePrimInLayer(self.layer, cloth.path)
        prim_spec.specifier = Sdf.SpecifierOver
        for name, type_name in cloth.authored_normals:
            Sdf.AttributeSpec(prim_spec, name, Sdf.ValueTypeNames.Find(type_name)).default = Sdf.ValueBlock()
        names = {"points": Sdf.ValueTypeNames.Point3fArray, "extent": Sdf.ValueTypeNames.Float3Array}
        if self.write_velocities:
            names["velocities"] = Sdf.ValueTypeNames.Vector3fArray
        return {name: Sdf.AttributeSpec(prim_spec, name, type_name).path for name, type_name in names.items()}

    def write_frame(self, frame_index: int, positions: np.ndarray, velocities: np.ndarray | None = None):
        """Author frame ``frame_index`` (0 = the first frame of the range) from world
        positions [m] (and velocities [m/s]) of all particles, float32 (n, 3)."""
        self.author_frame(self.prepare_frame(frame_index, positions), velocities)

    def prepare_frame(self, frame_index: int, positions: np.ndarray) -> PreparedFrame:
        """Frame ``frame_index``'s points in each cloth prim's local space and their
        extents, from world positions [m] (float32 (n, 3)); nothing authored yet, so
        that the frame can be checked first (``max_world_coordinate``)."""
        to_units = 1.0 / self.scene.stage.meters_per_unit
        local_points, extents, world_from_locals, local_from_worlds = [], [], [], []
        for k, (cloth, cloth_range) in enumerate(zip(self.scene.cloths, self.model.cloths)):
            span = slice(cloth_range.start, cloth_range.start + cloth_range.count)
            sample = min(frame_index, len(cloth.world_from_local) - 1)
            world_from_local = cloth.world_from_local[sample]
            local_from_world = self._local_from_worlds[k][sample]
            if self._keeps_world[k][sample]:
                local = np.ascontiguousarray(positions[span], dtype=np.float32)
            else:
                local = to_local(positions[span], local_from_world, to_units)
            local_points.append(local)
            extents.append(extent_of(local))
            world_from_locals.append(world_from_local)
            local_from_worlds.append(local_from_world)
        return PreparedFrame(frame_index, local_points, extents, world_from_locals, local_from_worlds)

    def max_world_coordinate(self, frame: PreparedFrame) -> float:
        """An upper bound [m] of |x|, |y| and |z| over the frame's world positions, NaN
        where a point is not finite: the largest world coordinate over each extent box's
        image (the points lie in the box, so their world positions in its image, a
        parallelepiped). Each world coordinate's range over it is the offset plus, for each
        local axis, the smaller and the larger of the box's two ends times the matrix entry
        (interval arithmetic: exact for an affine map, its ends at the box's corners). Costs
        a few 3 x 3 operations a cloth, where a pass over the positions costs ~2 ms at 1M
        points on the CPU machine."""
        bound = 0.0
        # Plain floats: numpy's per-call cost on 3 x 3 arrays was ~40 us a frame.
        for extent, world_from_local in zip(frame.extents, frame.world_from_locals):
            lows, highs = extent.tolist()
            if not all(map(math.isfinite, lows + highs)):
                return float("nan")
            rows = world_from_local.tolist()
            for column in range(3):
                lowest = highest = rows[3][column]
                for axis in range(3):
                    a, b = lows[axis] * rows[axis][column], highs[axis] * rows[axis][column]
                    lowest, highest = lowest + min(a, b), highest + max(a, b)
                # A NaN or infinite matrix entry (the ends are finite here) makes one of these
                # NaN or infinite, which max() below could drop.
                if not (math.isfinite(lowest) and math.isfinite(highest)):
                    return float("nan")
                bound = max(bound, abs(lowest) * self.scene.stage.meters_per_unit,
                            abs(highest) * self.scene.stage.meters_per_unit)
        return bound

    def author_frame(self, frame: PreparedFrame, velocities: np.ndarray | None = None):
        """Write a ``prepare_frame`` frame's points and extents (and velocities [m/s] of
        all particles, float32 (n, 3)) as time samples."""
        from pxr import Vt

        info = self.scene.stage
        time = float(info.frames[0] + frame.frame_index)
        to_units = 1.0 / info.meters_per_unit
        for k, (cloth_range, attributes) in enumerate(zip(self.model.cloths, self._attributes)):
            self.layer.SetTimeSample(attributes["points"], time, vec3f_array(frame.local_points[k]))
            self.layer.SetTimeSample(attributes["extent"], time, Vt.Vec3fArray.FromNumpy(frame.extents[k]))
            if self.write_velocities and velocities is not None:
                span = slice(cloth_range.start, cloth_range.start + cloth_range.count)
                local_velocity = to_local(velocities[span], frame.local_from_worlds[k], to_units, translate=False)
                self.layer.SetTimeSample(attributes["velocities"], time, vec3f_array(local_velocity))
        if self._temporary is not None:
            self._unsaved_bytes += sum(points.nbytes for points in frame.local_points)
            if self._unsaved_bytes >= self.stream_bytes:
                self._save()

    def _save(self):
        """Save the layer into its temporary file (appending what is new); on failure the
        temporary file goes and UsdClothError names the output."""
        from pxr import Tf

        try:
            saved = self.layer.Save()
        except Tf.ErrorException as exc:
            self.discard()
            raise write_error(exc, self.output_path) from None
        if not saved:
            self.discard()
            raise UsdClothError("could not write the file", file=str(self.output_path))
        self._unsaved_bytes = 0

    def commit(self) -> Path:
        """Put the layer at the output path: saved into its temporary file and renamed there
        (``.usdc``), or exported to a temporary file in the output's folder and renamed."""
        if self._temporary is None:
            return export_layer_atomically(self.layer, self.output_path)
        self._save()
        try:
            move_into_place(self._temporary, self.output_path)
        finally:
            self.discard()
        return self.output_path

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.discard()  # after commit nothing is left to remove

    def discard(self):
        """Remove the temporary file, if any (a failed or abandoned run); idempotent."""
        if self._temporary is not None and os.path.exists(self._temporary):
            os.remove(self._temporary)
        self._temporary = None


def temporary_beside(out: Path) -> str:
    """A new, empty temporary file in ``out``'s folder with ``out``'s suffix (hidden, named
    after it); UsdClothError naming ``out`` where the folder takes no file."""
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=out.parent)
    except OSError as exc:
        raise UsdClothError(f"cannot write there ({exc.strerror})", file=str(out)) from None
    os.close(handle)
    return temporary


def move_into_place(temporary: str, out: Path, what: str = "the file"):
    """Give ``temporary`` ordinary permissions and rename it onto ``out``; UsdClothError
    naming ``out`` on failure (the caller removes the temporary file)."""
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; the output is an ordinary file
        os.replace(temporary, out)
    except OSError as exc:
        raise write_error(exc, out, what) from None


def write_error(exc: Exception, out: Path, what: str = "the file") -> UsdClothError:
    """The one-line error for a failed write of ``out``: the OS's reason, or the last line of
    USD's (Tf) message."""
    detail = getattr(exc, "strerror", None) or str(exc).strip().splitlines()[-1]
    return UsdClothError(f"could not write {what} ({detail})", file=str(out))


def write_beside(out, write, what: str = "the file") -> str:
    """Have ``write(temporary_path)`` write a temporary file in ``out``'s folder and return
    its path, for ``move_into_place`` to put at ``out`` later (so that several outputs can
    be written first and renamed last). On any failure the temporary file goes and
    UsdClothError names ``out``."""
    from pxr import Tf

    out = Path(out)
    temporary = temporary_beside(out)
    try:
        write(temporary)
    except (OSError, Tf.ErrorException) as exc:
        os.remove(temporary)
        raise write_error(exc, out, what) from None
    except BaseException:
        os.remove(temporary)
        raise
    return temporary


def replace_atomically(out, write, what: str = "the file") -> Path:
    """``write_beside`` then ``move_into_place``: a failure leaves neither a partial file
    nor a temporary one. Raises UsdClothError naming ``out`` on any failure."""
    out = Path(out)
    temporary = write_beside(out, write, what)
    try:
        move_into_place(temporary, out, what)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
    return out


def export_layer_atomically(layer, out: Path) -> Path:
    """Export ``layer`` to ``out`` through ``replace_atomically``."""

    def export(temporary: str):
        if not layer.Export(temporary):
            raise UsdClothError("could not write the file", file=str(out))

    return replace_atomically(out, export)
