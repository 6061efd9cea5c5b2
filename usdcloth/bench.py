"""``usdcloth bench``: built-in scenes, per-stage timing, sweeps, accuracy from the same run.

Scenes (a 1 m cloth of N x N points): ``hanging`` (pinned along one edge,
released horizontal), ``sphere`` (dropped onto a 0.3 m sphere) and ``mesh``
(dropped onto a closed rock-like mesh of about T triangles). For every
combination of size, collider triangles, block size, substeps, iterations and
particle order (the grid's rows, or a Z-order curve):

- end-to-end ms/frame of the frame graph (warm-up frames excluded), and the
  wall ms/frame of ``simulate``'s own pipelined loop, which reads each frame
  back and writes it into a cache layer while the next one runs, with the
  share of that wall time the writing adds;
- the time of each stage (collider update, prediction, constraints,
  collisions, velocities) from eager frames: Warp's CUDA activity timing
  (device time per kernel) on a GPU, wall time between synchronisations on
  the CPU;
- max and mean edge strain and the most points inside a collider, from the
  same run; device bytes the run allocated per cloth point.

Results go to JSON and CSV; ``--plot`` draws ms/frame against points and the
stage split (matplotlib, the ``plot`` extra).
"""

from __future__ import annotations

import contextlib
import csv
import json
import time
from dataclasses import asdict, dataclass
from itertools import product
from pathlib import Path

import numpy as np

from .errors import UsdClothError
from .kernels.one_block import SHARED_POINTS
from .metrics import MetricsProbe
from .model import build_model, morton_order, reorder_particles
from .polygons import triangulate
from .scene import ClothMesh, Collider, ColliderShape, Scene, SolverSettings, StageInfo
from .shapes import lumpy_sphere, quad_grid
from .solver import Solver
from .clip_writer import cache_writer

SCENES = ("hanging", "sphere", "mesh")
STAGES = ("collider update", "prediction", "constraints", "collisions", "velocities")
PLOT_SUFFIXES = (".png", ".svg", ".pdf")  # formats every matplotlib backend writes
# Kernel name prefixes -> stage, for the CUDA activity timing.
_KERNEL_STAGES = {
    "interpolate_mesh_points": "collider update", "bvh": "collider update", "refit": "collider update",
    "predict_positions": "prediction", "follow_targets": "prediction", "follow_surfaces": "prediction",
    "follow_animation": "prediction",
    "solve_colour": "constraints", "solve_compliant_colour": "constraints", "solve_anchored_colour": "constraints",
    "accumulate_distance": "constraints", "apply_delta": "constraints", "memset": "constraints",
    "solve_substep_in_one_block": "constraints",  # the prediction and velocities too, where it does them
    "solve_small_runs_in_one_block": "constraints", "solve_runs_in_tiles": "constraints",
    "prolong_level": "constraints",
    "collide_analytic": "collisions", "collide_meshes": "collisions", "push_out_started_inside": "collisions",
    "triangle_bounds": "collisions", "untangling_directions": "collisions", "reset_tangled": "collisions",
    "collide_self": "collisions", "collide_deep_tangles": "collisions", "apply_self_contacts": "collisions",
    "update_velocities": "velocities",
}


@dataclass
class BenchRow:
    scene: str
    points: int
    constraints: int
    colours: int
    collider_triangles: int
    block_dim: int
    order: str  # "rows" (the grid's numbering), "morton" (a Z-order curve), "sorted", "mixed" or "by-direction"
    launches: str  # "per-colour", "fused" (small runs fused), "tiled" (fused, and the mesh's colours in tiles) or
    # "one-block" (a substep in one launch): launches_used
    prolongation: bool  # whether the coarse levels of free cloth were carried down (Solver.prolong_coarse_levels)
    contact_strain_limit: bool  # Solver.contact_strain_limit: a stretch-limit pass and frictionless collisions after
    # each substep's collisions (drapes only)
    far_points_skip: bool  # DeviceColliders.skip_far_points: points far from a mesh collider skip its pass
    substeps: int
    iterations: int
    device: str
    build_seconds: float
    ms_per_frame: float  # the frame graph alone
    ms_per_frame_with_output: float  # wall, simulate's pipelined loop: read-back and writing into a USD layer
    output_share: float  # 1 - ms_per_frame / ms_per_frame_with_output: the wall time writing adds
    stage_ms: dict  # per frame
    strain_max: float
    strain_mean: float
    penetration_count: int
    device_bytes_per_point: float
    writers: int = 1  # cache writer processes of the with-output loop (>= 2: value clips, ClipCacheWriter)


def build_scene(scene: str, size: int, collider_triangles: int, substeps: int, iterations: int) -> Scene:
    grid, counts, indices = quad_grid(size, size, 1.0, 1.0)
    points = grid[:, [0, 2, 1]]  # horizontal, in XZ
    colliders, pinned = [], np.zeros(0, dtype=np.int32)
    if scene == "hanging":
        pinned = np.arange(size, dtype=np.int32)
        points = points + [0.0, 1.0, 0.0]
    else:
        points = points + [0.0, 0.6, 0.0]
        if scene == "sphere":
            colliders.append(Collider("/Sphere", ColliderShape.SPHERE, np.eye(3), np.zeros(3),
                                      np.array([0.3, 0.0, 0.0]), 0.0, 0.5))
        else:
            # 2 s (r - 1) triangles: pick s = 2r for a round mesh near the asked count.
            rings = max(3, int(round(np.sqrt(collider_triangles / 4.0))))
            mesh_points, mesh_counts, mesh_indices = lumpy_sphere(2 * rings, rings, 0.3)
            colliders.append(Collider("/Rock", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5,
                                      mesh_points=mesh_points,
                                      mesh_triangles=triangulate(mesh_counts, mesh_indices)))
    cloth = ClothMesh("/Cloth", points, np.zeros_like(points), triangulate(counts, indices), pinned, 0.2, 0.0, 1.0,
                      0.1, 0.005, 0.5)
    return Scene(StageInfo("bench", 1.0, "Y", 24.0, (1, 1000)),
                 SolverSettings(substeps=substeps, iterations=iterations), [cloth], colliders)


def _device_bytes(solver) -> int:
    """Bytes of the run's own device arrays (model, state, colliders, the one-block run table,
    the fused groups' and the prolongation's tables; not the BVH nodes)."""
    wp = solver.wp
    seen, total = set(), 0

    def arrays_in(value, depth=0):
        """The Warp arrays in ``value``: itself, or inside a dict, a list or tuple, or a Warp struct."""
        if isinstance(value, wp.array):
            yield value
        elif depth < 3 and isinstance(value, (dict, list, tuple)) or hasattr(value, "_ctype"):
            items = value.values() if isinstance(value, dict) else value if isinstance(value, (list, tuple)) else [
                item for name, item in vars(value).items() if not name.startswith("_")]
            for item in items:
                yield from arrays_in(item, depth + 1)

    own = {name: value for name, value in solver.__dict__.items() if name != "_host_positions"}  # host buffers
    namespaces = [solver.device_model.__dict__, solver.state.__dict__, own]
    if solver.colliders is not None:
        namespaces.append(solver.colliders.__dict__)
    for namespace in namespaces:
        for array in arrays_in(namespace):
            if array.device == solver.device and id(array) not in seen:
                seen.add(id(array))
                total += array.capacity
    return total


def _stage_times(solver, frames: int) -> dict:
    """Per-frame ms of each stage over ``frames`` eager frames."""
    wp = solver.wp
    totals = {stage: 0.0 for stage in STAGES}
    with solver.launching_eagerly():
        if solver.device.is_cuda:
            wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_KERNEL_BUILTIN | wp.TIMING_MEMSET)
            for _ in range(frames):
                solver.step_frame()
            for result in wp.timing_end():
                name = result.name.split(" ", 2)[-1]
                stage = next((s for prefix, s in _KERNEL_STAGES.items() if prefix in name), "other")
                totals[stage] = totals.get(stage, 0.0) + result.elapsed
        else:
            @contextlib.contextmanager
            def clock(stage):
                started = time.perf_counter()
                yield
                totals[stage] += 1000.0 * (time.perf_counter() - started)

            solver.stage_clock = clock
            for _ in range(frames):
                solver.step_frame()
            solver.stage_clock = None
    return {stage: ms / frames for stage, ms in totals.items() if ms > 0.0}


# --launches -> Solver(one_block=..., fuse_small_runs=..., tile_mesh_runs=...)
LAUNCHES = {"auto": (None, None, False), "per-colour": (False, False, False), "fused": (False, True, False),
            "one-block": (True, None, False), "tiled": (False, True, True)}


def launches_used(solver: Solver) -> str:
    """How ``solver`` launches a substep's constraints: one-block, tiled, fused or per-colour (see bench_one)."""
    if solver.one_block:
        return "one-block"
    return "tiled" if solver.tiles is not None else "fused" if solver.small_run_groups else "per-colour"


def bench_one(scene_name: str, scene: Scene, model, build_seconds: float, block_dim: int, substeps: int,
              iterations: int, device: str | None, frames: int, warmup: int = 2, order: str = "rows",
              launches: str = "auto", prolongation: bool = True, contact_strain_limit: bool = False,
              far_points_skip: bool | None = None, writers: int = 1) -> BenchRow:
    """One benchmark row: ``model`` (built from ``scene``, the built-in ``scene_name``,
    in ``build_seconds``) stepped at one block size and setting. ``order`` "sorted"
    expects a model built with each colour's constraints sorted by their lower point
    (rows keeps the colouring's own order inside a colour), "mixed" and "by-direction"
    one built with ``colour_by_direction`` "none" and "all" (rows: the default,
    "anchored"); "morton"
    renumbers the particles along a Z-order curve first (the timed cache layer then
    holds them renumbered; it is thrown away, so only its cost counts). ``launches``:
    auto (the solver picks), per-colour (a launch a run), fused (a launch a run but one
    for each stretch of small runs: ``Solver``'s fuse_small_runs), tiled (fused, and the
    mesh's colours in tiles: ``Solver``'s tile_mesh_runs) or one-block (a launch a
    substep). ``prolongation``: ``Solver``'s prolong_coarse_levels (drapes only);
    ``contact_strain_limit``: ``Solver``'s contact_strain_limit (scenes with colliders);
    ``far_points_skip``: the mesh colliders' skip_far_points (off: every point queries every
    mesh in every pass; None: the device's default, ``colliders.skips_far_points_by_default``);
    ``writers``: the with-output loop's cache writer processes (``clip_writer.cache_writer``)."""
    if order == "morton":
        model = reorder_particles(model, morton_order(model.particle_position, model.cloths))
    if launches == "one-block" and model.particle_count > SHARED_POINTS:
        raise UsdClothError(f"--launches one-block holds at most {SHARED_POINTS} points; the {scene_name} scene "
                            f"has {model.particle_count} (use smaller --sizes, or auto)")
    solver = Solver(model, frame_dt=1 / 24, substeps=substeps, iterations=iterations, device=device,
                    block_dim=block_dim, one_block=LAUNCHES[launches][0], fuse_small_runs=LAUNCHES[launches][1],
                    tile_mesh_runs=LAUNCHES[launches][2], prolong_coarse_levels=prolongation,
                    contact_strain_limit=contact_strain_limit)
    if solver.colliders is not None and far_points_skip is not None:
        solver.colliders.skip_far_points = far_points_skip
    probe = MetricsProbe(solver)
    graph_ms = graph_ms_per_frame(solver, frames, warmup)
    with_output_ms = _ms_per_frame_writing(solver, scene, model, frames, writers)
    strains, means, inside = [], [], []
    for frame in range(frames):
        solver.step_frame()
        metrics = probe.measure(frame)
        strains.append(metrics.strain_max)
        means.append(metrics.strain_mean)
        inside.append(metrics.penetration_count)
    stage_ms = _stage_times(solver, frames)
    triangles = sum(len(c.mesh_triangles) for c in model.mesh_colliders)
    return BenchRow(scene=scene_name, points=model.particle_count, constraints=model.constraint_count,
                    colours=model.colour_count, collider_triangles=triangles, block_dim=block_dim, order=order,
                    launches=launches_used(solver), prolongation=bool(solver.prolong_before),
                    contact_strain_limit=solver.contact_strain_limit,
                    far_points_skip=bool(model.mesh_colliders) and solver.colliders.skip_far_points, substeps=substeps,
                    iterations=iterations, device=str(solver.device), build_seconds=build_seconds,
                    ms_per_frame=graph_ms, ms_per_frame_with_output=with_output_ms,
                    output_share=max(0.0, 1.0 - graph_ms / with_output_ms), stage_ms=stage_ms,
                    strain_max=max(strains), strain_mean=float(np.mean(means)), penetration_count=max(inside),
                    device_bytes_per_point=_device_bytes(solver) / model.particle_count, writers=writers)


def graph_ms_per_frame(solver, frames: int, warmup: int = 2) -> float:
    """Wall ms per frame of ``frames`` frames replayed from the frame graph, after
    ``warmup`` frames (the first compiles and captures it), the device synchronised
    before and after."""
    wp = solver.wp
    for _ in range(warmup):
        solver.step_frame()
    wp.synchronize_device(solver.device)
    started = time.perf_counter()
    for _ in range(frames):
        solver.step_frame()
    wp.synchronize_device(solver.device)
    return 1000.0 * (time.perf_counter() - started) / frames


def _ms_per_frame_writing(solver, scene: Scene, model, frames: int, writers: int = 1) -> float:
    """Wall ms per frame of ``simulate``'s own loop: each frame's positions copy back
    while the next one runs and the host writes the one before into a cache layer
    (``CacheWriter`` on a .usdc in the temporary folder, saved as it goes, as
    ``simulate``'s is, and discarded: the final save and rename are left out), through
    the frames' device pass where ``simulate`` takes it (``CacheWriter.write_frames``). With
    ``writers`` > 1, ``ClipCacheWriter``'s processes (started before the clock), the
    time they take to hold the last frame included (their last saves left out)."""
    import tempfile

    out = str(Path(tempfile.gettempdir()) / "usdcloth_bench.usdc")
    with cache_writer(scene, model, out, writers=writers) as writer:
        writer.prepare_for(solver)
        started = time.perf_counter()
        writer.write_frames(solver, frames)
        writer.drain()
        return 1000.0 * (time.perf_counter() - started) / frames


# The --order choices that build a model of their own: build_model's keyword arguments.
LAYOUT_BUILDS = {"sorted": dict(sort_within_colours=True), "mixed": dict(colour_by_direction="none"),
                 "by-direction": dict(colour_by_direction="all")}


def run_bench(scenes, sizes, collider_triangles, block_dims, substeps, iterations, *, device=None, frames=20,
              progress=None, orders=("rows",), launches=("auto",), prolongations=(True,),
              contact_strain_limits=(True,), far_points=(None,), writers=(1,)) -> list[BenchRow]:
    rows = []
    for scene, size, triangles in product(scenes, sizes, collider_triangles):
        if scene != "mesh" and triangles != collider_triangles[0]:
            continue  # collider size only matters for the mesh scene
        # One build per cloth, collider and layout asked for: the model does not depend on
        # the solver settings, and a 1M-point build takes tens of seconds.
        built = build_scene(scene, size, triangles, substeps[0], iterations[0])
        build_of = {order: order if order in LAYOUT_BUILDS else None for order in orders}  # None: the default
        models = {}  # build -> (model, build seconds)
        for build in dict.fromkeys(build_of.values()):
            started = time.perf_counter()
            models[build] = build_model(built, **LAYOUT_BUILDS.get(build, {})), time.perf_counter() - started
        for block, s, i, order, launch, prolong, limit, skip, processes in product(
                block_dims, substeps, iterations, orders, launches, prolongations, contact_strain_limits, far_points,
                writers):
            model, build_seconds = models[build_of[order]]
            if not prolong and model.prolongation is None and len(prolongations) > 1:
                continue  # the same run as with it: nothing to carry down
            if limit and not model.colliders and len(contact_strain_limits) > 1:
                continue  # the same run as without it: no contact to limit
            if not model.mesh_colliders and skip != far_points[0]:
                continue  # the same run as the first: no mesh to skip
            row = bench_one(scene, built, model, build_seconds, block, s, i,
                            device, frames, order=order, launches=launch, prolongation=prolong,
                            contact_strain_limit=limit, far_points_skip=skip, writers=processes)
            rows.append(row)
            if progress is not None:
                progress(row)
    return rows


def write_bench(rows: list[BenchRow], json_path: str | None, csv_path: str | None, plot_path: str | None) -> list:
    written = []
    if json_path:
        Path(json_path).write_text(json.dumps([asdict(r) for r in rows], indent=1))
        written.append(json_path)
    if csv_path:
        with open(csv_path, "w", newline="") as handle:
            fields = [f for f in asdict(rows[0]) if f != "stage_ms"] + [f"{s} ms" for s in STAGES]
            writer = csv.DictWriter(handle, fieldnames=fields)
            writer.writeheader()
            for r in rows:
                row = {k: v for k, v in asdict(r).items() if k != "stage_ms"}
                row.update({f"{s} ms": r.stage_ms.get(s, 0.0) for s in STAGES})
                writer.writerow(row)
        written.append(csv_path)
    if plot_path and _plot(rows, plot_path):
        written.append(plot_path)
    return written


def _plot(rows: list[BenchRow], path: str) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    for scene in sorted({r.scene for r in rows}):
        mine = sorted((r for r in rows if r.scene == scene), key=lambda r: r.points)
        left.plot([r.points for r in mine], [r.ms_per_frame for r in mine], marker="o", label=scene)
    left.set_xscale("log")
    left.set_yscale("log")
    left.set_xlabel("cloth points")
    left.set_ylabel(f"ms per frame ({rows[0].device})")
    left.grid(True, which="both", alpha=0.3)
    left.legend()
    labels = [f"{r.scene} {int(np.sqrt(r.points))}^2" for r in rows]
    bottom = np.zeros(len(rows))
    for stage in STAGES:
        values = np.array([r.stage_ms.get(stage, 0.0) for r in rows])
        right.bar(labels, values, bottom=bottom, label=stage)
        bottom += values
    right.set_ylabel("ms per frame, eager frames")
    right.tick_params(axis="x", rotation=60, labelsize=7)
    right.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True
