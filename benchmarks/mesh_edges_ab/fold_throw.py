"""A point thrown round the free edge of a U-shaped open mesh: fold_throw.py [--device D].

The fold of tests/conftest.py's ``folded_sheet``, as tests/test_mesh_colliders.py throws it (arms
4 mm apart, 2 mm contact distance), built as one welded piece or as two panels joined across a 1 mm
gap at the bend. The
point rests by the upper arm's free edge, is thrown 9 mm a substep down and back round it, and
should stay inside the U (0 < y < 4 mm). Prints y [mm] after each of 3 frames for both folds,
and which usdcloth it imported: run it with PYTHONPATH naming the tree measured."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from conftest import folded_sheet  # noqa: E402

import usdcloth  # noqa: E402
from usdcloth.model import particle_model  # noqa: E402
from usdcloth.solver import Solver  # noqa: E402


def throw(bend_gap: float, device: str) -> list[float]:
    model = particle_model([[1.001, 0.0055, 0.0]], masses=[1.0], gravity=(0, 0, 0), thickness=0.002,
                           friction=0.0, colliders=[folded_sheet(bend_gap)])
    solver = Solver(model, frame_dt=1 / 240, substeps=1, device=device)
    solver.step_frame()
    start = solver.positions()[0].astype(float)
    sides = solver.colliders.contact_state.numpy().copy()
    solver.load_state(start[None], np.array([[-0.004, -0.008, 0.0]]) * 240)
    solver.colliders.contact_state.assign(sides)
    heights = []
    for _ in range(3):
        solver.step_frame()
        heights.append(1000 * float(solver.positions()[0, 1]))
    return heights


if __name__ == "__main__":
    device = sys.argv[2] if sys.argv[1:2] == ["--device"] else "cpu"
    for bend_gap, name in [(0.0, "one piece"), (0.001, "two panels 1 mm apart at the bend")]:
        heights = ", ".join(f"{y:+.3f}" for y in throw(bend_gap, device))
        print(f"{name}: y after 3 frames {heights} mm; {device}; usdcloth from {usdcloth.__file__}")
