"""SRB plans against their polished (full-robot) plans, same goals, same run.

    python -m benchmarks.polish [--goals c_forward_1m_2s b_forward_1m_2s ...] [--out FILE]
        [--plans-dir DIR]

For each goal of benchmarks/goals.toml: plan (MD → MR), polish, verify both, track both in
MuJoCo. Prints a Markdown table (and writes it to FILE row by row): polish status,
iterations, wall and CPU time (one thread; the CPU time is the one that does not depend on
the other jobs of a shared machine), verifier verdict of
the polished plan, and for each plan the tracking verdict, largest CoM tracking error,
time in torque saturation and the lowest mid-swing foot height in the simulation.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from datetime import UTC, datetime
from pathlib import Path

import casadi
import numpy as np

import ciplan
from benchmarks.run import load_goals
from ciplan.goal import make_goal
from ciplan.polish import polish_plan
from ciplan.sim import simulate
from ciplan.verify import verify

GOALS = Path(__file__).with_name("goals.toml")


def mid_swing_height(report) -> float:
    """Lowest foot height (m) at the middle of the plan's swings in a recorded simulation."""
    timeline = report.timeline
    planned = timeline["planned_stance"].astype(bool)
    lowest = np.inf
    for foot in range(planned.shape[1]):
        swing = np.flatnonzero(~planned[:, foot])
        if len(swing) == 0:
            continue
        for run in np.split(swing, np.flatnonzero(np.diff(swing) > 1) + 1):
            middle = run[len(run) // 2]
            lowest = min(lowest, float(timeline["feet"][middle, foot, 2]))
    return lowest


def row(goal: dict, plans_dir: Path | None) -> dict:
    target = make_goal(goal["x"], goal["y"], goal.get("yaw"), goal["horizon"])
    srb = ciplan.plan(target, robot=goal.get("robot", "anymal_c"), progress=False)
    started, started_cpu = time.perf_counter(), time.process_time()
    polished = polish_plan(srb)
    polish_time, polish_cpu = time.perf_counter() - started, time.process_time() - started_cpu
    if plans_dir:
        srb.save(plans_dir / f"{goal['name']}_srb.npz")
        polished.save(plans_dir / f"{goal['name']}_polished.npz")
    verdict = verify(polished)
    out = {"goal": goal["name"], "polish_status": polished.stages[-1]["return_status"],
           "iterations": polished.stages[-1]["iterations"], "polish_s": polish_time,
           "polish_cpu_s": polish_cpu,
           "polished_verified": verdict.passed,
           "failed": ", ".join(c.name for c in verdict.failed())}
    for label, plan in (("srb", srb), ("polished", polished)):
        report = simulate(plan, record=True)
        out[f"{label}_tracked"] = report.success
        out[f"{label}_com_error"] = report.max_position_error
        out[f"{label}_saturation_ms"] = 1e3 * report.saturation_time
        out[f"{label}_mid_swing_m"] = mid_swing_height(report)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="*", default=["c_forward_1m_2s"])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--plans-dir", type=Path, help="save each SRB and polished plan here")
    args = parser.parse_args()
    if args.plans_dir:
        args.plans_dir.mkdir(parents=True, exist_ok=True)
    goals = {g["name"]: g for g in load_goals(GOALS)[0]}
    header = ("| goal | polish | iter | polish s | polish CPU s | verified | SRB tracked | "
              "SRB CoM err m | SRB sat ms | SRB mid-swing m | pol. tracked | pol. CoM err m | "
              "pol. sat ms | pol. mid-swing m |\n|" + "---|" * 14)
    stamp = (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {platform.node()} · "
             f"{os.cpu_count()} cores · load average {os.getloadavg()[0]:.1f} at the start · "
             f"Python {platform.python_version()} · CasADi {casadi.__version__} · "
             f"ciplan {ciplan.__version__}")
    lines = [stamp, "", header]
    print(stamp, flush=True)
    print(header, flush=True)
    for name in args.goals:
        r = row(goals[name], args.plans_dir)
        line = (f"| {r['goal']} | {r['polish_status']} | {r['iterations']} | "
                f"{r['polish_s']:.0f} | {r['polish_cpu_s']:.0f} | "
                f"{r['polished_verified']} {r['failed']} | "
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
