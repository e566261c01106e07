"""The shank clearance of MR (``conditions.shanks_clear_terrain``) against pinocchio's collision
geometry of the URDF, and the verifier's own check of it (``verify/shank_clearance.py``)."""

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
from ciplan.terrain import Box, FlatGround, Terrain
from ciplan.testing import standing_plan
from ciplan.verify.joint_torques import LegTorqueModel
from ciplan.verify.shank_clearance import ShankModel

pytestmark = pytest.mark.sim

STEP = Terrain((Box(x=(0.3, 10.0), height=0.15),), "step")


@pytest.fixture(scope="module", params=["anymal_c", "hyq"])
def robot_and_models(request):
    robot = load_robot(request.param)
    reference = LegTorqueModel(robot)
    return robot, legs_of(robot), reference, ShankModel(reference)


def _capsules_of_pinocchio(reference, q, leg):
    """(a, b, radius) in the world of each collision solid on the leg's shank but its foot
    sphere, by hand: a cylinder's axis, a box's longest side and half its cross-section's
    diagonal, a sphere's centre."""
    geometry = reference.geometry
    data = geometry.createData()
    pin.updateGeometryPlacements(reference.model, reference.data, geometry, data, q)
    knee = reference.model.frames[reference.frames[leg]].parentJoint
    result = []
    for index, solid in enumerate(geometry.geometryObjects):
        if solid.parentJoint != knee or index == reference.foot_spheres[leg]:
            continue
        placement, shape = data.oMg[index], solid.geometry
        rotation, centre = np.array(placement.rotation), np.array(placement.translation)
        kind = type(shape).__name__
        if kind == "Sphere":
            result.append((centre, centre, shape.radius))
        elif kind in ("Cylinder", "Capsule"):
            half = shape.halfLength * rotation[:, 2]
            result.append((centre - half, centre + half, shape.radius))
        else:
            sides = np.array(shape.halfSide)
            longest = int(np.argmax(sides))
            half = sides[longest] * rotation[:, longest]
            result.append((centre - half, centre + half, np.hypot(*np.delete(sides, longest))))
    return result


def _distance_to_segment(point, a, b):
    span = b - a
    s = 0.0 if not span.any() else np.clip((point - a) @ span / (span @ span), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + s * span)))


def test_the_rows_are_the_urdf_collision_solids_above_the_terrain(robot_and_models):
    robot, legs, reference, _ = robot_and_models
    condition = conditions(robot, STEP, legs=legs, shank_clearance=0.01)["shanks_clear_terrain"]
    assert np.all(condition.lower == 0.01) and np.all(np.isinf(condition.upper))
    rng = np.random.default_rng(5)
    for _ in range(4):
        theta = legs.standing + rng.uniform(-0.4, 0.4, 12)
        com = np.array([*rng.uniform(0.0, 0.6, 2), rng.uniform(0.3, 0.6)])
        q, x = posture(reference, theta, com, rng.uniform(-0.3, 0.3, 3))
        points = np.asarray(legs.shank_points_in_world(x, theta))
        rows = np.asarray(condition.residual(x, np.zeros(24), theta)).ravel()
        for leg in range(4):
            capsules = _capsules_of_pinocchio(reference, q, leg)
            assert capsules, "every leg of these robots has shank solids"
            mine = [j for j, owner in enumerate(legs.shank_legs) if owner == leg]
            for j in mine:  # every point on the axis of a solid of its leg, with its radius
                point, radius = points[:, j], legs.shank_radius[j]
                assert any(_distance_to_segment(point, a, b) < 1e-9 and abs(r - radius) < 1e-12
                           for a, b, r in capsules)
                expected = point[2] - float(STEP.height(point[0], point[1])) - radius
                assert rows[j] == pytest.approx(expected, abs=1e-12)
            # both ends of every axis are points, but an end whose ball lies in the foot sphere
            foot = reference.data.oMf[reference.frames[leg]].translation
            for a, b, r in capsules:
                for end in (a, b):
                    inside = np.linalg.norm(end - foot) + r <= reference.radius[leg]
                    nearest = min(np.linalg.norm(points[:, j] - end) for j in mine)
                    assert (nearest > 1e-6) if inside else (nearest < 1e-9)


def test_the_verifiers_surfaces_lie_within_the_planners_capsules():
    robot = load_robot("anymal_c")
    legs, reference = legs_of(robot), LegTorqueModel(robot)
    shanks, ground = ShankModel(reference), FlatGround()
    condition = conditions(robot, ground, legs=legs)["shanks_clear_terrain"]
    owners = np.array(legs.shank_legs)
    theta = legs.standing.copy()
    theta[6:9] = (0.0, 1.2, -2.4)  # LF folded, its knee the lowest point of its shank
    q, x = posture(reference, theta, np.array([0.0, 0.0, 0.45]), np.zeros(3))
    rows = np.asarray(condition.residual(x, np.zeros(24), theta)).ravel()
    foot_heights = x[LAYOUT.foot_position][2::3]
    for leg, surface in enumerate(shanks.world_points(q)):
        verifier = float((surface[:, 2] - ground.height(surface[:, 0], surface[:, 1])).min())
        planner = float(rows[owners == leg].min())
        # each solid lies inside its capsules, whose axis points are the rows' or inside the
        # foot sphere: on level ground the surface is never lower than the lower of the two
        assert verifier >= min(planner, foot_heights[leg]) - 1e-12
        if leg == 2:  # the knee's housing is a level cylinder: the same lowest point, but
            # for the verifier's sampling of its rim (0.2 mm at most)
            assert verifier == pytest.approx(planner, abs=2e-4)
            assert planner > 0.3


def _judged(plan, terrain, **refinement):
    settings = {"refinement": {"joint_torque_limit": "off_level", "shank_clearance": 0.01,
                               **refinement}}
    return dataclasses.replace(plan, terrain=terrain.describe(), settings=settings)


def _check(report, name):
    return next((c for c in report.checks if c.name == name), None)


def test_a_shank_through_an_edge_fails_the_check_where_it_is_judged():
    plan = standing_plan(horizon=0.4)
    # a block under the LF knee, 0.3 m high, clear of every foot
    post = Terrain((Box(x=(0.1, 0.3), y=(0.15, 0.45), height=0.3),), "post")
    report = ciplan.verify(_judged(plan, post))
    check = _check(report, "shank_clearance")
    assert not report.passed and not check.passed
    assert 0.01 < check.value < 0.2 and check.where.startswith("LF")
    assert [c.name for c in report.checks if not c.passed] == ["shank_clearance"]

    # the same stance beside the block: clear (by the shank's lowest point, the foot adapter)
    beside = Terrain((Box(x=(-0.1, 0.1), y=(0.15, 0.45), height=0.3),), "post")
    check = _check(ciplan.verify(_judged(plan, beside)), "shank_clearance")
    assert check.passed and check.value < -0.01

    # plans made without the condition (the setting absent, or no posture in MR) are not
    # judged on it
    for unjudged in (dataclasses.replace(plan, terrain=post.describe()),
                     _judged(plan, post, joint_torque_limit="never")):
        report = ciplan.verify(unjudged)
        assert _check(report, "shank_clearance") is None
        assert report.info["shank_clearance"].startswith("not judged")
    unset = _judged(plan, post)
    del unset.settings["refinement"]["shank_clearance"]
    assert _check(ciplan.verify(unset), "shank_clearance") is None


def test_mr_switches_the_shank_rows_on_where_a_plan_needs_them():
    """A fixed trot on flat ground with the posture conditions on ("always") and a clearance
    its plan does not keep without them (its lowest shank point, off: 0.14 m): MR solves
    again with the rows on, and the plan verifies; at the default clearance they stay off."""
    from ciplan.settings import PlannerSettings, RefinementSettings

    def trot(clearance):
        refinement = RefinementSettings(joint_torque_limit="always", shank_clearance=clearance)
        return ciplan.plan((1.0, 0.0, 0.0), horizon=2.0, gait="trot", progress=False,
                           config=PlannerSettings(refinement=refinement))

    plan = trot(0.15)
    report = ciplan.verify(plan)
    assert report.passed, report.summary_line()
    assert "MR (shanks clear)" in [stage["name"] for stage in plan.stages]
    assert _check(report, "shank_clearance").passed
    assert "MR (shanks clear)" not in [stage["name"] for stage in trot(0.01).stages]
