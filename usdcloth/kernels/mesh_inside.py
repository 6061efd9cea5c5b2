"""Which points lie inside a closed mesh collider, for ``usdcloth inspect`` (on the CPU): cloth
that starts inside a solid is pushed out in the first frame, which inspect warns of."""

import warp as wp

from .mesh_collide import query_closed_mesh


@wp.kernel
def inside_mesh(mesh: wp.uint64, closed: int, points: wp.array(dtype=wp.vec3), inside: wp.array(dtype=int)):
    """inside[i] = 1 where points[i] [m], in the mesh's frame, lies inside the closed mesh
    (``closed`` 1, or 2 for a solid with holes) as the first frame's pass reads it
    (``mesh_collide.query_closed_mesh``)."""
    i = wp.tid()
    query = query_closed_mesh(mesh, closed, points[i])
    inside[i] = int(query.result and query.sign < 0.0)
