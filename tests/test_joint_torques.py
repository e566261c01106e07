"""The joint-torque condition of MR (``conditions.joint_torque_limit``, ``legs_reach_feet``)
against pinocchio's kinematics at random postures, and the verifier's own check of it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
pytest.importorskip("ciplan.sim")  # first: it picks MuJoCo's OpenGL backend
pytest.importorskip("mujoco")

from postures import posture

import ciplan
from ciplan.conditions import conditions
from ciplan.model.legs import legs_of
from ciplan.model.srb import LAYOUT
from ciplan.robots import load_robot
from ciplan.terrain import FlatGround, Ramp, Terrain
from ciplan.testing import standing_plan
from ciplan.verify.checks import rotation_zyx
from ciplan.verify.joint_torques import LegTorqueModel

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module", params=["anymal_c", "hyq"])
def robot_and_models(request):
    robot = load_robot(request.param)
    return robot, legs_of(robot), LegTorqueModel(robot)


def test_the_condition_is_pinocchios_static_torque_at_random_postures(robot_and_models):
    robot, legs, reference = robot_and_models
    registry = conditions(robot, FlatGround(), legs=legs, torque_margin=0.8)
    reach, torque = registry["legs_reach_feet"], registry["joint_torque_limit"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        theta = legs.standing + rng.uniform(-0.3, 0.3, 12)
        euler = rng.uniform(-0.3, 0.3, 3)
        com = rng.uniform(-1.0, 1.0, 3)
        # pinocchio's configuration with these joint angles; its feet are the plan's feet
        q, x = posture(reference, theta, com, euler)
        feet = x[LAYOUT.foot_position].reshape(4, 3)
        forces = rng.normal(0.0, 150.0, (4, 3))
        u = np.concatenate([forces.ravel(), np.zeros(12)])
        np.testing.assert_allclose(np.asarray(reach.residual(x, u, theta)).ravel(), 0.0,
                                   atol=1e-9)
        expected = reference.torques(q, forces).ravel()
        np.testing.assert_allclose(np.asarray(torque.residual(x, u, theta)).ravel(), expected,
                                   rtol=1e-9, atol=1e-9)
        # the verifier's inverse kinematics finds the same posture from the feet
        found, error = reference.posture(com, rotation_zyx(euler), feet, reference.standing,
                                         np.tile([0.0, 0.0, 1.0], (4, 1)))
        assert error.max() < 1e-9
        np.testing.assert_allclose(found[reference.q_index.ravel()], theta, atol=1e-7)
        # and so does the planner's start of the joint angles
        np.testing.assert_allclose(legs.joint_angles(x[None])[0], theta, atol=1e-7)
    assert np.all(torque.upper == 0.8 * legs.effort_limit)


def test_at_the_edge_of_reach_the_planner_keeps_the_verifiers_knee_branch(robot_and_models):
    """A hind foot stretched back to nearly the leg's full reach (knee 0.1 rad from straight,
    as the right hind leg of v_trough_5's trot climbing out): the knee bent the other way
    reaches the same foot and asks another knee torque for the same force. The verifier
    follows the legs from the standing posture; MR's joint bounds keep only that branch, and
    MR's own start of the joint angles and its torque rows agree with the verifier there."""
    robot, legs, reference = robot_and_models
    registry = conditions(robot, FlatGround(), legs=legs, torque_margin=0.8)
    reach, torque = registry["legs_reach_feet"], registry["joint_torque_limit"]
    leg, knee = 1, 5  # RH
    # the knee's bound on the side of straight (the straight knee, or a URDF limit short of it)
    straight = (legs.branch_lower[knee] if legs.standing[knee] > legs.branch_lower[knee]
                else legs.branch_upper[knee])
    side = np.sign(legs.standing[knee] - straight)
    theta = legs.standing.copy()
    theta[3 * leg + 1] += 0.5 * side  # the thigh swung back...
    theta[knee] = straight + 0.1 * side  # ...and the knee nearly straight
    q, x = posture(reference, theta, np.array([0.5, 0.0, 0.45]), np.array([0.1, -0.2, 0.1]))
    com, rotation = x[LAYOUT.base_position], rotation_zyx(x[LAYOUT.base_euler])
    feet, up = x[LAYOUT.foot_position].reshape(4, 3), np.tile([0.0, 0.0, 1.0], (4, 1))
    forces = np.zeros((4, 3))
    forces[leg] = [60.0, 20.0, 300.0]
    narrowed = (legs.branch_lower[knee], legs.branch_upper[knee]) != (
        legs.position_lower[knee], legs.position_upper[knee])
    # HyQ's URDF keeps its knees off straight already (the bound is its own limit); ANYmal C's
    # knees may turn either way, and there the other branch reaches the same foot
    assert narrowed == (robot.name == "anymal_c")
    if narrowed:
        # the other branch: the same foot with the knee past straight
        for thigh in np.linspace(-0.6, 0.6, 13):  # Newton from the mirrored knee finds it
            flipped_guess = reference.standing.copy()
            flipped_guess[reference.q_index[leg]] = theta[3 * leg:3 * leg + 3] + [0, thigh, 0]
            flipped_guess[reference.q_index[leg][2]] = straight - 0.1 * side
            flipped, flipped_error = reference.posture(com, rotation, feet, flipped_guess, up)
            flipped_theta = flipped[reference.q_index.ravel()]
            if side * (flipped_theta[knee] - straight) < 0:  # the other branch
                break
        assert flipped_error.max() < 1e-9
        assert side * (flipped_theta[knee] - straight) < 0
        assert not (legs.branch_lower[knee] <= flipped_theta[knee] <= legs.branch_upper[knee])
        assert not np.allclose(reference.torques(flipped, forces)[leg],
                               reference.torques(q, forces)[leg], atol=1.0)
    # the verifier, from the standing posture, and the planner's start both find theta
    found, error = reference.posture(com, rotation, feet, reference.standing, up)
    assert error.max() < 1e-9
    np.testing.assert_allclose(found[reference.q_index.ravel()], theta, atol=1e-7)
    start = legs.joint_angles(x[None])[0]
    np.testing.assert_allclose(start, theta, atol=1e-7)
    assert np.all(legs.branch_lower <= theta) and np.all(theta <= legs.branch_upper)
    u = np.concatenate([forces.ravel(), np.zeros(12)])
    np.testing.assert_allclose(np.asarray(reach.residual(x, u, theta)).ravel(), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(torque.residual(x, u, theta)).ravel(),
                               reference.torques(q, forces).ravel(), rtol=1e-9, atol=1e-9)


def test_on_a_steep_wall_the_foot_sphere_touches_it_at_the_foot_point(robot_and_models):
    """On a plane of slope 3 (the V trough's walls) the sphere's centre is the foot point plus
    the radius along the wall's normal, for the planner's reach rows and the verifier's
    inverse kinematics alike: then the sphere touches the wall at the foot point, where a
    centre radius·e_z above it would be 2 cm (0.03·(1 − 1/√10)) inside the wall."""
    robot, legs, reference = robot_and_models
    wall = Terrain((Ramp(x=(-5.0, 5.0), y=(-5.0, 5.0), along="y", height=(-15.0, 15.0)),),
                   "wall")
    normal = np.array([0.0, -3.0, 1.0]) / np.sqrt(10.0)
    np.testing.assert_allclose(wall.normal(0.1, 0.2), normal, atol=1e-12)
    reach = conditions(robot, wall, legs=legs)["legs_reach_feet"]
    rng = np.random.default_rng(4)
    for _ in range(3):
        theta = legs.standing + rng.uniform(-0.3, 0.3, 12)
        euler, com = rng.uniform(-0.3, 0.3, 3), rng.uniform(-1.0, 1.0, 3)
        q, x = posture(reference, theta, com, euler)
        centres = x[LAYOUT.foot_position].reshape(4, 3) + [0.0, 0.0, reference.radius[0]]
        feet = centres - reference.radius[:, None] * normal
        x[LAYOUT.foot_position] = feet.ravel()
        np.testing.assert_allclose(np.asarray(reach.residual(x, np.zeros(24), theta)).ravel(),
                                   0.0, atol=1e-9)
        found, error = reference.posture(com, rotation_zyx(euler), feet, reference.standing,
                                         np.tile(normal, (4, 1)))
        assert error.max() < 1e-9
        np.testing.assert_allclose(found[reference.q_index.ravel()], theta, atol=1e-7)
        np.testing.assert_allclose(legs.joint_angles(x[None], terrain=wall)[0], theta, atol=1e-7)


def _bounded(plan, mode="always"):
    return dataclasses.replace(plan, settings={"refinement": {"joint_torque_limit": mode}})


def _check(report, name):
    return next(c for c in report.checks if c.name == name)


def test_the_verifier_judges_the_torques_where_the_planner_bounded_them():
    plan = standing_plan(horizon=0.4)
    report = ciplan.verify(_bounded(plan))
    assert report.passed, report.summary_line()
    torque = _check(report, "joint_torque_limit")
    assert 0.2 < torque.value < 0.5  # standing on four feet: about 22.5 N·m at each knee
    assert _check(report, "leg_reach").value < 1e-6

    heavy = _bounded(dataclasses.replace(plan, foot_force=4.0 * plan.foot_force))
    torque = _check(ciplan.verify(heavy), "joint_torque_limit")
    assert not torque.passed and torque.value > 1.0
    assert "knee" in torque.where or "hip" in torque.where

    # plans made without the condition (or of the format before it) are not judged on it
    for unbounded in (plan, _bounded(plan, "never"), _bounded(plan, "off_level")):
        report = ciplan.verify(unbounded)
        assert "joint_torque_limit" not in [c.name for c in report.checks]
        assert report.info["joint_torques"].startswith("not judged")


def test_a_foot_out_of_its_legs_reach_fails_the_reach_check():
    plan = standing_plan(horizon=0.4)
    feet = plan.foot_position.copy()
    feet[:, 0, 2] -= 0.5  # LH half a metre below its hip's reach
    report = ciplan.verify(_bounded(dataclasses.replace(plan, foot_position=feet)))
    reach = _check(report, "leg_reach")
    assert not reach.passed and reach.value > 0.1
    assert "LH" in reach.where


def test_a_plan_that_needs_the_condition_without_its_extra_or_urdf_stops_first(monkeypatch):
    from ciplan import extras
    from ciplan.errors import InputError
    from ciplan.refinement.problem import check_joint_torque_model
    from ciplan.settings import RefinementSettings
    from ciplan.terrain import Box, Terrain

    robot, step = load_robot("anymal_c"), Terrain((Box(x=(0.6, 10.0), height=0.1),), "step")
    default, never = RefinementSettings(), RefinementSettings(joint_torque_limit="never")
    check_joint_torque_model(robot, step, default)  # installed: nothing to say
    with pytest.raises(InputError, match="URDF.*joint_torque_limit"):
        check_joint_torque_model(robot.model_copy(update={"urdf": ""}), step, default)
    monkeypatch.setattr(extras, "_installed", lambda module: module != "mujoco")
    with pytest.raises(extras.MissingExtraError,
                       match=r"joint_torque_limit = 'off_level'.*'sim' extra"):
        check_joint_torque_model(robot, step, default)
    check_joint_torque_model(robot, FlatGround(), default)  # level ground: not needed
    check_joint_torque_model(robot, step, never)
