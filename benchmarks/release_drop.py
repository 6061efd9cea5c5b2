"""The drop sample (samples/drop.usda: a sheet carried by its pinned top edge that lets go at
frame 18) at finer grids, on a device: ms/frame, set-up seconds and max strain letting go and
holding on (cloth:releaseTime cleared), and whether the frames' device pass (the CUDA writer's,
which takes runs of 16k points and more) writes the same points as the host's pass (forced by
--velocities) in a run that changes models partway.

    python benchmarks/release_drop.py --sizes 24,192 --device cuda [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import usdcloth  # noqa: F401  (registers the schema)
from pxr import Usd, UsdGeom, Vt

from usdcloth.shapes import quad_grid
from usdcloth.simulate import simulate

SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "drop.usda"
SHEET = "/World/Crane/Sheet"


def drop_stage(size: int, folder: Path, *, let_go: bool = True) -> Path:
    """The drop sample with its 1 m sheet as a ``size`` x ``size`` grid (its top row pinned),
    written to ``folder``; ``let_go`` False clears cloth:releaseTime (it is carried throughout)."""
    stage = Usd.Stage.Open(str(SAMPLE))
    points, counts, indices = quad_grid(size, size, 1.0, 1.0)
    sheet = UsdGeom.Mesh(stage.GetPrimAtPath(SHEET))
    sheet.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(points, dtype=np.float32)))
    sheet.GetFaceVertexCountsAttr().Set(Vt.IntArray(counts.tolist()))
    sheet.GetFaceVertexIndicesAttr().Set(Vt.IntArray(indices.tolist()))
    sheet.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.array([points.min(0), points.max(0)], dtype=np.float32)))
    prim = sheet.GetPrim()
    prim.GetAttribute("cloth:pinnedPoints").Set(Vt.IntArray(list(range((size - 1) * size, size * size))))
    if not let_go:
        prim.GetAttribute("cloth:releaseTime").Clear()
    path = folder / f"drop_{size}{'' if let_go else '_held'}.usda"
    stage.GetRootLayer().Export(str(path))
    return path


def world_points(path: Path) -> list[np.ndarray]:
    """The sheet's points at every time sample of the cache at ``path`` (stage units)."""
    stage = Usd.Stage.Open(str(path))
    attribute = UsdGeom.Mesh(stage.GetPrimAtPath(SHEET)).GetPointsAttr()
    return [np.asarray(attribute.Get(time)) for time in attribute.GetTimeSamples()]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="24,192")
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--out", default=None, help="folder for the stages and caches (default: a temporary one)")
    args = parser.parse_args()
    folder = Path(args.out or tempfile.mkdtemp())
    folder.mkdir(parents=True, exist_ok=True)
    for size in (int(s) for s in args.sizes.split(",")):
        runs = {}
        for case, let_go, velocities in (("lets go", True, False), ("held", False, False),
                                         ("lets go, host pass", True, True)):
            source = drop_stage(size, folder, let_go=let_go)
            out = folder / f"{source.stem}{'_host' if velocities else ''}.usdc"
            result = simulate(str(source), str(out), device=args.device, write_velocities=velocities)
            runs[case] = out
            print(f"drop {size}x{size} ({size * size} points), {case}: {result.ms_per_frame:.3f} ms/frame, "
                  f"{result.setup_seconds:.2f} s set-up, {result.scene_seconds:.2f} s reading, max strain "
                  f"{100 * result.max_strain:.2f}% at frame {result.max_strain_frame}", flush=True)
        device_pass, host_pass = world_points(runs["lets go"]), world_points(runs["lets go, host pass"])
        largest = max(float(np.abs(a - b).max()) for a, b in zip(device_pass, host_pass))
        print(f"drop {size}x{size}: {len(device_pass)} frames, device pass against host pass: max difference "
              f"{largest:g}", flush=True)


if __name__ == "__main__":
    main()
