"""Where old_SAMPLE.usdc and new_SAMPLE.usdc in FOLDER first differ: first_difference.py FOLDER
SAMPLE [SAMPLE ...]. Prints, per sample, the first time sample whose cloth points differ, the
largest difference [m] there and at the frames after it, and at the last."""
import sys

import numpy as np
from pxr import Usd, UsdGeom

folder = sys.argv[1]
for sample in sys.argv[2:]:
    old = Usd.Stage.Open(f"{folder}/old_{sample}.usdc")  # both held: their prims go invalid with them
    new = Usd.Stage.Open(f"{folder}/new_{sample}.usdc")
    for prim in old.Traverse():
        if not prim.IsA(UsdGeom.Mesh) or not UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples():
            continue
        before = UsdGeom.Mesh(prim).GetPointsAttr()
        after = UsdGeom.Mesh(new.GetPrimAtPath(prim.GetPath())).GetPointsAttr()
        times = before.GetTimeSamples()
        gaps = [float(np.abs(np.asarray(before.Get(t)) - np.asarray(after.Get(t))).max()) for t in times]
        first = next((k for k, gap in enumerate(gaps) if gap > 0.0), None)
        if first is None:
            print(f"{sample} {prim.GetPath()}: the same at all {len(times)} time samples")
            continue
        following = ", ".join(f"{times[k]:g}: {gaps[k]:.3g}" for k in range(first, min(first + 6, len(times))))
        print(f"{sample} {prim.GetPath()}: first differs at time {times[first]:g} ({following}; last {gaps[-1]:.3g} m)")
