"""``usdcloth preview``: render a cache headless, to look at a run without a DCC.

Reads the simulated stage (the cache layer over its input), takes every cloth
prim's points at each frame and every collider (meshes as they are, analytic
shapes tessellated, planes as a floor patch), and ray-casts one BVH per frame
with Warp. The camera frames the cloth and colliders at the first frame from
a three-quarter view. A .png gets the last frame, a .gif every frame (GIF needs
Pillow: the ``preview`` extra).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .polygons import triangulate
from .reader import ReadOptions, read_stage
from .scene import ColliderShape
from .shapes import box_mesh, lumpy_sphere, quad_grid

CLOTH_COLOUR = (0.93, 0.45, 0.15)
COLLIDER_COLOUR = (0.62, 0.64, 0.68)
BACKGROUND = (0.12, 0.13, 0.15)


@dataclass
class Camera:
    eye: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    half_width: float
    half_height: float

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel (column, row) of world points [m], as float (n, 2)."""
        d = points - self.eye
        depth = d @ self.forward
        sx = (d @ self.right) / depth / self.half_width
        sy = (d @ self.up) / depth / self.half_height
        return np.stack([(sx + 1) * 0.5 * width - 0.5, (1 - sy) * 0.5 * height - 0.5], axis=1)


def frame_camera(points: np.ndarray, up: np.ndarray, aspect: float, fov_degrees: float = 40.0) -> Camera:
    """A three-quarter view that fits a bounding sphere of ``points``."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = max(float(np.linalg.norm(points - centre, axis=1).max()), 1e-3)
    side = np.cross(up, [0.0, 0.0, 1.0] if abs(up[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    back = np.cross(side, up)
    view = 0.75 * side + 0.85 * back + 0.55 * up  # from the front-right, above
    half_height = np.tan(np.radians(fov_degrees) / 2)
    distance = radius / np.sin(np.arctan(half_height * min(1.0, aspect))) * 1.05
    eye = centre + view / np.linalg.norm(view) * distance
    forward = (centre - eye) / np.linalg.norm(centre - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    return Camera(eye, forward, right, np.cross(right, forward), half_height * aspect, half_height)


def _tube(radius: float, half_height: float, caps: str, segments: int = 32):
    """A cylinder or capsule around canonical Z as triangles."""
    if caps == "sphere":
        points, counts, indices = lumpy_sphere(segments, segments // 2, radius, bumpiness=0.0)
        points = points[:, [0, 2, 1]]  # the sphere's poles on Z
        points[:, 2] += np.sign(points[:, 2]) * half_height
        return points, triangulate(counts, indices)
    angle = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    points = np.vstack([np.c_[ring, np.full(segments, -half_height)], np.c_[ring, np.full(segments, half_height)],
                        [[0, 0, -half_height], [0, 0, half_height]]])
    k = np.arange(segments)
    nxt = (k + 1) % segments
    triangles = np.concatenate([np.stack([k, nxt, nxt + segments], 1), np.stack([k, nxt + segments, k + segments], 1),
                                np.stack([np.full(segments, 2 * segments), nxt, k], 1),
                                np.stack([np.full(segments, 2 * segments + 1), k + segments, nxt + segments], 1)])
    return points, triangles.astype(np.int32)


def _revolved(profile: np.ndarray, segments: int = 32):
    """The surface swept by a (rho, z) ``profile`` (M, 2) from the bottom pole to the top one
    (rho 0 at both ends) about canonical Z, as triangles."""
    angle = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    rings = len(profile)
    points = np.stack([np.outer(profile[:, 0], np.cos(angle)), np.outer(profile[:, 0], np.sin(angle)),
                       np.repeat(profile[:, 1:], segments, axis=1)], axis=2).reshape(-1, 3)
    ring = np.arange(rings - 1)[:, None] * segments
    k = np.arange(segments)[None, :]
    nxt = (k + 1) % segments
    a, b, c, d = ring + k, ring + nxt, ring + segments + nxt, ring + segments + k
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return points, triangles.astype(np.int32)


def _two_radii_profile(shape, bottom: float, top: float, half: float, steps: int = 12) -> np.ndarray:
    """The (rho, z) profile of a frustum or tapered capsule (``ColliderShape``), pole to pole."""
    if shape == ColliderShape.FRUSTUM:
        return np.array([[0.0, -half], [bottom, -half], [top, half], [0.0, half]])
    s = 2.0 * half
    tilt = np.arcsin(np.clip((bottom - top) / s, -1.0, 1.0)) if s > 0 else np.pi / 2 * np.sign(bottom - top)
    low = np.linspace(-np.pi / 2, tilt, steps)  # the bottom sphere up to where the tangent cone leaves it
    high = np.linspace(tilt, np.pi / 2, steps)
    return np.vstack([np.stack([bottom * np.cos(low), -half + bottom * np.sin(low)], 1),
                      np.stack([top * np.cos(high), half + top * np.sin(high)], 1)])


def collider_triangles(collider, pose: int, floor_size: float):
    """World-space (points, triangles) of a collider at pose index ``pose``."""
    dims = collider.dimensions
    if collider.shape == ColliderShape.MESH:
        points, triangles = collider.mesh_points, collider.mesh_triangles
        if collider.deforming:
            points = collider.mesh_point_frames[min(pose, len(collider.mesh_point_frames) - 1)]
    elif collider.shape == ColliderShape.SPHERE:
        points, counts, indices = lumpy_sphere(32, 16, dims[0], bumpiness=0.0)
        triangles = triangulate(counts, indices)
    elif collider.shape == ColliderShape.BOX:
        points, counts, indices = box_mesh(dims)
        triangles = triangulate(counts, indices)
    elif collider.shape in (ColliderShape.CAPSULE, ColliderShape.CYLINDER):
        points, triangles = _tube(dims[0], dims[1], "sphere" if collider.shape == ColliderShape.CAPSULE else "flat")
    elif collider.shape in (ColliderShape.FRUSTUM, ColliderShape.TAPERED_CAPSULE):
        points, triangles = _revolved(_two_radii_profile(collider.shape, *dims))
    else:  # an infinite plane: a floor patch
        points, counts, indices = quad_grid(2, 2, floor_size, floor_size)
        triangles = triangulate(counts, indices)
    k = min(pose, len(collider.rotations) - 1)
    return points @ collider.rotations[k].T + collider.translations[k], np.asarray(triangles, dtype=np.int32)


def write_png(path: Path, image: np.ndarray):
    """Minimal PNG writer: 8-bit RGB, no filtering."""
    height, width, _ = image.shape
    raw = b"".join(b"\x00" + image[row].tobytes() for row in range(height))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)) + \
        chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    path.write_bytes(png)


class Previewer:
    """Renders the frames of a simulated stage; ``render(time)`` returns (H, W, 3) uint8."""

    def __init__(self, path: str, width: int = 480, height: int = 360, device: str | None = None):
        from pxr import Usd, UsdGeom

        from .warp_runtime import init_warp, resolve_device

        self.wp = init_warp()
        self.device = resolve_device(device)
        self.width, self.height = width, height
        self.scene = read_stage(path, ReadOptions())
        self.stage = Usd.Stage.Open(path)
        self.meshes = [UsdGeom.Mesh(self.stage.GetPrimAtPath(c.path)) for c in self.scene.cloths]
        self.meters = self.scene.stage.meters_per_unit
        first = self.scene.stage.frames[0]
        up = np.array([0.0, 1.0, 0.0]) if self.scene.stage.up_axis == "Y" else np.array([0.0, 0.0, 1.0])
        finite = np.vstack([self.cloth_points(first)] + [collider_triangles(c, 0, 1.0)[0]
                                                         for c in self.scene.colliders
                                                         if c.shape != ColliderShape.PLANE])
        self.floor_size = 2.5 * float(np.ptp(finite, axis=0).max())
        self.camera = frame_camera(finite, up, width / height)

    def cloth_points(self, time: float) -> np.ndarray:
        """World positions [m] of every cloth point at ``time``, concatenated in cloth order."""
        parts = []
        for mesh in self.meshes:
            local = np.asarray(mesh.GetPointsAttr().Get(time), dtype=np.float64)
            matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
            parts.append((local @ matrix[:3, :3] + matrix[3, :3]) * self.meters)
        return np.vstack(parts)

    def render(self, time: float) -> np.ndarray:
        from .kernels import render

        wp = self.wp
        points, triangles, colours = [], [], []
        offset = 0
        cloth_world = self.cloth_points(time)
        start = 0
        for cloth in self.scene.cloths:
            count = len(cloth.points)
            points.append(cloth_world[start:start + count])
            triangles.append(cloth.triangles + offset)
            colours.append(np.tile(CLOTH_COLOUR, (len(cloth.triangles), 1)))
            start += count
            offset += count
        pose = int(round((time - self.scene.stage.frames[0]) * self.scene.settings.substeps))
        for collider in self.scene.colliders:
            world, tris = collider_triangles(collider, pose, self.floor_size)
            points.append(world)
            triangles.append(tris + offset)
            colours.append(np.tile(COLLIDER_COLOUR, (len(tris), 1)))
            offset += len(world)
        mesh = wp.Mesh(points=wp.array(np.vstack(points).astype(np.float32), dtype=wp.vec3, device=self.device),
                       indices=wp.array(np.concatenate(triangles).astype(np.int32).ravel(), dtype=wp.int32,
                                        device=self.device))
        colour = wp.array(np.vstack(colours).astype(np.float32), dtype=wp.vec3, device=self.device)
        image = wp.zeros(self.width * self.height, dtype=wp.vec3, device=self.device)
        c = self.camera
        wp.launch(render.cast_rays, dim=self.width * self.height,
                  inputs=[mesh.id, colour, wp.vec3(*c.eye), wp.vec3(*c.forward), wp.vec3(*c.right), wp.vec3(*c.up),
                          c.half_width, c.half_height, self.width, self.height, wp.vec3(*BACKGROUND)],
                  outputs=[image], device=self.device)
        pixels = image.numpy().reshape(self.height, self.width, 3)
        return (np.clip(pixels, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)


def preview(path: str, output: str, *, frames: tuple[int, int] | None = None, every: int = 1, width: int = 480,
            height: int = 360, device: str | None = None) -> list[float]:
    """Render ``path`` (a usdcloth cache) to ``output`` (.png: the last frame; .gif: all). Returns the times."""
    out = Path(output)
    suffix = out.suffix.lower()
    if suffix not in (".png", ".gif"):
        raise UsdClothError("preview output must end in .png or .gif", file=output)
    if not out.parent.resolve().is_dir():
        raise UsdClothError(f"folder {out.parent} does not exist", file=output)
    previewer = Previewer(path, width, height, device)
    first, last = frames or previewer.scene.stage.frames
    times = [float(t) for t in range(first, last + 1, max(every, 1))]
    if suffix == ".png":
        write_png(out, previewer.render(times[-1]))
        return times[-1:]
    try:
        from PIL import Image
    except ImportError:
        raise UsdClothError("GIF output needs Pillow: pip install 'usdcloth[preview]' (or write a .png)",
                            file=output) from None
    images = [Image.fromarray(previewer.render(t)) for t in times]
    fps = previewer.scene.stage.time_codes_per_second / max(every, 1)
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return times
