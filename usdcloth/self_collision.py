"""Cloth against cloth on the device: the self-colliding triangles' BVH and the pass that
keeps each of their points off the triangles that are not its own (cloth:selfCollision;
``kernels.self_collide`` has the constraint). Built only where a cloth asks for it.
"""

from __future__ import annotations

import numpy as np

from .mesh_topology import edge_adjacency
from .model import edge_wings, point_distances


class TriangleBvh:
    """A ``wp.Bvh`` over each triangle's box (``triangle_points`` (t,) vec3i on ``device``),
    with the boxes it is built on; ``refit`` fills them (``kernels.self_collide.triangle_bounds``)
    and refits it. Built on the boxes at ``positions``, with no sweep and no growth."""

    def __init__(self, wp, triangle_points, positions, device, block_dim: int = 256):
        self.wp = wp
        self.triangle_points = triangle_points
        self.device = device
        self.block_dim = block_dim
        self.lowers = wp.empty(len(triangle_points), dtype=wp.vec3, device=device)
        self.uppers = wp.empty(len(triangle_points), dtype=wp.vec3, device=device)
        self._fill(positions, positions, 0.0)
        self.bvh = wp.Bvh(self.lowers, self.uppers)

    @property
    def id(self):
        return self.bvh.id

    def _fill(self, positions, previous, grow: float):
        from .kernels import self_collide

        self.wp.launch(self_collide.triangle_bounds, dim=len(self.triangle_points),
                       inputs=[self.triangle_points, positions, previous, grow], outputs=[self.lowers, self.uppers],
                       device=self.device, block_dim=self.block_dim)

    def refit(self, positions, previous, grow: float):
        """Each triangle's box over its corners from ``previous`` to ``positions``, grown by
        ``grow`` [m], and the BVH refit to them."""
        self._fill(positions, previous, grow)
        self.bvh.refit()


class DeviceSelfCollision:
    """What the self-collision pass reads and writes; built once per run.

    The BVH is a ``wp.Bvh`` over each self-colliding triangle's box, swept over the substep
    and grown by the largest contact distance (``kernels.self_collide.triangle_bounds``),
    filled and refit at each pass's start; a point queries it with its own swept box, so a
    point that hardly moves meets only the triangles near it. On a GPU the refit's launches
    go into the frame graph, and Warp's CPU graph records it too (1.19.0 and 1.20.1: a box
    query after a replayed move and refit). A second ``wp.Bvh``, over the triangles' boxes at
    the substep's start, serves a frame's first search for tangles (``find_tangles``).
    The accumulators and untangling directions are int64 fixed point
    (``kernels.fixed_point``), so that a GPU gives the same positions each run.
    Memory: 12 B a point for the input shape, 60 B a point of accumulators, untangling
    directions and tangle marks, 4 B a point and 8 B an edge for each point's edges, 16 B an
    edge for its points and wings, and for each BVH 24 B a triangle of boxes and its nodes
    (~2 a triangle)."""

    def __init__(self, wp, model, device, block_dim: int):
        from .kernels import fixed_point, self_collide

        self.wp = wp
        self.device = device
        self.block_dim = block_dim
        triangles = np.ascontiguousarray(model.self_collision_triangles, dtype=np.int32)
        points = np.unique(triangles)
        self.point_count = len(points)
        self.triangle_points = wp.array(triangles, dtype=wp.vec3i, device=device)
        wings = edge_wings(triangles)
        self.edge_wings = wp.array(wings, dtype=wp.vec4i, device=device)
        self.self_points = wp.array(points.astype(np.int32), dtype=int, device=device)
        # Each point's edges' other ends, point i's at neighbours[neighbour_start[i] .. neighbour_start[i + 1] - 1].
        n = model.particle_count
        start, ends, _ = edge_adjacency(wings[:, :2], n)
        self.neighbour_start = wp.array(start.astype(np.int32), dtype=int, device=device)
        self.neighbours = wp.array(ends.astype(np.int32), dtype=int, device=device)
        # An edge that passes through a triangle has its ends within about its length of it.
        lengths = point_distances(model.particle_position, wings[:, 0], wings[:, 1])
        self.tangle_reach = float(lengths.max()) if len(lengths) else 0.0
        self.rest_position = wp.array(model.particle_position.astype(np.float32), dtype=wp.vec3, device=device)
        self.boxes = TriangleBvh(wp, self.triangle_points, self.rest_position, device, block_dim)
        self.start_boxes = TriangleBvh(wp, self.triangle_points, self.rest_position, device, block_dim)
        self.delta = wp.zeros(n, dtype=fixed_point.vec3l, device=device)
        self.contacts = wp.zeros(n, dtype=wp.int64, device=device)
        self.untangle = wp.zeros(n, dtype=fixed_point.vec3l, device=device)
        # The substep of this frame whose search found the point in a tangle (self_collide.NOT_TANGLED: none).
        self.tangled = wp.full(n, self_collide.NOT_TANGLED, dtype=int, device=device)
        # A pair's contact distance is its point's thickness plus its triangle's mean, at most twice the thickest.
        self.reach = 2.0 * float(model.particle_thickness[points].max()) if len(points) else 0.0
        # A contact's depth is about the contact distance at most, its weighted move that squared.
        self.contact_scale = fixed_point.scale_for(self.reach)
        self.delta_scale = fixed_point.scale_for(self.reach ** 2)

    def find_tangles(self, state, substep: int = 0):
        """Each self-colliding point's untangling direction from the crossings at the substep's
        start (``kernels.self_collide.untangling_directions``). On a frame's first substep
        every edge is searched, through a BVH over the start triangles' own boxes (half the
        candidates of the pass's swept, grown ones: on the bench's 64^2 sphere drape 16 ms
        against 31 ms a call on the CPU); on the others, through the pass's BVH, only the
        edges of points that an earlier substep's search of this frame found in a tangle
        (``tangled``), as those come undone (one launch that all other edges leave at once)."""
        from .kernels import self_collide

        wp = self.wp
        boxes = self.boxes  # the pass's, refit for this substep: its boxes hold the start triangles too
        if substep == 0:
            wp.launch(self_collide.reset_tangled, dim=len(self.tangled), inputs=[self.tangled], device=self.device,
                      block_dim=self.block_dim)
            self.start_boxes.refit(state.particle_previous, state.particle_previous, 0.0)
            boxes = self.start_boxes
        wp.launch(self_collide.untangling_directions, dim=len(self.edge_wings),
                  inputs=[boxes.id, self.edge_wings, self.triangle_points, state.particle_previous, substep],
                  outputs=[self.tangled, self.untangle], device=self.device, block_dim=self.block_dim)

    def untangling_directions(self) -> np.ndarray:
        """(points, 3) float64: each point's untangling direction as the last search left it
        (a sum of unit vectors, one a crossing it is part of; 0 after a pass)."""
        from .kernels import self_collide

        return self.untangle.numpy().astype(np.float64) / self_collide.UNTANGLE_SCALE

    def collide(self, device_model, state, substep: int = 0):
        """One self-collision pass over the substep's positions (``particle_previous``: its start),
        after the search for tangles (``find_tangles``): every edge on a frame's first substep
        (``substep`` 0), and on the others the tangles it found. The points in several
        crossings then reach further (``kernels.self_collide.collide_deep_tangles``, up to
        ``tangle_reach``, the longest edge [m]) before the moves are applied. Searched once a
        frame alone, the bench's 32^2 sphere drape at 10 substeps (CPU) kept 13 of its 23
        crossed edges and the 64^2 one was clear of its 370 only from frame 19 (14 now);
        searching every edge every substep cost 1.75x the frame (180 ms against 103 at 64^2;
        BENCHMARKS.md, "Self-collision: a search for tangles")."""
        from .kernels import self_collide

        wp = self.wp
        self.boxes.refit(state.particle_position, state.particle_previous, self.reach)
        self.find_tangles(state, substep)
        pair_inputs = [device_model.particle_inv_mass, device_model.particle_thickness, device_model.particle_friction,
                       self.rest_position, state.particle_position, state.particle_previous, self.untangle, 1.0,
                       self.delta_scale, self.contact_scale]
        wp.launch(self_collide.collide_self, dim=self.point_count,
                  inputs=[self.boxes.id, self.triangle_points, self.self_points] + pair_inputs,
                  outputs=[self.delta, self.contacts], device=self.device, block_dim=self.block_dim)
        wp.launch(self_collide.collide_deep_tangles, dim=self.point_count,
                  inputs=[self.boxes.id, self.triangle_points, self.self_points, self.neighbour_start, self.neighbours,
                          self.tangle_reach, self.boxes.lowers, self.boxes.uppers] + pair_inputs,
                  outputs=[self.delta, self.contacts], device=self.device, block_dim=self.block_dim)
        wp.launch(self_collide.apply_self_contacts, dim=self.point_count,
                  inputs=[self.self_points, self.delta, self.contacts, self.delta_scale, self.contact_scale],
                  outputs=[state.particle_position, self.untangle],
                  device=self.device, block_dim=self.block_dim)
