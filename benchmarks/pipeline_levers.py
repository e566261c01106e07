"""Levers on the pipeline's IPOPT iterations, each against the defaults in the same run.

    python -m benchmarks.pipeline_levers [--goals X,Y,YAW,T ...] [--only NAME ...]
                                         [--preliminary-only]
                                         [--out benchmarks/results/pipeline_levers.md]

Each lever of ``LEVERS`` is a set of IPOPT overrides for the solves whose name matches a
pattern (the sub-stages: "MD preliminary", "MD main (w_CP=…)", "MR (ε=…)", "MR (modes
fixed)"; on top of the options the planner gives them, warm starts included) and settings
overrides (``TABLE.KEY=VALUE``, e.g. a shorter contact-weight continuation). The settings
for intermediate tolerances (``solver.intermediate_tolerance``, opt-in), MD main's warm
barrier parameter (``discovery.warm_start_mu``) and the regularized constraint rows of MR's
relaxed solves (``solver.constraint_regularization = "refinement"``) came out of these
levers. For each goal the plan MD → MR is made with the defaults and with each lever, one
planner sharing the built problems (so the first plan of a horizon pays the builds: compare
solve CPU, not plan CPU). Per lever and goal: the IPOPT iterations of each sub-stage, the
verifier's verdict and where the plan came from (MD → MR itself, or an attempt of the retry
policy), and the process CPU time of the solves (IPOPT and its function evaluations; not the
builds, the verifier or the start). Iterations do not depend on the machine's load; CPU times
little. The wall time of whole plans, builds included, is measured by ``benchmarks.speed``.
With ``--preliminary-only`` each plan stops after the MD preliminary solve (a screen of
levers on that solve alone: its iterations, CPU and objective; no verdict).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import time
from datetime import UTC, datetime
from unittest import mock

import ciplan
from benchmarks.pipeline import settings_from_overrides
from benchmarks.speed import GOALS, cpu_name
from ciplan._atomic import write_text_atomic
from ciplan.pipeline import Planner
from ciplan.solver import CONSTRAINT_REGULARIZATION
from ciplan.transcription.nlp import NLPBuilder

LOOSER = {"tol": 1e-2, "constr_viol_tol": 1e-3, "compl_inf_tol": 1e-2}
"""Looser intermediate tolerances than ``solver.INTERMEDIATE_TOLERANCES``."""

ACCEPTABLE = {"acceptable_tol": 1e-3, "acceptable_constr_viol_tol": 1e-4,
              "acceptable_compl_inf_tol": 1e-3, "acceptable_iter": 2}
"""IPOPT's acceptable-level stop after two acceptable iterations in a row (the barrier path
the same as with the final tolerances until then)."""

INTERMEDIATE = r"MD preliminary|MD main \(w_CP=1000\)|MD main \(w_CP=10000\)|MR \(ε=0\.001\)"
"""The sub-stages of the default continuations whose solution only starts the next one."""

OPT_IN = ["solver.intermediate_tolerance=\"loose\"", "discovery.warm_start_mu=1e-2"]
"""The opt-in pair: intermediate tolerances loose and MD main's warm barrier parameter 1e-2."""

LOOSE_TOLERANCES = {"tol": 1e-3, "constr_viol_tol": 1e-4, "compl_inf_tol": 1e-3}
"""``solver.INTERMEDIATE_TOLERANCES``, for a solve the setting does not reach."""

MD = r"^MD "
"""Every solve of MD (the preliminary and the main sub-stage's)."""

MD_REGULARIZED = {"perturb_always_cd": "yes",
                  "jacobian_regularization_value": CONSTRAINT_REGULARIZATION}
"""What ``solver.constraint_regularization`` sets in the problems it acts on."""

LEVERS: dict[str, tuple[dict[str, dict], list[str]]] = {
    "defaults": ({}, []),
    "MD main warm mu_init 1e-4 (the default before 2026-12-17)": (
        {}, ["discovery.warm_start_mu=1e-4"]),
    "MD main warm mu_init 1e-3": ({}, ["discovery.warm_start_mu=1e-3"]),
    "intermediate sub-stages loose": ({}, OPT_IN[:1]),
    "opt-in: intermediate loose, MD main warm mu_init 1e-2": ({}, OPT_IN),
    "w_CP (1e3, 1e5)": ({}, ["discovery.w_contact=[1e3, 1e5]"]),
    "w_CP (1e4, 1e5)": ({}, ["discovery.w_contact=[1e4, 1e5]"]),
    "MR ε=1e-3: mu_init 1e-2": ({r"MR \(ε=0\.001\)": {"mu_init": 1e-2}}, []),
    "MR ε=1e-6: mu_init 1e-4": ({r"MR \(ε=1e-06\)": {"mu_init": 1e-4}}, []),
    "MD main w_CP=1e3: mu_init 1e-2": ({r"MD main \(w_CP=1000\)": {"mu_init": 1e-2}}, []),
    "MD preliminary: mu_strategy adaptive": ({"MD preliminary": {"mu_strategy": "adaptive"}},
                                             []),
    "opt-in, and MD's last weight loose too": (
        {r"MD main \(w_CP=100000\)": LOOSE_TOLERANCES}, OPT_IN),
    "opt-in, preliminary capped at 100 iterations": (
        {}, [*OPT_IN, "discovery.preliminary_max_iterations=100"]),
    "acceptable-level stop (2 iterations), MD main warm mu_init 1e-2": (
        {INTERMEDIATE: ACCEPTABLE}, OPT_IN[1:]),
    "opt-in with intermediate tolerances 1e-2": ({INTERMEDIATE: LOOSER}, OPT_IN),
    "MD: constraint rows regularized (perturb_always_cd, 1e-6)": ({MD: MD_REGULARIZED}, []),
    "MD: first_hessian_perturbation 1e-2": ({MD: {"first_hessian_perturbation": 1e-2}}, []),
    "MD: perturb_dec_fact 0.9": ({MD: {"perturb_dec_fact": 0.9}}, []),
    "MD: inertia-free curvature test (neg_curv_test_tol 1e-11)": (
        {MD: {"neg_curv_test_tol": 1e-11}}, []),
    "MD preliminary: mu_init 1e-2": ({"MD preliminary": {"mu_init": 1e-2}}, []),
    "MD regularized, MD main warm mu_init 1e-2": ({MD: MD_REGULARIZED}, OPT_IN[1:]),
    "intermediate tolerances 1e-2 alone": ({INTERMEDIATE: LOOSER}, []),
    "ε continuation (1e-6) alone": ({}, ["refinement.epsilons=[1e-6]"]),
    "ε continuation (1e-2, 1e-6)": ({}, ["refinement.epsilons=[1e-2, 1e-6]"]),
    "MD preliminary alone at tolerances 1e-2": ({"MD preliminary": LOOSER}, []),
    "MD's intermediate solves at tolerances 1e-2 (MR's as the defaults)": (
        {r"MD preliminary|MD main \(w_CP=1000\)|MD main \(w_CP=10000\)": LOOSER}, []),
    "MR's ε solves: constraint rows regularized (perturb_always_cd, 1e-6)": (
        {r"^MR \(ε=": MD_REGULARIZED}, []),
    "MD preliminary: mu_superlinear_decrease_power 1.2": (
        {"MD preliminary": {"mu_superlinear_decrease_power": 1.2}}, []),
    "MD preliminary: mu_linear_decrease_factor 0.5": (
        {"MD preliminary": {"mu_linear_decrease_factor": 0.5}}, []),
    "MD preliminary: barrier_tol_factor 1": ({"MD preliminary": {"barrier_tol_factor": 1}}, []),
    "MD preliminary: mu_strategy adaptive, probing oracle": (
        {"MD preliminary": {"mu_strategy": "adaptive", "mu_oracle": "probing"}}, []),
    "MD preliminary: alpha_for_y full": ({"MD preliminary": {"alpha_for_y": "full"}}, []),
    "MD preliminary: mu_target 1e-4": ({"MD preliminary": {"mu_target": 1e-4}}, []),
    "MD preliminary: mu_target 1e-3": ({"MD preliminary": {"mu_target": 1e-3}}, []),
    "MD: alpha_for_y full": ({MD: {"alpha_for_y": "full"}}, []),
}
"""Lever name → (IPOPT overrides by solve-name pattern, settings overrides)."""


class PreliminaryDone(Exception):
    """Raised after the MD preliminary solve when a plan stops there (``--preliminary-only``)."""


def plan_with(planner: Planner, spec: str, rules: dict[str, dict], overrides: list[str],
              preliminary_only: bool = False) -> dict:
    """Plan ``spec`` with the lever's overrides; sub-stage iterations, verdict, solve CPU
    (``preliminary_only``: the MD preliminary solve alone, its objective instead of a
    verdict)."""
    settings = settings_from_overrides(overrides)
    solves: list[tuple[str, int, bool, float]] = []
    objectives: list[float] = []
    solve = NLPBuilder.solve

    def solve_with_rules(builder, name, initial, multipliers=None, ipopt_overrides=None,
                         monitor=None):
        extra = {key: value for pattern, options in rules.items() if re.search(pattern, name)
                 for key, value in options.items()}
        started = time.process_time()
        values, stats, lam = solve(builder, name, initial, multipliers,
                                   {**(ipopt_overrides or {}), **extra} or None, monitor)
        solves.append((name, stats.iterations, stats.success, time.process_time() - started))
        objectives.append(stats.objective)
        if preliminary_only and name == "MD preliminary":
            raise PreliminaryDone
        return values, stats, lam

    x, y, yaw, horizon = (float(v) for v in spec.split(","))
    with mock.patch.object(NLPBuilder, "solve", solve_with_rules):
        try:
            plan = planner.plan((x, y, yaw), horizon=horizon, config=settings)
        except PreliminaryDone:
            return {"solves": solves, "status": f"objective {objectives[0]:.4f}",
                    "start": "MD preliminary only", "attempt": 0}
    return {"solves": solves, "status": plan.status, "start": plan.settings["start"],
            "attempt": plan.settings["attempt"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="+", action="extend", metavar="X,Y,YAW,T",
                        help="goals (default: the seven of the speed targets); a goal with a "
                        "negative x goes as --goals=-0.6,0,0,2")
    parser.add_argument("--only", nargs="+", choices=list(LEVERS), metavar="NAME",
                        help="levers to measure besides the defaults")
    parser.add_argument("--preliminary-only", action="store_true",
                        help="stop each plan after the MD preliminary solve")
    parser.add_argument("--out", default="benchmarks/results/pipeline_levers.md")
    args = parser.parse_args()
    args.goals = args.goals or GOALS
    names = ["defaults", *[n for n in (args.only or LEVERS) if n != "defaults"]]
    planner = Planner(progress=False)
    load_before, started = os.getloadavg(), time.perf_counter()
    results: dict[str, list[dict]] = {name: [] for name in names}
    for spec in args.goals:
        for name in names:
            rules, overrides = LEVERS[name]
            result = plan_with(planner, spec, rules, overrides, args.preliminary_only)
            results[name].append(result)
            print(f"{spec:>16} {name:50} {verdict(result):28} solve CPU "
                  f"{sum(s[3] for s in result['solves']):6.2f} s  it "
                  + " ".join(f"{s[1]}" + ("" if s[2] else "!") for s in result["solves"]),
                  flush=True)
    lines = ["# Levers on the pipeline's iterations, each against the defaults in the same run",
             "", (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {cpu_name()} · ciplan "
                  f"{ciplan.__version__} · OMP_NUM_THREADS="
                  f"{os.environ.get('OMP_NUM_THREADS', 'unset')} · load average "
                  f"{load_before[0]:.1f} → {os.getloadavg()[0]:.1f} · "
                  f"{(time.perf_counter() - started) / 60:.0f} min"), "",
             ("Iterations of each sub-stage solve in order (! = not converged), the verdict, "
              "and the process CPU time of the solves (builds excluded). `python -m "
              "benchmarks.pipeline_levers`; the levers are defined there."), "",
             "| lever | " + " | ".join(args.goals) + " | iterations in all | solve CPU in all s "
             "| median solve CPU s | strict by MD → MR |",
             "|---|" + "---|" * (len(args.goals) + 4)]
    for name in names:
        rows = results[name]
        cpu = [sum(s[3] for s in r["solves"]) for r in rows]
        cells = [" ".join(f"{s[1]}" + ("" if s[2] else "!") for s in r["solves"])
                 + f" ({seconds:.1f} s{'' if strict(r) else ', ' + verdict(r)})"
                 for r, seconds in zip(rows, cpu)]
        lines.append(f"| {name} | " + " | ".join(cells)
                     + f" | {sum(s[1] for r in rows for s in r['solves'])} | {sum(cpu):.1f} | "
                     f"{statistics.median(cpu):.2f} | "
                     + ("—" if args.preliminary_only else f"{sum(strict(r) for r in rows)}/{len(rows)}")
                     + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    write_text_atomic(args.out, text)


def strict(result: dict) -> bool:
    """Verified and planned by MD → MR itself (the first attempt)."""
    return result["status"] == "verified" and result["start"] == "discovery"


def verdict(result: dict) -> str:
    if result["start"] == "MD preliminary only":
        return result["status"]
    origin = "MD → MR" if result["start"] == "discovery" else result["start"]
    return ("strict" if result["status"] == "verified" else "NOT strict") + f", {origin}"


if __name__ == "__main__":
    main()
