"""Host cost of writing one frame into the cache, per part, at a given cloth size: what
``simulate`` does with each frame's positions after they reach the host (the copy out
of the pinned buffer, the NaN / runaway check, and CacheWriter.write_frame: prim-local
points, the extent, the Vt array and the time sample). No solver runs.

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
    args = parser.parse_args()
    scene = build_scene("hanging", args.size, 0, 10, 1)
    count = len(scene.cloths[0].points)
    model = types.SimpleNamespace(cloths=[ClothRange(scene.cloths[0].path, 0, count)], particle_count=count)
    writer = CacheWriter(scene, model, str(tempfile.gettempdir() + "/usdcloth_host_write.usdc"))
    positions = np.random.default_rng(0).random((count, 3), dtype=np.float32)
    frame = iter(range(10 ** 9))

    parts = {
        "copy from the pinned buffer": lambda: positions.copy(),
        "NaN / runaway check": lambda: _check_finite(positions, model, scene, 0),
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


if __name__ == "__main__":
    main()
