"""Pinned points that follow their prim's animation, on a device: for the banner sample and
the three stages of tests/test_attachments.py (a driving, turning parent; the cloth's own
points rising; both), how far the pins land from where the animation puts them (over every
frame), the run's max strain, and how far the whole cloth lands from the same run on the CPU.

    python benchmarks/animated_pins.py --device cuda [--out FOLDER]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

import usdcloth  # noqa: F401,E402  (registers the schema)
from pxr import Usd, UsdGeom  # noqa: E402
from test_attachments import pinned_cloth_stage  # noqa: E402

from usdcloth.reader import read_stage  # noqa: E402
from usdcloth.simulate import simulate  # noqa: E402


def world_points(path: Path, prim: str, time: int, meters_per_unit: float) -> np.ndarray:
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(prim))
    matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
    return (np.array(mesh.GetPointsAttr().Get(time), dtype=float) @ matrix[:3, :3] + matrix[3, :3]) * meters_per_unit


def check(name: str, source: Path, device: str, folder: Path) -> str:
    scene = read_stage(str(source))
    cloth = scene.cloths[0]
    first, last = scene.stage.frames
    runs = {}
    for where in ("cpu", device):
        out = folder / f"{name}_{where}.usdc"
        result = simulate(str(source), str(out), device=where)
        runs[where] = (out, result.max_strain)
    pin_error = cloth_apart = 0.0
    for time in range(first, last + 1):
        on_device = world_points(runs[device][0], cloth.path, time, scene.stage.meters_per_unit)
        on_cpu = world_points(runs["cpu"][0], cloth.path, time, scene.stage.meters_per_unit)
        authored = cloth.pin_animation.positions([(time - first) * scene.settings.pose_substeps])[0]
        pin_error = max(pin_error, float(np.abs(on_device[cloth.pinned_points] - authored).max()))
        cloth_apart = max(cloth_apart, float(np.abs(on_device - on_cpu).max()))
    return (f"| {name} | {device} | {pin_error:.2e} | {100 * runs[device][1]:.2f}% | {100 * runs['cpu'][1]:.2f}% | "
            f"{cloth_apart:.2e} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--out", default=None, help="folder for the caches (a temporary one by default)")
    args = parser.parse_args()
    folder = Path(args.out or tempfile.mkdtemp())
    folder.mkdir(parents=True, exist_ok=True)
    stages = {"banner": REPO / "samples" / "banner.usda"}
    for name, moving_parent, deforming in (("parent-moves", True, False), ("points-animate", False, True),
                                           ("both", True, True)):
        place = folder / name
        place.mkdir(exist_ok=True)
        stages[name] = pinned_cloth_stage(place, moving_parent=moving_parent, deforming=deforming)
    print("| stage | device | pins from the animation (m, max over frames) | max strain | on the CPU | "
          "cloth from the CPU's (m, max) |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for name, source in stages.items():
        print(check(name, source, args.device, folder), flush=True)


if __name__ == "__main__":
    main()
