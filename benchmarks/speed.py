"""Speed of the planner: a candidate configuration against the baseline, in the same run.

    python -m benchmarks.speed [--goals X,Y,YAW,T ...] [--modes pipeline trot]
                               [--set TABLE.KEY=VALUE ...] [--out benchmarks/results/speed.md]

For each goal and mode ("pipeline": MD → MR, ``ciplan.plan``; "trot": the fixed-trot planner,
MR alone, ``gait="trot"``) the plan is made twice, once with the baseline configuration
(``BASELINE``: IPOPT + MUMPS with IPOPT's own MUMPS scaling) and once with the candidate
(the defaults with the ``--set`` overrides; without them ``CANDIDATE``, the default MUMPS
scaling spelt out), one right after the other, the order
alternating from goal to goal, so that both see the same load on a shared machine. Every
run is cold: the cache of built problems is emptied first, so the build time is what a
``ciplan plan`` process pays.

Per goal, mode, configuration and stage (MD prelim, MD main, MR relaxed, MR fixed): build
time, IPOPT iterations, milliseconds per iteration and total (build + solve); per goal the
wall time of the whole plan (failed attempts of the retry policy included), the verifier's
verdict and where the plan came from; and the ratio baseline / candidate of the wall times.
Wall times depend on the load of the machine; iterations and ratios much less so.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from datetime import UTC, datetime

import casadi

import ciplan
import ciplan.pipeline
from ciplan._atomic import write_text_atomic
from benchmarks.pipeline import settings_from_overrides
from ciplan.settings import settings_from_dict

GOALS = ["1,0,0,2", "1,0.5,0,2", "0,0,1.5708,2", "1,1,1.5708,3", "2,0,0,4",
         "0.8,-0.4,0.3,2", "-0.6,0,0,2"]
"""The seven goals of the speed targets (x m, y m, yaw rad, horizon s)."""

BASELINE = {"solver": {"mumps_scaling": "auto", "mumps_permuting_scaling": "auto"}}
"""IPOPT's own MUMPS scaling (the planner's defaults before the speed work)."""

CANDIDATE = ["solver.mumps_scaling=\"rigorous\"", "solver.mumps_permuting_scaling=\"off\""]
"""The candidate's overrides when ``--set`` is not given: the current defaults, spelt out."""

STAGES = ("MD prelim", "MD main", "MR relaxed", "MR fixed")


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


def run(spec: str, mode: str, settings: PlannerSettings) -> dict:
    """One cold plan; its per-stage build/solve figures, wall time and verdict."""
    x, y, yaw, horizon = (float(v) for v in spec.split(","))
    cache = getattr(ciplan.pipeline, "_PROBLEM_CACHE", None)
    if cache is not None:
        cache.clear()
    started = time.perf_counter()
    plan = ciplan.plan((x, y, yaw), horizon=horizon, config=settings,
                       gait="trot" if mode == "trot" else "discover")
    wall = time.perf_counter() - started
    stages = {}
    for stage in plan.stages:
        entry = stages.setdefault(stage_group(stage), {"build": 0.0, "solve": 0.0,
                                                        "iterations": 0, "converged": True})
        entry["build"] += stage["build_time"]
        entry["solve"] += stage["solve_time"]
        entry["iterations"] += stage["iterations"]
        entry["converged"] &= bool(stage["success"]) or "preliminary" in stage["name"]
    return {"wall": wall, "stages": stages, "status": plan.status,
            "start": plan.settings.get("start", "?"), "attempt": plan.settings.get("attempt", 0)}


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
             "| goal x,y,yaw,T | stage | base build s | base it | base ms/it | base total s "
             "| cand build s | cand it | cand ms/it | cand total s | ratio |",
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
        lines.append(f"| {row['goal']} | **plan (wall)** | | | | **{base['wall']:.1f}** "
                     f"({verdict(base, mode)}) | | | | **{candidate['wall']:.1f}** "
                     f"({verdict(candidate, mode)}) | "
                     f"**{base['wall'] / candidate['wall']:.1f}** |")
    base_walls = [r["baseline"]["wall"] for r in rows]
    candidate_walls = [r["candidate"]["wall"] for r in rows]
    ratios = [b / c for b, c in zip(base_walls, candidate_walls)]
    strict = sum(r["candidate"]["status"] == "verified" and r["candidate"]["start"] == "discovery"
                 for r in rows) if mode == "pipeline" else sum(
                     r["candidate"]["status"] == "verified" for r in rows)
    what = "strict by MD → MR itself" if mode == "pipeline" else "strict"
    lines += ["", f"{mode}: median wall baseline {statistics.median(base_walls):.1f} s "
              f"(max {max(base_walls):.1f}), candidate {statistics.median(candidate_walls):.1f} s "
              f"(max {max(candidate_walls):.1f}); median ratio {statistics.median(ratios):.1f} "
              f"(range {min(ratios):.1f}–{max(ratios):.1f}); candidate {what}: "
              f"{strict}/{len(rows)}", ""]
    return lines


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
    parser.add_argument("--out", default="benchmarks/results/speed.md")
    args = parser.parse_args()
    configurations = {"baseline": settings_from_dict(BASELINE, "BASELINE"),
                      "candidate": settings_from_overrides(args.set or CANDIDATE)}
    load_before = os.getloadavg()
    started = time.perf_counter()
    results: dict[str, list[dict]] = {mode: [] for mode in args.modes}
    for index, spec in enumerate(args.goals):
        for mode in args.modes:
            order = ("baseline", "candidate") if index % 2 == 0 else ("candidate", "baseline")
            row = {"goal": spec}
            for name in order:
                row[name] = run(spec, mode, configurations[name])
                print(f"{spec:>16} {mode:8} {name:8} {row[name]['wall']:7.1f} s  "
                      f"{verdict(row[name], mode)}  " + "  ".join(
                          f"{stage}: {entry['iterations']} it" for stage, entry in
                          row[name]["stages"].items()), flush=True)
            results[mode].append(row)
    load_after = os.getloadavg()
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    lines = [
        "# Speed: a candidate configuration against the baseline", "",
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {cpu_name()} · {cores} cores · "
        f"Python {platform.python_version()} · CasADi {casadi.__version__} · ciplan "
        f"{ciplan.__version__} · OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}", "",
        f"Load average (1 min) {load_before[0]:.1f} at the start, {load_after[0]:.1f} at the end, "
        f"{(time.perf_counter() - started) / 60:.0f} min in all. The machine may be shared: wall "
        "times and ms per iteration grow with its load, the iterations do not, and the ratios "
        "little (baseline and candidate run back to back on each goal, the order alternating).", "",
        f"Baseline: the defaults with {BASELINE} (IPOPT + MUMPS with IPOPT's own MUMPS "
        f"scaling, the defaults before the speed work). Candidate: the defaults with {' '.join(args.set or CANDIDATE)}. Every run is cold (problems built anew); build time is "
        "the CasADi problem construction, total = build + solve; the plan's wall time also "
        "covers initialization, verification and any failed attempt of the retry policy. "
        "ratio = baseline / candidate.", ""]
    for mode in args.modes:
        lines += table(results[mode], mode)
    text = "\n".join(lines)
    print(text)
    write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
