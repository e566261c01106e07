"""FATROP against IPOPT on the fixed trot's MR problem, the stage structure given explicitly.

    python -m benchmarks.fatrop_trot [--goals X,Y,YAW,T ...]
                                     [--out benchmarks/results/fatrop_trot.md]

For each goal the fixed trot is planned once with the defaults (``benchmarks.ipopt_options``
records the start, parameters and bounds of its MR fixed-mode solve). That NLP is then put
in FATROP's optimal-control form: the modes, fixed by their bounds, become constants; the
variables are ordered stage by stage (x_0, u_0, x_1, u_1, …, x_N: the state of knot k and
the input of step k); the rows are ordered stage by stage, the 36 dynamics rows of step k
(X(k+1) − f_dt(X(k), U(k)) = 0, the identity on x_{k+1} FATROP requires) first, then every
other row of the stage its variables belong to (no row of this problem reaches into two
stages once the modes are constants). The Lagrangian's Hessian is not block-diagonal by
stage: the input-rate cost couples U(k) and U(k+1), entries FATROP's stage blocks leave out,
so its Newton steps are inexact there (the count is in the table).

Solved from the same start: FATROP (``nlpsol(..., "fatrop")``, structure "manual"), IPOPT
on the same stage-ordered NLP (every row a row), and the planner's own IPOPT solve (rows
that bound one variable as bounds, ``solver.row_bounds``). Strict: the solver reports
success and every row and bound of the original NLP is within
``solver.constraint_tolerance``. CPU time of the second of two solves (the first loads the
plugin); FATROP's own split of its time is reported for the search direction.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from datetime import UTC, datetime

import casadi as ca
import numpy as np

import ciplan
from benchmarks.ipopt_options import recorded_fixed_mode_solve
from benchmarks.speed import GOALS, cpu_name
from ciplan._atomic import write_text_atomic
from ciplan.settings import PlannerSettings
from ciplan.transcription.nlp import NLPBuilder


def stage_form(builder: NLPBuilder) -> dict:
    """The fixed-mode NLP of ``builder`` in optimal-control form (see the module docstring):
    the SX problem over the stage-ordered variables, the permutations of variables and rows,
    the stage sizes and the Hessian entries across stages."""
    nx, n_knots = builder._blocks["X"].shape
    nu, n_steps = builder._blocks["U"].shape
    lbx, ubx = builder._pack(None, "lb"), builder._pack(None, "ub")
    modes = builder._blocks["Z"]
    mode_rows = slice(modes.offset, modes.offset + modes.shape[0] * modes.shape[1])
    if not np.array_equal(lbx[mode_rows], ubx[mode_rows]):
        raise ValueError("the modes are not fixed: not a fixed-mode problem")
    nlp = ca.Function("nlp", [builder._nlp["x"], builder._nlp["p"]],
                      [builder._nlp["f"], builder._nlp["g"]]).expand()
    states = [ca.SX.sym(f"x{k}", nx) for k in range(n_knots)]
    inputs = [ca.SX.sym(f"u{k}", nu) for k in range(n_steps)]
    f, g = nlp(ca.vertcat(*states, *inputs, ca.DM(lbx[mode_rows])), builder._parameter_vector())
    x_offset, u_offset = builder._blocks["X"].offset, builder._blocks["U"].offset
    order, stage_of_variable, stage_vector = [], [], []
    for k in range(n_knots):
        order += range(x_offset + nx * k, x_offset + nx * (k + 1))
        stage_vector.append(states[k])
        if k < n_steps:
            order += range(u_offset + nu * k, u_offset + nu * (k + 1))
            stage_vector.append(inputs[k])
        stage_of_variable += [k] * (nx + (nu if k < n_steps else 0))
    z = ca.vertcat(*stage_vector)
    stage_of_variable = np.array(stage_of_variable)
    dynamics = next(group for group in builder._groups if group.name == "dynamics")
    rows, cols = ca.jacobian(g, z).sparsity().get_triplet()
    stages_of_row: dict[int, set] = {}
    for row, col in zip(rows, cols):
        stages_of_row.setdefault(row, set()).add(int(stage_of_variable[col]))
    path: dict[int, list[int]] = {k: [] for k in range(n_knots)}
    for row in range(builder.n_constraints):
        if dynamics.offset <= row < dynamics.offset + dynamics.size:
            continue
        stages = stages_of_row.get(row, {0})
        if len(stages) > 1:
            raise ValueError(f"row {row} reaches into stages {sorted(stages)}")
        path[stages.pop()].append(row)
    row_order = []
    for k in range(n_knots):
        if k < n_steps:
            row_order += range(dynamics.offset + nx * k, dynamics.offset + nx * (k + 1))
        row_order += path[k]
    h_rows, h_cols = ca.hessian(f + ca.dot(ca.SX.sym("lam", g.numel()), g), z)[0].sparsity().get_triplet()
    across = sum(stage_of_variable[a] != stage_of_variable[b] for a, b in zip(h_rows, h_cols))
    return {"problem": {"x": z, "f": f, "g": g[row_order]}, "order": np.array(order),
            "row_order": np.array(row_order), "n_steps": n_steps,
            "structure": {"N": n_steps, "nx": [nx] * n_knots, "nu": [nu] * n_steps + [0],
                          "ng": [len(path[k]) for k in range(n_knots)]},
            "hessian_across": int(across), "hessian_entries": len(h_rows)}


def solve_stage_form(builder: NLPBuilder, initial: dict, form: dict, solver: str,
                     tolerance: float) -> dict:
    """Solve the stage form with ``solver`` ("fatrop" or "ipopt") from the recorded start;
    iterations, CPU time, objective, worst violation on the original NLP, strictness."""
    settings = builder._options["ipopt"]
    options = {"expand": True, "print_time": False}
    if solver == "fatrop":
        options |= {"structure_detection": "manual", **form["structure"],
                    "fatrop": {"print_level": 0, "tol": settings["tol"],
                               "constr_viol_tol": settings["constr_viol_tol"],
                               "max_iter": settings["max_iter"]}}
    else:
        options["ipopt"] = {**settings, "print_level": 0}
    nlpsol = ca.nlpsol("stage_form", solver, form["problem"], options)
    lbx, ubx = builder._pack(None, "lb"), builder._pack(None, "ub")
    start = np.clip(builder._pack(initial, "init"), lbx, ubx)
    order, row_order = form["order"], form["row_order"]
    args = {"x0": start[order], "lbx": lbx[order], "ubx": ubx[order],
            "lbg": builder._lbg[row_order], "ubg": builder._ubg[row_order]}
    nlpsol(**args)
    cpu_started = time.process_time()
    result = nlpsol(**args)
    cpu = time.process_time() - cpu_started
    stats = nlpsol.stats()
    w = start.copy()
    w[order] = np.asarray(result["x"]).ravel()
    violations = builder.violations(w, builder._parameter_vector(), lbx, ubx)
    worst = max(violations, key=lambda name: violations[name]["value"])
    iterations = int(stats["iter_count"])
    direction = stats.get("fatrop", {}).get("compute_sd_time")
    return {"iterations": iterations, "cpu": cpu, "objective": float(result["f"]),
            "worst": f"{violations[worst]['value']:.1e} ({worst})",
            "strict": bool(stats["success"]) and violations[worst]["value"] <= tolerance,
            "direction_ms": None if direction is None else 1e3 * direction / max(iterations, 1)}


def planner_solve(builder: NLPBuilder, initial: dict, tolerance: float) -> dict:
    """The planner's own IPOPT solve of the recorded problem (rows as bounds)."""
    builder.solve("IPOPT", initial)
    cpu_started = time.process_time()
    _, stats, _ = builder.solve("IPOPT", initial)
    cpu = time.process_time() - cpu_started
    worst = max(stats.violations, key=lambda name: stats.violations[name]["value"])
    return {"iterations": stats.iterations, "cpu": cpu, "objective": stats.objective,
            "worst": f"{stats.violations[worst]['value']:.1e} ({worst})",
            "strict": stats.success and stats.max_violation <= tolerance, "direction_ms": None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="+", default=GOALS, metavar="X,Y,YAW,T")
    parser.add_argument("--out", default="benchmarks/results/fatrop_trot.md")
    args = parser.parse_args()
    tolerance = PlannerSettings().solver.constraint_tolerance
    load_before, started = os.getloadavg(), time.perf_counter()
    lines, ratios = [], []
    for spec in args.goals:
        builder, initial = recorded_fixed_mode_solve(spec)
        form = stage_form(builder)
        results = {"FATROP, stage form": solve_stage_form(builder, initial, form, "fatrop", tolerance),
                   "IPOPT, stage form": solve_stage_form(builder, initial, form, "ipopt", tolerance),
                   "IPOPT, the planner's": planner_solve(builder, initial, tolerance)}
        ratios.append(results["FATROP, stage form"]["cpu"] / results["IPOPT, the planner's"]["cpu"])
        for name, r in results.items():
            direction = "" if r["direction_ms"] is None else f"{r['direction_ms']:.1f}"
            lines.append(f"| {spec} | {name} | {'yes' if r['strict'] else 'NO'} | {r['iterations']} | "
                         f"{1e3 * r['cpu'] / max(r['iterations'], 1):.1f} | {direction} | "
                         f"{r['cpu']:.2f} | {r['objective']:.4f} | {r['worst']} |")
            print(lines[-1], flush=True)
        lines.append(f"| {spec} | Hessian entries across stages (left out by FATROP) | | | | | | | "
                     f"{form['hessian_across']} of {form['hessian_entries']} |")
    text = "\n".join([
        "# FATROP against IPOPT on the fixed trot's MR problem", "",
        (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {cpu_name()} · CasADi {ca.__version__} · "
         f"ciplan {ciplan.__version__} · OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}"
         f" · load average (1 min) {load_before[0]:.1f} at the start, {os.getloadavg()[0]:.1f} "
         f"at the end, {(time.perf_counter() - started) / 60:.0f} min in all."), "",
        "`python -m benchmarks.fatrop_trot` (the module docstring says how the stage form is "
        f"made). Strict: success and every row and bound within {tolerance:g}. CPU of the "
        "second of two solves from the same start; sd ms/it: FATROP's search direction per "
        "iteration.", "",
        "| goal x,y,yaw,T | solver | strict | iterations | ms/it | sd ms/it | CPU s | objective "
        "| worst violation |", "|---|---|---|---|---|---|---|---|---|", *lines, "",
        f"CPU of FATROP / the planner's IPOPT: median {statistics.median(ratios):.2f} "
        f"(range {min(ratios):.2f}–{max(ratios):.2f}).", ""])
    print(text)
    write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
