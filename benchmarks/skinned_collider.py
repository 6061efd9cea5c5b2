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

from conftest import add_grid_cloth, add_skinned_mesh, new_stage  # noqa: E402  (registers the schema)
from pxr import Gf, Usd, UsdGeom  # noqa: E402

from usdcloth.shapes import quad_grid  # noqa: E402
from usdcloth.simulate import simulate  # noqa: E402


def platform_stage(path: Path) -> Path:
    stage = new_stage(path, frames=(1, 24))
    points, counts, indices = quad_grid(3, 3, 2.0, 2.0)
    platform = add_skinned_mesh(stage, "/Character", np.asarray(points) @ [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
                                + [0, 1, 0], counts, indices, joint_translations={1: (0, 1, 0), 24: (0, 1.3, 0)},
                                joint_rotations={1: 0.0})
    platform.GetPrim().ApplyAPI("ClothColliderAPI")
    cloth = add_grid_cloth(stage, "/Cloth", 6, 6, size=0.5)
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.05, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    return path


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
    source = platform_stage(folder / "in.usda")
    ends = {}
    for where in ("cpu", args.device):
        simulate(str(source), str(folder / f"{where}.usdc"), device=where)
        ends[where] = last_frame(folder / f"{where}.usdc")
        heights = ends[where][:, 1]
        print(f"{where}: heights at frame 24 {heights.min():.5f} to {heights.max():.5f} m (the platform 1.3 m + 0.005)")
    print(f"{args.device} from cpu: {np.abs(ends[args.device] - ends['cpu']).max():.2e} m at most")


if __name__ == "__main__":
    main()
