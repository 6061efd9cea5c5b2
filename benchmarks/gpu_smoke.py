"""First checks on a GPU machine: every sample on the CPU and on CUDA (same kernels, so the
results should agree to float32 round-off), each sample's substeps on CUDA as one block and with
its small runs fused against a launch a colour (the same positions: max |dx| 0.0 in every run so
far; and which one the solver picks), the CUDA frame graph against
eager frames, and the mesh-collider scaling on both devices. Results print; JSON goes under $OUT.

    python benchmarks/gpu_smoke.py [--quick]    (--quick: no mesh-collider scaling)
"""
import os, sys, time, subprocess
from pathlib import Path
import numpy as np
import usdcloth
from pxr import Usd, UsdGeom
from usdcloth.simulate import simulate
from usdcloth.model import build_model
from usdcloth.solver import Solver
from usdcloth.reader import read_stage
import warp as wp
out = os.environ.get("OUT", "/tmp")
SAMPLES = sorted(path.stem for path in Path("samples").glob("*.usda"))  # every shipped sample
print("device:", wp.get_device("cuda").name, flush=True)
for s in SAMPLES:
    finals = {}
    for dev in ["cpu", "cuda"]:
        path = f"/tmp/{s}_{dev}.usdc"
        r = simulate(f"samples/{s}.usda", path, device=dev)
        print(s, dev, r.summary(), flush=True)
        st = Usd.Stage.Open(path)
        scene = read_stage(f"samples/{s}.usda")
        m = UsdGeom.Mesh(st.GetPrimAtPath(scene.cloths[0].path))
        finals[dev] = np.array(m.GetPointsAttr().Get(scene.stage.frames[1]))
    print(s, "cpu vs cuda, last frame max |dx| (stage units):", float(np.abs(finals["cpu"] - finals["cuda"]).max()), flush=True)
# one block a substep and fused small runs against a launch a colour, on CUDA (frames 1-24 of each sample)
LAUNCHES = {"per colour": (False, False), "fused": (False, True), "one block": (True, None)}
for s in SAMPLES:
    scene = read_stage(f"samples/{s}.usda")
    model = build_model(scene)
    finals, times = {}, {}
    for name, (one_block, fuse) in LAUNCHES.items():
        solver = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps,
                        iterations=scene.settings.iterations, device="cuda", one_block=one_block, fuse_small_runs=fuse,
                        contact_strain_limit=scene.settings.contact_strain_limit)
        solver.step_frame()
        wp.synchronize()
        t = time.perf_counter()
        for _ in range(23): solver.step_frame()
        wp.synchronize()
        times[name] = (time.perf_counter() - t) / 23 * 1000
        finals[name] = solver.positions()
    auto = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device="cuda")
    picked = "one block" if auto.one_block else "fused" if auto.small_run_groups else "per colour"
    print(s, f"{model.particle_count} pts {scene.settings.substeps}x{scene.settings.iterations}: "
          + ", ".join(f"{name} {ms:.3f}" for name, ms in times.items()) + f" ms/frame (auto: {picked}); "
          "frame 24 max |dx| [m] against per colour: "
          + ", ".join(f"{name} {float(np.abs(finals[name] - finals['per colour']).max())}" for name in LAUNCHES
                      if name != "per colour"), flush=True)
# graph replay vs eager on cuda
model = build_model(read_stage("samples/curtain.usda"))
for use_graph in (True, False):
    solver = Solver(model, frame_dt=1/24, substeps=20, device="cuda", use_graph=use_graph)
    solver.step_frame(); solver.positions()
    wp.synchronize()
    t = time.perf_counter()
    for _ in range(100): solver.step_frame()
    wp.synchronize()
    print("curtain 1200 pts 20x1 graph" if use_graph else "curtain eager", "captured:", solver._graph is not None,
          "ms/frame: %.3f" % ((time.perf_counter() - t) * 10), flush=True)
if "--quick" in sys.argv:  # gpu_session.py times the mesh colliders itself
    sys.exit(0)
subprocess.run([sys.executable, "benchmarks/mesh_collider_scaling.py", "--device", "cuda", "--passes", "200",
                "--json", f"{out}/mesh_scaling_cuda.json"], check=False)
subprocess.run([sys.executable, "benchmarks/mesh_collider_scaling.py", "--device", "cpu", "--passes", "20"], check=False)
