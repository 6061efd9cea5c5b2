"""The XPBD solver against closed-form results, on the CPU."""

import numpy as np
import pytest

from usdcloth.model import particle_model
from usdcloth.scene import Collider, ColliderShape
from usdcloth.solver import Solver

G = np.array([0.0, -9.81, 0.0])
FLOAT32_EPS = np.finfo(np.float32).eps


def run(model, frames, **solver_options):
    options = dict(frame_dt=1 / 24, substeps=10, iterations=1, device="cpu")
    options.update(solver_options)
    solver = Solver(model, **options)
    for _ in range(frames):
        solver.step_frame()
    return solver


def test_free_fall_is_exact_to_float32_round_off():
    x0 = np.array([[0.0, 2.0, 0.0], [1.0, -3.0, 0.5]])
    v0 = np.array([[1.0, 4.0, 0.0], [0.0, 0.0, -2.0]])
    model = particle_model(x0, masses=[1.0, 0.2], velocities=v0, gravity=G)
    frames, substeps = 24, 10
    solver = run(model, frames, substeps=substeps)
    t = frames / 24
    expected = x0 + v0 * t + 0.5 * G * t * t
    # Round-off grows with the step count: one float32 rounding of |x| per substep.
    tolerance = frames * substeps * FLOAT32_EPS * np.abs(expected).max() * 4
    np.testing.assert_allclose(solver.positions(), expected, atol=tolerance)
    np.testing.assert_allclose(solver.velocities(), v0 + G * t, atol=1e-4)


def test_stiff_distance_constraint_reaches_rest_length_in_one_substep():
    # Two free particles 1 m apart with rest length 0.6 m, no gravity: one
    # Gauss-Seidel pass of a compliance-0 constraint lands exactly on the rest length.
    model = particle_model([[0, 0, 0], [1, 0, 0]], masses=[1.0, 3.0], constraints=[[0, 1]], rest_lengths=[0.6],
                           gravity=(0, 0, 0))
    solver = run(model, 1, substeps=1)
    x = solver.positions()
    assert np.linalg.norm(x[1] - x[0]) == pytest.approx(0.6, abs=1e-6)
    # Corrections are weighted by inverse mass: the centre of mass does not move.
    centre = (1.0 * x[0] + 3.0 * x[1]) / 4.0
    np.testing.assert_allclose(centre, [0.75, 0, 0], atol=1e-6)


@pytest.mark.parametrize("method", ["gaussSeidel", "jacobi"])
def test_hanging_mass_settles_at_xpbd_stretch_alpha_m_g(method):
    # Pinned point above a mass m on a compliant constraint: the steady state stretch is alpha m g.
    mass, compliance, length = 0.5, 2e-3, 1.0
    model = particle_model([[0, 0, 0], [0, -length, 0]], masses=[0.0, mass], constraints=[[0, 1]],
                           compliance=compliance, gravity=G, damping=2.0)
    solver = run(model, 240, method=method)
    stretch = -solver.positions()[1, 1] - length
    assert stretch == pytest.approx(compliance * mass * 9.81, rel=1e-3)


def test_pinned_points_never_move():
    positions = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]], dtype=float)
    model = particle_model(positions, masses=[0.0, 0.1, 0.1, 0.0], constraints=[[0, 1], [1, 2], [2, 3]],
                           gravity=G)
    solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu")
    for _ in range(48):
        solver.step_frame()
        x = solver.positions()
        assert (x[[0, 3]] == positions[[0, 3]].astype(np.float32)).all()
    assert x[1, 1] < -0.01  # the free points sag


def test_pendulum_released_horizontal_reaches_the_bottom_after_a_quarter_period():
    # Large-amplitude pendulum: T/4 = K(sin(45 deg)) sqrt(L / g) = 1.85407 sqrt(L / g) from 90 degrees.
    length = 1.0
    model = particle_model([[0, 0, 0], [length, 0, 0]], masses=[0.0, 1.0], constraints=[[0, 1]], gravity=G)
    solver = Solver(model, frame_dt=1 / 240, substeps=4, device="cpu")
    frame = 0
    while solver.positions()[1, 0] > 0.0 and frame < 480:
        solver.step_frame()
        frame += 1
        assert np.linalg.norm(solver.positions()[1]) == pytest.approx(length, abs=1e-4)
    assert frame / 240 == pytest.approx(1.85407 * np.sqrt(length / 9.81), abs=2 / 240)


def sphere(radius=0.5, centre=(0, 0, 0), thickness=0.0, friction=0.0):
    return Collider("/Ball", ColliderShape.SPHERE, np.eye(3), np.array(centre, float),
                    np.array([radius, 0, 0]), thickness, friction)


@pytest.mark.parametrize("collider, start, surface_distance", [
    (sphere(0.5), [0.1, 0.6, 0.0], lambda x: np.linalg.norm(x) - 0.5),
    (Collider("/Box", ColliderShape.BOX, np.eye(3), np.zeros(3), np.array([0.5, 0.2, 0.5]), 0.0, 0.0),
     [0.1, 0.25, 0.0], lambda x: x[1] - 0.2),
    (Collider("/Ground", ColliderShape.PLANE, np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]]), np.zeros(3),
              np.zeros(3), 0.01, 0.0), [0.3, 0.05, 0.2], lambda x: x[1]),
    (Collider("/Rod", ColliderShape.CAPSULE, np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0.0]]), np.zeros(3),
              np.array([0.1, 0.5, 0]), 0.0, 0.0), [0.2, 0.3, 0.0], lambda x: np.hypot(x[1], x[2]) - 0.1),
    (Collider("/Post", ColliderShape.CYLINDER, np.eye(3), np.zeros(3), np.array([0.3, 1.0, 0]), 0.0, 0.0),
     [0.0, 0.0, 1.2], lambda x: x[2] - 1.0),
    # A frustum's top disc (r_b 0.4, r_t 0.2, half height 0.5), and a tapered capsule's top sphere (r_t 0.1 at z 0.5).
    (Collider("/Frustum", ColliderShape.FRUSTUM, np.eye(3), np.zeros(3), np.array([0.4, 0.2, 0.5]), 0.0, 0.0),
     [0.05, 0.0, 0.7], lambda x: x[2] - 0.5),
    (Collider("/Limb", ColliderShape.TAPERED_CAPSULE, np.eye(3), np.zeros(3), np.array([0.3, 0.1, 0.5]), 0.0, 0.0),
     [0.0, 0.0, 0.8], lambda x: np.linalg.norm(x - [0.0, 0.0, 0.5]) - 0.1),
])
def test_falling_point_rests_on_each_shape_at_its_thickness(collider, start, surface_distance):
    cloth_thickness = 0.02
    along_z = collider.path in ("/Post", "/Frustum", "/Limb")
    model = particle_model([start], masses=[1.0], gravity=(0, 0, -9.81) if along_z else (0, -9.81, 0),
                           thickness=cloth_thickness, colliders=[collider])
    solver = run(model, 24)
    x = solver.positions()[0].astype(float)
    assert surface_distance(x) == pytest.approx(cloth_thickness + collider.thickness, abs=2e-4)


def test_point_starting_inside_a_sphere_is_pushed_out():
    model = particle_model([[0.0, 0.1, 0.0]], masses=[1.0], gravity=(0, 0, 0), thickness=0.01,
                           colliders=[sphere(0.5)])
    x = run(model, 1).positions()[0]
    assert np.linalg.norm(x) == pytest.approx(0.51, abs=1e-5)


def test_thin_box_is_not_crossed_to_its_far_side():
    # A fast point hits a 2 cm slab from above and must stay on top of it.
    slab = Collider("/Slab", ColliderShape.BOX, np.eye(3), np.zeros(3), np.array([1.0, 0.01, 1.0]), 0.0, 0.5)
    model = particle_model([[0.0, 0.1, 0.0]], masses=[1.0], velocities=[[0.0, -30.0, 0.0]], gravity=G,
                           thickness=0.0, colliders=[slab])
    x = run(model, 2).positions()[0]
    assert x[1] == pytest.approx(0.01, abs=1e-5)


def test_friction_stops_a_slide_at_the_coulomb_distance():
    # A point sliding at v0 on a plane with friction mu decelerates at mu g: it stops after v0^2 / (2 mu g).
    mu, v0 = 0.5, 2.0
    ground = Collider("/Ground", ColliderShape.PLANE, np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]]),
                      np.zeros(3), np.zeros(3), 0.0, mu)
    model = particle_model([[0.0, 0.0, 0.0]], masses=[1.0], velocities=[[v0, 0.0, 0.0]], gravity=G,
                           thickness=0.0, friction=mu, colliders=[ground])
    x = run(model, 24, substeps=40).positions()[0]
    assert x[0] == pytest.approx(v0 ** 2 / (2 * mu * 9.81), rel=0.03)


@pytest.mark.parametrize("shape, dims", [(1, (0.3, 0.0, 0.0)), (2, (0.2, 0.5, 0.05)), (3, (0.1, 0.4, 0.0)),
                                          (4, (0.25, 0.1, 0.0)), (6, (0.3, 0.1, 0.2)), (7, (0.1, 0.3, 0.25))])
def test_a_point_clear_of_a_colliders_bounding_sphere_is_one_it_would_not_push(shape, dims):
    # collide_analytic skips a collider's distances where clear_of_collider holds: sound only if
    # contact_push_local would leave such a point alone. 200k random starts and moves around each
    # shape, many just past the bound (where float32's rounding could tell).
    import warp as wp

    from usdcloth.kernels import collide
    from usdcloth.warp_runtime import init_warp

    init_warp()

    @wp.kernel
    def check(p: wp.array(dtype=wp.vec3), p_previous: wp.array(dtype=wp.vec3), shape: int, dims: wp.vec3,
              margin: float, clear: wp.array(dtype=int), moved: wp.array(dtype=float)):
        tid = wp.tid()
        if collide.clear_of_collider(shape, dims, p[tid], p_previous[tid], margin):
            clear[tid] = 1
        pushed, previous_push, n, depth = collide.contact_push_local(p[tid], p_previous[tid], shape, dims, margin)
        moved[tid] = wp.length(pushed - p[tid]) + wp.length(previous_push) + wp.max(depth, 0.0)

    rng = np.random.default_rng(3)
    count = 200_000
    radius = {1: 0.3, 2: float(np.linalg.norm(dims)), 3: 0.5, 4: float(np.hypot(0.25, 0.1)),
              6: float(np.hypot(0.3, 0.2)), 7: 0.25 + 0.3}[shape]
    margin = 0.01
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    move = rng.normal(size=(count, 3)) * rng.choice([1e-4, 1e-2, 0.3], size=(count, 1))
    start = direction * (radius + margin + np.linalg.norm(move, axis=1)[:, None]) * rng.uniform(0.98, 1.05, (count, 1))
    as_vec3 = lambda a: wp.array(a.astype(np.float32), dtype=wp.vec3, device="cpu")
    clear = wp.zeros(count, dtype=int, device="cpu")
    moved = wp.zeros(count, dtype=float, device="cpu")
    wp.launch(check, dim=count, inputs=[as_vec3(start + move), as_vec3(start), shape, wp.vec3(*dims), margin],
              outputs=[clear, moved], device="cpu")
    clear, moved = clear.numpy().astype(bool), moved.numpy()
    assert 0.2 * count < clear.sum() < 0.8 * count  # both sides of the bound are exercised
    assert (moved[clear] == 0.0).all()
    assert (moved[~clear] > 0.0).any()  # and the test can see a push


@pytest.mark.parametrize("shape, dims", [
    (ColliderShape.FRUSTUM, (0.4, 0.1, 0.5)),  # narrowing upwards
    (ColliderShape.FRUSTUM, (0.1, 0.4, 0.3)),  # widening
    (ColliderShape.FRUSTUM, (0.5, 0.0, 0.6)),  # a Cone
    (ColliderShape.TAPERED_CAPSULE, (0.4, 0.15, 0.5)),
    (ColliderShape.TAPERED_CAPSULE, (0.1, 0.3, 0.2)),
    (ColliderShape.TAPERED_CAPSULE, (0.6, 0.1, 0.2)),  # the bottom sphere holds the top one
], ids=["frustum-narrowing", "frustum-widening", "cone", "tapered-capsule", "tapered-capsule-widening",
        "one-sphere-holds-the-other"])
def test_the_two_radii_shapes_distances_and_normals_match_their_profile(shape, dims):
    # collide.collider_signed_distance of 3000 points in and around the shape against the nearest
    # point of its densely sampled outline (conftest.revolved_signed_distance, worked out apart
    # from the kernels), to the sampling's 2e-4 m; and the normal is a unit vector that carries
    # each point to the surface: p - d n lies on it.
    import warp as wp
    from conftest import revolved_signed_distance

    from usdcloth.kernels import collide
    from usdcloth.warp_runtime import init_warp

    init_warp()

    @wp.kernel
    def distances(shape: int, dims: wp.vec3, p: wp.array(dtype=wp.vec3), d: wp.array(dtype=float),
                  n: wp.array(dtype=wp.vec3)):
        tid = wp.tid()
        distance, normal = collide.collider_signed_distance(shape, p[tid], dims)
        d[tid] = distance
        n[tid] = normal

    rng = np.random.default_rng(7)
    across, along = max(dims[0], dims[1]) + 0.15, dims[2] + max(dims[0], dims[1]) + 0.15  # the box about it
    points = rng.uniform(-1.0, 1.0, size=(3000, 3)) * [across, across, along]
    d, n = wp.zeros(len(points), dtype=float, device="cpu"), wp.zeros(len(points), dtype=wp.vec3, device="cpu")
    wp.launch(distances, dim=len(points), inputs=[int(shape), wp.vec3(*dims),
                                                  wp.array(points.astype(np.float32), dtype=wp.vec3, device="cpu")],
              outputs=[d, n], device="cpu")
    d, n = d.numpy().astype(float), n.numpy().astype(float)
    expected = revolved_signed_distance(shape, dims, points)
    assert (expected < 0).sum() > 100 and (expected > 0).sum() > 100  # inside and out
    np.testing.assert_allclose(d, expected, atol=2e-4)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(revolved_signed_distance(shape, dims, points - d[:, None] * n), 0.0, atol=2e-4)


def test_a_scene_without_colliders_compiles_no_collision_kernels():
    from usdcloth.kernels import collide, constraints, integrate, jacobi

    plain = Solver(particle_model([[0, 0, 0], [1, 0, 0]], masses=[1, 1], constraints=[[0, 1]]), frame_dt=0.04,
                   device="cpu")
    assert plain.kernel_modules() == [integrate, constraints]
    falling = Solver(particle_model([[0, 0, 0]], masses=[1]), frame_dt=0.04, device="cpu")
    assert falling.kernel_modules() == [integrate]
    both = Solver(particle_model([[0, 0, 0], [1, 0, 0]], masses=[1, 1], constraints=[[0, 1]],
                                 colliders=[sphere()]), frame_dt=0.04, method="jacobi", device="cpu")
    assert both.kernel_modules() == [integrate, jacobi, collide]


@pytest.mark.parametrize("method, iterations", [("gaussSeidel", 10), ("jacobi", 40)])
def test_hanging_chain_settles_at_its_compliant_sag(method, iterations):
    # Link k carries the weight of the (5 - k) masses below it: total sag = alpha m g (5 + 4 + 3 + 2 + 1).
    compliance, mass = 1e-3, 0.1
    positions = np.stack([np.zeros(6), -0.1 * np.arange(6), np.zeros(6)], axis=1)
    model = particle_model(positions, masses=[0.0] + [mass] * 5, constraints=[[i, i + 1] for i in range(5)],
                           compliance=compliance, gravity=G, damping=5.0)
    bottom = run(model, 96, method=method, iterations=iterations).positions()[5, 1]
    assert -bottom - 0.5 == pytest.approx(compliance * mass * 9.81 * 15, rel=0.01)


def test_long_range_attachments_hold_a_soft_chain_to_its_path_length():
    # A very compliant chain would sag far; stiff unilateral attachments from its points
    # to the pin keep each within its rest path length of the pin.
    from usdcloth.model import LONG_RANGE

    positions = np.stack([np.zeros(5), -0.1 * np.arange(5), np.zeros(5)], axis=1)
    chain = [[i, i + 1] for i in range(4)]
    free = run(particle_model(positions, masses=[0.0] + [0.1] * 4, constraints=chain, compliance=1.0, gravity=G,
                              damping=5.0), 48).positions()
    assert -free[4, 1] > 0.6  # sags 50% without them
    path_length = 0.1 * np.arange(5)
    model = particle_model(positions, masses=[0.0] + [0.1] * 4, constraints=chain + [[k, 0] for k in range(2, 5)],
                           rest_lengths=np.concatenate([np.full(4, 0.1), path_length[2:]]), gravity=G, damping=5.0)
    tied = model.constraint_points[:, 1] == 0
    model.constraint_kind[tied] = LONG_RANGE
    model.constraint_compliance[~tied] = 1.0  # the chain as soft as before, the attachments stiff
    x = run(model, 48).positions()
    np.testing.assert_allclose(np.linalg.norm(x[2:] - positions[0], axis=1), path_length[2:], rtol=1e-5)


@pytest.mark.parametrize("method", ["gaussSeidel", "jacobi"])
def test_a_captured_frame_graph_replays_the_eager_frame_bit_for_bit(method):
    # The frame graph (CUDA graph on a GPU, Warp's CPU graph here) runs the same launches.
    positions = np.stack([np.linspace(0, 1, 6), np.zeros(6), np.zeros(6)], axis=1)
    pairs = [[i, i + 1] for i in range(5)]
    results = []
    for use_graph in (False, True):
        model = particle_model(positions, masses=[0.0] + [0.1] * 5, constraints=pairs, gravity=G,
                               colliders=[sphere(0.3, centre=(0.5, -0.5, 0.0))])
        solver = run(model, 12, method=method, use_graph=use_graph, iterations=2)
        assert (solver._graph is not None) == use_graph
        results.append(solver.positions())
    assert np.array_equal(results[0], results[1])


def test_prepare_captures_the_frame_graph_and_the_frames_only_replay_it(monkeypatch):
    # Capturing records ~0.5 ms a launch on the CPU: setup, so simulate's ms/frame is the
    # frames' own. prepare() captures without stepping; every frame after replays that graph.
    import warp as wp

    model = particle_model([[0, 0, 0], [1, 0, 0]], masses=[0.0, 1.0], constraints=[[0, 1]], gravity=G)
    eager = Solver(model, frame_dt=1 / 24, substeps=4, device="cpu", use_graph=False)
    solver = Solver(model, frame_dt=1 / 24, substeps=4, device="cpu")
    solver.prepare()
    graph = solver._graph
    assert graph is not None
    assert np.array_equal(solver.positions(), model.particle_position.astype(np.float32))  # nothing ran
    monkeypatch.setattr(wp, "ScopedCapture", None)  # a second capture would fail here
    for _ in range(3):  # a pendulum released horizontal: every frame moves it
        solver.step_frame()
        eager.step_frame()
        assert np.array_equal(solver.positions(), eager.positions())
    assert solver._graph is graph and solver.positions()[1, 1] < -0.05  # g t^2 / 2 = 0.077 m by 0.125 s


def test_a_long_range_attachment_holds_when_stretched_and_lets_go_when_slack():
    from usdcloth.model import LONG_RANGE

    for start, expected in ((1.5, 1.0), (0.5, 0.5)):  # stretched: pulled to 1 m; slack: left alone
        model = particle_model([[0, 0, 0], [start, 0, 0]], masses=[1.0, 1.0], constraints=[[0, 1]],
                               rest_lengths=[1.0], gravity=(0, 0, 0))
        model.constraint_kind[:] = LONG_RANGE
        x = run(model, 1, substeps=1).positions()
        assert np.linalg.norm(x[1] - x[0]) == pytest.approx(expected, abs=1e-6)


def test_constraint_runs_split_colours_by_compliance_and_kind_and_number_lambdas_and_lengths():
    from usdcloth.launch_plan import ConstraintRun, constraint_runs

    offsets = np.array([0, 3, 3, 7, 9])  # colours of 3, 0, 4 and 2 constraints
    compliance = np.array([0.0, 0.0, 0.0, 1e-3, 1e-3, 0.0, 2e-3, 0.0, 0.0])
    anchored = np.array([False] * 7 + [True] * 2)  # the last colour: attachments to anchors
    runs, lambda_count, stored = constraint_runs(offsets, compliance, anchored)
    assert runs == [ConstraintRun(0, 3, 0.0, -1, 0), ConstraintRun(3, 2, 1e-3, 0, 3), ConstraintRun(5, 1, 0.0, -1, 5),
                    ConstraintRun(6, 1, 2e-3, 2, 6), ConstraintRun(7, 2, 0.0, -1, -1)]
    assert lambda_count == 3 and stored.tolist() == list(range(7))  # no lengths kept for the anchored
    # Solved once a substep without a residual to measure, no colour keeps a lambda.
    runs, lambda_count, _ = constraint_runs(offsets, compliance, anchored, lambdas=False)
    assert [r.lambda_start for r in runs] == [-1] * 5 and lambda_count == 0
    # Jacobi: lambda and length k belong to constraint k, for every constraint.
    runs, lambda_count, stored = constraint_runs(np.array([0, 9]), compliance, anchored, compact=False)
    assert [r.lambda_start for r in runs] == [-1, 3, -1, 6, -1] and lambda_count == 9
    assert [r.length_start for r in runs] == [0, 3, 5, 6, 7] and stored.tolist() == list(range(9))


def test_one_iteration_keeps_lambdas_only_where_the_residual_is_measured():
    # A compliant chain at one iteration: Delta lambda never reads lambda (it starts each
    # substep at 0), so the lambda-free kernel moves the points exactly as the one that
    # keeps them; only the recording solver can give the residual C + alpha~ lambda.
    from usdcloth.metrics import MetricsProbe

    points = [[0.1 * k, 0.0, 0.0] for k in range(6)]
    chain = [[k, k + 1] for k in range(5)]
    model = particle_model(points, masses=[0.0] + [0.1] * 5, constraints=chain, compliance=1e-3, gravity=G)
    free = run(model, 12)
    recorded = run(model, 12, record_lambdas=True)
    assert free.state.constraint_lambda.shape[0] == 0 and recorded.state.constraint_lambda.shape[0] == 5
    assert np.array_equal(free.positions(), recorded.positions())
    assert np.isnan(MetricsProbe(free).measure(0).residual_rms)
    x, lam = recorded.positions().astype(np.float64), recorded.state.constraint_lambda.numpy()
    lengths = np.linalg.norm(x[model.constraint_points[:, 0]] - x[model.constraint_points[:, 1]], axis=1)
    alpha_tilde = 1e-3 / recorded.dt ** 2
    residual = lengths - model.constraint_rest_length + alpha_tilde * lam  # one run a colour, lambdas in order
    assert MetricsProbe(recorded).measure(0).residual_rms == pytest.approx(np.sqrt(np.mean(residual ** 2)), rel=1e-3)
    assert run(model, 12, iterations=2).state.constraint_lambda.shape[0] == 5  # iterated: lambdas needed


def test_attachments_to_anchors_take_their_limits_from_the_anchor_distances():
    # The same stiff unilateral attachments from a soft chain's points to its pin, once
    # with their lengths stored a constraint each and once as the difference of the
    # points' anchor distances (no lengths kept on the device): the same motion.
    from usdcloth.model import ANCHORED, LONG_RANGE

    positions = np.stack([np.zeros(5), -0.1 * np.arange(5), np.zeros(5)], axis=1)
    chain = [[i, i + 1] for i in range(4)]
    path_length = 0.1 * np.arange(5)
    solved = []
    for kind in (LONG_RANGE, ANCHORED):
        model = particle_model(positions, masses=[0.0] + [0.1] * 4,
                               constraints=chain + [[k, 0] for k in range(2, 5)],
                               rest_lengths=np.concatenate([np.full(4, 0.1), path_length[2:]]), gravity=G,
                               damping=5.0)
        tied = model.constraint_points[:, 1] == 0
        model.constraint_kind[tied] = kind
        model.constraint_compliance[~tied] = 1.0
        model.particle_anchor_distance = path_length.copy()
        solver = run(model, 48)
        assert (solver.device_model.constraint_rest_length.shape[0] == 4) == (kind == ANCHORED)
        solved.append(solver.positions())
    np.testing.assert_allclose(np.linalg.norm(solved[1][2:] - positions[0], axis=1), path_length[2:], rtol=1e-5)
    np.testing.assert_allclose(solved[1], solved[0], atol=1e-6)


def test_a_stiff_run_keeps_no_lambda_and_a_nearly_stiff_one_moves_the_same():
    # A 6-point chain under gravity, pinned at one end: compliance 0 (the lambda-free
    # kernel) against 1e-12 m/N (the lambda kernel; alpha~ = 5.8e-8 1/kg is nothing
    # beside w = 10 1/kg) give the same positions; only the compliant one keeps lambdas.
    points = [[0.1 * k, 0.0, 0.0] for k in range(6)]
    chain = [[k, k + 1] for k in range(5)]
    masses = [0.0] + [0.1] * 5
    stiff = run(particle_model(points, masses=masses, constraints=chain, gravity=G), 12)
    soft = run(particle_model(points, masses=masses, constraints=chain, compliance=1e-12, gravity=G), 12,
               record_lambdas=True)
    assert stiff.lambda_count == 0 and stiff.state.constraint_lambda.shape[0] == 0
    assert soft.lambda_count == 5
    np.testing.assert_allclose(stiff.positions(), soft.positions(), atol=1e-5)
    assert stiff.state.particle_previous.shape[0] == 0  # no collider reads the substep's start
    assert stiff.device_model.particle_thickness is None and stiff.device_model.particle_friction is None


def test_a_readback_view_holds_the_frame_until_its_slot_comes_round_again():
    # finish_readback(copy=False) hands out the slot's host buffer itself (the writer
    # copies it into the layer at once): equal to the copy, and overwritten only by the
    # second readback after it, which reuses the slot.
    model = particle_model([[0.0, 1.0, 0.0]], masses=[1.0], gravity=G)
    solver = run(model, 1)
    slot = solver.begin_readback()
    view, copied = solver.finish_readback(slot, copy=False), solver.finish_readback(slot)
    assert np.array_equal(view, copied) and not np.shares_memory(view, copied)
    solver.step_frame()
    solver.finish_readback(solver.begin_readback(), copy=False)  # the other slot
    assert np.array_equal(view, copied)
    solver.step_frame()
    solver.finish_readback(solver.begin_readback(), copy=False)  # this slot again
    assert not np.array_equal(view, copied)


@pytest.mark.parametrize("sample, iterations", [("hanging_grid", 2), ("cape", 1), ("tablecloth", 1)])
def test_a_substep_in_one_block_moves_every_point_as_a_launch_a_colour_does(sample, iterations):
    # One launch a substep (kernels.one_block) against a launch a colour: pins and
    # attachments to anchors (hanging grid, iterated: lambdas), points that follow a
    # collider (cape) and contact with friction (tablecloth); the same positions and
    # lambdas bit for bit, since no two constraints of a colour move one point.
    from conftest import SAMPLES

    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    scene = read_stage(str(SAMPLES / f"{sample}.usda"))
    model = build_model(scene)
    results = []
    for one_block in (False, True):
        solver = run(model, 12, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, iterations=iterations,
                     one_block=one_block, record_lambdas=True)
        assert solver.one_block == one_block
        results.append((solver.positions(), solver.state.constraint_lambda.numpy(), solver.velocities()))
    moved = np.abs(results[0][0] - model.particle_position).max()
    assert moved > 0.002  # [m] the cloth moved: there was something to agree on
    for per_colour, one_block in zip(*results):
        assert np.array_equal(per_colour, one_block)


@pytest.mark.parametrize("sample", ["cape", "tablecloth", "wave"])
def test_a_velocity_update_fused_with_the_next_prediction_moves_every_point_as_the_two_launches_do(sample,
                                                                                                   monkeypatch):
    # Within a frame each substep's velocity update also predicts the next substep (one launch,
    # integrate.update_velocities_then_predict), the frame's first substep predicting and its last
    # updating velocities on their own: attachments that follow a collider (cape), contact and a
    # refined frame's solver (tablecloth), a deforming mesh's substep graphs (wave). The same
    # positions and velocities bit for bit, with substeps - 1 launches fewer a frame.
    import warp as wp
    from conftest import SAMPLES

    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    scene = read_stage(str(SAMPLES / f"{sample}.usda"))
    model = build_model(scene)
    n = scene.settings.substeps
    results = []
    for fused in (False, True):
        solver = Solver(model, frame_dt=scene.frame_dt, substeps=n, device="cpu", use_graph=False)
        solver.fuse_velocities_and_prediction = fused
        launched = []
        launch = wp.launch
        monkeypatch.setattr(wp, "launch", lambda kernel, *args, **kwargs: (launched.append(kernel.key),
                                                                          launch(kernel, *args, **kwargs)))
        frames = 20
        for _ in range(frames):
            solver.step_frame()
        monkeypatch.setattr(wp, "launch", launch)
        counts = [launched.count(k) for k in ("predict_positions", "update_velocities",
                                              "update_velocities_then_predict")]
        assert counts == ([frames, frames, frames * (n - 1)] if fused else [frames * n, frames * n, 0])
        results.append((solver.positions(), solver.velocities()))
    assert np.abs(results[0][0] - model.particle_position).max() > 0.01  # [m] it moved
    for separate, fused in zip(*results):
        assert np.array_equal(separate, fused)


def test_the_one_block_run_table_waits_once_a_colour_and_only_where_colours_end():
    # A barrier ends each non-empty colour (the next one may move the same points) and
    # never sits between two runs of one colour, which share no moving point.
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model

    model = build_model(build_scene("hanging", 16, 0, 10, 1))
    solver = Solver(model, frame_dt=1 / 24, device="cpu", one_block=True)
    table = solver.run_table
    starts, counts, ends_colour = table.start.numpy(), table.count.numpy(), table.ends_colour.numpy()
    colours = np.flatnonzero(np.diff(model.colour_offsets) > 0)
    assert ends_colour.sum() == len(colours)
    ends = starts + counts
    assert set(ends[ends_colour == 1]) == set(model.colour_offsets[colours + 1])


def test_one_block_is_chosen_for_small_colours_of_a_cloth_that_fits_on_cuda_only():
    # One block suits colours of at most ~1.5 passes of its threads (the 32^2 grid's 491
    # constraints), not the 64^2 grid's or drape's 2,010 (a launch a colour there, the
    # drape's coarse levels fused), nor a cloth that does not fit the block's shared
    # memory; never on the CPU, and never for the Jacobi solver.
    from usdcloth.bench import build_scene
    from usdcloth.kernels.one_block import SHARED_POINTS
    from usdcloth.model import build_model
    from usdcloth.launch_plan import one_block_suits

    small, large_colours = (build_model(build_scene("hanging", size, 0, 10, 1)) for size in (32, 64))
    drape = build_model(build_scene("sphere", 64, 0, 10, 1))
    assert one_block_suits(small) and not one_block_suits(drape) and not one_block_suits(large_colours)
    assert Solver(drape, frame_dt=1 / 24, device="cpu", fuse_small_runs=True).small_run_groups
    assert not Solver(large_colours, frame_dt=1 / 24, device="cpu", fuse_small_runs=True).small_run_groups
    too_many = particle_model(np.zeros((SHARED_POINTS + 1, 3)), masses=np.full(SHARED_POINTS + 1, 0.1),
                              constraints=[[0, 1]], gravity=G)
    assert not one_block_suits(too_many)
    with pytest.raises(ValueError, match="at most"):
        Solver(too_many, frame_dt=1 / 24, device="cpu", one_block=True)
    assert not Solver(small, frame_dt=1 / 24, device="cpu").one_block  # the CPU graph makes launches cheap
    from usdcloth.kernels import one_block

    forced = Solver(small, frame_dt=1 / 24, device="cpu", one_block=True)
    assert forced.kernel_modules() == [one_block]  # it predicts and updates velocities itself
    with pytest.raises(ValueError, match="Jacobi"):
        Solver(small, frame_dt=1 / 24, device="cpu", method="jacobi", one_block=True)


@pytest.mark.parametrize("scene_name, iterations", [("sphere", 1), ("hanging", 2), ("cape", 1), ("rock", 1)])
def test_fused_small_runs_move_every_point_as_a_launch_a_colour_does(scene_name, iterations):
    # Each stretch of small runs as one launch of one block on the points it touches
    # (a drape's coarse levels, carried down to finer points inside the group; the hanging
    # grid's small colours, iterated with lambdas; the cape's points that follow a collider;
    # the rock's mesh contact with the contact strain limit): the same positions and
    # lambdas bit for bit, in fewer launches.
    from conftest import SAMPLES

    from usdcloth.bench import build_scene
    from usdcloth.model import build_model
    from usdcloth.reader import read_stage

    if scene_name in ("sphere", "hanging"):
        model, substeps, frame_dt, limit = build_model(build_scene(scene_name, 24, 0, 10, 1)), 10, 1 / 24, False
    else:
        scene = read_stage(str(SAMPLES / f"{scene_name}.usda"))
        model, substeps, frame_dt = build_model(scene), scene.settings.substeps, scene.frame_dt
        limit = scene.settings.contact_strain_limit
    results = []
    for fuse in (False, True):
        solver = run(model, 16, frame_dt=frame_dt, substeps=substeps, iterations=iterations, one_block=False,
                     fuse_small_runs=fuse, record_lambdas=True, contact_strain_limit=limit)
        results.append((solver.positions(), solver.state.constraint_lambda.numpy()))
    fused_runs = sum(end - begin for begin, end in solver.small_run_groups)
    assert len(solver.small_run_groups) >= 1 and fused_runs >= 4
    assert any(solver._group_levels.values()) == (model.prolongation is not None)
    assert np.abs(results[0][0] - model.particle_position).max() > 0.002  # [m] the cloth moved
    for per_colour, fused in zip(*results):
        assert np.array_equal(per_colour, fused)


def test_small_run_groups_are_maximal_stretches_of_small_runs_that_fit():
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model
    from usdcloth.launch_plan import MIN_FUSED_RUNS, constraint_runs, small_run_groups

    model = build_model(build_scene("sphere", 32, 0, 10, 1))
    runs, _, _ = constraint_runs(model.colour_offsets, model.constraint_compliance)

    def floats(begin, end):  # shared memory a group needs: 4 floats a point, 3 a constraint
        first, last = runs[begin].start, runs[end - 1].start + runs[end - 1].count
        return 4 * len(np.unique(model.constraint_points[first:last])) + 3 * (last - first)

    for max_count, max_floats in ((100, 40_000), (1100, 40_000), (1100, 3_000)):
        groups = small_run_groups(runs, model.constraint_points, max_count, max_floats)
        assert groups
        for begin, end in groups:
            assert end - begin >= MIN_FUSED_RUNS
            assert all(run.count <= max_count for run in runs[begin:end])
            assert floats(begin, end) <= max_floats
            # Maximal: the greedy scan stops a group only at a large run or one that would not fit.
            if end < len(runs):
                assert runs[end].count > max_count or floats(begin, end + 1) > max_floats
    # Only on CUDA by default, and never beside one block a substep or with Jacobi.
    assert not Solver(model, frame_dt=1 / 24, device="cpu").small_run_groups
    assert not Solver(model, frame_dt=1 / 24, device="cpu", one_block=True, fuse_small_runs=True).small_run_groups
    assert not Solver(model, frame_dt=1 / 24, device="cpu", method="jacobi", fuse_small_runs=True).small_run_groups


def test_the_cuda_launch_description_counts_the_launches_the_solver_makes():
    # What ``usdcloth inspect`` says a GPU would launch: the solver's own choice, counted.
    from usdcloth.bench import build_scene
    from usdcloth.model import build_model
    from usdcloth.launch_plan import describe_cuda_launches, launch_plan, solver_runs

    drape, grid = (build_model(build_scene(name, 64, 0, 10, 1)) for name in ("sphere", "hanging"))
    runs, _, _ = solver_runs(drape, "gaussSeidel", lambdas=False)
    plan = launch_plan(drape, runs, "gaussSeidel", is_cuda=True)
    groups = plan.groups
    fused = sum(end - begin for begin, end in groups)
    assert not plan.one_block and fused >= 4 and plan.tiles is None
    # The coarse levels' prolongation: each level inside the fused group that holds the run
    # before it, or else a launch of its own.
    levels = drape.prolongation.level_count
    assert len(plan.prolong_before) == levels == 5
    own = [level for level in range(levels) if not any(level in plan.levels_inside(b, e) for b, e in groups)]
    assert len(own) < levels  # 64^2: level 1 (3,072 points) on its own, the four coarser inside the group
    assert all(not begin < plan.prolong_before[level] < end for level in own for begin, end in groups)
    assert describe_cuda_launches(drape, "gaussSeidel", 1) == (
        f"{len(runs) - fused + len(groups) + len(own)} launches a constraint pass ({fused} small runs fused into "
        f"{len(groups)}); {levels} coarse levels carried down to finer points ({levels - len(own)} inside fused "
        f"runs, {len(own)} on their own)")
    # Iterated, each pass starts with a copy of the points (one iteration reads the predicted ones).
    assert describe_cuda_launches(drape, "gaussSeidel", 2).endswith(", after a copy of the points)")
    unprolonged = launch_plan(drape, runs, "gaussSeidel", is_cuda=True, prolong_coarse_levels=False)
    fused = sum(end - begin for begin, end in unprolonged.groups)
    assert unprolonged.prolong_before == []
    assert describe_cuda_launches(drape, "gaussSeidel", 1, prolong_coarse_levels=False) == (
        f"{len(runs) - fused + len(unprolonged.groups)} launches a constraint pass ({fused} small runs fused into "
        f"{len(unprolonged.groups)})")
    grid_runs, _, _ = solver_runs(grid, "gaussSeidel", lambdas=False)
    assert describe_cuda_launches(grid, "gaussSeidel", 1) == f"{len(grid_runs)} launches a constraint pass"
    cpu = launch_plan(grid, grid_runs, "gaussSeidel", is_cuda=False)  # the CPU: a launch a run
    assert (cpu.one_block, cpu.groups, cpu.tiles, cpu.runs) == (False, [], None, grid_runs)
    # With the mesh's colours in tiles: one launch more, the 12 boundary parts fused into one.
    tiled = describe_cuda_launches(grid, "gaussSeidel", 1, tile_mesh_runs=True)
    assert tiled.startswith(f"{len(grid_runs) - 12 + 1 + 1} launches a constraint pass (12 small runs fused into 1); "
                            "the mesh's 12 colours in 4 tiles, ")


def test_the_contact_strain_limit_shortens_what_friction_holds_and_leaves_no_point_inside():
    # The sphere drape (24^2, 10 x 1, 2 s): static friction keeps the landing's stretch
    # (ACCURACY.md); the stretch-limit pass after the collisions, and the frictionless
    # collisions after it, take most of it out without leaving a point inside the sphere.
    from usdcloth.bench import build_scene
    from usdcloth.kernels import constraints
    from usdcloth.metrics import MetricsProbe
    from usdcloth.model import build_model

    model = build_model(build_scene("sphere", 24, 0, 10, 1))
    results = {}
    for limit in (False, True):
        solver = Solver(model, frame_dt=1 / 24, substeps=10, device="cpu", contact_strain_limit=limit)
        assert solver.contact_strain_limit == limit and (constraints in solver.kernel_modules())
        probe = MetricsProbe(solver)
        frames = []
        for frame in range(48):
            solver.step_frame()
            frames.append(probe.measure(frame))
        results[limit] = (max(f.strain_max for f in frames), frames[-1].strain_max,
                          max(f.penetration_count for f in frames))
    assert results[True][0] < 0.7 * results[False][0]  # over the run: 39.9% -> 23.5%
    assert results[True][1] < 0.85 * results[False][1]  # at the end: 9.6% -> 7.4%
    assert results[False][2] == 0 and results[True][2] == 0
    hanging = build_model(build_scene("hanging", 8, 0, 10, 1))  # no collider: nothing to limit after
    assert not Solver(hanging, frame_dt=1 / 24, device="cpu", contact_strain_limit=True).contact_strain_limit
