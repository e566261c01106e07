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
smooth problem that remains is solved. The cell is the one under the foot, unless no stance
can stand on it: steeper than ``max_slope`` (an edge ramp: no stance can push on it), where a
flatter cell within ``REACH`` is taken, or lower than the foot can reach from the base (the
bottom of a gap), where the nearest cell within ``GAP_REACH`` that is neither is taken.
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

GAP_REACH = 0.3
"""How far (m) a stance over ground out of the leg's reach may be moved to ground within it
(beyond an edge of a gap: TOWR's gap is 0.5 m wide)."""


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
                  lowest: float = -math.inf, margin: float = CELL_MARGIN):
    """The smooth cell ((x_lo, x_hi), (y_lo, y_hi)) a stance at (x, y) m is held in: the one
    under it if a stance can stand there (slope at most ``max_slope``, height at least
    ``lowest`` m), else the nearest one that can (within ``REACH`` of a steep cell, within
    ``GAP_REACH`` of a too low one), else the one under it."""

    def held_point(cell):
        return _inside(cell[0], x, margin), _inside(cell[1], y, margin)

    def reachable(cell) -> bool:
        return float(terrain.height(*held_point(cell))) >= lowest

    def standable(cell) -> bool:
        return _slope(terrain, *held_point(cell)) <= max_slope and reachable(cell)

    def distance(cell) -> float:
        px, py = held_point(cell)
        return math.hypot(px - x, py - y)

    max_slope = max_slope * (1 + 1e-6)  # a face exactly as steep as the limit still counts
    here = terrain.smooth_cell(x, y)
    if standable(here):
        return here
    radius = REACH if reachable(here) else GAP_REACH
    offsets = np.linspace(-radius, radius, 2 * math.ceil(radius / REACH - 1e-9) + 1)
    neighbours = {terrain.smooth_cell(x + dx, y + dy) for dx in offsets for dy in offsets}
    options = [(distance(cell), cell) for cell in neighbours
               if standable(cell) and distance(cell) <= radius]
    return min(options)[1] if options else here


def slope_jump(terrain: Terrain, axis: int, line: float, at: float) -> float:
    """The change of the terrain's slope across the kink line ``axis`` = ``line`` (m) at the
    other coordinate ``at``, in the direction of increasing ``axis`` (positive: concave)."""
    step = 1e-4
    point = lambda value: (value, at) if axis == 0 else (at, value)  # noqa: E731
    heights = [float(terrain.height(*point(line + offset))) for offset in (-2 * step, -step,
                                                                             step, 2 * step)]
    return ((heights[3] - heights[2]) - (heights[1] - heights[0])) / step


def is_valley(terrain: Terrain, axis: int, line: float, at: float) -> bool:
    """True when the kink line ``axis`` = ``line`` (m) is concave at the other coordinate
    ``at``: the slope across it increases, so a round foot near it touches the rising face."""
    return slope_jump(terrain, axis, line, at) > 1e-5


FRAME_TILT = 0.05
"""Largest difference (slope, ≈ 3°) between the contact frame's surface and the face a held
foothold stands on (``frame_margin``)."""


def frame_margin(terrain: Terrain, axis: int, line: float, at: float) -> float:
    """How far (m) from the kink line a foothold must stand for its contact frame to be its
    face's own within ``FRAME_TILT``.

    The contact frame's normal is the surface's blended over σ = ``terrain.frame_smoothing``
    (``surface.FRAME_SMOOTHING``): at a distance d beside a kink where the slope jumps by Δ,
    the blend's slope differs from the face's by Δ·s(−d/σ) (s the logistic function, the
    derivative of the softplus), within FRAME_TILT from d = σ·ln(Δ/FRAME_TILT − 1): 2.4 cm
    beside a 0.2 m step's 3 cm edge ramp, 5 mm at a 10° ramp's foot. Measured on a 0.2 m
    step (1.2 m in 3 s): a foothold held 1 mm inside the top's convex edge stood 3.5 mm from
    it, where the frame's normal leant 65° back (the friction cone of μ = 0.7 then excludes
    any upward push); the foot carried nothing until it slid 6 mm onto the top, and the held
    solve stopped at its cap 2.9e-3 off.
    """
    sigma = max(terrain.smoothing, terrain.frame_smoothing)
    jump = abs(slope_jump(terrain, axis, line, at))
    if sigma <= 0 or jump <= 2 * FRAME_TILT:
        return 0.0
    return sigma * math.log(jump / FRAME_TILT - 1)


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
                    edge_margin: float = CELL_MARGIN, reach: float = math.inf
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lb, ub), each (nx, N+1), that hold every stance foot in its smooth cell.

    ``states`` (nx, N+1) is the solution the cells are read from, ``modes`` (N, 4) the fixed
    binary modes. A stance on steps a..b−1 constrains the foot at knots a+1..b (conditions
    (28)-(29) act on the state after the step); knot 0 is the fixed start and stays free
    here. ``edge_margin`` (m, the foot's radius) keeps a foothold that far from the cell's
    concave kink lines (``is_valley``, ``held_interval``): a round foot standing there would
    touch the rising face beside it; at a convex edge (a step's top) its contact point stays
    on the face. At either, a foothold also stays where its contact frame is its face's own
    (``frame_margin``), else ``CELL_MARGIN`` inside. ``reach`` (m): the farthest a
    foot can be from the CoM; terrain lower than that below the stance's mean base height is
    out of reach (``foothold_cell``). Rows other than the stance feet's x and y are unbounded.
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
        base_height = states[LAYOUT.base_position.start + 2, stands].mean()
        cell = foothold_cell(terrain, float(x), float(y), max_slope, float(base_height - reach))
        for offset, side in enumerate(cell):
            other = float(y if offset == 0 else x)
            margins = tuple(max(edge_margin if is_valley(terrain, offset, line, other) else 0.0,
                                frame_margin(terrain, offset, line, other))
                            if np.isfinite(line) else 0.0 for line in side)
            lo, hi = held_interval(*side, margins)
            lb[rows.start + offset, knots] = lo
            ub[rows.start + offset, knots] = hi
    return lb, ub
