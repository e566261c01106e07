"""Benchmark of the pipeline stages on the goals of the discovery and refinement issues.

    python -m benchmarks.pipeline [--goals 1,0,0,2 ...] [--goals=-0.5,0,0,2] [--seeds 0 1] [--out benchmarks/results/pipeline.md]

For each goal and seed: wall time per stage (problem build included), IPOPT iterations,
final status, verifier verdict with the worst checks, the gait found and how much it differs
from the initialization pattern (share of foot-time samples whose contact state differs).
Prints a Markdown table and writes it with the machine, versions and date.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from datetime import datetime, timezone

import casadi
import numpy as np

import ciplan
from ciplan.discovery.initialization import initial_contact_pattern
from ciplan.goal import make_goal
from ciplan.model import SRBModel
from ciplan.robots import load_robot
from ciplan.settings import PlannerSettings, settings_from_dict
from ciplan.verify import gait_ascii, gait_statistics, verify

DEFAULT_GOALS = ["1,0,0,2", "1,0.5,0,2", "0,0,1.5708,2", "1,1,1.5708,3"]


def run_goal(spec: str, seed: int, robot_name: str, settings: PlannerSettings) -> dict:
    x, y, yaw, horizon = (float(v) for v in spec.split(","))
    robot = load_robot(robot_name)
    goal = make_goal(x, y, yaw, horizon)
    started = time.perf_counter()
    try:
        result = ciplan.plan(goal, robot=robot, config=settings, seed=seed)
    except ciplan.CiplanError as error:
        return {"goal": spec, "seed": seed, "error": str(error),
                "total": time.perf_counter() - started}
    total = time.perf_counter() - started
    report = verify(result)
    model = SRBModel(robot)
    contact = result.contact > 0.5
    pattern = initial_contact_pattern(model, model.nominal_state(), goal, settings.discovery,
                                      seed, result.t[:-1],
                                      settings.refinement.mode_init_threshold)
    gait = gait_statistics(contact, result.t)
    by_stage: dict[str, float] = {}
    iterations: dict[str, int] = {}
    for stage in result.stages:
        key = stage["stage"] + (" prelim" if "preliminary" in stage["name"] else "")
        by_stage[key] = by_stage.get(key, 0.0) + stage["build_time"] + stage["solve_time"]
        iterations[key] = iterations.get(key, 0) + stage["iterations"]
    end = result.base_position[-1, :2]
    return {
        "goal": spec, "seed": seed, "total": total,
        "end_error": float(np.hypot(end[0] - goal.x, end[1] - goal.y)),
        "times": by_stage, "iterations": iterations,
        "converged": all(s["success"] for s in result.stages if "preliminary" not in s["name"]),
        "start": f"{result.settings.get('start', '?')} (attempt {result.settings.get('attempt', 0) + 1})",
        "passed": report.passed,
        "failed": ", ".join(c.name for c in report.failed()) or "-",
        "pattern_difference": float(np.mean(contact != pattern)),
        "gait": gait, "ascii": gait_ascii(contact, result.t),
    }


def discovery_time(row: dict) -> float:
    """Both MD sub-stages of the attempt that produced the plan, problem builds included, s."""
    return row["times"].get("MD prelim", 0.0) + row["times"].get("MD", 0.0)


def settings_from_overrides(pairs: list[str]) -> PlannerSettings:
    """PlannerSettings with ``table.key=json_value`` overrides applied."""
    data: dict = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        table, _, field = key.partition(".")
        data.setdefault(table, {})[field] = json.loads(value)
    return settings_from_dict(data, "--set")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="+", action="extend", metavar="X,Y,YAW,T",
                        help="goals (default: the issues' four); a goal with a negative x "
                        "goes as --goals=-0.5,0,0,2")
    parser.add_argument("--seeds", nargs="*", type=int, default=[0])
    parser.add_argument("--robot", default="anymal_c")
    parser.add_argument("--out", default="benchmarks/results/pipeline.md")
    parser.add_argument("--set", nargs="*", default=[], metavar="TABLE.KEY=VALUE",
                        help="settings overrides, e.g. discovery.knot_interval=0.2 (JSON values)")
    args = parser.parse_args()
    settings = settings_from_overrides(args.set)
    args.goals = args.goals or DEFAULT_GOALS
    rows = []
    for spec in args.goals:
        for seed in args.seeds:
            row = run_goal(spec, seed, args.robot, settings)
            rows.append(row)
            print(row.get("ascii", row.get("error")), flush=True)
            print({k: v for k, v in row.items() if k not in ("ascii", "gait")}, flush=True)
    lines = [
        f"# Pipeline benchmark ({args.robot})", "",
        "Times are wall-clock of the attempt that produced the plan (MD prelim is capped in "
        "iterations by design; 'solves converged' excludes it). 'plan from' says whether the "
        "plan came from MD → MR ('discovery') or from the retry policy's fallback, MR from the "
        "periodic guess ('periodic'); the total includes failed earlier attempts.", "",
        f"settings overrides: {' '.join(args.set) or 'none (defaults)'}", "",
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC · {platform.node()} · "
        f"{platform.processor() or platform.machine()} · Python {platform.python_version()} · "
        f"CasADi {casadi.__version__} · ciplan {ciplan.__version__}", "",
        "| goal x,y,yaw,T | seed | plan from | MD prelim s (it) | MD main s (it) | MD s | MR s (it) | "
        "total s | solves converged | verifier | end to goal cm | switches/foot | "
        "shortest swing s | fewest feet down | differs from init |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['goal']} | {row['seed']} | error: {row['error']} ||||||||||||||")
            continue
        t, it, gait = row["times"], row["iterations"], row["gait"]
        cell = lambda key: f"{t.get(key, 0):.1f} ({it.get(key, 0)})"  # noqa: E731
        swings = [f["shortest_swing_s"] for f in gait["feet"].values()
                  if f["shortest_swing_s"] is not None]
        switches = [f["switches"] for f in gait["feet"].values()]
        lines.append(
            f"| {row['goal']} | {row['seed']} | {row['start']} | {cell('MD prelim')} | {cell('MD')} | "
            f"{discovery_time(row):.1f} | {cell('MR')} | "
            f"{row['total']:.1f} | {'yes' if row['converged'] else 'no'} | "
            f"{'pass' if row['passed'] else 'FAIL: ' + row['failed']} | "
            f"{100 * row['end_error']:.1f} | "
            f"{np.mean(switches):.1f} | "
            f"{min(swings) if swings else float('nan'):.2f} | {gait['fewest_feet_in_contact']} | "
            f"{100 * row['pattern_difference']:.1f} % |")
    totals = [row["total"] for row in rows if "error" not in row]
    if totals:
        discovered = [row for row in rows if row.get("start", "").startswith("discovery")]
        lines += ["", f"median total: {statistics.median(totals):.1f} s over {len(totals)} runs; "
                  f"strict passes: {sum(r.get('passed', False) for r in rows)}/{len(rows)}; "
                  f"plans by MD → MR itself: {len(discovered)}/{len(rows)}"]
        if discovered:
            lines.append(f"median MD (both sub-stages, builds included) over those: "
                         f"{statistics.median(discovery_time(r) for r in discovered):.1f} s")
    text = "\n".join(lines) + "\n"
    print(text)
    from ciplan._atomic import write_text_atomic

    write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
