"""Contact modes (33): the trot, the integer program's schedule and the verifier's checks."""

import numpy as np
import pytest

from ciplan.refinement.modes import (
    add_mode_constraints,
    closest_valid_schedule,
    mode_constraints,
    steps_for,
    trot_schedule,
)
from ciplan.robots import load_robot
from ciplan.settings import RefinementSettings
from ciplan.verify import mode_schedule_checks


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


def rows(robot, n_steps=50, dt=0.04, settings=None):
    return mode_constraints(n_steps, robot, dt, settings or RefinementSettings())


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
    modes = closest_valid_schedule(stance_cost, swing_cost, rows(robot))
    assert set(np.unique(modes)) <= {0.0, 1.0}
    assert failed(modes, robot) == {}
    assert 0 < modes.mean() < 1  # neither all stance nor infeasible


def test_closest_schedule_keeps_a_valid_pattern_and_repairs_a_short_swing(robot):
    trot = trot_schedule(50, 0.04, robot)
    stance_cost, swing_cost = 1.0 - trot, trot  # the trot itself costs nothing
    kept = closest_valid_schedule(stance_cost, swing_cost, rows(robot))
    np.testing.assert_array_equal(kept, trot)
    broken = trot.copy()
    broken[20:22, 0] = 0.0  # a stance of 3 steps between two swings: too short
    stance_cost, swing_cost = 1.0 - broken, broken
    repaired = closest_valid_schedule(stance_cost, swing_cost, rows(robot))
    assert failed(repaired, robot) == {}
    # the cheapest repair changes at most the 3-step stance, nothing far away
    changed = np.argwhere(repaired != broken)
    assert 1 <= len(changed) <= 3 and set(changed[:, 1]) == {0}


@pytest.mark.parametrize("min_feet", [2, 4])
def test_three_forms_of_33_agree_on_every_schedule(robot, min_feet):
    """One foot (LH) over 8 steps of 0.07 s (shortest swing and stance: 3 steps), the other
    feet in stance: on all 256 schedules the NLP rows (evaluated by CasADi), the integer
    program (which returns a schedule unchanged exactly when it is feasible: its cost is the
    number of steps changed) and the verifier's own checks agree."""
    import itertools

    from ciplan.transcription.nlp import NLPBuilder

    n_steps, dt = 8, 0.07
    settings = RefinementSettings(min_feet_in_contact=min_feet)
    constraints = mode_constraints(n_steps, robot, dt, settings)
    builder = NLPBuilder()
    Z = builder.variable("Z", 4, n_steps, lb=0.0, ub=1.0)
    add_mode_constraints(builder, Z, constraints)
    builder.build()
    verdicts = {"nlp": [], "integer program": [], "verifier": []}
    for column in itertools.product((0.0, 1.0), repeat=n_steps):
        modes = np.ones((n_steps, 4))
        modes[:, 0] = column
        worst = max(v["value"] for v in builder.check({"Z": modes.T}).values())
        verdicts["nlp"].append(worst <= 1e-12)
        closest = closest_valid_schedule(1.0 - modes, modes, constraints)
        verdicts["integer program"].append(bool((closest == modes).all()))
        verdicts["verifier"].append(failed(modes, robot, dt, min_feet) == {})
    assert verdicts["nlp"] == verdicts["integer program"] == verdicts["verifier"]
    feasible = sum(verdicts["nlp"])
    # stance at both ends; interior swings of ≥ 3 steps apart by stances of ≥ 3 steps (by
    # hand: all stance, one swing of 3..6 steps in steps 1..6: 1 + 4 + 3 + 2 + 1 = 11)
    assert feasible == (11 if min_feet == 2 else 1)


def climbing_motion(robot, terrain, n_steps=30, swing=(10, 15), start_x=0.45, end_x=0.64):
    """States after each step (N, nx) and vertical forces (N, 4): three feet stand still, foot
    LH steps from ``start_x`` to ``end_x`` swinging over ``swing`` (steps a .. b−1), its path
    rising linearly to the terrain height at ``end_x``."""
    from ciplan.model.srb import LAYOUT

    states = np.zeros((n_steps, LAYOUT.nx))
    feet = np.array([[-0.34, 0.25, 0.0], [-0.34, -0.25, 0.0], [0.36, 0.25, 0.0],
                     [0.36, -0.25, 0.0]])
    forces = np.full((n_steps, 4), robot.weight / 4)
    a, b = swing
    top = float(terrain.height(end_x, 0.25))
    for k in range(n_steps):
        position = feet.copy()
        share = np.clip((k + 1 - a) / (b - a), 0.0, 1.0)
        position[0] = [start_x + share * (end_x - start_x), 0.25, share * top]
        states[k, LAYOUT.foot_position] = position.ravel()
    forces[a:b, 0] = 0.0
    return states, forces


def test_a_swing_too_short_to_climb_a_step_is_found_and_lengthened(robot):
    from ciplan.model.srb import LAYOUT
    from ciplan.refinement.problem import motion_schedule, short_swings
    from ciplan.terrain import load_terrain, terrain_from_dict

    step = terrain_from_dict({"box": [{"x": [0.6, 10.0], "height": 0.2}]})
    states, forces = climbing_motion(robot, step)
    feet = states[:, LAYOUT.foot_position].reshape(-1, 4, 3)
    modes = np.ones((30, 4))
    modes[10:15, 0] = 0.0  # the 0.2 s shortest swing: 6 steps from lift-off to touch-down
    # 0.2 m at 0.75 × 0.81 m/s is 9 steps of 0.04 s, plus the step over the edge: 10 steps
    assert short_swings(modes, feet, step, robot, 0.04) == [(0, 10, 15, 4)]
    # the same swing on flat ground is long enough
    assert short_swings(modes, feet, load_terrain("flat"), robot, 0.04) == []
    schedule = motion_schedule(states, forces, robot, step, 0.1, rows(robot, n_steps=30), 0.04)
    swing_steps = np.flatnonzero(schedule[:, 0] < 0.5)
    assert len(swing_steps) >= 9 and swing_steps[-1] == 14  # lifts off earlier, lands as before
    assert failed(schedule, robot) == {}
    assert short_swings(schedule, feet, step, robot, 0.04) == []


def test_a_swing_down_a_step_needs_its_travel_to_the_edge_before_its_descent(robot):
    from ciplan.model.srb import LAYOUT
    from ciplan.refinement.problem import short_swings
    from ciplan.terrain import terrain_from_dict

    step_down = terrain_from_dict({"box": [{"x": [0.6, 10.0], "height": -0.1}]})
    states, _ = climbing_motion(robot, step_down, swing=(11, 18), start_x=0.38, end_x=0.755)
    feet = states[:, LAYOUT.foot_position].reshape(-1, 4, 3)
    modes = np.ones((30, 4))
    modes[11:18, 0] = 0.0  # 8 steps from lift-off to touch-down
    # by hand, at 0.75 of the limits (0.0489 m and 0.0243 m per step of 0.04 s): 0.375 m
    # forwards alone is 8 steps, 0.1 m down alone 5 + 1; but the descent starts at the edge,
    # 0.22 m ahead: 4.50 + 0.1 / 0.0243 = 8.61, so 9 steps
    assert short_swings(modes, feet, step_down, robot, 0.04) == [(0, 11, 18, 1)]


def test_a_swing_is_judged_from_where_its_stance_touched_down(robot):
    from ciplan.model.srb import LAYOUT
    from ciplan.refinement.problem import short_swings
    from ciplan.terrain import load_terrain

    flat = load_terrain("flat")
    states, _ = climbing_motion(robot, flat, swing=(11, 18), start_x=0.38, end_x=0.7)
    feet = states[:, LAYOUT.foot_position].reshape(-1, 4, 3)
    modes = np.ones((30, 4))
    modes[11:18, 0] = 0.0  # 8 steps: 0.32 m is 7 steps at 0.75 of the speed limit
    assert short_swings(modes, feet, flat, robot, 0.04) == []
    # the motion's loaded foot slid forwards 0.1 m during its stance from the start (soft
    # contact): MR's foot stands still there, at the start, 0.42 m from its next foothold
    feet[:11, 0, 0] = np.linspace(0.28, 0.38, 11)
    assert short_swings(modes, feet, flat, robot, 0.04) == [(0, 11, 18, 1)]
