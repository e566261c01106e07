"""A small NLP builder over CasADi: variables, constraints and costs by name.

Every decision variable block, constraint group and cost term has a name; after a solve the
values are read back by name and the worst violation of each constraint group is reported
with its location by row label and time, never by index: ``friction_pyramid`` at
"LF +t1, t=0.68 s", a variable bound as "foot_velocity[LH x, t=0.68 s]". Row labels come
with each variable and constraint; the times of each grid's columns (knots, steps,
midpoints, ...) from ``set_grid``. The builder is transcription-agnostic: Hermite-Simpson and
forward-Euler transcriptions both fill one.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ciplan.transcription.blocks import (
    Block,
    Scattered,
    assemble,
    block_derivatives,
    curved_variables,
    gather,
    merge_overlapping,
)
from ciplan.transcription.derivative_cache import (
    FUNCTION_NAMES,
    DerivativeCache,
    dependency_function,
    problem_key,
)
from ciplan.transcription.row_bounds import JacobianStructure, RowBounds, row_bounds

MAX_REDUCED_VARIANTS = 8
"""Solvers with rows made bounds kept per builder (one per pattern of fixed variables)."""


@dataclass
class _Block:
    name: str
    shape: tuple[int, int]
    offset: int
    lb: np.ndarray
    ub: np.ndarray
    init: np.ndarray
    labels: tuple[str, ...] | None  # row labels: "quantity component", e.g. "foot_velocity LH x"
    grid: str  # the grid of the columns


@dataclass
class _ConstraintGroup:
    name: str
    offset: int
    size: int
    shape: tuple[int, int]
    labels: tuple[str, ...] | None  # row labels (e.g. foot and axis names)
    grid: str  # "knot", "midpoint", "interval", "initial", "terminal", ...


@dataclass(frozen=True)
class Samples:
    """Where a transcription judges a condition: the states and inputs of one grid's samples
    (columns), the grid's name (for reports), and the variable blocks that hold those samples
    (where a condition on a variable row becomes bounds)."""

    states: ca.MX
    inputs: ca.MX | ca.DM
    grid: str
    state_blocks: tuple[str, ...]
    input_blocks: tuple[str, ...]
    postures: ca.MX | None = None
    """Leg joint angles (12, samples) of a stage that has them (conditions with ``posture``)."""

    @property
    def count(self) -> int:
        return self.states.size2()


@dataclass
class SolveStats:
    """Statistics of one NLP solve (times in s; the solve time includes choosing, and the
    first time building, the solver variant of the solve)."""

    name: str
    status: str
    success: bool
    iterations: int
    objective: float
    build_time: float
    solve_time: float
    function_time: float
    costs: dict = field(default_factory=dict)
    violations: dict = field(default_factory=dict)
    rows_as_bounds: int = 0  # constraint rows handed to IPOPT as variable bounds
    solve_cpu_time: float = 0.0  # process CPU time of the solve, s (as solve_time)

    @property
    def max_violation(self) -> float:
        """The worst violation over the reported constraint groups (each in its own unit)."""
        return max((v["value"] for v in self.violations.values()), default=0.0)

    def to_dict(self) -> dict:
        return {
            "name": self.name, "status": self.status, "success": self.success,
            "iterations": self.iterations, "objective": self.objective,
            "build_time": self.build_time, "solve_time": self.solve_time,
            "function_time": self.function_time, "costs": self.costs,
            "violations": self.violations, "rows_as_bounds": self.rows_as_bounds,
            "max_violation": self.max_violation, "solve_cpu_time": self.solve_cpu_time,
        }


@dataclass
class SolveMonitor:
    """What a running solve reports to and listens for (one per planner, no process state).

    ``listener(solve_name, iteration, objective, infeasibility)`` hears IPOPT's iterations,
    throttled to about five calls per second (None: silent). ``interrupted`` is set by the
    planner's Ctrl-C handler: CasADi catches the KeyboardInterrupt raised inside IPOPT and
    returns a failed solve instead, so ``NLPBuilder.solve`` raises it again when the event is
    set.
    """

    listener: Callable[[str, int, float, float], None] | None = None
    interrupted: threading.Event = field(default_factory=threading.Event)


class _IterationCallback(ca.Callback):
    """IPOPT iteration callback that forwards progress to the listener (no effect on the solve)."""

    def __init__(self, n_variables: int, n_constraints: int, lbg: np.ndarray, ubg: np.ndarray):
        ca.Callback.__init__(self)
        self.n_variables, self.n_constraints = n_variables, n_constraints
        self.lbg, self.ubg = lbg, ubg
        self.solve_name, self.iteration, self.last_report = "", 0, 0.0
        self.listener: Callable[[str, int, float, float], None] | None = None
        self.construct("iteration_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_variables)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_constraints)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.iteration += 1
        listener = self.listener
        now = time.perf_counter()
        if listener is not None and now - self.last_report > 0.2:
            self.last_report = now
            g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
            infeasibility = float(np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0).max(initial=0))
            listener(self.solve_name, self.iteration, float(arg[ca.nlpsol_out().index("f")]),
                     infeasibility)
        return [0]


class NLPBuilder:
    """Collects named variables, parameters, constraints g(w) ∈ [lb, ub] and weighted costs."""

    def __init__(self):
        self._blocks: dict[str, _Block] = {}
        self._symbols: list[ca.MX] = []
        self._offset = 0
        self._params: dict[str, tuple[ca.MX, np.ndarray]] = {}
        self._groups: list[_ConstraintGroup] = []
        self._g: list[ca.MX] = []
        self._glb: list[np.ndarray] = []
        self._gub: list[np.ndarray] = []
        self._g_size = 0
        self._costs: dict[str, ca.MX] = {}
        self._mapped: dict[int, tuple] = {}  # group index -> (function, arguments)
        self.blocks: dict[int, Block] = {}  # the mapped groups built blockwise, by index
        self._grids: dict[str, np.ndarray] = {}
        self._solver = None

    # ---- declaration -------------------------------------------------------------------
    def set_grid(self, grid: str, times) -> None:
        """Times (s) of the columns of a grid (e.g. "knot", "step"), for reports by time."""
        self._grids[grid] = np.asarray(times, dtype=float)

    def variable(self, name: str, rows: int, cols: int = 1, lb=-np.inf, ub=np.inf,
                 labels: tuple[str, ...] | None = None, grid: str = "") -> ca.MX:
        """A block of variables; ``labels`` name its rows ("quantity component"), ``grid``
        its columns."""
        symbol = ca.MX.sym(name, rows, cols)
        size = rows * cols
        full = lambda v: np.broadcast_to(np.asarray(v, dtype=float), (rows, cols)).copy()  # noqa: E731
        self._blocks[name] = _Block(name, (rows, cols), self._offset, full(lb), full(ub),
                                    np.zeros((rows, cols)), labels, grid)
        self._symbols.append(symbol)
        self._offset += size
        return symbol

    def set_bounds(self, name: str, lb=None, ub=None, rows=slice(None), cols=slice(None)):
        """Set bounds on a part of a variable block (values broadcast or reshaped to fit)."""
        block = self._blocks[name]
        for array, value in ((block.lb, lb), (block.ub, ub)):
            if value is None:
                continue
            target_shape = array[rows, cols].shape
            value = np.asarray(value, dtype=float)
            if value.size == int(np.prod(target_shape)) and value.shape != target_shape:
                value = value.reshape(target_shape)
            array[rows, cols] = value

    def indices(self, name: str) -> np.ndarray:
        """The positions in the NLP's variable vector of a variable block's entries, shaped
        as the block (rows, cols)."""
        block = self._blocks[name]
        size = block.shape[0] * block.shape[1]
        return np.arange(block.offset, block.offset + size).reshape(block.shape, order="F")

    def bounds(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        block = self._blocks[name]
        return block.lb, block.ub

    def parameter(self, name: str, rows: int = 1, cols: int = 1, value=0.0) -> ca.MX:
        symbol = ca.MX.sym(name, rows, cols)
        self._params[name] = (symbol, np.broadcast_to(np.asarray(value, float), (rows, cols)).copy())
        return symbol

    def set_parameter(self, name: str, value) -> None:
        symbol, old = self._params[name]
        value = np.asarray(value, float)
        if value.size == old.size and value.shape != old.shape:
            value = value.reshape(old.shape)
        self._params[name] = (symbol, np.broadcast_to(value, old.shape).copy())

    def parameter_value(self, name: str) -> np.ndarray:
        """The current value of a parameter (a copy)."""
        return self._params[name][1].copy()

    def constraint(self, name: str, expr: ca.MX, lb=0.0, ub=0.0, grid: str = "",
                   labels: tuple[str, ...] | None = None) -> None:
        """Add g = expr (matrix: rows are components, columns grid points) with lb ≤ g ≤ ub."""
        shape = (expr.size1(), expr.size2())
        size = shape[0] * shape[1]
        self._groups.append(_ConstraintGroup(name, self._g_size, size, shape, labels, grid))
        self._g.append(ca.vec(expr))
        self._glb.append(np.broadcast_to(np.asarray(lb, float), shape).ravel(order="F"))
        self._gub.append(np.broadcast_to(np.asarray(ub, float), shape).ravel(order="F"))
        self._g_size += size

    def mapped_constraint(self, name: str, function: ca.Function, arguments, lb=0.0, ub=0.0,
                          grid: str = "", labels: tuple[str, ...] | None = None) -> None:
        """Add g = function(a_1(k), a_2(k), ...) on every column k of the ``arguments``
        (matrices with one column per instance), one column of rows per instance, as
        ``constraint`` does with the mapped function.

        Where every argument is entries of the variables (slices of them) or numbers, a
        blockwise build (``build``) derives the function once for one instance and maps its
        Jacobian and Hessian over the instances (``blocks.py``) instead of deriving every
        instance's rows in one SX graph; other arguments (a parameter, a combination of
        variables) leave the rows to that graph."""
        self._mapped[len(self._groups)] = (function, tuple(arguments))
        self.constraint(name, function.map(arguments[0].size2())(*arguments), lb, ub, grid,
                        labels)

    def _row_blocks(self) -> dict[int, Block]:
        """The mapped constraint groups whose arguments are variables and numbers, as blocks
        (by group index), but for those whose second derivatives meet another constraint
        row's that stays in the SX graph (``_apart_from_the_graph``)."""
        mapped = list(self._mapped.items())
        positions = self._positions([argument for _, (_, arguments) in mapped
                                     for argument in arguments])
        blocks = {}
        for index, (function, arguments) in mapped:
            found, positions = positions[:len(arguments)], positions[len(arguments):]
            if any(position is None for position in found):
                continue
            group, count = self._groups[index], arguments[0].size2()
            rows = group.offset + np.arange(group.size).reshape(count, -1).T
            variables = [position for position in found if position.size]
            constants = [np.asarray(ca.DM(argument)) for argument, position
                         in zip(arguments, found) if not position.size]
            blocks[index] = Block(
                _as_block_function(function, [position.size > 0 for position in found]),
                np.vstack(variables), np.vstack(constants + [np.zeros((0, count))]), rows)
        return self._apart_from_the_graph(blocks)

    def _apart_from_the_graph(self, blocks: dict[int, Block]) -> dict[int, Block]:
        """The blocks whose rows' second derivatives meet no variable that a row of the SX
        graph has second derivatives in; the others join the graph, until none meets it.

        A variable's second derivative is then summed from the cost's graph and the blocks'
        (merged where they meet, ``blocks.merge_overlapping``) in the order the whole NLP's
        graph sums it: the same bits (tests). Summed from a block and other rows of the graph
        it was not (MD main: the kinematic box and the collocation rows in the states, 122 of
        the Hessian's entries on the trot of 2 s, in the last bits)."""
        in_graph = np.zeros(self._offset, dtype=bool)
        rest = [self._g[i] for i in range(len(self._groups)) if i not in blocks]
        if rest:
            x, p = ca.SX.sym("x", self._offset), ca.SX.sym("p", self._nlp["p"].numel())
            g = ca.Function("rest", [self._nlp["x"], self._nlp["p"]], [ca.vertcat(*rest)]
                            ).expand()(x, p)
            in_graph[np.asarray(ca.which_depends(g, x, 2, False), dtype=bool)] = True
        curved = {index: np.unique(curved_variables(block)) for index, block in blocks.items()}
        blocks = dict(blocks)
        meeting = True
        while meeting:
            meeting = [index for index in blocks if in_graph[curved[index]].any()]
            for index in meeting:
                del blocks[index]
                in_graph[curved[index]] = True
        return blocks

    def _positions(self, arguments: list) -> list[np.ndarray | None]:
        """For each argument, the positions in the NLP's variables of its entries (shaped
        like it) when each entry is one variable; an empty (0, count) table for numbers;
        else None. One SX expansion of all symbolic arguments."""
        symbolic = [argument for argument in arguments
                    if not isinstance(argument, ca.DM | np.ndarray)]
        w = ca.vertcat(*[ca.vec(s) for s in self._symbols])
        params = [ca.vec(s) for s, _ in self._params.values()]
        p = ca.vertcat(*params) if params else ca.MX(0, 1)
        x, q = ca.SX.sym("x", w.numel()), ca.SX.sym("p", p.numel())
        expanded = iter(ca.Function("entries", [w, p], [ca.vec(a) for a in symbolic]
                                    ).expand()(x, q) if symbolic else [])
        found = []
        for argument in arguments:
            if isinstance(argument, ca.DM | np.ndarray):
                found.append(np.zeros((0, ca.DM(argument).size2()), dtype=int))
                continue
            entries = next(expanded)
            row, col = ca.jacobian_sparsity(entries, x).get_triplet()
            if not (entries.is_dense() and entries.is_valid_input()) or (
                    len(row) != entries.numel()):  # not each a symbol, or a parameter
                found.append(None)
                continue
            positions = np.empty(entries.numel(), dtype=int)
            positions[np.asarray(row, int)] = col
            found.append(positions.reshape(argument.shape, order="F"))
        return found

    def cost(self, name: str, expr: ca.MX) -> None:
        """Add a named cost term (already weighted); values are reported after each solve."""
        self._costs[name] = self._costs[name] + expr if name in self._costs else expr

    # ---- building and solving ------------------------------------------------------------
    def build(self, options: dict | None = None, expand: bool = True) -> float:
        """Create the IPOPT solver; returns the build time in s.

        ``options`` are nlpsol options, and ``row_bounds`` (default False): hand each
        constraint row that bounds a single free variable to IPOPT as that variable's bounds
        (``row_bounds.py``); the reports still judge every row; ``blockwise`` (default
        False): derive the mapped constraint groups blockwise (``mapped_constraint``; an
        expanded problem without ``derivative_cache`` only); ``derivative_cache``: a
        folder where the derivatives of an expanded problem are kept across processes
        (``derivative_cache.py``; "" or absent: none); ``derivative_compiler``: the C compiler
        that compiles them there for a faster load ("" or absent: kept serialized).
        """
        start = time.perf_counter()
        w = ca.vertcat(*[ca.vec(s) for s in self._symbols])
        p = ca.vertcat(*[ca.vec(s) for s, _ in self._params.values()]) if self._params else ca.MX()
        objective = sum(self._costs.values()) if self._costs else ca.MX(0)
        g = ca.vertcat(*self._g) if self._g else ca.MX()
        opts = {"expand": expand, "print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}}
        options = dict(options or {})
        self._use_row_bounds = bool(options.pop("row_bounds", False))
        blockwise = bool(options.pop("blockwise", False))
        cache_folder = options.pop("derivative_cache", "")
        compiler = options.pop("derivative_compiler", "")
        for key, value in options.items():
            if key == "ipopt":
                opts["ipopt"].update(value)
            else:
                opts[key] = value
        self._nlp = {"x": w, "p": p, "f": objective, "g": g}
        self._lbg = np.concatenate(self._glb) if self._glb else np.zeros(0)
        self._ubg = np.concatenate(self._gub) if self._gub else np.zeros(0)
        self._callback = _IterationCallback(self._offset, self._g_size, self._lbg, self._ubg)
        opts["iteration_callback"] = self._callback
        self._options = opts
        self._variants = {}
        self._jacobian_structure = None
        self._jacobian_dependency = None  # d vec(J)/dx's sparsity, when the cache holds it
        self.blocks = self._row_blocks() if expand and blockwise and not cache_folder else {}
        self._solver = (self._expanded_solver(
            opts, DerivativeCache(cache_folder) if cache_folder else None, compiler) if expand
            else ca.nlpsol("nlp", "ipopt", self._nlp, opts))
        self._cost_function = ca.Function("costs", [w, p], [ca.vertcat(*self._costs.values())])
        self._g_function = ca.Function("g", [w, p], [g])
        return time.perf_counter() - start

    def _expanded_solver(self, options: dict, cache: DerivativeCache | None, compiler: str):
        """The IPOPT solver of the NLP as SX graphs, with the derivatives IPOPT needs built
        here: ∇f, the constraint Jacobian in reverse mode (the fixed trot of 2 s: 138k
        instructions against 144k in forward mode, ``nlpsol``'s choice) and the upper
        triangle of the Lagrangian's Hessian (docs/speed.md); read from ``cache`` when it
        holds them, else derived (and stored there, compiled later by ``compiler``). A
        problem built blockwise (``build``) with blocks is derived by
        ``_blockwise_solver`` instead."""
        if self.blocks:
            return self._blockwise_solver(options)
        nlp = ca.Function("nlp", [self._nlp["x"], self._nlp["p"]],
                          [self._nlp["f"], self._nlp["g"]]).expand()
        x, p = ca.SX.sym("x", self._offset), ca.SX.sym("p", nlp.size1_in(1))
        f, g = nlp(x, p)
        g = ca.reshape(g, self._g_size, 1)  # a column, also without constraints
        f_function = ca.Function("nlp_f", [x, p], [f], ["x", "p"], ["f"])
        g_function = ca.Function("nlp_g", [x, p], [g], ["x", "p"], ["g"],
                                 {"ad_weight": 1.0, "ad_weight_sp": 1.0})
        key = problem_key(**self._nlp) if cache is not None else ""
        derivatives = (cache.load(key, self._offset, nlp.size1_in(1), self._g_size)
                       if cache is not None else None)
        if derivatives is None:
            lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self._g_size)
            hessian = ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])
            derivatives = {
                "grad_f": ca.Function(FUNCTION_NAMES["grad_f"], [x, p], [f, ca.gradient(f, x)],
                                      ["x", "p"], ["f", "grad_f_x"]),
                "jac_g": g_function.factory(FUNCTION_NAMES["jac_g"], ["x", "p"],
                                            ["g", "jac:g:x"]),
                "hess_lag": ca.Function(FUNCTION_NAMES["hess_lag"], [x, p, lam_f, lam_g], [hessian],
                                        ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])}
            if cache is not None:
                derivatives["jac_g_dependency"] = dependency_function(derivatives["jac_g"])
                cache.save(key, derivatives)
        if cache is not None:
            cache.compile_later(key, compiler)
        dependency = derivatives.pop("jac_g_dependency", None)
        self._jacobian_dependency = (dependency.sparsity_out(0) if dependency is not None
                                     else None)
        x_mx, p_mx = ca.MX.sym("x", self._offset), ca.MX.sym("p", nlp.size1_in(1))
        problem = {"x": x_mx, "p": p_mx, "f": ca.densify(f_function(x_mx, p_mx)),
                   "g": g_function(x_mx, p_mx)}  # f dense, also without costs
        return ca.nlpsol("nlp", "ipopt", problem, {**options, "expand": False, **derivatives})

    def _blockwise_solver(self, options: dict):
        """The IPOPT solver of an expanded NLP with mapped constraint groups
        (``mapped_constraint``): each group's Jacobian and Hessian derived once for one
        instance and mapped (``blocks.py``), the other rows and the cost as one SX graph
        derived as in ``_expanded_solver``; the pieces scattered into the NLP's matrices.
        The same NLP and, with the blocks' Jacobians in reverse mode as ``_expanded_solver``
        derives the whole one, the blocks that meet merged (``blocks.merge_overlapping``)
        and those that meet the graph's rows left in it (``_apart_from_the_graph``), the
        same bits as ``_expanded_solver``'s derivatives (tests; docs/speed.md)."""
        n_x, n_p, n_g = self._offset, self._nlp["p"].numel(), self._g_size
        rest_groups = [i for i in range(len(self._groups)) if i not in self.blocks]
        rest_rows = np.concatenate(
            [np.arange(self._groups[i].offset, self._groups[i].offset + self._groups[i].size)
             for i in rest_groups] + [np.zeros(0, int)]).astype(int)
        rest = ca.Function("rest", [self._nlp["x"], self._nlp["p"]],
                           [self._nlp["f"], ca.vertcat(*[self._g[i] for i in rest_groups])]
                           ).expand()
        x, p = ca.SX.sym("x", n_x), ca.SX.sym("p", n_p)
        f, g_rest = rest(x, p)
        g_rest = ca.reshape(g_rest, len(rest_rows), 1)
        lam_f, lam_rest = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", len(rest_rows))
        rest_g_function = ca.Function("rest_g", [x, p], [g_rest], ["x", "p"], ["g"],
                                      {"ad_weight": 1.0, "ad_weight_sp": 1.0})
        jacobian = rest_g_function.factory("rest_jac_g", ["x", "p"], ["jac:g:x"])(x, p)
        hessian = ca.triu(ca.hessian(lam_f * f + ca.dot(lam_rest, g_rest), x)[0])

        x_mx, p_mx = ca.MX.sym("x", n_x), ca.MX.sym("p", n_p)
        lam_f_mx, lam_g_mx = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        jr, jc = (np.asarray(i, int) for i in jacobian.sparsity().get_triplet())
        hr, hc = (np.asarray(i, int) for i in hessian.sparsity().get_triplet())
        jacobians = [Scattered(ca.Function("rest_jacobian", [x, p], [jacobian.nz[:]])(
            x_mx, p_mx), rest_rows[jr], jc)]
        hessians = [Scattered(ca.Function("rest_hessian", [x, p, lam_f, lam_rest],
                                          [hessian.nz[:]])(
            x_mx, p_mx, lam_f_mx, lam_g_mx[rest_rows.tolist()]), hr, hc)]
        values, placed = [rest_g_function(x_mx, p_mx)], [rest_rows]
        for block in merge_overlapping(list(self.blocks.values())):
            jac, hess, _ = block_derivatives(block, x_mx, lam_f_mx, lam_g_mx, reverse=True)
            jacobians.append(jac)
            hessians.append(hess)
            rows, _ = block.function.map(block.instances)(gather(x_mx, block.variables),
                                                          ca.DM(block.parameters))
            values.append(ca.vec(rows))
            placed.append(block.rows.T.ravel())
        g = ca.vertcat(*values)[np.argsort(np.concatenate(placed)).tolist()]
        derivatives = {
            "grad_f": ca.Function(FUNCTION_NAMES["grad_f"], [x, p], [f, ca.gradient(f, x)],
                                  ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function(FUNCTION_NAMES["jac_g"], [x_mx, p_mx],
                                 [g, assemble(jacobians, (n_g, n_x))], ["x", "p"],
                                 ["g", "jac_g_x"]),
            "hess_lag": ca.Function(FUNCTION_NAMES["hess_lag"],
                                    [x_mx, p_mx, lam_f_mx, lam_g_mx],
                                    [assemble(hessians, (n_x, n_x), upper=True)],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])}
        f_function = ca.Function("nlp_f", [x, p], [f])
        problem = {"x": x_mx, "p": p_mx, "f": ca.densify(f_function(x_mx, p_mx)), "g": g}
        return ca.nlpsol("nlp", "ipopt", problem, {**options, "expand": False, **derivatives})

    def _variant(self, ipopt_overrides: dict, rows: np.ndarray | None):
        """The built solver with other IPOPT options and only constraint rows ``rows`` (None:
        all), reusing its functions and derivatives; returns (solver, its iteration callback).

        Building the derivatives is nearly all of a build (measured 6.4 of 6.5 s for the
        relaxed MR problem on a loaded machine); a variant that takes them from the built
        solver, with f and g as calls of its expanded functions, builds in about 20 ms (with
        fewer rows about 0.1 s) and evaluates at the same speed.
        """
        built = self._solver
        x = ca.MX.sym("x", self._offset)
        p = ca.MX.sym("p", self._nlp["p"].numel())
        g = built.get_function("nlp_g").call({"x": x, "p": p})["g"]
        jac_g, hess_lag = built.get_function("nlp_jac_g"), built.get_function("nlp_hess_l")
        callback = self._callback
        if rows is not None:
            kept = rows.tolist()
            g = g[kept]
            g_value, jacobian = jac_g(x, p)
            jac_g = ca.Function("nlp_jac_g", [x, p], [g_value[kept], jacobian[kept, :]],
                                ["x", "p"], ["g", "jac_g_x"])
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", rows.size)
            lam_g_all = ca.MX(self._g_size, 1)
            lam_g_all[kept] = lam_g
            hess_lag = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g],
                                   [hess_lag(x, p, lam_f, lam_g_all)],
                                   ["x", "p", "lam_f", "lam_g"], [hess_lag.name_out(0)])
            callback = _IterationCallback(self._offset, rows.size, self._lbg[rows], self._ubg[rows])
        nlp = {"x": x, "p": p, "f": built.get_function("nlp_f").call({"x": x, "p": p})["f"], "g": g}
        options = {**self._options, "expand": False, "iteration_callback": callback,
                   "ipopt": {**self._options["ipopt"], **ipopt_overrides},
                   "grad_f": built.get_function("nlp_grad_f"), "jac_g": jac_g,
                   "hess_lag": hess_lag}
        return ca.nlpsol("nlp", "ipopt", nlp, options), callback

    def _solver_for(self, ipopt_overrides: dict | None, reduction: RowBounds | None):
        """The solver (and its callback) of a solve with these overrides and rows; each one
        is built once per builder (the reduced ones: the latest MAX_REDUCED_VARIANTS)."""
        if not ipopt_overrides and reduction is None:
            return self._solver, self._callback
        rows = reduction.keep if reduction is not None else None
        key = (tuple(sorted((ipopt_overrides or {}).items())),
               None if rows is None else hashlib.sha1(rows.tobytes()).hexdigest())
        if key not in self._variants:
            if rows is not None:
                reduced = [k for k in self._variants if k[1] is not None]
                for old in reduced[:max(0, len(reduced) - MAX_REDUCED_VARIANTS + 1)]:
                    del self._variants[old]
            self._variants[key] = self._variant(ipopt_overrides or {}, rows)
        return self._variants[key]

    @property
    def n_variables(self) -> int:
        return self._offset

    @property
    def n_constraints(self) -> int:
        return self._g_size

    def _pack(self, values: dict[str, np.ndarray], attr: str) -> np.ndarray:
        out = np.zeros(self._offset)
        for name, block in self._blocks.items():
            source = values.get(name, getattr(block, attr)) if values is not None else getattr(block, attr)
            array = np.broadcast_to(np.asarray(source, float), block.shape)
            out[block.offset:block.offset + array.size] = array.ravel(order="F")
        return out

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        w = np.asarray(w).ravel()
        return {name: w[b.offset:b.offset + b.shape[0] * b.shape[1]].reshape(b.shape, order="F")
                for name, b in self._blocks.items()}

    def solve(self, name: str, initial: dict[str, np.ndarray], multipliers: dict | None = None,
              ipopt_overrides: dict | None = None,
              monitor: SolveMonitor | None = None) -> tuple[dict, SolveStats, dict]:
        """Solve from ``initial`` (values by variable name); returns (values, stats, multipliers).

        ``monitor`` hears the iterations and turns an interrupted solve into KeyboardInterrupt.
        """
        if self._solver is None:
            raise RuntimeError("build() first")
        start = time.perf_counter()  # the solve time includes choosing (or building) the solver
        cpu_start = time.process_time()
        p = self._parameter_vector()
        lbx, ubx = self._pack(None, "lb"), self._pack(None, "ub")
        x0 = np.clip(self._pack(initial, "init"), lbx, ubx)
        reduction = self._row_bounds(x0, p, lbx, ubx) if self._use_row_bounds else None
        solver, callback = self._solver_for(ipopt_overrides, reduction)
        if reduction is None:
            args = {"x0": x0, "lbx": lbx, "ubx": ubx, "lbg": self._lbg, "ubg": self._ubg}
            if multipliers:
                args["lam_x0"], args["lam_g0"] = multipliers["lam_x"], multipliers["lam_g"]
        else:
            args = {"x0": np.clip(x0, reduction.lbx, reduction.ubx), "lbx": reduction.lbx,
                    "ubx": reduction.ubx, "lbg": self._lbg[reduction.keep],
                    "ubg": self._ubg[reduction.keep]}
            if multipliers:
                args["lam_x0"], args["lam_g0"] = reduction.solver_multipliers(
                    self._jacobian_structure, self._jacobian_values(args["x0"], p),
                    multipliers["lam_x"], multipliers["lam_g"])
        callback.solve_name, callback.iteration = name, 0
        callback.listener = monitor.listener if monitor else None
        result = solver(p=p, **args)
        solve_time, solve_cpu_time = time.perf_counter() - start, time.process_time() - cpu_start
        stats = solver.stats()
        if monitor is not None and monitor.interrupted.is_set():
            raise KeyboardInterrupt  # CasADi swallows Ctrl-C inside IPOPT: raise it again
        w = np.asarray(result["x"]).ravel()
        values = self.unpack(w)
        cost_values = np.asarray(self._cost_function(w, p)).ravel()
        costs = {key: float(v) for key, v in zip(self._costs, cost_values)}
        function_time = sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))
        solve_stats = SolveStats(
            name=name, status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", 0)), objective=float(result["f"]),
            build_time=0.0, solve_time=solve_time, function_time=float(function_time),
            costs=costs, violations=self.violations(w, p, lbx, ubx),
            rows_as_bounds=reduction.removed if reduction is not None else 0,
            solve_cpu_time=solve_cpu_time)
        lam_x, lam_g = np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel()
        if reduction is not None:
            lam_x, lam_g = reduction.full_multipliers(
                self._jacobian_structure, self._jacobian_values(w, p), lam_x, lam_g)
        lam = {"lam_x": lam_x, "lam_g": lam_g}
        return values, solve_stats, lam

    def _row_bounds(self, x0, p, lbx, ubx) -> RowBounds | None:
        """The single-variable rows of this solve as bounds (``row_bounds.py``), or None."""
        jac_g = self._solver.get_function("nlp_jac_g")
        if self._jacobian_structure is None:
            self._jacobian_structure = JacobianStructure.of(
                jac_g, self._jacobian_dependency or jac_g.jac_sparsity(1, 0))
        return row_bounds(self._jacobian_structure, jac_g, x0, p, lbx, ubx, self._lbg,
                          self._ubg)

    def _jacobian_values(self, w, p) -> np.ndarray:
        """The constraint Jacobian's nonzeros at w (in the order of JacobianStructure)."""
        return np.asarray(ca.DM(self._solver.get_function("nlp_jac_g")(w, p)[1]).nonzeros())

    def _parameter_vector(self) -> np.ndarray:
        return (np.concatenate([v.ravel(order="F") for _, v in self._params.values()])
                if self._params else np.zeros(0))

    def check(self, values: dict[str, np.ndarray]) -> dict:
        """Worst violation of each constraint group and of the variable bounds at the given
        variable values (by name; a missing one at its initial value), as after a solve."""
        if self._solver is None:
            raise RuntimeError("build() first")
        return self.violations(self._pack(values, "init"), self._parameter_vector(),
                               self._pack(None, "lb"), self._pack(None, "ub"))

    def violations(self, w, p, lbx, ubx) -> dict:
        """Worst violation of each constraint group and of the variable bounds, with where."""
        g = np.asarray(self._g_function(w, p)).ravel()
        report = {}
        for group in self._groups:
            values = g[group.offset:group.offset + group.size]
            excess = np.maximum(self._lbg[group.offset:group.offset + group.size] - values,
                                values - self._ubg[group.offset:group.offset + group.size])
            excess = np.maximum(excess, 0.0)
            index = int(np.argmax(excess)) if excess.size else 0
            row, col = index % group.shape[0], index // group.shape[0]
            label = group.labels[row] if group.labels else ""
            report[group.name] = {"value": float(excess.max(initial=0.0)),
                                  "where": self._at(label, group.grid, col, group.shape[1])}
        bound_excess = np.maximum(np.maximum(lbx - w, w - ubx), 0.0)
        report["variable_bounds"] = {"value": float(bound_excess.max(initial=0.0)),
                                     "where": self._locate(int(np.argmax(bound_excess)))}
        return report

    def _at(self, label: str, grid: str, col: int, n_cols: int) -> str:
        """"label, t=0.68 s" (the column's time on its grid); a grid without times: its name
        and the column; a single column: the label alone."""
        times = self._grids.get(grid)
        if times is not None and col < len(times):
            place = f"t={times[col]:.2f} s"
        else:
            place = f"{grid or 'column'} {col}" if n_cols > 1 else ""
        return ", ".join(part for part in (label, place) if part) or "—"

    def _locate(self, index: int) -> str:
        """A variable entry as "quantity[component, t=…]", e.g. "foot_velocity[LH x, t=0.68 s]"
        (the block's name stands for the quantity when its rows carry no labels)."""
        for name, block in self._blocks.items():
            size = block.shape[0] * block.shape[1]
            if block.offset <= index < block.offset + size:
                col, row = divmod(index - block.offset, block.shape[0])
                quantity, component = name, f"row {row}"
                if block.labels:
                    quantity, _, component = block.labels[row].partition(" ")
                return f"{quantity}[{self._at(component, block.grid, col, block.shape[1])}]"
        return "?"


def _as_block_function(function: ca.Function, is_variable: list[bool]) -> ca.Function:
    """A block's ``(v, p) -> (c, r)`` form (``blocks.Block``) of rows ``function(a_1, ...)``:
    v the arguments that are variables stacked, p those that are numbers; no residuals."""
    symbol = ca.MX if function.is_a("MXFunction") else ca.SX
    arguments = [symbol.sym(f"a{i}", function.size1_in(i)) for i in range(function.n_in())]
    v = ca.vertcat(*[a for a, variable in zip(arguments, is_variable) if variable])
    p = ca.vertcat(*[a for a, variable in zip(arguments, is_variable) if not variable]
                   + [symbol(0, 1)])
    return ca.Function(function.name(), [v, p], [function(*arguments), symbol(0, 1)])
