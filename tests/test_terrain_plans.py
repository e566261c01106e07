"""Plans on terrain, judged by the independent verifier: a raised floor, a 10° slope, a
0.1 m step and an elevation map (fixed trot: small problems for the default suite; the method
itself: slow).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ciplan
from ciplan.terrain import Box, FlatGround, Grid, Ramp, Terrain

SLOPE = math.tan(math.radians(10.0))
TERRAINS = {
    "raised_floor": FlatGround(0.1),
    "slope_10deg": Terrain((Ramp(x=(-20.0, 20.0), height=(-20 * SLOPE, 20 * SLOPE)),), "slope"),
    "step_0.1m": Terrain((Box(x=(0.6, 10.0), height=0.1),), "step"),
}


def _check_on_terrain(plan, terrain):
    report = ciplan.verify(plan)
    assert report.passed, report.summary_line()
    # off level ground MR bounds the joint torques at the planned posture, and the
    # verifier judges them (docs/terrain.md)
    judged = [c for c in report.checks if c.name == "joint_torque_limit"]
    assert len(judged) == (0 if terrain.is_level else 1)
    if judged:  # the verifier's legs, followed sample by sample, are the planner's
        assert judged[0].value <= plan.settings["refinement"]["joint_torque_margin"] + 1e-6
    # and so are its shanks, clear of the terrain
    shanks = [c for c in report.checks if c.name == "shank_clearance"]
    assert len(shanks) == len(judged)
    feet = plan.foot_position
    gaps = feet[..., 2] - terrain.height(feet[..., 0], feet[..., 1])
    assert gaps.min() > -1e-6
    start_gap = plan.base_position[0, 2] - terrain.height(0.0, 0.0)
    assert start_gap == pytest.approx(plan.robot["nominal_base_height"], abs=0.05)


@pytest.mark.parametrize("name", sorted(TERRAINS))
def test_fixed_trot_on_terrain(name):
    terrain = TERRAINS[name]
    plan = ciplan.plan((1.0, 0.0, 0.0), horizon=2.0, gait="trot", terrain=terrain)
    _check_on_terrain(plan, terrain)
    assert plan.terrain["name"] == terrain.name
    # the plan file records the terrain completely: the verifier rebuilt it from the plan
    again = ciplan.terrain.terrain_from_description(plan.terrain)
    x = np.linspace(-1, 3, 41)
    np.testing.assert_array_equal(again.height(x, 0 * x), terrain.height(x, 0 * x))


def gentle_rise_map() -> Terrain:
    """An elevation map, 2 cm cells: flat, then rising at 10° from x = 0.5 to 0.15 m."""
    xs = -1.0 + 0.02 * np.arange(150)
    heights = np.repeat(np.clip(SLOPE * (xs - 0.5), 0.0, 0.15)[None, :], 100, axis=0)
    return Terrain((Grid(heights, resolution=0.02, origin=(-1.0, -1.0)),), "rise_map")


def test_fixed_trot_on_a_map():
    terrain = gentle_rise_map()
    plan = ciplan.plan((1.0, 0.0, 0.0), horizon=2.0, gait="trot", terrain=terrain)
    _check_on_terrain(plan, terrain)
    assert plan.base_position[-1, 2] - plan.base_position[0, 2] > 0.05  # it climbed


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(TERRAINS))
def test_pipeline_on_terrain(name):
    terrain = TERRAINS[name]
    plan = ciplan.plan((1.0, 0.0, 0.0), horizon=2.0, terrain=terrain)
    _check_on_terrain(plan, terrain)
    assert plan.settings["start"] == "discovery"  # by MD → MR itself, not the fallback


@pytest.mark.slow
def test_pipeline_over_a_map_by_discovery():
    terrain = gentle_rise_map()
    plan = ciplan.plan((1.0, 0.0, 0.0), horizon=2.0, terrain=terrain)
    _check_on_terrain(plan, terrain)
    assert plan.settings["start"] == "discovery"


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="since MR bounds the joint torques off level ground "
                   "(refinement.joint_torque_limit) no attempt plans this gap: measured "
                   "2026-12-17, the plan handed on fails the verifier (dynamics 5.9e-4 against "
                   "1e-6, kinematic box), with warm_start_mu 1e-4 and 1e-2 alike; the plan "
                   "it made before asked for more than the legs' effort limits "
                   "(docs/terrain.md)")
def test_pipeline_across_a_gap():
    """A 0.2 m gap (1.5 m deep): no foot may stand in it; planned by any attempt."""
    terrain = Terrain((ciplan.terrain.gap(x=(0.7, 0.9)),), "gap_0.2m")
    plan = ciplan.plan((1.5, 0.0, 0.0), horizon=2.5, terrain=terrain)
    _check_on_terrain(plan, terrain)
    in_gap = (plan.foot_position[..., 0] > 0.7) & (plan.foot_position[..., 0] < 0.9)
    assert not (in_gap[1:] & (plan.contact > 0.5)).any()


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="since friction is kept inside Coulomb's cone "
                   "(contact.FRICTION_FACES) MD → MR does not plan this step: measured, its "
                   "ε solve stops at its cap 0.23 off and the held solve 2.2e-3 off (a stance "
                   "foot creeping); the pipeline plans it by MR from the periodic guess. With "
                   "the paper's outer pyramid MD → MR planned it, with forces beyond the "
                   "round cone (docs/terrain.md)")
def test_pipeline_climbs_a_step_taller_than_a_shortest_swing_rises():
    """A 0.2 m step: a 0.2 s swing rises at most 0.16 m (0.81 m/s), so the discovered
    schedule must climb it in longer swings; planned by MD → MR itself."""
    terrain = Terrain((Box(x=(0.6, 10.0), height=0.2),), "step_0.2m")
    plan = ciplan.plan((1.2, 0.0, 0.0), horizon=3.0, terrain=terrain)
    _check_on_terrain(plan, terrain)
    assert plan.settings["start"] == "discovery"
    assert (plan.foot_position[-1, :, 2] > 0.19).all()  # every foot ends on top of the step
