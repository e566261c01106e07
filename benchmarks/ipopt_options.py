"""IPOPT options on the fixed trot's MR problem: iterations and CPU time of the same solve.

    python -m benchmarks.ipopt_options [--goals X,Y,YAW,T ...] [--only NAME ...]
                                       [--out benchmarks/results/ipopt_options_trot.md]

For each goal the fixed trot is planned once with the defaults; the start, the parameters and
the variable bounds of its MR fixed-mode solve stay in its built problem, which is then solved
again from that start with each option set of ``OPTION_SETS`` on top of the defaults' IPOPT
options (the same rows as bounds, the same tolerances: strict convergence means IPOPT's
``Solve_Succeeded`` and every row within ``solver.constraint_tolerance``). Per option set: the
solves converged, the IPOPT iterations per goal and in all, and the median and total process
CPU time of the solves (each solved twice, the second timed: the first builds the solver
variant of the options). The iterations do not depend on the machine's load; CPU times little.
Whether a plan is strict (the verifier) is measured by ``benchmarks.speed``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from datetime import UTC, datetime
from unittest import mock

import ciplan
from benchmarks.speed import GOALS, cpu_name
from ciplan._atomic import write_text_atomic
from ciplan.pipeline import Planner
from ciplan.settings import PlannerSettings
from ciplan.transcription.nlp import NLPBuilder

NEVER = {"perturb_always_cd": "no", "jacobian_regularization_value": 1e-8}
"""IPOPT's own defaults of the two options ``solver.constraint_regularization`` sets."""

OPTION_SETS: dict[str, dict] = {
    "IPOPT's constraint regularization (constraint_regularization = never)": NEVER,
    "defaults (constraint_regularization = refinement)": {},
    "mu_strategy adaptive": {**NEVER, "mu_strategy": "adaptive"},
    "mu_strategy adaptive, mu_oracle probing": {**NEVER, "mu_strategy": "adaptive",
                                                "mu_oracle": "probing"},
    "mu_init 1e-2": {**NEVER, "mu_init": 1e-2},
    "mu_init 1e-3": {**NEVER, "mu_init": 1e-3},
    "bound_push = bound_frac = 1e-4": {**NEVER, "bound_push": 1e-4, "bound_frac": 1e-4},
    "bound_push = bound_frac = 0.1": {**NEVER, "bound_push": 0.1, "bound_frac": 0.1},
    "nlp_scaling_method none": {**NEVER, "nlp_scaling_method": "none"},
    "alpha_for_y min-dual-infeas": {**NEVER, "alpha_for_y": "min-dual-infeas"},
    "bound_mult_init_method mu-based": {**NEVER, "bound_mult_init_method": "mu-based"},
    "perturb_always_cd, jacobian_regularization_value 1e-8 (IPOPT's)": {
        "jacobian_regularization_value": 1e-8},
    "jacobian_regularization_value 1e-6 alone": {"perturb_always_cd": "no"},
    "perturb_always_cd, jacobian_regularization_value 3e-7": {
        "jacobian_regularization_value": 3e-7},
    "perturb_always_cd, jacobian_regularization_value 1e-5": {
        "jacobian_regularization_value": 1e-5},
    "perturb_always_cd, jacobian_regularization_value 1e-4": {
        "jacobian_regularization_value": 1e-4},
    "perturb_always_cd, jacobian_regularization_exponent 0.5": {
        "jacobian_regularization_exponent": 0.5},
    "defaults, mu_init 1e-2": {"mu_init": 1e-2},
    "defaults, alpha_for_y min-dual-infeas": {"alpha_for_y": "min-dual-infeas"},
    "defaults, fast_step_computation": {"fast_step_computation": "yes"},
    "defaults, min_refinement_steps 0": {"min_refinement_steps": 0},
    "defaults, barrier_tol_factor 100": {"barrier_tol_factor": 100.0},
    "defaults, mu_linear_decrease_factor 0.1": {"mu_linear_decrease_factor": 0.1},
    "defaults, mu_superlinear_decrease_power 1.8": {"mu_superlinear_decrease_power": 1.8},
    "defaults, constr_mult_init_max 0": {"constr_mult_init_max": 0.0},
    "defaults, max_soc 0": {"max_soc": 0},
    "defaults, mumps_pivtol 1e-8": {"mumps_pivtol": 1e-8},
    "defaults, mumps_scaling none": {"mumps_scaling": 0},
    "defaults, hessian_approximation limited-memory": {
        "hessian_approximation": "limited-memory"},
    "defaults, MUMPS ordering AMD (mumps_pivot_order 0)": {"mumps_pivot_order": 0},
    "defaults, MUMPS ordering AMF (mumps_pivot_order 2)": {"mumps_pivot_order": 2},
    "defaults, MUMPS ordering PORD (mumps_pivot_order 4)": {"mumps_pivot_order": 4},
    "defaults, MUMPS ordering QAMD (mumps_pivot_order 6)": {"mumps_pivot_order": 6},
    "defaults, MUMPS scaling iterative (mumps_scaling 7)": {"mumps_scaling": 7},
    "defaults, mumps_mem_percent 100": {"mumps_mem_percent": 100},
}
"""IPOPT overrides of each option set (on top of the defaults' options, which regularize
the constraint rows with jacobian_regularization_value 1e-6 and perturb_always_cd)."""


def recorded_fixed_mode_solve(spec: str) -> tuple[NLPBuilder, dict]:
    """Plan the fixed trot of ``spec`` (x, y, yaw, T) with the defaults; the built problem of
    its MR fixed-mode solve and the start that solve was given."""
    x, y, yaw, horizon = (float(v) for v in spec.split(","))
    original = NLPBuilder.solve
    recorded: dict = {}

    def solve(builder, name, initial, *args, **kwargs):
        if name.startswith("MR (modes fixed") and not recorded:
            recorded.update(builder=builder, initial={k: v.copy() for k, v in initial.items()})
        return original(builder, name, initial, *args, **kwargs)

    with mock.patch.object(NLPBuilder, "solve", solve):
        Planner(progress=False).plan((x, y, yaw), horizon=horizon, gait="trot")
    return recorded["builder"], recorded["initial"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="+", default=GOALS, metavar="X,Y,YAW,T")
    parser.add_argument("--only", nargs="+", choices=list(OPTION_SETS), default=list(OPTION_SETS))
    parser.add_argument("--out", default="benchmarks/results/ipopt_options_trot.md")
    args = parser.parse_args()
    tolerance = PlannerSettings().solver.constraint_tolerance
    load_before, started = os.getloadavg(), time.perf_counter()
    problems = [recorded_fixed_mode_solve(spec) for spec in args.goals]
    rows = []
    for name in args.only:
        results = []
        for builder, initial in problems:
            overrides = OPTION_SETS[name] or None
            builder.solve(name, initial, ipopt_overrides=overrides)
            cpu_started = time.process_time()
            _, stats, _ = builder.solve(name, initial, ipopt_overrides=overrides)
            cpu = time.process_time() - cpu_started
            worst = max(v["value"] for v in stats.violations.values())
            results.append((stats.iterations, cpu, stats.status == "Solve_Succeeded"
                            and worst <= tolerance))
        strict = sum(r[2] for r in results)
        rows.append(f"| {name} | {strict}/{len(results)} | "
                    + " ".join(str(r[0]) for r in results)
                    + f" | {sum(r[0] for r in results)} | {statistics.median(r[1] for r in results):.2f}"
                    f" | {sum(r[1] for r in results):.2f} |")
        print(rows[-1], flush=True)
    lines = [
        "# IPOPT options on the fixed trot's MR problem", "",
        (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {cpu_name()} · ciplan {ciplan.__version__} · "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')} · load average (1 min) "
        f"{load_before[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, "
        f"{(time.perf_counter() - started) / 60:.0f} min in all."), "",
        "`python -m benchmarks.ipopt_options`: each goal's MR fixed-mode solve of the fixed "
        "trot solved again from the same start with each option set; strict = IPOPT's "
        f"Solve_Succeeded with every row within {tolerance:g}. Goals: "
        + ", ".join(args.goals) + " (x, y, yaw, T).", "",
        ("| option set | strict | IPOPT iterations per goal | iterations in all | median CPU s "
        "| total CPU s |"), "|---|---|---|---|---|---|", *rows, ""]
    text = "\n".join(lines)
    print(text)
    write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
