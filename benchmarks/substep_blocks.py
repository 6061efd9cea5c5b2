"""A substep as one launch of several blocks that wait for each other where a colour ends
(``Solver(one_block=True, substep_blocks=N)``, ``one_block.all_threads_barrier``), against
the solver's own pick (a launch a colour from 64^2 on) and one block, on built-in scenes
of at most ``one_block.SHARED_POINTS`` points: ms/frame of the frame graph, the same
process and device, two readings each in turn; positions after the timed frames against
the solver's pick's (max |dx| [m]: 0 where the order is the same); and, for
``--plain-blocks``, the same with no colour left to the first block alone. Also the cost of the
barrier alone: one launch of N blocks passing ``--barriers`` barriers and nothing else.

    python benchmarks/substep_blocks.py [--scenes hanging,sphere] [--sizes 32,64,90]
                                        [--blocks 1,2,4,8,16,32] [--frames 200] [--device cuda]
                                        [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import warp as wp

from usdcloth.bench import build_scene, graph_ms_per_frame
from usdcloth.kernels import one_block
from usdcloth.model import build_model
from usdcloth.solver import Solver


@wp.func_native("""
#if defined(__CUDA_ARCH__)
__syncthreads();
if (counter != 0) {
    if (threadIdx.x == 0) {
        unsigned int* count = (unsigned int*)(counter);
        if (variant == 1) {  // as CUDA's cooperative groups: a fence, a relaxed add, a volatile poll, a fence
            __threadfence();
            const unsigned int arrived = atomicAdd(count, 1u) + 1u;
            const unsigned int target = ((arrived + gridDim.x - 1u) / gridDim.x) * gridDim.x;
            while ((int)(*(volatile unsigned int*)count - target) < 0) {}
            __threadfence();
        } else {  // relaxed, no fence: no barrier for memory, only the least the waiting costs
            const unsigned int arrived = atomicAdd(count, 1u) + 1u;
            const unsigned int target = ((arrived + gridDim.x - 1u) / gridDim.x) * gridDim.x;
            while ((int)(*(volatile unsigned int*)count - target) < 0) {}
        }
    }
    __syncthreads();
}
#endif
""")
def barrier_variant(counter: wp.uint64, variant: int):
    """The other barriers timed beside ``one_block.all_threads_barrier`` (variant 0)."""
    ...


@wp.kernel
def pass_barriers(barriers: int, counter: wp.uint64, variant: int):
    """``barriers`` all-thread barriers of ``variant`` (0: the solver's) and nothing else."""
    for _ in range(barriers):
        if variant == 0:
            one_block.all_threads_barrier(counter)
        else:
            barrier_variant(counter, variant)


BARRIERS = {0: "release-acquire (the solver's)", 1: "fence-add-poll-fence (cooperative groups')",
            2: "relaxed, no fence (a lower bound, not a barrier for memory)"}


def barrier_us(blocks: int, barriers: int, device: str, variant: int = 0, repeats: int = 20) -> float:
    """Microseconds a barrier (``BARRIERS[variant]``) of ``blocks`` blocks of one_block.THREADS
    costs inside one launch (a launch of ``barriers`` of them, minus one of none, each the
    best of ``repeats``)."""
    counter = wp.zeros(1, dtype=wp.uint32, device=device)
    address = wp.uint64(counter.ptr if blocks > 1 else 0)

    def best(count):
        times = []
        for _ in range(repeats):
            wp.synchronize_device(device)
            started = time.perf_counter()
            wp.launch(pass_barriers, dim=blocks * one_block.THREADS, inputs=[count, address, variant], device=device,
                      block_dim=one_block.THREADS)
            wp.synchronize_device(device)
            times.append(time.perf_counter() - started)
        return min(times)

    best(1)  # compiles
    return 1e6 * (best(barriers) - best(0)) / barriers


def every_block_waits(solver):
    """Before its first frame: every colour of ``solver`` to every block, every block waiting
    for the others wherever a colour ends (no colour the first block's alone)."""
    table = solver.run_table
    table.first_block_alone.zero_()
    table.ends_colour = wp.array(np.minimum(table.ends_colour.numpy(), 1), dtype=int, device=solver.device)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="hanging,sphere")
    parser.add_argument("--sizes", default="32,64,90")
    parser.add_argument("--blocks", default="1,2,4,8,16,32")
    parser.add_argument("--plain-blocks", default="4,16",
                        help="block counts also run with every colour to every block")
    parser.add_argument("--substeps", type=int, default=10)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--barriers", type=int, default=10000)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--json")
    args = parser.parse_args()
    blocks = [int(b) for b in args.blocks.split(",")]
    plain_blocks = [int(b) for b in args.plain_blocks.split(",") if b]
    device = args.device
    result = {"device": wp.get_device(device).name, "barrier_us": {}, "rows": []}
    for variant, name in BARRIERS.items():
        result["barrier_us"][name] = {n: barrier_us(n, args.barriers, device, variant) for n in blocks}
        print(f"barrier {name}, blocks of {one_block.THREADS}: "
              + ", ".join(f"{n} {us:.3f} us" for n, us in result["barrier_us"][name].items()), flush=True)
    for scene in args.scenes.split(","):
        for size in (int(s) for s in args.sizes.split(",")):
            model = build_model(build_scene(scene, size, 0, args.substeps, 1))
            solvers = {"pick": Solver(model, frame_dt=1 / 24, device=device)}
            for n in blocks:
                solvers[f"{n} blocks"] = Solver(model, frame_dt=1 / 24, device=device, one_block=True,
                                                substep_blocks=n)
            for n in plain_blocks:
                solver = Solver(model, frame_dt=1 / 24, device=device, one_block=True, substep_blocks=n)
                every_block_waits(solver)
                solvers[f"{n} blocks, all on every colour"] = solver
            times = {name: [] for name in solvers}
            for _reading in range(2):
                for name, solver in solvers.items():
                    times[name].append(graph_ms_per_frame(solver, args.frames))
            # Every solver has stepped 2 x (warm-up + frames) frames from the same start.
            reference = solvers["pick"].positions()
            row = {"scene": scene, "size": size, "points": model.particle_count,
                   "largest_colour": int(np.diff(model.colour_offsets).max()),
                   "colours": len(model.colour_offsets) - 1, "pick_one_block": solvers["pick"].one_block,
                   "ms": times, "max_dx": {name: float(np.abs(s.positions() - reference).max())
                                           for name, s in solvers.items()}}
            result["rows"].append(row)
            base = min(times["pick"])
            print(f"{scene} {size}^2 ({row['points']} points, {row['colours']} colours, largest "
                  f"{row['largest_colour']}): " + "; ".join(
                      f"{name} {t[0]:.3f}/{t[1]:.3f} ms ({base / min(t):.2f}x, |dx| {row['max_dx'][name]:.1e})"
                      for name, t in times.items()), flush=True)
    if args.json:
        json.dump(result, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
