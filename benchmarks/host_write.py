"""Host cost of writing one frame into the cache, per part, at a given cloth size: what
``simulate`` does with each frame's positions after they reach the host (the NaN /
runaway check from the extents, and CacheWriter's prim-local points, extent, Vt array and
time sample, the layer saved as it goes), for a cloth whose local space is the world's
and for one turned, moved and in centimetres (every shipped sample's cloth has a
transform). No solver runs. Only CacheWriter's prepare_frame / max_world_coordinate /
author_frame are called, so the same script times an older tree's writer too
(``PYTHONPATH=old_tree python benchmarks/host_write.py``). With ``--writers N`` (N >= 2) the
frames go to ClipCacheWriter's N writer processes, and a run's time includes waiting for
them to take the last frame (``drain``; their last saves, like the layer's final save, are
left out).

    python benchmarks/host_write.py [--size 1024] [--frames 10] [--repeats 6] [--pass-threads N] [--writers N]
                                    [--slots N]
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
import types

import numpy as np

from usdcloth.bench import build_scene
from usdcloth.model import ClothRange
from usdcloth.writer import CacheWriter


def turned_and_moved(scene):
    """The scene with its cloth prim turned 30 degrees about y, moved and in cm units."""
    angle = np.radians(30.0)
    world_from_local = np.eye(4)
    world_from_local[:3, :3] = [[np.cos(angle), 0.0, -np.sin(angle)], [0.0, 1.0, 0.0],
                                [np.sin(angle), 0.0, np.cos(angle)]]
    world_from_local[3, :3] = [20.0, 150.0, -5.0]
    cloth = dataclasses.replace(scene.cloths[0], world_from_local=world_from_local[None])
    stage = dataclasses.replace(scene.stage, meters_per_unit=0.01)
    return dataclasses.replace(scene, cloths=[cloth], stage=stage)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024, help="points per side of the hanging grid")
    parser.add_argument("--frames", type=int, default=10, help="frames a run")
    parser.add_argument("--repeats", type=int, default=6, help="runs of each cloth, alternating")
    parser.add_argument("--pass-threads", type=int, default=None,
                        help="threads of the compiled points pass (writer.PASS_THREADS, and slices small enough "
                             "for that many; default: the writer's)")
    parser.add_argument("--writers", type=int, default=1, help="writer processes (>= 2: value clips)")
    parser.add_argument("--slots", type=int, default=None, help="frames the writers' shared buffer holds "
                        "(default: ClipCacheWriter's)")
    args = parser.parse_args()
    if args.pass_threads is not None:
        import usdcloth.writer

        usdcloth.writer.PASS_THREADS = args.pass_threads
        # Slices of at least POINTS_PER_PASS_THREAD: lowered so that this cloth makes that many.
        usdcloth.writer.POINTS_PER_PASS_THREAD = min(usdcloth.writer.POINTS_PER_PASS_THREAD,
                                                     max(1024, args.size * args.size // args.pass_threads))
    scenes = {"local space = world": build_scene("hanging", args.size, 0, 10, 1)}
    scenes["turned, moved, cm"] = turned_and_moved(scenes["local space = world"])
    count = len(scenes["local space = world"].cloths[0].points)
    model = types.SimpleNamespace(cloths=[ClothRange("/Cloth", 0, count)], particle_count=count)
    positions = np.random.default_rng(0).random((count, 3), dtype=np.float32)
    out = str(tempfile.gettempdir() + "/usdcloth_host_write.usdc")

    def run(scene) -> tuple[float, dict]:
        """ms a frame of simulate's frame handling (its ``finish``), and of each part."""
        if args.writers > 1:
            from usdcloth.clip_writer import ClipCacheWriter

            writer = ClipCacheWriter(scene, model, out, writers=args.writers, slots=args.slots)
        else:
            writer = CacheWriter(scene, model, out)
        parts = {"prepare_frame (local points and extent)": 0.0, "check from the extents": 0.0,
                 "author_frame (Vt array, time sample, saves)": 0.0, "drain (writers take the last frames)": 0.0}
        try:
            writer.author_frame(writer.prepare_frame(0, positions))
            started = time.perf_counter()
            for index in range(1, args.frames + 1):
                t0 = time.perf_counter()
                frame = writer.prepare_frame(index, positions)
                t1 = time.perf_counter()
                writer.check_frame(frame, positions)
                t2 = time.perf_counter()
                writer.author_frame(frame)
                t3 = time.perf_counter()
                for name, seconds in zip(parts, (t1 - t0, t2 - t1, t3 - t2)):
                    parts[name] += seconds
            t3 = time.perf_counter()
            if args.writers > 1:  # an older tree's CacheWriter has no drain
                writer.drain()
            parts["drain (writers take the last frames)"] += time.perf_counter() - t3
            total = time.perf_counter() - started
        finally:
            writer.discard()
        return 1000.0 * total / args.frames, {name: 1000.0 * s / args.frames for name, s in parts.items()}

    results = {name: [] for name in scenes}
    names = list(scenes)
    for repeat in range(args.repeats):
        for name in names if repeat % 2 == 0 else names[::-1]:
            results[name].append(run(scenes[name]))
    for name, runs in results.items():
        totals = [total for total, _ in runs]
        print(f"{count} points, {name}: a frame as simulate writes it, median {np.median(totals):.2f} ms "
              f"over {len(totals)} runs ({', '.join(f'{t:.2f}' for t in totals)})")
        for part in runs[0][1]:
            print(f"    {part}: median {np.median([parts[part] for _, parts in runs]):.2f} ms")


if __name__ == "__main__":
    main()
