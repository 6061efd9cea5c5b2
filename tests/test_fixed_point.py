"""Fixed-point sums (kernels.fixed_point): the same total in any order of adding, exact to the
step, clamped instead of overflowing; and the Jacobi pass, which adds its corrections so, giving
the same positions whatever order its constraints run in."""

import numpy as np
import pytest
import warp as wp

from usdcloth.kernels import fixed_point
from usdcloth.model import build_model
from usdcloth.reader import read_stage
from usdcloth.solver import Solver
from usdcloth.warp_runtime import init_warp
from conftest import SAMPLES

init_warp()


@wp.kernel
def add_all(values: wp.array(dtype=float), scale: float, total: wp.array(dtype=wp.int64)):
    wp.atomic_add(total, 0, fixed_point.to_fixed(values[wp.tid()], scale))


@wp.kernel
def round_trip(values: wp.array(dtype=float), scale: float, fixed: wp.array(dtype=wp.int64),
               back: wp.array(dtype=float)):
    n = fixed_point.to_fixed(values[wp.tid()], scale)
    fixed[wp.tid()] = n
    back[wp.tid()] = fixed_point.from_fixed(n, scale)


def fixed_total(values: np.ndarray, scale: float) -> int:
    total = wp.zeros(1, dtype=wp.int64, device="cpu")
    wp.launch(add_all, dim=len(values), inputs=[wp.array(values, dtype=float, device="cpu"), scale],
              outputs=[total], device="cpu")
    return int(total.numpy()[0])


def test_scale_puts_2_to_the_40_steps_or_more_into_the_size():
    assert fixed_point.scale_for(1.0) == 2.0 ** 40
    assert fixed_point.scale_for(0.02) == 2.0 ** 46  # 0.02 m: 2^-5.6, rounded down to 2^-6
    assert fixed_point.scale_for(4.0e-4) == 2.0 ** 52  # 2^-11.3
    for size in (3e-7, 0.013, 1.0, 37.0):
        assert 2.0 ** 40 <= size * fixed_point.scale_for(size) < 2.0 ** 41


def test_a_fixed_point_sum_is_the_same_in_any_order_and_exact_to_the_step():
    # Contributions of mixed signs over ten orders of magnitude: their float32 sums differ with
    # the order they are added in; the int64 sums are the exact sum of round(v S), in any order.
    rng = np.random.default_rng(7)
    values = (rng.normal(size=4000) * 10.0 ** rng.uniform(-10, 0, 4000)).astype(np.float32)
    scale = fixed_point.scale_for(1.0)
    orders = [values, values[::-1], rng.permutation(values)]
    float_sums = [np.cumsum(each, dtype=np.float32)[-1] for each in orders]
    assert len(set(float_sums)) > 1
    exact = sum(int(np.sign(v) * np.floor(abs(float(v)) * scale + 0.5)) for v in values)  # halves away from 0
    assert [fixed_total(each, scale) for each in orders] == [exact] * 3
    assert exact / scale == pytest.approx(float(np.sum(values.astype(np.float64))), abs=len(values) / scale)


def test_a_value_goes_in_exact_to_the_step_and_an_overflow_is_clamped():
    scale = fixed_point.scale_for(1.0)
    values = np.array([0.3, -1.75, 2.0 ** -40, 0.4 * 2.0 ** -40, 1.0e30, -1.0e30], dtype=np.float32)
    fixed = wp.zeros(len(values), dtype=wp.int64, device="cpu")
    back = wp.zeros(len(values), dtype=float, device="cpu")
    wp.launch(round_trip, dim=len(values), inputs=[wp.array(values, dtype=float, device="cpu"), scale],
              outputs=[fixed, back], device="cpu")
    fixed, back = fixed.numpy(), back.numpy()
    assert fixed[0] == float(values[0]) * scale and back[0] == values[0]  # float32 -> steps and back, exact
    assert fixed[1] == -1.75 * 2 ** 40 and back[1] == -1.75
    assert list(fixed[2:4]) == [1, 0]  # under half a step rounds to 0
    limit = int(np.float32(4.0e18))
    assert list(fixed[4:]) == [limit, -limit]  # clamped under int64's 9.2e18, not wrapped


def test_the_jacobi_pass_gives_the_same_positions_whatever_order_its_constraints_run_in():
    # The hanging grid sample with the Jacobi solver, 24 frames: once in the model's constraint
    # order and once reversed. Its corrections add up in fixed point, so the positions are the
    # same bit for bit; a GPU's threads, which add in no fixed order, get them every run.
    scene = read_stage(str(SAMPLES / "hanging_grid.usda"))
    positions = []
    for reverse in (False, True):
        solver = Solver(build_model(scene), frame_dt=scene.frame_dt, substeps=scene.settings.substeps,
                        method="jacobi", device="cpu")
        m = solver.device_model
        if reverse:
            for array in (m.constraint_points, m.constraint_rest_length, m.constraint_compliance):
                array.assign(array.numpy()[::-1].copy())
        for _ in range(24):
            solver.step_frame()
        positions.append(solver.positions())
    assert np.abs(positions[0] - build_model(scene).particle_position).max() > 0.01  # it swung
    assert np.array_equal(*positions)
