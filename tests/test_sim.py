"""MuJoCo tracking of plans on the full robots (the ``sim`` extra)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ciplan.errors import InputError
from ciplan.sim import SimSettings

pytestmark = pytest.mark.sim

try:  # MuJoCo with rendering disabled if the system has no usable OpenGL library
    from ciplan.sim._gl import import_mujoco

    mujoco = import_mujoco()
except ImportError:
    pytest.skip("the sim extra (mujoco) is not installed", allow_module_level=True)
pin = pytest.importorskip("pinocchio")
pytest.importorskip("qpsolvers")

from ciplan.sim import simulate  # noqa: E402
from ciplan.sim.model import load_models, locate_description, merge_fixed_inertials  # noqa: E402
from ciplan.testing import standing_plan  # noqa: E402

try:
    locate_description("anymal_c")
except InputError:  # pragma: no cover - the extra is installed without its data
    pytest.skip("example-robot-data's ANYmal C URDF is not installed", allow_module_level=True)

from sim_plans import sway_plan, trot_plan  # noqa: E402

STANDING_DRIFT_TOLERANCE = 0.005
"""Largest CoM drift (m) allowed while standing for 2 s."""
PIPELINE_END_DISTANCE = 0.05
"""Largest distance (m) between the simulated robot's final CoM (xy) and the plan's final CoM
when it tracks a plan of the pipeline. The plan itself may end anywhere in the goal's box
(±5 cm); the report's own goal check allows the goal's tolerance + 0.05 m."""


@pytest.fixture(scope="module")
def models():
    return load_models("anymal_c", mu=0.7, physics_dt=SimSettings().physics_dt)


def _mujoco_at(models, joints):
    """MjData with the base at the origin (identity) and the given joint angles."""
    data = mujoco.MjData(models.mj_model)
    data.qpos[:3] = 0.0
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[models.mj_qpos_index] = joints
    mujoco.mj_forward(models.mj_model, data)
    return data


def _pinocchio_at(models, joints):
    model = models.pin_model
    q = pin.neutral(model)
    q[models.pin_q_index] = joints
    data = model.createData()
    return q, data


def test_total_mass_matches_the_urdf(models):
    expected = pin.computeTotalMass(models.pin_model)
    assert expected == pytest.approx(52.13485, abs=1e-4)  # the URDF's link masses
    assert models.mass == pytest.approx(expected, rel=1e-9)


def test_composite_inertia_and_com_match_the_urdf(models):
    joints = models.standing_q + np.linspace(-0.2, 0.2, 12)  # a non-symmetric posture
    data = _mujoco_at(models, joints)
    m = models.mj_model
    masses = m.body_mass
    com = (masses[:, None] * data.xipos).sum(axis=0) / masses.sum()
    inertia = np.zeros((3, 3))
    for b in range(1, m.nbody):
        rot = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - com
        inertia += rot @ np.diag(m.body_inertia[b]) @ rot.T
        inertia += masses[b] * (r @ r * np.eye(3) - np.outer(r, r))

    q, pdata = _pinocchio_at(models, joints)
    pin.ccrba(models.pin_model, pdata, q, np.zeros(models.pin_model.nv))
    expected_com = pin.centerOfMass(models.pin_model, pdata, q)
    np.testing.assert_allclose(com, expected_com, atol=1e-9)
    np.testing.assert_allclose(inertia, pdata.Ig.inertia, atol=1e-8)


def test_merging_keeps_every_link_mass():
    import xml.etree.ElementTree as ET

    urdf, _ = locate_description("anymal_c")
    root = ET.parse(urdf).getroot()
    total = sum(float(link.find("inertial/mass").get("value"))
                for link in root.findall("link") if link.find("inertial") is not None)
    merged = merge_fixed_inertials(root)
    assert sum(m for m, _, _ in merged.values()) == pytest.approx(total, rel=1e-12)
    # one inertial per moving body (base + 12 joint bodies that carry mass), all valid
    assert len(merged) == 13
    for _, _, tensor in merged.values():
        eig = np.linalg.eigvalsh(tensor)
        assert eig.min() > 0 and eig[0] + eig[1] >= eig[2] - 1e-12


def _assert_feet_agree(models, joints):
    """MuJoCo's foot sites equal pinocchio's foot frames (plus the sphere offsets) at ``joints``."""
    data = _mujoco_at(models, joints)
    q, pdata = _pinocchio_at(models, joints)
    pin.framesForwardKinematics(models.pin_model, pdata, q)
    for i, frame in enumerate(models.foot_frame_ids):
        placement = pdata.oMf[frame]
        expected = placement.translation + placement.rotation @ models.foot_offsets[i]
        np.testing.assert_allclose(data.site_xpos[models.foot_site_ids[i]], expected, atol=1e-9)


def test_feet_joints_and_limits_agree_between_models(models):
    _assert_feet_agree(models, models.standing_q + 0.1)
    np.testing.assert_allclose(models.effort_limit, 80.0)
    ranges = models.mj_model.actuator_ctrlrange[models.mj_actuator_index]
    np.testing.assert_allclose(ranges[:, 1], models.effort_limit)
    joint_ranges = models.mj_model.jnt_range[1:]
    assert np.all(joint_ranges[:, 0] < joint_ranges[:, 1])
    assert models.mj_model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE


@pytest.mark.parametrize("robot", ["anymal_b", "hyq", "go1"])
def test_every_shipped_robot_has_a_mujoco_model_that_stands(robot):
    models = load_models(robot, mu=0.7, physics_dt=SimSettings().physics_dt)
    assert models.mass == pytest.approx(pin.computeTotalMass(models.pin_model), rel=1e-9)
    _assert_feet_agree(models, models.standing_q + 0.1)
    plan = standing_plan(robot, horizon=1.0, dt=0.02)
    report = simulate(plan, settings=SimSettings(settle_time=0.5))  # the plan's robot
    assert report.robot == robot
    assert report.success, report.failed_checks
    drift = np.linalg.norm(report.final_base_position - plan.base_position[-1])
    assert drift < STANDING_DRIFT_TOLERANCE


def test_standing_plan_holds_the_robot_for_two_seconds():
    plan = standing_plan("anymal_c", horizon=1.5, dt=0.02)
    report = simulate(plan, settings=SimSettings(settle_time=0.5))
    assert report.success, report.failed_checks
    assert report.simulated_time == pytest.approx(2.0, abs=1e-6)
    drift = np.linalg.norm(report.final_base_position - plan.base_position[-1])
    assert drift < STANDING_DRIFT_TOLERANCE
    assert report.max_position_error < STANDING_DRIFT_TOLERANCE
    assert report.saturation_time == 0.0
    assert report.peak_torque_ratio < 0.5
    assert report.non_foot_contacts == []


def test_plan_without_forces_or_stance_fails():
    plan = standing_plan("anymal_c", horizon=1.0, dt=0.02)
    plan.foot_force = np.zeros_like(plan.foot_force)
    plan.contact = np.zeros_like(plan.contact)
    report = simulate(plan, settings=SimSettings(settle_time=0.0))
    assert not report.success
    assert report.terminated_early
    assert "no fall: CoM height" in report.failed_checks or report.non_foot_contacts


def test_plan_that_teleports_the_base_fails():
    plan = standing_plan("anymal_c", horizon=0.6, dt=0.02)
    plan.base_position[1:, 0] += 0.3  # 0.3 m ahead after one interval
    plan.foot_position[1:, :, 0] += 0.3
    plan.goal = dict(plan.goal, x=0.3)
    report = simulate(plan, settings=SimSettings(settle_time=0.2))
    assert not report.success
    assert report.max_position_error > 0.15


def test_slow_sway_tracks():
    plan = sway_plan(horizon=2.0, amplitude=(0.02, 0.03, 0.015), period=2.0)
    report = simulate(plan, settings=SimSettings(settle_time=0.2))
    assert report.success, report.failed_checks
    assert report.position_rmse < 0.01
    assert report.max_yaw_error < 0.02
    assert np.max(report.foot_slip) < 0.01


def test_report_serializes_and_renders_as_a_table():
    from rich.console import Console

    plan = standing_plan("anymal_c", horizon=0.2, dt=0.02)
    report = simulate(plan, settings=SimSettings(settle_time=0.0))
    data = json.loads(json.dumps(report.to_dict()))
    assert data["success"] is True
    for key in ("base_position_rmse_m", "yaw_rmse_rad", "foot_slip_m", "peak_torque_Nm",
                "effort_limit_Nm", "saturation_time_s", "final_base_position_m", "goal",
                "goal_position_error_m", "checks"):
        assert key in data
    console = Console(record=True, width=120)
    console.print(report.table())
    assert "success" in console.export_text()


def test_cli_exit_code_and_json(tmp_path):
    from typer.testing import CliRunner

    from ciplan.cli import app

    good = standing_plan("anymal_c", horizon=0.2, dt=0.02)
    bad = standing_plan("anymal_c", horizon=0.6, dt=0.02)
    bad.foot_force[:] = 0.0
    bad.contact[:] = 0.0
    good.save(tmp_path / "good.npz")
    bad.save(tmp_path / "bad.npz")
    runner = CliRunner()
    result = runner.invoke(app, ["simulate", str(tmp_path / "good.npz"), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["success"] is True
    result = runner.invoke(app, ["simulate", str(tmp_path / "bad.npz"), "--json"])
    assert result.exit_code == 1
    assert json.loads(result.output)["success"] is False


def test_video_is_written_or_rendering_is_skipped_with_a_reason(tmp_path):
    """Through the command, in a process of its own: an OpenGL context made after many
    MuJoCo models in one long test process once aborted that process (the whole suite with
    it), which a user's single ``ciplan simulate --video`` never meets."""
    import subprocess
    import sys

    plan_path = tmp_path / "stand.npz"
    standing_plan("anymal_c", horizon=0.2, dt=0.02).save(plan_path)
    settings = tmp_path / "sim.toml"
    settings.write_text("settle_time = 0.0\nvideo_width = 160\nvideo_height = 120\n")
    path = tmp_path / "stand.gif"
    result = subprocess.run([sys.executable, "-m", "ciplan.cli", "simulate", str(plan_path),
                             "--video", str(path), "--settings", str(settings), "--json"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-500:] + result.stderr[-2000:]
    report = json.loads(result.stdout)
    assert report["success"]
    if report.get("video") is None:
        assert str(report.get("rendering", "")).startswith("skipped")
        pytest.skip(f"no OpenGL here: {report['rendering']}")
    import imageio.v2 as imageio

    frames = imageio.mimread(report["video"])
    assert len(frames) >= 4 and frames[0].shape[:2] == (120, 160)
    assert np.std(frames[0]) > 1.0  # not a blank image


@pytest.mark.slow
def test_trot_tracks():
    plan = trot_plan(speed=0.2, period=0.6, cycles=3)
    report = simulate(plan)
    assert report.success, report.failed_checks
    assert report.position_rmse < 0.02
    assert report.final_base_position[0] == pytest.approx(plan.base_position[-1, 0], abs=0.05)


def test_settings_are_validated():
    with pytest.raises(InputError):
        SimSettings(control_rate=300.0)  # 1/300 s is not a whole number of 0.5 ms steps
    with pytest.raises(InputError):
        SimSettings(friction_margin=1.5)
    with pytest.raises(InputError):
        SimSettings.from_dict({"no_such_gain": 1.0})
    assert SimSettings.from_dict({"kp_com": [1, 2, 3]}).kp_com == (1, 2, 3)
    assert SimSettings().physics_steps_per_control == 4


def _pipeline_plan(tmp_path, *args):
    """`ciplan plan ARGS` in a fresh process, as a user runs it (the solver's path depends on
    the numerical libraries loaded in the process, and this one has MuJoCo and pinocchio)."""
    from ciplan.plan import load_plan

    out = tmp_path / "plan.npz"
    result = subprocess.run([sys.executable, "-m", "ciplan.cli", "plan", *args, "--out", str(out)],
                            capture_output=True, text=True, timeout=1500, check=False)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    return load_plan(out)


def _assert_tracks(report, plan):
    end_distance = float(np.hypot(*(report.final_base_position[:2] - plan.base_position[-1, :2])))
    summary = (f"failed {report.failed_checks}; goal error {report.goal_position_error}, "
               f"distance to the plan's end {end_distance:.3f} m, max CoM "
               f"error {report.max_position_error:.3f} m, tilt {report.max_tilt:.2f} rad, peak "
               f"torque {np.max(report.peak_torque):.0f} N m, saturated "
               f"{report.saturation_time:.3f} s, simulated {report.simulated_time:.2f} s")
    assert report.success, summary
    assert not report.terminated_early and report.non_foot_contacts == [], summary
    assert end_distance < PIPELINE_END_DISTANCE, summary


def test_pipeline_plan_for_the_default_goal_tracks(tmp_path):
    """The quick start's plan (1 m forward in 2 s, MD → MR) tracks on the full robot: no fall,
    only the feet touch, it reaches the goal (the report's check) and ends within
    PIPELINE_END_DISTANCE of where the plan ends."""
    plan = _pipeline_plan(tmp_path)
    assert plan.goal["x"] == pytest.approx(1.0) and plan.goal["y"] == pytest.approx(0.0)
    report = simulate(plan)
    _assert_tracks(report, plan)
    assert report.goal_yaw_error < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ("--goal", "1", "0.5"),
    ("--goal", "0", "0", "--yaw", "1.5708"),
    ("--goal", "1", "1", "--yaw", "1.5708", "--horizon", "3"),
    ("--goal", "-0.5", "0"),
    ("--goal", "0", "0.5"),
], ids=["forward-left", "turn", "diagonal-turn", "backward", "sideways"])
def test_pipeline_plans_for_other_goals_track(tmp_path, args):
    """Benchmark goals whose plans track today (docs/simulation.md lists the results)."""
    plan = _pipeline_plan(tmp_path, *args)
    _assert_tracks(simulate(plan), plan)


# --- a robot imported from a URDF alone (no SRDF): it stands in the pose of its import ----


@pytest.fixture(scope="module")
def go1_urdf_only(tmp_path_factory):
    """Go1's URDF without its SRDF, imported (standing pose by inverse kinematics) and
    written as a robot file under a name of its own."""
    from ciplan.robots.urdf_import import ERD_ROBOTS, derive_robot, erd_models_dir, write_robot

    urdf = erd_models_dir() / ERD_ROBOTS["go1"].urdf
    derivation = derive_robot(urdf, feet=ERD_ROBOTS["go1"].feet, name="go1_urdf_only")
    return write_robot(derivation, tmp_path_factory.mktemp("robots") / "go1_urdf_only.toml")


def test_urdf_only_robot_stands_in_its_imported_pose(go1_urdf_only):
    """The simulation's standing joint angles (MuJoCo start and controller reference) put the
    feet, by forward kinematics of a fresh pinocchio model, where the import put them: the
    robot file's nominal feet (contact point minus CoM) within 1 mm, on the ground
    ``standing_base_height`` below the base origin, straight below the hip flexion joints;
    every angle within its URDF limits."""
    from ciplan.robots import load_robot

    robot = load_robot(go1_urdf_only)
    assert robot.srdf == "" and robot.standing_base_height > 0
    models = load_models(go1_urdf_only, mu=0.7, physics_dt=SimSettings().physics_dt)
    urdf, _ = locate_description(robot)
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)  # base at the origin, identity orientation
    index = [model.joints[model.getJointId(name)].idx_q for name in models.joint_names]
    q[index] = models.standing_q
    lower, upper = model.lowerPositionLimit[index], model.upperPositionLimit[index]
    assert np.all(lower <= models.standing_q) and np.all(models.standing_q <= upper)
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q)
    for foot, frame_name in enumerate(robot.foot_frames):
        placement = data.oMf[model.getFrameId(frame_name)]
        contact = (placement.translation + placement.rotation @ models.foot_offsets[foot]
                   - [0.0, 0.0, models.foot_radius])
        np.testing.assert_allclose(contact - com, robot.nominal_feet[foot], atol=1e-3)
        assert contact[2] == pytest.approx(-robot.standing_base_height, abs=1e-3)
        hip_joint = model.parents[model.frames[model.getFrameId(frame_name)].parentJoint]
        np.testing.assert_allclose(contact[:2], data.oMi[hip_joint].translation[:2], atol=1e-3)
    # the MuJoCo model at these angles puts its foot sites on the same points
    mj_data = _mujoco_at(models, models.standing_q)
    for foot, frame_name in enumerate(robot.foot_frames):
        placement = data.oMf[model.getFrameId(frame_name)]
        np.testing.assert_allclose(mj_data.site_xpos[models.foot_site_ids[foot]],
                                   placement.translation
                                   + placement.rotation @ models.foot_offsets[foot], atol=1e-9)


def test_urdf_only_robot_without_a_standing_pose_is_bad_input(go1_urdf_only):
    from ciplan.robots import load_robot

    too_tall = dict(load_robot(go1_urdf_only).summary(), standing_base_height=2.0)
    with pytest.raises(InputError, match="robot 'go1_urdf_only' has no standing pose by "
                                         "inverse kinematics: .* cannot reach the ground"):
        load_models(too_tall, mu=0.7, physics_dt=SimSettings().physics_dt)


def test_urdf_only_robot_plans_verifies_and_simulates(tmp_path, capsys):
    """From the command line, as a user does it: import Go1's URDF without its SRDF, plan a
    short fixed trot with the robot file (tracked at once, --simulate), verify the plan, and
    track it in MuJoCo again (the plan's own robot, found from the plan alone)."""
    from ciplan.cli import main
    from ciplan.robots.urdf_import import ERD_ROBOTS, erd_models_dir

    def run(*argv):
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_info:
            main(list(argv))
        out, err = capsys.readouterr()
        return exit_info.value.code or 0, out, err

    robot_file, plan_file = tmp_path / "mine.toml", tmp_path / "plan.npz"
    feet = ",".join(f"{foot}={frame}" for foot, frame in ERD_ROBOTS["go1"].feet.items())
    code, _, err = run("robot", "import", str(erd_models_dir() / ERD_ROBOTS["go1"].urdf),
                       "--feet", feet, "--name", "mine", "--out", str(robot_file))
    assert code == 0, err
    code, out, err = run("plan", "--robot", str(robot_file), "--goal", "0.3", "0", "--horizon",
                         "1", "--gait", "trot", "--out", str(plan_file), "--quiet", "--simulate")
    assert code == 0, err
    assert "tracking in MuJoCo (mine): success" in out, out
    code, _, err = run("verify", str(plan_file), "--quiet")
    assert code == 0, err
    code, out, err = run("simulate", str(plan_file), "--json")
    assert code == 0, (out, err)
    report = json.loads(out)
    assert report["robot"] == "mine" and report["success"] is True, report


def test_robot_imported_with_another_srdf_state_stands_in_that_state(tmp_path):
    """``ciplan robot import --state NAME``: the simulation stands the robot in that state of
    the SRDF (the robot file's ``srdf_state``), as the planner's numbers were taken there."""
    from ciplan.robots.urdf_import import ERD_ROBOTS, derive_robot, erd_models_dir, write_robot

    known = ERD_ROBOTS["go1"]
    srdf = (erd_models_dir() / known.srdf).read_text()
    assert srdf.count('group_state name="standing"') == 1
    renamed = tmp_path / "go1.srdf"
    renamed.write_text(srdf.replace('group_state name="standing"', 'group_state name="stand"'))
    derivation = derive_robot(erd_models_dir() / known.urdf, srdf=renamed, state="stand",
                              feet=known.feet, name="go1_stand")
    path = write_robot(derivation, tmp_path / "go1_stand.toml")
    physics_dt = SimSettings().physics_dt
    models = load_models(path, mu=0.7, physics_dt=physics_dt)
    shipped = load_models("go1", mu=0.7, physics_dt=physics_dt)  # the same angles, 'standing'
    assert models.joint_names == shipped.joint_names
    np.testing.assert_allclose(models.standing_q, shipped.standing_q, atol=1e-12)


def test_a_plan_is_simulated_on_its_own_robot_entry(go1_urdf_only):
    """A robot imported under a shipped robot's name (the URDF's stem, 'go1') is simulated
    from the plan's entry, not replaced by the shipped robot of that name; --robot must name
    the plan's robot."""
    import dataclasses

    from ciplan.robots import load_robot
    from ciplan.sim.run import plan_robot

    imported = dict(load_robot(go1_urdf_only).summary(), name="go1")
    plan = dataclasses.replace(standing_plan("go1", horizon=0.2), robot=imported)
    robot = plan_robot(plan)
    assert robot.summary() == imported and robot != load_robot("go1")
    assert plan_robot(plan, "go1") == load_robot("go1")  # asked for by name: that robot
    with pytest.raises(InputError, match="the plan is for robot 'go1', not 'anymal_c'"):
        plan_robot(plan, "anymal_c")
