"""Ray casting for headless previews: one ray per pixel against one BVH mesh."""

import warp as wp


@wp.kernel
def cast_rays(
    mesh: wp.uint64,
    triangle_colour: wp.array(dtype=wp.vec3),
    eye: wp.vec3,
    forward: wp.vec3,
    right: wp.vec3,
    up: wp.vec3,
    half_width: float,
    half_height: float,
    width: int,
    height: int,
    background: wp.vec3,
    image: wp.array(dtype=wp.vec3),
):
    """Pinhole camera; shading = colour * (0.25 + 0.75 |n . d|) (a head light, both faces lit)."""
    tid = wp.tid()
    px = tid % width
    py = tid // width
    sx = (2.0 * (float(px) + 0.5) / float(width) - 1.0) * half_width
    sy = (1.0 - 2.0 * (float(py) + 0.5) / float(height)) * half_height
    direction = wp.normalize(forward + right * sx + up * sy)
    hit = wp.mesh_query_ray(mesh, eye, direction, 1.0e6)
    colour = background
    if hit.result:
        colour = triangle_colour[hit.face] * (0.25 + 0.75 * wp.abs(wp.dot(hit.normal, direction)))
    image[tid] = colour
