"""Terrain primitives: each adds a height contribution (m) at world (x, y); a terrain is their sum.

Every contribution is written once with CasADi operations, so the same formula serves the
optimizer (SX or MX symbols) and NumPy evaluation (see ``surface.Terrain``). Footprints are
half-open intervals [min, max) in x and y; an infinite bound leaves that side open.

``smoothing`` σ (m) is the knob of motion discovery's terrain continuation: 0 is the terrain as
written (piecewise linear edges, hard footprint limits of ramps); σ > 0 replaces each corner of
an edge profile by a softplus of width σ, so the height and its normal are smooth and a solver
can "feel" a step before reaching it. As σ → 0 the smooth profile tends to the exact one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

GAP_DEPTH = 1.5
"""Depth of a gap (m): a gap is a box of height −1.5, as in TOWR's gap terrain."""


def _softplus(value, sigma: float):
    """σ·ln(1 + e^(v/σ)), written to stay finite for large |v| (m)."""
    return ca.fmax(value, 0) + sigma * ca.log1p(ca.exp(-ca.fabs(value) / sigma))


def edge_profile(depth, width: float, sigma: float, closed: bool = True):
    """Share (0..1) of a primitive's height at ``depth`` m inside one edge of its footprint.

    Exact (σ = 0): a linear ramp from 0 at the edge to 1 at ``width`` inside (a hard step at
    the edge when width = 0, which includes the edge itself only when ``closed``: footprints
    are [min, max)). Smoothed (σ > 0): the same ramp with softplus corners; for width = 0,
    the logistic step of scale σ.
    """
    if sigma <= 0:
        if width <= 0:
            return ca.if_else(depth >= 0 if closed else depth > 0, 1.0, 0.0)
        return ca.fmin(ca.fmax(depth / width, 0.0), 1.0)
    if width <= 0:
        return 0.5 + 0.5 * ca.tanh(depth / (2 * sigma))
    return (_softplus(depth, sigma) - _softplus(depth - width, sigma)) / width


def interval_profile(value, bounds: tuple[float, float], width: float, sigma: float):
    """Product of the edge profiles of the finite ends of [min, max) at ``value`` (1 if none)."""
    lower, upper = bounds
    share = 1.0
    if math.isfinite(lower):
        share = share * edge_profile(value - lower, width, sigma)
    if math.isfinite(upper):
        share = share * edge_profile(upper - value, width, sigma, closed=False)
    return share


def _interval(value, name: str) -> tuple[float, float]:
    lower, upper = (float(v) for v in value)
    if math.isnan(lower) or math.isnan(upper):
        raise ValueError(f"{name} bounds must be numbers, got [{lower}, {upper}]")
    if not lower < upper:
        raise ValueError(f"{name} interval [{lower:g}, {upper:g}) is empty or inverted; "
                         f"give [min, max) with min < max")
    return lower, upper


ALL = (-math.inf, math.inf)


def _kink_lines(bounds: tuple[float, float], edge: float) -> tuple[float, ...]:
    """The finite ends of [min, max) and the inner ends of ramps ``edge`` m wide there."""
    lower, upper = bounds
    lines = []
    if math.isfinite(lower):
        lines += [lower, lower + edge]
    if math.isfinite(upper):
        lines += [upper - edge, upper]
    return tuple(sorted(set(lines)))


def _finite(value: float, name: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value}")
    return value


@dataclass(frozen=True)
class Box:
    """A flat top at ``height`` m over the footprint (negative: a pit), 0 outside; its edges
    ramp linearly from 0 to ``height`` over ``edge`` m inside the footprint (TOWR's block)."""

    x: tuple[float, float] = ALL
    y: tuple[float, float] = ALL
    height: float = 0.0
    edge: float = 0.03
    kind = "box"

    def __post_init__(self):
        object.__setattr__(self, "x", _interval(self.x, "box x"))
        object.__setattr__(self, "y", _interval(self.y, "box y"))
        object.__setattr__(self, "height", _finite(self.height, "box height"))
        if not (math.isfinite(self.edge) and self.edge >= 0):
            raise ValueError(f"box edge must be a finite width ≥ 0 m, got {self.edge}")
        for name, (lower, upper) in (("x", self.x), ("y", self.y)):
            if math.isfinite(lower) and math.isfinite(upper) and upper - lower < 2 * self.edge:
                raise ValueError(f"box {name} interval [{lower:g}, {upper:g}) is narrower than "
                                 f"its two edge ramps ({self.edge:g} m each)")

    def height_at(self, x, y, sigma: float = 0.0):
        return (self.height * interval_profile(x, self.x, self.edge, sigma)
                * interval_profile(y, self.y, self.edge, sigma))

    def kinks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """x and y lines (m) where the exact height's slope jumps: the footprint's finite
        bounds and the inner ends of their edge ramps."""
        return tuple(_kink_lines(bounds, self.edge) for bounds in (self.x, self.y))

    def describe(self) -> dict:
        return {"x": list(self.x), "y": list(self.y), "height": self.height, "edge": self.edge}


def gap(x=ALL, y=ALL, edge: float = 0.03) -> Box:
    """No support over the footprint: a box of height −``GAP_DEPTH``."""
    return Box(x=x, y=y, height=-GAP_DEPTH, edge=edge)


@dataclass(frozen=True)
class Ramp:
    """A plane over the footprint: height[0] at the start of the ``along`` range, height[1] at
    its end, linear between; 0 outside the footprint (the ``along`` range must be finite)."""

    x: tuple[float, float] = ALL
    y: tuple[float, float] = ALL
    along: str = "x"
    height: tuple[float, float] = (0.0, 0.0)
    kind = "ramp"

    def __post_init__(self):
        object.__setattr__(self, "x", _interval(self.x, "ramp x"))
        object.__setattr__(self, "y", _interval(self.y, "ramp y"))
        if self.along not in ("x", "y"):
            raise ValueError(f"ramp 'along' must be \"x\" or \"y\", got {self.along!r}")
        start, end = getattr(self, self.along)
        if not (math.isfinite(start) and math.isfinite(end)):
            raise ValueError(f"ramp {self.along} range must be finite (it carries the slope), "
                             f"got [{start:g}, {end:g})")
        heights = tuple(_finite(h, "ramp height") for h in self.height)
        if len(heights) != 2:
            raise ValueError(f"ramp height must be [start, end], got {list(self.height)}")
        object.__setattr__(self, "height", heights)

    @property
    def slope(self) -> float:
        start, end = getattr(self, self.along)
        return (self.height[1] - self.height[0]) / (end - start)

    def height_at(self, x, y, sigma: float = 0.0):
        coordinate = x if self.along == "x" else y
        start = getattr(self, self.along)[0]
        plane = self.height[0] + self.slope * (coordinate - start)
        return (plane * interval_profile(x, self.x, 0.0, sigma)
                * interval_profile(y, self.y, 0.0, sigma))

    def kinks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """x and y lines (m) where the exact height's slope jumps: the footprint's bounds."""
        return tuple(_kink_lines(bounds, 0.0) for bounds in (self.x, self.y))

    def describe(self) -> dict:
        return {"x": list(self.x), "y": list(self.y), "along": self.along,
                "height": list(self.height)}


@dataclass(frozen=True, eq=False)
class Grid:
    """An elevation map: heights (rows along y, columns along x), ``resolution`` m per cell,
    cell [0, 0] at world ``origin`` (x, y); bilinear inside, 0 outside.

    CasADi's linear interpolant is an MX operation, so problems over a grid terrain are built
    with MX symbols (``surface.Terrain.needs_mx``).
    """

    heights: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    kind = "grid"

    def __post_init__(self):
        heights = np.asarray(self.heights, dtype=float)
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ValueError(f"grid heights must be a 2-D array of at least 2x2 cells, got shape "
                             f"{heights.shape}")
        if not np.isfinite(heights).all():
            raise ValueError("grid heights contain NaN or infinite values")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"grid resolution must be a positive number of m, got {self.resolution}")
        origin = tuple(_finite(v, "grid origin") for v in self.origin)
        if len(origin) != 2:
            raise ValueError(f"grid origin must be [x, y], got {list(self.origin)}")
        object.__setattr__(self, "heights", heights)
        object.__setattr__(self, "origin", origin)
        xs = origin[0] + self.resolution * np.arange(heights.shape[1])
        ys = origin[1] + self.resolution * np.arange(heights.shape[0])
        # CasADi's interpolant takes values with the first grid dimension fastest: (x, y)
        interpolant = ca.interpolant("terrain_grid", "linear", [xs, ys],
                                     heights.T.ravel(order="F"))
        object.__setattr__(self, "_interpolant", interpolant)
        object.__setattr__(self, "x", (float(xs[0]), float(xs[-1])))
        object.__setattr__(self, "y", (float(ys[0]), float(ys[-1])))

    def height_at(self, x, y, sigma: float = 0.0):
        inside = ca.logic_and(ca.logic_and(x >= self.x[0], x <= self.x[1]),
                              ca.logic_and(y >= self.y[0], y <= self.y[1]))
        value = self._interpolant(ca.vertcat(ca.fmin(ca.fmax(x, self.x[0]), self.x[1]),
                                             ca.fmin(ca.fmax(y, self.y[0]), self.y[1])))
        return ca.if_else(inside, value, 0.0)

    def kinks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """x and y lines (m) where the bilinear map's slope may jump: its cell lines."""
        rows, cols = self.heights.shape
        return (tuple(self.origin[0] + self.resolution * np.arange(cols)),
                tuple(self.origin[1] + self.resolution * np.arange(rows)))

    def describe(self) -> dict:
        return {"heights": self.heights.tolist(), "resolution": self.resolution,
                "origin": list(self.origin)}
