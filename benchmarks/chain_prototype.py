"""Prototype: a grid direction's stretch edges solved as chains, directly, in place of that
direction's two Gauss-Seidel colours (ACCURACY.md, "A grid direction's edges as chains").

The edges of one index offset on a grid numbered row by row (the hanging grid's columns:
offset N, "down"; its rows: offset 1, "across") form paths; each path is one chain, and one
thread solves a chain's linearised XPBD system at once (``solve_chains``): the same substep
as the solver's (``Solver``, whose constraint loop this script replaces with one that
launches the chains where the direction's first colour was and skips its colours), only that
direction's edges solved together instead of in two alternating passes. Prints, for the
solver as it is and with chains, the max edge strain |l - l0| / l0 at the end of the 2 s
swing and over it (every frame's end), as ``newton_compare.py`` measures it.

    python benchmarks/chain_prototype.py --sizes 32,64,128 --substeps 10,20 --chains down,down+across

CPU or CUDA (``--device``; on CUDA each frame is a captured graph, chains and all, and the
plain launch a colour, not one block or fused runs). ms/frame: the step alone, frames 2 on
(after the capture), CUDA events on a GPU, wall time on the CPU.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import warp as wp

from newton_compare import FRAME_DT, SECONDS, build_usdcloth, grid_edges


@wp.kernel
def solve_chains(
    chain_start: wp.array(dtype=int),
    chain_points: wp.array(dtype=int),
    chain_rest: wp.array(dtype=float),
    particle_inv_mass: wp.array(dtype=float),
    scratch_upper: wp.array(dtype=float),
    scratch_rhs: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """Chain c (points chain_points[chain_start[c]:chain_start[c + 1]], edge k between its
    points k and k + 1, rest length chain_rest[k - c + chain_start[c]] [m]) solved at once,
    stiff (alpha~ = 0) and from lambda = 0 (one iteration a substep):

        (J W J^T) dl = -C,  C_k = |x_k+1 - x_k| - L_k,  n_k = (x_k+1 - x_k) / |x_k+1 - x_k|,
        J W J^T tridiagonal: diagonal w_k + w_k+1, off-diagonal -w_k+1 n_k . n_k+1,

    by the Thomas algorithm (forward sweep into the scratch arrays, one slot an edge), then
    x_k += w_k (n_k-1 dl_k-1 - n_k dl_k), point by point on the way back. A point of inverse
    mass 0 (a pin) splits the system and is never written."""
    chain = wp.tid()
    first = chain_start[chain]
    edge_count = chain_start[chain + 1] - first - 1
    slot = first - chain  # a chain has one edge fewer than points
    upper_before = float(0.0)
    rhs_before = float(0.0)
    n_before = wp.vec3(0.0)
    x0 = particle_position[chain_points[first]]
    w0 = particle_inv_mass[chain_points[first]]
    x1 = particle_position[chain_points[first + 1]]
    w1 = particle_inv_mass[chain_points[first + 1]]
    for k in range(edge_count):
        n = wp.normalize(x1 - x0)
        c = wp.length(x1 - x0) - chain_rest[slot + k]
        upper = float(0.0)
        x2 = x1
        w2 = float(0.0)
        if k + 1 < edge_count:
            x2 = particle_position[chain_points[first + k + 2]]
            w2 = particle_inv_mass[chain_points[first + k + 2]]
            upper = -w1 * wp.dot(n, wp.normalize(x2 - x1))
        lower = float(0.0)
        if k > 0:
            lower = -w0 * wp.dot(n_before, n)
        pivot = w0 + w1 - lower * upper_before
        upper_k = float(0.0)
        rhs_k = float(0.0)
        if pivot > 0.0:
            upper_k = upper / pivot
            rhs_k = (-c - lower * rhs_before) / pivot
        scratch_upper[slot + k] = upper_k
        scratch_rhs[slot + k] = rhs_k
        upper_before = upper_k
        rhs_before = rhs_k
        n_before = n
        x0 = x1
        w0 = w1
        x1 = x2
        w1 = w2
    dl_after = float(0.0)
    n_after = wp.vec3(0.0)
    x_high = particle_position[chain_points[first + edge_count]]
    for step in range(edge_count):
        k = edge_count - 1 - step
        high = chain_points[first + k + 1]
        x_low = particle_position[chain_points[first + k]]
        n = wp.normalize(x_high - x_low)
        dl = scratch_rhs[slot + k] - scratch_upper[slot + k] * dl_after
        w_high = particle_inv_mass[high]
        if w_high > 0.0:
            particle_position[high] = x_high + w_high * (n * dl - n_after * dl_after)
        dl_after = dl
        n_after = n
        x_high = x_low
    low = chain_points[first]
    if particle_inv_mass[low] > 0.0:
        particle_position[low] = x_high - particle_inv_mass[low] * n_after * dl_after


def chains_of(pairs: np.ndarray, rest: np.ndarray):
    """The paths of edges of which no two leave a point the same way (one offset of a grid):
    (chain starts, chain points, edge rest lengths), as ``solve_chains`` reads them."""
    following, length = {}, {}
    for (i, j), r in zip(np.sort(pairs, axis=1).tolist(), rest.tolist()):
        following[i], length[i] = j, r
    heads = sorted(set(following) - set(following.values()))
    starts, points, rests = [0], [], []
    for head in heads:
        point = head
        points.append(point)
        while point in following:
            rests.append(length[point])
            point = following[point]
            points.append(point)
        starts.append(len(points))
    return np.array(starts, np.int32), np.array(points, np.int32), np.array(rests, np.float32)


def check_against_dense(edge_count: int = 200, seed: int = 1) -> float:
    """The largest difference [m] between one ``solve_chains`` of a kinked, stretched chain
    pinned at its top and the same linearised step from a dense numpy solve."""
    rng = np.random.default_rng(seed)
    rest = np.full(edge_count, 0.01)
    x = np.zeros((edge_count + 1, 3))
    for k in range(edge_count):
        step = np.array([0.3 * rng.standard_normal(), -1.0, 0.3 * rng.standard_normal()])
        x[k + 1] = x[k] + rest[k] * (1.0 + 0.2 * rng.random()) * step / np.linalg.norm(step)
    w = np.ones(edge_count + 1)
    w[0] = 0.0
    d = np.diff(x, axis=0)
    n = d / np.linalg.norm(d, axis=1)[:, None]
    system = np.diag(w[:-1] + w[1:])
    for k in range(edge_count - 1):
        system[k, k + 1] = system[k + 1, k] = -w[k + 1] * n[k] @ n[k + 1]
    dl = np.linalg.solve(system, -(np.linalg.norm(d, axis=1) - rest))
    expected = x.copy()
    expected[1:] += w[1:, None] * n * dl[:, None]
    expected[:-1] -= w[:-1, None] * n * dl[:, None]
    starts, points, rests = chains_of(np.stack([np.arange(edge_count), np.arange(1, edge_count + 1)], 1), rest)
    positions = wp.array(x.astype(np.float32), dtype=wp.vec3, device="cpu")
    wp.launch(solve_chains, dim=1, inputs=[wp.array(starts, dtype=int, device="cpu"),
                                           wp.array(points, dtype=int, device="cpu"),
                                           wp.array(rests, dtype=float, device="cpu"),
                                           wp.array(w.astype(np.float32), dtype=float, device="cpu"),
                                           wp.zeros(edge_count, dtype=float, device="cpu"),
                                           wp.zeros(edge_count, dtype=float, device="cpu")],
              outputs=[positions], device="cpu")
    return float(np.abs(positions.numpy() - expected).max())


def run(grid, substeps: int, offsets: tuple[int, ...], device: str) -> dict:
    """One 2 s swing of the hanging ``grid`` (build_usdcloth's model, rest points and
    triangles), the ``offsets`` directions' stretch edges as chains."""
    from usdcloth.solver import Solver

    model, points, triangles = grid
    size = int(round(np.sqrt(model.particle_count)))
    edges, rest = grid_edges(points, triangles)
    cuda = wp.get_device(device).is_cuda
    solver = Solver(model, frame_dt=FRAME_DT, substeps=substeps, device=device, use_graph=cuda, one_block=False,
                    fuse_small_runs=False)
    stored = solver.device_model.constraint_rest_length.numpy()
    cell = 1.0 / (size - 1)
    runs_of_offset = {}
    for k, constraint_run in enumerate(solver.launch_runs):
        if constraint_run.length_start < 0:
            continue
        pairs = model.constraint_points[constraint_run.start:constraint_run.start + constraint_run.count]
        lengths = stored[constraint_run.length_start:constraint_run.length_start + constraint_run.count]
        offset = np.unique(np.abs(pairs[:, 1] - pairs[:, 0]))
        if len(offset) == 1 and int(offset[0]) in offsets and np.all(lengths < 1.5 * cell):  # edges, not hinges
            runs_of_offset.setdefault(int(offset[0]), []).append(k)
    chain_launch, replaced = {}, set()
    for runs in runs_of_offset.values():
        pairs = np.concatenate([model.constraint_points[solver.launch_runs[k].start:][:solver.launch_runs[k].count]
                                for k in runs])
        lengths = np.concatenate([stored[solver.launch_runs[k].length_start:][:solver.launch_runs[k].count]
                                  for k in runs])
        starts, chain_points, chain_rest = chains_of(pairs, lengths)
        chain_launch[min(runs)] = (len(starts) - 1, [wp.array(starts, dtype=int, device=device),
                                                     wp.array(chain_points, dtype=int, device=device),
                                                     wp.array(chain_rest, dtype=float, device=device),
                                                     solver.device_model.particle_inv_mass,
                                                     wp.zeros(len(chain_rest), dtype=float, device=device),
                                                     wp.zeros(len(chain_rest), dtype=float, device=device)])
        replaced.update(runs)

    def solve_constraints(inv_dt2):
        """Solver._solve_constraints without tiles or fused runs (off on this grid on the CPU)."""
        if solver._copies_pass_start:
            wp.copy(solver._pass_start_position, solver.state.particle_position)
        level = 0
        for k, constraint_run in enumerate(solver.launch_runs):
            level = solver._prolong_levels_before(k, level)
            if k in chain_launch:
                count, inputs = chain_launch[k]
                wp.launch(solve_chains, dim=count, inputs=inputs, outputs=[solver.state.particle_position],
                          device=device)
            if k not in replaced:
                solver._launch(*solver.constraint_launch(constraint_run, inv_dt2))
        solver._prolong_levels_before(len(solver.launch_runs), level)

    if offsets:
        if solver.tiles is not None or solver._small_run_group_launches or solver.one_block:
            raise SystemExit("the prototype replaces the plain launch a colour only (no tiles, fused runs, one block)")
        solver._solve_constraints = solve_constraints
        wp.load_module(module=sys.modules[__name__], device=device)  # a graph cannot compile inside its capture
    worst, started, step_ms = 0.0, time.perf_counter(), []
    for _ in range(int(round(SECONDS / FRAME_DT))):
        step_ms.append(timed_step(solver, device))
        x = solver.positions()
        strain = np.max(np.abs(np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) - rest) / rest)
        worst = max(worst, strain)
    seconds = time.perf_counter() - started
    return {"size": size, "substeps": substeps, "chain_offsets": sorted(offsets), "replaced_runs": len(replaced),
            "strain_end": float(strain), "strain_over_swing": float(worst), "seconds": seconds,
            "ms_per_frame": float(np.mean(step_ms[1:])), "device": wp.get_device(device).name}


def timed_step(solver, device: str) -> float:
    """Step one frame; its ms (CUDA events on a GPU, wall time on the CPU)."""
    if not wp.get_device(device).is_cuda:
        started = time.perf_counter()
        solver.step_frame()
        return 1000.0 * (time.perf_counter() - started)
    start, end = wp.Event(device, enable_timing=True), wp.Event(device, enable_timing=True)
    wp.record_event(start)
    solver.step_frame()
    wp.record_event(end)
    wp.synchronize_device(device)
    return wp.get_event_elapsed_time(start, end)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="32,64,128")
    parser.add_argument("--substeps", default="10")
    parser.add_argument("--chains", default="none,down,down+across",
                        help="comma-separated variants, each none or directions joined by +: down, across")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json")
    args = parser.parse_args()
    wp.init()
    print(f"one chain against a dense solve: largest difference {check_against_dense():.2e} m", flush=True)
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        grid = build_usdcloth(size)  # once a size: a 1024^2 build takes about half a minute
        for substeps in (int(s) for s in args.substeps.split(",")):
            for variant in args.chains.split(","):
                names = [] if variant == "none" else variant.split("+")
                unknown = set(names) - {"down", "across"}
                if unknown:
                    raise SystemExit(f"--chains: unknown direction {sorted(unknown)[0]!r} (down, across)")
                offsets = tuple({"down": size, "across": 1}[name] for name in names)
                row = run(grid, substeps, offsets, args.device)
                row["chains"] = variant
                rows.append(row)
                print(f"{size}^2 {substeps} x 1, chains {variant}: max strain at the end "
                      f"{100 * row['strain_end']:.2f}%, over the swing {100 * row['strain_over_swing']:.2f}%, "
                      f"{row['ms_per_frame']:.2f} ms/frame on {row['device']} ({row['seconds']:.0f} s)", flush=True)
                if args.json:
                    with open(args.json, "w") as handle:
                        json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
