"""Host cost of writing one frame into the cache, per part, at a given cloth size: what
``simulate`` does with each frame's positions after they reach the host (the copy out
of the pinned buffer, the NaN / runaway check, and CacheWriter.write_frame: prim-local
points, the extent, the Vt array and the time sample; the check as a pass of its own and
from the extents, as simulate makes it). No solver runs.

    python benchmarks/host_write.py [--size 1024] [--frames 10]
"""
from __future__ import annotations

import argparse
import tempfile
import time
import types

import numpy as np

from usdcloth.bench import build_scene
from usdcloth.model import ClothRange
from usdcloth.simulate import _check_finite
from usdcloth.writer import CacheWriter, extent_of, vec3f_array


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024, help="points per side of the hanging grid")
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=6, help="runs of each way of writing a frame, alternating")
    args = parser.parse_args()
    scene = build_scene("hanging", args.size, 0, 10, 1)
    count = len(scene.cloths[0].points)
    model = types.SimpleNamespace(cloths=[ClothRange(scene.cloths[0].path, 0, count)], particle_count=count)
    writer = CacheWriter(scene, model, str(tempfile.gettempdir() + "/usdcloth_host_write.usdc"))
    positions = np.random.default_rng(0).random((count, 3), dtype=np.float32)
    frame = iter(range(10 ** 9))
    prepared = writer.prepare_frame(0, positions)

    parts = {
        "copy from the pinned buffer": lambda: positions.copy(),
        "NaN / runaway check, a pass over the positions": lambda: _check_finite(positions, model, scene, 0),
        "NaN / runaway check from the extents (simulate's)":
            lambda: _check_finite(positions, model, scene, 0, bound=writer.max_world_coordinate(prepared)),
        "extent": lambda: extent_of(positions),
        "Vt array": lambda: vec3f_array(positions),
        "write_frame (all of it)": lambda: writer.write_frame(next(frame), positions),
    }
    for name, part in parts.items():
        part()
        started = time.perf_counter()
        for _ in range(args.frames):
            part()
        print(f"{count} points, {name}: {1000 * (time.perf_counter() - started) / args.frames:.2f} ms/frame")

    def with_a_pass(target, index):
        """simulate's frame before the twelfth session: the check's own pass, then write_frame."""
        _check_finite(positions, model, scene, index)
        target.write_frame(index, positions)

    def from_the_extents(target, index):
        """simulate's frame now (its ``finish``): the check bounded by the extents."""
        this = target.prepare_frame(index, positions)
        _check_finite(positions, model, scene, index, bound=target.max_world_coordinate(this))
        target.author_frame(this)

    # A fresh writer for each run, the two ways alternating: the layer's growing store of
    # frames, and this machine's noise, would bias a fixed order.
    runs = {with_a_pass: [], from_the_extents: []}
    for repeat in range(args.repeats):
        for way in (with_a_pass, from_the_extents) if repeat % 2 == 0 else (from_the_extents, with_a_pass):
            target = CacheWriter(scene, model, str(tempfile.gettempdir() + "/usdcloth_host_write.usdc"))
            way(target, 0)
            started = time.perf_counter()
            for index in range(1, args.frames + 1):
                way(target, index)
            runs[way].append(1000 * (time.perf_counter() - started) / args.frames)
    labels = {with_a_pass: "the check a pass of its own (before)", from_the_extents: "the check from the extents (now)"}
    for way, times in runs.items():
        print(f"{count} points, a frame as simulate writes it, {labels[way]}: median {np.median(times):.2f} "
              f"ms/frame over {len(times)} runs ({', '.join(f'{t:.2f}' for t in times)})")

if __name__ == "__main__":
    main()
