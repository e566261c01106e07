"""Speed of the planner: a candidate configuration against the baseline, in the same run.

    python -m benchmarks.speed [--goals X,Y,YAW,T ...] [--modes pipeline trot]
                               [--set TABLE.KEY=VALUE ...] [--baseline-set TABLE.KEY=VALUE ...]
                               [--out benchmarks/results/speed.md]

For each goal and mode ("pipeline": MD → MR, ``ciplan.plan``; "trot": the fixed-trot planner,
MR alone, ``gait="trot"``) the plan is made twice, once with the baseline configuration
(``BASELINE``: the defaults before rows were handed over as bounds and the constraint rows
regularized: IPOPT + MUMPS as before; or the defaults with the ``--baseline-set`` overrides)
and once with the candidate (the defaults with the ``--set`` overrides;
without them ``CANDIDATE``: the defaults), one right after the other, the order
alternating from goal to goal, so that both see the same load on a shared machine. Every
run is cold: each plan has a planner of its own (no built problem reused), so the build time
is what a ``ciplan plan`` process pays. With ``--warm`` the same planner then plans the goal
once more, reusing its built problems (what a second goal of the same horizon costs in one
process: ``ciplan batch``, a notebook).

Per goal, mode, configuration and stage (MD prelim, MD main, MR relaxed, MR fixed): build
time, IPOPT iterations, milliseconds per iteration and total (build + solve); per goal the
wall time of the whole plan (failed attempts of the retry policy included) and the process
CPU time it took, the verifier's verdict and where the plan came from; and the ratio
baseline / candidate of the wall times. Wall times depend on the load of the machine; CPU
times and iterations much less so. For the pipeline a second table lists each solve (the
sub-stages: MD preliminary, each weight of MD main's contact-weight continuation, each ε of
MR's relaxed solves, the fixed-mode re-solve) with its build time, iterations and process CPU
time, and the sub-stages summed over the goals.

A change of code rather than of settings is measured with ``--baseline-tree DIR``: the
baseline plans with the ciplan of ``DIR/src`` (e.g. an export of the main branch,
``git archive main | tar -x -C DIR``), the candidate with this tree's, each plan (and its
warm repeat) in a fresh process, so that a cold plan is a process's first plan for both.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import casadi

import ciplan
from benchmarks.pipeline import settings_from_overrides
from ciplan._atomic import write_text_atomic
from ciplan.pipeline import Planner
from ciplan.settings import PlannerSettings, settings_from_dict

GOALS = ["1,0,0,2", "1,0.5,0,2", "0,0,1.5708,2", "1,1,1.5708,3", "2,0,0,4",
         "0.8,-0.4,0.3,2", "-0.6,0,0,2"]
"""The seven goals of the speed targets (x m, y m, yaw rad, horizon s)."""

BASELINE = {"solver": {"row_bounds": "never", "constraint_regularization": "never",
                       "refinement_on_demand": "never"}}
"""The defaults before this work: every constraint row stays a row, IPOPT regularizes the
constraint rows only of a KKT matrix it finds singular and refines every KKT solve at least
once."""

CANDIDATE: list[str] = []
"""The candidate's overrides when ``--set`` is not given: none (the current defaults)."""

STAGES = ("MD prelim", "MD main", "MR relaxed", "MR fixed")

ROOT = Path(__file__).resolve().parent.parent
"""This tree (its ``src`` holds the candidate's ciplan with ``--baseline-tree``)."""


def stage_group(stage: dict) -> str:
    if stage["stage"] == "MD":
        return "MD prelim" if "preliminary" in stage["name"] else "MD main"
    return "MR fixed" if "fixed" in stage["name"] else "MR relaxed"


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run(spec: str, mode: str, settings: PlannerSettings, planner: Planner) -> dict:
    """One plan by ``planner``; its per-stage build/solve figures, wall and CPU time, verdict."""
    x, y, yaw, horizon = (float(v) for v in spec.split(","))
    started, cpu_started = time.perf_counter(), time.process_time()
    plan = planner.plan((x, y, yaw), horizon=horizon, config=settings,
                        gait="trot" if mode == "trot" else "discover")
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    stages, solves = {}, []
    for stage in plan.stages:
        solves.append({"name": stage["name"], "build": stage["build_time"],
                       "cpu": stage.get("solve_cpu_time", 0.0), "iterations": stage["iterations"],
                       "converged": bool(stage["success"])})
        entry = stages.setdefault(stage_group(stage), {"build": 0.0, "solve": 0.0,
                                                        "iterations": 0, "converged": True})
        entry["build"] += stage["build_time"]
        entry["solve"] += stage["solve_time"]
        entry["iterations"] += stage["iterations"]
        entry["converged"] &= bool(stage["success"]) or "preliminary" in stage["name"]
    return {"wall": wall, "cpu": cpu, "stages": stages, "solves": solves, "status": plan.status,
            "start": plan.settings.get("start", "?"), "attempt": plan.settings.get("attempt", 0)}


def run_in_process(tree: Path, spec: str, mode: str, overrides: list[str],
                   warm: bool) -> list[dict]:
    """``run`` in a fresh process with the ciplan of ``tree``/src and the settings overrides
    (the plan, and its warm repeat with the same planner when ``warm``)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree / "src"), str(ROOT)]),
           "PYTHONDONTWRITEBYTECODE": "1"}
    command = [sys.executable, "-m", "benchmarks.speed", f"--worker={spec}", "--modes", mode,
               *(["--warm"] if warm else []), "--set", *overrides]
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode:
        raise RuntimeError(f"the plan of {spec} ({mode}) with {tree} failed:\n{done.stderr}")
    return json.loads(done.stdout.splitlines()[-1])


def worker(spec: str, mode: str, overrides: list[str], warm: bool) -> None:
    """Print the ``run`` results of a plan (and its warm repeat) as one JSON line."""
    planner = Planner(progress=False)
    settings = settings_from_overrides(overrides)
    print(json.dumps([run(spec, mode, settings, planner) for _ in range(2 if warm else 1)]))


def stage_cells(entry: dict | None) -> str:
    if entry is None:
        return "– | – | – | –"
    per_iteration = 1000 * entry["solve"] / max(entry["iterations"], 1)
    mark = "" if entry["converged"] else " (not converged)"
    return (f"{entry['build']:.2f} | {entry['iterations']}{mark} | {per_iteration:.0f} | "
            f"{entry['build'] + entry['solve']:.2f}")


def verdict(result: dict, mode: str) -> str:
    origin = ("fixed trot" if mode == "trot" else
              "MD → MR" if result["start"] == "discovery" else result["start"])
    strict = "strict" if result["status"] == "verified" else "NOT strict"
    return f"{strict}, {origin}" + (f" (attempt {result['attempt'] + 1})" if result["attempt"] else "")


def table(rows: list[dict], mode: str) -> list[str]:
    lines = [f"### {mode}", "",
             ("| goal x,y,yaw,T | stage | base build s | base it | base ms/it | base total s "
             "| cand build s | cand it | cand ms/it | cand total s | ratio |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        base, candidate = row["baseline"], row["candidate"]
        for name in STAGES:
            b, c = base["stages"].get(name), candidate["stages"].get(name)
            if b is None and c is None:
                continue
            ratio = ""
            if b is not None and c is not None:
                ratio = f"{(b['build'] + b['solve']) / max(c['build'] + c['solve'], 1e-9):.1f}"
            lines.append(f"| {row['goal']} | {name} | {stage_cells(b)} | {stage_cells(c)} | {ratio} |")
        plans = [("plan (wall)", "baseline", "candidate")]
        if "baseline_warm" in row:
            plans.append(("plan again (warm)", "baseline_warm", "candidate_warm"))
        for label, b_key, c_key in plans:
            b, c = row[b_key], row[c_key]
            lines.append(f"| {row['goal']} | **{label}** | | | | **{b['wall']:.2f}** (CPU "
                         f"{b['cpu']:.2f}; {verdict(b, mode)}) | | | | **{c['wall']:.2f}** (CPU "
                         f"{c['cpu']:.2f}; {verdict(c, mode)}) | **{b['wall'] / c['wall']:.1f}** |")
    strict = sum(r["candidate"]["status"] == "verified" and r["candidate"]["start"] == "discovery"
                 for r in rows) if mode == "pipeline" else sum(
                     r["candidate"]["status"] == "verified" for r in rows)
    what = "strict by MD → MR itself" if mode == "pipeline" else "strict"
    lines += ["", f"{mode}, candidate {what}: {strict}/{len(rows)}.", ""]
    for key, label in (("", "cold"), ("_warm", "warm")):
        if "baseline" + key not in rows[0]:
            continue
        for measure in ("wall", "cpu"):
            base = [r["baseline" + key][measure] for r in rows]
            candidate = [r["candidate" + key][measure] for r in rows]
            ratios = [b / c for b, c in zip(base, candidate)]
            lines.append(f"- {label}, {measure}: median baseline {statistics.median(base):.2f} s "
                         f"(max {max(base):.2f}), candidate {statistics.median(candidate):.2f} s "
                         f"(max {max(candidate):.2f}); median ratio "
                         f"{statistics.median(ratios):.2f} (range {min(ratios):.2f}–"
                         f"{max(ratios):.2f})")
    lines.append("")
    return lines


def sub_stage_table(rows: list[dict]) -> list[str]:
    """Each solve of the attempt that gave each plan (the sub-stages: MD's contact-weight
    continuation, MR's ε continuation, the fixed-mode re-solve), baseline and candidate side
    by side: build time, iterations, process CPU time of the solve and per iteration; then the
    sub-stages summed over the goals."""
    lines = ["#### per sub-stage (cold plans; CPU of each solve, builds apart)", "",
             ("| goal x,y,yaw,T | sub-stage | base build s | base it | base CPU s | base ms/it "
              "| cand build s | cand it | cand CPU s | cand ms/it |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    totals: dict[str, dict[str, list[float]]] = {}

    def cells(entry: dict | None) -> str:
        if entry is None:
            return "– | – | – | –"
        mark = "" if entry["converged"] else " (not converged)"
        return (f"{entry['build']:.2f} | {entry['iterations']}{mark} | {entry['cpu']:.2f} | "
                f"{1000 * entry['cpu'] / max(entry['iterations'], 1):.0f}")

    for row in rows:
        by_name = {key: {solve["name"]: solve for solve in row[key].get("solves", [])}
                   for key in ("baseline", "candidate")}
        names = list(dict.fromkeys([*by_name["baseline"], *by_name["candidate"]]))
        for name in names:
            b, c = by_name["baseline"].get(name), by_name["candidate"].get(name)
            lines.append(f"| {row['goal']} | {name} | {cells(b)} | {cells(c)} |")
            total = totals.setdefault(name, {"baseline": [0, 0.0, 0.0], "candidate": [0, 0.0, 0.0]})
            for key, entry in (("baseline", b), ("candidate", c)):
                if entry is not None:
                    total[key][0] += entry["iterations"]
                    total[key][1] += entry["cpu"]
                    total[key][2] += entry["build"]
    lines += ["", ("| sub-stage, all goals | base build s | base it | base CPU s | base ms/it "
                   "| cand build s | cand it | cand CPU s | cand ms/it |"),
              "|---|---|---|---|---|---|---|---|---|"]
    for name, total in totals.items():
        parts = [f"{t[2]:.1f} | {t[0]} | {t[1]:.1f} | {1000 * t[1] / max(t[0], 1):.0f}"
                 for t in (total["baseline"], total["candidate"])]
        lines.append(f"| {name} | {parts[0]} | {parts[1]} |")
    return [*lines, ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="+", default=GOALS, metavar="X,Y,YAW,T",
                        help="goals (default: the seven of the speed targets); a goal with a "
                        "negative x goes as --goals=-0.6,0,0,2")
    parser.add_argument("--modes", nargs="+", default=["pipeline", "trot"],
                        choices=["pipeline", "trot"])
    parser.add_argument("--set", nargs="*", default=[], metavar="TABLE.KEY=VALUE",
                        help="the candidate's settings overrides (JSON values); default: "
                        + " ".join(CANDIDATE))
    parser.add_argument("--baseline-set", nargs="*", default=None, metavar="TABLE.KEY=VALUE",
                        help="the baseline's settings overrides of the defaults (JSON values); "
                        f"default: {BASELINE}")
    parser.add_argument("--warm", action="store_true",
                        help="also plan each goal a second time with the same planner "
                        "(its built problems reused)")
    parser.add_argument("--baseline-tree", type=Path, metavar="DIR",
                        help="the baseline plans with the ciplan of DIR/src, the candidate with "
                        "this tree's, each plan in a fresh process (a change of code)")
    parser.add_argument("--worker", metavar="X,Y,YAW,T", help=argparse.SUPPRESS)
    parser.add_argument("--out", default="benchmarks/results/speed.md")
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.modes[0], args.set, args.warm)
        return
    if args.baseline_tree is not None and not (args.baseline_tree / "src" / "ciplan").is_dir():
        parser.error(f"--baseline-tree {args.baseline_tree}: no src/ciplan there")
    baseline = (settings_from_dict(BASELINE, "BASELINE") if args.baseline_set is None
                else settings_from_overrides(args.baseline_set))
    configurations = {"baseline": baseline,
                      "candidate": settings_from_overrides(args.set or CANDIDATE)}
    load_before = os.getloadavg()
    started = time.perf_counter()
    results: dict[str, list[dict]] = {mode: [] for mode in args.modes}
    for index, spec in enumerate(args.goals):
        for mode in args.modes:
            order = ("baseline", "candidate") if index % 2 == 0 else ("candidate", "baseline")
            row = {"goal": spec}
            for name in order:
                runs = [name, name + "_warm"] if args.warm else [name]
                if args.baseline_tree is not None:
                    tree = args.baseline_tree if name == "baseline" else ROOT
                    overrides = (args.baseline_set or []) if name == "baseline" else args.set
                    row.update(zip(runs, run_in_process(tree.resolve(), spec, mode, overrides,
                                                        args.warm)))
                else:
                    planner = Planner(progress=False)
                    for key in runs:
                        row[key] = run(spec, mode, configurations[name], planner)
                for key in runs:
                    print(f"{spec:>16} {mode:8} {key:14} {row[key]['wall']:7.2f} s  CPU "
                          f"{row[key]['cpu']:6.2f} s  {verdict(row[key], mode)}  " + "  ".join(
                              f"{stage}: {entry['iterations']} it" for stage, entry in
                              row[key]["stages"].items()), flush=True)
            results[mode].append(row)
    load_after = os.getloadavg()
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    lines = [
        "# Speed: a candidate configuration against the baseline", "",
        (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {cpu_name()} · {cores} cores · "
        f"Python {platform.python_version()} · CasADi {casadi.__version__} · ciplan "
        f"{ciplan.__version__} · OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}"), "",
        (f"Load average (1 min) {load_before[0]:.1f} at the start, {load_after[0]:.1f} at the end, "
        f"{(time.perf_counter() - started) / 60:.0f} min in all. The machine may be shared: wall "
        "times and ms per iteration grow with its load, the iterations do not, and the ratios "
        "little (baseline and candidate run back to back on each goal, the order alternating)."), "",
        ("Baseline: the defaults with "
         + (str(BASELINE) if args.baseline_set is None else " ".join(args.baseline_set) or "nothing")
         if args.baseline_tree is None else
         f"Baseline: the ciplan of {args.baseline_tree}"
         + (f" with {' '.join(args.baseline_set)}" if args.baseline_set else "")
         + ", candidate: this tree's, each plan (and its warm repeat) in a fresh process")
        + ". Candidate: the defaults"
        + (f" with {' '.join(args.set or CANDIDATE)}" if args.set or CANDIDATE else "")
        + ". A cold run builds its problems anew (a planner of its own); a warm run is the "
        "same planner's second plan of the goal. Build time is the CasADi problem "
        "construction, total = build + solve (a solve's time includes choosing or building "
        "its solver variant); the plan's wall time also covers initialization, verification "
        "and any failed attempt of the retry policy; CPU is the process CPU time of the plan. "
        "ratio = baseline / candidate (wall).", ""]
    for mode in args.modes:
        lines += table(results[mode], mode)
        if mode == "pipeline":
            lines += sub_stage_table(results[mode])
    text = "\n".join(lines)
    print(text)
    write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
