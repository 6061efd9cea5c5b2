"""A float64 reference of the same model: the solver's substep loop in numpy.

It mirrors the Warp kernels step for step (predict with damping, coloured
Gauss-Seidel XPBD distance constraints, long-range attachments, velocities)
in double precision (the coarse levels of free cloth carried down too), so that running it with many more substeps than a
setting under test gives a converged trajectory of our own model to measure
that setting's error against. Colliders, attachments, self-collision and the air are not mirrored:
``ReferenceSolver`` refuses scenes that have them (``usdcloth report`` takes the
float32 solver itself at many substeps there).
"""

from __future__ import annotations

import numpy as np

from .errors import UsdClothError
from .model import Model, is_unilateral


# ``usdcloth report --reference-precision``: float64 (this mirror), float32 (the solver itself), or
# auto (float64 where this mirrors the stage).
REFERENCE_PRECISIONS = ("auto", "float64", "float32")


class ReferenceSolver:
    """Float64 Gauss-Seidel XPBD on the host: ``step_frame`` and ``positions`` like Solver."""

    @staticmethod
    def mirrors(model: Model) -> bool:
        """Whether the model has only what this mirror steps: cloth and pins that stay (no
        colliders, attachments, pins that follow an animation, self-collision or the air's drag)."""
        return not (model.colliders or len(model.attachment_point) or len(model.surface_attachment_point)
                    or len(model.animated_pin_point) or len(model.self_collision_triangles) or model.has_air)

    def __init__(self, model: Model, *, frame_dt: float, substeps: int, iterations: int = 1):
        if not self.mirrors(model):
            raise UsdClothError("the float64 reference handles cloth and pins only (no colliders, "
                                "attachments, self-collision or air drag)")
        self.model = model
        self.substeps, self.iterations = int(substeps), int(iterations)
        self.dt = frame_dt / self.substeps
        self.gravity = np.asarray(model.gravity, dtype=np.float64)
        self.free = model.particle_inv_mass > 0
        self.x = model.particle_position.astype(np.float64).copy()
        # Half-step velocities, as in the solver: v(-dt/2) = v0 - g dt / 2.
        self.v = np.where(self.free[:, None], model.particle_velocity - 0.5 * self.dt * self.gravity, 0.0)
        self.colours = [slice(int(a), int(b)) for a, b in zip(model.colour_offsets[:-1], model.colour_offsets[1:])]
        # The prolongation levels that go before each colour (index colour count: after the last).
        self.levels_before = [[] for _ in range(len(self.colours) + 1)]
        if model.prolongation is not None:
            for level, colour in enumerate(model.prolongation.before_colour.tolist()):
                self.levels_before[colour].append(level)

    def _prolong(self, level: int, start: np.ndarray):
        """x_p = x0_p + sum_c w_c (x_c - x0_c) for level ``level``'s targets (model.Prolongation)."""
        p = self.model.prolongation
        targets = slice(int(p.level_start[level]), int(p.level_start[level + 1]))
        corners = slice(int(p.corner_start[targets.start]), int(p.corner_start[targets.stop]))
        owner = np.repeat(np.arange(targets.start, targets.stop), np.diff(p.corner_start[targets.start:targets.stop + 1]))
        moved = np.zeros((targets.stop - targets.start, 3))
        corner = p.corner[corners]
        np.add.at(moved, owner - targets.start, p.weight[corners, None] * (self.x[corner] - start[corner]))
        points = p.point[targets]
        self.x[points] = start[points] + moved

    def _solve_colour(self, span: slice, lam: np.ndarray, inv_dt2: float):
        """Delta lambda = (-C - alpha~ lambda) / (w_i + w_j + alpha~) on one colour."""
        m = self.model
        i, j = m.constraint_points[span, 0], m.constraint_points[span, 1]
        wi, wj = m.particle_inv_mass[i], m.particle_inv_mass[j]
        d = self.x[i] - self.x[j]
        length = np.linalg.norm(d, axis=1)
        alpha = m.constraint_compliance[span] * inv_dt2
        denominator = wi + wj + alpha
        ok = (denominator > 0) & (length > 0)
        ok &= ~is_unilateral(m.constraint_kind[span]) | (length > m.constraint_rest_length[span])
        dl = np.zeros_like(length)
        dl[ok] = (-(length[ok] - m.constraint_rest_length[span][ok]) - alpha[ok] * lam[span][ok]) / denominator[ok]
        n = np.zeros_like(d)
        n[ok] = d[ok] / length[ok, None]
        lam[span] += dl
        self.x[i] += n * (wi * dl)[:, None]
        self.x[j] -= n * (wj * dl)[:, None]

    def step_frame(self):
        m, dt = self.model, self.dt
        free = self.free[:, None]
        for _ in range(self.substeps):
            keep = np.maximum(0.0, 1.0 - m.particle_damping * dt)[:, None]
            self.v = np.where(free, self.v * keep + self.gravity * dt, 0.0)
            predicted = np.where(free, self.x + self.v * dt, self.x)
            self.x = predicted.copy()
            lam = np.zeros(m.constraint_count)
            for _ in range(self.iterations):
                start = self.x.copy()
                for colour, span in enumerate(self.colours):
                    for level in self.levels_before[colour]:
                        self._prolong(level, start)
                    self._solve_colour(span, lam, 1.0 / (dt * dt))
                for level in self.levels_before[len(self.colours)]:
                    self._prolong(level, start)
            self.v = np.where(free, self.v + (self.x - predicted) / dt, 0.0)

    def positions(self) -> np.ndarray:
        """Current positions [m], (n, 3) float64."""
        return self.x.copy()
