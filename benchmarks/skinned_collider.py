"""A cloth riding a UsdSkel-skinned platform up (tests/test_skinning.py's stage), on a device
and on the CPU: the cloth's heights at the last frame against the platform's 1.3 m plus the
cloth's 5 mm thickness, and how far the two runs' cloths land apart.

    python benchmarks/skinned_collider.py --device cuda
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from conftest import skinned_platform_stage  # noqa: E402  (registers the schema)
from pxr import Usd, UsdGeom  # noqa: E402

from usdcloth.simulate import simulate  # noqa: E402


def last_frame(path: Path) -> np.ndarray:
    out = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(out.GetPrimAtPath("/Cloth"))
    matrix = np.array(mesh.ComputeLocalToWorldTransform(24)).reshape(4, 4)
    return np.array(mesh.GetPointsAttr().Get(24), dtype=float) @ matrix[:3, :3] + matrix[3, :3]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    source = skinned_platform_stage(folder / "in.usda")
    ends = {}
    for where in ("cpu", args.device):
        simulate(str(source), str(folder / f"{where}.usdc"), device=where)
        ends[where] = last_frame(folder / f"{where}.usdc")
        heights = ends[where][:, 1]
        print(f"{where}: heights at frame 24 {heights.min():.5f} to {heights.max():.5f} m (the platform 1.3 m + 0.005)")
    print(f"{args.device} from cpu: {np.abs(ends[args.device] - ends['cpu']).max():.2e} m at most")


if __name__ == "__main__":
    main()
