"""Track saved plan files in MuJoCo and measure how the swing feet follow them.

    python -m benchmarks.terrain_tracking PLAN.npz ... [--settings sim.toml] [--out FILE.jsonl]

For each plan: the tracking verdict and its first failed check, the largest CoM tracking
error, the time in torque saturation, and two swing measures from the control-rate timeline
(``simulate(plan, record=True)``):

* swing lag: RMS of the horizontal distance between each swing foot's sphere centre and the
  controller's target for it, over the planned swing, m;
* touchdown offset: at each foot's first ground contact of a planned stance (from 40 ms
  before it), the horizontal distance to its foothold, m. The foothold is the plan's foot at
  the sample after the stance's first interval: the plans step forward in time with forward
  Euler and the verifier pairs the force of interval k with the foot state at sample k + 1,
  so that sample is the first at which the plan's foot stands on its foothold.

One JSON object per plan is printed and, with ``--out``, written line by line; a summary
line ends the run. benchmarks/results/terrain_tracking.md has the numbers.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np

from ciplan.plan import load_plan
from ciplan.sim import SimSettings, simulate

EARLY_CONTACT = 0.04
"""How long before its planned stance a foot's first contact still counts as its touchdown, s."""


def touchdown_offsets(plan, timeline) -> list[float]:
    """Horizontal distance (m) of each touchdown to its foothold (see the module docstring)."""
    t_plan = plan.t - plan.t[0]
    stance = plan.contact > 0.5  # (N, 4), per interval
    t, feet = timeline["t"], timeline["feet"]
    contact = timeline["in_contact"].astype(bool)
    offsets = []
    for foot in range(4):
        for k in range(1, len(stance)):
            if not stance[k, foot] or stance[k - 1, foot]:
                continue
            foothold = plan.foot_position[min(k + 1, len(t_plan) - 1), foot, :2]
            lifted = np.flatnonzero(~stance[k:, foot])
            end = t_plan[k + lifted[0]] if lifted.size else t_plan[-1]
            touching = np.flatnonzero((t >= t_plan[k] - EARLY_CONTACT) & (t < end)
                                      & contact[:, foot])
            if touching.size:
                offsets.append(float(np.linalg.norm(feet[touching[0], foot, :2] - foothold)))
    return offsets


def measure(path: Path, settings: SimSettings) -> dict:
    """Tracking verdict and swing measures of one plan file."""
    plan = load_plan(path)
    report = simulate(plan, settings=settings, record=True)
    timeline = report.timeline
    swing = ~timeline["planned_stance"].astype(bool)
    lag = np.linalg.norm(timeline["feet"][..., :2] - timeline["feet_ref"][..., :2], axis=-1)
    offsets = touchdown_offsets(plan, timeline)
    failed = [check for check in report.checks if not check.passed]
    return {
        "plan": path.stem, "tracked": report.success,
        "failed": [f"{c.name} ({c.detail})" if c.detail else c.name for c in failed],
        "simulated_s": round(report.simulated_time, 3),
        "max_com_error_m": round(report.max_position_error, 4),
        "goal_error_m": None if report.goal_position_error is None
        else round(report.goal_position_error, 4),
        "saturation_s": round(report.saturation_time, 3),
        "swing_lag_rms_m": round(float(np.sqrt(np.mean(lag[swing] ** 2))), 4) if swing.any()
        else 0.0,
        "touchdown_offset_mean_m": round(float(np.mean(offsets)), 4) if offsets else None,
        "touchdown_offset_max_m": round(float(np.max(offsets)), 4) if offsets else None,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plans", nargs="+", type=Path)
    parser.add_argument("--settings", type=Path, help="TOML file of SimSettings fields")
    parser.add_argument("--out", type=Path, help="JSON-lines file, written plan by plan")
    args = parser.parse_args(argv)
    settings = (SimSettings.from_dict(tomllib.loads(args.settings.read_text())) if args.settings
                else SimSettings())
    rows = []
    out = args.out.open("w") if args.out else None
    try:
        for path in args.plans:
            row = measure(path, settings)
            rows.append(row)
            line = json.dumps(row)
            print(line, flush=True)
            if out:
                out.write(line + "\n")
                out.flush()
    finally:
        if out:
            out.close()
    offsets = [r["touchdown_offset_mean_m"] for r in rows if r["touchdown_offset_mean_m"]]
    print(f"tracked {sum(r['tracked'] for r in rows)}/{len(rows)}; mean swing lag "
          f"{np.mean([r['swing_lag_rms_m'] for r in rows]):.4f} m; mean touchdown offset "
          f"{np.mean(offsets):.4f} m; mean saturation "
          f"{np.mean([r['saturation_s'] for r in rows]):.3f} s")


if __name__ == "__main__":
    main()
