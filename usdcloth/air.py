"""Air on the host side: each point's faces and patch for the drag kernel (``kernels.air``), the
patches' sums in two stages, and the wind at each substep of a frame on the device (cloth:wind,
cloth:drag, cloth:lift)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def point_face_rings(triangles: np.ndarray, point_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Each point's faces as their other two corners: (start (point_count + 1,) int32, others
    (3 t, 2) int32), point i's faces ``others[start[i]:start[i + 1]]``, in the faces' order, each
    pair in its face's winding after i. ``triangles`` (t, 3) are point indices."""
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    corners = triangles.reshape(-1)
    others = np.stack([np.roll(triangles, -1, axis=1).reshape(-1), np.roll(triangles, -2, axis=1).reshape(-1)],
                      axis=1)
    order = np.argsort(corners, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(corners, minlength=point_count))])
    return start.astype(np.int32), others[order].astype(np.int32)


class WindTable:
    """The wind [m/s] at the start of each substep of one frame, ``values`` (substeps,) vec3 on the
    device, read from ``wind`` (K, 3), its value at every substep boundary of the run (K = 1: one
    for the whole run, uploaded once); and where it has eddies (``turbulence``, a
    ``scene.Turbulence``), how far they have ridden with it at each of those substeps, ``eddies``
    (substeps,) vec3: X / L, X the integral of the wind over time since the run's start [m] by the
    trapezoid rule over substeps of ``dt`` [s], L the eddy size [m] (zeros without eddies); and
    ``eddy_arguments``, the drag kernel's (intensity, 1 / L [1/m], seed), intensity 0 without."""

    def __init__(self, wp, wind: np.ndarray, substeps: int, device, dt: float = 0.0, turbulence=None):
        self.wp = wp
        self.wind = np.asarray(wind, dtype=np.float64).reshape(-1, 3)
        self.substeps = substeps
        self.turbulent = turbulence is not None and turbulence.intensity > 0
        self.dt = dt
        self._host = wp.empty(substeps, dtype=wp.vec3, device="cpu")  # pageable staging, as PoseTable's
        self.values = wp.zeros(substeps, dtype=wp.vec3, device=device)
        self._eddy_host = wp.empty(substeps, dtype=wp.vec3, device="cpu")
        self.eddies = wp.zeros(substeps, dtype=wp.vec3, device=device)
        self.eddy_arguments = ((turbulence.intensity, 1.0 / turbulence.eddy_size, turbulence.seed) if self.turbulent
                               else (0.0, 1.0, 0))
        if self.turbulent:
            # How far the eddies have ridden at each of the K sampled boundaries; past the last, on at its wind.
            self._rates = self.wind / turbulence.eddy_size  # d(X / L) / dt
            steps = 0.5 * dt * (self._rates[1:] + self._rates[:-1])
            self._sampled = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
        self.upload(0)

    @property
    def animated(self) -> bool:
        """Whether each frame has a table of its own (a time-sampled wind, or eddies riding on it)."""
        return len(self.wind) > 1 or self.turbulent

    def ridden(self, boundaries: np.ndarray) -> np.ndarray:
        """X / L (len(boundaries), 3) at substep boundaries ``boundaries`` (counted from the run's
        start)."""
        last = len(self.wind) - 1
        beyond = np.maximum(np.asarray(boundaries) - last, 0)[:, None]
        return self._sampled[np.minimum(boundaries, last)] + beyond * self.dt * self._rates[last]

    def upload(self, frame_index: int):
        """Fill the table with frame ``frame_index``'s winds (0 = the first step; past the last
        boundary, the last) and eddies."""
        boundaries = np.arange(self.substeps) + frame_index * self.substeps
        self._host.numpy()[:] = self.wind[np.minimum(boundaries, len(self.wind) - 1)]
        self.wp.copy(self.values, self._host)
        if self.turbulent:
            self._eddy_host.numpy()[:] = self.ridden(boundaries)
            self.wp.copy(self.eddies, self._eddy_host)


# [m] Side of the patches whose orientation sizes the air's drag (``air_patches``): the drag
# follows the cloth's tilt against the flow over patches this size, not each face's, whose
# finest wrinkles the passes do not hold (ACCURACY.md, "The air").
PATCH_SIZE = 0.05


def air_patches(points: np.ndarray, triangles: np.ndarray, cloth_of: np.ndarray,
                size: float = PATCH_SIZE) -> np.ndarray:
    """Each point's patch (n,) int32, numbered from 0: the points of one cloth (``cloth_of``, (n,))
    in one cube of side ``size`` [m] of rest space (``points`` (n, 3) [m]) whose rest normals (area
    weighted over ``triangles`` (t, 3)) lean mostly the same way along the same axis: a fold's
    two sides, facing apart, are two patches even within one cube."""
    from .coarse_levels import cube_coordinates, cube_keys
    from .model import cross_rows

    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if not len(points):
        return np.zeros(0, dtype=np.int32)
    a, b, c = (points[triangles[:, k]] for k in range(3))
    twice = np.repeat(cross_rows(b - a, c - a), 3, axis=0)  # each face's twice-area vector, for each corner
    corners = triangles.reshape(-1)
    normals = np.stack([np.bincount(corners, weights=twice[:, k], minlength=len(points)) for k in range(3)], axis=1)
    axis = np.argmax(np.abs(normals), axis=1)
    side = 2 * axis + (normals[np.arange(len(points)), axis] < 0)
    cube = np.unique(cube_keys(np.floor(cube_coordinates(points, size)).astype(np.int64)), return_inverse=True)[1]
    # One key a (cube, cloth, side): six sides a cloth.
    cloths = int(np.max(cloth_of)) + 1
    keys = (cube.reshape(-1).astype(np.int64) * cloths + np.asarray(cloth_of, dtype=np.int64)) * 6 + side
    return np.unique(keys, return_inverse=True)[1].reshape(-1).astype(np.int32)


# What the solver launches a substep where a cloth feels the air, in order (``Solver._drag_in_air``).
AIR_LAUNCHES = ("area vectors", "chunks' sums", "patch normals", "drag and lift")


class PatchChunks(NamedTuple):
    """A patch's points summed in two stages (``kernels.air.chunk_areas``, then ``patch_normals``):
    ``points`` (n,) int32, the points in patch order; ``chunk_start`` (C + 1,) int32, chunk k the
    points ``points[chunk_start[k]:chunk_start[k + 1]]``, every one inside one patch; and
    ``patch_chunk_start`` (P + 1,) int32, patch p's chunks from ``patch_chunk_start[p]`` to
    ``patch_chunk_start[p + 1]``. One thread summing a whole patch left the GPU nearly idle
    (a 5 cm patch of a 1 mm grid holds 2,500 points; the 1024^2 grid's frame took 4.1x as long in
    the air as in still air, BENCHMARKS.md); with chunks of about the square root of the largest
    patch, each thread of either stage sums at most that many."""

    points: np.ndarray
    chunk_start: np.ndarray
    patch_chunk_start: np.ndarray


def patch_chunks(patch: np.ndarray) -> PatchChunks:
    """``PatchChunks`` of the patches ``patch`` (n,) (each point's, numbered from 0, as
    ``air_patches`` gives): chunks of ceil(sqrt(largest patch)) points (at least 8), the last of
    each patch shorter."""
    patch = np.asarray(patch, dtype=np.int64).reshape(-1)
    counts = np.bincount(patch)
    size = max(8, int(np.ceil(np.sqrt(counts.max(initial=0)))))
    chunks = -(-counts // size)  # ceil
    patch_chunk_start = np.concatenate([[0], np.cumsum(chunks)])
    patch_start = np.concatenate([[0], np.cumsum(counts)])
    # Chunk j of patch p starts j * size into the patch; the patches lie end to end, so each
    # chunk ends where the next begins.
    owner = np.repeat(np.arange(len(counts)), chunks)
    within = np.arange(int(patch_chunk_start[-1])) - patch_chunk_start[owner]
    chunk_start = np.concatenate([patch_start[owner] + within * size, [len(patch)]])
    return PatchChunks(np.argsort(patch, kind="stable").astype(np.int32), chunk_start.astype(np.int32),
                       patch_chunk_start.astype(np.int32))
