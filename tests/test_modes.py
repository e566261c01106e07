"""Constraints on contact modes (33): the checker of rounded schedules."""

import numpy as np
import pytest

from ciplan.refinement.modes import (closest_valid_schedule, mode_constraint_violations, steps_for,
                                     trot_schedule)
from ciplan.robots import load_robot
from ciplan.settings import RefinementSettings


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


def test_trot_satisfies_the_mode_constraints(robot):
    modes = trot_schedule(50, 0.04, robot)
    assert mode_constraint_violations(modes, robot, 0.04, RefinementSettings()) == []


def test_checker_names_each_broken_constraint(robot):
    settings = RefinementSettings()
    modes = trot_schedule(50, 0.04, robot)
    modes[20:22, 0] = 0.0  # LH: swing merged with the next, leaving a 3-step stance
    modes[0, 1] = 0.0  # RH not down at the start
    problems = mode_constraint_violations(modes, robot, 0.04, settings)
    assert "not all feet in stance at the start" in problems
    assert any(p.startswith("only 1 feet in contact") for p in problems)
    assert any(p.startswith("LH stance of 0.12 s") for p in problems)
    relaxed = settings.model_copy(update={"min_phase_durations": False, "stance_at_start": False,
                                          "min_feet_in_contact": 0})
    assert mode_constraint_violations(modes, robot, 0.04, relaxed) == []


def test_steps_cover_the_duration():
    assert steps_for(0.2, 0.04) == 5
    assert steps_for(0.21, 0.04) == 6
    assert steps_for(0.01, 0.04) == 1


@pytest.mark.parametrize("seed", range(5))
def test_closest_schedule_satisfies_the_mode_constraints(robot, seed):
    """Random costs (a pattern with swings of any length): the checker finds nothing to fix."""
    rng = np.random.default_rng(seed)
    stance_cost, swing_cost = rng.uniform(0, 1, (2, 50, 4))
    modes = closest_valid_schedule(stance_cost, swing_cost, robot, 0.04, RefinementSettings())
    assert set(np.unique(modes)) <= {0.0, 1.0}
    assert mode_constraint_violations(modes, robot, 0.04, RefinementSettings()) == []
    assert 0 < modes.mean() < 1  # neither all stance nor infeasible


def test_closest_schedule_keeps_a_valid_pattern_and_repairs_a_short_swing(robot):
    trot = trot_schedule(50, 0.04, robot)
    stance_cost, swing_cost = 1.0 - trot, trot  # the trot itself costs nothing
    kept = closest_valid_schedule(stance_cost, swing_cost, robot, 0.04, RefinementSettings())
    np.testing.assert_array_equal(kept, trot)
    broken = trot.copy()
    broken[20:22, 0] = 0.0  # a stance of 3 steps between two swings: too short
    stance_cost, swing_cost = 1.0 - broken, broken
    repaired = closest_valid_schedule(stance_cost, swing_cost, robot, 0.04, RefinementSettings())
    assert mode_constraint_violations(repaired, robot, 0.04, RefinementSettings()) == []
    # the cheapest repair changes at most the 3-step stance, nothing far away
    changed = np.argwhere(repaired != broken)
    assert 1 <= len(changed) <= 3 and set(changed[:, 1]) == {0}
