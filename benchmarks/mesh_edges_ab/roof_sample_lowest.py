"""How far above samples/roof.usda's corrugated roof a simulated cloth stays: roof_sample_lowest.py
CACHE (a cache of samples/roof.usda). Prints the lowest height [mm] of any cloth point over the
roof above its ideal surface, over every frame, and at the last frame: negative is through it."""
import sys
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from conftest import corrugated_roof_height  # noqa: E402

stage = Usd.Stage.Open(sys.argv[1])  # held: its prims go invalid with it
mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Cloth"))
lowest = []
for time in mesh.GetPointsAttr().GetTimeSamples():
    local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    world = local @ matrix[:3, :3] + matrix[3, :3]
    over = (np.abs(world[:, 0]) < 1.0) & (np.abs(world[:, 2]) < 1.0)
    lowest.append((world[over, 1] - corrugated_roof_height(world[over, 0])).min())
print(f"lowest {1000 * min(lowest):+.2f} mm above the roof (frame {int(np.argmin(lowest)) + 1}), "
      f"{1000 * lowest[-1]:+.2f} mm at the last frame")
