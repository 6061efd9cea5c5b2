"""Where the mesh drape's collision time goes: the collision kernel against edited copies of itself.

The mesh scene of ``usdcloth bench`` (a lumpy sphere of ``--triangles`` triangles under an
n^2 cloth) is stepped ``--settle`` frames, so that the cloth lies on its collider, then each
variant of ``usdcloth/kernels/mesh_collide.py`` replaces the solver's collision kernel in
turn, from that same state: ms/frame of the frame graph (``--frames`` frames), the collision
launches' event time a frame (eager frames), and the max strain and points inside after.
A variant is the module's source with named edits (each must match once); it is written
beside this file's output and imported as a module of its own:

- ``current``: the kernel as it is;
- ``always-sweep``: the swept ray for every point that moved (the kernel before the ray
  was kept to moves longer than the margin or ending across the surface);
- ``no-sweep``: never the ray (not a correct kernel: what the closest-point query costs alone);
- ``no-query``: neither the ray nor the query finding anything (not a correct kernel: what the
  launch, its loads and stores and the frame transforms cost);
- ``max-registers-N`` (``max-registers-96``, ``max-registers-none``): the collision kernel
  compiled for at most N registers a thread instead of the solver's 128
  (``mesh_collide.MESH_PASS_MAX_REGISTERS``; fewer: more threads resident on an SM, more spilled
  to local memory; none: as many as the compiler picks; CUDA only);
- ``skip`` and ``skip-N`` (``skip-2``, ``skip-0.5``): far points skipping the mesh, which the
  solver leaves off on a GPU (``colliders.skips_far_points_by_default``; every other variant
  runs without it), their clearances measured again 8 (the solver's) or N (move + margin) ahead;
- ``limit-full-pass`` and ``limit-contact-faces`` (not edits: the kernel as it is, on the
  solver's BVH): the contact strain limit on, its second, frictionless collision pass once
  the whole mesh pass again (as before the contact faces were kept) and once
  reusing the faces the first pass found (the solver's);
- ``no-carry`` and ``limit-no-carry`` (not edits either, on the solver's BVH): each substep's
  first pass querying the BVH for every point instead of starting from the contact faces the
  substep before ended on (``DeviceColliders.carry_contact_faces``), without and with the
  contact strain limit; compare them with ``current`` on ``--bvh sah:2`` and with
  ``limit-contact-faces``.

``--bvh`` also runs the current kernel on each mesh BVH given as constructor:leaf size
(``colliders.MESH_BVH_OPTIONS``, SAH with 2 triangles a leaf; "default" is Warp's own choice,
LBVH with 4 triangles a leaf on CUDA; listed again at the end, it shows the run-to-run noise).
Every variant runs on the solver's BVH. ``--samples`` times the named
samples' frame graphs (24 frames from the start, the solver's own launches) on each of them,
and on Warp's BVH at each of ``--sample-block-dims`` (threads a block of the launches a point:
the collisions, the prediction and the velocity update; not the one-block substep).

    python benchmarks/mesh_collide_variants.py [--sizes 256,1024] [--triangles 100000]
                                               [--variants current,always-sweep,no-sweep,no-query]
                                               [--bvh lbvh:1,sah:4,default] [--samples rock] [--json PATH]
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
from pathlib import Path

import warp as wp

import usdcloth.colliders
import usdcloth.kernels
import usdcloth.kernels.mesh_collide as mesh_collide
from usdcloth.bench import build_scene, graph_ms_per_frame
from usdcloth.metrics import MetricsProbe
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.launch_plan import DEFAULT_BLOCK_DIM
from usdcloth.solver import Solver

SOURCE = Path(mesh_collide.__file__)
# Variants that are solver settings, not edits of the kernel: (contact strain limit, the second
# pass reusing the first pass's faces, faces carried from one substep into the next).
SETTINGS = {
    "limit-full-pass": (True, False, True),
    "limit-contact-faces": (True, True, True),
    "no-carry": (False, True, False),
    "limit-no-carry": (True, True, False),
}
EDITS = {
    "current": [],
    "always-sweep": [("sweep = travel > margin", "sweep = travel > 0.0")],
    "no-sweep": [("sweep = travel > margin", "sweep = travel < 0.0"),
                 ("if travel > 0.0 and not sweep and query.result:", "if travel < 0.0:")],
    "no-query": [("sweep = travel > margin", "sweep = travel < 0.0"),
                 ("if travel > 0.0 and not sweep and query.result:", "if travel < 0.0:"),
                 ("wp.mesh_query_point_sign_normal(mesh, p, margin)", "wp.mesh_query_point_sign_normal(mesh, p, 1.0e-12)")],
    "skip": [],
}
# skip-N: far points skip the mesh (colliders.skips_far_points_by_default leaves that off on a
# GPU), their clearances measured again N (move + margin) ahead (CLEARANCE_LOOKAHEAD, 8 in the solver).
LOOKAHEAD_LINE = f"CLEARANCE_LOOKAHEAD = wp.constant({float(mesh_collide.CLEARANCE_LOOKAHEAD)})"


REGISTERS_LINE = f"MESH_PASS_MAX_REGISTERS = {mesh_collide.MESH_PASS_MAX_REGISTERS}"


def edits_of(name: str) -> list:
    """The source edits of variant ``name``: EDITS' own, for skip-N the lookahead set to N, for
    max-registers-N the collision kernel's register cap."""
    if name.startswith("max-registers-"):
        cap = name[len("max-registers-"):]
        return [(REGISTERS_LINE, f"MESH_PASS_MAX_REGISTERS = {None if cap == 'none' else int(cap)}")]
    if name.startswith("skip-"):
        return [(LOOKAHEAD_LINE, f"CLEARANCE_LOOKAHEAD = wp.constant({float(name[5:])})")]
    return EDITS[name]


def variant_module(name: str, folder: Path):
    """``mesh_collide`` with variant ``name``'s edits, as a module of its own (its own Warp module)."""
    if not edits_of(name):
        return mesh_collide
    text = SOURCE.read_text().replace("from .collide import", "from usdcloth.kernels.collide import")
    for old, new in edits_of(name):
        if text.count(old) != 1:
            raise SystemExit(f"{SOURCE}: variant {name}: {old!r} must occur once")
        text = text.replace(old, new)
    path = folder / f"mesh_collide_{name.replace('-', '_')}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


SOLVER_BVH = dict(usdcloth.colliders.MESH_BVH_OPTIONS)
SOLVER_BVH_TEXT = f"{SOLVER_BVH['bvh_constructor']}:{SOLVER_BVH['bvh_leaf_size']}"


def bvh_options(text: str) -> dict:
    """``colliders.MESH_BVH_OPTIONS`` for "default" (Warp's choice) or "constructor:leaf size"."""
    if text == "default":
        return {"bvh_constructor": None, "bvh_leaf_size": None}
    constructor, leaf = text.split(":")
    return {"bvh_constructor": constructor, "bvh_leaf_size": int(leaf)}


def collision_ms(solver, frames: int) -> float | None:
    """Event time a frame [ms] of the collision launches over ``frames`` eager frames (CUDA only)."""
    if not solver.device.is_cuda:
        return None
    with solver.launching_eagerly():
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        for _ in range(frames):
            solver.step_frame()
        total = sum(r.elapsed for r in wp.timing_end() if "collide_meshes" in r.name)
    return total / frames


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256,1024")
    parser.add_argument("--triangles", type=int, default=100000)
    parser.add_argument("--variants", default="current,always-sweep,no-sweep,no-query")
    parser.add_argument("--bvh", default="lbvh:1,lbvh:2,sah:1,sah:2,sah:4,default")
    parser.add_argument("--samples", default="", help="comma-separated samples/*.usda names")
    parser.add_argument("--sample-block-dims", default="32,64,128")
    parser.add_argument("--settle", type=int, default=30, help="frames stepped before the variants run")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--json")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="mesh_collide_variants_"))
    names = args.variants.split(",")
    variants = {name: variant_module(name, folder) for name in names if name not in SETTINGS}
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        model = build_model(build_scene("mesh", size, args.triangles, 10, 1))
        settled = Solver(model, frame_dt=1 / 24, substeps=10, iterations=1, device=args.device)
        for _ in range(args.settle):
            settled.step_frame()
        start = settled.positions(), settled.velocities()
        runs = [(name, SOLVER_BVH_TEXT) for name in names] + [
            ("current", bvh) for bvh in args.bvh.split(",")]
        for name, bvh in runs:
            module = variants.get(name, mesh_collide)
            usdcloth.kernels.mesh_collide = module  # what colliders.py's `from .kernels import mesh_collide` finds
            usdcloth.colliders.MESH_BVH_OPTIONS = bvh_options(bvh)
            try:
                wp.load_module(module, device=args.device)
                limit, reuse, carry = SETTINGS.get(name, (False, True, True))
                solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=1, device=args.device,
                                contact_strain_limit=limit)
                solver.colliders.reuse_contact_faces = reuse  # off: the second pass queries the whole mesh again
                solver.colliders.carry_contact_faces = carry
                solver.colliders.skip_far_points = name == "skip" or name.startswith("skip-")
                solver.load_state(*start)
                solver.set_frame(args.settle)
                solver.colliders.first_frame_pending = False  # it carries on from the settled state
                ms = graph_ms_per_frame(solver, args.frames, warmup=2)
                collide = collision_ms(solver, args.frames)
                metrics = MetricsProbe(solver).measure(0)
            finally:
                usdcloth.kernels.mesh_collide = mesh_collide
                usdcloth.colliders.MESH_BVH_OPTIONS = SOLVER_BVH
            row = {"size": size, "points": model.particle_count, "variant": name, "bvh": bvh, "ms_per_frame": ms,
                   "collision_ms_per_frame": collide, "strain_max": metrics.strain_max,
                   "strain_mean": metrics.strain_mean, "points_inside": metrics.penetration_count}
            rows.append(row)
            collide_text = "n/a" if collide is None else f"{collide:.3f} ms"
            print(f"{size}^2 {name:>13} bvh {bvh:>7}: {ms:.3f} ms/frame, collisions {collide_text}, "
                  f"max strain {100 * metrics.strain_max:.2f}%, inside {metrics.penetration_count}", flush=True)
    for sample in filter(None, args.samples.split(",")):
        scene = read_stage(f"samples/{sample}.usda")
        model = build_model(scene)
        settings = [("default", DEFAULT_BLOCK_DIM)] + [(bvh, DEFAULT_BLOCK_DIM) for bvh in args.bvh.split(",")] + [
            ("default", int(b)) for b in args.sample_block_dims.split(",")]
        for bvh, block_dim in settings:
            usdcloth.colliders.MESH_BVH_OPTIONS = bvh_options(bvh)
            try:
                solver = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps,
                                iterations=scene.settings.iterations, device=args.device, block_dim=block_dim,
                                contact_strain_limit=scene.settings.contact_strain_limit)
                ms = graph_ms_per_frame(solver, 24, warmup=2)
                collide = collision_ms(solver, 4)
            finally:
                usdcloth.colliders.MESH_BVH_OPTIONS = SOLVER_BVH
            rows.append({"sample": sample, "bvh": bvh, "block_dim": block_dim, "ms_per_frame": ms,
                         "collision_ms_per_frame": collide})
            collide_text = "n/a" if collide is None else f"{collide:.3f} ms"
            print(f"{sample} bvh {bvh:>7} block {block_dim:>4}: {ms:.3f} ms/frame, collisions {collide_text} (frames 26-29)", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"device": str(wp.get_device(args.device).name), "rows": rows},
                                              indent=1))


if __name__ == "__main__":
    main()
