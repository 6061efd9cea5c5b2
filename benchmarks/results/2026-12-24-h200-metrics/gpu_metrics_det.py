"""Run-to-run repeatability of the per-frame metrics on one GPU: each case run three times in
one process (each its own Solver and probe), the rows' figures compared field by field; and the
measurement's own cost a frame (graph replay, synchronised), at 64^2, 256^2 and 1024^2."""
import json, math, os, sys, tempfile, time
import numpy as np
import warp as wp
from usdcloth.bench import build_scene
from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.reader import ReadOptions
from usdcloth.simulate import simulate
from usdcloth.solver import Solver

SAMPLES = os.path.join(os.getcwd(), "samples")  # run from the repository root
tree = sys.argv[1]
DEVICE = os.environ.get("DEVICE", "cuda")
SMOKE = os.environ.get("SMOKE") == "1"


def differing(rows_a, rows_b):
    """{field: frames whose value differs} between two runs' metric rows (NaN equals NaN)."""
    fields = {}
    for a, b in zip(rows_a, rows_b):
        for key, value in a.items():
            other = b[key]
            same = value == other or (isinstance(value, float) and math.isnan(value) and math.isnan(other))
            if not same:
                fields[key] = fields.get(key, 0) + 1
    return fields


def report(label, runs):
    print(json.dumps({"tree": tree, "case": label, "frames": len(runs[0]),
                      "differing_fields_against_first_run": [differing(runs[0], r) for r in runs[1:]],
                      "strain_mean_last": [r[-1]["strain_mean"] for r in runs],
                      "total_energy_last": [r[-1]["total_energy"] for r in runs]}), flush=True)


cases = [("layers", "layers.usda", ReadOptions()),
         ("tablecloth", "tablecloth.usda", ReadOptions()),
         ("hanging grid", "hanging_grid.usda", ReadOptions()),
         ("hanging grid jacobi", "hanging_grid.usda", ReadOptions(method="jacobi")),
         ("cape", "cape.usda", ReadOptions()),
         ("rock", "rock.usda", ReadOptions())]
if SMOKE:
    cases = [("hanging grid", "hanging_grid.usda", ReadOptions(frames=(1, 4)))]
folder = tempfile.mkdtemp()
for label, name, options in cases:
    runs = []
    for k in range(3):
        out = os.path.join(folder, f"{label.replace(' ', '_')}_{k}.usdc")
        result = simulate(os.path.join(SAMPLES, name), out, options=options, device=DEVICE)
        runs.append([m.as_dict() for m in result.metrics])
    report(label, runs)

sizes = ((16, 4),) if SMOKE else ((256, 30), (1024, 12))
for scene_name, size, frames in [(s, n, f) for s in ("hanging", "sphere") for n, f in sizes]:
    model = build_model(build_scene(scene_name, size, 0, 10, 1))
    runs = []
    for k in range(3):
        solver = Solver(model, frame_dt=1 / 24, substeps=10, device=DEVICE, contact_strain_limit=True)
        solver.prepare(capture=DEVICE != "cpu")
        probe = MetricsProbe(solver)
        rows = []
        for frame in range(frames):
            solver.step_frame()
            rows.append(probe.measure(frame + 1).as_dict())
        runs.append(rows)
    report(f"bench {scene_name} {size}^2 10 x 1", runs)

for size in ((16,) if SMOKE else (64, 256, 1024)):
    model = build_model(build_scene("hanging", size, 0, 10, 1))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device=DEVICE)
    solver.prepare(capture=DEVICE != "cpu")
    probe = MetricsProbe(solver)
    solver.step_frame()
    for _ in range(5):
        probe.record(0, 1)
    wp.synchronize()
    samples = []
    for _ in range(5):
        started = time.perf_counter()
        for _ in range(100):
            probe.record(0, 1)
        wp.synchronize()
        samples.append((time.perf_counter() - started) * 10.0)  # ms a measurement
    print(json.dumps({"tree": tree, "case": f"measurement cost hanging {size}^2", "ms_per_measurement": sorted(samples),
                      "blocks": int(getattr(probe, "block_partials", np.zeros((1, 0))).shape[1])}), flush=True)
