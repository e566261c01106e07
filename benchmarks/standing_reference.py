"""Does the reference stand the feet inside their kinematic boxes? Along each task's straight
line to its goal.

    python -m benchmarks.standing_reference [--suite benchmarks/terrain_towr.toml]

For each task, at 100 base positions on the straight line from the start to the goal, how far
the feet lie outside their kinematic boxes at worst (m, ≤ 0: all inside), with the base's
place, height and pitch there: of ``SRBModel.turned_stance_pose`` (the reference of MD's and
MR's costs and of the periodic guess, ``reference_pose``) and of ``SRBModel.standing_pose``
(the start's convention: feet straight below the level stance, the base pitched like them;
the reference before 2026-12-17).
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

from ciplan.model.rotations import rotation_matrix
from ciplan.model.srb import SRBModel
from ciplan.robots import load_robot
from ciplan.terrain import load_terrain

SAMPLES = 100


def worst_excess(pose, model: SRBModel, terrain, goal_xy: tuple[float, float], yaw: float):
    """(excess m, base x, base z, pitch) of the worst of ``pose``'s poses (a method of
    ``model``) on the straight line."""
    worst = None
    for s in np.linspace(0.0, 1.0, SAMPLES):
        base, euler, feet = pose((s * goal_xy[0], s * goal_xy[1]), s * yaw, terrain)
        excess = model.box_excess(base, np.asarray(rotation_matrix(list(euler))), feet)
        if worst is None or excess > worst[0]:
            worst = (excess, base[0], base[2], euler[1])
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", type=Path, default=Path("benchmarks/terrain_towr.toml"))
    args = parser.parse_args()
    model = SRBModel(load_robot("anymal_c"))
    print("| task | pose | worst box excess (m) | at base x (m) | base z (m) | pitch (rad) |")
    print("|---|---|---|---|---|---|")
    for task in tomllib.loads(args.suite.read_text())["task"]:
        terrain = load_terrain(task["terrain"])
        for name in ("turned_stance_pose", "standing_pose"):
            excess, x, z, pitch = worst_excess(getattr(model, name), model, terrain,
                                               (task["x"], task["y"]), task.get("yaw") or 0.0)
            print(f"| {task['name']} | {name} | {excess:+.3f} | {x:.2f} | {z:.3f} | "
                  f"{pitch:+.3f} |")


if __name__ == "__main__":
    main()
