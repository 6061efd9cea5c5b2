"""tests/test_filtering.py's two cloths on the device: /A filters the ball, /Group/B the floor
(named on the cloths, then on the colliders); prints where each cloth ends and the run's
penetration counts. python benchmarks/results/2026-12-25-h100-filtering/filtered_pairs_gpu.py [DEVICE]"""
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "tests"))
from test_filtering import heights, two_cloths_stage  # noqa: E402

from usdcloth.simulate import simulate  # noqa: E402

device = sys.argv[1] if len(sys.argv) > 1 else "cuda"
folder = Path(tempfile.mkdtemp())
for side in ("cloth", "collider"):
    source = two_cloths_stage(folder / f"{side}.usda", filter_on=side)
    result = simulate(str(source), str(folder / f"{side}.usdc"), device=device)
    a, b = heights(folder / f"{side}.usdc", "/A", 24), heights(folder / f"{side}.usdc", "/Group/B", 24)
    print(f"{side}-side filters on {result.device}: /A at y {a.min():.6f}..{a.max():.6f} m (the floor's contact "
          f"distance -0.995), /Group/B at most {b.max():.3f} m (through the floor), penetration counts "
          f"{sorted(set(m.penetration_count for m in result.metrics))}")
