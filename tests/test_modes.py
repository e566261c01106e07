"""Contact modes (33): the trot, the integer program's schedule and the verifier's checks."""

import numpy as np
import pytest

from ciplan.refinement.modes import closest_valid_schedule, steps_for, trot_schedule
from ciplan.robots import load_robot
from ciplan.settings import RefinementSettings
from ciplan.verify import mode_schedule_checks


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


def failed(modes, robot, dt=0.04, min_feet=2):
    t = dt * np.arange(len(modes) + 1)
    return {c.name: c.where for c in mode_schedule_checks(modes, t, robot, min_feet)
            if not c.passed}


def test_trot_satisfies_the_mode_constraints(robot):
    assert failed(trot_schedule(50, 0.04, robot), robot) == {}


def test_verifier_names_each_broken_mode_constraint(robot):
    modes = trot_schedule(50, 0.04, robot)
    modes[20:22, 0] = 0.0  # LH: swing merged with the next, leaving a 3-step stance
    modes[0, 1] = 0.0  # RH not down at the start
    problems = failed(modes, robot)
    assert problems["stance_at_ends"] == "RH, k=0, t=0.00 s"
    assert problems["fewest_feet_in_contact"].startswith("k=20, t=0.80 s, 1 feet down")
    assert problems["shortest_stance"] == "LH, k=22, t=0.88 s, stance of 0.120 s"
    assert set(problems) == {"stance_at_ends", "fewest_feet_in_contact", "shortest_stance"}
    assert "fewest_feet_in_contact" not in failed(modes, robot, min_feet=1)


def test_steps_cover_the_duration():
    assert steps_for(0.2, 0.04) == 5
    assert steps_for(0.21, 0.04) == 6
    assert steps_for(0.01, 0.04) == 1


@pytest.mark.parametrize("seed", range(5))
def test_closest_schedule_satisfies_the_mode_constraints(robot, seed):
    """Random costs (a pattern with swings of any length): the verifier finds nothing to fix."""
    rng = np.random.default_rng(seed)
    stance_cost, swing_cost = rng.uniform(0, 1, (2, 50, 4))
    modes = closest_valid_schedule(stance_cost, swing_cost, robot, 0.04, RefinementSettings())
    assert set(np.unique(modes)) <= {0.0, 1.0}
    assert failed(modes, robot) == {}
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
    assert failed(repaired, robot) == {}
    # the cheapest repair changes at most the 3-step stance, nothing far away
    changed = np.argwhere(repaired != broken)
    assert 1 <= len(changed) <= 3 and set(changed[:, 1]) == {0}
