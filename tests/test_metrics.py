"""Per-frame metrics, reduced on the device, against values known in closed form."""

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import add_grid_cloth, new_stage

from usdcloth.metrics import _BINS_PER_DECADE, _LOWEST_LOG10, MetricsProbe, percentiles_from_histograms
from usdcloth.model import build_model, particle_model
from usdcloth.scene import Collider, ColliderShape
from usdcloth.solver import Solver

G = np.array([0.0, -9.81, 0.0])


def probe_for(model, positions=None, **options):
    solver = Solver(model, frame_dt=1 / 24, substeps=options.pop("substeps", 10), device="cpu", **options)
    if positions is not None:
        solver.state.particle_position.assign(np.asarray(positions, dtype=np.float32))
    return solver, MetricsProbe(solver)


def test_strain_mean_max_and_percentile():
    # Five links of rest length 1, stretched by 0, 1, 2, 3 and 50 percent.
    stretch = np.array([0.0, 0.01, 0.02, 0.03, 0.5])
    x = np.concatenate([[0.0], np.cumsum(1.0 + stretch)])
    rest = np.stack([np.arange(6.0), np.zeros(6), np.zeros(6)], axis=1)
    model = particle_model(rest, masses=[1.0] * 6, constraints=[[i, i + 1] for i in range(5)])
    _, probe = probe_for(model, np.stack([x, np.zeros(6), np.zeros(6)], axis=1))
    metrics = probe.measure(1)
    assert metrics.strain_max == pytest.approx(0.5, rel=1e-5)
    assert metrics.strain_mean == pytest.approx(stretch.mean(), rel=1e-5)
    assert 0.5 <= metrics.strain_p99 <= 0.5 * 10 ** (1 / 24) * 1.0001  # the bin holding the largest


def check_reductions_match_numpy():
    """1,000 links with strains in runs and scattered, and 1,001 points with masses and
    velocities, measured: every block's and every lane's partial reaches the results."""
    from usdcloth.kernels.metrics import STRAIN_BINS
    from usdcloth.metrics import _BINS_PER_DECADE, _LOWEST_LOG10

    links = 1000
    rng = np.random.default_rng(3)
    stretch = np.repeat(rng.uniform(-0.01, 0.2, links // 10), 10)  # runs of equal strain
    stretch[::7] = rng.uniform(0.0, 0.5, len(stretch[::7]))  # and scattered ones
    x = np.concatenate([[0.0], np.cumsum(1.0 + stretch)])
    rest = np.stack([np.arange(links + 1.0), np.zeros(links + 1), np.zeros(links + 1)], axis=1)
    masses = rng.uniform(0.5, 2.0, links + 1)
    masses[0] = 0.0  # pinned: no energy
    velocities = rng.normal(size=(links + 1, 3))
    model = particle_model(rest, masses=masses, velocities=velocities,
                           constraints=[[i, i + 1] for i in range(links)], gravity=G)
    heights = np.cumsum(rng.choice([0.0, 0.01], links + 1))  # a slope now and then: some potential energy
    positions = np.stack([x, heights, np.zeros(links + 1)], axis=1)
    solver, probe = probe_for(model, positions)
    for row in range(2):  # the second measurement starts from the zeros the first left
        metrics = probe.measure(1)
        strain = np.linalg.norm(np.diff(positions.astype(np.float32), axis=0), axis=1) - 1.0
        assert metrics.strain_max == pytest.approx(strain.max(), rel=1e-5)
        assert metrics.strain_mean == pytest.approx(strain.mean(), rel=1e-4)
        bins = np.where(strain <= 0, 0, np.clip(((np.log10(np.maximum(strain, 1e-30)) - _LOWEST_LOG10)
                                                 * _BINS_PER_DECADE).astype(int) + 1, 0, int(STRAIN_BINS) - 1))
        histogram = probe.histogram_table.numpy()[0]
        assert histogram.sum() == links
        assert np.abs(histogram - np.bincount(bins, minlength=int(STRAIN_BINS))).sum() <= 2  # float32 log10 at bin edges
        moving = masses > 0
        v_end = solver.state.particle_velocity.numpy() + G * 0.5 * solver.dt
        kinetic = 0.5 * (masses[moving] * (v_end[moving] ** 2).sum(axis=1)).sum()
        assert metrics.kinetic_energy == pytest.approx(kinetic, rel=1e-5)
        assert metrics.potential_energy == pytest.approx(-(masses[moving] * (positions[moving] @ G)).sum(), rel=1e-5)
    return probe


def test_reductions_over_many_threads_match_numpy(monkeypatch):
    # On the CPU a block is one lane taking 1024 neighbours: 1,000 links in one thread, and
    # with 100 a thread in 10 threads.
    probe = check_reductions_match_numpy()
    assert probe.lanes == 1
    import usdcloth.metrics as metrics

    monkeypatch.setattr(metrics, "_CPU_PER_THREAD", 100)
    probe = check_reductions_match_numpy()
    assert probe.lanes == 1


def test_reduction_shape_fills_the_gpu_before_a_lane_takes_more():
    from usdcloth.metrics import reduction_shape

    assert reduction_shape(2500, 1) == (3, 1024)  # the CPU's 1024 a thread
    assert reduction_shape(8064, 256) == (32 * 256, 1)  # the 64^2 grid's edges: 32 blocks, one edge a lane
    assert reduction_shape(2 * 1024 * 1023, 256) == (1023 * 256, 8)  # 1M: 8 a lane fill 1023 blocks
    assert reduction_shape(10 ** 9, 256)[1] == 32  # at most 32 a lane
    assert reduction_shape(0, 256) == (256, 1)  # one block, which adds nothing


@pytest.mark.skipif(not hasattr(__import__("warp").config, "enable_cpu_blocks"), reason="Warp without CPU blocks")
def test_reductions_in_blocks_of_many_lanes_match_numpy():
    # Warp's CPU blocks run 8 lanes as the GPU's would: 16 blocks of 8 lanes taking 8 links each
    # (strided by 8), the last block partly empty; and the residual's runs, each lane stepping
    # through them as its constraints pass their ends.
    script = (
        "import sys; sys.path.insert(0, 'tests')\n"
        "import warp as wp; wp.config.quiet = True; wp.config.enable_cpu_blocks = True\n"
        "import usdcloth.metrics as metrics, test_metrics\n"
        "metrics.MetricsProbe.cpu_lanes = 8; metrics._GPU_REDUCTION_BLOCKS = 16\n"
        "assert metrics.reduction_shape(1000, 8) == (128, 8)\n"
        "probe = test_metrics.check_reductions_match_numpy(); assert probe.lanes == 8\n"
        "assert test_metrics.check_residual_matches_numpy().lanes == 8; print('checked')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0 and "checked" in done.stdout, done.stderr[-3000:]


def test_block_sums_add_in_column_order_so_every_run_gives_the_same_figure():
    # A GPU's blocks finish in any order; each writes its partial to its own column and the
    # columns are added in order. In float32 1e8 + 1 = 1e8, so column order gives exactly
    # ((((1e8 + 1) + 1) - 1e8) + 1) + 1 = 2, where the exact sum is 4.
    import warp as wp

    from usdcloth.kernels import block_reduce
    from usdcloth.kernels import metrics as k
    from usdcloth.metrics import SLOTS

    partials = np.zeros((SLOTS, 6), np.float32)
    partials[k.STRAIN_SUM] = [1e8, 1.0, 1.0, -1e8, 1.0, 1.0]
    partials[k.KINETIC, :2] = [0.5, 0.25]  # the columns no block wrote hold 0
    results = np.zeros(SLOTS, np.float32)
    results[k.STRAIN_MAX] = 7.0
    device_results = wp.array(results, dtype=float, device="cpu")
    wp.launch(block_reduce.sum_block_partials, dim=2,
              inputs=[wp.array(partials, dtype=float, device="cpu"),
                      wp.array([k.STRAIN_SUM, k.KINETIC], dtype=int, device="cpu"), 1],
              outputs=[device_results], device="cpu")
    summed = device_results.numpy()
    assert summed[k.STRAIN_SUM] == 2.0 and summed[k.KINETIC] == 0.75
    assert summed[k.STRAIN_MAX] == 7.0 and summed[k.POTENTIAL] == 0.0  # slots not named keep their value


def test_percentile_of_an_empty_or_unstretched_histogram_is_zero():
    assert percentiles_from_histograms(np.zeros((1, 10), dtype=int), 0.99).tolist() == [0.0]
    assert percentiles_from_histograms(np.array([[5, 0, 0]]), 0.99).tolist() == [0.0]


def test_each_rows_percentile_is_the_upper_edge_of_the_bin_its_quantile_reaches():
    # A run's rows at once (collect): 100 in bin 5; 98 in bin 2 and 2 in bin 9 (the 99th of
    # 100 is in bin 9); 99 in bin 3 and 1 in bin 200 (the 99th is the last of bin 3); none.
    histograms = np.zeros((4, 241), dtype=np.int32)
    histograms[0, 5] = 100
    histograms[1, 2], histograms[1, 9] = 98, 2
    histograms[2, 3], histograms[2, 200] = 99, 1
    # To an ulp: numpy 2's vectorised power and Python's ** differ in the last bit.
    edges = lambda *indices: pytest.approx(
        [10.0 ** (_LOWEST_LOG10 + index / _BINS_PER_DECADE) if index else 0.0 for index in indices], rel=1e-15, abs=0.0)
    assert percentiles_from_histograms(histograms, 0.99).tolist() == edges(5, 9, 3, 0)
    assert [percentiles_from_histograms(row[None], 0.99)[0] for row in histograms] == edges(5, 9, 3, 0)  # each alone
    assert percentiles_from_histograms(histograms, 1.0).tolist() == edges(5, 9, 200, 0)


def test_free_fall_energy_is_conserved_and_kinetic_energy_is_half_m_v_squared():
    model = particle_model([[0.0, 10.0, 0.0]], masses=[2.0], velocities=[[3.0, 0.0, 0.0]], gravity=G)
    solver, probe = probe_for(model)
    start = probe.measure(0)
    assert start.kinetic_energy == pytest.approx(0.5 * 2.0 * 9.0, rel=1e-5)
    assert start.potential_energy == pytest.approx(2.0 * 9.81 * 10.0, rel=1e-6)
    for _ in range(12):
        solver.step_frame()
    end = probe.measure(12)
    v = np.array([3.0, -9.81 * 0.5, 0.0])
    assert end.kinetic_energy == pytest.approx(0.5 * 2.0 * v @ v, rel=1e-4)
    assert end.total_energy == pytest.approx(start.total_energy, rel=1e-5)


def test_bend_error_is_the_fold_angle():
    from usdcloth.scene import ClothMesh, Scene, SolverSettings, StageInfo

    points = np.array([[0, 0, 0], [1, 0, 0], [0.5, -1, 0], [0.5, 1, 0]], dtype=float)
    cloth = ClothMesh("/C", points, np.zeros_like(points), np.array([[0, 1, 3], [1, 0, 2]], dtype=np.int32),
                      np.zeros(0, dtype=np.int32), 0.1, 0.0, 1.0, 0.0, 0.005, 0.5)
    model = build_model(Scene(StageInfo("m", 1, "Y", 24, (1, 2)), SolverSettings(), [cloth], []))
    folded = points.copy()
    folded[3] = [0.5, np.cos(np.radians(30)), np.sin(np.radians(30))]
    _, probe = probe_for(model, folded)
    metrics = probe.measure(1)
    assert metrics.bend_error_max == pytest.approx(np.radians(30), rel=1e-4)
    assert metrics.bend_error_mean == pytest.approx(np.radians(30), rel=1e-4)


def test_penetration_counts_points_inside_the_contact_distance():
    ball = Collider("/Ball", ColliderShape.SPHERE, np.eye(3), np.zeros(3), np.array([0.5, 0, 0]), 0.0, 0.5)
    model = particle_model([[0, 0.4, 0], [0, 0.503, 0], [0, 2, 0]], masses=[1, 1, 1], thickness=0.005,
                           colliders=[ball])
    _, probe = probe_for(model)
    metrics = probe.measure(0)
    assert metrics.penetration_count == 2  # 0.105 m and 0.002 m inside the 5 mm contact distance
    assert metrics.penetration_max == pytest.approx(0.105, rel=1e-4)


def test_penetration_of_a_closed_mesh_near_its_surface_deep_inside_and_between_its_parts():
    # Two 1 m boxes 3 m apart as one closed mesh: the gap between them is inside the mesh's
    # bounds but outside the mesh, so only the bounded query near the surface and the
    # inside test for points within the bounds may count a point. Contact distance 5 mm.
    from usdcloth.polygons import triangulate
    from usdcloth.shapes import box_mesh

    points, counts, indices = box_mesh()
    two = np.concatenate([points - [1.5, 0, 0], points + [1.5, 0, 0]])
    triangles = triangulate(np.concatenate([counts, counts]), np.concatenate([indices, indices + len(points)]))
    rock = Collider("/Two", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5, mesh_points=two,
                    mesh_triangles=triangles)
    cases = [[-1.5, 0.2, 0.0],  # inside the left box, 0.3 m from its top: depth 0.305
             [1.5, 0.503, 0.0],  # above the right box, 3 mm off its top: depth 0.002
             [0.0, 0.0, 0.0],  # between the boxes, 1 m from either
             [1.5, 0.6, 0.0],  # above the right box, 10 cm off
             [0.0, 3.0, 0.0]]  # outside the bounds
    model = particle_model(cases, masses=[1.0] * len(cases), thickness=0.005, colliders=[rock])
    _, probe = probe_for(model)
    metrics = probe.measure(0)
    assert metrics.penetration_count == 2
    assert metrics.penetration_max == pytest.approx(0.305, rel=1e-4)


def test_penetration_of_a_sphere_with_holes_read_as_a_solid_counts_its_inside_by_the_winding_number():
    # cloth:collider:meshVolume = "solid": the sphere's bottom cap is off (a hole 0.1 m across at
    # y = -0.49), so the first frame's pass and the metric take its inside from the winding number
    # (the ray votes agree on these four points: one ray of three through a hole is outvoted).
    from usdcloth.polygons import triangulate
    from usdcloth.shapes import lumpy_sphere

    points, counts, indices = lumpy_sphere(32, 16, 0.5, 0.0)
    triangles = triangulate(counts, indices)[:-32]
    sphere = Collider("/Body", ColliderShape.MESH, np.eye(3), np.zeros(3), np.zeros(3), 0.0, 0.5,
                      mesh_points=points, mesh_triangles=triangles, mesh_volume="solid")
    cases = [[0.0, 0.0, 0.0],  # the centre: about 0.5 m in
             [0.0, -0.3, 0.0],  # above the hole, inside: about 0.19 m from the nearest face
             [0.0, -0.6, 0.0],  # below the hole, outside
             [0.0, 0.7, 0.0]]  # above the top, outside
    model = particle_model(cases, masses=[1.0] * len(cases), thickness=0.005, colliders=[sphere])
    assert model.colliders[0].mesh_holes
    _, probe = probe_for(model)
    metrics = probe.measure(0)
    assert metrics.penetration_count == 2
    assert metrics.penetration_max == pytest.approx(0.5 + 0.005, rel=0.02)  # the faceted sphere's inner radius


def test_residual_of_a_satisfied_constraint_is_zero_and_of_a_stretched_one_its_violation():
    model = particle_model([[0, 0, 0], [1, 0, 0]], masses=[1, 1], constraints=[[0, 1]], rest_lengths=[1.0])
    _, probe = probe_for(model)
    assert probe.measure(0).residual_rms == pytest.approx(0.0, abs=1e-7)
    _, probe = probe_for(model, [[0, 0, 0], [1.2, 0, 0]])
    assert probe.measure(0).residual_rms == pytest.approx(0.2, rel=1e-5)


def test_the_residual_of_every_run_in_one_launch_matches_numpy_run_by_run():
    assert check_residual_matches_numpy().lanes == 1


def check_residual_matches_numpy():
    """The bench's hanging grid at 2 iterations: stiff stretch runs, compliant bending runs
    with lambdas, and attachments to the pins whose limits come from anchor distances, in
    one launch, each constraint finding its run; summed run by run in float64 here.
    Returns the probe."""
    from usdcloth.bench import build_scene

    model = build_model(build_scene("hanging", 12, 0, 10, 2))
    solver = Solver(model, frame_dt=1 / 24, substeps=10, iterations=2, device="cpu")
    for _ in range(6):
        solver.step_frame()
    runs = solver.constraint_runs
    assert {run.length_start < 0 for run in runs} == {True, False}
    assert {run.lambda_start >= 0 for run in runs} == {True, False} and len({run.compliance for run in runs}) > 1
    x = solver.state.particle_position.numpy().astype(np.float64)
    pairs = solver.device_model.constraint_points.numpy()
    lengths = solver.device_model.constraint_rest_length.numpy()
    anchor = solver.device_model.particle_anchor_distance.numpy()
    lam = solver.state.constraint_lambda.numpy()
    squares = 0.0
    for run in runs:
        ij = pairs[run.start:run.start + run.count]
        if run.length_start < 0:
            signed_rest = anchor[ij[:, 1]] - anchor[ij[:, 0]]
        else:
            signed_rest = lengths[run.length_start:run.length_start + run.count].astype(np.float64)
        C = np.linalg.norm(x[ij[:, 0]] - x[ij[:, 1]], axis=1) - np.abs(signed_rest)
        r = C + (run.compliance / solver.dt ** 2 * lam[run.lambda_start:run.lambda_start + run.count]
                 if run.lambda_start >= 0 else 0.0)
        squares += (r[(signed_rest >= 0) | (C > 0)] ** 2).sum()
    expected = np.sqrt(squares / model.constraint_count)
    assert expected > 1e-5  # something to measure
    probe = MetricsProbe(solver)
    assert probe.measure(6).residual_rms == pytest.approx(expected, rel=1e-4)
    return probe


def test_a_residual_without_lambdas_is_nan_and_costs_no_launch(monkeypatch):
    # One iteration keeps no lambdas for the compliant (bending) runs unless asked: the
    # residual cannot be measured, so the probe must not launch its kernel, run by run.
    import warp as wp

    from usdcloth.kernels import metrics as metric_kernels

    model = particle_model([[0, 0, 0], [1, 0, 0], [2, 0, 0]], masses=[1, 1, 1], constraints=[[0, 1], [1, 2]],
                           rest_lengths=[1.0, 1.0], compliance=1e-3)
    launched = []
    real_launch = wp.launch
    monkeypatch.setattr(wp, "launch", lambda kernel, *args, **kwargs: (launched.append(kernel),
                                                                       real_launch(kernel, *args, **kwargs)))
    for record_lambdas, measured in ((False, False), (True, True)):
        launched.clear()
        _, probe = probe_for(model, [[0, 0, 0], [1.1, 0, 0], [2.1, 0, 0]], record_lambdas=record_lambdas)
        metrics = probe.measure(0)
        assert (metric_kernels.residual_metrics in launched) == measured
        if measured:  # C + alpha~ lambda with lambda 0: the stretch itself, 0.1 m on one edge of two
            assert metrics.residual_rms == pytest.approx(0.1 / np.sqrt(2.0), rel=1e-4)
        else:
            assert np.isnan(metrics.residual_rms)


def test_the_captured_measurement_fills_each_row_as_the_launches_do():
    # Where the solver replays a frame graph the probe replays one too, its table row read
    # on the device: every row must hold what eager launches measure of the same state.
    rest = np.stack([np.linspace(0.0, 1.0, 6), np.zeros(6), np.zeros(6)], axis=1)
    model = particle_model(rest, masses=[0.0] + [0.1] * 5, constraints=[[i, i + 1] for i in range(5)], gravity=G,
                           compliance=1e-4)
    graphed = Solver(model, frame_dt=1 / 24, substeps=4, device="cpu")
    eager = Solver(model, frame_dt=1 / 24, substeps=4, device="cpu", use_graph=False)
    probe, eager_probe = MetricsProbe(graphed, capacity=3), MetricsProbe(eager, capacity=3)
    assert probe._graph is not None and eager_probe._graph is None
    for row in range(3):
        graphed.step_frame()
        eager.step_frame()
        probe.record(row, 10 + row)
        eager_probe.record(row, 10 + row)
    rows, eager_rows = probe.collect(), eager_probe.collect()
    assert [m.frame for m in rows] == [10, 11, 12] and {m.substeps for m in probe.collect(substeps=4)} == {4}
    np.testing.assert_equal([m.as_dict() for m in rows], [m.as_dict() for m in eager_rows])  # NaN residuals too
    assert len({m.strain_max for m in rows}) == 3 and len({m.kinetic_energy for m in rows}) == 3  # three states


def test_cli_writes_a_metrics_sidecar(tmp_path, run_cli):
    stage = new_stage(tmp_path / "in.usda", frames=(1, 5))
    add_grid_cloth(stage, "/Cloth", 4, 4, pinnedPoints=[0])
    stage.GetRootLayer().Save()
    code, out, _ = run_cli("simulate", tmp_path / "in.usda", "-o", tmp_path / "out.usdc", "--metrics",
                           tmp_path / "out.json", "--device", "cpu")
    assert code == 0 and "(p99 " in out
    document = json.loads((tmp_path / "out.json").read_text())
    assert [f["frame"] for f in document["frames"]] == [2, 3, 4, 5]
    assert document["units"]["penetration_max"] == "m"
    assert all(f["strain_max"] >= f["strain_p99"] * 10 ** (-1 / 24) - 1e-9 for f in document["frames"])
    # Written like the cache: ordinary permissions (umask), not the temporary file's 0600.
    umask = os.umask(0)
    os.umask(umask)
    for written in ("out.json", "out.usdc"):
        assert stat.S_IMODE((tmp_path / written).stat().st_mode) == 0o666 & ~umask
