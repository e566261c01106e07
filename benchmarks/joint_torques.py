"""What bounding the joint torques costs MR: each goal planned with
``refinement.joint_torque_limit`` 'never' and 'always' in the same run (MD is the same either
way, so MR starts from the same MD solution), MR's IPOPT iterations and CPU time per
iteration, who made the plan, the verdict, and the largest static joint torque at the
planned posture as a fraction of the URDF effort limit (pinocchio, ``verify/joint_torques.py``,
computed for every plan whether or not the verifier judges it).

    python -m benchmarks.joint_torques [--goals NAME ...] [--terrain-tasks NAME ...]
"""

from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import ciplan
from benchmarks.run import machine_stamp
from ciplan.goal import make_goal
from ciplan.settings import settings_from_dict
from ciplan.verify.checks import resolve_robot, rotation_zyx
from ciplan.verify.joint_torques import static_joint_torques

HERE = Path(__file__).parent
MODES = ("never", "always")


def torque_ratio(plan) -> float:
    figures = static_joint_torques(plan, resolve_robot(plan.robot),
                                   rotation_zyx(plan.base_euler_zyx))
    return float(figures["ratio"].max())


def run(name: str, goal, terrain, mode: str, solve_limit: float) -> dict:
    settings = settings_from_dict({"refinement": {"joint_torque_limit": mode},
                                   "solver": {"max_wall_time": solve_limit}})
    started = time.process_time()
    plan = ciplan.plan(goal, terrain=terrain, config=settings, progress=False)
    cpu = time.process_time() - started
    mr = [s for s in plan.stages if s.get("stage") == "MR"]
    iterations = sum(int(s.get("iterations", 0)) for s in mr)
    mr_cpu = sum(float(s.get("solve_cpu_time", s.get("solve_time", 0.0))) for s in mr)
    start = plan.settings.get("start")
    return {"name": name, "mode": mode, "strict": ciplan.verify(plan).passed,
            "by": "MD → MR" if start == "discovery" else f"fallback ({start})",
            "mr_iterations": iterations, "mr_cpu": mr_cpu,
            "per_iteration_ms": 1e3 * mr_cpu / max(iterations, 1), "cpu": cpu,
            "torque_ratio": torque_ratio(plan)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", nargs="*", default=["c_forward_1m_2s", "c_diagonal_turn_2s"],
                        help="flat goals of benchmarks/goals.toml")
    parser.add_argument("--terrain-tasks", nargs="*", default=["step_0.1m"],
                        help="tasks of benchmarks/terrain_moderate.toml")
    parser.add_argument("--solve-limit", type=float, default=300.0)
    parser.add_argument("--out", default="benchmarks/results/joint_torques.md")
    args = parser.parse_args()
    goals = {g["name"]: g for g in tomllib.loads((HERE / "goals.toml").read_text())["goal"]}
    suite = HERE / "terrain_moderate.toml"
    tasks = {t["name"]: t for t in tomllib.loads(suite.read_text())["task"]}
    cases = [(name, make_goal(goals[name]["x"], goals[name]["y"], goals[name].get("yaw"),
                              horizon=goals[name]["horizon"]), None) for name in args.goals]
    cases += [(name, make_goal(tasks[name]["x"], tasks[name]["y"], tasks[name].get("yaw"),
                               horizon=tasks[name]["horizon"]),
               str(suite.parent / tasks[name]["terrain"])) for name in args.terrain_tasks]
    stamp = machine_stamp()
    rows = []
    for name, goal, terrain in cases:
        for mode in MODES:
            row = run(name, goal, terrain, mode, args.solve_limit)
            rows.append(row)
            print(f"{name:<22} {mode:<7} strict={row['strict']} {row['by']:<20} MR "
                  f"{row['mr_iterations']} it {row['mr_cpu']:.1f} s "
                  f"({row['per_iteration_ms']:.0f} ms/it) torque {row['torque_ratio']:.2f}",
                  flush=True)
    lines = [(f"{stamp['date_utc']} UTC · {stamp['cpu']} · {stamp['cores']} cores · Python "
              f"{stamp['python']} · CasADi {stamp['casadi']} · ciplan {stamp['ciplan']} "
              f"({stamp['commit']})"), "",
             ("| task | joint_torque_limit | strict | by | MR iterations | MR CPU (s) | "
              "ms / iteration | ratio to 'never' | plan CPU (s) | max torque / effort |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        base = next(r for r in rows if r["name"] == row["name"] and r["mode"] == "never")
        lines.append(
            f"| {row['name']} | {row['mode']} | {'yes' if row['strict'] else 'no'} | "
            f"{row['by']} | {row['mr_iterations']} | {row['mr_cpu']:.1f} | "
            f"{row['per_iteration_ms']:.0f} | "
            f"{row['per_iteration_ms'] / base['per_iteration_ms']:.2f} | {row['cpu']:.1f} | "
            f"{row['torque_ratio']:.2f} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
