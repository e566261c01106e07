"""A structured NLP: every constraint and cost term is one SX function mapped over instances.

The polishing NLP repeats a few small functions (an RK4 step, an interval's contact rows, the
final node's goal rows) hundreds of times. CasADi differentiates a mapped call inside an MX
graph by directional derivatives, one per colour of the Jacobian's sparsity (about as many as
one instance has inputs), so the Jacobian and the Hessian cost hundreds of function
evaluations. Here each block's Jacobian and Hessian are built once in SX (sparse, simplified),
mapped over its instances, and scattered into the NLP's matrices; the NLP solver receives
them as its ``jac_g`` and ``hess_lag`` functions.

A block is ``F(v, p) -> (c, r)``: ``v`` its variables (gathered from the NLP's ``w`` by an
index table), ``p`` numeric parameters of the instance, ``c`` constraint rows (placed in ``g``
by a second index table, so that rows of different blocks can interleave stage by stage, as
a structure-exploiting solver needs) and ``r`` residuals whose squares are summed in the cost.

Two NLPs are built from blocks: the polish's (:class:`StructuredNLP`, blocks only) and the
expanded problems of :class:`ciplan.transcription.nlp.NLPBuilder` (MR's and MD's), whose
mapped constraint groups are blocks and whose other rows and cost are one SX function of
their own; both scatter each block's mapped derivatives with :func:`block_derivatives` and
:func:`assemble`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass
class Block:
    """One SX function over its instances (see the module docstring)."""

    function: ca.Function
    """``(v, p) -> (c, r)``, SX."""
    variables: np.ndarray
    """(len(v), instances) indices into w."""
    parameters: np.ndarray
    """(len(p), instances) numbers."""
    rows: np.ndarray
    """(len(c), instances) indices into g."""
    derivatives: Callable | None = None
    """``(v, p, σ, λ) -> (∂c/∂v, ∇²_v (σ Σ r² + λᵀc))`` as SX expressions, when the block
    knows a cheaper way than differentiating ``function`` (None: CasADi's AD of it)."""

    @property
    def instances(self) -> int:
        return self.variables.shape[1]


class StructuredNLP:
    """The NLP of a list of blocks over variables ``w`` (``n_w`` values); the blocks' row
    tables together must cover the rows of ``g`` once each."""

    def __init__(self, blocks: list[Block], n_w: int):
        self.blocks, self.n_w = blocks, n_w
        w = ca.MX.sym("w", n_w)
        self.w = w
        constraints, residuals = [], []
        for block in blocks:
            # rows and residuals as two functions: the cost then evaluates only what its
            # residuals need (not, say, an RK4 step's inverse dynamics)
            rows, residual = _split(block.function)
            v, p = gather(w, block.variables), ca.DM(block.parameters)
            constraints.append(ca.vec(rows.map(block.instances)(v, p)))
            residuals.append(ca.vec(residual.map(block.instances)(v, p)))
        placed = np.concatenate([b.rows.T.ravel() for b in blocks])
        self.n_g = len(placed)
        if not np.array_equal(np.sort(placed), np.arange(self.n_g)):
            raise ValueError("the blocks' row tables do not cover the constraint rows once each")
        self.g = ca.vertcat(*constraints)[np.argsort(placed).tolist()]
        self.residual = ca.vertcat(*residuals)
        self.f = ca.sumsqr(self.residual)

    def derivative_functions(self, solver: str = "ipopt", rows: np.ndarray | None = None
                             ) -> dict:
        """The Jacobian and Hessian functions as nlpsol options for `solver`.

        IPOPT takes ``jac_g`` and ``hess_lag`` (upper triangle) options; FATROP and CasADi's
        ``sqpmethod`` have no such options, but take the same functions (the Hessian full,
        with the outputs each expects) under their internal names through the ``cache``
        option. `rows` (IPOPT only): the rows of ``g`` the solver sees, in order (default:
        all); the others are left out of its constraints, Jacobian and Hessian.
        """
        w, p = self.w, ca.MX.sym("p", 0)
        rows = np.arange(self.n_g) if rows is None else np.asarray(rows, int)
        if solver != "ipopt" and len(rows) != self.n_g:
            raise ValueError(f"only IPOPT's functions can leave rows out, not {solver}'s")
        lam_f, lam_seen = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", len(rows))
        # the multipliers of every row, zero for those the solver does not see
        lam_g = ca.mtimes(ca.DM(ca.Sparsity.triplet(self.n_g, len(rows), rows.tolist(),
                                                    list(range(len(rows)))), 1.0), lam_seen)
        parts = [block_derivatives(block, w, lam_f, lam_g) for block in self.blocks]
        jac = assemble([jac for jac, _, _ in parts], (self.n_g, self.n_w))
        upper = solver == "ipopt"
        hess = assemble([hess for _, hess, _ in parts], (self.n_w, self.n_w), upper=upper)
        if upper:
            grad = assemble([grad for _, _, grad in parts], (self.n_w, 1))
            seen = rows.tolist()
            return {"jac_g": ca.Function("polish_jac_g", [w, p], [self.g[seen], jac[seen, :]]),
                    "grad_f": ca.Function("polish_grad_f", [w, p], [self.f, ca.densify(grad)]),
                    "hess_lag": ca.Function("polish_hess_lag", [w, p, lam_f, lam_seen],
                                            [hess])}
        if solver == "sqpmethod":
            return {"cache": {
                "nlp_jac_fg": ca.Function("nlp_jac_fg", [w, p], [self.f, ca.gradient(self.f, w),
                                                                  self.g, jac]),
                "nlp_hess_l": ca.Function("nlp_hess_l", [w, p, lam_f, lam_seen], [hess])}}
        gradient = lam_f * ca.gradient(self.f, w) + ca.mtimes(jac.T, lam_g)
        return {"cache": {
            "nlp_jac_g": ca.Function("nlp_jac_g", [w, p], [self.g, jac]),
            "nlp_hess_l": ca.Function("nlp_hess_l", [w, p, lam_f, lam_seen], [gradient, hess])}}


@dataclass
class Scattered:
    """Nonzeros of a sparse matrix: ``values`` (an MX column) and each one's place."""

    values: ca.MX
    rows: np.ndarray
    cols: np.ndarray


def gather(w, variables: np.ndarray):
    """The entries ``variables`` (n, instances) of the column ``w``, as an (n, instances) MX."""
    n_v, count = variables.shape
    return ca.reshape(w[variables.T.ravel().tolist()], n_v, count)


def block_derivatives(block: Block, w, lam_f, lam_g, reverse: bool = False
                      ) -> tuple[Scattered, Scattered, Scattered]:
    """The block's constraint Jacobian, its part of the Lagrangian's Hessian (the cost weighted
    by ``lam_f``, the rows by their multipliers in ``lam_g``, a column over every row of g)
    and its cost gradient, each built once in SX for one instance, mapped over the instances
    at ``w`` and placed in the NLP's matrices. ``reverse``: the Jacobian in reverse mode
    (else CasADi's choice of mode)."""
    f = block.function
    symbol = ca.MX if f.is_a("MXFunction") else ca.SX
    v, q = symbol.sym("v", f.size1_in(0)), symbol.sym("p", f.size1_in(1))
    c, r = f(v, q)
    n_c, count = c.numel(), block.instances
    sigma, lam = symbol.sym("sigma"), symbol.sym("lam", n_c)
    if block.derivatives is None:
        jac = _reverse_jacobian(c, v, q) if reverse else ca.jacobian(c, v)
        hess = ca.hessian(sigma * ca.sumsqr(r) + ca.dot(lam, c), v)[0]
    else:
        jac, hess = block.derivatives(v, q, sigma, lam)
    v_all, q_all = gather(w, block.variables), ca.DM(block.parameters)
    jac_values = ca.Function("block_jacobian", [v, q], [jac.nz[:]]).map(count)(v_all, q_all)
    lam_block = ca.reshape(lam_g[block.rows.T.ravel().tolist()], n_c, count)
    hess_values = ca.Function("block_hessian", [v, q, sigma, lam], [hess.nz[:]]).map(count)(
        v_all, q_all, ca.repmat(lam_f, 1, count), lam_block)
    gradient = ca.jacobian(ca.sumsqr(r), v).T  # sparse: the residuals' variables
    grad_values = ca.Function("block_gradient", [v, q], [gradient.nz[:]]).map(count)(
        v_all, q_all)
    jr, jc = (np.asarray(i, int) for i in jac.sparsity().get_triplet())
    hr, hc = (np.asarray(i, int) for i in hess.sparsity().get_triplet())
    gr, _ = (np.asarray(i, int) for i in gradient.sparsity().get_triplet())
    return (Scattered(ca.vec(jac_values), block.rows[jr, :], block.variables[jc, :]),
            Scattered(ca.vec(hess_values), block.variables[hr, :], block.variables[hc, :]),
            Scattered(ca.vec(grad_values), block.variables[gr, :],
                      np.zeros((len(gr), count), int)))


def merge_overlapping(blocks: list[Block]) -> list[Block]:
    """The blocks (in the NLP's row order), those whose second derivatives meet in a variable
    merged instance by instance, so that each second derivative is summed inside one
    instance in that order, as deriving the whole NLP at once sums it (the same bits:
    measured on the fixed trot, whose dynamics and kinematic box meet in each knot's state;
    summed block by block, 254 of its Hessian's entries differed in the last bits and moved
    two goals' IPOPT paths). An instance of a later block joins the one instance of an
    earlier block its second derivatives meet; where that is not one instance each, or the
    shared variables sit differently from pair to pair, the blocks stay apart."""
    merged: list[Block] = []
    for block in blocks:
        pending = block
        for earlier in merged.copy():
            if pending is None or earlier.derivatives or pending.derivatives:
                continue
            pairs = _meeting_instances(curved_variables(earlier), curved_variables(pending))
            joined = _joined(earlier, pending, pairs) if pairs else None
            if joined is not None:
                at = next(i for i, m in enumerate(merged) if m is earlier)
                *merged[at:at + 1], pending = joined
        if pending is not None:
            merged.append(pending)
    return merged


def curved_variables(block: Block) -> np.ndarray:
    """Per instance (column), the variables (indices into w) the block has second
    derivatives in: its rows' nonlinear ones and every one of its residuals."""
    f = block.function
    symbol = ca.MX if f.is_a("MXFunction") else ca.SX
    v, q = symbol.sym("v", f.size1_in(0)), symbol.sym("p", f.size1_in(1))
    c, r = f(v, q)
    local = (np.asarray(ca.which_depends(c, v, 2, False), dtype=bool)
             | np.asarray(ca.which_depends(r, v, 1, False), dtype=bool))
    return block.variables[local, :]


def _meeting_instances(earlier: np.ndarray, later: np.ndarray) -> list[tuple[int, int]] | None:
    """(earlier instance, later instance) of every later instance whose curved variables
    (``curved_variables``) meet an earlier one's; None when one meets several or several
    meet one; [] for none."""
    owner = {}
    for a, variables in enumerate(earlier.T):
        for variable in variables.tolist():
            owner[variable] = a
    pairs, taken = [], set()
    for b, variables in enumerate(later.T):
        met = {owner[v] for v in variables.tolist() if v in owner}
        if len(met) > 1 or (met and next(iter(met)) in taken):
            return None
        if met:
            a = met.pop()
            taken.add(a)
            pairs.append((a, b))
    return pairs


def _joined(earlier: Block, later: Block, pairs: list[tuple[int, int]]):
    """[earlier's unpaired instances (if any), the paired instances as one block, later's
    unpaired instances (or None)], or None when the shared variables sit differently."""
    a_index, b_index = (np.array(i, dtype=int) for i in zip(*pairs))
    # where each of the later block's variables sits in the earlier's (−1: its own)
    a_vars, b_vars = earlier.variables[:, a_index], later.variables[:, b_index]
    sits = np.full(b_vars.shape, -1)
    for j in range(b_vars.shape[0]):
        for i in range(a_vars.shape[0]):
            hit = (sits[j] < 0) & (a_vars[i] == b_vars[j])
            sits[j, hit] = i
    if not (sits == sits[:, :1]).all():
        return None
    sits = sits[:, 0]
    own = np.flatnonzero(sits < 0)
    f, g = earlier.function, later.function
    v_a, v_own = ca.SX.sym("v", f.size1_in(0)), ca.SX.sym("w", len(own))
    q_a, q_b = ca.SX.sym("p", f.size1_in(1)), ca.SX.sym("q", g.size1_in(1))
    v_b = ca.vertcat(*[v_a[i] if i >= 0 else v_own[int(np.flatnonzero(own == j)[0])]
                       for j, i in enumerate(sits)] + [ca.SX(0, 1)])
    c_a, r_a = f(v_a, q_a)
    c_b, r_b = g(v_b, q_b)
    function = ca.Function(f"{f.name()}_{g.name()}", [ca.vertcat(v_a, v_own),
                                                       ca.vertcat(q_a, q_b)],
                           [ca.vertcat(c_a, c_b), ca.vertcat(r_a, r_b)])
    both = Block(function, np.vstack([a_vars, b_vars[own]]),
                 np.vstack([earlier.parameters[:, a_index], later.parameters[:, b_index]]),
                 np.vstack([earlier.rows[:, a_index], later.rows[:, b_index]]))
    rest_a = np.setdiff1d(np.arange(earlier.instances), a_index)
    rest_b = np.setdiff1d(np.arange(later.instances), b_index)
    return ([_instances(earlier, rest_a)] if len(rest_a) else []) + [both] + [
        _instances(later, rest_b) if len(rest_b) else None]


def _instances(block: Block, which: np.ndarray) -> Block:
    """The block over some of its instances."""
    return Block(block.function, block.variables[:, which], block.parameters[:, which],
                 block.rows[:, which], block.derivatives)


def _reverse_jacobian(c, v, q):
    """dc/dv in reverse mode (``ad_weight`` 1), as an expression of v and q."""
    rows = ca.Function("rows", [v, q], [c], ["v", "q"], ["c"],
                       {"ad_weight": 1.0, "ad_weight_sp": 1.0})
    return rows.factory("rows_jacobian", ["v", "q"], ["jac:c:v"])(v, q)


def assemble(parts: list[Scattered], shape: tuple[int, int], upper: bool = False):
    """The sparse matrix (MX) of the parts' nonzeros, summed where they meet; ``upper``:
    its upper triangle only. A part's ``rows`` and ``cols`` are (nonzeros, instances) tables
    of a mapped block's values (instance after instance) or flat for one instance."""
    rows = np.concatenate([np.asarray(part.rows).T.ravel() for part in parts])
    cols = np.concatenate([np.asarray(part.cols).T.ravel() for part in parts])
    values = ca.vertcat(*[part.values for part in parts])
    source = np.arange(len(rows))
    if upper:
        keep = rows <= cols
        rows, cols, source = rows[keep], cols[keep], source[keep]
    pattern, mapping = ca.Sparsity.triplet(shape[0], shape[1], rows.tolist(), cols.tolist(),
                                           True)
    mapping = np.asarray(mapping, dtype=int)
    assembly = ca.DM(ca.Sparsity.triplet(pattern.nnz(), values.numel(), mapping.tolist(),
                                         source.tolist()), 1.0)
    return ca.MX(pattern, ca.mtimes(assembly, values))


def _split(function: ca.Function) -> tuple[ca.Function, ca.Function]:
    """A block function ``(v, p) -> (c, r)`` as ``(v, p) -> c`` and ``(v, p) -> r``."""
    symbol = ca.MX if function.is_a("MXFunction") else ca.SX
    v, p = symbol.sym("v", function.size1_in(0)), symbol.sym("p", function.size1_in(1))
    c, r = function(v, p)
    return (ca.Function(f"{function.name()}_rows", [v, p], [c]),
            ca.Function(f"{function.name()}_residuals", [v, p], [r]))
