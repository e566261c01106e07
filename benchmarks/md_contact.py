"""Where MD's soft contact carries the robot off the ground: a plan file's discovery arrays.

    python -m benchmarks.md_contact PLAN.npz [--up 0.02] [--load 0.25]

MD's contact is soft (the costs L_CP and L_GC): a foot may carry force while above the
terrain, at the price w_CP·g(f_N)·φ². For each foot, of the samples of MD's solution (on the
MR grid, as the plan stores it) whose normal force exceeds ``--load``·m·g, how many are more
than ``--up`` m above the terrain as written (vertical gap), the largest such gap and the
force there, and the worst samples (time, place, gap, force). Also the MR plan's swings, s.
"""

from __future__ import annotations

import argparse

import numpy as np

from ciplan.plan import load_plan
from ciplan.robots import FOOT_NAMES
from ciplan.terrain import terrain_from_description


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plan")
    parser.add_argument("--up", type=float, default=0.02, help="m above the terrain")
    parser.add_argument("--load", type=float, default=0.25, help="normal force, in m·g")
    args = parser.parse_args()
    plan = load_plan(args.plan)
    if plan.discovery is None:
        raise SystemExit(f"{args.plan}: no discovery arrays (not planned by MD → MR)")
    terrain = terrain_from_description(plan.terrain)
    weight = plan.robot["mass"] * plan.robot["gravity"]
    feet, forces = plan.discovery["foot_position"], plan.discovery["foot_force"]
    n = min(len(feet), len(forces))
    print(f"{args.plan}: MD's feet carrying more than {args.load:g} m·g "
          f"({args.load * weight:.0f} N), more than {args.up:g} m above the terrain")
    print("| foot | loaded samples | of them up | largest gap (m) | force there (N) |")
    print("|---|---|---|---|---|")
    worst = []
    for i, foot in enumerate(FOOT_NAMES):
        gap = feet[:n, i, 2] - terrain.height(feet[:n, i, 0], feet[:n, i, 1])
        loaded = forces[:n, i, 2] > args.load * weight
        up = loaded & (gap > args.up)
        k = int(np.argmax(np.where(loaded, gap, -np.inf))) if loaded.any() else 0
        print(f"| {foot} | {loaded.sum()} | {up.sum()} | {gap[k] if loaded.any() else 0:.3f} | "
              f"{forces[k, i, 2] if loaded.any() else 0:.0f} |")
        worst += [(gap[j], plan.t[j], foot, feet[j, i], forces[j, i, 2])
                  for j in np.flatnonzero(up)]
    print("\nworst samples: t (s), foot, foot x, y, z (m), gap (m), f_N (N)")
    for gap, t, foot, p, f in sorted(worst, key=lambda w: -w[0])[:10]:
        print(f"  {t:.2f} {foot} ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) {gap:.3f} {f:.0f}")
    dt = plan.t[1] - plan.t[0]
    for i, foot in enumerate(FOOT_NAMES):
        switches = np.diff(np.r_[1, plan.contact[:, i] > 0.5, 1].astype(int))
        swings = [round(float((b - a) * dt), 2) for a, b in
                  zip(np.flatnonzero(switches < 0), np.flatnonzero(switches > 0))]
        print(f"MR's {foot} swings (s): {swings}")


if __name__ == "__main__":
    main()
