"""Cache writer: simulated frames -> a new USD layer of time samples.

The layer sublayers the input and authors ``over``s on each cloth prim:
time-sampled ``points`` (prim-local space, stage units), ``extent`` and,
optionally, ``velocities``. The input file is never touched, and the output is
written to a temporary file beside it and renamed, so a failed run leaves none.
A ``.usdc`` cache is saved into that temporary file as the frames come
(``STREAM_BYTES``): USD's crate writer appends what is new to a file it saved
before, so the frames' data leaves memory during the run instead of all of it
being held, and exported, at the end. The saved layer reads those frames from its
file, so their Vt arrays are refilled for the frames after (no new 12 MB array a
frame at 1M points). A large cloth's points go into their array in one compiled
pass that transforms them into the prim's space and reduces their extent on the
way (``local_points``); on CUDA the device does that instead and only the local
points copy back (``write_frames``, ``device_points``).
"""

from __future__ import annotations

import ctypes
import functools
import itertools
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import BLOW_UP_DISTANCE, UsdClothError, blow_up_error, tf_error_detail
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


def check_output_path(output_path: str, input_path: str | None, suffixes: tuple[str, ...] | None = OUTPUT_SUFFIXES,
                      what: str = "output") -> Path:
    """Validate where a file goes before any work is done: one of ``suffixes`` (any, for
    None), in an existing folder that takes new files, not a folder itself, not the input
    (where there is one)."""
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
    if input_path is not None and out.exists() and out.resolve() == Path(input_path).resolve():
        raise UsdClothError(f"{what} would overwrite the input; choose another file", file=output_path)
    return out


def check_output_folder(folder: str, what: str = "output folder") -> Path:
    """Validate, before any work, a folder that files will be written into (created with its
    parents where missing): not an existing file, and its nearest existing folder takes new
    ones."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise UsdClothError(f"{what} is a file; name a folder", file=folder)
    existing = out.resolve()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise UsdClothError(f"cannot write in folder {existing} (read-only, not yours, or a file)", file=folder)
    return out


def leaves_as_is(local_from_world: np.ndarray, to_units: float, translate: bool = True) -> bool:
    """Whether ``local_points`` with these arguments is the identity (metres in a prim whose
    local space is the world's), so that it copies the points exactly."""
    offset_is_zero = not translate or not local_from_world[3, :3].any()
    return offset_is_zero and np.array_equal(local_from_world[:3, :3] * to_units, np.eye(3))


# Where ``local_points`` takes the compiled pass, measured on the CPU machine (ms a call, numpy
# against the pass): under a transform 0.37 / 0.31 at 16k points, 1.3-2.3 / 0.64 at 64k, 26-38 /
# 7.4-7.9 at 1M; in world space, where numpy only copies and reduces (cache-resident up to a
# few 100k points), 1.1 / 1.3-1.5 at 256k, 5.2-6.5 / 4.0-4.1 at 1M. The pass's fixed cost is
# ~0.2 ms a call with its launch recorded (``LocalPointsPass``).
COMPILED_PASS_MIN_POINTS = 16384
COMPILED_PASS_MIN_POINTS_IN_WORLD = 524288


# Points (all cloths') from which ``CacheWriter.write_frames`` takes the frames' device pass on
# CUDA: where the host's pass is the compiled one (``takes_compiled_pass``), a pass of ~10 ns a
# point on a GPU machine's host. Where every cloth stays in world space that is from 512k points;
# below it the host only copies, and the device pass's four stream operations a frame cost more
# than they save (34-41 us): with output on an H100, 0.617 against 0.576 ms a frame at 64^2 and
# 0.883 against 0.849 at 256^2, where at 1M they were even (4.35-4.38 against 4.36-4.67 ms;
# BENCHMARKS.md, sixteenth run). Under a transform, as every shipped sample's cloth is, it is
# from 16k points: there the host's pass (0.51-0.57 ms a frame at 128^2, 0.75-0.85 at 256^2, 2.5
# at 512^2 on an H200 host) bounded ``simulate`` (eighteenth run: 256^2 1.47-1.62 -> 1.34-1.41 ms
# a frame, 512^2 4.56 -> 3.16, 128^2 0.88-0.98 -> 0.87), while at 4k and 9k points the device
# pass cost 0.00-0.05 ms a frame (64^2 0.64-0.65 -> 0.69, 96^2 0.76-0.79 -> 0.79).
DEVICE_POINTS_MIN_POINTS = COMPILED_PASS_MIN_POINTS_IN_WORLD
DEVICE_POINTS_MIN_POINTS_MOVED = COMPILED_PASS_MIN_POINTS


def takes_compiled_pass(count: int, in_world: bool) -> bool:
    """Whether ``local_points`` gives ``count`` points to the compiled pass: from
    COMPILED_PASS_MIN_POINTS under a transform, COMPILED_PASS_MIN_POINTS_IN_WORLD without."""
    return count >= (COMPILED_PASS_MIN_POINTS_IN_WORLD if in_world else COMPILED_PASS_MIN_POINTS)


def local_points(world: np.ndarray, local_from_world: np.ndarray, to_units: float, *, translate: bool = True,
                 out: np.ndarray | None = None, passes: dict | None = None,
                 identity: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World vectors [m or m/s] (n >= 1, 3) -> the prim's local space in stage units, float32:
    x_local = (to_units x) L + t for the row-vector matrix ``local_from_world`` (L its 3 x 3
    part, t its translation; no t for velocities), computed in float32 like the solver's own
    positions; exactly x where that is the identity (``leaves_as_is``). Written into ``out``
    ((n, 3) float32, C-contiguous; a Vt array's storage, ``CacheWriter``) or a new array.
    Returns (the local points, their extent [[min x, min y, min z], [max x, max y, max z]],
    not finite where a point is not). For large clouds (COMPILED_PASS_MIN_POINTS) one
    compiled pass on the CPU does it all (``LocalPointsPass``, kept in ``passes`` by size
    for the next call); for small ones, numpy (``to_local``, ``extent_of``, a copy).
    ``identity``: ``leaves_as_is``' answer where the caller has it (~10 us a call)."""
    world = np.ascontiguousarray(world, dtype=np.float32).reshape(-1, 3)
    if identity is None:
        identity = leaves_as_is(local_from_world, to_units, translate)
    out = np.empty_like(world) if out is None else out
    if not takes_compiled_pass(len(world), identity):
        local = world if identity else to_local(world, local_from_world, to_units, translate)
        ctypes.memmove(out.ctypes.data, local.ctypes.data, local.nbytes)
        return out, extent_of(local)
    passes = {} if passes is None else passes
    compiled = passes.get(len(world))
    if compiled is None:
        compiled = passes[len(world)] = LocalPointsPass(len(world))
    linear = (local_from_world[:3, :3] * to_units).T.astype(np.float32)
    offset = local_from_world[3, :3].astype(np.float32) if translate else np.zeros(3, dtype=np.float32)
    return out, compiled(world, linear, offset, identity, out)


# Points a thread of the compiled pass takes at least (``LocalPointsPass``): Warp's CPU launches
# let go of Python's lock, so a large cloth's pass runs on up to PASS_THREADS cores in slices.
POINTS_PER_PASS_THREAD = 262144
PASS_THREADS = max(1, min(4, os.cpu_count() or 1))
_pass_pool = None


class LocalPointsPass:
    """``points_to_local`` over clouds of ``count`` points, in slices of at least
    POINTS_PER_PASS_THREAD points run on up to PASS_THREADS threads at once, each slice's
    launch recorded once and its partial boxes allocated once: a call costs ~0.2 ms besides
    the pass, where a launch of its own cost ~0.6 ms."""

    def __init__(self, count: int, threads: int | None = None):
        from .kernels.cache_points import POINTS_PER_CHUNK

        self.wp = _cpu_warp()
        threads = max(1, min(PASS_THREADS if threads is None else threads, count // POINTS_PER_PASS_THREAD))
        # Slice ends on whole chunks, so that every chunk but the last holds POINTS_PER_CHUNK points.
        chunks = -(-count // POINTS_PER_CHUNK)
        ends = [min(count, round(chunks * k / threads) * POINTS_PER_CHUNK) for k in range(threads + 1)]
        self.slices = [(a, b) for a, b in zip(ends[:-1], ends[1:]) if b > a]
        self._lower, self._upper = (self.wp.empty(chunks, dtype=self.wp.vec3, device="cpu") for _ in range(2))
        self._boxes = self._lower.numpy(), self._upper.numpy()  # views of the same memory
        self._launches = [None] * len(self.slices)

    def __call__(self, world: np.ndarray, linear: np.ndarray, offset: np.ndarray, identity: bool,
                 out: np.ndarray) -> np.ndarray:
        """Write linear world + offset (``points_to_local``'s arguments; float32 (count, 3)
        C-contiguous ``world`` and ``out``) into ``out``; returns their extent."""
        from .kernels.cache_points import POINTS_PER_CHUNK, points_to_local

        global _pass_pool
        wp = self.wp
        matrix = [wp.mat33(*linear.reshape(-1)), wp.vec3(*offset), int(identity)]
        for k, (a, b) in enumerate(self.slices):
            inputs = [_cpu_view(wp, world[a:b])] + matrix + [_cpu_view(wp, out[a:b])]
            if self._launches[k] is None:
                boxes = [box[a // POINTS_PER_CHUNK:-(-b // POINTS_PER_CHUNK)] for box in (self._lower, self._upper)]
                self._launches[k] = wp.launch(points_to_local, dim=len(boxes[0]), device="cpu",
                                              inputs=inputs + boxes, record_cmd=True)
            else:
                for index, value in enumerate(inputs):
                    self._launches[k].set_param_at_index(index, value)
        if len(self._launches) == 1:
            self._launches[0].launch()
        else:
            if _pass_pool is None:
                from concurrent.futures import ThreadPoolExecutor

                _pass_pool = ThreadPoolExecutor(PASS_THREADS, thread_name_prefix="usdcloth-points")
            for done in [_pass_pool.submit(launch.launch) for launch in self._launches]:
                done.result()
        lower, upper = self._boxes
        return np.stack([lower.min(axis=0), upper.max(axis=0)])


def to_local(world: np.ndarray, local_from_world: np.ndarray, to_units: float, translate: bool = True) -> np.ndarray:
    """``local_points``' transform in numpy, (n, 3) float32 (a float32 matmul and add)."""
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
    """[[min x, min y, min z], [max x, max y, max z]] of (n, 3) points (n >= 1), float32, in
    two passes (``_column_reduce``); NaN passes on."""
    points = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
    return np.array([_column_reduce(np.minimum, points), _column_reduce(np.maximum, points)], dtype=np.float32)


_warp_for_points = None


def _cpu_warp():
    """Warp, initialised quietly, with ``cache_points`` loaded for the CPU (once)."""
    global _warp_for_points
    if _warp_for_points is None:
        from .kernels import cache_points
        from .warp_runtime import init_warp

        wp = init_warp()
        wp.load_module(cache_points, device="cpu")
        _warp_for_points = wp
    return _warp_for_points


def _cpu_view(wp, points: np.ndarray):
    """A Warp array over (n, 3) float32 C-contiguous host memory, no copy (a read-only numpy
    view of a Vt array's storage included: the kernel writes there on purpose)."""
    assert points.dtype == np.float32 and points.flags.c_contiguous and points.shape[-1] == 3
    return wp.array(ptr=points.ctypes.data, dtype=wp.vec3, shape=len(points), device="cpu")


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
    new array's storage, reached through its buffer, takes one memory copy (~3 ms). Where
    that buffer is not the array's own storage (``_vt_buffer_is_storage``) it falls back
    to FromNumpy. (``CacheWriter`` fills its arrays' storage itself: ``local_points``.)"""
    from pxr import Vt

    points = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
    if not len(points):
        return Vt.Vec3fArray(0)
    if not _vt_buffer_is_storage():
        return Vt.Vec3fArray.FromNumpy(points)
    array = Vt.Vec3fArray(len(points))
    ctypes.memmove(np.asarray(array).ctypes.data, points.ctypes.data, points.nbytes)
    return array


_saved_layer_lets_go = None


def _saved_layer_lets_go_of_arrays() -> bool:
    """Whether a .usdc layer, once saved, reads its time samples from the file and no longer
    shares the arrays that were set (so that refilling one changes nothing the layer holds):
    checked once, on a two-point layer in the temporary folder; False where that cannot be
    written. Before the save the layer shares them, so only saved arrays are refilled."""
    global _saved_layer_lets_go
    if _saved_layer_lets_go is None:
        from pxr import Sdf, Tf

        _saved_layer_lets_go = False
        try:
            handle, probe_path = tempfile.mkstemp(prefix=".usdcloth_probe.", suffix=".usdc")
        except OSError:
            return False
        os.close(handle)
        try:
            layer = Sdf.Layer.CreateNew(probe_path)
            spec = Sdf.CreatePrimInLayer(layer, "/Probe")
            attribute = Sdf.AttributeSpec(spec, "points", Sdf.ValueTypeNames.Point3fArray).path
            original = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=np.float32)
            array = vec3f_array(original)
            layer.SetTimeSample(attribute, 1.0, array)
            if layer.Save():
                local_points(original + 10.0, np.eye(4), 1.0, out=np.asarray(array))  # refilled in place
                kept = np.array(layer.QueryTimeSample(attribute, 1.0), dtype=np.float32)
                _saved_layer_lets_go = bool(np.array_equal(kept, original))
        except (OSError, Tf.ErrorException):
            pass
        finally:
            os.remove(probe_path)
    return _saved_layer_lets_go


def author_animated_attributes(layer, prim_path: str, write_velocities: bool) -> dict:
    """An ``over`` at ``prim_path`` in ``layer`` (where there is none yet) declaring the
    cache's animated attributes: points, extent and, with ``write_velocities``,
    velocities. Returns their paths by name."""
    from pxr import Sdf

    prim_spec = layer.GetPrimAtPath(prim_path) or Sdf.CreatePrimInLayer(layer, prim_path)
    prim_spec.specifier = Sdf.SpecifierOver
    names = {"points": Sdf.ValueTypeNames.Point3fArray, "extent": Sdf.ValueTypeNames.Float3Array}
    if write_velocities:
        names["velocities"] = Sdf.ValueTypeNames.Vector3fArray
    return {name: Sdf.AttributeSpec(prim_spec, name, type_name).path for name, type_name in names.items()}


class RefilledArrays:
    """Vt.Vec3fArrays for a layer's time samples. With ``refills`` (a .usdc layer that lets
    go of saved arrays, ``_saved_layer_lets_go_of_arrays``), the arrays taken before a
    save become spares once it is done and are handed out again: a new array costs its
    zero fill and first touch of its pages (~3-9 ms at 1M points on the CPU machine).
    Before the save the layer shares them, so only saved ones are refilled."""

    def __init__(self, refills: bool):
        self.refills = refills
        self._unsaved = []  # taken since the last save (the layer shares them)
        self._spares = {}  # by length

    def take(self, count: int):
        """A Vt.Vec3fArray of ``count`` points and its storage as a (count, 3) float32
        numpy view to fill (read-only to numpy: the compiled pass and the copy write it
        through its address); (None, None) where that storage cannot be reached
        (``_vt_buffer_is_storage``: the caller goes through ``vec3f_array``)."""
        from pxr import Vt

        if not _vt_buffer_is_storage():
            return None, None
        spares = self._spares.get(count) if self.refills else None
        array = spares.pop() if spares else Vt.Vec3fArray(count)
        if self.refills:
            self._unsaved.append(array)
        return array, np.asarray(array)

    def holding(self, points: np.ndarray):
        """A Vt.Vec3fArray holding a copy of (n, 3) float32 C-contiguous ``points``: a taken
        array (``take``) filled with one memory copy, or ``vec3f_array``'s where its storage
        cannot be reached."""
        array, storage = self.take(len(points))
        if array is None:
            return vec3f_array(points)
        ctypes.memmove(storage.ctypes.data, points.ctypes.data, points.nbytes)
        return array

    def saved(self):
        """The layer has been saved: the arrays taken since the last save are spares."""
        for array in self._unsaved:
            self._spares.setdefault(len(array), []).append(array)
        self._unsaved = []


def check_finite(positions: np.ndarray, model: Model, stage_path: str, frame: int, bound: float | None = None):
    """Stop the run, naming frame and prim, on NaN, infinity or a point flung past BLOW_UP_DISTANCE.
    ``bound`` [m], an upper bound of the positions' |coordinates| (NaN where one is not
    finite; CacheWriter.max_world_coordinate), settles the usual case without a pass."""
    if bound is not None and bound <= BLOW_UP_DISTANCE:  # NaN fails the comparison
        return
    flat = positions.reshape(-1)
    # Two flat reductions settle the usual case (a NaN fails both comparisons): the
    # per-point test below costs ~70 ms at 1M points on the CPU machine.
    if not flat.size or (flat.max() <= BLOW_UP_DISTANCE and flat.min() >= -BLOW_UP_DISTANCE):
        return
    bad = ~np.isfinite(positions).all(axis=1) | (np.abs(positions).max(axis=1) > BLOW_UP_DISTANCE)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        prim = next(c.path for c in model.cloths if c.start <= first < c.start + c.count)
        raise blow_up_error(stage_path, frame, prim)


@dataclass
class PreparedFrame:
    """One frame for ``CacheWriter.author_frame``: each cloth prim's points in its local
    space [stage units] (float32 (n, 3)), their extents ((2, 3): min and max) and the
    prim's world_from_local matrix that frame and its inverse (row vectors, stage units);
    ``point_arrays``, where given, the Vt.Vec3fArrays whose storage ``local_points`` view,
    authored as they are."""

    frame_index: int
    local_points: list
    extents: list
    world_from_locals: list
    local_from_worlds: list
    point_arrays: list | None = None
    slot: int | None = None  # where the points lie in a ClipCacheWriter's shared buffer


class CacheWriter:
    """Collects frames into a layer; ``commit`` puts it at the output path atomically, and
    ``discard`` (after a failure) leaves nothing behind. A ``.usdc`` layer lives in a
    temporary file beside the output from the start and is saved there every
    ``stream_bytes`` of new points [bytes] (``STREAM_BYTES`` by default); other formats stay
    in memory until ``commit`` exports them."""

    saves_as_it_goes = True  # a .usdc layer lives in its temporary file (a clip writer's top layer does not)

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
        if self.output_path.suffix.lower() == ".usdc" and self.saves_as_it_goes:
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
        self._passes = {}  # local_points' compiled passes, by cloth size
        self._device_points = None  # ``prepare_for``'s
        # Set-up, not the frames' time: the points' kernel compiles (where not cached: ~6 s on
        # the CPU machine) for a cloth large enough to take it (``local_points``), and whether
        # saved arrays may be refilled is settled (a small layer saved and read back).
        if any(takes_compiled_pass(c.count, all(keeps)) for c, keeps in zip(model.cloths, self._keeps_world)):
            _cpu_warp()
        # A .usdc layer's saved arrays are refilled where its saves let go of them.
        self._arrays = RefilledArrays(self._temporary is not None and _saved_layer_lets_go_of_arrays())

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

        attributes = author_animated_attributes(self.layer, cloth.path, self.write_velocities)
        prim_spec = self.layer.GetPrimAtPath(cloth.path)
        for name, type_name in cloth.authored_normals:
            Sdf.AttributeSpec(prim_spec, name, Sdf.ValueTypeNames.Find(type_name)).default = Sdf.ValueBlock()
        return attributes

    def write_frame(self, frame_index: int, positions: np.ndarray, velocities: np.ndarray | None = None):
        """Author frame ``frame_index`` (0 = the first frame of the range) from world
        positions [m] (and velocities [m/s]) of all particles, float32 (n, 3), once they
        pass the blow-up check (``check_frame``: a NaN never reaches the cache)."""
        frame = self.prepare_frame(frame_index, positions)
        self.check_frame(frame, positions)
        self.author_frame(frame, velocities)

    def check_frame(self, frame: PreparedFrame, positions: np.ndarray):
        """UsdClothError naming the frame and the first prim whose world ``positions`` [m]
        blew up (``check_finite``), the frame's extents settling the usual case."""
        check_finite(positions, self.model, self.scene.stage.path, self.scene.stage.frames[0] + frame.frame_index,
                     bound=self.max_world_coordinate(frame))

    def write_frames(self, solver, frames: int, *, after_step=None, progress=None, first: int = 1):
        """Step ``solver`` ``frames`` frames and write frames ``first`` .. ``first`` + frames - 1
        (1 the run's first simulated frame) as they come,
        each checked as ``write_frame`` does, pipelined (``Solver.step_frames_reading_back``;
        ``after_step(k)`` once frame k is queued, ``progress(k)`` once it is written). Where
        the solver runs on CUDA and no velocities are written, each frame goes into the
        prims' space and is checked on the device, and only its local points and bounds
        copy back (``device_points``, made by ``prepare_for``)."""

        def written(index: int):
            if progress is not None:
                progress(index)

        on_device = self.prepare_for(solver)
        if on_device is None:
            def handle(index: int, positions: np.ndarray, velocities: np.ndarray | None = None):
                self.write_frame(index, positions, velocities)
                written(index)

            solver.step_frames_reading_back(frames, handle, after_step=after_step, velocities=self.write_velocities,
                                            first=first)
        else:
            def handle(index: int, done):
                self.author_frame(self._frame_from_device(index, done))
                written(index)

            solver.step_frames_reading_back(frames, handle, after_step=after_step, readback=on_device, first=first)

    # The device pass on the CPU too, and for small runs (tests: the kernel CUDA runs, on the CPU machine).
    device_points_on_cpu = False
    device_points_min_points = DEVICE_POINTS_MIN_POINTS
    device_points_min_points_moved = DEVICE_POINTS_MIN_POINTS_MOVED

    def takes_device_pass(self) -> bool:
        """Whether the run has points enough for the frames' device pass on CUDA:
        DEVICE_POINTS_MIN_POINTS where every cloth stays in world space,
        DEVICE_POINTS_MIN_POINTS_MOVED where any is under a transform (or in other units)."""
        in_world = all(all(keeps) for keeps in self._keeps_world)
        least = self.device_points_min_points if in_world else self.device_points_min_points_moved
        return self.model.particle_count >= least

    def prepare_for(self, solver):
        """The ``device_points.DevicePoints`` that ``write_frames`` hands ``solver``'s frames
        through (made, and its kernel loaded, on the first call: call it in set-up), or
        None where the host's pass takes them (the CPU, velocities written, too few points:
        ``takes_device_pass``)."""
        if (self.write_velocities or not self.takes_device_pass()
                or not (solver.device.is_cuda or self.device_points_on_cpu)):
            return None
        if self._device_points is None:
            from .device_points import DevicePoints

            take_target, keys = self._device_targets(solver)
            if take_target is None:
                return None
            self._device_points = DevicePoints(solver, self.model.cloths, self._local_from_worlds, self._keeps_world,
                                               1.0 / self.scene.stage.meters_per_unit, take_target, keys)
        return self._device_points

    def _device_targets(self, solver):
        """``DevicePoints``' ``take_target`` and its count of keys: two pinned buffers of
        every particle's points, in turn (frame k's copies back while frame k - 1 is
        written); (None, 0) where there are none."""
        wp = solver.wp
        targets = [wp.empty(self.model.particle_count, dtype=wp.vec3, device="cpu", pinned=solver.device.is_cuda)
                   for _ in range(2)]
        return functools.partial(next, itertools.cycle(enumerate(targets))), len(targets)

    def _device_frame(self, frame_index: int, done) -> PreparedFrame:
        """A ``DeviceFrame`` as a ``PreparedFrame`` without its points (each cloth's extent and
        matrices); UsdClothError naming frame and prim where it blew up."""
        if done.blown is not None:
            raise blow_up_error(self.scene.stage.path, self.scene.stage.frames[0] + frame_index,
                                self.scene.cloths[done.blown].path)
        frame, _ = self._placed_frame(frame_index)
        frame.extents = list(done.extents)
        return frame

    def _frame_from_device(self, frame_index: int, done) -> PreparedFrame:
        """``prepare_frame`` for a ``DeviceFrame``: its local points copied into the Vt
        arrays they are authored from (``RefilledArrays.holding``; ``local_points`` stay
        views of the buffer, which ``author_frame`` only counts the bytes of)."""
        frame = self._device_frame(frame_index, done)
        for cloth_range in self.model.cloths:
            local = done.points[cloth_range.start:cloth_range.start + cloth_range.count]
            frame.point_arrays.append(self._arrays.holding(local))
            frame.local_points.append(local)
        return frame

    def prepare_frame(self, frame_index: int, positions: np.ndarray) -> PreparedFrame:
        """Frame ``frame_index``'s points in each cloth prim's local space and their
        extents, from world positions [m] (float32 (n, 3)), each cloth's in one pass
        straight into the Vt array it is authored from (``local_points``); nothing
        authored yet, so that the frame can be checked first (``max_world_coordinate``)."""
        to_units = 1.0 / self.scene.stage.meters_per_unit
        frame, samples = self._placed_frame(frame_index)
        for k, (cloth_range, sample, (array, storage)) in enumerate(
                zip(self.model.cloths, samples, self._frame_arrays(frame))):
            span = slice(cloth_range.start, cloth_range.start + cloth_range.count)
            local, extent = local_points(positions[span], frame.local_from_worlds[k], to_units, out=storage,
                                         passes=self._passes, identity=self._keeps_world[k][sample])
            frame.point_arrays.append(array)
            frame.local_points.append(local)
            frame.extents.append(extent)
        return frame

    def _placed_frame(self, frame_index: int) -> tuple[PreparedFrame, list]:
        """A ``PreparedFrame`` of ``frame_index`` holding each cloth's matrices that frame, no
        points yet, and which of the cloths' transform samples they are (the last past the
        transform's end)."""
        samples = [min(frame_index, len(cloth.world_from_local) - 1) for cloth in self.scene.cloths]
        frame = PreparedFrame(frame_index, [], [], [c.world_from_local[s] for c, s in zip(self.scene.cloths, samples)],
                              [inverses[s] for inverses, s in zip(self._local_from_worlds, samples)], [])
        return frame, samples

    def _frame_arrays(self, frame: PreparedFrame) -> list:
        """Each cloth's (Vt array, its storage) for ``frame``'s points (``RefilledArrays.take``)."""
        return [self._arrays.take(cloth_range.count) for cloth_range in self.model.cloths]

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

        time = float(self.scene.stage.frames[0] + frame.frame_index)
        for k, (cloth_range, attributes) in enumerate(zip(self.model.cloths, self._attributes)):
            points = frame.point_arrays[k] if frame.point_arrays else None
            self.layer.SetTimeSample(attributes["points"], time,
                                     vec3f_array(frame.local_points[k]) if points is None else points)
            self.layer.SetTimeSample(attributes["extent"], time, Vt.Vec3fArray.FromNumpy(frame.extents[k]))
            if self.write_velocities and velocities is not None:
                array, storage = self._arrays.take(cloth_range.count)
                local_velocity = self._local_velocities(frame, k, velocities, storage)
                self.layer.SetTimeSample(attributes["velocities"], time,
                                         vec3f_array(local_velocity) if array is None else array)
        if self._temporary is not None:
            self._unsaved_bytes += sum(points.nbytes for points in frame.local_points)
            if self._unsaved_bytes >= self.stream_bytes:
                self._save()

    def _local_velocities(self, frame: PreparedFrame, cloth: int, velocities: np.ndarray,
                          out: np.ndarray | None) -> np.ndarray:
        """Cloth ``cloth``'s velocities [m/s] of all particles' ``velocities`` in its prim's
        space and stage units a second (no translation), written into ``out`` where given."""
        cloth_range = self.model.cloths[cloth]
        span = slice(cloth_range.start, cloth_range.start + cloth_range.count)
        local, _ = local_points(velocities[span], frame.local_from_worlds[cloth], 1.0 / self.scene.stage.meters_per_unit,
                                translate=False, out=out, passes=self._passes)
        return local

    def drain(self):
        """Wait until every frame handed over is in the layer: ``author_frame`` has put it
        there already (a ClipCacheWriter's writers take theirs later)."""

    def _save(self):
        """Save the layer into its temporary file (appending what is new); on failure the
        temporary file goes and UsdClothError names the output. The arrays set since the
        last save become spares (the saved layer reads them from the file)."""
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
        self._arrays.saved()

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


def give_ordinary_permissions(path: str, mode: int):
    """chmod ``path`` to ``mode`` less the process's umask, as a file or folder made by open()
    or mkdir() would have (mkstemp and mkdtemp make them the owner's only)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, mode & ~umask)


def move_into_place(temporary: str, out: Path, what: str = "the file"):
    """Give ``temporary`` ordinary permissions and rename it onto ``out``; UsdClothError
    naming ``out`` on failure (the caller removes the temporary file)."""
    try:
        give_ordinary_permissions(temporary, 0o666)  # mkstemp makes 0600; the output is an ordinary file
        os.replace(temporary, out)
    except OSError as exc:
        raise write_error(exc, out, what) from None


def write_error(exc: Exception, out: Path, what: str = "the file") -> UsdClothError:
    """The one-line error for a failed write of ``out``: the OS's reason, or USD's (Tf)
    root-cause message."""
    detail = getattr(exc, "strerror", None) or tf_error_detail(exc)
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
