"""Cloth against cloth on the device: the self-colliding triangles' BVH and the pass that
keeps each of their points off the triangles that are not its own (cloth:selfCollision;
``kernels.self_collide`` has the constraint). Built only where a cloth asks for it.
"""

from __future__ import annotations

import numpy as np


class DeviceSelfCollision:
    """What the self-collision pass reads and writes; built once per run.

    The BVH is a ``wp.Mesh`` over the self-colliding triangles whose points are the
    solver's own positions, so a refit at each pass's start bounds the triangles where
    they are; on a GPU the refit's launches go into the frame graph, while Warp's CPU graph
    does not record one (the solver launches each frame there instead). Memory: 12 B a
    point for the input shape, 16 B a point of accumulators, and the BVH (~2 nodes a
    triangle)."""

    def __init__(self, wp, model, positions, device, block_dim: int):
        """``positions``: the solver state's (n,) vec3 positions [m], which the BVH follows."""
        self.wp = wp
        self.device = device
        self.block_dim = block_dim
        triangles = np.ascontiguousarray(model.self_collision_triangles, dtype=np.int32)
        points = np.unique(triangles)
        self.point_count = len(points)
        self.triangle_points = wp.array(triangles, dtype=wp.vec3i, device=device)
        self.self_points = wp.array(points.astype(np.int32), dtype=int, device=device)
        self.rest_position = wp.array(model.particle_position.astype(np.float32), dtype=wp.vec3, device=device)
        self.mesh = wp.Mesh(points=positions, indices=wp.array(triangles.reshape(-1), dtype=wp.int32, device=device))
        n = model.particle_count
        self.delta = wp.zeros(n, dtype=wp.vec3, device=device)
        self.contacts = wp.zeros(n, dtype=float, device=device)
        self.largest_move = wp.zeros(1, dtype=float, device=device)  # [m], kernels.self_collide.largest_move
        # A pair's contact distance is its point's thickness plus its triangle's mean, at most twice the thickest.
        self.reach = 2.0 * float(model.particle_thickness[points].max()) if len(points) else 0.0

    def collide(self, device_model, state, frictionless: bool = False):
        """One self-collision pass over the substep's positions (``particle_previous``: its
        start), friction included unless ``frictionless``."""
        from .kernels import self_collide

        wp = self.wp
        self.mesh.refit()
        wp.launch(self_collide.largest_move, dim=self.point_count,
                  inputs=[self.self_points, state.particle_position, state.particle_previous],
                  outputs=[self.largest_move], device=self.device, block_dim=self.block_dim)
        wp.launch(self_collide.collide_self, dim=self.point_count,
                  inputs=[self.mesh.id, self.triangle_points, self.self_points, device_model.particle_inv_mass,
                          device_model.particle_thickness, device_model.particle_friction, self.rest_position,
                          state.particle_position, state.particle_previous, self.reach,
                          self.largest_move, 0.0 if frictionless else 1.0],
                  outputs=[self.delta, self.contacts], device=self.device, block_dim=self.block_dim)
        wp.launch(self_collide.apply_self_contacts, dim=self.point_count,
                  inputs=[self.self_points, self.delta, self.contacts],
                  outputs=[state.particle_position, self.largest_move],
                  device=self.device, block_dim=self.block_dim)
