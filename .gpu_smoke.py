import os, sys, time
import numpy as np
import usdcloth
from pxr import Usd, UsdGeom
from usdcloth.simulate import simulate
from usdcloth.model import particle_model, build_model
from usdcloth.solver import Solver
from usdcloth.reader import read_stage
out = os.environ.get("OUT", "/tmp")
for s in ["flag", "tablecloth", "curtain"]:
    finals = {}
    for dev in ["cpu", "cuda"]:
        path = f"{out}/{s}_{dev}.usdc"
        r = simulate(f"samples/{s}.usda", path, device=dev)
        print(s, dev, r.summary(), flush=True)
        st = Usd.Stage.Open(path)
        scene = read_stage(f"samples/{s}.usda")
        m = UsdGeom.Mesh(st.GetPrimAtPath(scene.cloths[0].path))
        finals[dev] = np.array(m.GetPointsAttr().Get(scene.stage.frames[1]))
        os.remove(path)
    print(s, "cpu vs cuda max |dx| (stage units):", np.abs(finals["cpu"] - finals["cuda"]).max(), flush=True)
# graph replay vs eager on cuda for a 256^2 grid
scene = read_stage("samples/curtain.usda")
model = build_model(scene)
for dev in ["cuda"]:
    solver = Solver(model, frame_dt=1/24, substeps=20, device=dev)
    solver.step_frame(); solver.positions()
    print("graph captured:", solver._graph is not None)
    import warp as wp
    t = time.perf_counter()
    for _ in range(100): solver.step_frame()
    wp.synchronize()
    print("curtain 1200 pts, 20 substeps, ms/frame graph:", (time.perf_counter() - t) * 10)
    solver2 = Solver(model, frame_dt=1/24, substeps=20, device=dev)
    t = time.perf_counter()
    for _ in range(20): solver2._simulate_frame()
    wp.synchronize()
    print("eager ms/frame:", (time.perf_counter() - t) * 50)
