"""Cubic Hermite splines and trajectories that can be sampled at any time.

A cubic Hermite segment on [t_k, t_k+1] (length h, s = (t − t_k)/h) is fixed by the knot
values y_k, y_k+1 and knot slopes y'_k, y'_k+1:

    y(s) = (2s³ − 3s² + 1) y_k + (s³ − 2s² + s) h y'_k + (−2s³ + 3s²) y_k+1 + (s³ − s²) h y'_k+1
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def hermite_midpoint(y0, y1, d0, d1, h):
    """Value of the cubic Hermite segment at its midpoint (works on CasADi symbols too)."""
    return 0.5 * (y0 + y1) + h / 8.0 * (d0 - d1)


def hermite_midpoint_slope(y0, y1, d0, d1, h):
    """Slope of the cubic Hermite segment at its midpoint."""
    return 1.5 / h * (y1 - y0) - 0.25 * (d0 + d1)


@dataclass(frozen=True)
class HermiteSpline:
    """Piecewise cubic Hermite curve: knot times (K+1,), values and slopes (K+1, n)."""

    times: np.ndarray
    values: np.ndarray
    slopes: np.ndarray

    def __call__(self, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        h = self.times[k + 1] - self.times[k]
        s = ((t - self.times[k]) / h)[..., None]
        h = h[..., None]
        return ((2 * s**3 - 3 * s**2 + 1) * self.values[k] + (s**3 - 2 * s**2 + s) * h * self.slopes[k]
                + (-2 * s**3 + 3 * s**2) * self.values[k + 1] + (s**3 - s**2) * h * self.slopes[k + 1])

    def derivative(self, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        h = self.times[k + 1] - self.times[k]
        s = ((t - self.times[k]) / h)[..., None]
        h = h[..., None]
        return ((6 * s**2 - 6 * s) / h * self.values[k] + (3 * s**2 - 4 * s + 1) * self.slopes[k]
                + (-6 * s**2 + 6 * s) / h * self.values[k + 1] + (3 * s**2 - 2 * s) * self.slopes[k + 1])


@dataclass(frozen=True)
class Trajectory:
    """States and inputs over time; ``state(t)`` and ``input(t)`` sample them anywhere."""

    state_spline: HermiteSpline
    input_spline: HermiteSpline

    @property
    def horizon(self) -> float:
        return float(self.state_spline.times[-1] - self.state_spline.times[0])

    def state(self, t) -> np.ndarray:
        return self.state_spline(t)

    def input(self, t) -> np.ndarray:
        return self.input_spline(t)

    def input_rate(self, t) -> np.ndarray:
        return self.input_spline.derivative(t)
