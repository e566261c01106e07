"""End-to-end: goal → MD → MR → verified plan, and the fixed-gait and unreachable paths.

Two full discovery plans run in the default suite (about 15 s each on 2 cores): the quick
start's forward goal and a turn in place. Both must come from MD → MR itself, not from the
retry policy's fallback.
"""

import subprocess
import sys

import numpy as np
import pytest

import ciplan
from ciplan.errors import UnreachableGoalError
from ciplan.robots import load_robot
from ciplan.verify import complementarity_products, gait_statistics, verify


@pytest.fixture(scope="module")
def forward_plan(tmp_path_factory):
    """The quick start's main job, `ciplan plan` on its defaults, run as a user runs it.

    It runs in a fresh process on purpose: the IPOPT path (and so the gait found) depends on
    the process's numerical libraries, and libraries that other tests load into this process
    (MuJoCo, pinocchio) measurably change it.
    """
    out = tmp_path_factory.mktemp("quick_start") / "plan.npz"
    result = subprocess.run([sys.executable, "-m", "ciplan.cli", "plan", "--out", str(out)],
                            capture_output=True, text=True, timeout=1500)
    print(result.stdout[-3000:], result.stderr[-2000:])
    assert result.returncode == 0, result.stderr
    return ciplan.load_plan(out)


def _strict_checks_pass(plan):
    report = verify(plan)
    assert report.passed, report.summary_line() + "; " + ", ".join(
        f"{c.name}={c.value:.3g} at {c.where}" for c in report.failed())
    return report


def test_forward_goal_gives_a_verified_plan(forward_plan):
    _strict_checks_pass(forward_plan)
    assert forward_plan.status == "verified"
    assert (forward_plan.settings["start"], forward_plan.settings["attempt"]) == ("discovery", 0)
    assert abs(forward_plan.base_position[-1, 0] - 1.0) <= 0.05
    # every solve of the continuation converged (none stopped by a limit), but the capped
    # preliminary one, whose only job is to give the main sub-stage a start
    for stage in forward_plan.stages:
        if "preliminary" not in stage["name"]:
            assert stage["success"], stage["name"] + ": " + stage["status"]


def test_refined_gait_respects_the_mode_constraints(forward_plan):
    robot = load_robot("anymal_c")
    contact = forward_plan.contact > 0.5
    # binary within the verifier's 1e-3 (the ε = 1e-6 continuation leaves them ~1e-6 away)
    assert np.abs(forward_plan.contact - contact).max() <= 1e-3
    gait = gait_statistics(contact, forward_plan.t)
    assert gait["fewest_feet_in_contact"] >= 2
    assert contact[0].all() and contact[-1].all()  # stance at start and end
    for foot, stats in gait["feet"].items():
        if stats["shortest_swing_s"] is not None:
            assert stats["shortest_swing_s"] >= robot.min_swing_duration - 1e-9, foot
    assert sum(stats["switches"] for stats in gait["feet"].values()) >= 4  # it does step


def test_discovery_reaches_the_goal_with_the_soft_contact_violations_refinement_removes():
    """Stage MD from the periodic start reaches the terminal box, but its contact physics is
    soft (the paper's Fig. 4, top): loaded feet slide and hover far beyond the verifier's
    tolerances, which the refined plans meet."""
    from ciplan.discovery import discover
    from ciplan.goal import make_goal
    from ciplan.model import SRBModel
    from ciplan.model.srb import unpack_input, unpack_state
    from ciplan.settings import PlannerSettings
    from ciplan.terrain import FlatGround

    robot = load_robot("anymal_c")
    model, settings, goal = SRBModel(robot), PlannerSettings(), make_goal(1.0, 0.0, 0.0, 2.0)
    result = discover(model, FlatGround(), model.nominal_state(), goal, settings.discovery,
                      settings.costs, settings.solver, seed=0)
    assert result.success, result.stages[-1].status
    times = np.linspace(0.0, 2.0, 51)
    arrays = {**unpack_state(result.trajectory.state(times)),
              **unpack_input(result.trajectory.input(times[:-1]))}
    final = arrays["base_position"][-1]
    assert abs(final[0] - 1.0) <= goal.position_tolerance + 1e-6
    assert abs(final[1]) <= goal.position_tolerance + 1e-6
    soft = complementarity_products(arrays, robot)
    loaded = soft["loaded"]
    print("discovery: worst slip of a loaded foot", soft["tangential_speed"][loaded].max(),
          "m/s, worst gap", soft["gap"][loaded].max(), "m")
    assert soft["tangential_speed"][loaded].max() > 100 * 1e-3  # > 100x the verifier's 1 mm/s


def test_fixed_trot_plan_passes():
    plan = ciplan.plan((0.5, 0.0, 0.0), robot="anymal_c", horizon=2.0, gait="trot")
    _strict_checks_pass(plan)
    assert plan.discovery is None


def test_unreachable_goal_is_rejected_before_solving(tmp_path):
    with pytest.raises(UnreachableGoalError, match="20 m away|lengthen the horizon"):
        ciplan.plan((20.0, 0.0, 0.0), horizon=1.0)
    out = tmp_path / "plan.npz"
    result = subprocess.run([sys.executable, "-m", "ciplan.cli", "plan", "--goal", "20", "0",
                             "--horizon", "1", "--out", str(out)], capture_output=True, text=True)
    assert result.returncode == 2
    assert "lengthen the horizon" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_turn_in_place_gives_a_verified_plan():
    plan = ciplan.plan((0.0, 0.0, np.pi / 2), robot="anymal_c", horizon=2.0)
    _strict_checks_pass(plan)
    assert (plan.settings["start"], plan.settings["attempt"]) == ("discovery", 0)
    assert abs(plan.base_euler_zyx[-1, 0] - np.pi / 2) <= 0.05
