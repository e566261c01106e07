"""Benchmark suite: the planner against its baselines and ablations on the goals of goals.toml.

    python -m benchmarks.run [--quick] [--methods pipeline posa ...] [--simulate]
                             [--goals NAME ...] [--seed 0] [--out benchmarks/results]
    python -m benchmarks.run --resimulate [--quick | --prefix full]
    python -m benchmarks.run --merge full_a full_b --prefix full

Per goal and method: strict verifier verdict, wall time per stage and in total, IPOPT
iterations, final objective, the worst value of every verifier check, gait statistics
(switches per foot, shortest interior swing and stance, fewest feet down), the share of
foot-time samples whose contact state differs from the periodic initialization and, with
``--simulate`` and the sim extra (ANYmal C only), the MuJoCo tracking verdict of every plan
that passes the verifier.

Writes ``<out>/<prefix>.md``, ``<prefix>.csv``, ``<prefix>.json`` and ``<prefix>_*.png``
(prefix "quick" or "full"; ``--prefix`` overrides), rewritten after every run so that an
interrupted suite leaves what it finished. Every plan is saved to
``<out>/plans/<prefix>/<goal>__<method>.npz`` (not committed), so that ``--resimulate`` can
track the saved plans again in MuJoCo, e.g. after a controller change, without re-planning.
Each process is single-threaded (one BLAS thread), so on a multi-core machine the goals can
be split over several runs with their own ``--prefix`` and ``--goals``, and ``--merge`` then
joins their results (rows and plans) under ``--prefix``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
import tomllib
from datetime import UTC, datetime
from pathlib import Path

import casadi
import numpy as np

import ciplan
from benchmarks.methods import DESCRIPTIONS, METHODS, run_method
from ciplan._atomic import write_bytes_atomic, write_text_atomic
from ciplan.batch.goals import load_goals as load_goal_list
from ciplan.discovery.initialization import initial_contact_pattern
from ciplan.goal import make_goal
from ciplan.model.srb import SRBModel
from ciplan.plan import load_plan
from ciplan.robots import FOOT_NAMES, load_robot
from ciplan.settings import PlannerSettings, load_settings
from ciplan.verify import verify

HERE = Path(__file__).resolve().parent
STAGE_GROUPS = ("MD prelim", "MD main", "MR relaxed", "MR fixed", "Posa")
CHECKS = ("dynamics", "contact_gap", "contact_slip", "friction_cone", "unilateral_force",
          "normal_force_limit", "penetration", "foot_velocity_limit", "kinematic_box",
          "goal_position", "goal_yaw", "modes_binary")


def load_goals(path: Path) -> tuple[list[dict], list[str]]:
    """The suite's goals (validated by the project's goal-list loader, ``ciplan.batch``, with
    each goal's name as its id) and the names of the quick set."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    rows = [{("id" if key == "name" else key): value for key, value in entry.items()}
            for entry in data["goal"]]
    goals = [{"name": spec.id, "robot": spec.robot, "x": spec.goal.x, "y": spec.goal.y,
              "yaw": spec.goal.yaw, "horizon": spec.goal.horizon}
             for spec in load_goal_list(rows)]
    return goals, list(data.get("quick", {}).get("goals", []))


def stage_group(stage: dict) -> str:
    name = stage.get("name", "")
    if stage["stage"] == "MD":
        return "MD prelim" if "preliminary" in name else "MD main"
    if stage["stage"] == "MR":
        return "MR fixed" if "fixed" in name else "MR relaxed"
    return stage["stage"]


def machine_stamp() -> dict:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, text=True,
                                capture_output=True, timeout=10, check=False).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=HERE.parent,
                               text=True, capture_output=True, timeout=10, check=False).stdout.strip()
        if dirty:
            commit += " + uncommitted changes in src/"
    except (OSError, subprocess.SubprocessError):
        commit = "?"
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {"date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
            "host": platform.node(), "cpu": platform.processor() or platform.machine(),
            "cores": cores, "python": platform.python_version(), "casadi": casadi.__version__,
            "numpy": np.__version__, "ciplan": ciplan.__version__, "commit": commit}


def simulate_plan(plan, robot_name: str) -> dict:
    """Track a plan in MuJoCo on its robot (every shipped robot has a MuJoCo model)."""
    try:
        from ciplan.sim import simulate

        report = simulate(plan, robot=robot_name)
    except ImportError as error:
        return {"sim": f"n/a ({error.name or 'sim extra'} missing)"}
    except Exception as error:  # noqa: BLE001
        return {"sim": f"error: {type(error).__name__}: {error}"[:120]}
    data = report.to_dict()
    return {"sim": "success" if report.success else "FAIL", "sim_success": report.success,
            "sim_failed": " ".join(data["failed_checks"]),
            "sim_position_rmse_m": data["base_position_rmse_m"],
            "sim_goal_error_m": data["goal_position_error_m"],
            "sim_wall_s": data["wall_time_s"]}


def measure(goal_entry: dict, run, settings: PlannerSettings, seed: int, simulate: bool) -> dict:
    """One row of the results: every figure of one method on one goal."""
    row = {key: goal_entry[key] for key in ("name", "robot", "x", "y", "yaw", "horizon")}
    row.update(method=run.method, total_s=run.wall_time, error=run.error or "", note=run.note)
    times = {g: 0.0 for g in STAGE_GROUPS}
    iterations = {g: 0 for g in STAGE_GROUPS}
    build = solve = 0.0
    for stage in run.stages:
        group = stage_group(stage)
        times[group] = times.get(group, 0.0) + stage["build_time"] + stage["solve_time"]
        iterations[group] = iterations.get(group, 0) + stage["iterations"]
        build += stage["build_time"]
        solve += stage["solve_time"]
    row.update(build_s=build, solve_s=solve, iterations=sum(iterations.values()))
    for group in STAGE_GROUPS:
        key = group.replace(" ", "_")
        row[f"t_{key}_s"] = times[group]
        row[f"it_{key}"] = iterations[group]
    row["all_converged"] = bool(run.stages) and all(s["success"] for s in run.stages)
    row["final_status"] = run.stages[-1]["status"] if run.stages else ""
    row["final_objective"] = run.stages[-1]["objective"] if run.stages else math.nan
    if run.plan is None:
        row["success"] = False
        return row
    plan = run.plan
    row["plan_from"] = plan.settings.get("start", "")  # pipeline: discovery or the fallback
    report = verify(plan)
    row["success"] = report.passed
    row["failed_checks"] = " ".join(c.name for c in report.failed())
    for check in report.checks:
        row[f"worst_{check.name}"] = check.value
        row[f"tol_{check.name}"] = check.tolerance
    row["max_force_gap"] = report.info.get("max_force_gap")
    row["max_force_slip"] = report.info.get("max_force_slip")
    gait = report.gait["from_forces"]
    for foot in FOOT_NAMES:
        row[f"switches_{foot}"] = gait["feet"][foot]["switches"]
    row["switches_mean"] = float(np.mean([gait["feet"][f]["switches"] for f in FOOT_NAMES]))
    swings = [gait["feet"][f]["shortest_swing_s"] for f in FOOT_NAMES]
    stances = [gait["feet"][f]["shortest_stance_s"] for f in FOOT_NAMES]
    row["shortest_swing_s"] = min((s for s in swings if s is not None), default=None)
    row["shortest_stance_s"] = min((s for s in stances if s is not None), default=None)
    row["fewest_feet_down"] = gait["fewest_feet_in_contact"]
    row["gait_diagram"] = report.gait["diagram"]
    robot = load_robot(goal_entry["robot"])
    model = SRBModel(robot)
    goal = make_goal(goal_entry["x"], goal_entry["y"], goal_entry["yaw"], goal_entry["horizon"])
    threshold = settings.refinement.mode_init_threshold
    pattern = initial_contact_pattern(model, model.nominal_state(), goal, settings.discovery,
                                      seed, plan.t[:-1], threshold)
    loaded = plan.foot_force[..., 2] > threshold * robot.weight
    row["differs_from_init"] = float(np.mean(loaded != pattern))
    if simulate:
        if report.passed:
            row.update(simulate_plan(plan, goal_entry["robot"]))
        else:
            row["sim"] = "not run (fails the verifier)"
    return row


# ---- output -------------------------------------------------------------------------------

def _fmt(value, spec=".2f", empty="–"):
    if value is None or value == "" or (isinstance(value, float) and not math.isfinite(value)):
        return empty
    return format(value, spec)


def _violation_cell(row: dict) -> str:
    if "worst_contact_gap" not in row:
        return "–"
    return f"{row['worst_contact_gap']:.1e} / {row['worst_contact_slip']:.1e}"


def markdown(rows: list[dict], stamp: dict, title: str, simulate: bool) -> str:
    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    lines = [f"# {title}", "",
             (f"{stamp['date_utc']} UTC · {stamp['host']} · {stamp['cpu']}, {stamp['cores']} "
             f"cores (shared with other work) · Python {stamp['python']} · CasADi "
             f"{stamp['casadi']} · NumPy {stamp['numpy']} · ciplan {stamp['ciplan']} "
             f"(commit {stamp['commit']})"
             + (f" · MuJoCo tracking re-run {stamp['resimulated']} on the saved plans"
                if stamp.get("resimulated") else "")
             + (f" · merged from {stamp['merged_from']}" if stamp.get("merged_from") else "")),
             "",
             ("Success = the independent verifier's strict pass. Times are wall-clock seconds, "
             "problem builds included where a run built one (build column); "
             "md_only and mr_no_modes reuse the MD solve of the pipeline run (its time is "
             "counted in theirs). Contact violation = worst gap (m) / slip speed (m/s) of a "
             "loaded foot (tolerances 1e-3 / 1e-3)."), "",
             "## Summary by method", "",
             "| method | what | strict passes | median total s | median solve s | "
             "median iterations |" + (" MuJoCo successes |" if simulate else ""),
             "|---|---|---:|---:|---:|---:|" + ("---:|" if simulate else "")]
    for method in methods:
        sel = [r for r in rows if r["method"] == method]
        ok = sum(bool(r.get("success")) for r in sel)
        total = statistics.median(r["total_s"] for r in sel)
        solve = statistics.median(r["solve_s"] for r in sel)
        its = statistics.median(r["iterations"] for r in sel)
        line = (f"| {method} | {DESCRIPTIONS[method]} | {ok}/{len(sel)} | {total:.1f} | "
                f"{solve:.1f} | {its:.0f} |")
        if simulate:
            sims = [r for r in sel if "sim_success" in r]
            line += f" {sum(r['sim_success'] for r in sims)}/{len(sims)} |"
        lines.append(line)
    pipeline_passes = [r for r in rows if r["method"] == "pipeline" and r.get("success")]
    if pipeline_passes:
        fallback = [r["name"] for r in pipeline_passes if r.get("plan_from") == "periodic"]
        lines += ["", f"Pipeline passes that came from MD → MR itself: "
                  f"{len(pipeline_passes) - len(fallback)}/{len(pipeline_passes)}; from the retry "
                  f"policy's fallback (MR from the periodic guess, marked 'pass*' below): "
                  f"{len(fallback)}" + (f" ({', '.join(fallback)})" if fallback else "") + "."]
    lines += ["", "## Per goal", "",
              "| goal | robot | method | strict | total s (build) | MD prelim / main s | "
              "MR relaxed / fixed s | Posa s | iterations | objective | contact violation | "
              "failed checks | switches/foot | shortest swing / stance s | fewest feet down | "
              "differs from init |" + (" MuJoCo |" if simulate else ""),
              "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|"
              + ("---|" if simulate else "")]
    for r in rows:
        strict = "pass" if r.get("success") else ("error" if r["error"] else "FAIL")
        if r.get("success") and r.get("plan_from") == "periodic":
            strict = "pass*"
        failed = r.get("failed_checks", "") or ("–" if not r["error"] else r["error"][:80])
        line = (f"| {r['name']} | {r['robot']} | {r['method']} | {strict} | "
                f"{r['total_s']:.1f} ({r['build_s']:.1f}) | "
                f"{r['t_MD_prelim_s']:.1f} / {r['t_MD_main_s']:.1f} | "
                f"{r['t_MR_relaxed_s']:.1f} / {r['t_MR_fixed_s']:.1f} | {r['t_Posa_s']:.1f} | "
                f"{r['iterations']} | {_fmt(r.get('final_objective'), '.4g')} | "
                f"{_violation_cell(r)} | {failed} | {_fmt(r.get('switches_mean'), '.1f')} | "
                f"{_fmt(r.get('shortest_swing_s'))} / {_fmt(r.get('shortest_stance_s'))} | "
                f"{_fmt(r.get('fewest_feet_down'), 'd')} | "
                f"{_fmt(100 * r['differs_from_init'] if 'differs_from_init' in r else None, '.1f')} % |")
        if simulate:
            line += f" {r.get('sim', '–')} |"
        lines.append(line)
    lines += ["", "## Gaits (stance █, swing ·; from the forces)", ""]
    for r in rows:
        if r.get("gait_diagram"):
            lines += [f"{r['name']} · {r['method']} · {'pass' if r['success'] else 'FAIL'}",
                      "```", r["gait_diagram"], "```", ""]
    return "\n".join(lines) + "\n"


def write_csv(rows: list[dict], path: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys and k not in ("gait_diagram", "note")]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: r.get(k, "") for k in keys})
    write_text_atomic(path, buffer.getvalue())


def _save(fig, path: Path) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    write_bytes_atomic(path, buffer.getvalue())


def write_plots(rows: list[dict], out: Path, prefix: str) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    goals = list(dict.fromkeys(r["name"] for r in rows))
    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    index = {(r["name"], r["method"]): r for r in rows}
    colors = dict(zip(METHODS, plt.get_cmap("tab10").colors))
    paths = []

    # 1. total wall time, hollow bars = not a strict pass
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(goals) * len(methods) / 3), 4))
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        for i, goal in enumerate(goals):
            r = index.get((goal, method))
            if r is None:
                continue
            ok = bool(r.get("success"))
            ax.bar(i + (j - (len(methods) - 1) / 2) * width, r["total_s"], width,
                   color=colors[method] if ok else "none", edgecolor=colors[method],
                   hatch=None if ok else "//", label=method if i == 0 else None)
    ax.set_xticks(range(len(goals)), goals, rotation=30, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("total wall time, s (hatched: fails the verifier)")
    ax.legend(fontsize=8, ncol=3)
    ax.grid(axis="y", alpha=0.3)
    paths.append(out / f"{prefix}_time.png")
    _save(fig, paths[-1])
    plt.close(fig)

    # 2. verdict matrix with times
    fig, ax = plt.subplots(figsize=(1.3 * len(methods) + 2, 0.45 * len(goals) + 1.5))
    grid = np.full((len(goals), len(methods)), np.nan)
    for i, goal in enumerate(goals):
        for j, method in enumerate(methods):
            r = index.get((goal, method))
            if r is not None:
                grid[i, j] = 1.0 if r.get("success") else (0.0 if not r["error"] else -1.0)
                ax.text(j, i, f"{r['total_s']:.0f} s", ha="center", va="center", fontsize=8)
    from matplotlib.colors import ListedColormap

    ax.imshow(grid, cmap=ListedColormap(["#bbbbbb", "#f4a6a6", "#a6e3a6"]), vmin=-1.5,
              vmax=1.5, aspect="auto")
    ax.set_xticks(range(len(methods)), methods, rotation=30, ha="right")
    ax.set_yticks(range(len(goals)), goals)
    ax.set_title("strict verifier: green pass, red fail, grey error")
    paths.append(out / f"{prefix}_verdicts.png")
    _save(fig, paths[-1])
    plt.close(fig)

    # 3. worst contact violation relative to its tolerance
    fig, ax = plt.subplots(figsize=(7, 4))
    for j, method in enumerate(methods):
        values = []
        for goal in goals:
            r = index.get((goal, method))
            if r is None or "worst_contact_gap" not in r:
                continue
            ratio = max(r["worst_contact_gap"] / r["tol_contact_gap"],
                        r["worst_contact_slip"] / r["tol_contact_slip"])
            values.append(max(ratio, 1e-6))
        ax.scatter(np.full(len(values), j) + np.linspace(-0.15, 0.15, len(values)), values,
                   color=colors[method])
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_xticks(range(len(methods)), methods, rotation=30, ha="right")
    ax.set_ylabel("worst contact gap or slip / tolerance")
    ax.set_title("contact consistency (below the line: within tolerance)")
    ax.grid(axis="y", alpha=0.3)
    paths.append(out / f"{prefix}_contact_violation.png")
    _save(fig, paths[-1])
    plt.close(fig)
    return paths


def write_all(rows, stamp, out: Path, prefix: str, title: str, simulate: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / f"{prefix}.md", markdown(rows, stamp, title, simulate))
    write_csv(rows, out / f"{prefix}.csv")
    write_text_atomic(out / f"{prefix}.json",
                      json.dumps({"stamp": stamp, "rows": _clean(rows)}, indent=1))
    if rows:
        write_plots(rows, out, prefix)


def plan_path(out: Path, prefix: str, goal_name: str, method: str) -> Path:
    return out / "plans" / prefix / f"{goal_name}__{method}.npz"


def merge(out: Path, prefixes: list[str], prefix: str) -> int:
    """Join the rows and saved plans of runs with ``prefixes`` into ``prefix`` (a goal and
    method in several runs: the last run's row is kept)."""
    rows, stamps = [], []
    for part in prefixes:
        results = out / f"{part}.json"
        if not results.is_file():
            print(f"--merge: no results at {results}", file=sys.stderr)
            return 1
        data = json.loads(results.read_text())
        rows += data["rows"]
        stamps.append(data["stamp"])
        if part != prefix:
            for plan_file in (out / "plans" / part).glob("*.npz"):
                target = out / "plans" / prefix / plan_file.name
                target.parent.mkdir(parents=True, exist_ok=True)
                plan_file.replace(target)
    rows = list({(row["name"], row["method"]): row for row in rows}.values())  # later wins
    stamp = dict(stamps[0])
    stamp["suite_wall_s"] = max(s.get("suite_wall_s", 0.0) for s in stamps)
    stamp["merged_from"] = f"{len(prefixes)} runs in parallel ({', '.join(prefixes)})"
    simulate = any("sim" in row for row in rows)
    title = f"Benchmark suite ({prefix}: {len({r['name'] for r in rows})} goals)"
    write_all(rows, stamp, out, prefix, title, simulate)
    print(markdown(rows, stamp, title, simulate).split("## Gaits")[0])
    return 0


def resimulate(out: Path, prefix: str) -> int:
    """Track every saved plan that passed the verifier again; rewrite the tables."""
    results = out / f"{prefix}.json"
    if not results.is_file():
        print(f"--resimulate: no results at {results}; run the suite first", file=sys.stderr)
        return 1
    data = json.loads(results.read_text())
    rows, stamp = data["rows"], data["stamp"]
    for row in rows:
        path = plan_path(out, prefix, row["name"], row["method"])
        if not row.get("success"):
            continue
        if not path.is_file():
            row["sim"] = "not run (plan file missing)"
            continue
        plan = load_plan(path)
        row["plan_from"] = plan.settings.get("start", "")
        row.update(simulate_plan(plan, row["robot"]))
        print(f"{row['name']} · {row['method']}: {row['sim']}", flush=True)
    stamp["resimulated"] = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    title = f"Benchmark suite ({prefix}: {len({r['name'] for r in rows})} goals)"
    write_all(rows, stamp, out, prefix, title, simulate=True)
    print(markdown(rows, stamp, title, True).split("## Gaits")[0])
    return 0


def _clean(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="only the goals listed in [quick] of the goals file")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--goals", nargs="+", help="goal names (default: all, or the quick set)")
    parser.add_argument("--goals-file", type=Path, default=HERE / "goals.toml")
    parser.add_argument("--simulate", action="store_true", help="track each plan in MuJoCo")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", help="planner settings TOML (default: the defaults)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--prefix", help="output file prefix (default: quick or full)")
    parser.add_argument("--resimulate", action="store_true",
                        help="no planning: track the saved plans of <prefix>.json in MuJoCo "
                        "again and rewrite the tables")
    parser.add_argument("--merge", nargs="+", metavar="PREFIX",
                        help="no planning: join the results of runs with these prefixes")
    args = parser.parse_args(argv)
    if args.merge:
        return merge(args.out, args.merge, args.prefix or "full")
    if args.resimulate:
        return resimulate(args.out, args.prefix or ("quick" if args.quick else "full"))

    goals, quick = load_goals(args.goals_file)
    names = args.goals or (quick if args.quick else [g["name"] for g in goals])
    unknown = set(names) - {g["name"] for g in goals}
    if unknown:
        parser.error(f"unknown goal(s): {', '.join(sorted(unknown))}")
    selected = [g for g in goals if g["name"] in names]
    prefix = args.prefix or ("quick" if args.quick else "full")
    title = f"Benchmark suite ({'quick' if args.quick else 'full'}: {len(selected)} goals)"
    settings: PlannerSettings = load_settings(args.config)
    methods = list(dict.fromkeys(args.methods))
    if any(m in methods for m in ("md_only", "mr_no_modes")) and "pipeline" in methods:
        methods.remove("pipeline")
        methods.insert(0, "pipeline")  # its MD solve is reused by the two ablations
    simulate = args.simulate
    if simulate:
        try:
            import mujoco  # noqa: F401
        except ImportError:
            print("--simulate: the sim extra (MuJoCo) is not installed; tracking skipped",
                  file=sys.stderr)
            simulate = False
    stamp = machine_stamp()
    rows: list[dict] = []
    started = time.perf_counter()
    for entry in selected:
        goal = make_goal(entry["x"], entry["y"], entry["yaw"], entry["horizon"])
        pipeline_plan = None
        for method in methods:
            print(f"[{time.perf_counter() - started:7.1f} s] {entry['name']} · {method} ...",
                  flush=True)
            run = run_method(method, goal, entry["robot"], settings, args.seed, pipeline_plan)
            if method == "pipeline":
                pipeline_plan = run.plan
            row = measure(entry, run, settings, args.seed, simulate)
            if run.plan is not None:
                run.plan.save(plan_path(args.out, prefix, entry["name"], method))
            rows.append(row)
            print(f"    {'pass' if row['success'] else 'FAIL'} in {row['total_s']:.1f} s "
                  f"({row['iterations']} it) {row.get('failed_checks') or row['error']}",
                  flush=True)
            stamp["suite_wall_s"] = time.perf_counter() - started
            write_all(rows, stamp, args.out, prefix, title, simulate)
    print(markdown(rows, stamp, title, simulate).split("## Gaits")[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
