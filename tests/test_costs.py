"""The shared costs vanish at the reference and grow away from it, on flat ground and on a
10° slope (the reference stands on the terrain)."""

import math

import numpy as np
import pytest

from ciplan.contact import ContactConditions
from ciplan.costs import regularization, terminal
from ciplan.goal import make_goal
from ciplan.model.srb import LAYOUT, SRBModel, pack_state
from ciplan.robots import load_robot
from ciplan.settings import CostSettings
from ciplan.task import goal_vector, reference_columns
from ciplan.terrain import FlatGround, Ramp, Terrain

TERRAINS = {"flat": FlatGround(),
            "slope": Terrain((Ramp(x=(-10.0, 10.0), height=(-10 * math.tan(0.17),
                                                             10 * math.tan(0.17))),), "slope")}


@pytest.fixture(scope="module")
def model():
    return SRBModel(load_robot("anymal_c"))


def reference_state(model, column: np.ndarray, terrain) -> np.ndarray:
    """The state the reference column describes: base on its line at the standing height and
    tilt, moving at the reference rates, feet at their reference x-y on the terrain at rest."""
    x = model.nominal_state(position_xy=column[0:2], yaw=column[2], terrain=terrain)
    x[2], x[4:6] = column[14], column[15:17]
    x[LAYOUT.base_linear_velocity][:2] = column[3:5]
    x[LAYOUT.base_angular_velocity.start + 2] = column[5]  # ω_z = yaw rate
    feet = x[LAYOUT.foot_position].reshape(4, 3)
    feet[:, :2] = column[6:14].reshape(4, 2)
    feet[:, 2] = terrain.height(feet[:, 0], feet[:, 1])
    x[LAYOUT.foot_position] = feet.ravel()
    return x


@pytest.mark.parametrize("name", TERRAINS)
def test_regularization_vanishes_at_the_reference_and_only_there(model, name):
    terrain, settings = TERRAINS[name], CostSettings()
    goal = make_goal(0.8, -0.3, 0.6, horizon=2.0)
    times = np.linspace(0.0, 2.0, 9)
    x0 = model.nominal_state(terrain=terrain)
    columns = reference_columns(model, x0, goal, times, terrain)
    cost = regularization(model, settings)
    u, ud = np.zeros(LAYOUT.nu), np.zeros(LAYOUT.nu)
    for column in columns.T:
        x = reference_state(model, column, terrain)
        assert float(cost(x, u, ud, column)) == pytest.approx(0.0, abs=1e-12)
        for entry in (0, 2, 3, 4, 6, 11, 12, 24):  # base x, z, yaw, pitch, v_x, ω_z, LH x, v_x
            moved = x.copy()
            moved[entry] += 0.01
            assert float(cost(moved, u, ud, column)) > 0, entry
        pushed = u.copy()
        pushed[LAYOUT.foot_force.start + 2] = 10.0
        assert float(cost(x, pushed, ud, column)) > 0


@pytest.mark.parametrize("name", TERRAINS)
def test_terminal_cost_vanishes_standing_at_the_goal(model, name):
    terrain, settings = TERRAINS[name], CostSettings()
    gap = ContactConditions(model.robot, terrain).gap
    x0 = model.nominal_state(terrain=terrain)
    for goal in (make_goal(0.8, -0.3, 0.6), make_goal(-0.5, 0.2, None)):
        yaw = goal.yaw if goal.yaw_commanded else 0.0  # a free yaw ends where it started
        # standing as the reference stands the robot at the goal (its turned stance)
        base, euler, feet = model.turned_stance_pose((goal.x, goal.y), yaw, terrain)
        x = pack_state(base, euler, np.zeros(3), np.zeros(3), feet, np.zeros((4, 3)))
        target = goal_vector(model, x0, goal, terrain)
        assert float(terminal(model, settings, x, target, gap)) == pytest.approx(0.0, abs=1e-12)
        lifted = x.copy()
        lifted[LAYOUT.foot_position.start + 2] += 0.02
        assert float(terminal(model, settings, lifted, target, gap)) > 0
