"""Footholds on smooth pieces of the terrain, for MR's fixed-mode solve off level ground.

The terrain as written is piecewise smooth: its height's slope jumps on the kink lines of its
primitives (a box's footprint bounds and the inner ends of its edge ramps, a ramp's footprint,
an elevation map's cell lines; ``Terrain.kink_lines``). A stance foot pulled towards a kink
(say by the cost of its nominal position, at a step's edge) makes the no-penetration and
gap conditions non-differentiable exactly where the solution wants to be, and the
interior-point solver then stalls at its iteration cap a few millimetres from feasibility
(measured: MD → MR up a 0.1 m step, 400 iterations, violation 9e-3 at a hind foot on the
edge).

Once the modes are fixed, each stance phase's foothold is therefore fixed to one smooth cell
as well: the foot's x and y at the knots the stance constrains are bounded to that cell, a
margin inside its kink lines, so the solver sees smooth conditions only (it keeps variables
within their bounds). This is the same move as fixing the modes, one level down: the
discrete choice (which piece of the terrain) is made from the relaxed solution, and the
smooth problem that remains is solved. The cell is the one under the foot, unless it is
steeper than ``max_slope`` (an edge ramp: no stance can push on it) and a flatter cell lies
within ``reach``: the nearest such cell then.
"""

from __future__ import annotations

import math

import numpy as np

from ciplan.model.srb import LAYOUT
from ciplan.terrain import Terrain

CELL_MARGIN = 1e-3
"""How far inside its cell's kink lines a fixed foothold stays, m."""

REACH = 0.05
"""How far (m) a stance on a too-steep cell may be moved to a flatter neighbouring cell."""


def stance_phases(modes: np.ndarray) -> list[tuple[int, int, int]]:
    """(foot, first step, end step) of every run of stance steps in binary modes (N, 4)."""
    phases = []
    for foot in range(modes.shape[1]):
        column = np.concatenate(([0], modes[:, foot] > 0.5, [0])).astype(int)
        changes = np.flatnonzero(np.diff(column))
        phases += [(foot, int(a), int(b)) for a, b in zip(changes[::2], changes[1::2])]
    return phases


def _slope(terrain: Terrain, x: float, y: float) -> float:
    normal = np.asarray(terrain.faces().normal(np.array([x]), np.array([y]))).reshape(3)
    return float(math.hypot(normal[0], normal[1]) / normal[2])


def _inside(cell: tuple[float, float], value: float, margin: float) -> float:
    """``value`` moved inside [lo + margin, hi − margin] (the middle if the cell is narrower)."""
    lo, hi = cell[0] + margin, cell[1] - margin
    return 0.5 * (cell[0] + cell[1]) if lo > hi else min(max(value, lo), hi)


def foothold_cell(terrain: Terrain, x: float, y: float, max_slope: float,
                  reach: float = REACH, margin: float = CELL_MARGIN):
    """The smooth cell ((x_lo, x_hi), (y_lo, y_hi)) a stance at (x, y) m is held in."""

    def nearest(cell):
        """Distance (m) from (x, y) to the cell's held part, and the slope there."""
        px, py = _inside(cell[0], x, margin), _inside(cell[1], y, margin)
        return math.hypot(px - x, py - y), _slope(terrain, px, py)

    max_slope = max_slope * (1 + 1e-6)  # a face exactly as steep as the limit still counts
    here = terrain.smooth_cell(x, y)
    if nearest(here)[1] <= max_slope:
        return here
    neighbours = {terrain.smooth_cell(x + dx, y + dy)
                  for dx in (-reach, 0.0, reach) for dy in (-reach, 0.0, reach)}
    flatter = [(distance, cell) for cell in neighbours
               for distance, slope in [nearest(cell)] if slope <= max_slope and distance <= reach]
    return min(flatter)[1] if flatter else here


def is_valley(terrain: Terrain, axis: int, line: float, at: float) -> bool:
    """True when the kink line ``axis`` = ``line`` (m) is concave at the other coordinate
    ``at``: the slope across it increases, so a round foot near it touches the rising face."""
    step = 1e-4
    point = lambda value: (value, at) if axis == 0 else (at, value)  # noqa: E731
    heights = [float(terrain.height(*point(line + offset))) for offset in (-2 * step, -step,
                                                                             step, 2 * step)]
    return (heights[3] - heights[2]) - (heights[1] - heights[0]) > 1e-9


def held_interval(lo: float, hi: float, margins: tuple[float, float]) -> tuple[float, float]:
    """The part of a cell's side [lo, hi) m a foothold is held in: ``margins`` (m) inside its
    lower and upper kink lines where the cell is wide enough for them and 1 cm more, else
    ``CELL_MARGIN`` inside, else (a cell narrower than that) its middle."""
    for low, high in (margins, (CELL_MARGIN, CELL_MARGIN)):
        low, high = max(low, CELL_MARGIN), max(high, CELL_MARGIN)
        slack = 0.01 if max(low, high) > CELL_MARGIN else 0.0
        if hi - lo > low + high + slack:
            return lo + low, hi - high
    middle = 0.5 * (lo + hi)
    return middle, middle


def foothold_bounds(terrain: Terrain, states: np.ndarray, modes: np.ndarray, max_slope: float,
                    edge_margin: float = CELL_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lb, ub), each (nx, N+1), that hold every stance foot in its smooth cell.

    ``states`` (nx, N+1) is the solution the cells are read from, ``modes`` (N, 4) the fixed
    binary modes. A stance on steps a..b−1 constrains the foot at knots a+1..b (conditions
    (28)-(29) act on the state after the step); knot 0 is the fixed start and stays free
    here. ``edge_margin`` (m, the foot's radius) keeps a foothold that far from the cell's
    concave kink lines (``is_valley``, ``held_interval``): a round foot standing there would
    touch the rising face beside it; at a convex edge (a step's top) its contact point stays
    on the face, so the hold is only ``CELL_MARGIN`` there. Rows other than the stance feet's
    x and y are unbounded.
    """
    n_knots = states.shape[1]
    lb = np.full((LAYOUT.nx, n_knots), -np.inf)
    ub = np.full((LAYOUT.nx, n_knots), np.inf)
    for foot, first, end in stance_phases(modes):
        rows = LAYOUT.foot(foot, LAYOUT.foot_position)
        knots = slice(first + 1, end + 1)
        # where the stance stands: the start itself for a stance from the start, else the
        # mean over its knots (a foot at rest stands still; a solve that stalled may not)
        stands = slice(0, 1) if first == 0 else knots
        x, y = states[rows.start:rows.start + 2, stands].mean(axis=1)
        cell = foothold_cell(terrain, float(x), float(y), max_slope)
        for offset, side in enumerate(cell):
            other = float(y if offset == 0 else x)
            margins = tuple(edge_margin if np.isfinite(line) and is_valley(terrain, offset, line,
                                                                           other) else 0.0
                            for line in side)
            lo, hi = held_interval(*side, margins)
            lb[rows.start + offset, knots] = lo
            ub[rows.start + offset, knots] = hi
    return lb, ub
