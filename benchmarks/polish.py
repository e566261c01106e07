"""SRB plans against their polished (full-robot) plans, same goals, same run.

    python -m benchmarks.polish [--goals c_forward_1m_2s b_forward_1m_2s ...] [--out FILE]
        [--plans-dir DIR] [--variants default linear_solver_ordering=auto ...]
    python -m benchmarks.polish --resimulate DIR [--goals ...] [--out FILE]

For each goal of benchmarks/goals.toml: plan (MD → MR), polish, verify both, track both in
MuJoCo. Prints a Markdown table (and writes it to FILE row by row): polish status,
iterations (of every solve), the RK4 substeps of each solve ("4→6": solved again with six
for accuracy; "°": a solve without the stance force bound, docs/polish.md), the time
building the problems (of every solve), wall and CPU time (one thread; the CPU time is the one that
does not depend on the other jobs of a shared machine), the C compiler's CPU time when the polish compiled the
robot's derivatives (once per robot, then cached: 0), verifier verdict of
the polished plan and its largest stance-foot spread (the verifier's ``stance_foot_spread``), and for each plan the tracking verdict, largest CoM tracking error,
time in torque saturation and the lowest mid-swing foot clearance in the simulation (the
sole above the terrain). With
``--variants``, each goal's SRB plan is polished once per variant (PolishSettings fields
changed from their defaults), one row each, in the same run. With ``--resimulate DIR``, the
plans a run saved with ``--plans-dir DIR`` are verified and tracked again (e.g. after a change
of the tracking controller) without planning or polishing: the polish columns are those the
polished plan recorded (its CPU and compile times are not recorded: "–").
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import casadi
import numpy as np

import ciplan
from benchmarks.run import load_goals
from ciplan.goal import make_goal
from ciplan.plan import load_plan
from ciplan.polish import PolishSettings, polish_plan
from ciplan.sim import simulate
from ciplan.sim.model import load_models
from ciplan.terrain import terrain_from_description
from ciplan.verify import verify

GOALS = Path(__file__).with_name("goals.toml")


def mid_swing_height(report, plan) -> float:
    """Lowest foot clearance (m) at the middle of the plan's swings in a recorded simulation:
    the foot sphere's lowest point above the terrain under it (the timeline's feet are the
    spheres' centres; before 2026-12-17 this table reported those, a foot radius higher)."""
    timeline = report.timeline
    radius = load_models(plan.robot).foot_radius
    terrain = terrain_from_description(plan.terrain)
    planned = timeline["planned_stance"].astype(bool)
    lowest = np.inf
    for foot in range(planned.shape[1]):
        swing = np.flatnonzero(~planned[:, foot])
        if len(swing) == 0:
            continue
        for run in np.split(swing, np.flatnonzero(np.diff(swing) > 1) + 1):
            x, y, z = timeline["feet"][run[len(run) // 2], foot]
            lowest = min(lowest, float(z - radius - terrain.height(x, y)))
    return lowest


def parse_variant(text: str) -> dict:
    """``"key=value,key=value"`` (PolishSettings fields; "default": none) as a dict."""
    if text == "default":
        return {}
    defaults = PolishSettings().to_dict()
    overrides = {}
    for item in text.split(","):
        key, _, value = item.partition("=")
        if key not in defaults:
            raise SystemExit(f"--variants: {key!r} is not a PolishSettings field")
        kind = type(defaults[key])
        overrides[key] = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
    return overrides


def track(plan) -> dict:
    report = simulate(plan, record=True)
    return {"tracked": report.success, "com_error": report.max_position_error,
            "saturation_ms": 1e3 * report.saturation_time,
            "mid_swing_m": mid_swing_height(report, plan)}


def polish_columns(polished) -> dict:
    """The polish's own record of a polished plan: status, iterations, substeps, build time."""
    stage = polished.stages[-1]
    substeps = "→".join(f"{entry['rk4_substeps']}"
                        f"{'' if entry.get('stance_force_fraction') else '°'}"
                        for entry in stage["solves"])
    return {"polish_status": stage["return_status"], "iterations": stage["iterations"],
            "substeps": substeps, "build_s": sum(entry["build_time"] for entry in stage["solves"])}


def checked(label: str, polished, srb_tracking: dict) -> dict:
    """A row's verifier and tracking columns."""
    verdict = verify(polished)
    spread = next(c.value for c in verdict.checks if c.name == "stance_foot_spread")
    out = {"goal": label, "polished_verified": verdict.passed,
           "failed": ", ".join(c.name for c in verdict.failed()),
           "stance_spread_mm": 1e3 * spread}
    out |= {f"srb_{key}": value for key, value in srb_tracking.items()}
    out |= {f"polished_{key}": value for key, value in track(polished).items()}
    return out


def saved_rows(goal: dict, saved: Path):
    """The row of a goal's plans saved by an earlier run (``--plans-dir``), tracked again."""
    srb = load_plan(saved / f"{goal['name']}_srb.npz")
    polished = load_plan(saved / f"{goal['name']}_polished.npz")
    row = checked(goal["name"], polished, track(srb)) | polish_columns(polished)
    yield row | {"polish_s": polished.stages[-1]["wall_time"], "polish_cpu_s": None,
                 "compile_cpu_s": None}


def rows(goal: dict, plans_dir: Path | None, variants: list[str]):
    """One row per polishing variant of the goal's SRB plan (planned and tracked once)."""
    target = make_goal(goal["x"], goal["y"], goal.get("yaw"), goal["horizon"])
    srb = ciplan.plan(target, robot=goal.get("robot", "anymal_c"), progress=False)
    srb_tracking = track(srb)
    for variant in variants:
        label = goal["name"] if variant == "default" else f"{goal['name']} ({variant})"
        settings = replace(PolishSettings(), **parse_variant(variant))
        started, started_cpu = time.perf_counter(), time.process_time()
        started_children = os.times().children_user + os.times().children_system
        polished = polish_plan(srb, settings)
        polish_time, polish_cpu = time.perf_counter() - started, time.process_time() - started_cpu
        compile_cpu = os.times().children_user + os.times().children_system - started_children
        if plans_dir:
            stem = label.replace(" ", "_").replace("(", "").replace(")", "").replace(",", "_")
            srb.save(plans_dir / f"{goal['name']}_srb.npz")
            polished.save(plans_dir / f"{stem}_polished.npz")
        out = checked(label, polished, srb_tracking) | polish_columns(polished)
        out |= {"polish_s": polish_time, "polish_cpu_s": polish_cpu, "compile_cpu_s": compile_cpu}
        yield out


def seconds(value: float | None) -> str:
    return "–" if value is None else f"{value:.0f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="*", default=["c_forward_1m_2s"])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--plans-dir", type=Path, help="save each SRB and polished plan here")
    parser.add_argument("--resimulate", type=Path, metavar="DIR",
                        help="verify and track the plans an earlier run saved in DIR "
                             "(--plans-dir) again, without planning or polishing")
    parser.add_argument("--variants", nargs="*", default=["default"],
                        help="polishing settings to compare on each goal's SRB plan, each "
                             "'key=value,...' of PolishSettings or 'default'")
    args = parser.parse_args()
    if args.plans_dir:
        args.plans_dir.mkdir(parents=True, exist_ok=True)
    goals = {g["name"]: g for g in load_goals(GOALS)[0]}
    header = ("| goal | polish | iter | RK4 substeps | build s | polish s | polish CPU s | "
              "compile CPU s | "
              "verified | stance spread mm | SRB tracked | SRB CoM err m | SRB sat ms | SRB mid-swing clearance m | "
              "pol. tracked | pol. CoM err m | pol. sat ms | pol. mid-swing clearance m |\n|" + "---|" * 18)
    stamp = (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {platform.node()} · "
             f"{os.cpu_count()} cores · load average {os.getloadavg()[0]:.1f} at the start · "
             f"Python {platform.python_version()} · CasADi {casadi.__version__} · "
             f"ciplan {ciplan.__version__}")
    lines = [stamp, "", header]
    print(stamp, flush=True)
    print(header, flush=True)
    for variant in args.variants:
        parse_variant(variant)  # a bad variant stops the run before the first plan
    unknown = [name for name in args.goals if name not in goals]
    if unknown:
        raise SystemExit(f"--goals: not in {GOALS.name}: {', '.join(unknown)}")
    if args.resimulate:
        missing = [name for name in args.goals
                   if not (args.resimulate / f"{name}_polished.npz").is_file()]
        if missing:
            raise SystemExit(f"--resimulate: no saved plans in {args.resimulate} for "
                             f"{', '.join(missing)}")
        produced = (r for name in args.goals for r in saved_rows(goals[name], args.resimulate))
    else:
        produced = (r for name in args.goals
                    for r in rows(goals[name], args.plans_dir, args.variants))
    for r in produced:
        line = (f"| {r['goal']} | {r['polish_status']} | {r['iterations']} | {r['substeps']} | "
                f"{r['build_s']:.1f} | "
                f"{r['polish_s']:.0f} | {seconds(r['polish_cpu_s'])} | "
                f"{seconds(r['compile_cpu_s'])} | "
                f"{r['polished_verified']} {r['failed']} | {r['stance_spread_mm']:.1f} | "
                f"{r['srb_tracked']} | {r['srb_com_error']:.3f} | {r['srb_saturation_ms']:.0f} | "
                f"{r['srb_mid_swing_m']:.3f} | {r['polished_tracked']} | "
                f"{r['polished_com_error']:.3f} | {r['polished_saturation_ms']:.0f} | "
                f"{r['polished_mid_swing_m']:.3f} |")
        lines.append(line)
        print(line, flush=True)
        if args.out:
            args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
