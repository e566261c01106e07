"""Swing paths over the terrain's edges, exactly: crossings found and held, as cuts.

Between two grid points a foot moves on a straight segment (the plan's own interpolation).
MR constrains the segment's gap at every eighth (``SWING_PATH_SAMPLES``); between samples it
can still cut through a ridge of the terrain (the top edge of a step), by at most the change
of slope times an eighth of the segment over four (measured: 1.6 mm through a 0.1 m step's
edge, which the verifier rejects). On a face where the height is affine the gap along a
segment is affine too, so its lowest point is an end or a kink crossing: a segment that
crosses the kink line a·p = c (a = e_x or e_y) between d0 = a·p0 − c ≤ 0 and d1 = a·p1 − c ≥ 0
is above the terrain there exactly when

    (z0 − h_c)·d1 − (z1 − h_c)·d0 ≥ 0          (= (d1 − d0)·(gap at the crossing))

with h_c the terrain height on the line at the crossing (plus ``CUT_MARGIN``; where the terrain
jumps at the line, a footprint bound without an edge ramp, the higher side's: ``line_height``).
This is smooth in the states (no division, no kink), so it is imposed as a cut: after a
fixed-mode solve the crossings of every segment are checked against the terrain as written
(``edge_dips``); a segment that dips
gets the cut of its worst crossing, together with d0 ≤ 0 ≤ d1 (the crossing is held, as the
footholds are), and the problem is solved again from where it was. Each (foot, step) has one
cut slot, built once with the problem and switched by parameters.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ciplan.model.srb import LAYOUT, N_FEET
from ciplan.robots import FOOT_NAMES
from ciplan.terrain import Terrain
from ciplan.transcription.nlp import NLPBuilder

DIP_TOLERANCE = 1e-7
"""A crossing lower than this below the terrain (m) gets a cut."""

CUT_MARGIN = 1e-6
"""How far above the edge (m) a cut holds the crossing: the solver meets the cut row to its
tolerance (1e-8) in the product form, which is a gap of 1e-8/(d1 − d0), up to ~5e-7 m for a
2 cm crossing; the margin keeps that residue above the terrain."""

CROSSING_HEIGHT_WINDOW = 0.02
"""h_c is the highest terrain on the kink line within this distance (m) of the crossing, so a
cut stays valid while the re-solve moves the crossing along the line a little."""


CUT_ROWS = ("crossing_starts_before", "crossing_ends_after", "path_over_edge")

JUMP_SIDE = 1e-9
"""How far (m) to either side of a kink line ``line_height`` looks for the two sides' heights."""


def line_height(terrain: Terrain, x, y, axis: int) -> np.ndarray:
    """The terrain height on a kink line (axis 0: x = const, 1: y = const), m: the higher of the
    heights just either side of it. Where the terrain is continuous that is the height there;
    where it jumps (a ramp's or an unramped box's footprint bound: the V trough's ends) a foot
    crossing the line must clear the higher side, while the height on the line is only one
    side's (footprints are [min, max)): crossing into the trough at x = 1 a foot at y = 0.25
    would be judged against the trough's −0.3 m, not the ground's 0 m just before it."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    shift = np.array([JUMP_SIDE, 0.0] if axis == 0 else [0.0, JUMP_SIDE])
    return np.maximum(terrain.height(x - shift[0], y - shift[1]),
                      terrain.height(x + shift[0], y + shift[1]))


def edge_cut_rows(p0, p1, slot) -> tuple:
    """The three rows (each ≥ 0) of cut slots ``slot`` (5, K: a_x, a_y, c, h_c, active) on
    segments p0 → p1 (3, K): −d0, d1 and (z0 − h_c)·d1 − (z1 − h_c)·d0, times ``active``."""
    a, c, h_c, active = slot[0:2, :], slot[2, :], slot[3, :], slot[4, :]
    d0 = ca.sum1(a * p0[0:2, :]) - c
    d1 = ca.sum1(a * p1[0:2, :]) - c
    return (-active * d0, active * d1,
            active * ((p0[2, :] - h_c) * d1 - (p1[2, :] - h_c) * d0))


def add_edge_cuts(builder: NLPBuilder, X: ca.MX) -> None:
    """The cut slots of every foot and step: parameters ``edge_cut`` (5, 4N) holding, per
    slot, (a_x, a_y, c, h_c, active) with slot index foot + 4·step, and the constraint rows."""
    n_steps = X.size2() - 1
    cuts = builder.parameter("edge_cut", 5, N_FEET * n_steps, 0.0)
    rows = {name: [] for name in CUT_ROWS}
    for i in range(N_FEET):
        position = LAYOUT.foot(i, LAYOUT.foot_position)
        for name, row in zip(CUT_ROWS, edge_cut_rows(X[position, :-1], X[position, 1:],
                                                     cuts[:, i::N_FEET])):
            rows[name].append(row)
    for name, parts in rows.items():
        builder.constraint(name, ca.vertcat(*parts), lb=0.0, ub=np.inf, grid="step",
                           labels=FOOT_NAMES)


def segment_dips(terrain: Terrain, p0: np.ndarray, p1: np.ndarray) -> dict[int, tuple]:
    """Kink-line crossings of straight segments p0 → p1 (K, 3) that pass below the terrain as
    written: {segment: (axis, c, gap)} with the lowest crossing of each dipping segment
    (axis 0: the line x = c, 1: y = c; gap < 0 in m)."""
    dips = {}
    for axis, lines in enumerate(terrain.kink_lines):
        for c in lines:
            d0, d1 = p0[:, axis] - c, p1[:, axis] - c
            crossing = np.flatnonzero(d0 * d1 < 0)
            if crossing.size == 0:
                continue
            s = d0[crossing] / (d0[crossing] - d1[crossing])
            point = p0[crossing] + s[:, None] * (p1[crossing] - p0[crossing])
            point[:, axis] = c
            gaps = point[:, 2] - line_height(terrain, point[:, 0], point[:, 1], axis)
            for segment, gap in zip(crossing, gaps):
                if gap < -DIP_TOLERANCE and gap < dips.get(int(segment), (0, 0, 0.0))[2]:
                    dips[int(segment)] = (axis, float(c), float(gap))
    return dips


def edge_dips(terrain: Terrain, states: np.ndarray) -> dict[tuple[int, int], tuple]:
    """Kink-line crossings of the feet's segments that pass below the terrain as written.

    ``states`` (nx, N+1). Returns {(foot, step): (axis, c, gap)} with the lowest crossing of
    each dipping segment (:func:`segment_dips`).
    """
    dips = {}
    for i in range(N_FEET):
        position = LAYOUT.foot(i, LAYOUT.foot_position)
        path = states[position].T
        dips.update({(i, step): dip for step, dip in
                     segment_dips(terrain, path[:-1], path[1:]).items()})
    return dips


def cut_slot(terrain: Terrain, start: np.ndarray, end: np.ndarray, axis: int,
             c: float) -> np.ndarray:
    """The cut slot (a_x, a_y, c, h_c, active) (5,) that holds the crossing of the line
    (``axis``, c) inside the segment start → end (3,) and above the edge there: the line is
    oriented so that the segment goes from its negative to its positive side."""
    sign = 1.0 if end[axis] >= start[axis] else -1.0
    span = max(abs(end[axis] - start[axis]), 1e-12)
    s = min(max(abs(c - start[axis]) / span, 0.0), 1.0)
    along = 1 - axis
    middle = start[along] + s * (end[along] - start[along])
    window = middle + np.linspace(-CROSSING_HEIGHT_WINDOW, CROSSING_HEIGHT_WINDOW, 9)
    on_line = np.full_like(window, c)
    xy = (on_line, window) if axis == 0 else (window, on_line)
    normal = np.zeros(2)
    normal[axis] = sign
    edge_height = float(np.max(line_height(terrain, *xy, axis)))
    return np.array([*normal, sign * c, edge_height + CUT_MARGIN, 1.0])


def cut_parameters(terrain: Terrain, states: np.ndarray,
                   cuts: dict[tuple[int, int], tuple[int, float]]) -> np.ndarray:
    """The ``edge_cut`` parameter (5, 4N) for held crossings {(foot, step): (axis, c)}
    (:func:`cut_slot` of each)."""
    n_steps = states.shape[1] - 1
    values = np.zeros((5, N_FEET * n_steps))
    for (foot, step), (axis, c) in cuts.items():
        position = LAYOUT.foot(foot, LAYOUT.foot_position)
        values[:, foot + N_FEET * step] = cut_slot(terrain, states[position, step],
                                                   states[position, step + 1], axis, c)
    return values
