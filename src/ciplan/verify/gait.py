"""Gait figures of a contact table: phases, shortest swing and stance, an ASCII diagram."""

from __future__ import annotations

import numpy as np

from ciplan.errors import InputError
from ciplan.robots import FOOT_NAMES


def phases(column: np.ndarray) -> list[tuple[bool, int, int]]:
    """Run-length encoding of a boolean sequence: [(value, start, stop)] with stop exclusive."""
    runs, start = [], 0
    for k in range(1, len(column) + 1):
        if k == len(column) or column[k] != column[start]:
            runs.append((bool(column[start]), start, k))
            start = k
    return runs


def interior_phases(column: np.ndarray, dt: np.ndarray) -> list[tuple[bool, int, float]]:
    """(stance?, first interval, duration in s) of the phases that neither start at the first
    interval nor end at the last: the horizon cuts the others short, so their length says
    nothing about the gait."""
    n = len(column)
    return [(value, a, float(dt[a:b].sum())) for value, a, b in phases(column) if a > 0 and b < n]


def gait_statistics(contact: np.ndarray, t: np.ndarray) -> dict:
    """Gait figures from a contact table (N, 4) (True = stance in interval k) and times.

    ``t`` is the plan's time grid (N+1,). Phase durations are sums of interval lengths.
    Shortest swing/stance only count *interior* phases (see :func:`interior_phases`); the
    phases touching the horizon ends are reported as ``first_phase`` / ``last_phase``. None
    when a foot has no interior phase of that kind.
    """
    contact = np.asarray(contact, dtype=bool)
    t = np.asarray(t, dtype=float)
    n = contact.shape[0]
    if len(t) != n + 1:
        raise InputError(f"gait_statistics: {len(t)} times for {n} intervals")
    dt = np.diff(t)
    total = float(t[-1] - t[0])
    feet = {}
    for i, name in enumerate(FOOT_NAMES):
        runs = phases(contact[:, i])
        interior = interior_phases(contact[:, i], dt)
        swings = [d for stance, _, d in interior if not stance]
        stances = [d for stance, _, d in interior if stance]
        feet[name] = {
            "switches": len(runs) - 1,
            "shortest_swing_s": min(swings) if swings else None,
            "shortest_stance_s": min(stances) if stances else None,
            "duty_factor": float(dt[contact[:, i]].sum() / total),
            "first_phase": "stance" if runs[0][0] else "swing",
            "last_phase": "stance" if runs[-1][0] else "swing",
        }
    in_contact = contact.sum(axis=1)
    k_min = int(np.argmin(in_contact))
    return {"feet": feet, "fewest_feet_in_contact": int(in_contact[k_min]),
            "fewest_feet_at_k": k_min}


def gait_ascii(contact_bool: np.ndarray, t: np.ndarray, width: int = 80) -> str:
    """A gait diagram: one row per foot (LH, RH, LF, RF), '█' stance, '·' swing.

    ``contact_bool`` is (N, 4), one row per interval; ``t`` the time grid (N+1,) (or (N,)).
    With more than ``width`` (≤ 80) intervals, each column covers a block of consecutive
    intervals and shows stance when at least half of them are stance.
    """
    contact = np.asarray(contact_bool, dtype=bool)
    t = np.asarray(t, dtype=float)
    n = contact.shape[0]
    columns = min(n, max(1, min(int(width), 80)))
    edges = np.linspace(0, n, columns + 1).round().astype(int)
    rows = []
    for i, name in enumerate(FOOT_NAMES):
        cells = ["█" if contact[a:b, i].mean() >= 0.5 else "·"
                 for a, b in zip(edges[:-1], edges[1:])]
        rows.append(f"{name}  {''.join(cells)}")
    start, stop = f"{t[0]:.2f} s", f"{t[-1]:.2f} s"
    axis = start + " " * max(1, columns - len(start) - len(stop)) + stop
    rows.append(f"    {axis}")
    return "\n".join(rows)
