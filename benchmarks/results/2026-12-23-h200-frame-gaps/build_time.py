import sys, time, tempfile, functools
from pathlib import Path
sys.path.insert(0, "benchmarks")
from simulate_large import write_stage
from usdcloth.reader import read_stage
from usdcloth import model as model_mod
import usdcloth.kernels.colouring, usdcloth.kernels.shortest_paths  # warp import outside the timing
totals = {}
names = ["vertex_masses", "edges_and_hinges", "dihedral_angles", "nearest_pins", "long_range_pairs", "tethers",
         "direction_classes", "distinct_row_ids", "colour_in_groups", "movable_points_only", "merge_prolongation",
         "_with_mesh_facts"]
for name in names:
    orig = getattr(model_mod, name)
    def timed(*a, __o=orig, __n=name, **k):
        t = time.perf_counter()
        try: return __o(*a, **k)
        finally: totals[__n] = totals.get(__n, 0) + time.perf_counter() - t
    setattr(model_mod, name, timed)
size = int(sys.argv[1])
d = tempfile.mkdtemp()
write_stage(Path(d) / "in.usdc", size, 24)
scene = read_stage(str(Path(d) / "in.usdc"))
t1 = time.perf_counter(); model = model_mod.build_model(scene); t2 = time.perf_counter()
print(f"{size}^2: build_model {t2 - t1:.2f} s, constraints {model.constraint_count}, colours {model.colour_count}")
for k, v in sorted(totals.items(), key=lambda kv: -kv[1]): print(f"  {k}: {v:.2f} s")
print(f"  the rest: {t2 - t1 - sum(totals.values()):.2f} s")
