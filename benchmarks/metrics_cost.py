"""Device cost of the per-frame metrics (``MetricsProbe.record``, which ``simulate``
queues after every frame) on the bench's hanging grid: wall ms a frame of the frame
graph alone and of the graph with the probe's measurement, the device synchronised
around each run; alternating. Then the probe's measurement alone, queued ``--frames``
times in a row, and (``--kernels``, CUDA) each of its kernels' device time from
Warp's event timing of the launches run one by one. Only Solver, MetricsProbe and
the bench's scene are used, so the same script times an older tree
(``PYTHONPATH=old_tree python benchmarks/metrics_cost.py``).

    python benchmarks/metrics_cost.py [--size 1024] [--frames 20] [--repeats 3] [--device cuda] [--kernels]
"""
from __future__ import annotations

import argparse
import time

from usdcloth.bench import build_scene
from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.solver import Solver


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024, help="points per side of the hanging grid")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--device", default=None)
    parser.add_argument("--kernels", action="store_true", help="each kernel's device time (CUDA)")
    args = parser.parse_args()
    model = build_model(build_scene("hanging", args.size, 0, 10, 1))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=1, device=args.device)
    probe = MetricsProbe(solver, capacity=args.frames)
    wp = solver.wp

    def run(measure: bool) -> float:
        wp.synchronize_device(solver.device)
        started = time.perf_counter()
        for frame in range(args.frames):
            solver.step_frame()
            if measure:
                probe.record(frame, frame)
        wp.synchronize_device(solver.device)
        return 1000.0 * (time.perf_counter() - started) / args.frames

    run(True)  # captures the frame graph, loads every kernel
    alone, measured = [], []
    for _ in range(args.repeats):
        alone.append(run(False))
        measured.append(run(True))
    print(f"{model.particle_count} points on {solver.device}: frame graph {', '.join(f'{t:.3f}' for t in alone)} "
          f"ms; with the metrics {', '.join(f'{t:.3f}' for t in measured)} ms; the metrics "
          f"{min(measured) - min(alone):.3f} ms a frame (best against best)")

    def probe_alone() -> float:
        wp.synchronize_device(solver.device)
        started = time.perf_counter()
        for frame in range(args.frames):
            probe.record(frame, frame)
        wp.synchronize_device(solver.device)
        return 1000.0 * (time.perf_counter() - started) / args.frames

    print(f"the measurement alone, {args.frames} in a row: "
          f"{', '.join(f'{probe_alone():.4f}' for _ in range(args.repeats))} ms each")
    if args.kernels and solver.device.is_cuda:
        probe._launch_measurement()  # any kernel not yet loaded as launched alone
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        for _ in range(args.frames):
            probe._launch_measurement()
        totals = {}
        for result in wp.timing_end():
            totals[result.name] = totals.get(result.name, 0.0) + result.elapsed
        for name, total in sorted(totals.items(), key=lambda item: -item[1]):
            print(f"  {name}: {1000.0 * total / args.frames:.1f} us a measurement")


if __name__ == "__main__":
    main()
