"""What each analytic collider a PointInstancer scatters costs a frame on this device: the
stones sample (1,024 points, 40 substeps, the contact strain limit's second collision pass)
with 0, 14, 56 and 224 instances (a third of them boxes, the rest spheres, 5 cm, random on
the ground), 24 frames through `usdcloth simulate`, ms/frame from its summary line.

    python benchmarks/instanced_colliders_scaling.py [--device cpu|cuda]
"""
import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdGeom

SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "stones.usda"

parser = argparse.ArgumentParser()
parser.add_argument("--device", default="cpu")
parser.add_argument("--counts", default="0,14,56,224")
args = parser.parse_args()
folder = Path(tempfile.mkdtemp())
sample = Usd.Stage.Open(str(SAMPLE))  # held: its layer is copied from for each count
for n in (int(c) for c in args.counts.split(",")):
    stage = Usd.Stage.CreateInMemory()
    stage.GetRootLayer().TransferContent(sample.GetRootLayer())
    scatter = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Scatter"))
    rng = np.random.default_rng(1)
    positions = np.stack([rng.uniform(-0.45, 0.45, n), np.full(n, 0.02), rng.uniform(-0.45, 0.45, n)], 1)
    scatter.GetProtoIndicesAttr().Set([int(k % 3 == 2) for k in range(n)])
    scatter.GetPositionsAttr().Set([Gf.Vec3f(*p) for p in positions])
    scatter.GetOrientationsAttr().Set([Gf.Quath(1.0)] * n)
    scatter.GetScalesAttr().Set([Gf.Vec3f(0.05)] * n)
    path = folder / f"stones_{n}.usda"
    stage.GetRootLayer().Export(str(path))
    run = subprocess.run([sys.executable, "-m", "usdcloth", "simulate", str(path), "-o", str(folder / f"out_{n}.usdc"),
                          "--frames", "1:25", "--no-progress", "--device", args.device], capture_output=True, text=True)
    line = run.stdout.strip() if run.returncode == 0 else run.stderr.strip()
    print(f"{n} instances: {line.split(': ', 1)[-1].split(' after')[0]}", flush=True)
