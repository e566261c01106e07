"""Constraint rows that only bound one free variable, handed to IPOPT as that variable's bounds.

Once the contact modes are fixed (a fixed gait, MR's fixed-mode re-solve), many of MR's gated
conditions (27)-(29) bound a single variable: ``f_z − M·z ≤ 0`` with z fixed is an upper
bound on f_z, the foot's gap with z = 1 a bound on its height, the slip rows bounds on its
velocity, and a friction-pyramid row of a foot whose f_z is fixed a bound on f_x or f_y.
IPOPT would carry each as a constraint row with a slack, a row and a multiplier of the KKT
system; as bounds they cost nothing, and a variable bounded from both sides to one value
leaves the problem (IPOPT's ``fixed_variable_treatment = make_parameter``). Measured on the
fixed trot of (1, 0, 0) in 2 s (docs/speed.md): 1230 of 4412 rows go, 454 more variables
become fixed, the swing feet no longer carry redundant active rows (f = 0 by f_z ≤ 0, the
pyramid and f_z ≥ 0), and the CPU time per IPOPT iteration halves.

A row qualifies when, with the fixed variables at their values, exactly one free variable
has a Jacobian entry in it and that entry does not depend on any free variable (so the row
is affine in it): g_i = a·x_j + c, lbg_i ≤ g_i ≤ ubg_i becomes a bound on x_j. A row with
no free variable at all is dropped when it holds. Rows whose bound would cross the
variable's other bound are kept (IPOPT then reports the infeasibility as before). The
constraint rows themselves stay in the problem's reports: violations are measured on the
full g.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

EQUAL_BOUNDS = 1e-12
"""Relative gap below which two crossing bounds are taken as one value (rounding)."""


@dataclass(frozen=True)
class JacobianStructure:
    """Which variables each Jacobian entry's value depends on (computed once per build).

    ``rows``, ``cols``: the row and column of each structural nonzero of the constraint
    Jacobian, in its nonzero order; ``depends_entry``, ``depends_variable``: pairs (entry
    index, variable) for every variable the entry's value depends on."""

    n_constraints: int
    rows: np.ndarray
    cols: np.ndarray
    depends_entry: np.ndarray
    depends_variable: np.ndarray

    @classmethod
    def of(cls, jac_g: ca.Function, dependency: ca.Sparsity) -> JacobianStructure:
        """From the solver's ``nlp_jac_g`` (outputs g and its Jacobian) and the sparsity of
        d vec(J)/dx (``jac_g.jac_sparsity(1, 0)``; rows are the dense, column-major indices
        of J's entries)."""
        sparsity = jac_g.sparsity_out(1)
        rows, cols = (np.asarray(v, dtype=np.int64) for v in sparsity.get_triplet())
        m = sparsity.size1()
        dense_rows, variables = (np.asarray(v, dtype=np.int64) for v in dependency.get_triplet())
        dense = rows + m * cols
        order = np.argsort(dense)
        entries = order[np.searchsorted(dense, dense_rows, sorter=order)]
        return cls(m, rows, cols, entries, variables)


@dataclass(frozen=True)
class RowBounds:
    """A problem with its single-variable rows made bounds: the rows handed to the solver,
    the tightened variable bounds, and per variable the row that set its lower and its upper
    bound (−1: its own bound) with that row's coefficient a (g = a·x + c), to map multipliers."""

    keep: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lower_row: np.ndarray
    lower_coefficient: np.ndarray
    upper_row: np.ndarray
    upper_coefficient: np.ndarray
    n_constraints: int

    @property
    def removed(self) -> int:
        return self.n_constraints - self.keep.size

    def _removed_product(self, structure: JacobianStructure, jacobian: np.ndarray,
                         lam_g: np.ndarray) -> np.ndarray:
        """J_removedᵀ·λ_removed: what the removed rows add to the gradient of the Lagrangian
        (``jacobian``: the Jacobian's nonzeros at the point)."""
        removed = np.ones(self.n_constraints, dtype=bool)
        removed[self.keep] = False
        entries = removed[structure.rows]
        return np.bincount(structure.cols[entries],
                           weights=jacobian[entries] * lam_g[structure.rows[entries]],
                           minlength=self.lbx.size)

    def solver_multipliers(self, structure: JacobianStructure, jacobian: np.ndarray,
                           lam_x: np.ndarray, lam_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The full problem's multipliers as the reduced problem's (for a warm start): the
        removed rows' part of ∇f + Jᵀλ_g + λ_x = 0 moves to λ_x."""
        lam_g = np.asarray(lam_g, dtype=float)
        return (np.asarray(lam_x, dtype=float) + self._removed_product(structure, jacobian, lam_g),
                lam_g[self.keep])

    def full_multipliers(self, structure: JacobianStructure, jacobian: np.ndarray,
                         lam_x: np.ndarray, lam_g_kept: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reduced problem's multipliers as the full problem's: the multiplier of a bound
        that a row set moves to the row (λ_g = λ_x / a), and λ_x = −(∇f + Jᵀλ_g) again with
        every row (the fixed variables' multipliers change with the rows they appear in).
        CasADi's signs: λ_x > 0 at an active upper bound, < 0 at a lower one."""
        lam_x = np.asarray(lam_x, dtype=float)
        lam_g = np.zeros(self.n_constraints)
        lam_g[self.keep] = lam_g_kept
        lower = self.lower_row >= 0
        upper = (self.upper_row >= 0) & (self.upper_row != self.lower_row)
        both = lower & (self.upper_row == self.lower_row)
        for rows, coefficients, side, active in (
                (self.lower_row, self.lower_coefficient, lower, (lam_x < 0) | both),
                (self.upper_row, self.upper_coefficient, upper, lam_x > 0)):
            moved = side & active
            lam_g[rows[moved]] = lam_x[moved] / coefficients[moved]
        return lam_x - self._removed_product(structure, jacobian, lam_g), lam_g


def row_bounds(structure: JacobianStructure, jac_g: ca.Function, x: np.ndarray, p: np.ndarray,
               lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> RowBounds | None:
    """The rows of g that bound one free variable at the fixed variables' values, as bounds;
    None when no row qualifies (``x``: any point; its fixed entries are set to their values)."""
    fixed = lbx == ubx
    free_entry = ~fixed[structure.cols]
    free_count = np.bincount(structure.rows[free_entry], minlength=structure.n_constraints)
    varies = np.zeros(structure.rows.size, dtype=bool)
    varies[structure.depends_entry[~fixed[structure.depends_variable]]] = True
    candidates = np.flatnonzero(free_entry & ~varies & (free_count[structure.rows] == 1))
    constant_rows = np.flatnonzero(free_count == 0)
    if candidates.size == 0 and constant_rows.size == 0:
        return None
    x = np.where(fixed, lbx, x)
    g, jacobian = jac_g(x, p)
    g = np.asarray(g).ravel()
    values = np.asarray(ca.DM(jacobian).nonzeros())
    lbx, ubx = lbx.copy(), ubx.copy()
    lower_row, upper_row = np.full(lbx.size, -1), np.full(lbx.size, -1)
    lower_coefficient, upper_coefficient = np.ones(lbx.size), np.ones(lbx.size)
    removed = []
    for entry in candidates:
        row, variable, a = structure.rows[entry], structure.cols[entry], values[entry]
        if a == 0.0:
            continue
        offset = g[row] - a * x[variable]
        low, high = sorted(((lbg[row] - offset) / a, (ubg[row] - offset) / a))
        new_low, new_high = max(lbx[variable], low), min(ubx[variable], high)
        if new_low > new_high:
            if new_low - new_high > EQUAL_BOUNDS * max(1.0, abs(new_low)):
                continue  # infeasible: the row stays, and the solver reports it
            new_low = new_high = 0.5 * (new_low + new_high)
        if low >= lbx[variable]:
            lower_row[variable], lower_coefficient[variable] = row, a
        if high <= ubx[variable]:
            upper_row[variable], upper_coefficient[variable] = row, a
        lbx[variable], ubx[variable] = new_low, new_high
        removed.append(row)
    holds = (g[constant_rows] >= lbg[constant_rows]) & (g[constant_rows] <= ubg[constant_rows])
    removed = np.union1d(np.asarray(removed, dtype=np.int64), constant_rows[holds])
    if removed.size == 0:
        return None
    keep = np.setdiff1d(np.arange(structure.n_constraints), removed)
    return RowBounds(keep, lbx, ubx, lower_row, lower_coefficient, upper_row, upper_coefficient,
                     structure.n_constraints)
