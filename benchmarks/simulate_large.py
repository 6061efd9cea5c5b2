"""``simulate`` end to end on a large cloth, as a user runs it: a stage with one
size x size hanging grid (1 m, pinned along one edge, like the bench's), placed by a
transform (turned 90 degrees about x to lie horizontal, moved up 1.5 m) as every shipped
sample's cloth is, simulated into a .usdc cache; prints the run's summary line and its
ms a frame (stepping, the per-frame metrics, read-back and writing the cache,
pipelined; at 1M points a run writes ~300 MB, and the disk's write-back of the runs
before it may move the figure: compare runs of one call, alternating). Only
``usdcloth.simulate.simulate`` is called, so the same script times an older tree
(``PYTHONPATH=old_tree python benchmarks/simulate_large.py``).

    python benchmarks/simulate_large.py [--size 1024] [--frames 24] [--device cuda] [--folder DIR] [--writers N]
                                        [--parts]

``--parts`` also prints the wall time a frame inside each of the loop's calls (stepping,
read-back waits, metrics, the writer's calls, its commit), each timed where it is called.
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import numpy as np

import usdcloth  # noqa: F401  (registers the schema)
from pxr import Gf, Usd, UsdGeom, Vt
from usdcloth.shapes import quad_grid
from usdcloth.simulate import simulate


def clips_folder_for(cache: Path) -> Path:
    return cache.with_name(f"{cache.stem}.clips")  # clip_writer's (an older tree has none)


def write_stage(path: Path, size: int, frames: int):
    """The hanging grid of ``size`` x ``size`` points under a transform, frames 1 .. frames + 1."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(frames + 1)
    stage.SetTimeCodesPerSecond(24)
    points, counts, indices = quad_grid(size, size, 1.0, 1.0)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Cloth")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.5, 0.0))
    mesh.AddRotateXOp().Set(90.0)
    prim = mesh.GetPrim()
    prim.ApplyAPI("ClothAPI")
    prim.GetAttribute("cloth:pinnedPoints").Set(Vt.IntArray(list(range(size))))
    prim.GetAttribute("cloth:density").Set(0.2)
    stage.GetRootLayer().Save()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024, help="points per side")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--device", default=None, help="cpu, cuda (default: CUDA where there is one)")
    parser.add_argument("--folder", default=None, help="where the stage and cache go (default: a temporary one)")
    parser.add_argument("--writers", type=int, default=1, help="cache writer processes (simulate --writers)")
    parser.add_argument("--parts", action="store_true", help="also time the loop's calls, each where it is called")
    args = parser.parse_args()
    parts = timed_parts() if args.parts else None
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.folder or scratch)
        stage_path = folder / f"hanging_{args.size}.usdc"
        if not stage_path.exists():
            write_stage(stage_path, args.size, args.frames)
        cache = folder / f"hanging_{args.size}_sim.usdc"
        cache.unlink(missing_ok=True)  # each run writes into the same folder state
        shutil.rmtree(clips_folder_for(cache), ignore_errors=True)
        kwargs = {"writers": args.writers} if args.writers > 1 else {}  # an older tree has no writers
        result = simulate(str(stage_path), str(cache), device=args.device, **kwargs)
        print(result.summary())
        print(f"{args.size}^2 under a transform, {result.frames} frames on {result.device}: "
              f"{result.ms_per_frame:.2f} ms/frame (setup {result.setup_seconds:.1f} s, "
              f"the scene {getattr(result, 'scene_seconds', float('nan')):.1f} s)")
        for name, seconds in (parts or {}).items():
            print(f"    {name}: {1000.0 * seconds / result.frames:.2f} ms a frame")


def timed_parts() -> dict:
    """Wrap the calls of simulate's loop with wall timers; returns the totals [s] by name,
    filled as the run goes."""
    import functools
    import time

    from usdcloth import clip_writer, metrics, solver, writer

    totals = {}
    targets = [(solver.Solver, "step_frame"), (solver.Solver, "begin_readback"), (solver.Solver, "finish_readback"),
               (metrics.MetricsProbe, "record"), (writer.CacheWriter, "prepare_frame"),
               (writer.CacheWriter, "author_frame"), (writer.CacheWriter, "commit")]
    clips = getattr(clip_writer, "ClipCacheWriter", None)
    targets += [(clips, name) for name in ("author_frame", "commit", "_frame_from_device")
                if clips is not None and name in vars(clips)]
    # The frames' device pass and what the writers make of it (an older tree has neither).
    targets += [(writer.CacheWriter, "_frame_from_device")] if hasattr(writer.CacheWriter, "_frame_from_device") else []
    try:
        from usdcloth import device_points

        targets += [(device_points.DevicePoints, "begin"), (device_points.DevicePoints, "finish")]
    except ImportError:
        pass
    for owner, name in targets:
        original = getattr(owner, name)
        label = f"{owner.__name__}.{name}"
        totals[label] = 0.0

        def timed(*args, __original=original, __label=label, **kwargs):
            started = time.perf_counter()
            try:
                return __original(*args, **kwargs)
            finally:
                totals[__label] += time.perf_counter() - started

        setattr(owner, name, functools.wraps(original)(timed))
    return totals


if __name__ == "__main__":
    main()
