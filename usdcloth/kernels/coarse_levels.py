"""Rest-surface queries for ``usdcloth.coarse_levels`` (CPU, at model build)."""

import warp as wp


@wp.func
def share_a_corner(mesh: wp.uint64, face_a: int, face_b: int):
    """True when triangles face_a and face_b of the mesh have a point in common."""
    indices = wp.mesh_get(mesh).indices
    for i in range(3):
        for j in range(3):
            if indices[3 * face_a + i] == indices[3 * face_b + j]:
                return True
    return False


@wp.kernel
def chord_on_surface(
    mesh: wp.uint64,
    rest_position: wp.array(dtype=wp.vec3),
    pairs: wp.array(dtype=wp.vec2i),
    step: float,
    tolerance: float,
    on_surface: wp.array(dtype=wp.int32),
):
    """Pair (a, b): 1 when every sample X_a + t (X_b - X_a), at most ``step`` [m]
    apart, lies within ``tolerance`` * |X_b - X_a| of the mesh and the nearest
    triangles of consecutive samples share a point; else 0."""
    tid = wp.tid()
    start = rest_position[pairs[tid][0]]
    chord = rest_position[pairs[tid][1]] - start
    length = wp.length(chord)
    samples = int(wp.ceil(length / step)) + 1
    limit = tolerance * length + 1.0e-6 * step
    previous_face = int(-1)
    result = int(1)
    for s in range(samples):
        p = start + chord * (float(s) / float(samples - 1))
        query = wp.mesh_query_point_no_sign(mesh, p, limit)  # no result: nothing within limit
        if not query.result:
            result = 0
            break
        if previous_face >= 0 and previous_face != query.face:
            if not share_a_corner(mesh, previous_face, query.face):
                result = 0
                break
        previous_face = query.face
    on_surface[tid] = result
