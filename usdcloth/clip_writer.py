"""Cache writer on several processes: the frames as USD value clips (``--writers N``).

At 1M points a frame is 12 MB, and USD's time-sample and save calls hold Python's lock
for most of the ~10 ms the host spends writing it (BENCHMARKS.md), so threads cannot
share that out and one writer bounds the run. ``ClipCacheWriter`` writes the same
frames into ``writers`` .usdc clip layers, each in a process of its own, and puts a
small top layer at the output path. The top layer is the single-layer cache's without
its time samples: it sublayers the input, carries the frame range and the normals'
blocks, and names the clips in ``clips`` metadata on each cloth prim (clip set
``usdcloth``), which USD composes back into one animation for every reader (tested
with usd-core, Blender 5.0's importer and ``usdcloth preview``). The clips and their manifest lie in a folder
beside the output, ``<output name>.clips`` (``clips_folder_for``).

Frames go to the writers in blocks of ``block_frames`` frames, block j to writer
j mod writers: that writer's clip is active from the block's first frame to the next
block's, and holds that next block's first frame too, so that a time between the two
(a renderer's motion blur) interpolates as it would in one layer. A writer saves its
layer once a block is complete, while the next writers take the frames after. Each
frame's local points and extents reach the writers through a slot of a buffer shared
with them (``SharedFrames``); the writer copies the slot into the Vt array it authors
and frees the slot. On CUDA (no velocities written) the frame is put into the prims'
space, bounded and checked on the device, and copied back straight into the slot,
page-locked for it (``device_points``): the main process only hands slots over. Else
the main process puts each frame's points into the slot (``local_points``) and checks
them (``CacheWriter.max_world_coordinate``).

Nothing appears at the output until ``commit``: the clips are written into a hidden
folder beside it, renamed into place, and the top layer written atomically after them.
"""

from __future__ import annotations

import ctypes
import mmap
import multiprocessing
import multiprocessing.connection
import multiprocessing.reduction
import os
import re
import shutil
import signal
import tempfile
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .model import Model
from .scene import Scene
from .writer import (STREAM_BYTES, CacheWriter, PreparedFrame, RefilledArrays, author_animated_attributes,
                     export_layer_atomically, give_ordinary_permissions, write_error,
                     _saved_layer_lets_go_of_arrays)

CLIP_SET = "usdcloth"
CU_MEMHOSTREGISTER_PORTABLE = 0x01  # page-locked for every CUDA context
MANIFEST_NAME = "manifest.usda"
MANIFEST_OWNER = "usdcloth:clipsOf"  # the manifest's custom layer data: the output's file name
CLIP_NAME = re.compile(r"clip_\d+\.usdc")
# A block is at least this many frames, so that the frame each clip repeats from the next
# block adds at most 1/MIN_BLOCK_FRAMES to the writing; past that, about STREAM_BYTES of
# points a block, as the single-layer writer saves.
MIN_BLOCK_FRAMES = 8
# Seconds a writer process is given to start (Python, numpy and USD imported), and to answer
# after that (a block saved on a slow disk): only a hung writer takes this long.
WRITER_START_SECONDS = 120.0
WRITER_ANSWER_SECONDS = 600.0


def cache_writer(scene: Scene, model: Model, output_path: str, *, writers: int = 1,
                 write_velocities: bool = False) -> CacheWriter:
    """The cache writer for ``writers`` processes: one layer (``CacheWriter``) for 1, value
    clips (``ClipCacheWriter``) for more."""
    if writers > 1:
        return ClipCacheWriter(scene, model, output_path, writers=writers, write_velocities=write_velocities)
    return CacheWriter(scene, model, output_path, write_velocities=write_velocities)


def clips_folder_for(output: Path) -> Path:
    """Where a clip cache's clips lie: ``<output's name>.clips`` beside it (cache.usdc ->
    cache.clips)."""
    return output.with_name(f"{output.stem}.clips")


def check_clips_folder(folder: Path, input_path: str, output: Path):
    """Refuse a clips folder that would replace something not this output's clip cache: a
    file or link, a folder holding anything but clip layers and their manifest, the
    clips of another output of the same stem (cache.usda beside cache.usdc: the manifest
    names its output, MANIFEST_OWNER), or the input's folder."""
    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        raise UsdClothError("the clips would replace a file or a link; choose another output", file=str(folder))
    if Path(input_path).resolve().is_relative_to(folder.resolve()):
        raise UsdClothError("the clips would replace the folder of the input; choose another output",
                            file=str(folder))
    if not folder.is_dir():
        return
    from pxr import Sdf, Tf

    names = os.listdir(folder)
    owner = None
    if MANIFEST_NAME in names and all(name == MANIFEST_NAME or CLIP_NAME.fullmatch(name) for name in names):
        try:
            manifest = Sdf.Layer.OpenAsAnonymous(str(folder / MANIFEST_NAME))
        except Tf.ErrorException:
            manifest = None
        owner = manifest.customLayerData.get(MANIFEST_OWNER) if manifest is not None else None
    if owner is None:
        raise UsdClothError("exists and is not a usdcloth clips folder (only clip_N.usdc and manifest.usda "
                            "are replaced); move it or choose another output", file=str(folder))
    if owner != output.name:
        raise UsdClothError(f"holds the clips of {owner}; choose another output name", file=str(folder))


def remove_earlier_clips(output: Path, input_path: str):
    """After a one-layer cache is put at ``output``: remove the clips folder an earlier clip
    cache at ``output`` left, which the new file no longer names (only where a clip run
    would replace it: ``check_clips_folder``); anything else there stays as it is."""
    folder = clips_folder_for(output)
    if not folder.is_dir():
        return
    try:
        check_clips_folder(folder, input_path, output)
    except UsdClothError:
        return
    shutil.rmtree(folder, ignore_errors=True)


class SharedFrames:
    """``slots`` frames of ``floats`` float32 each in memory the writer processes map too:
    an anonymous memory file (Linux: not bounded by /dev/shm's size, which containers
    often keep at 64 MB), its descriptor passed to each writer over its pipe
    (``send_to``), where there is one; else ``multiprocessing.shared_memory``, by name.
    ``handle`` tells ``open_shared_frames`` in another process how to reach it."""

    def __init__(self, slots: int, floats: int, *, memory_file: bool | None = None):
        self.slots, self.floats = slots, floats
        size = max(1, slots * floats * 4)
        self._fd = self._shared_memory = None
        self._locked_in = None  # (the CUDA driver, the device) while page-locked (``page_lock``)
        if memory_file is None:
            memory_file = hasattr(os, "memfd_create") and multiprocessing.reduction.HAVE_SEND_HANDLE
        if memory_file:
            self._fd = os.memfd_create("usdcloth-frames")
            os.ftruncate(self._fd, size)
            self._buffer = mmap.mmap(self._fd, size)
            self.handle = ("memfd", None, size)
        else:
            from multiprocessing import shared_memory

            self._shared_memory = shared_memory.SharedMemory(create=True, size=size)
            self._buffer = self._shared_memory.buf
            self.handle = ("shm", self._shared_memory.name, size)
        self.array = np.frombuffer(self._buffer, dtype=np.float32, count=slots * floats).reshape(slots, floats)

    def send_to(self, connection, pid: int):
        """Give the writer process ``pid`` at the other end of ``connection`` the memory
        file's descriptor, where the memory is one (``open_shared_frames`` takes it)."""
        if self._fd is not None:
            multiprocessing.reduction.send_handle(connection, self._fd, pid)

    def view(self, slot: int, first_float: int, count: int) -> np.ndarray:
        """(count, 3) float32 points of ``slot`` from its float ``first_float`` on (writable)."""
        return self.array[slot, first_float:first_float + 3 * count].reshape(count, 3)

    def address(self, slot: int) -> int:
        """Where ``slot`` starts in this process's memory."""
        return self.array[slot].ctypes.data

    def page_lock(self, device) -> bool:
        """Page-lock the memory for CUDA ``device``'s copies (``cuMemHostRegister``), so that
        a frame copies back into a slot without waiting, as into Warp's pinned buffers;
        False where the driver cannot be reached or refuses."""
        if self._locked_in is not None:
            return True
        try:
            driver = ctypes.CDLL("libcuda.so.1")
            register = getattr(driver, "cuMemHostRegister_v2", None) or driver.cuMemHostRegister
        except (OSError, AttributeError):
            return False
        register.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint]
        register.restype = ctypes.c_int
        with device.context_guard:  # the driver call needs the device's context current
            locked = register(self.address(0), self.array.nbytes, CU_MEMHOSTREGISTER_PORTABLE) == 0
        if locked:
            self._locked_in = (driver, device)
        return locked

    def close(self):
        """Let go of the memory (idempotent): unmapped here once no view of it is left (a
        frame's points may still be referenced), and gone once the writers have stopped."""
        if self.array is None:
            return
        if self._locked_in is not None:
            driver, device = self._locked_in
            import warp

            warp.synchronize_device(device)  # a copy still queued into a slot (a failed run) lands first
            driver.cuMemHostUnregister.argtypes = [ctypes.c_void_p]
            with device.context_guard:
                driver.cuMemHostUnregister(self.address(0))
            self._locked_in = None
        self.array = None
        try:
            (self._shared_memory or self._buffer).close()
        except BufferError:
            pass  # views remain: unmapped when they go
        if self._shared_memory is not None:
            self._shared_memory.unlink()
        else:
            os.close(self._fd)


def open_shared_frames(handle, slots: int, floats: int, connection):
    """A writer process's (slots, floats) float32 view of ``SharedFrames.handle``'s memory
    (a memory file's descriptor comes over ``connection``: ``SharedFrames.send_to``), and
    what keeps it mapped."""
    kind, name, size = handle
    if kind == "memfd":
        fd = multiprocessing.reduction.recv_handle(connection)
        try:
            keeper = buffer = mmap.mmap(fd, size)
        finally:
            os.close(fd)
    else:
        from multiprocessing import resource_tracker, shared_memory

        keeper = shared_memory.SharedMemory(name=name)
        # Python < 3.13 has the attaching process's tracker unlink it at exit: the owner does.
        resource_tracker.unregister(keeper._name, "shared_memory")
        buffer = keeper.buf
    return np.frombuffer(buffer, dtype=np.float32, count=slots * floats).reshape(slots, floats), keeper


def blocks_of_frame(frame_index: int, block_frames: int, last_frame: int | None = None) -> list[int]:
    """The blocks whose clips hold frame ``frame_index`` (0 = the range's first): its own,
    f // block_frames, and, where it starts a block, the block before, whose clip ends on
    it. A last frame (``last_frame``) that would start a block goes to the one before only."""
    own = frame_index // block_frames
    if frame_index == 0 or frame_index % block_frames:
        return [own]
    return [own - 1] if frame_index == last_frame else [own - 1, own]


class ClipCacheWriter(CacheWriter):
    """``CacheWriter``'s frames written by ``writers`` (>= 2) processes as value clips
    (the module's docstring); ``drain`` waits until every frame handed over is in a
    writer's layer. Same calls, same failures: ``commit`` puts the clips folder and the
    top layer in place, ``discard`` stops the writers and leaves nothing behind.
    ``block_frames`` and ``slots`` (frames the shared buffer holds) override the
    defaults, for tests and benchmarks."""

    saves_as_it_goes = False  # the top layer is small: exported at commit

    def __init__(self, scene: Scene, model: Model, output_path: str, *, writers: int, write_velocities: bool = False,
                 block_frames: int | None = None, memory_file: bool | None = None, slots: int | None = None):
        if writers < 2:
            raise ValueError("a clip cache needs at least 2 writers (1 is CacheWriter's single layer)")
        super().__init__(scene, model, output_path, write_velocities=write_velocities)
        self._processes, self._connections, self._shared, self._staging = [], [], None, None
        self._finished = set()  # writers that saved their clip and stopped
        try:
            self._start(scene, model, writers, block_frames, memory_file, slots)
        except BaseException:
            self.discard()
            raise

    def _start(self, scene, model, writers, block_frames, memory_file, slots):
        self.writers = writers
        self.clips_folder = clips_folder_for(self.output_path)
        check_clips_folder(self.clips_folder, scene.stage.path, self.output_path)
        first, last = scene.stage.frames
        self._last_frame = last - first
        frame_bytes = 12 * max(1, model.particle_count)
        self.block_frames = block_frames or max(MIN_BLOCK_FRAMES, -(-STREAM_BYTES // frame_bytes))
        self._blocks = set()
        try:
            self._staging = tempfile.mkdtemp(prefix=f".{self.clips_folder.name}.", dir=self.output_path.parent)
            give_ordinary_permissions(self._staging, 0o777)
        except OSError as exc:
            raise write_error(exc, self.output_path) from None
        # Points, then velocities, of every particle; by default a slot for each writer and two
        # more, so that the main process fills one while the writers copy theirs.
        self._velocity_float = 3 * model.particle_count
        floats = self._velocity_float * (2 if self.write_velocities else 1)
        self._shared = SharedFrames(slots or writers + 2, floats, memory_file=memory_file)
        self._free_slots = list(range(self._shared.slots))
        self._slot_users = {}
        layout = [(cloth.path, 3 * cloth_range.start, cloth_range.count)
                  for cloth, cloth_range in zip(scene.cloths, model.cloths)]
        refills = _saved_layer_lets_go_of_arrays()  # settled once here, not in every writer
        context = multiprocessing.get_context("spawn")  # no fork of a process that holds CUDA
        for k in range(writers):
            ours, theirs = context.Pipe()
            process = context.Process(
                target=write_clip, name=f"usdcloth-writer-{k}", daemon=True,
                args=(theirs, os.path.join(self._staging, f"clip_{k}.usdc"), self._shared.handle,
                      self._shared.slots, floats, layout, self._velocity_float, self.write_velocities,
                      scene.stage.time_codes_per_second, refills))
            process.start()
            theirs.close()
            try:
                self._shared.send_to(ours, process.pid)
            except OSError:
                pass  # it stopped already: the wait for it to start below says so
            self._processes.append(process)
            self._connections.append(ours)
        waiting = set(range(writers))
        while waiting:
            waiting -= {k for k, message in self._replies(WRITER_START_SECONDS, "start") if message[0] == "ready"}

    def _replies(self, timeout: float, doing: str):
        """(writer, message) for each message the writers have sent, waiting up to
        ``timeout`` [s] for the first; frees the slots they copied. UsdClothError
        (after ``discard``) where a writer failed, stopped or did not answer."""
        running = [k for k in range(len(self._processes)) if k not in self._finished]
        ready = multiprocessing.connection.wait([self._connections[k] for k in running]
                                                + [self._processes[k].sentinel for k in running], timeout)
        if not ready:
            self.discard()
            raise UsdClothError(f"a cache writer process did not {doing} within {timeout:.0f} s",
                                file=str(self.output_path))
        replies = []
        for k in running:
            try:
                while self._connections[k].poll():
                    replies.append((k, self._connections[k].recv()))
            except (EOFError, OSError):
                pass  # stopped: its sentinel says so below
        for k, message in replies:
            if message[0] == "free":
                self._slot_users[message[1]] -= 1
                if not self._slot_users[message[1]]:
                    self._free_slots.append(message[1])
            elif message[0] == "finished":
                self._finished.add(k)
            elif message[0] == "error":
                self.discard()
                raise UsdClothError(f"could not write clip_{k}.usdc ({message[1]})", file=str(self.output_path))
        if not replies:
            stopped = [self._processes[k] for k in running if self._processes[k].exitcode is not None]
            if stopped:
                self._stopped(stopped[0].exitcode, doing)
        return replies

    def _take_slot(self) -> int:
        """A free slot of the shared buffer (waiting for the writers to free one)."""
        while not self._free_slots:
            self._replies(WRITER_ANSWER_SECONDS, "take a frame")
        return self._free_slots.pop()

    def _frame_arrays(self, frame: PreparedFrame) -> list:
        """A free slot of the shared buffer for ``frame``: each cloth's (no Vt array, its
        points' view there)."""
        frame.slot = self._take_slot()
        return [(None, self._shared.view(frame.slot, 3 * c.start, c.count)) for c in self.model.cloths]

    def _device_targets(self, solver):
        """``DevicePoints``' targets: the free slots of the shared buffer, page-locked on CUDA,
        so that a frame's local points copy back straight into the memory the writers copy
        from; (None, 0), the host's pass, where CUDA cannot page-lock it."""
        if solver.device.is_cuda and not self._shared.page_lock(solver.device):
            return None, 0
        wp, count = solver.wp, self.model.particle_count
        targets = [wp.array(ptr=self._shared.address(slot), dtype=wp.vec3, shape=count, device="cpu")
                   for slot in range(self._shared.slots)]

        def take_target():
            slot = self._take_slot()
            return slot, targets[slot]

        return take_target, len(targets)

    def _frame_from_device(self, frame_index: int, done) -> PreparedFrame:
        """``prepare_frame`` for a ``DeviceFrame``: its slot, which holds the local points
        already."""
        frame = self._device_frame(frame_index, done)
        frame.slot = done.target
        frame.local_points = [self._shared.view(frame.slot, 3 * c.start, c.count) for c in self.model.cloths]
        return frame

    def author_frame(self, frame: PreparedFrame, velocities: np.ndarray | None = None):
        """Hand a ``prepare_frame`` frame (and its velocities [m/s], float32 (n, 3), into the
        same slot in each prim's space) to the writers of the blocks that hold it; a writer
        whose block it completes saves its layer."""
        info = self.scene.stage
        with_velocities = self.write_velocities and velocities is not None
        if with_velocities:
            for k, cloth_range in enumerate(self.model.cloths):
                out = self._shared.view(frame.slot, self._velocity_float + 3 * cloth_range.start, cloth_range.count)
                self._local_velocities(frame, k, velocities, out)
        blocks = blocks_of_frame(frame.frame_index, self.block_frames, self._last_frame)
        self._slot_users[frame.slot] = len(blocks)
        message = ("frame", float(info.frames[0] + frame.frame_index), frame.slot,
                   [np.asarray(extent, dtype=np.float32) for extent in frame.extents], with_velocities)
        for block in blocks:
            self._blocks.add(block)
            self._send(block % self.writers, message)
        if len(blocks) == 2:  # it ends the block before: that writer's block is complete
            self._send(blocks[0] % self.writers, ("save",))

    def _send(self, writer: int, message: tuple):
        """Send ``message`` to a writer; UsdClothError (after ``discard``) where it has stopped."""
        try:
            self._connections[writer].send(message)
        except OSError:  # a broken pipe: the process is gone
            self._processes[writer].join(WRITER_ANSWER_SECONDS)
            self._stopped(self._processes[writer].exitcode, "take a frame")

    def _stopped(self, exit_code, doing: str):
        self.discard()
        # A script without the guard has each writer, spawned, run the script again and fail.
        hint = (" (a script that calls simulate with writers needs the 'if __name__ == \"__main__\":' guard)"
                if doing == "start" else "")
        raise UsdClothError(f"a cache writer process stopped (exit code {exit_code}) before it could {doing}{hint}",
                            file=str(self.output_path))

    def drain(self):
        """Wait until the writers hold every frame handed to them in their layers."""
        while len(self._free_slots) < self._shared.slots:
            self._replies(WRITER_ANSWER_SECONDS, "take a frame")

    def commit(self) -> Path:
        """Have each writer save and close its clip; write the manifest; rename the clips
        folder into place (replacing an earlier clip cache's) and write the top layer,
        which names the clips, after it."""
        from pxr import Sdf, Vt

        try:
            for writer in range(self.writers):
                self._send(writer, ("finish",))
            # A writer that said it finished has saved and closed its clip; its exit (Python's
            # and USD's teardown, ~0.2-0.3 s on the CPU machine) is not waited for.
            while len(self._finished) < self.writers:
                self._replies(WRITER_ANSWER_SECONDS, "save its clip")
            self._write_manifest(Path(self._staging) / MANIFEST_NAME)
            folder = f"./{self.clips_folder.name}"
            clips = {
                "assetPaths": Sdf.AssetPathArray([f"{folder}/clip_{k}.usdc" for k in range(self.writers)]),
                "active": Vt.Vec2dArray([(self.scene.stage.frames[0] + block * self.block_frames,
                                          block % self.writers) for block in sorted(self._blocks)]),
                "manifestAssetPath": Sdf.AssetPath(f"{folder}/{MANIFEST_NAME}"),
            }
            for cloth in self.scene.cloths:
                prim_spec = self.layer.GetPrimAtPath(cloth.path)
                prim_spec.SetInfo("clips", {CLIP_SET: dict(clips, primPath=cloth.path)})
            self._put_in_place()
        finally:
            self.discard()
        return self.output_path

    def _write_manifest(self, path: Path):
        """The clips' manifest: the attributes they animate, declared with no values."""
        from pxr import Sdf

        manifest = Sdf.Layer.CreateAnonymous(".usda")
        manifest.customLayerData = {MANIFEST_OWNER: self.output_path.name}
        manifest.timeCodesPerSecond = manifest.framesPerSecond = self.scene.stage.time_codes_per_second
        for cloth in self.scene.cloths:
            author_animated_attributes(manifest, cloth.path, self.write_velocities)
        if not manifest.Export(str(path)):
            raise UsdClothError("could not write the clips' manifest", file=str(self.output_path))

    def _put_in_place(self):
        """Rename the staged clips onto ``clips_folder`` (an earlier one moved aside first
        and removed last, or put back where the top layer cannot be written)."""
        check_clips_folder(self.clips_folder, self.scene.stage.path, self.output_path)  # again: the run took a while
        earlier = None
        try:
            if self.clips_folder.exists():
                earlier = tempfile.mkdtemp(prefix=f".{self.clips_folder.name}.old.", dir=self.output_path.parent)
                os.rmdir(earlier)  # a fresh name: renaming onto an empty folder is POSIX's only
                os.replace(self.clips_folder, earlier)
            os.replace(self._staging, self.clips_folder)
        except OSError as exc:
            if earlier is not None and not self.clips_folder.exists():
                os.replace(earlier, self.clips_folder)
            raise write_error(exc, self.clips_folder, "the clips folder") from None
        self._staging = None
        try:
            export_layer_atomically(self.layer, self.output_path)
        except BaseException:
            shutil.rmtree(self.clips_folder, ignore_errors=True)
            if earlier is not None:
                os.replace(earlier, self.clips_folder)
            raise
        if earlier is not None:
            shutil.rmtree(earlier, ignore_errors=True)

    def discard(self):
        """Stop the writers that have not finished, let go of the shared buffer and remove
        the staged clips (idempotent)."""
        for k, process in enumerate(self._processes):
            if k in self._finished:
                continue  # done with its clip and exiting on its own
            if process.exitcode is None:
                process.terminate()
            process.join(WRITER_ANSWER_SECONDS)
        for connection in self._connections:
            connection.close()
        self._processes, self._connections = [], []
        if self._shared is not None:
            self._shared.close()
            self._shared = None
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None
        super().discard()


def write_clip(connection, clip_path: str, shared_handle, slots: int, floats: int, layout, velocity_float: int,
               write_velocities: bool, time_codes_per_second: float, refills: bool):
    """A writer process: author the frames it is handed from the shared buffer into the
    clip layer at ``clip_path``, one Vt array a prim a frame (``RefilledArrays``), and
    save it when told. ``layout``: each cloth's (prim path, first float in a slot, point
    count); velocities start at ``velocity_float``; ``refills``: the main process's
    ``_saved_layer_lets_go_of_arrays``. Answers ("ready",), ("free", slot)
    once a frame's slot is copied, ("finished",) after the last save, or ("error",
    reason) and stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    from pxr import Sdf, Vt

    try:
        shared, _mapped = open_shared_frames(shared_handle, slots, floats, connection)
        layer = Sdf.Layer.CreateNew(clip_path)
        if layer is None:
            raise OSError("no layer could be made")
        # The stage's rate, as the top layer has it: the clips' time codes are the stage's.
        layer.timeCodesPerSecond = layer.framesPerSecond = time_codes_per_second
        attributes = [author_animated_attributes(layer, path, write_velocities) for path, _, _ in layout]
        arrays = RefilledArrays(refills)

        def save():
            if not layer.Save():
                raise OSError("the layer could not be saved")
            arrays.saved()

        connection.send(("ready",))
        while True:
            message = connection.recv()
            if message[0] == "frame":
                _, time, slot, extents, with_velocities = message
                for (path, start, count), names, extent in zip(layout, attributes, extents):
                    points = shared[slot, start:start + 3 * count].reshape(count, 3)
                    layer.SetTimeSample(names["points"], time, arrays.holding(points))
                    layer.SetTimeSample(names["extent"], time, Vt.Vec3fArray.FromNumpy(extent))
                    if with_velocities:
                        moving = shared[slot, velocity_float + start:velocity_float + start + 3 * count]
                        layer.SetTimeSample(names["velocities"], time, arrays.holding(moving.reshape(count, 3)))
                connection.send(("free", slot))
            elif message[0] == "save":
                save()
            elif message[0] == "finish":
                save()
                connection.send(("finished",))
                return
    except EOFError:
        pass  # the main process went away: nothing to write for
    except Exception as exc:  # a full disk, USD's (Tf) errors: one line for the main process to give
        lines = str(exc).strip().splitlines()
        connection.send(("error", getattr(exc, "strerror", None) or (lines[-1] if lines else type(exc).__name__)))
