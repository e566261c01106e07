"""Which rows of each solve stay infeasible, and where along the path: a diagnosis.

    python -m benchmarks.mr_rows --terrain v_trough --goal 3.0 0.0 --horizon 3.5 \
        --start periodic [--threshold 1e-3] [--top 12]

Plans one attempt (``--start`` discovery: MD → MR; periodic: MR from the periodic guess;
trot: the fixed trot) with the pipeline's own stages, and after every NLP solve prints its
status and, for each constraint group with a row violated by more than ``--threshold`` (in
the row's own unit), how many rows and the worst ones: label, time, and where the robot is
then (base x, and for a foot row that foot's x, y, the terrain height under it and its gap).
At the end it prints the footholds of each stance of the last solution (x, y, z, the terrain
slope under it), and for MD the same of its solution read at its contact threshold. The
rows are evaluated with the built problem's own constraint function, as IPOPT sees them.
"""

from __future__ import annotations

import argparse
import re
import time

import numpy as np

from ciplan.model.srb import LAYOUT
from ciplan.robots import FOOT_NAMES
from ciplan.transcription.nlp import NLPBuilder

FOOT_LABEL = re.compile(r"\b(LH|RH|LF|RF)\b")
TIME_LABEL = re.compile(r"t=([-0-9.]+) s")


def violated_rows(builder: NLPBuilder, values: dict, threshold: float) -> dict:
    """{group: [(excess, "label, t=… s"), ...] worst first} of the rows of ``builder``'s
    constraints violated by more than ``threshold`` at ``values``. Reads the builder's
    constraint groups as its own ``violations`` does (which keeps only each group's worst
    row); a diagnosis, so it stays here rather than in the builder's interface."""
    w = builder._pack(values, "init")
    g = np.asarray(builder._g_function(w, builder._parameter_vector())).ravel()
    found = {}
    for group in builder._groups:
        rows = slice(group.offset, group.offset + group.size)
        excess = np.maximum(np.maximum(builder._lbg[rows] - g[rows], g[rows] - builder._ubg[rows]),
                            0.0)
        bad = np.flatnonzero(excess > threshold)
        if not bad.size:
            continue
        entries = []
        for index in bad[np.argsort(-excess[bad])]:
            row, col = index % group.shape[0], index // group.shape[0]
            label = group.labels[row] if group.labels else f"row {row}"
            entries.append((float(excess[index]),
                            builder._at(label, group.grid, int(col), group.shape[1])))
        found[group.name] = entries
    return found


def describe_place(where: str, X: np.ndarray, times: np.ndarray, terrain) -> str:
    """Base x and, for a foot's row, that foot's place and gap at the row's time."""
    hit = TIME_LABEL.search(where)
    if hit is None:
        return ""
    k = int(np.argmin(np.abs(times - float(hit.group(1)))))
    text = f"base x {X[0, k]:+.2f}"
    foot = FOOT_LABEL.search(where)
    if foot is not None:
        i = FOOT_NAMES.index(foot.group(1))
        p = X[LAYOUT.foot(i, LAYOUT.foot_position), k]
        h = float(terrain.height(p[0:1], p[1:2])[0])
        text += f"; {foot.group(1)} at ({p[0]:+.2f}, {p[1]:+.3f}, {p[2]:+.3f}), ground {h:+.3f}"
    return text


def stance_footholds(X: np.ndarray, modes: np.ndarray, terrain) -> list[str]:
    """One line per stance (modes (N, 4) on the steps of X (nx, N+1)): foot, steps, mean
    place and the terrain's slope there."""
    lines = []
    for i, foot in enumerate(FOOT_NAMES):
        column = np.r_[0.0, modes[:, i] > 0.5, 0.0]
        starts = np.flatnonzero(np.diff(column) > 0)
        ends = np.flatnonzero(np.diff(column) < 0)
        for a, b in zip(starts, ends):
            p = X[LAYOUT.foot(i, LAYOUT.foot_position), a + 1:b + 1].mean(axis=1)
            normal = terrain.frame(p[0:1], p[1:2])[0, 2]
            slope = float(np.hypot(normal[0], normal[1]) / normal[2])
            lines.append(f"  {foot} steps {a}-{b - 1}: ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}),"
                         f" slope {slope:.2f}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrain", default="v_trough")
    parser.add_argument("--goal", type=float, nargs="+", default=[3.0, 0.0])
    parser.add_argument("--horizon", type=float, default=3.5)
    parser.add_argument("--start", choices=("discovery", "periodic", "trot"), default="periodic")
    parser.add_argument("--threshold", type=float, default=1e-3)
    parser.add_argument("--top", type=int, default=12)
    parser.add_argument("--config", default=None)
    parser.add_argument("--plan", default=None, help="also save the plan to this file (.npz)")
    args = parser.parse_args()

    from ciplan.goal import make_goal
    from ciplan.model.srb import SRBModel
    from ciplan.pipeline import Planner, fixed_gait
    from ciplan.robots import load_robot
    from ciplan.settings import load_settings
    from ciplan.terrain import load_terrain

    solves = []
    original = NLPBuilder.solve

    def recording_solve(builder, name, *rest, **keywords):
        values, stats, multipliers = original(builder, name, *rest, **keywords)
        solves.append((builder, name, values, stats))
        return values, stats, multipliers

    NLPBuilder.solve = recording_solve
    robot = load_robot("anymal_c")
    terrain = load_terrain(args.terrain)
    settings = load_settings(args.config)
    goal = make_goal(*args.goal[:2], args.goal[2] if len(args.goal) > 2 else None,
                     horizon=args.horizon)
    planner = Planner(progress=lambda message: print(f"  [{time.strftime('%H:%M:%S')}] {message}",
                                                     flush=True))
    modes = fixed_gait("trot", robot, goal.horizon, settings) if args.start == "trot" else None
    started, cpu = time.perf_counter(), time.process_time()
    plan = planner._plan_once(SRBModel(robot), goal, settings, 0, terrain, modes,
                              "fixed_gait" if modes is not None else args.start)
    print(f"\n{args.start} on {terrain.name}, goal {args.goal} in {args.horizon} s: "
          f"{plan.status} ({time.perf_counter() - started:.0f} s, "
          f"{time.process_time() - cpu:.0f} s CPU)")
    if args.plan:
        plan.save(args.plan)
    for check in (plan.verification or {}).get("checks", []):
        if not check.get("passed"):
            print(f"  verifier: {check['name']} {check['value']:.3g} {check['unit']} at "
                  f"{check['where']}")
    for builder, name, values, stats in solves:
        print(f"\n== {name}: {stats.status}, {stats.iterations} iterations, worst "
              f"{stats.max_violation:.3g}")
        if "X" not in values:
            continue
        X = values["X"]
        times = np.asarray(builder._grids.get("knot", np.arange(X.shape[1])))
        for group, entries in violated_rows(builder, values, args.threshold).items():
            print(f"  {group}: {len(entries)} rows > {args.threshold:g}")
            for excess, where in entries[:args.top]:
                print(f"    {excess:10.3g}  {where:40s} {describe_place(where, X, times, terrain)}")
        if "Z" in values:
            Z = values["Z"].T
            print("  footholds of the stances (modes rounded):")
            print("\n".join(stance_footholds(X, np.round(Z), terrain)))
    if plan.discovery is not None:
        print("\n== MD's solution on the MR grid, stances at its contact threshold:")
        d = plan.discovery
        n = len(d["base_position"])
        X = np.concatenate([d["base_position"], d["base_euler_zyx"], d["base_linear_velocity"],
                            d["base_angular_velocity"], d["foot_position"].reshape(n, 12),
                            d["foot_velocity"].reshape(n, 12)], axis=1).T
        print("\n".join(stance_footholds(X, plan.discovery["contact"], terrain)))


if __name__ == "__main__":
    main()
