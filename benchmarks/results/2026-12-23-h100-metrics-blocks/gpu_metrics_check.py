"""The block reductions on the GPU against numpy: strain max/mean/histogram total, bending,
energies, and the one-launch residual at 2 iterations."""
import sys

import numpy as np

from usdcloth.bench import build_scene
from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.solver import Solver


def dihedral(x, p):
    xi, xj, xk, xl = (x[p[:, c]] for c in range(4))
    e = xj - xi
    n1 = np.cross(e, xk - xi)
    n2 = np.cross(xl - xi, e)
    e_hat = e / np.linalg.norm(e, axis=1)[:, None]
    return np.arctan2((np.cross(n1, n2) * e_hat).sum(1), (n1 * n2).sum(1))


for size, iterations in ((64, 1), (64, 2), (256, 2), (1024, 1)) if len(sys.argv) < 3 else ((16, 1), (16, 2)):
    model = build_model(build_scene("hanging", size, 0, 10, iterations))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=iterations, device=sys.argv[1] if len(sys.argv) > 1 else "cuda")
    for _ in range(8):
        solver.step_frame()
    probe = MetricsProbe(solver)
    first = probe.measure(8)
    second = probe.measure(8)  # from the zeros the first left
    x = solver.state.particle_position.numpy().astype(np.float64)
    edges, rest = probe.edge_points.numpy(), probe.edge_rest.numpy().astype(np.float64)
    strain = (np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) - rest) / rest
    hinges, rest_angle = probe.hinge_points.numpy(), probe.hinge_rest.numpy()
    error = np.abs(dihedral(x, hinges) - rest_angle)
    error = np.where(error > np.pi, 2 * np.pi - error, error)
    row = dict(strain_max=(first.strain_max, strain.max()), strain_mean=(first.strain_mean, strain.mean()),
               bend_max=(first.bend_error_max, error.max()), bend_mean=(first.bend_error_mean, error.mean()),
               histogram_total=(int(probe.histogram_table.numpy()[0].sum()), len(edges)))
    if probe.residual_measurable:
        pairs = solver.device_model.constraint_points.numpy()
        lengths = solver.device_model.constraint_rest_length.numpy()
        anchor = solver.device_model.particle_anchor_distance.numpy()
        lam = solver.state.constraint_lambda.numpy()
        squares = 0.0
        for run in solver.constraint_runs:
            ij = pairs[run.start:run.start + run.count]
            signed = (anchor[ij[:, 1]] - anchor[ij[:, 0]] if run.length_start < 0
                      else lengths[run.length_start:run.length_start + run.count].astype(np.float64))
            C = np.linalg.norm(x[ij[:, 0]] - x[ij[:, 1]], axis=1) - np.abs(signed)
            r = C + (run.compliance / solver.dt ** 2 * lam[run.lambda_start:run.lambda_start + run.count]
                     if run.lambda_start >= 0 else 0.0)
            squares += (r[(signed >= 0) | (C > 0)] ** 2).sum()
        row["residual"] = (first.residual_rms, np.sqrt(squares / model.constraint_count))
    same = repr(first.as_dict()) == repr(second.as_dict())  # NaN residuals too
    worst = max(abs(a - b) / max(abs(b), 1e-12) for a, b in row.values())
    print(f"{size}^2 x {iterations} iterations: relative differences from numpy at most {worst:.2e}; "
          f"second measurement equal to the first: {same}; " + ", ".join(f"{k} {a:.6g}/{b:.6g}" for k, (a, b) in row.items()))
    sys.stdout.flush()
