"""Terrain suite: strict passes per terrain and method, who made the plan, median time.

    python -m benchmarks.terrain [--terrains block gap ...] [--methods pipeline trot]
                                 [--tasks 3] [--out benchmarks/results/terrain.md]

Methods: ``pipeline`` (MD → MR, then the retry policy's fallback, MR from the periodic guess)
and ``trot`` (MR with a fixed trot). A refused task (the planner's pre-check says no plan
exists) counts as a refusal, never as a pass; every plan is judged by the verifier alone.
Each solve is capped at ``--solve-limit`` s of wall time (IPOPT's max_wall_time).
"""

from __future__ import annotations

import argparse
import statistics
import time
import tomllib
from pathlib import Path

import ciplan
from benchmarks.run import machine_stamp
from ciplan.errors import CiplanError
from ciplan.goal import make_goal
from ciplan.settings import PlannerSettings

SUITE = Path(__file__).with_name("terrain.toml")


def run_task(task: dict, method: str, settings: PlannerSettings) -> dict:
    goal = make_goal(task["x"], task["y"], task.get("yaw"), horizon=task["horizon"])
    started = time.perf_counter()
    try:
        plan = ciplan.plan(goal, terrain=task["terrain"], config=settings,
                           gait="trot" if method == "trot" else "discover", progress=False)
    except CiplanError as error:
        return {"outcome": "refused", "time": time.perf_counter() - started,
                "note": str(error)[:90]}
    verdict = ciplan.verify(plan)
    by = ("trot" if method == "trot" else
          "MD → MR" if plan.settings.get("start") == "discovery" else "fallback")
    return {"outcome": "pass" if verdict.passed else "fail", "by": by,
            "time": time.perf_counter() - started,
            "note": "" if verdict.passed else verdict.summary_line()[:90]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrains", nargs="*")
    parser.add_argument("--methods", nargs="*", default=["pipeline", "trot"])
    parser.add_argument("--tasks", type=int, default=10, help="first N tasks of each terrain")
    parser.add_argument("--solve-limit", type=float, default=120.0)
    parser.add_argument("--out", default="benchmarks/results/terrain.md")
    args = parser.parse_args()
    tasks = tomllib.loads(SUITE.read_text())["task"]
    settings = PlannerSettings.model_validate(
        {"solver": {"max_wall_time": args.solve_limit}})
    rows, per_task = [], []
    stamp = machine_stamp()
    terrains = args.terrains or list(dict.fromkeys(t["terrain"] for t in tasks))
    for terrain in terrains:
        chosen = [t for t in tasks if t["terrain"] == terrain][:args.tasks]
        for method in args.methods:
            results = []
            for task in chosen:
                result = run_task(task, method, settings)
                results.append(result)
                per_task.append((task["name"], method, result))
                print(f"{task['name']:<20} {method:<9} {result['outcome']:<8} "
                      f"{result.get('by', ''):<9} {result['time']:6.1f} s  {result['note']}",
                      flush=True)
            rows.append(summary_row(terrain, method, results))
            write(Path(args.out), rows, per_task, stamp, args)
    print("\n".join(table(rows)))


def summary_row(terrain: str, method: str, results: list[dict]) -> tuple:
    passes = [r for r in results if r["outcome"] == "pass"]
    return (terrain, method, len(results), len(passes),
            sum(r.get("by") == "MD → MR" for r in passes),
            sum(r.get("by") == "fallback" for r in passes),
            sum(r["outcome"] == "refused" for r in results),
            statistics.median(r["time"] for r in results))


def table(rows: list[tuple]) -> list[str]:
    header = ("| terrain | method | tasks | strict | by MD → MR | by fallback | refused | "
              "median time (s) |")
    return ([header, "|---|---|---|---|---|---|---|---|"]
            + [f"| {t} | {m} | {n} | {p} | {md} | {fb} | {rf} | {tm:.1f} |"
               for t, m, n, p, md, fb, rf, tm in rows])


def write(out: Path, rows: list[tuple], per_task: list, stamp: dict, args) -> None:
    """The tables so far (rewritten after each terrain and method: an interrupted run keeps
    what it finished)."""
    title = (f"{stamp['date_utc']} UTC · {stamp['cpu']} · {stamp['cores']} cores · Python "
             f"{stamp['python']} · CasADi {stamp['casadi']} · ciplan {stamp['ciplan']} "
             f"({stamp['commit']}) · solve limit {args.solve_limit:g} s")
    lines = [title, ""]
    lines += table(rows)
    lines += ["", "| task | method | outcome | by | time (s) | note |", "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {m} | {r['outcome']} | {r.get('by', '')} | {r['time']:.1f} | "
              f"{r['note']} |" for name, m, r in per_task]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
