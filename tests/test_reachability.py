"""The feet's travel bound (``ciplan.reachability``): a proven lower bound, tight enough to refuse
what the feet cannot do, never a plan that verifies."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from ciplan.errors import UnreachableGoalError
from ciplan.goal import make_goal
from ciplan.pipeline import check_reachable
from ciplan.reachability import (
    SLACK,
    _TravelLP,
    least_travel,
    moving_steps,
    moving_steps_of,
    start_feet,
    travel_capacity,
)
from ciplan.refinement.modes import trot_schedule
from ciplan.refinement.problem import step_count
from ciplan.robots import load_robot
from ciplan.settings import RefinementSettings
from ciplan.terrain import FlatGround, terrain_from_dict


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


def test_a_flat_trot_that_verifies_near_the_bound_is_accepted(robot):
    """1.84 m in 2.5 s: a fixed trot of it verifies (docs/terrain.md), so neither the general
    bound nor the trot's own share may refuse it; 2.0 m, whose trot fails, asks more."""
    settings = RefinementSettings()
    goal = make_goal(1.84, 0.0, 0.0, horizon=2.5)
    check_reachable(robot, goal, FlatGround(), settings)
    n_steps = step_count(2.5, settings)
    dt = 2.5 / n_steps
    per_foot = moving_steps_of(trot_schedule(n_steps, dt, robot), True) * robot.max_foot_velocity * dt
    shares = [least_travel(robot, make_goal(x, 0.0, 0.0, horizon=2.5), FlatGround(),
                           capacity=per_foot).lower for x in (1.84, 2.0)]
    assert shares[0] <= 1.0 < shares[0] + 0.2 and shares[1] > shares[0]


def test_a_pure_x_goal_just_past_the_bound_is_refused_with_the_horizon_it_needs(robot):
    settings = RefinementSettings()
    capacity = travel_capacity(robot, 2.5, settings, True)
    # the level stance's least travel by hand: every foot ends at the back of its box with
    # the base at the near edge of the goal's square; tilting the base only lowers it
    def hand(x: float) -> float:
        return 4 * (x - 0.05 - SLACK) - float(
            (robot.nominal_feet[:, 0] - robot.box_min[:, 0] + SLACK).sum())

    over, under = 2.4, 1.9
    assert hand(over) > capacity  # the level stance alone could not, nor (below) any tilt
    with pytest.raises(UnreachableGoalError) as refused:
        check_reachable(robot, make_goal(over, 0.0, 0.0, horizon=2.5), FlatGround(), settings)
    message = str(refused.value)
    assert "\n" not in message
    travel = float(re.search(r"must travel at least ([0-9.]+) m", message).group(1))
    needed = float(re.search(r"lengthen the horizon to at least ([0-9.]+) s", message).group(1))
    # the horizon named is the first (in 0.01 s) whose capacity covers the proven travel
    assert travel_capacity(robot, needed, settings, True) >= travel - 0.005
    assert travel_capacity(robot, needed - 0.01, settings, True) < travel + 0.005
    # necessary, and near what suffices: the bound's search stops within a few per cent
    check_reachable(robot, make_goal(over, 0.0, 0.0, horizon=needed + 0.1), FlatGround(),
                    settings)
    check_reachable(robot, make_goal(under, 0.0, 0.0, horizon=2.5), FlatGround(), settings)
    bound = least_travel(robot, make_goal(under, 0.0, 0.0, horizon=2.5), FlatGround())
    assert bound.lower <= bound.upper <= hand(under) + 1e-6


@pytest.mark.parametrize(("x", "y", "yaw", "terrain"), [
    (1.84, 0.0, 0.0, "flat"), (0.0, 0.0, math.pi / 2, "flat"), (1.3, 0.0, 0.0, "block"),
    (2.0, 0.3, None, "flat")], ids=["forward", "turn", "block_top", "free_yaw"])
def test_the_bound_is_below_the_exact_travel_of_every_attitude(robot, x, y, yaw, terrain):
    """The relaxation over attitude cells is a lower bound between grid points: no attitude's
    own LP (sampled at random over the searched domain) goes below it."""
    from ciplan.terrain import load_terrain

    terrain = load_terrain(terrain)
    goal = make_goal(x, y, yaw, horizon=2.5)
    feet = start_feet(robot, terrain)
    bound = least_travel(robot, goal, terrain, feet)
    problem = _TravelLP(robot, goal, terrain, feet)
    rng = np.random.default_rng(0)
    values = []
    for _ in range(150):
        yaw_sample = (rng.uniform(-math.pi, math.pi) if yaw is None
                      else yaw + rng.uniform(-0.05, 0.05))
        attitude = np.array([yaw_sample, *rng.uniform(-0.8, 0.8, 2)])
        values.append(problem.solve(attitude, np.zeros(3))[0])
    best = np.array(values)
    assert np.isfinite(best).any()
    assert bound.lower <= best.min() + 1e-9
    assert bound.lower <= bound.upper


def test_a_turn_in_place_needs_time(robot):
    settings = RefinementSettings()
    check_reachable(robot, make_goal(0.0, 0.0, math.pi / 2, horizon=2.0), FlatGround(), settings)
    with pytest.raises(UnreachableGoalError, match="lengthen the horizon"):
        check_reachable(robot, make_goal(0.0, 0.0, 3.0, horizon=0.5), FlatGround(), settings)


def test_flight_phases_double_the_feet_capacity(robot):
    """With ``min_feet_in_contact`` = 0 all four feet may swing at once: what two feet down
    refuse, flight allows."""
    flight = RefinementSettings(min_feet_in_contact=0)
    walking = RefinementSettings()
    assert moving_steps(60, flight, True, 5) == 2 * moving_steps(60, walking, True, 5) == 4 * 58
    assert moving_steps(60, RefinementSettings(min_feet_in_contact=4), True, 5) == 0
    goal = make_goal(2.4, 0.0, 0.0, horizon=2.5)
    with pytest.raises(UnreachableGoalError):
        check_reachable(robot, goal, FlatGround(), walking)
    check_reachable(robot, goal, FlatGround(), flight)


def test_off_level_ground_each_swing_may_also_lift_off_along_the_normal():
    modes = np.ones((12, 4))
    modes[2:7, 0] = 0.0  # one swing of five steps, lifting off at k = 2
    assert moving_steps_of(modes, True)[0] == 5
    assert moving_steps_of(modes, False)[0] == 6
    assert moving_steps(12, RefinementSettings(), False, 5) == 2 * 10 + 20 // 5 + 4


def test_a_goal_on_a_tall_box_needs_the_feet_to_climb(robot):
    """Final feet stand on the terrain under them: on top of a 1 m box every foot climbs
    1 m at the vertical speed limit, worth (v/v_z) m of horizontal travel each."""
    box = terrain_from_dict({"box": [{"x": [0.7, 10.0], "height": 1.0}]})
    goal = make_goal(1.6, 0.0, 0.0, horizon=4.0)
    bound = least_travel(robot, goal, box)
    ratio = robot.max_foot_velocity / robot.max_foot_vertical_velocity
    assert bound.lower >= 4 * ratio * (1.0 - 0.05)
    flat = least_travel(robot, goal, FlatGround())
    assert flat.upper < bound.lower
