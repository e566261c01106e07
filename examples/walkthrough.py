"""The method step by step, on one short task: ANYmal C walks 0.3 m forward in 1.2 s.

    python examples/walkthrough.py [OUT_DIR]     (writes OUT_DIR/walkthrough_gait.png)

``ciplan.plan`` runs these same steps (and retries when the plan fails verification); here
each one is called by hand and its result printed, to show what it hands to the next.
"""

import sys
from pathlib import Path

import numpy as np

from ciplan.discovery import discover
from ciplan.goal import make_goal
from ciplan.model.srb import SRBModel, unpack_input, unpack_state
from ciplan.plan import Plan
from ciplan.refinement import refine
from ciplan.refinement.problem import initial_modes, step_count
from ciplan.robots import load_robot
from ciplan.settings import PlannerSettings
from ciplan.terrain import FlatGround
from ciplan.verify import gait_ascii, verify

out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else ".")

# 1. The model: a single rigid body with four massless feet (state x: base pose and twist,
#    foot positions and velocities; input u: foot forces and accelerations).
robot = load_robot("anymal_c")
model = SRBModel(robot)
terrain = FlatGround()
x0 = model.nominal_state(terrain=terrain)  # standing at rest at the origin
print(f"1. {robot.name}: {robot.mass:.1f} kg, base {x0[2]:.2f} m above the ground")

# 2. The task: where the base must be at the end of the horizon.
goal = make_goal(0.3, 0.0, 0.0, horizon=1.2)
settings = PlannerSettings()

# 3. Stage MD, motion discovery: Hermite-Simpson collocation with soft contact physics. No
#    contact schedule is given; the feet find one by themselves (a soft penalty pays for force
#    on a foot in the air and for a loaded foot that slides).
md = discover(model, terrain, x0, goal, settings.discovery, settings.costs, settings.solver)
for stage in md.stages:
    print(f"3. {stage.name}: {stage.status}, {stage.iterations} iterations")

# 4. The schedule: the discovered motion on the refinement grid, turned into the nearest
#    binary contact schedule that meets the mode constraints (33) (an integer program).
n_steps = step_count(goal.horizon, settings.refinement)
times = np.linspace(0.0, goal.horizon, n_steps + 1)
schedule = initial_modes(md.trajectory, times, robot, settings.refinement, terrain,
                         settings.costs.swing_height)
print("4. the schedule MR starts from (█ stance, · swing):")
print(gait_ascii(schedule > 0.5, times))

# 5. Stage MR, motion refinement: forward Euler, hard contact physics gated by relaxed modes
#    z ∈ [0, 1] (big-M), and z(1 − z) ≤ ε driven down until the modes are binary.
mr = refine(model, terrain, x0, goal, md.trajectory, settings.refinement, settings.costs,
            settings.solver)
for stage in mr.stages:
    print(f"5. {stage.name}: {stage.status}, {stage.iterations} iterations")

# 6. Verification: independent code recomputes every physical condition from the plan.
plan = Plan(t=mr.times, **unpack_state(mr.states), **unpack_input(mr.inputs), contact=mr.modes,
            robot=robot.summary(), goal=goal.model_dump(), terrain=terrain.describe(),
            settings=settings.model_dump(mode="json"))
report = verify(plan)
print(f"6. {report.summary_line()}")
print(gait_ascii(plan.contact > 0.5, plan.t))

# 7. A figure: the gait the plan walks (needs the viz extra, matplotlib).
try:
    from ciplan.viz.figures import gait_figure, save_figure
except ImportError:
    print("7. no figure: install the viz extra (pip install 'ciplan[viz]')")
else:
    path = save_figure(gait_figure(plan), out_dir / "walkthrough_gait.png")
    print(f"7. gait figure written to {path}")
sys.exit(0 if report.passed else 1)
