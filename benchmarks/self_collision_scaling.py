"""Self-collision's cost and effect by resolution: the bench's hanging grid and sphere drape
at N^2 (1 m cloth, 5 mm thickness, 10 substeps x 1 unless --substeps), each with and without
cloth:selfCollision, on one device. Prints a line a scene and size: ms/frame both ways (the
frame graph; ``--frames`` frames after a first), max strain and the edges through the cloth
(``FrameMetrics.self_crossings``) at the end.

    python benchmarks/self_collision_scaling.py --device cuda --sizes 64,256,512 --scenes hanging,sphere
"""

import argparse
import dataclasses
import time

import numpy as np

from usdcloth.bench import build_scene
from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.solver import Solver


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--sizes", default="32,64")
    parser.add_argument("--scenes", default="hanging,sphere")
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--substeps", type=int, default=10)
    args = parser.parse_args()
    for scene_name in args.scenes.split(","):
        for n in (int(v) for v in args.sizes.split(",")):
            scene = build_scene(scene_name, n, 0, args.substeps, 1)
            row = []
            for on in (False, True):
                touching = dataclasses.replace(scene, cloths=[dataclasses.replace(c, self_collision=on)
                                                              for c in scene.cloths])
                solver = Solver(build_model(touching), frame_dt=1 / 24, substeps=args.substeps, device=args.device)
                solver.step_frame()
                solver.positions()
                started = time.perf_counter()
                for _ in range(args.frames):
                    solver.step_frame()
                solver.positions()  # waits for the device
                ms = (time.perf_counter() - started) / args.frames * 1e3
                metrics = MetricsProbe(solver).measure(args.frames + 1)
                row.append((ms, metrics.strain_max, metrics.self_crossings))
            edge = float(np.linalg.norm(scene.cloths[0].points[1] - scene.cloths[0].points[0]))
            (ms_off, strain_off, _), (ms_on, strain_on, crossings) = row
            print(f"{scene_name} {n}^2 (edge {1000 * edge:.1f} mm), {args.substeps} substeps, {args.device}: "
                  f"{ms_off:.3f} -> {ms_on:.3f} ms/frame with self-collision ({ms_on / ms_off:.1f}x); max strain "
                  f"{100 * strain_off:.2f}% -> {100 * strain_on:.2f}%; {crossings} edges through the cloth",
                  flush=True)


if __name__ == "__main__":
    main()
