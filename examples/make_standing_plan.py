"""Write a hand-made standing plan, for trying ``ciplan verify`` before the planner exists.

    python examples/make_standing_plan.py standing.npz
    ciplan verify standing.npz

The plan is the robot standing still at its nominal stance (see ``ciplan.testing``): foot
forces carry the weight with zero moment about the CoM, all feet in contact.
"""

import argparse

from ciplan.testing import standing_plan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", nargs="?", default="standing.npz", help="plan file to write")
    parser.add_argument("--robot", default="anymal_c", help="shipped robot name or TOML path")
    parser.add_argument("--horizon", type=float, default=1.0, help="duration, s")
    parser.add_argument("--dt", type=float, default=0.02, help="time step, s")
    args = parser.parse_args()
    plan = standing_plan(args.robot, horizon=args.horizon, dt=args.dt)
    path = plan.save(args.output)
    print(f"wrote {path}: {plan.n_intervals} intervals of {args.dt} s, robot {args.robot}")


if __name__ == "__main__":
    main()
