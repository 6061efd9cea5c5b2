"""``usdcloth bench`` on the CPU: the figures it reports are there and consistent."""

import csv
import json

import numpy as np
import pytest

from usdcloth.bench import STAGES, build_scene
from usdcloth.model import build_model


def test_built_in_scenes_have_what_they_say():
    hanging = build_model(build_scene("hanging", 8, 0, 10, 1))
    assert hanging.particle_count == 64 and (hanging.particle_inv_mass == 0).sum() == 8 and not hanging.colliders
    sphere = build_model(build_scene("sphere", 8, 0, 10, 1))
    assert [c.shape.name for c in sphere.colliders] == ["SPHERE"] and (sphere.particle_inv_mass > 0).all()
    mesh = build_model(build_scene("mesh", 8, 1000, 10, 1))
    triangles = len(mesh.mesh_colliders[0].mesh_triangles)
    assert 800 <= triangles <= 1200 and mesh.mesh_colliders[0].mesh_closed


def test_bench_writes_json_and_csv_with_stage_times_and_accuracy(tmp_path, run_cli):
    code, out, err = run_cli("bench", "--scene", "hanging,mesh", "--sizes", "8", "--collider-triangles", "200",
                             "--frames", "3", "--device", "cpu", "--json", tmp_path / "b.json", "--csv",
                             tmp_path / "b.csv")
    assert code == 0, err
    rows = json.loads((tmp_path / "b.json").read_text())
    assert [r["scene"] for r in rows] == ["hanging", "mesh"]
    for row in rows:
        # Two wall times of a few ms on a shared CPU: which is longer is timing, not a test.
        assert row["ms_per_frame"] > 0 and row["ms_per_frame_with_output"] > 0
        assert row["output_share"] == pytest.approx(max(0.0, 1 - row["ms_per_frame"] / row["ms_per_frame_with_output"]))
        assert 0 <= row["output_share"] < 1 and row["device_bytes_per_point"] > 0
        assert set(row["stage_ms"]) <= set(STAGES) and {"prediction", "constraints"} <= set(row["stage_ms"])
        assert row["strain_max"] >= row["strain_mean"]
    assert "collisions" in rows[1]["stage_ms"] and "collisions" not in rows[0]["stage_ms"]
    with open(tmp_path / "b.csv") as handle:
        table = list(csv.DictReader(handle))
    assert len(table) == 2 and float(table[1]["collisions ms"]) > 0


def test_bench_times_every_layout_with_the_same_accuracy(tmp_path, run_cli):
    code, _, err = run_cli("bench", "--sizes", "8", "--frames", "2", "--device", "cpu", "--order",
                           "rows,morton,sorted", "--json", tmp_path / "b.json")
    assert code == 0, err
    rows = json.loads((tmp_path / "b.json").read_text())
    assert [r["order"] for r in rows] == ["rows", "morton", "sorted"]
    assert len({r["strain_max"] for r in rows}) == 1 and len({r["constraints"] for r in rows}) == 1


def test_bench_builds_each_layout_it_is_asked_for_once(monkeypatch):
    import usdcloth.bench as bench

    builds = []

    def counted_build(scene, **options):
        builds.append(options)
        return build_model(scene, **options)

    monkeypatch.setattr(bench, "build_model", counted_build)
    rows = bench.run_bench(["hanging"], [8], [0], [128], [2], [1], device="cpu", frames=2,
                           orders=("mixed", "by-direction"))
    assert builds == [dict(colour_by_direction="none"), dict(colour_by_direction="all")]  # no default build
    assert [r.order for r in rows] == ["mixed", "by-direction"] and all(r.build_seconds > 0 for r in rows)
    builds.clear()
    bench.run_bench(["hanging"], [8], [0], [128], [2], [1], device="cpu", frames=2, orders=("rows", "morton"))
    assert builds == [{}]  # the grid's rows and the Z-order curve start from one build


def test_bench_times_a_substep_as_a_launch_a_colour_and_as_one_block_with_the_same_accuracy(tmp_path, run_cli):
    code, _, err = run_cli("bench", "--scene", "hanging,sphere", "--sizes", "8", "--frames", "2", "--device", "cpu",
                           "--launches", "auto,per-colour,one-block", "--json", tmp_path / "b.json")
    assert code == 0, err
    rows = json.loads((tmp_path / "b.json").read_text())
    assert [r["launches"] for r in rows] == ["per-colour", "per-colour", "one-block"] * 2  # auto: CPU, a colour
    for scene in ("hanging", "sphere"):
        assert len({(r["strain_max"], r["strain_mean"]) for r in rows if r["scene"] == scene}) == 1
    code, _, err = run_cli("bench", "--sizes", "100", "--launches", "one-block", "--device", "cpu")
    assert code == 2 and "--launches one-block holds at most 8192 points; the hanging scene has 10000" in err


def test_the_order_inside_a_colour_changes_no_position():
    # Sorting each colour's constraints by point is a layout choice only: no two of them
    # share a moving point, so the sorted and the colouring's own order agree bit for bit.
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model
    from usdcloth.solver import Solver

    scene = build_scene("hanging", 16, 0, 10, 1)
    sorted_model, unsorted = build_model(scene, sort_within_colours=True), build_model(scene)
    assert not np.array_equal(sorted_model.constraint_points, unsorted.constraint_points)
    for a, b in zip(sorted_model.colour_offsets[:-1], sorted_model.colour_offsets[1:]):
        assert (np.diff(sorted_model.constraint_points[a:b].min(axis=1)) >= 0).all()
    solvers = [Solver(m, frame_dt=1 / 24, device="cpu") for m in (sorted_model, unsorted)]
    for _ in range(6):
        for solver in solvers:
            solver.step_frame()
    assert np.array_equal(solvers[0].positions(), solvers[1].positions())


def test_the_point_layouts_of_the_layout_benchmark_give_the_solvers_positions():
    # benchmarks/layout_points.py times the frame with positions and inverse masses packed
    # as float4s, and with slack constraints' stores skipped; its GPU ratios stand for the
    # solver's frame only while every variant moves the points exactly as the solver does.
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "layout_points.py"
    spec = importlib.util.spec_from_file_location("layout_points", path)
    layout_points = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layout_points)
    row = layout_points.measure(12, "cpu", frames=3, repeats=1, block_dim=256)
    assert row["points"] == 144
    for variant in layout_points.VARIANTS:
        assert row[f"{variant}_max_dx"] == 0.0, variant
        assert row[f"{variant}_ms"] > 0.0


def test_the_collision_variants_skip_n_set_the_clearances_lookahead_to_n(tmp_path):
    # benchmarks/mesh_collide_variants.py's skip-N edits mesh_collide.py's CLEARANCE_LOOKAHEAD
    # line; were that line to change, the variant must fail, not run the solver's 8 unnoticed.
    import importlib.util
    from pathlib import Path

    from usdcloth.kernels import mesh_collide

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "mesh_collide_variants.py"
    spec = importlib.util.spec_from_file_location("mesh_collide_variants", path)
    variants = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(variants)
    solvers = mesh_collide.CLEARANCE_LOOKAHEAD
    assert variants.variant_module("skip", tmp_path) is mesh_collide
    edited = variants.variant_module("skip-0.5", tmp_path)
    assert edited.CLEARANCE_LOOKAHEAD == 0.5 != solvers and mesh_collide.CLEARANCE_LOOKAHEAD == solvers


def test_bench_rejects_an_unknown_scene_and_a_one_point_cloth(run_cli):
    code, _, err = run_cli("bench", "--scene", "flag")
    assert code == 2 and "expected some of hanging, sphere, mesh, got 'flag'" in err
    code, _, err = run_cli("bench", "--sizes", "1")
    assert code == 2 and "a cloth needs at least 2 points a side, got '1'" in err
    code, _, err = run_cli("bench", "--scene", "hanging,")  # a trailing comma is an empty item
    assert code == 2 and "argument --scene: expected comma-separated names from hanging, sphere, mesh, got 'hanging,'" in err
    code, _, err = run_cli("bench", "--sizes", ",")  # ran no scene and wrote an empty bench.json
    assert code == 2 and "argument --sizes: expected comma-separated whole numbers >= 1, got ','" in err
    code, _, err = run_cli("bench", "--block-dims", "128,2048")  # a traceback from Warp's launch
    assert code == 2 and "argument --block-dims: a block holds at most 1024 threads, got '2048'" in err


@pytest.mark.parametrize("flag, name, expected", [
    ("--json", "missing/bench.json", "missing/bench.json: folder {tmp}/missing does not exist"),
    ("--csv", "bench.txt", "bench.txt: --csv must end in .csv"),
    ("--plot", "bench.txt", "bench.txt: --plot must end in .png, .svg, .pdf"),  # matplotlib's traceback at the end
])
def test_bench_outputs_are_checked_before_the_scenes_run(tmp_path, run_cli, flag, name, expected):
    code, out, err = run_cli("bench", "--sizes", "4", "--frames", "2", "--device", "cpu", flag, tmp_path / name)
    assert code == 2 and out == ""  # no scene's line: nothing ran
    line, = err.strip().splitlines()
    assert line.endswith(expected.format(tmp=tmp_path))
    assert not (tmp_path / name).exists()


def test_every_kernel_a_step_launches_has_a_stage_for_the_gpu_split():
    # On CUDA the stage split comes from kernel names: a kernel missing from the table
    # would land in "other" (as the renamed constraint kernels once did).
    import warp as wp

    from usdcloth.bench import _KERNEL_STAGES
    from usdcloth.kernels import attachments, collide, constraints, integrate, jacobi, mesh_collide, one_block

    step_modules = (attachments, collide, constraints, integrate, jacobi, mesh_collide, one_block)
    not_in_a_step = {"bind_to_surfaces"}  # once, at set-up
    kernels = [value.key for module in step_modules for value in vars(module).values()
               if isinstance(value, wp.Kernel) and value.key not in not_in_a_step]
    assert len(kernels) >= 10
    assert [k for k in kernels if not any(prefix in k for prefix in _KERNEL_STAGES)] == []


def test_bench_times_the_mesh_colours_in_tiles_beside_fused_runs(tmp_path, run_cli):
    # 40^2 = 1,600 points: two tiles. The tiled rows say so and change the order, not the cloth:
    # the same constraints, a strain within 20% of the fused rows'.
    code, _, err = run_cli("bench", "--sizes", "40", "--frames", "2", "--device", "cpu", "--launches", "fused,tiled",
                           "--json", tmp_path / "b.json")
    assert code == 0, err
    fused, tiled = json.loads((tmp_path / "b.json").read_text())
    assert (fused["launches"], tiled["launches"]) == ("fused", "tiled")
    assert fused["constraints"] == tiled["constraints"] and fused["strain_max"] != tiled["strain_max"]
    assert tiled["strain_max"] == pytest.approx(fused["strain_max"], rel=0.2)


def test_bench_puts_the_contact_strain_limit_beside_a_drape_without_it(tmp_path, run_cli):
    # Nothing to limit on the hanging grid, so it runs once; on the 24^2 sphere drape the
    # limit's pass after the collisions holds the landing's stretch down (17.3% -> 7.0%).
    code, _, err = run_cli("bench", "--scene", "hanging,sphere", "--sizes", "24", "--frames", "4", "--device", "cpu",
                           "--contact-strain-limit", "off,on", "--json", tmp_path / "b.json")
    assert code == 0, err
    rows = json.loads((tmp_path / "b.json").read_text())
    assert [(r["scene"], r["contact_strain_limit"]) for r in rows] == [
        ("hanging", False), ("sphere", False), ("sphere", True)]
    without, limited = rows[1:]
    assert limited["strain_max"] < 0.5 * without["strain_max"] and limited["penetration_count"] == 0


def test_bench_puts_far_points_querying_a_mesh_beside_them_skipping_it(tmp_path, run_cli):
    # No mesh on the hanging grid, so it runs once; on the mesh drape every way steps the same
    # cloth (the skip leaves every point as a full pass would): the same strain to the digit.
    # auto (the default) is the device's choice: skip on the CPU.
    code, out, err = run_cli("bench", "--scene", "hanging,mesh", "--sizes", "16", "--collider-triangles", "500",
                             "--frames", "3", "--device", "cpu", "--far-points", "query,skip,auto", "--json",
                             tmp_path / "b.json")
    assert code == 0, err
    rows = json.loads((tmp_path / "b.json").read_text())
    assert [(r["scene"], r["far_points_skip"]) for r in rows] == [
        ("hanging", False), ("mesh", False), ("mesh", True), ("mesh", True)]
    for row in rows[2:]:
        assert (row["strain_max"], row["strain_mean"]) == (rows[1]["strain_max"], rows[1]["strain_mean"])
    assert out.count("far points skip") == 2


def test_the_device_bytes_count_the_arrays_in_tables_structs_and_groups():
    # The bench's bytes a point: the tiles' arrays (a dict), the prolongation's (a Warp
    # struct; 64^2: level 1's 3,072 points launch on their own) and the fused groups'
    # (tuples in a dict) each add their capacities.
    from usdcloth.bench import _device_bytes, build_scene
    from usdcloth.model import build_model
    from usdcloth.solver import Solver

    solver = Solver(build_model(build_scene("sphere", 64, 0, 10, 1)), frame_dt=1 / 24, device="cpu",
                    fuse_small_runs=True, tile_mesh_runs=True)
    assert solver.tiles is not None and solver.prolong_before and solver.small_run_groups
    total = _device_bytes(solver)
    tables = {"_tile_arrays": list(solver._tile_arrays.values()),
              "prolongation_table": [getattr(solver.prolongation_table, name) for name in
                                     ("before_run", "level_start", "point", "corner_start", "corner", "weight")],
              "_small_run_group_launches": [a for launch in solver._small_run_group_launches.values()
                                            for a in launch[2:5]] + [
                  getattr(launch[5], name) for launch in solver._small_run_group_launches.values()
                  for name in ("before_run", "level_start", "point", "corner_start", "corner", "weight")]}
    for name, arrays in tables.items():
        kept = solver.__dict__.pop(name)
        assert total - _device_bytes(solver) == sum(a.capacity for a in arrays) > 0, name
        solver.__dict__[name] = kept


def test_the_stage_split_leaves_a_solver_with_or_without_its_graph_as_it_was():
    # The split runs eager frames; a solver without a graph (a deforming mesh on the CPU,
    # whose refit Warp's CPU graph does not record) must not come back with one.
    from usdcloth.bench import _stage_times
    from usdcloth.model import particle_model
    from usdcloth.solver import Solver

    model = particle_model([[0, 0, 0], [1, 0, 0]], masses=[0.0, 1.0], constraints=[[0, 1]],
                           gravity=np.array([0.0, -9.81, 0.0]))
    for use_graph in (False, True):
        solver = Solver(model, frame_dt=1 / 24, substeps=4, device="cpu", use_graph=use_graph)
        solver.step_frame()
        graph = solver._graph
        assert _stage_times(solver, 2)["constraints"] > 0.0
        assert solver.use_graph == use_graph and solver._graph is graph
        solver.step_frame()
        assert solver._graph is graph
