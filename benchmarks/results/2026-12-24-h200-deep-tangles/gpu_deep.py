"""Deep tangles on one GPU: each self-colliding case simulated twice in one process (each its own
Solver, graph and cache), the runs' points compared frame by frame; ms/frame, max strain and
the crossed edges by frame (the twenty-fourth run's gpu_cmp_det.py with these cases)."""
import dataclasses, json, os, sys, tempfile, time
import numpy as np
from pxr import Usd, UsdGeom
from usdcloth.reader import ReadOptions
from usdcloth.simulate import simulate

SAMPLES = os.path.join(os.getcwd(), "samples")  # run from the repository root (or a copy with its samples)
tree = sys.argv[1]
DEVICE = os.environ.get("DEVICE", "cuda")
SMOKE = os.environ.get("SMOKE") == "1"


def cache_points(path):
    stage = Usd.Stage.Open(path)
    frames = {}
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            attr = UsdGeom.Mesh(prim).GetPointsAttr()
            for t in attr.GetTimeSamples():
                frames.setdefault(t, []).append(np.asarray(attr.Get(t), dtype=np.float32))
    return {t: np.concatenate(v) for t, v in sorted(frames.items())}


cases = [
    ("layers", "layers.usda", ReadOptions()),
    ("layers 20 substeps", "layers.usda", ReadOptions(substeps=20, max_strain=0.0)),
    ("layers 25 substeps", "layers.usda", ReadOptions(substeps=25, max_strain=0.0)),
    ("layers 30 substeps", "layers.usda", ReadOptions(substeps=30, max_strain=0.0)),
    ("layers max strain 6%", "layers.usda", ReadOptions(max_strain=0.06)),
    ("tablecloth self-collision", "tablecloth.usda", ReadOptions(self_collision=True)),
]
if os.environ.get("BENCH_ONLY") == "1":
    cases = []
folder = tempfile.mkdtemp()
if SMOKE:
    cases = [("hanging grid jacobi", "hanging_grid.usda", ReadOptions(method="jacobi", frames=(1, 6)))]
for label, name, options in cases:
    runs = []
    for k in range(2):
        out = os.path.join(folder, f"{label.replace(' ', '_')}_{k}.usdc")
        result = simulate(os.path.join(SAMPLES, name), out, options=options, device=DEVICE)
        runs.append((cache_points(out), result.ms_per_frame, max(m.strain_max for m in result.metrics),
                     [m.self_crossings for m in result.metrics]))
    first = runs[0][0]
    same = []
    for other in runs[1:]:
        frames_equal = sum(np.array_equal(first[t], other[0][t]) for t in first)
        diff = max(float(np.abs(first[t] - other[0][t]).max()) for t in first)
        same.append({"frames_equal": int(frames_equal), "frames": len(first), "max_abs_diff_m": diff})
    print(json.dumps({"tree": tree, "case": label, "ms_per_frame": [round(r[1], 3) for r in runs],
                      "max_strain": [round(r[2], 5) for r in runs],
                      "crossings_per_run_total": [int(sum(r[3])) for r in runs],
                      "crossings_last_frame": [int(r[3][-1]) if r[3] else 0 for r in runs],
                      "crossings_by_frame_run_1": runs[0][3],
                      "against_first_run": same}), flush=True)

from usdcloth.bench import build_scene
from usdcloth.metrics import count_self_crossings
from usdcloth.model import build_model
from usdcloth.solver import Solver
import warp as wp

for scene_name, size, substeps, frames in (("sphere", 64, 10, 30), ("sphere", 64, 20, 30), ("sphere", 256, 10, 30),
                                           ("hanging", 256, 10, 30)) if not SMOKE else (("sphere", 16, 10, 12),):
    scene = build_scene(scene_name, size, 0, substeps, 1)
    scene = dataclasses.replace(scene, cloths=[dataclasses.replace(c, self_collision=True) for c in scene.cloths])
    model = build_model(scene)
    runs = []
    for k in range(int(os.environ.get("RUNS", "2"))):
        solver = Solver(model, frame_dt=1 / 24, substeps=substeps, device=DEVICE, contact_strain_limit=True)
        solver.prepare(capture=True)
        positions, seconds = [], 0.0
        for frame in range(frames):
            wp.synchronize()
            started = time.perf_counter()
            solver.step_frame()
            wp.synchronize()
            if frame >= 2:
                seconds += time.perf_counter() - started
            positions.append(solver.positions())
        crossings = [count_self_crossings(positions[f], model.self_collision_triangles) for f in range(frames)]
        runs.append((positions, 1000 * seconds / (frames - 2), crossings))
    same = [{"frames_equal": int(sum(np.array_equal(a, b) for a, b in zip(runs[0][0], r[0]))),
             "max_abs_diff_m": float(max(np.abs(a - b).max() for a, b in zip(runs[0][0], r[0])))} for r in runs[1:]]
    print(json.dumps({"tree": tree, "case": f"bench {scene_name} {size}^2 {substeps} substeps self-collision",
                      "ms_per_frame": [round(r[1], 3) for r in runs],
                      "crossings_by_frame": [r[2] for r in runs], "against_first_run": same}), flush=True)
