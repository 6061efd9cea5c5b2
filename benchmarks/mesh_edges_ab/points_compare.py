"""Every time sample's points of old_SAMPLE.usdc against new_SAMPLE.usdc in FOLDER (commands.sh's
caches): points_compare.py FOLDER SAMPLE [SAMPLE ...]. Prints, per sample, how many time samples
its cloth prims hold and the largest difference of any point [m]."""
import sys

import numpy as np
from pxr import Usd, UsdGeom

folder = sys.argv[1]
for sample in sys.argv[2:]:
    old = Usd.Stage.Open(f"{folder}/old_{sample}.usdc")  # both held: their prims go invalid with them
    new = Usd.Stage.Open(f"{folder}/new_{sample}.usdc")
    count, largest = 0, 0.0
    for prim in old.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        before = UsdGeom.Mesh(prim).GetPointsAttr()
        after = UsdGeom.Mesh(new.GetPrimAtPath(prim.GetPath())).GetPointsAttr()
        times = before.GetTimeSamples()
        if not times:
            continue
        assert times == after.GetTimeSamples(), (sample, prim.GetPath())
        for time in times:
            largest = max(largest, float(np.abs(np.asarray(before.Get(time)) - np.asarray(after.Get(time))).max()))
        count += len(times)
    print(f"{sample} {count} time samples, max difference {largest}")
