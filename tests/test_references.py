"""Analytic references: the solver against closed-form mechanics."""

import numpy as np
import pytest

from usdcloth.model import particle_model
from usdcloth.solver import Solver

G = np.array([0.0, -9.81, 0.0])


def chain(count, length, *, pinned_ends=(0,), span=None, compliance=0.0, damping=0.0):
    """A chain of ``count`` links of total ``length`` [m], point 0 at the origin, along x
    over ``span`` (default: straight). Points in ``pinned_ends`` are pinned; mass 0.1 kg a point."""
    span = length if span is None else span
    x = np.linspace(0.0, span, count + 1)
    positions = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    masses = np.full(count + 1, 0.1)
    masses[list(pinned_ends)] = 0.0
    pairs = np.array([[i, i + 1] for i in range(count)])
    return particle_model(positions, masses=masses, constraints=pairs, rest_lengths=np.full(count, length / count),
                          compliance=compliance, gravity=G, damping=damping)


def crossing_times(series, dt):
    """Times [s] at which a sampled signal crosses zero going up, linearly interpolated."""
    s = np.asarray(series)
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    return (up + s[up] / (s[up] - s[up + 1])) * dt


def test_small_angle_pendulum_period_is_two_pi_root_l_over_g():
    length, angle = 1.0, np.radians(3.0)
    model = particle_model([[0, 0, 0], [length * np.sin(angle), -length * np.cos(angle), 0]], masses=[0.0, 1.0],
                           constraints=[[0, 1]], gravity=G)
    solver = Solver(model, frame_dt=1 / 240, substeps=2, iterations=1, device="cpu")
    x = []
    for _ in range(240 * 6):
        solver.step_frame()
        x.append(solver.positions()[1, 0])
    periods = np.diff(crossing_times(x, 1 / 240))
    # T = 2 pi sqrt(L / g) (1 + theta0^2 / 16): the amplitude term is 0.02% at 3 degrees.
    expected = 2 * np.pi * np.sqrt(length / 9.81) * (1 + angle ** 2 / 16)
    assert periods.mean() == pytest.approx(expected, rel=2e-3)


def test_hanging_chain_fundamental_period_follows_the_bessel_zero():
    # A uniform hanging chain of length L: omega_1 = (j_01 / 2) sqrt(g / L), j_01 = 2.404826
    # (Bernoulli, Euler). 40 links approximate the continuum to a fraction of a percent.
    count, length = 40, 1.0
    model = chain(count, length)
    hanging = np.stack([np.zeros(count + 1), -np.linspace(0, length, count + 1), np.zeros(count + 1)], axis=1)
    # Start in the first mode's shape, J0(j_01 sqrt(s / L)) with s the height above the free end, 1 cm at the end.
    from math import factorial, sqrt

    def j0(z):  # Bessel J0 by its series (enough terms for z <= 2.5)
        return sum((-1) ** k * (z / 2) ** (2 * k) / factorial(k) ** 2 for k in range(12))

    heights = length - np.linspace(0, length, count + 1)
    shape = np.array([j0(2.404826 * sqrt(h / length)) for h in heights])
    model.particle_position = hanging + np.outer(0.01 * shape, [1, 0, 0])
    solver = Solver(model, frame_dt=1 / 240, substeps=4, iterations=20, device="cpu")
    x = []
    for _ in range(240 * 8):
        solver.step_frame()
        x.append(solver.positions()[count, 0])
    period = np.diff(crossing_times(x, 1 / 240)).mean()
    assert period == pytest.approx(4 * np.pi / 2.404826 * np.sqrt(length / 9.81), rel=0.01)


def catenary_parameter(span, length):
    """a with length = 2 a sinh(span / (2 a)), by bisection."""
    lo, hi = 1e-3, 1e3
    for _ in range(200):
        a = 0.5 * (lo + hi)
        if 2 * a * np.sinh(span / (2 * a)) > length:
            lo = a
        else:
            hi = a
    return 0.5 * (lo + hi)


def test_strip_pinned_at_both_ends_settles_on_the_catenary():
    count, length, span = 60, 1.0, 0.8
    model = chain(count, length, pinned_ends=(0, count), span=span, damping=4.0)
    solver = Solver(model, frame_dt=1 / 24, substeps=20, iterations=20, device="cpu")
    for _ in range(24 * 6):
        solver.step_frame()
    x, y = solver.positions()[:, 0].astype(float), solver.positions()[:, 1].astype(float)
    a = catenary_parameter(span, length)
    # y = a cosh((x - span / 2) / a) - a cosh(span / (2 a)): through both pins, lowest in the middle.
    expected = a * np.cosh((x - span / 2) / a) - a * np.cosh(span / (2 * a))
    sag = -expected.min()
    assert -y.min() == pytest.approx(sag, abs=0.005 * span)  # sag within 0.5% of the span
    assert np.abs(y - expected).max() < 0.005 * span
