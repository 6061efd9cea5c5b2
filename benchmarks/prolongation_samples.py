"""The draping samples' frame graphs with and without their coarse levels carried down.

For each sample, ms/frame of the frame graph (``bench.graph_ms_per_frame``: 24 frames after 2
warm-up frames) with ``Solver(prolong_coarse_levels=False / True)``, a substep as the solver
picks it (one block on CUDA for these) and with small runs fused, ``--repeats`` times in turn.
BENCHMARKS.md (seventh GPU run) has its readings.

    python benchmarks/prolongation_samples.py [--samples tablecloth,rock] [--repeats 2] [--device cuda]
"""
from __future__ import annotations

import argparse

from usdcloth.bench import graph_ms_per_frame
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.solver import Solver


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", default="tablecloth,rock")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--device", default="cuda")
    args = parser.parse_args()
    for name in args.samples.split(","):
        scene = read_stage(f"samples/{name}.usda")
        model = build_model(scene)
        for repeat in range(args.repeats):
            for prolong in (False, True):
                for one_block in (None, False):
                    solver = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps,
                                    iterations=scene.settings.iterations, device=args.device,
                                    contact_strain_limit=scene.settings.contact_strain_limit,
                                    prolong_coarse_levels=prolong, one_block=one_block)
                    ms = graph_ms_per_frame(solver, 24, warmup=2)
                    launches = "one block" if solver.one_block else "fused" if solver.small_run_groups else "per colour"
                    print(f"{name} rep {repeat} prolong {prolong} {launches} {ms:.3f} ms/frame", flush=True)


if __name__ == "__main__":
    main()
