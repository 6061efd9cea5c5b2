"""The air (cloth:wind, cloth:drag, cloth:lift): closed-form motion of a flat sheet in still air
and in wind, edge-on and at 45 degrees, the implicit drag that never reverses the flow, the wind
read at every substep boundary, and no pass where no cloth feels the air."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from conftest import add_grid_cloth, new_stage
from pxr import Gf, Usd, UsdPhysics

from usdcloth.air import PATCH_SIZE, WindTable, air_patches, patch_chunks, point_face_rings
from usdcloth.errors import UsdClothError
from usdcloth.kernels import air
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.refine import model_at
from usdcloth.solver import Solver
from usdcloth.warp_runtime import init_warp

DENSITY = 0.15  # [kg/m^2], the schema's fallback
G = 9.81
FPS = 24


def air_stage(tmp_path, *, name="air.usda", up_axis="Y", gravity=True, wind=None, frames=(1, 48),
              meters_per_unit=1.0, eddies=None, columns=6, **cloth):
    """A free 1 m square sheet in the XY plane (normal Z), ``columns`` x ``columns`` quads, no
    damping, ``cloth`` its other cloth: attributes; ``wind`` a vector, or {time: vector}, on a
    PhysicsScene with ClothSceneAPI (zero gravity where ``gravity`` is off), and ``eddies`` its
    other attributes ({"cloth:windTurbulence": 0.3, ...})."""
    path = tmp_path / name
    stage = new_stage(path, up_axis=up_axis, frames=frames, meters_per_unit=meters_per_unit)
    add_grid_cloth(stage, columns=columns, rows=columns, size=1.0 / meters_per_unit, damping=0.0, **cloth)
    physics = UsdPhysics.Scene.Define(stage, "/Physics")
    if not gravity:
        physics.CreateGravityMagnitudeAttr(0.0)
    physics.GetPrim().ApplyAPI("ClothSceneAPI")
    if wind is not None:
        attribute = physics.GetPrim().GetAttribute("cloth:wind")
        for time, value in (wind.items() if isinstance(wind, dict) else [(None, wind)]):
            attribute.Set(Gf.Vec3f(*map(float, value)), *(() if time is None else (time,)))
    for attribute, value in (eddies or {}).items():
        physics.GetPrim().GetAttribute(attribute).Set(value)
    stage.GetRootLayer().Save()
    return path


def trajectory(path, substeps=10, frames=48, **solver_options) -> np.ndarray:
    """Positions [m] at each frame's end, (frames, n, 3)."""
    model = build_model(read_stage(str(path)))
    solver = Solver(model, frame_dt=1.0 / FPS, substeps=substeps, device="cpu", **solver_options)
    out = []
    for _ in range(frames):
        solver.step_frame()
        out.append(solver.positions().astype(np.float64))
    return np.array(out)


def test_each_point_gets_the_other_corners_of_its_faces():
    triangles = np.array([[0, 1, 2], [2, 1, 3], [3, 4, 2]])
    start, others = point_face_rings(triangles, 6)
    assert start.tolist() == [0, 1, 3, 6, 8, 9, 9]  # point 5 in no face
    for point in range(6):
        ring = others[start[point]:start[point + 1]]
        faces = triangles[(triangles == point).any(axis=1)]
        assert len(ring) == len(faces)
        for (a, b), face in zip(ring.tolist(), faces.tolist()):
            k = face.index(point)
            assert (a, b) == (face[(k + 1) % 3], face[(k + 2) % 3])  # the face's winding after the point


def test_patches_keep_to_one_cube_one_cloth_and_one_side_of_a_fold():
    # A 0.2 m strip folded back on itself 1 cm apart (its two sides face apart), and a second cloth
    # lying on its lower side: patches of the fold's two sides and of the two cloths never mix.
    from usdcloth.shapes import quad_grid

    from usdcloth.polygons import triangulate

    points, counts, indices = quad_grid(9, 3, 0.2, 0.02)
    flat = triangulate(counts, indices)
    lower = points.copy()
    upper = points * [1.0, 1.0, 0.0] + [0.0, 0.0, 0.01]
    joined = np.concatenate([lower, upper, lower + [0.0, 0.0, -0.001]])
    triangles = np.concatenate([flat, flat[:, ::-1] + len(points), flat + 2 * len(points)])  # the upper side turned over
    cloth_of = np.repeat([0, 0, 1], len(points))
    patch = air_patches(joined, triangles, cloth_of)
    cells = np.floor((joined - joined.min(axis=0)) / PATCH_SIZE).astype(int)
    facing = np.repeat([0, 1, 0], len(points))  # which way each point's faces face
    for k in np.unique(patch):
        members = patch == k
        assert len(np.unique(cells[members], axis=0)) == 1
        assert len(np.unique(cloth_of[members])) == 1 and len(np.unique(facing[members])) == 1
    assert len(np.unique(patch)) == 3 * len(np.unique(cells[:len(points)], axis=0))  # 0.2 m: 4 cubes a layer


def test_patch_chunks_split_each_patch_into_runs_no_longer_than_the_root_of_the_largest():
    # Patches of 2,500 points (a 5 cm cube of the 1024^2 grid), 1, 37 and 64 points, shuffled.
    counts = [2500, 1, 37, 64]
    patch = np.random.default_rng(3).permutation(np.repeat(np.arange(len(counts)), counts))
    chunks = patch_chunks(patch)
    size = 50  # ceil(sqrt(2500))
    assert sorted(chunks.points.tolist()) == list(range(len(patch)))
    lengths = np.diff(chunks.chunk_start)
    assert lengths.min() >= 1 and lengths.max() <= size
    for p, count in enumerate(counts):
        first, last = chunks.patch_chunk_start[p], chunks.patch_chunk_start[p + 1]
        assert last - first == -(-count // size) <= size
        members = chunks.points[chunks.chunk_start[first]:chunks.chunk_start[last]]
        assert sorted(members.tolist()) == np.flatnonzero(patch == p).tolist()


def test_chunk_and_patch_kernels_give_each_patch_its_summed_normal():
    init_warp()
    rng = np.random.default_rng(5)
    patch = rng.permutation(np.repeat(np.arange(5), [300, 7, 1, 90, 40]))
    area = rng.normal(size=(len(patch), 3)).astype(np.float32)
    chunks = patch_chunks(patch)
    chunk_area = wp.zeros(len(chunks.chunk_start) - 1, dtype=wp.vec3, device="cpu")
    normal = wp.zeros(5, dtype=wp.vec3, device="cpu")
    wp.launch(air.chunk_areas, dim=chunk_area.shape[0], device="cpu",
              inputs=[wp.array(chunks.chunk_start, dtype=int, device="cpu"),
                      wp.array(chunks.points, dtype=int, device="cpu"), wp.array(area, dtype=wp.vec3, device="cpu")],
              outputs=[chunk_area])
    wp.launch(air.patch_normals, dim=5, device="cpu",
              inputs=[wp.array(chunks.patch_chunk_start, dtype=int, device="cpu"), chunk_area], outputs=[normal])
    summed = np.stack([area[patch == p].astype(np.float64).sum(axis=0) for p in range(5)])
    expected = summed / np.linalg.norm(summed, axis=1, keepdims=True)
    assert np.abs(normal.numpy() - expected).max() < 1e-5


@pytest.mark.parametrize("drag", [1.0, 4.0])
def test_a_sheet_falling_flat_follows_the_quadratic_drag_law(tmp_path, drag):
    # dv/dt = g - k v^2, k = rho C / (2 density): v = v_t tanh(g t / v_t), fall = v_t^2 / g ln cosh(g t / v_t),
    # v_t = sqrt(g / k). Z-up, so the sheet falls along its normal.
    positions = trajectory(air_stage(tmp_path, up_axis="Z", drag=drag))
    terminal = np.sqrt(2 * DENSITY * G / (air.AIR_DENSITY * drag))
    t = np.arange(1, 49) / FPS
    fall = terminal ** 2 / G * np.log(np.cosh(G * t / terminal))
    drop = -positions[:, :, 2]
    assert np.ptp(drop, axis=1).max() < 1e-4  # flat: every point falls alike
    np.testing.assert_allclose(drop.mean(axis=1), fall, rtol=1e-3)
    # Settled: the last frame's fall is v_t / fps (to 1e-3; the drag's split about the gravity kick leaves O(dt^2)).
    assert (drop[-1] - drop[-2]).mean() * FPS == pytest.approx(terminal, rel=1e-3)
    assert terminal == pytest.approx(1.566, abs=1e-3) if drag == 1.0 else True


def test_wind_carries_a_sheet_face_on_by_the_closed_form_first_order_in_the_substep(tmp_path):
    # No gravity; wind w along the sheet's normal: the lag s = w - v obeys ds/dt = -k s^2, so
    # s = w / (1 + k w t) and the sheet travels w t - ln(1 + k w t) / k.
    w, drag = 5.0, 1.0
    path = air_stage(tmp_path, gravity=False, wind=(0.0, 0.0, w), drag=drag)
    k = air.AIR_DENSITY * drag / (2 * DENSITY)
    t = np.arange(1, 49) / FPS
    travel = w * t - np.log1p(k * w * t) / k
    errors = {}
    for substeps in (10, 40):
        positions = trajectory(path, substeps)
        assert np.abs(positions[:, :, :2] - positions[:1, :, :2]).max() < 1e-6  # only along the wind, flat
        assert np.ptp(positions[:, :, 2], axis=1).max() < 1e-5
        errors[substeps] = np.abs(positions[:, :, 2].mean(axis=1) - travel).max()
    assert errors[10] < 0.02 * travel[-1]  # 1 cm over 9 m
    assert errors[40] / errors[10] == pytest.approx(0.25, abs=0.03)  # first order: 4x the substeps, 1/4 the error


def test_an_edge_on_wind_neither_drags_nor_lifts(tmp_path):
    # The wind in the sheet's plane: no face is seen along it, and a face edge-on has no lift.
    windy = air_stage(tmp_path, name="windy.usda", gravity=False, wind=(5.0, 0.0, 0.0), drag=3.0, lift=1.0)
    still = air_stage(tmp_path, name="still.usda", gravity=False, drag=3.0, lift=1.0)
    np.testing.assert_array_equal(trajectory(windy, frames=12), trajectory(still, frames=12))


def test_a_sheet_at_45_degrees_to_the_wind_lifts_across_it(tmp_path):
    # The air's pass of one substep from rest in a wind at 45 degrees to the sheet's normal, no
    # gravity: the lift 1/2 rho C_L |w|^2 sin 45 cos 45 a unit of area pushes it across the wind, in
    # the plane of the wind and the normal (+x for a normal tilted from the wind towards +x); the
    # drag 1/2 rho C_D |w|^2 cos 45 (the face seen along the wind) along it.
    w, lift, drag = 4.0, 0.8, 0.5
    wind = w * np.array([-np.sqrt(0.5), 0.0, np.sqrt(0.5)])  # the sheet's normal is +z
    path = air_stage(tmp_path, gravity=False, wind=tuple(wind), frames=(1, 2), drag=drag, lift=lift)
    model = build_model(read_stage(str(path)))
    solver = Solver(model, frame_dt=1.0 / FPS, substeps=1000, device="cpu", use_graph=False)
    solver._drag_in_air(0)  # the air's pass alone, on the sheet at rest
    velocity = solver.state.particle_velocity.numpy().astype(np.float64)
    dt = 1.0 / (FPS * 1000)
    across = np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5)])  # the normal's part across the wind, unit
    expected = dt / DENSITY * 0.5 * air.AIR_DENSITY * w ** 2 * (lift * 0.5 * across + drag * np.sqrt(0.5) * wind / w)
    np.testing.assert_allclose(velocity, np.broadcast_to(expected, velocity.shape), rtol=2e-3, atol=1e-9)


def test_the_drag_never_reverses_the_flow(tmp_path):
    # A gale on a light sheet at one substep a frame: dt w rho |u| A / 2 ~ 10^2, where an explicit step
    # would throw the sheet back upwind. The implicit one leaves it between rest and the wind.
    w = 100.0
    path = air_stage(tmp_path, gravity=False, wind=(0.0, 0.0, w), drag=2.0, density=0.01)
    positions = trajectory(path, substeps=1, frames=3)
    speeds = np.diff(np.concatenate([np.zeros((1,) + positions.shape[1:]), positions]), axis=0)[:, :, 2] * FPS
    assert (speeds > 0).all() and (speeds < w).all()
    assert (np.diff(speeds.mean(axis=1)) > 0).all()  # gaining on the wind, never past it


@wp.kernel
def _through_air_once(relative: wp.vec3, lift: wp.vec3, out: wp.array(dtype=wp.vec3)):
    out[0] = air.through_air(relative, 0.0, lift, 0.0, 1.0e6, 2.0, 0.01)


def test_the_lift_only_turns_the_flow():
    # kernels.air.through_air alone, a lift far past what one substep can take: the flow through
    # the cloth keeps its speed, turned, where an explicit push would speed it up.
    init_warp()
    one_point = _through_air_once
    out = wp.zeros(1, dtype=wp.vec3, device="cpu")
    relative = np.array([3.0, 0.0, 4.0])
    wp.launch(one_point, dim=1, inputs=[wp.vec3(*relative), wp.vec3(1.0, 0.0, 0.0)], outputs=[out], device="cpu")
    after = out.numpy()[0]
    assert np.linalg.norm(after) == pytest.approx(5.0, rel=1e-6)
    assert after[0] < -4.9  # turned almost onto -x, the lift's way


def test_time_sampled_wind_is_read_at_every_substep_boundary(tmp_path):
    # cm stage: 1000 cm/s from frame 11 on, from still air at frame 1, linear between.
    path = air_stage(tmp_path, meters_per_unit=0.01, wind={1: (0, 0, 0), 11: (1000.0, 0, 0)}, frames=(1, 24),
                     drag=1.0)
    scene = read_stage(str(path))
    substeps = scene.settings.pose_substeps
    assert not scene.warnings  # an animated cloth:wind is meant to animate
    assert scene.wind.shape == (23 * substeps + 1, 3)
    boundary = np.arange(23 * substeps + 1)
    np.testing.assert_allclose(scene.wind[:, 0], np.minimum(boundary / (10 * substeps), 1.0) * 10.0, atol=1e-5)
    wp = init_warp()
    table = WindTable(wp, scene.wind, substeps, "cpu")
    table.upload(5)
    np.testing.assert_allclose(table.values.numpy(), scene.wind[5 * substeps:6 * substeps], atol=1e-6)
    # A finer solver's model subsamples the winds as it does the poses.
    model = build_model(scene)
    assert model.has_moving_poses
    np.testing.assert_array_equal(model_at(model, substeps).wind, model.wind)


def test_stage_units_give_the_same_motion(tmp_path):
    metres = trajectory(air_stage(tmp_path, name="m.usda", gravity=False, wind=(0.0, 0.0, 3.0), drag=1.0),
                        frames=12)
    centimetres = trajectory(air_stage(tmp_path, name="cm.usda", meters_per_unit=0.01, gravity=False,
                                       wind=(0.0, 0.0, 300.0), drag=1.0), frames=12)
    np.testing.assert_allclose(centimetres, metres, atol=1e-6)


def test_one_block_and_a_launch_a_colour_move_the_same(tmp_path):
    # Free cloth carries its coarse levels down from where each pass began, which the air moved
    # away from the prediction.
    path = air_stage(tmp_path, up_axis="Z", wind=(2.0, 0.0, 1.0), drag=1.0, lift=0.1)
    np.testing.assert_array_equal(trajectory(path, frames=6, one_block=True),
                                  trajectory(path, frames=6, one_block=False))


def test_jacobi_falls_at_the_same_terminal_speed(tmp_path):
    positions = trajectory(air_stage(tmp_path, up_axis="Z", drag=1.0), method="jacobi")
    terminal = np.sqrt(2 * DENSITY * G / air.AIR_DENSITY)
    assert (positions[-2, :, 2] - positions[-1, :, 2]).mean() * FPS == pytest.approx(terminal, rel=1e-3)


def test_wind_without_drag_moves_nothing_and_costs_nothing(tmp_path):
    windy = air_stage(tmp_path, name="windy.usda", wind=(4.0, 0.0, 0.0))
    still = air_stage(tmp_path, name="still.usda")
    scene = read_stage(str(windy))
    assert scene.warnings == ["/Physics: cloth:wind blows, but no cloth has cloth:drag or cloth:lift, so it moves "
                              "nothing; set cloth:drag (about 1 for a sheet) on the cloth that should catch it"]
    model = build_model(scene)
    assert not model.has_air
    solver = Solver(model, frame_dt=1.0 / FPS, device="cpu")
    assert air not in solver.kernel_modules()
    np.testing.assert_array_equal(trajectory(windy, frames=6), trajectory(still, frames=6))


@pytest.mark.parametrize("attribute, value, message", [
    ("cloth:drag", -1.0, "must be >= 0, got -1"),
    ("cloth:lift", float("nan"), "must be finite"),
])
def test_a_bad_drag_is_named(tmp_path, attribute, value, message):
    path = air_stage(tmp_path)
    stage = Usd.Stage.Open(str(path))
    stage.GetPrimAtPath("/Cloth").GetAttribute(attribute).Set(value)
    stage.GetRootLayer().Save()
    with pytest.raises(UsdClothError, match=f"<Cloth>.{attribute}: {message}".replace("<", "</")):
        read_stage(str(path))


def test_a_wind_that_is_not_finite_is_named_with_its_time(tmp_path, run_cli):
    path = air_stage(tmp_path, wind={1: (0, 0, 0), 5: (float("inf"), 0, 0)}, drag=1.0)
    code, out, err = run_cli("simulate", str(path), "-o", str(tmp_path / "out.usd"))
    assert code != 0 and not (tmp_path / "out.usd").exists()
    assert len(err.strip().splitlines()) == 1
    assert "/Physics" in err and "cloth:wind" in err and "must be finite" in err and "at time 5" in err


def test_inspect_names_the_wind_and_each_cloths_drag(tmp_path, run_cli):
    still = air_stage(tmp_path, name="still.usda", drag=1.0, lift=0.05)
    code, out, _ = run_cli("inspect", still)
    assert code == 0 and "; in the air: drag 1, lift 0.05" in out and "; wind" not in out
    assert ("; the air's 4 launches a substep before the prediction (area vectors, chunks' sums, patch normals, "
            "drag and lift)") in out
    steady = air_stage(tmp_path, name="steady.usda", meters_per_unit=0.01, wind=(300.0, 0.0, -400.0), drag=1.0)
    code, out, _ = run_cli("inspect", steady)
    assert code == 0 and "m/s^2; wind (3, 0, -4) m/s\n" in out
    gusts = air_stage(tmp_path, name="gusts.usda", wind={1: (0, 0, 0), 12: (0, 6, 8)}, drag=1.0)
    code, out, _ = run_cli("inspect", gusts)
    assert code == 0 and "; wind time-sampled, 0 to 10 m/s\n" in out


def test_the_report_takes_the_float32_solver_as_its_reference_in_air(tmp_path):
    from usdcloth.reference import ReferenceSolver

    model = build_model(read_stage(str(air_stage(tmp_path, drag=1.0))))
    assert not ReferenceSolver.mirrors(model)  # the float64 mirror has no air
    with pytest.raises(UsdClothError, match="no colliders, attachments, self-collision or air drag"):
        ReferenceSolver(model, frame_dt=1.0 / FPS, substeps=10)


# --- The wind's eddies (cloth:windTurbulence, cloth:windEddySize, cloth:windSeed) ---------------

@wp.kernel
def sample_air(points: wp.array(dtype=wp.vec3), wind: wp.vec3, ridden: wp.vec3, intensity: float,
               inverse_eddy_size: float, seed: int, out: wp.array(dtype=wp.vec3)):
    tid = wp.tid()
    out[tid] = air.turbulent_wind(wind, points[tid], ridden, intensity, inverse_eddy_size, seed)


def air_at(points, wind, *, intensity=0.3, eddy_size=0.5, seed=0, ridden=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The air's velocity [m/s] at ``points`` (n, 3) [m] (``kernels.air.turbulent_wind``), float64."""
    init_warp()
    out = wp.zeros(len(points), dtype=wp.vec3, device="cpu")
    wp.launch(sample_air, dim=len(points), device="cpu",
              inputs=[wp.array(np.asarray(points, dtype=np.float32), dtype=wp.vec3, device="cpu"),
                      wp.vec3(*wind), wp.vec3(*ridden), intensity, 1.0 / eddy_size, seed], outputs=[out])
    return out.numpy().astype(np.float64)


@pytest.mark.parametrize("seed", [0, 7])
def test_eddies_have_the_asked_rms_on_each_axis_no_mean_and_no_divergence(seed):
    wind, intensity = np.array([0.0, 0.0, 5.0]), 0.2
    rng = np.random.default_rng(seed)
    points = rng.uniform(-10.0, 10.0, size=(200_000, 3))  # 40 eddies of 0.5 m each way
    fluctuation = air_at(points, wind, intensity=intensity, seed=seed) - wind
    rms = np.sqrt((fluctuation ** 2).mean(axis=0)) / (intensity * 5.0)
    assert np.all(np.abs(rms - 1.0) < 0.02), rms
    assert np.all(np.abs(fluctuation.mean(axis=0)) < 0.02 * intensity * 5.0)
    # Central differences over 1 mm near the origin: the divergence is small beside each term.
    near = rng.uniform(-0.5, 0.5, size=(2000, 3))
    h = 1e-3
    terms = np.stack([(air_at(near + h * axis, wind, seed=seed) - air_at(near - h * axis, wind, seed=seed))[:, k]
                      / (2 * h) for k, axis in enumerate(np.eye(3))], axis=1)
    divergence = terms.sum(axis=1)
    assert np.sqrt((divergence ** 2).mean()) < 0.02 * np.sqrt((terms ** 2).mean())


def test_the_eddies_ride_with_the_wind_and_scale_with_their_size():
    from usdcloth.scene import Turbulence

    wp_ = init_warp()
    dt, substeps = 1.0 / 240.0, 10
    steady = WindTable(wp_, np.array([[3.0, 0.0, 4.0]]), substeps, "cpu", dt, Turbulence(0.25, 0.5, 0))
    assert steady.animated
    steady.upload(2)
    np.testing.assert_allclose(steady.eddies.numpy(), np.arange(20, 30)[:, None] * dt * np.array([3.0, 0.0, 4.0]) / 0.5,
                               rtol=1e-6)
    # A wind rising linearly from still air over 20 substeps, then steady: the trapezoid rule is exact.
    ramp = np.minimum(np.arange(21), 20)[:, None] * np.array([[0.0, 0.0, 0.3]])
    rising = WindTable(wp_, ramp, substeps, "cpu", dt, Turbulence(0.1, 2.0, 0))
    times = np.arange(40) * dt
    ridden = np.where(times <= 20 * dt, 0.3 / dt * times ** 2 / 2, 0.3 * 400 * dt / 2 + 6.0 * (times - 20 * dt))
    np.testing.assert_allclose(rising.ridden(np.arange(40))[:, 2], ridden / 2.0, rtol=1e-9, atol=1e-12)
    # Frozen eddies carried a distance X with the wind, and eddies twice the size over twice the distance.
    points = np.random.default_rng(1).uniform(-1.0, 1.0, size=(500, 3))
    carried = np.array([0.6, -0.2, 1.1])
    np.testing.assert_allclose(air_at(points + carried, (0, 0, 5.0), ridden=carried / 0.5),
                               air_at(points, (0, 0, 5.0)), atol=2e-5)
    np.testing.assert_allclose(air_at(2 * points, (0, 0, 5.0), eddy_size=1.0), air_at(points, (0, 0, 5.0)),
                               atol=1e-5)


def test_the_drag_takes_the_wind_with_its_eddies_at_each_point(tmp_path):
    # One substep's drag on a flat sheet at rest, without gravity: each point's velocity becomes
    # V q |V_z| / (1 + q |V_z|), V the air at the point, q its drag per speed, which the
    # uniform wind's change W q W_z / (1 + q W_z) gives.
    wind = np.array([1.0, 0.0, 3.0])
    eddies = {"cloth:windTurbulence": 0.4, "cloth:windEddySize": 0.2, "cloth:windSeed": 3}
    changes = {}
    for name, extra in (("uniform", {}), ("eddies", eddies)):
        model = build_model(read_stage(str(air_stage(tmp_path, name=f"{name}.usda", up_axis="Z", gravity=False,
                                                     wind=tuple(wind), eddies=extra, columns=16, drag=1.0))))
        solver = Solver(model, frame_dt=1.0 / FPS, substeps=10, device="cpu")
        assert np.all(solver.state.particle_velocity.numpy() == 0.0)
        solver._drag_in_air(0)
        changes[name] = solver.state.particle_velocity.numpy().astype(np.float64)
        positions = model.particle_position
    share = changes["uniform"][:, 2] / wind[2]
    q = share / (wind[2] * (1.0 - share))
    np.testing.assert_allclose(changes["uniform"], share[:, None] * wind, rtol=1e-5)
    air_velocity = air_at(positions, wind, intensity=0.4, eddy_size=0.2, seed=3)
    across = q * np.abs(air_velocity[:, 2])
    expected = air_velocity * (across / (1.0 + across))[:, None]
    assert np.abs(air_velocity - wind).max() > 0.5  # the eddies differ from point to point
    np.testing.assert_allclose(changes["eddies"], expected, rtol=2e-4, atol=1e-6)


def test_no_turbulence_is_the_uniform_wind_bit_for_bit_and_a_seed_repeats(tmp_path):
    plain = trajectory(air_stage(tmp_path, name="plain.usda", wind=(0.0, 0.0, 3.0), drag=1.0), frames=6)
    off = trajectory(air_stage(tmp_path, name="off.usda", wind=(0.0, 0.0, 3.0), drag=1.0,
                               eddies={"cloth:windTurbulence": 0.0, "cloth:windEddySize": 0.3,
                                       "cloth:windSeed": 5}), frames=6)
    np.testing.assert_array_equal(off, plain)
    gusty = {"cloth:windTurbulence": 0.3, "cloth:windEddySize": 0.3}
    first = trajectory(air_stage(tmp_path, name="a.usda", wind=(0.0, 0.0, 3.0), drag=1.0, eddies=gusty), frames=6)
    again = trajectory(air_stage(tmp_path, name="b.usda", wind=(0.0, 0.0, 3.0), drag=1.0, eddies=gusty), frames=6)
    other = trajectory(air_stage(tmp_path, name="c.usda", wind=(0.0, 0.0, 3.0), drag=1.0,
                                 eddies={**gusty, "cloth:windSeed": 1}), frames=6)
    np.testing.assert_array_equal(again, first)
    assert np.abs(other - first).max() > 1e-3 and np.abs(first - plain).max() > 1e-3


def test_eddy_size_is_in_stage_units_and_negative_means_a_metre(tmp_path):
    gusty = {"cloth:windTurbulence": 0.3}
    metres = trajectory(air_stage(tmp_path, name="m.usda", gravity=False, wind=(0.0, 0.0, 3.0), drag=1.0,
                                  eddies={**gusty, "cloth:windEddySize": 0.5}), frames=6)
    centimetres = trajectory(air_stage(tmp_path, name="cm.usda", meters_per_unit=0.01, gravity=False,
                                       wind=(0.0, 0.0, 300.0), drag=1.0,
                                       eddies={**gusty, "cloth:windEddySize": 50.0}), frames=6)
    # The noise turns the last bits of 1 / L (50 x 0.01 against 0.5) and of the converted points
    # into a few um of motion.
    np.testing.assert_allclose(centimetres, metres, atol=2e-5)
    fallback = read_stage(str(air_stage(tmp_path, name="f.usda", wind=(0.0, 0.0, 3.0), drag=1.0, eddies=gusty)))
    assert fallback.turbulence.eddy_size == 1.0 and fallback.turbulence.intensity == pytest.approx(0.3)


@pytest.mark.parametrize("attribute, value, message", [
    ("cloth:windTurbulence", -0.1, "must be >= 0, got -0.1"),
    ("cloth:windTurbulence", float("nan"), "must be finite"),
    ("cloth:windEddySize", 0.0, "must not be 0"),
])
def test_bad_eddies_are_named(tmp_path, run_cli, attribute, value, message):
    path = air_stage(tmp_path, wind=(0.0, 0.0, 3.0), drag=1.0, eddies={attribute: value})
    code, _, err = run_cli("simulate", str(path), "-o", str(tmp_path / "out.usd"))
    assert code != 0 and not (tmp_path / "out.usd").exists()
    assert len(err.strip().splitlines()) == 1
    assert f"</Physics>.{attribute}: {message}" in err


def test_eddies_without_wind_warn_and_inspect_names_them(tmp_path, run_cli):
    still = read_stage(str(air_stage(tmp_path, name="still.usda", drag=1.0, eddies={"cloth:windTurbulence": 0.2})))
    assert any("cloth:windTurbulence" in w and "no wind blows" in w for w in still.warnings)
    path = air_stage(tmp_path, name="gusty.usda", wind=(0.0, 0.0, 3.0), drag=1.0,
                     eddies={"cloth:windTurbulence": 0.2, "cloth:windEddySize": 0.4, "cloth:windSeed": 2})
    code, out, _ = run_cli("inspect", path)
    assert code == 0 and "; wind (0, 0, 3) m/s, turbulence 0.2 (eddies 0.4 m, seed 2)\n" in out
