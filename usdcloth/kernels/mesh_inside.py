"""Which points lie inside a closed mesh collider, for ``usdcloth inspect`` (on the CPU): cloth
that starts inside a solid is pushed out in the first frame, which inspect warns of."""

import warp as wp


@wp.kernel
def inside_mesh(mesh: wp.uint64, holes: int, points: wp.array(dtype=wp.vec3), inside: wp.array(dtype=int)):
    """inside[i] = 1 where points[i] [m], in the mesh's frame, lies inside the closed mesh: by the
    sign of the ray votes at its closest point, or, for a solid with holes (``holes`` 1), the
    winding number's, as the first frame's pass reads it (``mesh_collide.push_out_from_deep_inside``)."""
    i = wp.tid()
    if holes != 0:
        query = wp.mesh_query_point_sign_winding_number(mesh, points[i], 1.0e30)
    else:
        query = wp.mesh_query_point(mesh, points[i], 1.0e30)
    inside[i] = int(query.result and query.sign < 0.0)
