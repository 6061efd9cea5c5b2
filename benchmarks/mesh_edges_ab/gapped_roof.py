"""How far above a roof built a panel a slope, each panel ``gap`` short at every ridge and valley,
a dropped cloth stays: gapped_roof.py [--device D] [--prims] GAP_MM [GAP_MM ...] (the CPU by
default; ACCURACY.md's table of gaps). With --prims each panel is a mesh prim of its own.

The stage is tests/conftest.py's ``corrugated_roof_stage`` (the roof tests') (an open 2 m roof of 16
panels, 45-degree slopes 0.25 m from ridge to ridge, a 32 x 32 cloth dropped from 0.3 m, 12
frames through ``simulate`` with the scene's defaults). Prints, per gap, the lowest height [mm]
of any cloth point above the ideal roof over the frames and at which frame and x [m]: negative
is through the roof. It prints which usdcloth it imported: run it from outside the tree measured,
with PYTHONPATH naming that tree (as commands.sh does)."""
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from conftest import corrugated_roof_height, corrugated_roof_stage  # noqa: E402
from pxr import Usd, UsdGeom  # noqa: E402

import usdcloth  # noqa: E402
from usdcloth.simulate import simulate  # noqa: E402

LOCAL_TO_WORLD = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])  # the cloth's rotateX -90, as the test reads it


def lowest_over_frames(gap: float, folder: Path, device: str = "cpu", prims: bool = False):
    """(lowest height [m] above the roof, its frame, its x [m]) of the cloth over the run."""
    stage = corrugated_roof_stage(folder / f"roof_{gap}.usda", panels=True, gap=gap, prims=prims)
    out = str(folder / f"roof_{gap}.usdc")
    simulate(stage, out, device=device)
    result = Usd.Stage.Open(out)  # held: its prims go invalid with it
    cloth = UsdGeom.Mesh(result.GetPrimAtPath("/Cloth"))
    rows = []
    for time in range(1, 13):
        world = np.array(cloth.GetPointsAttr().Get(time), dtype=float) @ LOCAL_TO_WORLD
        height = world[:, 1] + 0.3 - corrugated_roof_height(world[:, 0])
        rows.append((height.min(), time, world[height.argmin(), 0]))
    return min(rows)


if __name__ == "__main__":
    arguments = sys.argv[1:]
    device = "cpu"
    if arguments[:1] == ["--device"]:
        device, arguments = arguments[1], arguments[2:]
    prims = arguments[:1] == ["--prims"]
    arguments = arguments[1:] if prims else arguments
    print(f"usdcloth from {usdcloth.__file__}, on {device}{', a prim a panel' if prims else ''}")
    with tempfile.TemporaryDirectory() as folder:
        for gap_mm in map(float, arguments or ["0", "0.5", "2", "4"]):
            low, frame, x = lowest_over_frames(gap_mm / 1000, Path(folder), device, prims)
            print(f"gap {gap_mm:g} mm: lowest {1000 * low:+.2f} mm above the roof (frame {frame}, x = {x:.4f} m)")
