"""A copy of a stage with every ClothAPI mesh's points moved by up to AMOUNT metres each way
(uniform, seeded): nudge.py IN OUT AMOUNT SEED."""
import sys, numpy as np
from pxr import Usd, UsdGeom, Vt
src, dst, amount, seed = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
stage = Usd.Stage.Open(src); mpu = UsdGeom.GetStageMetersPerUnit(stage); rng = np.random.default_rng(seed)
for prim in stage.Traverse():
    if prim.IsA(UsdGeom.Mesh) and "ClothAPI" in str(prim.GetMetadata("apiSchemas")):
        attr = UsdGeom.Mesh(prim).GetPointsAttr(); p = np.asarray(attr.Get(), dtype=np.float64)
        p += rng.uniform(-1, 1, p.shape) * amount / mpu; attr.Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)))
stage.GetRootLayer().Export(dst)
