"""A cache frame's points into each cloth prim's space on the simulating device.

On the host, a frame's world positions copied back from the GPU still need a pass of
their own before USD takes them: into each prim's local space and stage units, their
extent, and the run's blow-up check. At 1M points that pass took 3.5-3.8 ms a frame
on an H100 host's CPU whatever its threads (BENCHMARKS.md, fifteenth run), against a
3.5 ms frame on the GPU. ``DevicePoints`` does it on the device instead, for every
cloth in one launch (``kernels.cache_points.points_to_prim_space``), and copies back the
local points and each cloth's bounds only: the host copies the points into the arrays
it authors, or hands them to the writer processes as they are (``clip_writer``).
On the sixteenth run's H100 host (BENCHMARKS.md) that was even at 1M points with 8
writers (4.35-4.38 against 4.36-4.67 ms a frame with output), the host's pass being
hidden there behind the GPU's frame; it leaves the main process's cores free (the
host's pass under a transform took 3.1 ms a frame of 4 threads there), for hosts whose
pass bounds the run. Below ``CacheWriter.takes_device_pass``'s sizes (16k points under a
transform, 512k in world space) the host's pass stays.

It is ``Solver.step_frames_reading_back``'s ``readback``: ``begin`` queues frame k's
pass and copies behind the solver's step on the same stream (no wait on CUDA), and
``finish`` waits for them and returns the frame (``DeviceFrame``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import BLOW_UP_DISTANCE


@dataclass
class DeviceFrame:
    """One frame as ``DevicePoints.finish`` gives it: the host buffer ``target`` (the key
    ``take_target`` gave) holding every particle's local points [stage units] (``points``,
    (n, 3) float32, a view valid until the target is reused), each cloth's extent ((2, 3):
    min and max, float32) and the first cloth whose world positions blew up (NaN,
    infinite, or a coordinate past BLOW_UP_DISTANCE [m]), None where none did."""

    target: int
    points: np.ndarray
    extents: list
    blown: int | None


class DevicePoints:
    """Each frame's points into each cloth's prim space, bounded and checked on ``solver``'s
    device (the module's docstring). ``local_from_worlds[c]`` and ``keeps_world[c]``: cloth
    c's row-vector matrices [stage units], one a time sample as the cache writer holds
    them, and whether each leaves the points as they are (``writer.leaves_as_is``);
    ``to_units``: stage units a metre. ``take_target()`` returns (key, a Warp CPU array of
    every particle's vec3, page-locked on CUDA) for the next frame, ``keys`` distinct keys
    in all: a buffer the caller is done with by the time it hands it out again."""

    def __init__(self, solver, cloths, local_from_worlds: list, keeps_world: list, to_units: float,
                 take_target, keys: int):
        from .kernels import cache_points

        wp = self.wp = solver.wp
        self.device = solver.device
        self._take_target = take_target
        self._cloth_count = len(cloths)
        threads = [-(-c.count // cache_points.POINTS_PER_DEVICE_THREAD) for c in cloths]
        first_thread = np.concatenate([[0], np.cumsum(threads)[:-1]]).astype(np.int32)
        samples = [len(matrices) for matrices in local_from_worlds]
        first_sample = np.concatenate([[0], np.cumsum(samples)[:-1]]).astype(np.int32)
        # The same float32 matrix and offset as the host's pass takes (``writer.local_points``).
        every = [m for matrices in local_from_worlds for m in matrices]
        linear = np.array([(m[:3, :3] * to_units).T for m in every], dtype=np.float32).reshape(-1, 3, 3)
        offset = np.array([m[3, :3] for m in every], dtype=np.float32).reshape(-1, 3)
        identity = np.array([keeps for flags in keeps_world for keeps in flags], dtype=np.int32)

        def on_device(values, dtype=wp.int32):
            return wp.array(values, dtype=dtype, device=self.device)

        # The solver's buffer that is free between frames: no device memory of its own a point.
        self._local = solver.scratch_between_frames
        self._bounds_floats = cache_points.BOUND_FLOATS * self._cloth_count
        start = np.tile(np.array([np.inf] * 3 + [-np.inf] * 3 + [0.0], dtype=np.float32), self._cloth_count)
        self._unset_bounds = on_device(start, wp.float32)
        self._bounds = wp.empty_like(self._unset_bounds)
        self._host_bounds = wp.empty(keys * self._bounds_floats, dtype=wp.float32, device="cpu",
                                     pinned=self.device.is_cuda)
        self._events = [wp.Event(self.device) for _ in range(keys)] if self.device.is_cuda else None
        self._arrays = [on_device(np.repeat(np.arange(len(cloths), dtype=np.int32), threads)), on_device(first_thread),
                        on_device(threads), on_device([c.start for c in cloths]),
                        on_device([c.count for c in cloths]), on_device(first_sample), on_device(samples),
                        on_device(linear, wp.mat33), on_device(offset, wp.vec3), on_device(identity)]
        wp.load_module(cache_points, device=self.device)  # compiled in set-up, not in the first frame
        self._launch = None
        self._frame_parameter = 1 + len(self._arrays)  # ``frame``, after ``world`` and the arrays

    def begin(self, index: int, positions):
        """Queue frame ``index``'s pass over ``positions`` (the solver's device array of world
        positions [m]) and the copies of its results into the next target; returns the
        token for ``finish``."""
        from .kernels import cache_points

        wp = self.wp
        key, target = self._take_target()
        wp.copy(self._bounds, self._unset_bounds)
        if self._launch is None:
            threads = len(self._arrays[0])
            self._launch = wp.launch(cache_points.points_to_prim_space, dim=threads, device=self.device,
                                     inputs=[positions, *self._arrays, index, BLOW_UP_DISTANCE, self._local,
                                             self._bounds], record_cmd=True)
        else:
            self._launch.set_param_at_index(0, positions)
            self._launch.set_param_at_index(self._frame_parameter, index)
        self._launch.launch()
        wp.copy(target, self._local)
        wp.copy(self._host_bounds, self._bounds, dest_offset=key * self._bounds_floats, count=self._bounds_floats)
        if self._events is not None:
            wp.record_event(self._events[key])
        return key, target

    def finish(self, token) -> DeviceFrame:
        """Wait for the frame ``begin`` queued (its token) and return it."""
        key, target = token
        if self._events is not None:
            self.wp.synchronize_event(self._events[key])
        first = key * self._bounds_floats
        bounds = self._host_bounds.numpy()[first:first + self._bounds_floats].reshape(self._cloth_count, -1)
        blown = np.flatnonzero(bounds[:, 6] > 0.0)
        return DeviceFrame(key, target.numpy(), [bounds[c, :6].reshape(2, 3).copy() for c in range(len(bounds))],
                           int(blown[0]) if len(blown) else None)
