"""Hermite-Simpson direct collocation (separated form) on cubic Hermite splines.

Decision variables, by name: knot states X (nx, K+1), knot inputs U (nu, K+1), input slopes
U̇ (nu, K+1), and the midpoint states Xm and inputs Um (K each). State slopes at the knots are
the dynamics F_k = f(X_k, U_k). Constraints per interval:

* interpolation: Xm = (X_k + X_k+1)/2 + h/8 (F_k − F_k+1) and the same for Um with U̇;
* collocation (derivative method, eq. 13): f(Xm, Um) = 3/(2h)(X_k+1 − X_k) − (F_k + F_k+1)/4.

The objective ∫ L dt is integrated by Simpson's rule over the 2K+1 points (eq. 7). Keeping
the midpoints as variables ("separated form") gives a sparser KKT system than substituting
them ("compressed form"); it measured 1.5-1.7x fewer IPOPT iterations on this problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.transcription.nlp import NLPBuilder, Samples
from ciplan.transcription.splines import (
    HermiteSpline,
    Trajectory,
    hermite_midpoint,
    hermite_midpoint_slope,
)


@dataclass
class CollocationPoints:
    """Symbols at all 2K+1 points in time order (columns), with their times and Simpson weights."""

    states: ca.MX
    inputs: ca.MX
    input_rates: ca.MX
    times: np.ndarray
    weights: np.ndarray  # Simpson quadrature weights, s


class HermiteSimpson:
    """Transcribe ẋ = f(x, u) on [0, horizon] with K intervals into ``builder``."""

    def __init__(self, builder: NLPBuilder, dynamics: ca.Function, n_intervals: int,
                 horizon: float, soft_dynamics_weight: ca.MX | float | None = None,
                 state_labels: tuple[str, ...] | None = None,
                 input_labels: tuple[str, ...] | None = None):
        """``state_labels``/``input_labels`` name the rows ("quantity component") for reports."""
        self.builder = builder
        self.K = n_intervals
        self.h = horizon / n_intervals
        self.knot_times = np.linspace(0.0, horizon, n_intervals + 1)
        nx, nu = dynamics.size1_in(0), dynamics.size1_in(1)
        self.nx, self.nu = nx, nu
        K, h = self.K, self.h
        midpoint_times = self.knot_times[:-1] + h / 2
        builder.set_grid("knot", self.knot_times)
        builder.set_grid("midpoint", midpoint_times)
        builder.set_grid("interval", midpoint_times)  # a residual of the interval, at its middle
        builder.set_grid("point", np.linspace(0.0, horizon, 2 * K + 1))
        rate_labels = None if input_labels is None else tuple(  # "foot_force_rate LH x"
            "{0}_rate {2}".format(*label.partition(" ")) for label in input_labels)
        X = builder.variable("X", nx, K + 1, labels=state_labels, grid="knot")
        U = builder.variable("U", nu, K + 1, labels=input_labels, grid="knot")
        Ud = builder.variable("Udot", nu, K + 1, labels=rate_labels, grid="knot")
        Xm = builder.variable("Xm", nx, K, labels=state_labels, grid="midpoint")
        Um = builder.variable("Um", nu, K, labels=input_labels, grid="midpoint")
        F = dynamics.map(K + 1)(X, U)
        Fm = dynamics.map(K)(Xm, Um)
        X0, X1, F0, F1 = X[:, :-1], X[:, 1:], F[:, :-1], F[:, 1:]
        state_interp = Xm - hermite_midpoint(X0, X1, F0, F1, h)
        collocation = Fm - hermite_midpoint_slope(X0, X1, F0, F1, h)
        builder.constraint("input_interpolation",
                           Um - hermite_midpoint(U[:, :-1], U[:, 1:], Ud[:, :-1], Ud[:, 1:], h),
                           grid="interval", labels=input_labels)
        if soft_dynamics_weight is None:
            builder.constraint("state_interpolation", state_interp, grid="interval",
                               labels=state_labels)
            builder.constraint("collocation", collocation, grid="interval", labels=state_labels)
        else:
            # Quadratic penalty form, used by the preliminary sub-stage (rates scaled by h so
            # that both residuals are in state units), written with slack variables:
            # residual = slack, cost w·‖slack‖². The same problem as w·‖residual‖², but its
            # derivatives build in 0.7 s instead of 3.9 s (the symbolic Hessian of one big
            # sum of squares is what cost the time).
            slack_interp = builder.variable("state_interpolation_slack", nx, K, grid="interval")
            slack_collocation = builder.variable("collocation_slack", nx, K, grid="interval")
            builder.constraint("state_interpolation", state_interp - slack_interp,
                               grid="interval", labels=state_labels)
            builder.constraint("collocation", h * collocation - slack_collocation,
                               grid="interval", labels=state_labels)
            builder.cost("dynamics_penalty", soft_dynamics_weight * (
                ca.sumsqr(slack_interp) + ca.sumsqr(slack_collocation)))
        Udm = hermite_midpoint_slope(U[:, :-1], U[:, 1:], Ud[:, :-1], Ud[:, 1:], h)
        self.X, self.U, self.Udot, self.Xm, self.Um = X, U, Ud, Xm, Um
        self.knot_derivatives = F
        order = _interleave_order(K)
        self.points = CollocationPoints(
            states=ca.horzcat(X, Xm)[:, order], inputs=ca.horzcat(U, Um)[:, order],
            input_rates=ca.horzcat(Ud, Udm)[:, order],
            times=np.linspace(0.0, horizon, 2 * K + 1),
            weights=_simpson_weights(K, h))
        self._dynamics = dynamics

    def samples(self, grid: str) -> Samples:
        """The samples of a condition's grid: every one of the 2K+1 points, knots and
        midpoints, for "sample" (state with input) and "state" alike."""
        if grid not in ("sample", "state"):
            raise ValueError(f"unknown condition grid '{grid}'")
        return Samples(self.points.states, self.points.inputs, "point", ("X", "Xm"),
                       ("U", "Um"))

    def integral(self, stage_cost: ca.Function, *extra) -> ca.MX:
        """Simpson quadrature of stage_cost(x, u, u̇, *extra) over the horizon (extra: columns per point)."""
        values = stage_cost.map(2 * self.K + 1)(self.points.states, self.points.inputs,
                                                  self.points.input_rates, *extra)
        return ca.mtimes(values, ca.DM(self.points.weights))

    def initial_guess(self, trajectory: Trajectory) -> dict[str, np.ndarray]:
        """Decision-variable values that sample ``trajectory`` at knots and midpoints."""
        mid = 0.5 * (self.knot_times[:-1] + self.knot_times[1:])
        return {"X": trajectory.state(self.knot_times).T, "U": trajectory.input(self.knot_times).T,
                "Udot": trajectory.input_rate(self.knot_times).T,
                "Xm": trajectory.state(mid).T, "Um": trajectory.input(mid).T}

    def trajectory(self, values: dict[str, np.ndarray]) -> Trajectory:
        """The solution as splines: states with the dynamics as knot slopes, inputs with U̇."""
        X, U = values["X"], values["U"]
        F = np.asarray(self._dynamics.map(self.K + 1)(X, U))
        return Trajectory(HermiteSpline(self.knot_times, X.T, F.T),
                          HermiteSpline(self.knot_times, U.T, values["Udot"].T))


def _interleave_order(K: int) -> list[int]:
    """Column order of horzcat(knots (K+1), midpoints (K)) that puts points in time order."""
    order = []
    for k in range(K):
        order += [k, K + 1 + k]
    return order + [K]


def _simpson_weights(K: int, h: float) -> np.ndarray:
    weights = np.zeros(2 * K + 1)
    for k in range(K):
        weights[2 * k] += h / 6
        weights[2 * k + 1] += 4 * h / 6
        weights[2 * k + 2] += h / 6
    return weights
