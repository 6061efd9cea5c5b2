"""One GPU benchmark session in one command: everything BENCHMARKS.md reports from a GPU.

Steps (each a subprocess with its own time limit, so one slow step cannot cost the rest):
  1. device facts and the device-to-device copy bandwidth (bytes read + written / time);
  2. the CPU-vs-CUDA agreement of the samples and the CUDA frame graph (gpu_smoke.py --quick);
  3. ``usdcloth bench`` hanging grid 64^2 .. 1024^2 at 10 x 1 (stage split, bytes/point, linear fit);
  4. block sizes 32 .. 1024 at 64^2 and 1024^2;
  5. mesh colliders 100 .. 1M triangles under a 256^2 cloth, and 100k under 1024^2;
  6. usdcloth against Newton SolverVBD / SolverXPBD (newton_compare.py) at 64^2 and 256^2;
  7. the same at 1024^2 (usdcloth and VBD at tri_ke 1e3);
  8. layout: the grid's rows (constraints in the colouring's order inside each colour)
     against constraints sorted by point inside each colour and a Z-order curve (sorted
     too), hanging 64^2 and 1024^2;
  9. a profile of one frame: every launch timed (profile_frame.py, 64^2 and 1024^2), and
     Nsight Compute's speed-of-light, memory and occupancy sections of one 1024^2 substep;
 10. a substep as one launch of one block against a launch a colour, hanging grid and sphere
     drape 32^2 .. 90^2 (where Solver's ONE_BLOCK_MAX_CONSTRAINTS_PER_COLOUR should sit);
 11. point layout: x, y, z and the inverse mass in two arrays (the solver's) against one
     float4 a point, with and without skipping a slack constraint's stores
     (layout_points.py), hanging 64^2, 256^2 and 1024^2;
 12. each stretch of small colours as one launch of one block (Solver's fuse_small_runs)
     against a launch a colour: hanging grid and sphere drape 64^2 .. 1024^2, mesh drape
     (100k triangles) 256^2 and 1024^2;
 13. the mesh's colours in tiles (Solver's tile_mesh_runs) against fused small runs alone:
     hanging grid and sphere drape 64^2, 256^2, 1024^2 (with "13m" too: the mesh drape, 100k
     triangles, 1024^2), and the tiled hanging frame's launches timed (profile_frame.py
     --tiles, 64^2 and 1024^2);
 14. the tiles' launch at 256 and 512 threads a tile against fused small runs (tile_threads.py),
     hanging grid and sphere drape 64^2 and 1024^2, and the tiled hanging 1024^2 frame's
     launches timed (profile_frame.py --tiles).
 15. the coarse levels of a drape carried down to every point (Solver's prolong_coarse_levels)
     against their representatives alone: sphere drape 64^2, 256^2, 1024^2 and mesh drape (100k
     triangles) 256^2, 1024^2, ms/frame and strain.
 16. at the defaults (contact strain limit on, SAH 2 mesh BVH): the drapes' bench rows at
     256^2 and 1024^2 (stage split, cache writing's share, strain); a deforming mesh with the
     cloth's middle row attached to its surface in the frame graph against eager launches
     (deforming_graph.py --attach); the hanging grid at 1024^2 from 40 to 80 substeps, max
     strain at the end of the swing (newton_compare.py --solvers usdcloth): what 1% costs.
 17. the grid's edges and hinges coloured one direction at a time (``build_model``'s
     colour_by_direction) against the colouring's mix of directions: hanging grid 64^2, 256^2,
     1024^2 (``bench --order mixed,rows``: rows is by direction there), sphere drape 64^2,
     256^2, 1024^2 (``--order rows,by-direction``: rows keeps the mix on a drape).
 18. the chain prototype (chain_prototype.py: a grid direction's edges solved as chains by
     one thread each) against the solver's colours on the GPU: hanging grid 256^2 at 10 and
     40 substeps, 1024^2 at 40, ms/frame of the frame graph and strain (what a chain costs
     where one thread walks 1024 points).
 19. the hanging 1024^2 grid's end-of-swing strain at 40 and 80 substeps from three starts
     1e-7 m apart (strain_where.py --perturb 2): the spread of a figure that is one draw
     where the free edge holds the largest stretch (ACCURACY.md).
 20. far points skipping a mesh collider (``bench --far-points query,skip``, twice each): the
     mesh drape on 100k triangles at 256^2 and 1024^2, ms/frame and the collisions' share.
 21. far points skipping a mesh with their clearances measured 8, 2 and 0.5 (move + margin)
     ahead against no skip (mesh_collide_variants.py: the settled mesh drape, 256^2 and 1024^2),
     the mesh drape's launches timed (profile_frame.py --scene mesh, 256^2 and 1024^2), and
     Nsight Compute's occupancy, launch, warp-state (stall) and memory sections of two mesh
     passes in the 1024^2 drape's frames 11 to 21.
 22. a rigid mesh's contact faces carried from one substep into the next
     (``DeviceColliders.carry_contact_faces``, the default) against every substep's first pass
     querying the BVH for every point (mesh_collide_variants.py ``no-carry``, ``limit-no-carry``):
     the settled mesh drape on 100k triangles, 256^2 and 1024^2, without and with the contact
     strain limit.
 23. the mesh pass's register cap (``mesh_collide.MESH_PASS_MAX_REGISTERS``, 128) against none
     and against 96 and 80 (mesh_collide_variants.py ``max-registers-N``), the settled mesh
     drape on 100k triangles at 256^2 and 1024^2, and the drape's bench rows without and with
     the contact strain limit.

    python benchmarks/gpu_session.py [--budget 560] [--steps 1,2,3,4,5,6,7,8,9]

Writes under $OUT (at most 8 files come back from the device machine): session.log and one
JSON per step; run it as two calls (--steps 1,2,3,8,9 and --steps 4,5,6,7) to stay inside 10
minutes and 8 files a call.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

OUT = os.environ.get("OUT", "/tmp/gpu_session")


def bandwidth() -> dict:
    """Device facts and copy bandwidth of a 1 GiB device-to-device copy (best of 10)."""
    import warp as wp

    wp.init()
    device = wp.get_device("cuda")
    n = (1 << 30) // 4
    source = wp.ones(n, dtype=float, device=device)
    target = wp.empty(n, dtype=float, device=device)
    best = float("inf")
    for _ in range(10):
        start, end = wp.Event(device, enable_timing=True), wp.Event(device, enable_timing=True)
        wp.record_event(start)
        wp.copy(target, source)
        wp.record_event(end)
        wp.synchronize_device(device)
        best = min(best, wp.get_event_elapsed_time(start, end))
    facts = {"device": device.name, "sm_count": device.sm_count, "total_memory_gib": device.total_memory / 2**30,
             "warp": wp.config.version, "copy_gib": 1.0, "copy_ms": best,
             "copy_gb_per_s": 2 * n * 4 / (best / 1000.0) / 1e9}
    return facts


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=560.0, help="seconds for the whole session")
    parser.add_argument("--steps", default="1,2,3,4,5,6,7")
    args = parser.parse_args()
    os.makedirs(OUT, exist_ok=True)
    log = open(os.path.join(OUT, "session.log"), "a")
    started = time.perf_counter()

    def say(*parts):
        line = " ".join(str(p) for p in parts)
        print(line, flush=True)
        log.write(line + "\n")
        log.flush()

    def run(name: str, command: list[str], share: float, minimum: float = 10.0):
        """Run one step with a limit of ``share`` of what is left of the budget (at least
        ``minimum`` seconds)."""
        left = args.budget - (time.perf_counter() - started)
        limit = max(minimum, share * left)
        say(f"== {name} (limit {limit:.0f} s): {' '.join(command)}")
        tic = time.perf_counter()
        try:
            done = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  timeout=limit)
            output, status = done.stdout, done.returncode
        except subprocess.TimeoutExpired as expired:
            output = expired.stdout.decode() if isinstance(expired.stdout, bytes) else (expired.stdout or "")
            status = "timeout"
        say(output.rstrip())
        say(f"== {name}: exit {status} after {time.perf_counter() - tic:.0f} s")

    steps = set(args.steps.split(","))
    py = sys.executable
    bench = [py, "-m", "usdcloth", "bench", "--device", "cuda"]
    if "1" in steps:
        facts = bandwidth()
        json.dump(facts, open(os.path.join(OUT, "device.json"), "w"), indent=1)
        say("device:", json.dumps(facts))
    if "2" in steps:
        run("smoke", [py, "benchmarks/gpu_smoke.py", "--quick"], 0.10, minimum=60.0)  # ~40 s on an H100
    if "8" in steps:
        run("order", bench + ["--scene", "hanging", "--sizes", "64,1024", "--order", "rows,sorted,morton",
                              "--json", f"{OUT}/order.json"], 0.3, minimum=150.0)  # two 1M builds
    if "3" in steps:
        run("hanging sizes", bench + ["--scene", "hanging", "--sizes", "64,128,256,362,512,724,1024",
                                      "--json", f"{OUT}/hanging.json"], 0.25)
    if "4" in steps:
        run("block sizes", bench + ["--scene", "hanging", "--sizes", "64,1024", "--block-dims",
                                    "32,64,128,256,512,1024", "--json", f"{OUT}/blocks.json"], 0.2)
    if "5" in steps:
        run("mesh colliders", bench + ["--scene", "mesh", "--sizes", "256", "--collider-triangles",
                                       "100,10000,100000,1000000", "--json", f"{OUT}/mesh.json"], 0.2)
        run("mesh 1024", bench + ["--scene", "mesh", "--sizes", "1024", "--collider-triangles", "100000",
                                  "--json", f"{OUT}/mesh1024.json"], 0.2)
    if "6" in steps:
        left = args.budget - (time.perf_counter() - started)
        run("newton", [py, "benchmarks/newton_compare.py", "--sizes", "64,256", "--device", "cuda",
                       "--budget-seconds", str(max(10.0, 0.85 * left)), "--json", f"{OUT}/newton.json"], 0.95)
    if "7" in steps:  # 1M points: one stiffness, fewer settings (a Newton build alone takes over a minute)
        left = args.budget - (time.perf_counter() - started)
        run("newton 1024", [py, "benchmarks/newton_compare.py", "--sizes", "1024", "--device", "cuda",
                            "--solvers", "usdcloth,vbd", "--vbd-stiffness", "1e3", "--settings",
                            "10x1,20x1,40x1,10x5,10x10", "--budget-seconds", str(max(10.0, 0.85 * left)),
                            "--json", f"{OUT}/newton1024.json"], 0.95)
    if "10" in steps:
        run("launches", bench + ["--scene", "hanging,sphere", "--sizes", "32,45,64,90", "--launches",
                                 "per-colour,one-block", "--json", f"{OUT}/launches.json"], 0.3, minimum=60.0)
    if "11" in steps:
        run("point layout", [py, "benchmarks/layout_points.py", "--sizes", "64,256,1024", "--device", "cuda",
                             "--json", f"{OUT}/layout_points.json"], 0.3, minimum=90.0)
    if "12" in steps:
        run("fused small runs", bench + ["--scene", "hanging,sphere", "--sizes", "64,128,256,512,1024", "--launches",
                                         "per-colour,fused", "--json", f"{OUT}/fused.json"], 0.6, minimum=120.0)
        run("fused small runs, mesh", bench + ["--scene", "mesh", "--sizes", "256,1024", "--collider-triangles",
                                               "100000", "--launches", "per-colour,fused", "--json",
                                               f"{OUT}/fused_mesh.json"], 0.9, minimum=60.0)
    if "13" in steps:
        run("tiles", bench + ["--scene", "hanging,sphere", "--sizes", "64,256,1024", "--launches", "fused,tiled",
                              "--json", f"{OUT}/tiles.json"], 0.6, minimum=120.0)
        if "13m" in steps:
            run("tiles, mesh", bench + ["--scene", "mesh", "--sizes", "1024", "--collider-triangles", "100000",
                                        "--launches", "fused,tiled", "--json", f"{OUT}/tiles_mesh.json"], 0.6,
                minimum=60.0)
        run("tiles, profile", [py, "benchmarks/profile_frame.py", "--sizes", "64,1024", "--tiles", "--json",
                               f"{OUT}/profile_tiles.json"], 0.9, minimum=60.0)
    if "14" in steps:
        run("tile threads", [py, "benchmarks/tile_threads.py", "--sizes", "64,1024", "--json",
                             f"{OUT}/tile_threads.json"], 0.6, minimum=120.0)
        run("tiles, profile", [py, "benchmarks/profile_frame.py", "--sizes", "1024", "--tiles", "--json",
                               f"{OUT}/profile_tiles.json"], 0.9, minimum=60.0)
    if "15" in steps:
        run("prolongation", bench + ["--scene", "sphere", "--sizes", "64,256,1024", "--prolongation", "off,on",
                                     "--json", f"{OUT}/prolongation.json"], 0.5, minimum=120.0)
        run("prolongation, mesh", bench + ["--scene", "mesh", "--sizes", "256,1024", "--collider-triangles", "100000",
                                           "--prolongation", "off,on", "--json", f"{OUT}/prolongation_mesh.json"],
            0.9, minimum=60.0)
    # 17 and 16 interleaved, what matters most first (device time may run out mid-call).
    if "17" in steps:
        run("by direction, hanging", bench + ["--scene", "hanging", "--sizes", "64,256,1024", "--order", "mixed,rows",
                                              "--json", f"{OUT}/by_direction.json"], 0.3, minimum=150.0)
    if "16" in steps:
        run("deforming mesh, surface attachments", [py, "benchmarks/deforming_graph.py", "--sizes", "64,256",
                                                    "--attach", "--json", f"{OUT}/deforming_attach.json"],
            0.2, minimum=60.0)
        run("hanging 1024, substeps for 1%", [py, "benchmarks/newton_compare.py", "--sizes", "1024", "--device",
                                              "cuda", "--solvers", "usdcloth", "--settings", "40x1,50x1,60x1,80x1",
                                              "--json", f"{OUT}/hanging1024_substeps.json"], 0.3, minimum=120.0)
    if "17" in steps:
        run("by direction, sphere", bench + ["--scene", "sphere", "--sizes", "64,256,1024", "--order",
                                             "rows,by-direction", "--json", f"{OUT}/by_direction_sphere.json"],
            0.4, minimum=120.0)
    if "16" in steps:
        run("drapes at the defaults", bench + ["--scene", "sphere,mesh", "--sizes", "256,1024",
                                               "--collider-triangles", "100000", "--json", f"{OUT}/drapes.json"],
            0.9, minimum=120.0)
    if "18" in steps:
        run("chains, 256", [py, "benchmarks/chain_prototype.py", "--sizes", "256", "--substeps", "10,40", "--chains",
                            "none,down,down+across", "--device", "cuda", "--json", f"{OUT}/chains256.json"],
            0.3, minimum=90.0)
        run("chains, 1024", [py, "benchmarks/chain_prototype.py", "--sizes", "1024", "--substeps", "40", "--chains",
                             "none,down+across", "--device", "cuda", "--json", f"{OUT}/chains1024.json"],
            0.5, minimum=120.0)
    if "19" in steps:
        run("end-of-swing spread, 1024", [py, "benchmarks/strain_where.py", "--sizes", "1024", "--settings",
                                          "40x1,80x1", "--device", "cuda", "--perturb", "2", "--json",
                                          f"{OUT}/strain1024_perturbed.json"], 0.5, minimum=120.0)
    if "20" in steps:
        run("far points", bench + ["--scene", "mesh", "--sizes", "256,1024", "--collider-triangles", "100000",
                                   "--far-points", "query,skip,query,skip", "--json", f"{OUT}/far_points.json"],
            0.5, minimum=120.0)
    if "22" in steps:
        run("contact faces carried", [py, "benchmarks/mesh_collide_variants.py", "--sizes", "256,1024", "--variants",
                                      "no-carry,limit-contact-faces,limit-no-carry", "--bvh", "sah:2", "--json",
                                      f"{OUT}/carried_faces.json"], 0.5, minimum=120.0)
    if "23" in steps:
        run("mesh pass registers", [py, "benchmarks/mesh_collide_variants.py", "--sizes", "256,1024", "--variants",
                                    "current,max-registers-none,max-registers-96,max-registers-80", "--bvh",
                                    "sah:2", "--json", f"{OUT}/mesh_registers.json"], 0.5, minimum=120.0)
        run("mesh drape", bench + ["--scene", "mesh", "--sizes", "256,1024", "--collider-triangles", "100000",
                                   "--contact-strain-limit", "off,on", "--json", f"{OUT}/bench_mesh.json"],
            0.3, minimum=60.0)
    if "21" in steps:
        run("far points' lookahead", [py, "benchmarks/mesh_collide_variants.py", "--sizes", "256,1024",
                                      "--variants", "current,skip,skip-2,skip-0.5", "--bvh", "sah:2", "--json",
                                      f"{OUT}/far_points_lookahead.json"], 0.5, minimum=120.0)
        run("profile, mesh drape", [py, "benchmarks/profile_frame.py", "--scene", "mesh", "--sizes", "256,1024",
                                    "--fuse", "--json", f"{OUT}/profile_mesh.json"], 0.3, minimum=60.0)
        # Why a mesh pass costs what it does: two collide_meshes launches once the 1024^2 drape has
        # been on the mesh for a while (10 to 20 mesh passes a frame: frames 11 to 21 of 24).
        ncu = ["ncu", "--clock-control", "none", "-k", "regex:collide_meshes", "--launch-skip", "200",
               "--launch-count", "2", "--section", "SpeedOfLight", "--section", "Occupancy", "--section",
               "LaunchStats", "--section", "WarpStateStats", "--section", "MemoryWorkloadAnalysis", "--csv",
               "--page", "details", "--log-file",
               f"{OUT}/ncu_collide_1024.csv", py, "benchmarks/profile_frame.py", "--scene", "mesh", "--sizes",
               "1024", "--fuse", "--eager-frames", "24"]
        run("ncu, mesh pass", ncu, 0.5)
    if "9" in steps:
        run("profile", [py, "benchmarks/profile_frame.py", "--sizes", "64,256,1024", "--json",
                        f"{OUT}/profile.json"], 0.3)
        # One substep of the 1024^2 frame: its ~37 launches, each replayed by ncu.
        ncu = ["ncu", "--clock-control", "none", "-k", "regex:solve_|predict_positions|update_velocities",
               "--launch-count", "40", "--section", "SpeedOfLight", "--section", "MemoryWorkloadAnalysis",
               "--section", "Occupancy", "--section", "LaunchStats", "--csv", "--page", "details",
               "--log-file", f"{OUT}/ncu_1024.csv", py, "benchmarks/profile_frame.py", "--sizes", "1024",
               "--eager-frames", "1"]
        run("ncu", ncu, 0.5)
    say(f"session: {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
