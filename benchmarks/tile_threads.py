"""The tiles' launch at other block sizes: a built-in scene with its mesh colours in tiles
(``Solver(tile_mesh_runs=True)``) at each of ``--threads`` threads a tile, against fused
small runs alone (the solver's default), ms/frame of the frame graph, the same process and
device; positions after the timed frames compared (the block size changes no order).
BENCHMARKS.md, sixth GPU run: 256 threads beat 512 on the 1024^2 grid (1.13x against 1.06x).

    python benchmarks/tile_threads.py [--scenes hanging,sphere] [--sizes 1024] [--threads 256,512]
                                      [--json PATH]
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from usdcloth.bench import build_scene, graph_ms_per_frame
from usdcloth.model import build_model
from usdcloth.solver import Solver


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="hanging,sphere")
    parser.add_argument("--sizes", default="1024")
    parser.add_argument("--threads", default="256,512")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = []
    for scene in args.scenes.split(","):
        for size in (int(s) for s in args.sizes.split(",")):
            model = build_model(build_scene(scene, size, 0, 10, 1))
            fused = Solver(model, frame_dt=1 / 24, device="cuda", one_block=False)
            baseline = graph_ms_per_frame(fused, args.frames)
            row = {"scene": scene, "size": size, "fused_ms": baseline, "tiled_ms": {}, "max_dx_between_threads": 0.0}
            first = None
            for threads in (int(t) for t in args.threads.split(",")):
                tiled = Solver(model, frame_dt=1 / 24, device="cuda", one_block=False, tile_mesh_runs=True)
                tiled.tile_threads = threads  # before the first frame is captured
                row["tiled_ms"][threads] = graph_ms_per_frame(tiled, args.frames)
                positions = tiled.positions()
                if first is None:
                    first = positions
                row["max_dx_between_threads"] = max(row["max_dx_between_threads"],
                                                    float(np.abs(positions - first).max()))
                row["tile_points"] = int(np.diff(tiled.tiles.tile_point_offsets).max())
            rows.append(row)
            print(f"{scene} {size}^2: fused {baseline:.3f} ms/frame; tiled "
                  + ", ".join(f"{t} threads {ms:.3f} ({baseline / ms:.2f}x)" for t, ms in row["tiled_ms"].items())
                  + f"; tiles of {row['tile_points']} points; max |dx| between block sizes "
                  f"{row['max_dx_between_threads']}", flush=True)
    if args.json:
        json.dump(rows, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
