"""The tracking controller's view of the terrain: the foot sphere's resting height and contact
frame, and friction cones in the contact frame (no MuJoCo run needed)."""

from __future__ import annotations

import numpy as np
import pytest

from ciplan.terrain import terrain_from_dict

pytestmark = pytest.mark.sim
pytest.importorskip("qpsolvers")

from ciplan.sim.controller import WholeBodyController
from ciplan.sim.settings import SimSettings
from ciplan.sim.terrain import FootGround

RADIUS = 0.03
FEET = np.array([[-0.4, -0.3], [1.2, 0.3]])
STEP = {"name": "step", "box": [{"x": [0.6, 10.0], "height": 0.1}]}  # edge ramp 0.60 → 0.63
SLOPE_DEG = 10.0
SLOPE = {"name": "slope", "ramp": [{"x": [-20.0, 20.0], "along": "x",
                                    "height": [-20 * np.tan(np.radians(SLOPE_DEG)),
                                               20 * np.tan(np.radians(SLOPE_DEG))]}]}


def test_resting_height_next_to_a_step_edge_is_set_by_the_edge():
    ground = FootGround(terrain_from_dict(STEP), RADIUS, FEET)
    xs = np.array([0.0, 0.55, 0.615, 0.62, 0.7])
    rest = ground.rest_height(np.stack([xs, np.zeros_like(xs)], axis=-1))
    # far from the edge: the sphere on the floor or on the top; short of the top, the sphere
    # rests on the top's edge at (0.63, 0.1): 0.1 + √(r² − (0.63 − x)²)
    expected = [RADIUS, RADIUS, 0.1 + np.sqrt(RADIUS**2 - 0.015**2),
                0.1 + np.sqrt(RADIUS**2 - 0.01**2), 0.1 + RADIUS]
    np.testing.assert_allclose(rest, expected, atol=1e-3)
    heights = ground.height(np.stack([xs, np.zeros_like(xs)], axis=-1))
    np.testing.assert_allclose(heights, [0.0, 0.0, 0.05, 0.1 * 2 / 3, 0.1], atol=1e-3)


def test_resting_height_and_contact_normal_on_a_slope():
    terrain = terrain_from_dict(SLOPE)
    ground = FootGround(terrain, RADIUS, FEET)
    xy = np.array([[0.0, 0.0], [0.5, 0.1], [1.0, -0.2]])
    np.testing.assert_allclose(ground.rest_height(xy), terrain.height(xy[:, 0], xy[:, 1])
                               + RADIUS / np.cos(np.radians(SLOPE_DEG)), atol=2e-4)
    frames = ground.contact_frames(xy)
    np.testing.assert_allclose(frames[:, 2], terrain.normal(xy[:, 0], xy[:, 1]), atol=1e-6)
    for frame in frames:  # orthonormal, right-handed
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)


def test_level_ground_needs_no_map():
    ground = FootGround(terrain_from_dict({"name": "raised", "box": [{"height": 0.1}]}),
                        RADIUS, FEET)
    xy = np.array([[3.0, -7.0]])
    assert ground.rest_height(xy)[0] == pytest.approx(0.1 + RADIUS)
    np.testing.assert_array_equal(ground.contact_frames(xy)[0], np.eye(3))


def _qp(mu: float = 0.7) -> WholeBodyController:
    """The controller's wrench QP alone (its settings and friction, no robot model)."""
    controller = WholeBodyController.__new__(WholeBodyController)
    controller.settings = SimSettings(torque_margin=0.0)
    controller.mu = mu * controller.settings.friction_margin
    controller.max_normal_force = 1e4
    return controller


def test_wrench_qp_keeps_forces_in_the_friction_cone_of_the_slope():
    """A force leaning 30° forward of vertical is inside the world-z cone of μ = 0.63, but on
    a 10° slope rising along +x it leans 40° from the normal: outside the slope's cone."""
    terrain = terrain_from_dict(SLOPE)
    frames = FootGround(terrain, RADIUS, FEET).contact_frames(np.array([[0.3, 0.0]]))
    lean = np.radians(30.0)
    wanted = 400.0 * np.array([np.sin(lean), 0.0, np.cos(lean)])
    controller = _qp()
    arms = np.array([[0.0, 0.0, -0.4]])
    force = controller._distribute(arms, frames, wanted, np.cross(arms[0], wanted), wanted[None],
                                   [], [], [])[0]
    normal, tangential = frames[0][2] @ force, np.linalg.norm(frames[0][:2] @ force)
    assert tangential <= controller.mu * normal * (1 + 1e-6)
    flat = controller._distribute(arms, np.eye(3)[None], wanted, np.cross(arms[0], wanted),
                                  wanted[None], [], [], [])[0]
    np.testing.assert_allclose(flat, wanted, rtol=1e-3)  # inside the world-z cone
    assert np.linalg.norm(frames[0][:2] @ flat) > 0.8 * frames[0][2] @ flat


@pytest.mark.parametrize("terrain, front_down", [
    ({"name": "flat"}, True),
    ({"name": "gap under the front feet", "box": [{"x": [0.2, 0.5], "height": -1.5}]}, False),
])
def test_a_foot_at_ground_level_over_a_gap_is_not_a_support_foot(terrain, front_down):
    """Feet in planned stance that do not touch count as support within 5 mm of the ground:
    on flat ground at z = r, but not over a gap 1.5 m deep (the old test, z − r < 5 mm,
    loaded a foot passing over a gap)."""
    pytest.importorskip("pinocchio")
    from dataclasses import replace

    from ciplan.sim.model import load_models
    from ciplan.testing import standing_plan

    plan = replace(standing_plan(), terrain=terrain)
    settings = SimSettings()
    models = load_models("anymal_c", mu=0.7, physics_dt=settings.physics_dt)
    controller = WholeBodyController(plan, models, settings, mu=0.7)
    start = controller.reference.at(0.0)
    joints, _ = controller.initial_joints(start)
    base, _ = controller.base_reference(start)
    q = controller.kin.configuration(base, start.rotation, joints)
    out = controller.compute(0.0, q, np.zeros(controller.kin.model.nv),
                             in_contact=np.array([True, True, False, False]))
    np.testing.assert_array_equal(out["stance"], [True, True, front_down, front_down])


def _euler_swing_plan(integrator: str):
    """A standing plan whose LF foot swings 0.2 m forward over intervals 10-19 the way a
    forward-Euler plan moves it: one sample after its lift-off it has not moved yet, and it
    stands on its foothold only at the sample after its first stance interval (20)."""
    from dataclasses import replace

    from ciplan.testing import standing_plan

    plan = standing_plan(horizon=1.2, dt=0.04)
    feet = plan.foot_position.copy()
    velocity = np.zeros_like(plan.foot_velocity)
    contact = plan.contact.copy()
    contact[10:20, 2] = 0.0
    start, step = feet[0, 2, 0], 0.2
    moving = np.arange(11, 22)  # samples 11 … 21: from the lift-off point to the foothold
    feet[moving, 2, 0] = start + step * (moving - 11) / 10
    feet[21:, 2, 0] = start + step
    velocity[10:20, 2, 0] = step / 10 / 0.04
    return replace(plan, foot_position=feet, foot_velocity=velocity, contact=contact,
                   integrator=integrator), start, step


def test_swing_reference_reaches_the_foothold_at_the_planned_touchdown():
    """On uneven terrain a forward-Euler plan's feet are taken one sample ahead: the LF
    reference leaves at the planned lift-off (0.40 s) and is on its foothold at the planned
    touchdown (0.80 s) and through the stance. On level ground, and for a polished plan, the
    feet are taken as they are (on its foothold one interval after the planned touchdown)."""
    from ciplan.sim.controller import PlanReference

    plan, start, step = _euler_swing_plan("forward_euler")
    uneven = FootGround(terrain_from_dict(STEP), RADIUS, plan.foot_position[..., :2])
    ahead = PlanReference(plan, stance_threshold=0.5, ground=uneven)
    assert ahead.at(0.40).feet[2, 0] == pytest.approx(start)
    assert ahead.at(0.42).feet[2, 0] > start + 0.005
    for t in (0.80, 0.90, 1.10):
        assert ahead.at(t).feet[2, 0] == pytest.approx(start + step)
    level = FootGround(terrain_from_dict({"name": "flat"}), RADIUS, FEET)
    polished, _, _ = _euler_swing_plan("rk4_full_robot")
    for reference in (PlanReference(plan, stance_threshold=0.5, ground=level),
                      PlanReference(polished, stance_threshold=0.5, ground=uneven)):
        assert reference.at(0.42).feet[2, 0] == pytest.approx(start)
        assert reference.at(0.80).feet[2, 0] == pytest.approx(start + step * 0.9)
        assert reference.at(0.84).feet[2, 0] == pytest.approx(start + step)
