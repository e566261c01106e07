"""Hermite-Simpson transcription on problems with known optimal solutions."""

import casadi as ca
import numpy as np
import pytest

from ciplan.transcription.hermite_simpson import HermiteSimpson
from ciplan.transcription.nlp import NLPBuilder
from ciplan.transcription.splines import HermiteSpline, Trajectory


def _solve_scalar_lqr(n_intervals: int, horizon: float = 1.0) -> float:
    """min ∫ x² + u² dt, ẋ = u, x(0) = 1, free end: optimal cost tanh(T) (Riccati)."""
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    builder = NLPBuilder()
    hs = HermiteSimpson(builder, ca.Function("f", [x, u], [u]), n_intervals, horizon)
    builder.set_bounds("X", lb=1.0, ub=1.0, cols=0)
    ud = ca.SX.sym("ud")
    builder.cost("lqr", hs.integral(ca.Function("L", [x, u, ud], [x**2 + u**2])))
    builder.build()
    _, stats, _ = builder.solve("lqr", {})
    assert stats.success
    return stats.objective


def test_double_integrator_minimum_effort_matches_analytic_optimum():
    """ẍ = u from rest at 0 to rest at 1 in 1 s: u*(t) = 6 − 12 t and ∫u² dt = 12."""
    x, u, ud = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("ud")
    builder = NLPBuilder()
    hs = HermiteSimpson(builder, ca.Function("f", [x, u], [ca.vertcat(x[1], u)]), 8, 1.0)
    builder.set_bounds("X", lb=[[0.0], [0.0]], ub=[[0.0], [0.0]], cols=0)
    builder.set_bounds("X", lb=[[1.0], [0.0]], ub=[[1.0], [0.0]], cols=8)
    builder.cost("effort", hs.integral(ca.Function("L", [x, u, ud], [u**2])))
    builder.build()
    values, stats, _ = builder.solve("di", {})
    assert stats.success
    assert stats.objective == pytest.approx(12.0, abs=1e-6)
    # Inputs are determined at the collocation points (knots and midpoints); the input slopes
    # are not (only their differences enter), which is why the discovery stage regularizes U̇.
    t_knots, t_mid = hs.knot_times, hs.knot_times[:-1] + hs.h / 2
    np.testing.assert_allclose(values["U"][0], 6 - 12 * t_knots, atol=1e-5)
    np.testing.assert_allclose(values["Um"][0], 6 - 12 * t_mid, atol=1e-5)
    trajectory = hs.trajectory(values)
    t = np.linspace(0, 1, 41)
    np.testing.assert_allclose(trajectory.state(t)[:, 0], 3 * t**2 - 2 * t**3, atol=1e-6)


def test_scalar_lqr_converges_with_high_order():
    """The cost error against tanh(T) falls at least as h³ (observed order printed)."""
    exact = np.tanh(1.0)
    counts = [2, 4, 8]
    errors = [abs(_solve_scalar_lqr(k) - exact) for k in counts]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print("errors", errors, "observed orders", orders)
    assert errors[-1] < 1e-5
    assert np.all(orders > 3.0)


def test_hermite_spline_reproduces_cubic_exactly():
    times = np.array([0.0, 0.3, 1.0])
    f = lambda t: 2 * t**3 - t**2 + 0.5 * t - 1  # noqa: E731
    df = lambda t: 6 * t**2 - 2 * t + 0.5  # noqa: E731
    spline = HermiteSpline(times, f(times)[:, None], df(times)[:, None])
    t = np.linspace(0, 1, 17)
    np.testing.assert_allclose(spline(t)[:, 0], f(t), atol=1e-12)
    np.testing.assert_allclose(spline.derivative(t)[:, 0], df(t), atol=1e-12)
    trajectory = Trajectory(spline, spline)
    assert trajectory.horizon == 1.0
