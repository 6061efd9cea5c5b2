"""How a substep's constraints launch: the coloured runs (``ConstraintRun``), the runs a
fused launch of one block takes (``small_run_groups``), whether a whole substep is one
block (``one_block_suits``), where the coarse levels are carried down, and the plan of
them all (``launch_plan``, ``LaunchPlan``) that ``solver.Solver`` follows. Host-side
numpy only: no Warp arrays here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .model import ANCHORED, Model
from .scene import SolverMethod
from .tiles import TilePlan, plan_mesh_tiles

# The largest colour one block takes, for a whole substep (``one_block_suits``) or among the
# small runs it fuses (``small_run_groups``): one and a half passes of its 1024 threads. A
# launch a colour costs ~2 us whatever it holds, one block's pass over a colour grows with
# the colour. H200, 10 x 1, fifth GPU run (BENCHMARKS.md): a whole substep as one block is
# fastest where the largest colour holds 491-990 constraints (hanging grid and sphere drape
# 32^2, 45^2: 1.06-1.11x against fused runs), fused small runs where it holds 2006-3992
# (sphere 64^2, 90^2: 1.10x, 1.40x against one block); the samples (286-1121) stay one
# block, 1.01-1.13x faster than fused runs and 1.15-1.74x than a launch a colour.
ONE_BLOCK_MAX_CONSTRAINTS_PER_COLOUR = 1536
# CUDA threads a block for every launch but the one-block ones. H100, 10 x 1, fifth GPU run,
# two readings each, ms/frame at 128 / 256 threads: hanging 64^2 0.563 / 0.595, 256^2
# 0.857 / 0.865, 1024^2 4.123 / 4.181 (one reading); sphere drape, fused, 64^2 0.808 / 0.843,
# 256^2 1.507 / 1.704; 32 and 64 no better than 128 (32 slower at 1024^2: 4.750).
DEFAULT_BLOCK_DIM = 128
MAX_BLOCK_DIM = 1024  # threads a block, on CUDA and in Warp's CPU launches
# Fewest runs worth a fused launch: two runs (hanging 64^2: 1,280 constraints on 2,368
# points) ran 0.94x as fast fused, the gathering and scattering of their points costing
# more than the launch saved; 24-35 runs ran 1.07-1.52x as fast. Four is between the two,
# not measured.
MIN_FUSED_RUNS = 4


def one_block_suits(model: Model) -> bool:
    """Whether a substep of ``model`` is faster as one launch of one block than as a
    launch a colour (with small runs fused) on CUDA: its points fit the block's shared
    memory and its largest colour holds at most ONE_BLOCK_MAX_CONSTRAINTS_PER_COLOUR
    constraints."""
    from .kernels.one_block import SHARED_POINTS

    sizes = np.diff(model.colour_offsets)
    return (0 < model.particle_count <= SHARED_POINTS and len(sizes) > 0
            and int(sizes.max()) <= ONE_BLOCK_MAX_CONSTRAINTS_PER_COLOUR)


def small_run_groups(runs: list, constraint_points: np.ndarray, max_count: int, max_floats: int,
                     points_after: dict | None = None) -> list:
    """Where ``Solver`` may fuse runs into one launch of one block
    (``solve_small_runs_in_one_block``): maximal stretches of consecutive runs of at most
    ``max_count`` constraints each, of MIN_FUSED_RUNS runs or more, cut where the block's
    shared memory would pass ``max_floats`` floats (4 a point they touch, 3 a
    constraint). ``points_after[k]``: points the block must hold too if it holds run k (what
    a prolongation right after run k reads and writes). Returns (first run, end run) pairs."""
    points_after = points_after or {}
    groups, begin, touched, constraints = [], None, set(), 0

    def close(end):
        if begin is not None and end - begin >= MIN_FUSED_RUNS:
            groups.append((begin, end))

    for k, run in enumerate(runs):
        if run.count > max_count:
            close(k)
            begin, touched, constraints = None, set(), 0
            continue
        points = set(np.unique(constraint_points[run.start:run.start + run.count]).tolist())
        points |= points_after.get(k, set())
        if 4 * len(points) + 3 * run.count > max_floats:  # not even alone
            close(k)
            begin, touched, constraints = None, set(), 0
            continue
        if begin is not None and 4 * len(touched | points) + 3 * (constraints + run.count) > max_floats:
            close(k)
            begin, touched, constraints = None, set(), 0
        if begin is None:
            begin = k
        touched |= points
        constraints += run.count
    close(len(runs))
    return groups


@dataclass(frozen=True)
class ConstraintRun:
    """Constraints [start, start + count) of one colour, one compliance [m/N] and one
    kind of limit: one launch. Their signed rest lengths sit at
    DeviceModel.constraint_rest_length[length_start:] (length_start -1 for long-range
    attachments to anchors, whose limits come from the points' anchor distances); their
    lambdas at State.constraint_lambda[lambda_start:] (-1 for none: stiff, or solved once
    a substep with no residual to measure)."""

    start: int
    count: int
    compliance: float
    lambda_start: int
    length_start: int = 0


def constraint_runs(colour_offsets: np.ndarray, compliance: np.ndarray, anchored: np.ndarray | None = None, *,
                    compact: bool = True, lambdas: bool = True) -> tuple[list[ConstraintRun], int, np.ndarray]:
    """Split every colour where the compliance or the kind of limit changes (build_model
    gives each colour one of each) and number the compliant constraints' lambdas
    (``compact``, only with ``lambdas``; else lambda k and length k belong to constraint k,
    as Jacobi wants) and the stored lengths (all but the ``anchored`` constraints').
    Returns (runs, length of the lambda array, the constraints whose lengths are stored,
    in storage order)."""
    anchored = np.zeros(len(compliance), dtype=bool) if anchored is None or not compact else anchored
    runs, lambda_count, stored = [], 0, []
    length_count = 0
    for a, b in zip(colour_offsets[:-1].tolist(), colour_offsets[1:].tolist()):
        if b <= a:
            continue
        changes = np.diff(compliance[a:b]) != 0
        changes |= np.diff(anchored[a:b]) != 0
        cuts = [a] + (a + 1 + np.flatnonzero(changes)).tolist() + [b]
        for start, end in zip(cuts[:-1], cuts[1:]):
            value = float(compliance[start])
            keeps_lambda = value > 0.0 and (lambdas or not compact)
            lambda_start = (lambda_count if compact else start) if keeps_lambda else -1
            if anchored[start]:
                length_start = -1
            else:
                length_start = length_count if compact else start
                stored.append(np.arange(start, end))
                length_count += end - start
            runs.append(ConstraintRun(start, end - start, value, lambda_start, length_start))
            lambda_count += end - start if keeps_lambda else 0
    stored = np.concatenate(stored) if stored else np.zeros(0, dtype=np.int64)
    return runs, lambda_count if compact else len(compliance), stored


def solver_runs(model: Model, method: str, lambdas: bool) -> tuple[list[ConstraintRun], int, np.ndarray]:
    """``constraint_runs`` as ``Solver`` makes them for ``method``: Jacobi keeps a lambda and
    a compliance per constraint and one launch for all; Gauss-Seidel a launch a run, with
    lambdas (``lambdas``) only where iterated or measured."""
    jacobi = method == SolverMethod.JACOBI
    return constraint_runs(np.array([0, model.constraint_count]) if jacobi else model.colour_offsets,
                           model.constraint_compliance, model.constraint_kind == ANCHORED, compact=not jacobi,
                           lambdas=lambdas)


def prolongation_runs(model: Model, runs: list[ConstraintRun]) -> list[int]:
    """For each level of ``model.prolongation``, the run before which it carries its level's
    moves down: the first run of its ``before_colour`` (len(runs) after the last)."""
    if model.prolongation is None:
        return []
    run_starts = np.array([run.start for run in runs], dtype=np.int64)
    return np.searchsorted(run_starts, model.colour_offsets[model.prolongation.before_colour]).tolist()


def prolongation_points(prolongation, level: int) -> np.ndarray:
    """The points level ``level`` of a ``model.Prolongation`` reads or writes: its targets and their corners."""
    targets = slice(int(prolongation.level_start[level]), int(prolongation.level_start[level + 1]))
    corners = prolongation.corner[prolongation.corner_start[targets.start]:prolongation.corner_start[targets.stop]]
    return np.union1d(prolongation.point[targets], corners)


@dataclass
class LaunchPlan:
    """How ``Solver`` launches a substep's constraints. ``runs``: what the per-run launches
    solve, one for each of the solver's runs (a tiled run cut down to its boundary
    constraints); ``groups``: the ``small_run_groups`` of ``runs``, one launch each;
    ``tiles``: the ``tiles.TilePlan`` whose interior constraints one launch solves just before
    run tiles.run_begin (None: no tiles); ``constraint_points``: the constraints' points in
    the plan's storage order (the tiles' ``order``); ``prolong_before``: for each level of
    the model's prolongation, the run before which it goes (empty: none carried); a fused
    group runs the ``levels_inside`` it itself, the others launch on their own."""

    one_block: bool
    runs: list
    groups: list
    tiles: TilePlan | None
    constraint_points: np.ndarray
    prolong_before: list = field(default_factory=list)
    small_levels: list = field(default_factory=list)  # the levels a fused group may run itself

    def levels_inside(self, begin: int, end: int) -> list:
        """The prolongation levels fused group (begin, end) runs: small ones, begin < prolong_before <= end."""
        return [level for level in self.small_levels if begin < self.prolong_before[level] <= end]

    def own_levels(self) -> list:
        """The prolongation levels no fused group runs: their own launches, or one block's."""
        inside = {level for begin, end in self.groups for level in self.levels_inside(begin, end)}
        return [level for level in range(len(self.prolong_before)) if level not in inside]

    def copies_pass_start(self, iterations: int) -> bool:
        """Whether a pass starts with a copy of the points for the prolongation to read: iterated,
        or inside one block (at one iteration the others read the predicted positions)."""
        return bool(self.prolong_before) and (iterations > 1 or self.one_block)


def launch_plan(model: Model, runs: list[ConstraintRun], method: str, is_cuda: bool, one_block: bool | None = None,
                fuse_small_runs: bool | None = None, tile_mesh_runs: bool | None = False,
                prolong_coarse_levels: bool = True) -> LaunchPlan:
    """How ``Solver`` launches a substep's constraints (``LaunchPlan``). None picks as Solver
    does: one block on CUDA where ``one_block_suits``, else fused small runs on CUDA; the
    mesh's colours in tiles (``tiles``) only where asked. The model's prolongation
    (Gauss-Seidel, ``prolong_coarse_levels``) runs between coarse levels (its own launches,
    or inside one block). Small runs are fused between those launches and on either side of
    the tiled runs' start, never across them. Raises ValueError for one block with Jacobi
    or a cloth that does not fit."""
    from .kernels.one_block import SHARED_POINTS

    jacobi = method == SolverMethod.JACOBI
    prolong_before = prolongation_runs(model, runs) if prolong_coarse_levels and not jacobi else []
    if one_block is None:
        one_block = is_cuda and one_block_suits(model)
    elif one_block and jacobi:
        raise ValueError("one_block runs Gauss-Seidel colours; the Jacobi solver has none")
    elif one_block and model.particle_count > SHARED_POINTS:
        raise ValueError(f"one_block holds at most {SHARED_POINTS} points in shared memory, "
                         f"not {model.particle_count}")
    one_block = bool(one_block) and not jacobi and model.constraint_count > 0
    tiles, points, launched = None, model.constraint_points, list(runs)
    if tile_mesh_runs and not jacobi and not one_block:
        tiles = plan_mesh_tiles(runs, model.constraint_points, model.constraint_kind, model.particle_position,
                                model.cloths)
        if tiles is not None:
            points = model.constraint_points[tiles.order]
            launched[tiles.run_begin:tiles.run_end] = [replace(run, count=int(count)) for run, count in
                                                       zip(runs[tiles.run_begin:tiles.run_end], tiles.boundary_counts)]
    if fuse_small_runs is None:
        fuse_small_runs = is_cuda
    groups, small_levels = [], []
    if fuse_small_runs and not jacobi and not one_block:
        # A group holding the run before a prolongation level runs the level too, unless the
        # level sets more points than a small run has constraints: one block then takes longer
        # than a launch of its own (H100, sphere 64^2: level 1's 3,072 points inside the group
        # cost 27 us a substep), and groups end where such a level goes.
        points_after = {}
        level_sizes = np.diff(model.prolongation.level_start) if prolong_before else []
        cuts = {0, len(launched)} | ({tiles.run_begin} if tiles is not None else set())
        for level, before in enumerate(prolong_before):
            if level_sizes[level] > ONE_BLOCK_MAX_CONSTRAINTS_PER_COLOUR:
                cuts.add(before)
            elif before > 0:
                small_levels.append(level)
                points_after[before - 1] = points_after.get(before - 1, set()) | set(
                    prolongation_points(model.prolongation, level).tolist())
        cuts = sorted(cuts)
        for first, end in zip(cuts[:-1], cuts[1:]):
            after = {k - first: value for k, value in points_after.items() if first <= k < end}
            groups += [(first + a, first + b) for a, b in
                       small_run_groups(launched[first:end], points, ONE_BLOCK_MAX_CONSTRAINTS_PER_COLOUR,
                                        4 * SHARED_POINTS, after)]
    return LaunchPlan(one_block, launched, groups, tiles, points, prolong_before, small_levels)


def describe_cuda_launches(model: Model, method: str, iterations: int, tile_mesh_runs: bool | None = False,
                           prolong_coarse_levels: bool = True) -> str:
    """One line on how a substep's constraints would launch on CUDA (``launch_plan``)."""
    if method == SolverMethod.JACOBI:
        return "2 launches a constraint pass (Jacobi: accumulate, apply)"
    runs, _, _ = solver_runs(model, method, lambdas=iterations > 1)
    plan = launch_plan(model, runs, method, is_cuda=True, tile_mesh_runs=tile_mesh_runs,
                       prolong_coarse_levels=prolong_coarse_levels)
    if plan.one_block:
        return f"one launch of one block a substep ({model.particle_count} points, largest colour " \
               f"{int(np.diff(model.colour_offsets).max())} constraints)"
    fused = sum(end - begin for begin, end in plan.groups)
    levels, own, copies = len(plan.prolong_before), len(plan.own_levels()), plan.copies_pass_start(iterations)
    launches = len(runs) - fused + len(plan.groups) + (plan.tiles is not None) + own + copies
    text = f"{launches} launch{'es' if launches != 1 else ''} a constraint pass"
    if plan.groups:
        text += f" ({fused} small runs fused into {len(plan.groups)})"
    if levels:
        text += (f"; {levels} coarse levels carried down to finer points ({levels - own} inside fused runs, "
                 f"{own} on their own{', after a copy of the points' if copies else ''})")
    if plan.tiles is not None:
        tiles = plan.tiles
        span = runs[tiles.run_begin:tiles.run_end]
        total = sum(run.count for run in span)
        text += (f"; the mesh's {len(span)} colours in {tiles.tile_count} tiles, "
                 f"{100.0 * tiles.interior_count / max(total, 1):.0f}% of their constraints interior")
    return text
