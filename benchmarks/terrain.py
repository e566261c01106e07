"""Terrain suite: strict passes per terrain and method, who made the plan, median time, and
how many of the strict plans track in MuJoCo.

    python -m benchmarks.terrain [--suite benchmarks/terrain.toml] [--terrains block gap ...]
                                 [--names step_0.2m ...] [--methods pipeline trot]
                                 [--tasks 3] [--config FILE] [--simulate] [--plans DIR]
                                 [--out benchmarks/results/terrain.md]

Methods: ``pipeline`` (MD → MR, then the retry policy's fallbacks: MR from the periodic guess,
off level ground the fixed trot) and ``trot`` (MR with a fixed trot). A refused task (the planner's pre-check says no plan
exists) counts as a refusal, never as a pass; every plan is judged by the verifier alone.
Each solve is capped at ``--solve-limit`` s of wall time (IPOPT's max_wall_time). A task's
``terrain`` is a built-in name or a terrain TOML file relative to the suite file
(``terrain_moderate.toml``: features a walking gait can cross, ``terrains/``). With
``--simulate`` each strict plan is tracked on the full robot in MuJoCo on its terrain (the
``sim`` extra), default simulation settings; ``--plans`` keeps every plan file.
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
from ciplan.settings import PlannerSettings, load_settings

SUITE = Path(__file__).with_name("terrain.toml")


def task_terrain(task: dict, suite: Path) -> str:
    """A task's terrain: a built-in name, or its TOML file resolved against the suite file."""
    name = task["terrain"]
    return str(suite.parent / name) if name.endswith(".toml") else name


def run_task(task: dict, method: str, settings: PlannerSettings, suite: Path,
             simulate: bool = False, plans: Path | None = None) -> dict:
    goal = make_goal(task["x"], task["y"], task.get("yaw"), horizon=task["horizon"])
    started = time.perf_counter()
    try:
        plan = ciplan.plan(goal, terrain=task_terrain(task, suite), config=settings,
                           gait="trot" if method == "trot" else "discover", progress=False)
    except CiplanError as error:
        return {"outcome": "refused", "time": time.perf_counter() - started,
                "note": str(error)[:90]}
    verdict = ciplan.verify(plan)
    start = plan.settings.get("start")
    by = ("trot" if method == "trot" else "MD → MR" if start == "discovery"
          else f"fallback ({start})")
    result = {"outcome": "pass" if verdict.passed else "fail", "by": by,
              "time": time.perf_counter() - started,
              "note": "" if verdict.passed else verdict.summary_line()[:90]}
    if plans is not None:
        plans.mkdir(parents=True, exist_ok=True)
        plan.save(plans / f"{task['name']}_{method}.npz")
    if simulate and verdict.passed:
        result.update(track(plan))
    return result


def track(plan) -> dict:
    """MuJoCo tracking of a strict plan: tracked or not, and why not (failed checks, the
    first bodies other than the feet that touched the terrain)."""
    from ciplan.sim import simulate

    report = simulate(plan)
    why = ", ".join(report.failed_checks + report.non_foot_contacts[:2])
    return {"tracked": report.success, "track_note": "" if report.success else why[:90]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", type=Path, default=SUITE, help="task file (TOML)")
    parser.add_argument("--terrains", nargs="*")
    parser.add_argument("--methods", nargs="*", default=["pipeline", "trot"])
    parser.add_argument("--tasks", type=int, default=10, help="first N tasks of each terrain")
    parser.add_argument("--names", nargs="*", help="only these tasks (by name)")
    parser.add_argument("--solve-limit", type=float, default=120.0)
    parser.add_argument("--simulate", action="store_true",
                        help="track every strict plan in MuJoCo (needs the sim extra)")
    parser.add_argument("--plans", type=Path, help="folder to keep every plan file in")
    parser.add_argument("--config", help="planner settings TOML file (default: the defaults)")
    parser.add_argument("--out", default="benchmarks/results/terrain.md")
    args = parser.parse_args()
    tasks = tomllib.loads(args.suite.read_text())["task"]
    base = load_settings(args.config)
    settings = base.model_copy(update={"solver": base.solver.model_copy(
        update={"max_wall_time": args.solve_limit})})
    rows, per_task = [], []
    stamp = machine_stamp()
    terrains = args.terrains or list(dict.fromkeys(
        t["terrain"] for t in tasks if not args.names or t["name"] in args.names))
    for terrain in terrains:
        chosen = [t for t in tasks if t["terrain"] == terrain
                  and (not args.names or t["name"] in args.names)][:args.tasks]
        for method in args.methods:
            results = []
            for task in chosen:
                result = run_task(task, method, settings, args.suite, args.simulate,
                                  args.plans)
                results.append(result)
                per_task.append((task["name"], method, result))
                print(f"{task['name']:<20} {method:<9} {result['outcome']:<8} "
                      f"{result.get('by', ''):<9} {result['time']:6.1f} s  {result['note']}"
                      f"{tracking_cell(result)}", flush=True)
            rows.append(summary_row(terrain, method, results))
            write(Path(args.out), rows, per_task, stamp, args)
    print("\n".join(table(rows)))


def summary_row(terrain: str, method: str, results: list[dict]) -> tuple:
    passes = [r for r in results if r["outcome"] == "pass"]
    return (terrain, method, len(results), len(passes),
            sum(r.get("by") == "MD → MR" for r in passes),
            sum(r.get("by", "").startswith("fallback") for r in passes),
            sum(r["outcome"] == "refused" for r in results),
            statistics.median(r["time"] for r in results),
            (f"{sum(r['tracked'] for r in passes)}/{len(passes)}"
             if any("tracked" in r for r in passes) else "—"))


def tracking_cell(result: dict) -> str:
    """The per-task MuJoCo verdict: '' when not simulated."""
    if "tracked" not in result:
        return ""
    return "  tracked" if result["tracked"] else f"  not tracked: {result['track_note']}"


def table(rows: list[tuple]) -> list[str]:
    header = ("| terrain | method | tasks | strict | by MD → MR | by fallback | refused | "
              "median time (s) | MuJoCo tracks |")
    return ([header, "|---|---|---|---|---|---|---|---|---|"]
            + [f"| {t} | {m} | {n} | {p} | {md} | {fb} | {rf} | {tm:.1f} | {tr} |"
               for t, m, n, p, md, fb, rf, tm, tr in rows])


def write(out: Path, rows: list[tuple], per_task: list, stamp: dict, args) -> None:
    """The tables so far (rewritten after each terrain and method: an interrupted run keeps
    what it finished)."""
    title = (f"{stamp['date_utc']} UTC · {stamp['cpu']} · {stamp['cores']} cores · Python "
             f"{stamp['python']} · CasADi {stamp['casadi']} · ciplan {stamp['ciplan']} "
             f"({stamp['commit']}) · solve limit {args.solve_limit:g} s · suite {args.suite.name}"
             + (f" · settings {args.config}" if args.config else ""))
    lines = [title, ""]
    lines += table(rows)
    lines += ["", "| task | method | outcome | by | time (s) | note | MuJoCo |",
              "|---|---|---|---|---|---|---|"]
    lines += [f"| {name} | {m} | {r['outcome']} | {r.get('by', '')} | {r['time']:.1f} | "
              f"{r['note']} | {tracking_cell(r).strip()} |" for name, m, r in per_task]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
