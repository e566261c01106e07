"""The independent verifier on hand-made plans: the standing plan passes, and each broken
variant fails with the check that names its defect (and, where the defect was built to be
the only one, with no other check failing)."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ciplan.errors import InputError, PlanFileError
from ciplan.plan import load_plan
from ciplan.robots import FOOT_NAMES
from ciplan.terrain import Box, Terrain
from ciplan.testing import standing_plan
from ciplan.verify import (
    CheckResult,
    Tolerances,
    VerificationReport,
    complementarity_products,
    gait_ascii,
    gait_statistics,
    verify,
)

LH, RH, LF, RF = range(4)
CIPLAN = [sys.executable, "-m", "ciplan.cli"]


@pytest.fixture(scope="module")
def standing():
    return standing_plan("anymal_c", horizon=1.0, dt=0.02)


def variant(plan):
    return copy.deepcopy(plan)


def failed_names(report: VerificationReport) -> set[str]:
    return {check.name for check in report.failed()}


def check(report: VerificationReport, name: str) -> CheckResult:
    return next(c for c in report.checks if c.name == name)


def set_foot_path(plan, foot: int, path: np.ndarray):
    """Give one foot the positions ``path`` (N+1, 3) with velocities and accelerations that
    make the plan's forward-Euler dynamics hold exactly (velocity 0 at the last sample)."""
    dt = plan.dt[:, None]
    velocity = np.zeros_like(path)
    velocity[:-1] = np.diff(path, axis=0) / dt
    plan.foot_position[:, foot] = path
    plan.foot_velocity[:, foot] = velocity
    plan.foot_acceleration[:, foot] = np.diff(velocity, axis=0) / dt
    return plan


def reintegrate(plan):
    """Recompute all states from the initial state and the inputs with forward Euler, so that
    the dynamics hold exactly whatever was changed in the inputs (uses only the model)."""
    from ciplan.model.srb import SRBModel, unpack_state
    from ciplan.robots import robot_from_dict

    model = SRBModel(robot_from_dict(plan.robot))
    x, u = plan.states(), plan.inputs()
    for k in range(plan.n_intervals):
        x[k + 1] = np.asarray(model.f_dt(x[k], u[k], plan.dt[k])).ravel()
    for name, value in unpack_state(x).items():
        setattr(plan, name, value.copy())
    return plan


# --- the reference plan --------------------------------------------------------------------

def test_standing_plan_passes(standing):
    report = verify(standing)
    assert report.passed, report.summary_line()
    assert report.failed() == []
    assert {c.name for c in report.checks} >= {
        "dynamics", "contact_gap", "contact_slip", "friction_cone", "unilateral_force",
        "normal_force_limit", "penetration", "foot_velocity_limit", "kinematic_box",
        "goal_position", "goal_yaw", "modes_binary"}
    assert report.summary_line().startswith("PASS")
    assert check(report, "dynamics").value < 1e-12
    assert report.info["rk4_defect_max"] < 1e-12
    assert report.gait["from_forces"]["fewest_feet_in_contact"] == 4
    assert report.gait["modes_disagree_steps"] == 0


def test_standing_plan_passes_after_save_and_load(standing, tmp_path):
    loaded = load_plan(standing.save(tmp_path / "standing.npz"))
    assert verify(loaded).passed


def test_standing_plan_elsewhere_and_turned():
    assert verify(standing_plan(horizon=0.5, dt=0.01, position_xy=(2.0, -1.0), yaw=1.2)).passed


# --- broken variants -----------------------------------------------------------------------

def test_force_on_a_foot_in_the_air(standing):
    plan = variant(standing)
    plan.foot_position[:, LF, 2] += 0.05
    report = verify(plan)
    assert failed_names(report) == {"contact_gap", "initial_state"}  # it starts in the air
    assert check(report, "initial_state").where == "LF, k=0, t=0.00 s, foot_position z"
    worst = check(report, "contact_gap")
    assert worst.value == pytest.approx(0.05)
    assert worst.where.startswith("LF")
    products = complementarity_products(plan)
    assert products["force_gap"].shape == (plan.n_intervals, 4)
    assert products["force_gap"][:, LF].min() > 0.05 * 100
    assert report.info["max_force_gap"] == pytest.approx(products["force_gap"].max())


def test_contact_gap_names_foot_and_step(standing):
    """A 2 mm bump of the loaded RF foot at sample 18 (dynamics kept consistent) is reported
    at interval k = 17: the force of interval 17 meets the gap at its end."""
    plan = variant(standing)
    path = plan.foot_position[:, RF].copy()
    path[18, 2] += 0.002
    report = verify(set_foot_path(plan, RF, path))
    assert failed_names(report) == {"contact_gap"}
    assert check(report, "contact_gap").where == "RF, k=17, t=0.34 s"
    assert check(report, "contact_gap").value == pytest.approx(0.002)


def test_loaded_foot_that_slides(standing):
    plan = variant(standing)
    t = plan.t
    path = plan.foot_position[:, LF].copy()
    path[:, 0] += 0.01 * (np.clip(t, t[10], t[30]) - t[10])  # 1 cm/s along x for 0.4 s
    # the moving lever arm of the loaded foot tilts the base a little: re-integrate
    report = verify(reintegrate(set_foot_path(plan, LF, path)))
    assert failed_names(report) == {"contact_slip"}
    worst = check(report, "contact_slip")
    assert worst.value == pytest.approx(0.01)
    assert worst.where.startswith("LF, k=")
    assert report.info["max_force_slip"] > 0.5


def test_foot_below_ground(standing):
    plan = variant(standing)
    plan.foot_position[:, RH, 2] -= 0.005
    report = verify(plan)
    assert failed_names(report) == {"penetration", "foot_path_penetration", "initial_state"}
    assert check(report, "penetration").value == pytest.approx(0.005)
    assert check(report, "penetration").where.startswith("RH")


def test_broken_dynamics_step(standing):
    plan = variant(standing)
    plan.base_position[23, 2] += 1e-3
    report = verify(plan)
    assert failed_names(report) == {"dynamics"}
    worst = check(report, "dynamics")
    assert worst.value == pytest.approx(1e-3)
    assert worst.where == "k=22, t=0.44 s, base_position z"


def test_broken_foot_dynamics_names_the_foot(standing):
    plan = variant(standing)
    plan.foot_velocity[31, RH, 1] += 0.01
    report = verify(plan)
    assert failed_names(report) >= {"dynamics"}
    assert check(report, "dynamics").where == "RH, k=30, t=0.60 s, foot_velocity y"


def test_small_dynamics_defect_within_tolerance(standing):
    plan = variant(standing)
    plan.base_linear_velocity[23, 0] += 1e-7
    assert verify(plan).passed


def test_friction_violation(standing):
    """Opposite tangential forces on the two left feet (no net force or moment), each 10 %
    beyond the friction cone."""
    plan = variant(standing)
    push = 1.1 * plan.robot["mu"] * plan.foot_force[:, LF, 2]
    plan.foot_force[:, LF, 0] += push
    plan.foot_force[:, LH, 0] -= push
    report = verify(plan)
    assert failed_names(report) == {"friction_cone"}
    worst = check(report, "friction_cone")
    assert worst.value == pytest.approx(0.1 * plan.robot["mu"] * plan.foot_force[0, LF, 2])
    assert worst.where.split(",")[0] in ("LH", "LF")


def _diagonal_push(plan, magnitude):
    """Opposite diagonal tangential forces of ``magnitude`` × μ f_N on LF and LH."""
    push = magnitude * plan.robot["mu"] * plan.foot_force[:, LF, 2] / np.sqrt(2)
    for foot, sign in ((LF, 1.0), (LH, -1.0)):
        plan.foot_force[:, foot, 0] += sign * push
        plan.foot_force[:, foot, 1] += sign * push


def test_friction_is_judged_on_the_round_cone(standing):
    """A diagonal force just inside Coulomb's cone passes; one on a corner of the paper's
    pyramid |f_x|, |f_y| ≤ μ f_z (‖f_t‖ = √2 μ f_z) is 41 % beyond it and fails."""
    plan = variant(standing)
    _diagonal_push(plan, 0.999)
    # the y pushes on LF and LH add a roll moment: only ask that friction itself passes
    assert check(verify(plan), "friction_cone").passed
    corner = variant(standing)
    _diagonal_push(corner, 0.999 * np.sqrt(2))
    worst = check(verify(corner), "friction_cone")
    assert not worst.passed
    expected = (0.999 * np.sqrt(2) - 1) * corner.robot["mu"] * corner.foot_force[0, LF, 2]
    assert worst.value == pytest.approx(expected)


def test_goal_miss(standing):
    plan = variant(standing)
    plan.goal = dict(plan.goal, x=0.2)
    report = verify(plan)
    assert failed_names(report) == {"goal_position"}
    assert check(report, "goal_position").value == pytest.approx(0.2)
    assert check(report, "goal_position").where == f"k={plan.n_intervals}, t=1.00 s"


def test_goal_yaw_miss_and_yaw_not_commanded(standing):
    plan = variant(standing)
    plan.goal = dict(plan.goal, yaw=0.3)
    assert failed_names(verify(plan)) == {"goal_yaw"}
    plan.goal = dict(plan.goal, yaw=None)
    report = verify(plan)
    assert report.passed and "goal_yaw" not in {c.name for c in report.checks}
    assert report.info["goal_yaw"] == "not commanded"


def test_goal_default_tolerances(standing):
    plan = variant(standing)
    plan.goal = {"x": 0.04, "y": 0.0, "yaw": 0.04, "horizon": 1.0}  # no tolerance fields
    report = verify(plan)
    assert report.passed
    assert check(report, "goal_position").tolerance == pytest.approx(0.05 + 1e-6)
    assert check(report, "goal_yaw").tolerance == pytest.approx(0.05 + 1e-6)
    plan.goal = {"x": 0.06, "y": 0.0, "yaw": 0.06}
    assert failed_names(verify(plan)) == {"goal_position", "goal_yaw"}
    plan.goal = {"x": 0.05 + 2e-6, "y": 0.0, "yaw": 0.05 + 2e-6}  # just past the margin
    assert failed_names(verify(plan)) == {"goal_position", "goal_yaw"}


def test_goal_yaw_wraps_around():
    plan = standing_plan(yaw=np.pi - 0.01)
    plan.goal = dict(plan.goal, yaw=-np.pi + 0.01)
    report = verify(plan)
    assert report.passed
    assert check(report, "goal_yaw").value == pytest.approx(0.02)


def test_modes_not_binary_and_disagreeing_with_forces(standing):
    plan = variant(standing)
    plan.contact[5, RF] = 0.4
    plan.contact[30:40, LH] = 0.0
    report = verify(plan)
    assert failed_names(report) == {"modes_binary", "shortest_swing"}  # 0.4: a one-step swing
    assert check(report, "modes_binary").where == "RF, k=5, t=0.10 s"
    assert check(report, "shortest_swing").where == "RF, k=5, t=0.10 s, swing of 0.020 s"
    assert check(report, "modes_binary").value == pytest.approx(0.4)
    assert report.gait["modes_disagree_steps"] == 11
    assert report.gait["from_modes"]["feet"]["LH"]["switches"] == 2
    assert "diagram_from_modes" in report.gait


def test_kinematic_box(standing):
    """Raise the base so that the feet end up 5 cm below the lowest corner of their boxes."""
    plan = variant(standing)
    box_bottom = max(foot["box_min"][2] for foot in plan.robot["feet"].values())  # base frame
    below_com = plan.base_position[0, 2] - plan.foot_position[0, :, 2].min()
    plan.base_position[:, 2] += -box_bottom - below_com + 0.05
    report = verify(plan)
    assert failed_names(report) == {"kinematic_box", "initial_state"}  # base not at its height
    assert check(report, "kinematic_box").value == pytest.approx(0.05)


def test_normal_force_limit_from_the_plans_robot(standing):
    plan = variant(standing)
    plan.robot = dict(plan.robot, max_normal_force=100.0)
    report = verify(plan)
    assert failed_names(report) == {"normal_force_limit"}
    assert check(report, "normal_force_limit").tolerance == pytest.approx(100.0 + 1e-6)


def test_foot_velocity_limit(standing):
    plan = variant(standing)
    path = plan.foot_position[:, LF].copy()
    path[20:, 2] += 0.06 * np.minimum(plan.t[20:] - plan.t[20], 0.5)  # lifts at 6 cm/s
    plan.foot_force[:, LF] = 0.0  # an unloaded foot may move ...
    plan.robot = dict(plan.robot, max_foot_vertical_velocity=0.05)  # ... but not faster than this
    report = verify(set_foot_path(plan, LF, path))
    assert "foot_velocity_limit" in failed_names(report)
    assert check(report, "foot_velocity_limit").where.startswith("LF, k=")
    assert check(report, "foot_velocity_limit").where.endswith("axis z")
    assert check(report, "foot_velocity_limit").value == pytest.approx(0.01, abs=1e-6)
    # the same lift is within the (larger) horizontal limit: only the vertical one binds
    plan.robot = dict(plan.robot, max_foot_vertical_velocity=0.07, max_foot_velocity=0.01)
    assert "foot_velocity_limit" not in failed_names(verify(set_foot_path(plan, LF, path)))
    assert {"contact_gap", "contact_slip", "penetration"}.isdisjoint(failed_names(report))


def test_pulling_force(standing):
    plan = variant(standing)
    plan.foot_force[:, RF, 2] = -5.0
    report = verify(plan)
    assert "unilateral_force" in failed_names(report)
    assert check(report, "unilateral_force").value == pytest.approx(5.0)
    assert check(report, "unilateral_force").where.startswith("RF")


def test_rk4_defect_is_informative_only():
    """A spinning free body integrated with forward Euler: the plan's own dynamics hold, the
    RK4 figure shows the discretization error, and it does not fail the plan."""
    from ciplan.model.srb import SRBModel

    plan = standing_plan()
    model = SRBModel(load_robot_of(plan))
    plan.foot_force[:] = 0.0
    plan.base_angular_velocity[0] = [0.0, 0.0, 2.0]
    x = plan.states()
    u = plan.inputs()
    for k in range(plan.n_intervals):
        x[k + 1] = np.asarray(model.f_dt(x[k], u[k], plan.dt[k])).ravel()
    from ciplan.plan import plan_from_trajectories

    flying = plan_from_trajectories(plan.t, x, u, plan.contact, robot=plan.robot, goal={})
    report = verify(flying)
    assert check(report, "dynamics").passed
    assert report.info["rk4_defect_max"] > 1e-5
    assert report.info["rk4_rollout_final_base_position_drift_m"] > 1e-3
    assert "rk4_defect" not in {c.name for c in report.checks}
    assert report.info["goal_position"] == "not commanded"


def load_robot_of(plan):
    from ciplan.robots import robot_from_dict

    return robot_from_dict(plan.robot)


def test_unknown_integrator_is_refused(standing):
    plan = variant(standing)
    plan.integrator = "midpoint"
    with pytest.raises(PlanFileError, match="integrator"):
        verify(plan)


# --- complementarity products, gait ---------------------------------------------------------

def test_complementarity_products_from_plan_and_from_arrays(standing):
    plan = variant(standing)
    plan.foot_position[:, LF, 2] += 0.01
    from_plan = complementarity_products(plan)
    arrays = {name: getattr(plan, name)
              for name in ("foot_position", "foot_velocity", "foot_force")}
    from_arrays = complementarity_products(arrays, plan.robot, plan.terrain)
    for key in ("normal_force", "gap", "tangential_speed", "force_gap", "force_slip", "loaded"):
        assert from_arrays[key].shape == (plan.n_intervals, 4)
        np.testing.assert_array_equal(from_arrays[key], from_plan[key])
    np.testing.assert_allclose(from_plan["gap"][:, LF], 0.01)
    with pytest.raises(InputError):
        complementarity_products(arrays)  # a mapping needs the robot


def test_complementarity_products_of_discovery_arrays(standing, tmp_path):
    plan = variant(standing)
    discovery = {name: getattr(plan, name).copy() for name in
                 ("foot_position", "foot_velocity", "foot_force", "contact")}
    discovery["foot_position"][:, RH, 2] += 0.02  # the soft stage leaves a gap under load
    plan.discovery = discovery
    loaded = load_plan(plan.save(tmp_path / "with_discovery.npz"))
    products = complementarity_products(loaded.discovery, loaded.robot, loaded.terrain)
    assert products["force_gap"][:, RH].min() == pytest.approx(0.02 * plan.foot_force[0, RH, 2])
    assert verify(loaded).passed  # the discovery arrays are not judged


def test_gait_statistics_of_a_trot():
    dt, n = 0.05, 40
    t = dt * np.arange(n + 1)
    contact = np.ones((n, 4), dtype=bool)
    # diagonal pairs swing alternately for 0.2 s after 0.2 s of full stance
    for start in range(4, 36, 8):
        contact[start:start + 4, [LH, RF]] = False
        contact[start + 4:start + 8, [RH, LF]] = False
    contact[36:, :] = True
    stats = gait_statistics(contact, t)
    lh = stats["feet"]["LH"]
    assert lh["switches"] == 8
    assert lh["shortest_swing_s"] == pytest.approx(0.2)
    assert lh["shortest_stance_s"] == pytest.approx(0.2)
    assert lh["duty_factor"] == pytest.approx(1 - 16 * dt / 2.0)
    assert lh["first_phase"] == "stance" and lh["last_phase"] == "stance"
    assert stats["fewest_feet_in_contact"] == 2


def test_gait_statistics_ignore_phases_at_the_horizon_ends():
    t = np.linspace(0, 1, 11)
    contact = np.ones((10, 4), dtype=bool)
    contact[:2, LF] = False    # 0.2 s swing at the start: cut off by the horizon
    contact[5:6, LF] = False   # 0.1 s interior swing
    contact[9:, LF] = False    # 0.1 s swing at the end
    stats = gait_statistics(contact, t)["feet"]["LF"]
    assert stats["shortest_swing_s"] == pytest.approx(0.1)
    assert stats["shortest_stance_s"] == pytest.approx(0.3)
    assert stats["switches"] == 4
    assert stats["first_phase"] == "swing" and stats["last_phase"] == "swing"
    assert gait_statistics(contact, t)["feet"]["LH"]["shortest_swing_s"] is None


def test_gait_ascii_rows_and_width():
    n = 200
    t = np.linspace(0, 2, n + 1)
    contact = np.ones((n, 4), dtype=bool)
    contact[50:100, LF] = False
    text = gait_ascii(contact, t)
    lines = text.splitlines()
    assert [line[:2] for line in lines[:4]] == list(FOOT_NAMES)
    for line in lines[:4]:
        cells = line[4:]
        assert len(cells) <= 80 and set(cells) <= {"█", "·"}
    assert lines[2][4:].count("·") == 20  # a quarter of 80 columns
    assert lines[0][4:] == "█" * 80
    assert "0.00 s" in lines[4] and "2.00 s" in lines[4]
    short = gait_ascii(contact[:10], t[:11])
    assert len(short.splitlines()[0]) == 4 + 10


def test_tolerances_are_frozen_and_validated():
    tolerances = Tolerances()
    assert tolerances.dynamics_defect == 1e-6 and tolerances.contact_gap == 1e-3
    with pytest.raises(Exception):
        tolerances.dynamics_defect = 1.0
    with pytest.raises(InputError):
        Tolerances(contact_gap=-1.0)
    with pytest.raises(InputError):
        Tolerances(rk4_substeps=0)


def raise_foot(plan, foot: int, dz: float, ramp: int = 10):
    """Lift a foot by dz (m), rising from sample 1 over ``ramp`` samples (dynamics kept; it
    starts at rest where it stood, so the initial state stays the standing one)."""
    path = plan.foot_position[:, foot].copy()
    path[:, 2] += dz * np.clip((np.arange(len(path)) - 1) / ramp, 0.0, 1.0)
    return set_foot_path(plan, foot, path)


def test_looser_tolerance_accepts_a_defect(standing):
    plan = raise_foot(variant(standing), LF, 0.0005)
    assert verify(plan).passed  # 0.5 mm gap under load is within 1 mm
    plan = raise_foot(variant(standing), LF, 0.0015)
    assert failed_names(verify(plan)) == {"contact_gap"}
    assert verify(plan, Tolerances(contact_gap=2e-3)).passed


def test_report_to_dict_is_json(standing):
    plan = variant(standing)
    plan.goal = dict(plan.goal, x=1.0)
    report = verify(plan)
    data = json.loads(json.dumps(report.to_dict()))
    assert data["passed"] is False
    assert data["summary"].startswith("FAIL: 1 of")
    assert [c["name"] for c in data["checks"] if not c["passed"]] == ["goal_position"]
    assert "diagram" in data["gait"]


def test_report_table_renders(standing):
    from rich.console import Console

    console = Console(record=True, width=120)
    console.print(verify(standing).table())
    text = console.export_text()
    assert "dynamics" in text and "modes_binary" in text and "pass" in text


# --- command line --------------------------------------------------------------------------

def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(CIPLAN + list(args), capture_output=True, text=True, timeout=120)


def test_cli_verify_exit_codes(standing, tmp_path):
    good = standing.save(tmp_path / "good.npz")
    bad_plan = variant(standing)
    bad_plan.foot_position[:, RH, 2] -= 0.005
    bad = bad_plan.save(tmp_path / "bad.npz")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(Path(good).read_bytes()[:200])

    result = run_cli("verify", str(good))
    assert result.returncode == 0, result.stderr
    assert "PASS" in result.stdout

    result = run_cli("verify", str(bad))
    assert result.returncode == 1, result.stderr
    assert "penetration" in result.stdout and "FAIL" in result.stdout

    for path in (tmp_path / "missing.npz", corrupt):
        result = run_cli("verify", str(path))
        assert result.returncode == 2
        assert result.stderr.strip().count("\n") == 0 and "error" in result.stderr


def test_cli_verify_json(standing, tmp_path):
    bad_plan = variant(standing)
    bad_plan.base_position[10, 2] += 0.01
    path = bad_plan.save(tmp_path / "bad.npz")
    result = run_cli("verify", str(path), "--json")
    assert result.returncode == 1
    data = json.loads(result.stdout)
    assert data["passed"] is False
    failed = [c for c in data["checks"] if not c["passed"]]
    assert [c["name"] for c in failed] == ["dynamics"]
    assert failed[0]["where"] == "k=9, t=0.18 s, base_position z"

    result = run_cli("verify", str(standing.save(tmp_path / "good.npz")), "--json")
    assert result.returncode == 0 and json.loads(result.stdout)["passed"] is True


def test_example_script_writes_a_passing_plan(tmp_path):
    script = Path(__file__).parents[1] / "examples" / "make_standing_plan.py"
    out = tmp_path / "standing.npz"
    subprocess.run([sys.executable, str(script), str(out)], check=True, capture_output=True,
                   timeout=120)
    assert verify(load_plan(out)).passed


def test_complementarity_products_on_a_sloped_terrain():
    """A plane rising along x with slope 1 (a ramp primitive): the contact frame is tilted."""
    from ciplan.terrain import Ramp

    ramp = Terrain((Ramp(x=(-10.0, 10.0), height=(-10.0, 10.0)),), "ramp")

    n = 3
    positions = np.zeros((n + 1, 4, 3))
    positions[..., 0] = 1.0
    positions[..., 2] = 1.05                      # 5 cm above the ramp (vertical gap)
    velocities = np.zeros((n + 1, 4, 3))
    velocities[..., 0] = 1.0                      # along the normal's tangent t1 and ...
    velocities[..., 2] = 1.0                      # ... up the ramp: |v_T| = √2
    forces = np.zeros((n, 4, 3))
    forces[..., 2] = 10.0 * np.sqrt(2.0)          # normal component 10 N
    products = complementarity_products(
        {"foot_position": positions, "foot_velocity": velocities, "foot_force": forces},
        "anymal_c", ramp)
    np.testing.assert_allclose(products["gap"], 0.05)
    np.testing.assert_allclose(products["normal_force"], 10.0)
    np.testing.assert_allclose(products["tangential_speed"], np.sqrt(2.0))
    np.testing.assert_allclose(products["force_gap"], 0.5)


# --- start, horizon, mode constraints (33), foot paths between samples ----------------------

def test_initial_state_must_be_standing(standing):
    plan = variant(standing)
    plan.base_linear_velocity[0, 0] = 0.3  # starts moving (the dynamics break too)
    report = verify(plan)
    assert "initial_state" in failed_names(report)
    assert check(report, "initial_state").where == "k=0, t=0.00 s, base_linear_velocity x"
    assert check(report, "initial_state").value == pytest.approx(0.3)


def test_horizon_of_the_goal(standing):
    plan = variant(standing)
    plan.goal = dict(plan.goal, horizon=1.2)
    report = verify(plan)
    assert failed_names(report) == {"horizon"}
    assert check(report, "horizon").value == pytest.approx(0.2)
    plan.goal.pop("horizon")
    assert verify(plan).passed and verify(plan).info["horizon"] == "not commanded"


def test_mode_constraints_of_the_plan(standing):
    """Stance at the ends, fewest feet down (the plan's setting), shortest swing and stance."""
    plan = variant(standing)
    plan.contact[-1, LH] = 0.0
    assert failed_names(verify(plan)) == {"stance_at_ends"}
    assert check(verify(plan), "stance_at_ends").where == "LH, k=49, t=0.98 s"
    plan = variant(standing)
    plan.contact[10:25, RF] = 0.0  # a 0.3 s swing of an (unloaded-in-modes) foot
    assert verify(plan).passed  # two feet down by default, and the swing is long enough
    plan.settings = {"refinement": {"min_feet_in_contact": 4}}
    report = verify(plan)
    assert failed_names(report) == {"fewest_feet_in_contact"}
    assert check(report, "fewest_feet_in_contact").where == ("k=10, t=0.20 s, 3 feet down, "
                                                              "4 required")
    plan = variant(standing)
    plan.contact[10:25, RF] = 0.0
    plan.contact[14:16, RF] = 1.0  # the swing split by a 0.04 s stance into 0.08 + 0.18 s
    report = verify(plan)
    assert failed_names(report) == {"shortest_swing", "shortest_stance"}
    assert check(report, "shortest_swing").value == pytest.approx(
        plan.robot["min_swing_duration"] - 0.08)
    assert check(report, "shortest_stance").where == "RF, k=14, t=0.28 s, stance of 0.040 s"


def test_foot_path_through_a_step_is_found():
    """A foot that steps up onto a 0.1 m step: every sample is above the terrain, but the
    straight path between two of them cuts through the step's edge (the plan's own states
    are piecewise linear), unless the foot is lifted high enough first."""
    plan = standing_plan("anymal_c", horizon=1.0, dt=0.1)
    x_lf = plan.foot_position[0, LF, 0]
    step = Box(x=(x_lf + 0.02, math.inf), height=0.1, edge=0.0)  # a sharp 0.1 m step
    plan.terrain = Terrain((step,), "step").describe()
    path = plan.foot_position[:, LF].copy()
    path[3, 2] = 0.03                     # up 3 cm, still in front of the edge
    path[4:, 0] = x_lf + 0.1              # then over the edge, 3 cm above the step ...
    path[4, 2], path[5:, 2] = 0.13, 0.1   # ... and down onto it
    plan.foot_force[:, LF] = 0.0
    report = verify(set_foot_path(plan, LF, path))
    assert "penetration" not in failed_names(report)  # every sample is above the terrain
    worst = check(report, "foot_path_penetration")
    assert not worst.passed
    assert worst.value == pytest.approx(0.1 - (0.03 + 0.1 * 5 / 21))  # first point past the edge
    assert worst.where == "LF, k=3, t=0.30 s, 0.24 of the way to k=4"
    path[3, 2] = 0.15                     # lifted above the step first: the path clears it
    assert check(verify(set_foot_path(plan, LF, path)), "foot_path_penetration").passed


def test_report_round_trips_through_its_dict(standing):
    plan = variant(standing)
    plan.base_position[23, 2] += 1e-3
    report = verify(plan)
    again = VerificationReport.from_dict(json.loads(json.dumps(report.to_dict())))
    assert again.passed is False and again.summary_line() == report.summary_line()
    assert [c.where for c in again.checks] == [c.where for c in report.checks]
