"""The foot sphere placed along the terrain's normal (``ciplan.model.legs.FootSphere``) in the
polish and in the tracking controller, as MR's leg postures and the verifiers place it: on a
slope the sphere touches the surface at the foot point and does not go into it; on level
ground nothing changes (fast: no plan solved)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ciplan.model.legs import FootSphere
from ciplan.terrain import load_terrain, terrain_from_dict

RADIUS = 0.03
TROUGH = terrain_from_dict({"name": "trough_walls", "ramp": [
    {"x": [-2.0, 4.0], "y": [-2.0, 0.0], "along": "y", "height": [4.95, -1.05]},
    {"x": [-2.0, 4.0], "y": [0.0, 2.0], "along": "y", "height": [-1.05, 4.95]}]})
"""The V trough's walls, z = 3·(|y| − 0.35), slope 3 (benchmarks/terrains/v_trough_inside)."""
SLOPE_35 = terrain_from_dict({"name": "slope_35", "ramp": [
    {"x": [-20.0, 20.0], "along": "x", "height": [-14.0, 14.0]}]})
"""A plane of slope 0.7 (35°) over the whole region."""
STEP = terrain_from_dict({"name": "step", "box": [{"x": [0.6, 10.0], "height": 0.1}]})


def _wall_distance(point: np.ndarray) -> float:
    """Signed distance (m) of a point from the trough's wall on its side, along the wall's
    unit normal (positive: inside the trough, above the wall), by hand."""
    side = np.sign(point[1])
    normal = np.array([0.0, -3.0 * side, 1.0]) / np.sqrt(10.0)
    on_wall = np.array([0.0, 0.35 * side, 0.0])  # the wall's line at z = 0
    return float(normal @ (point - on_wall))


def _sphere_depth(terrain, centre: np.ndarray) -> float:
    """Deepest point (m) of the sphere's surface below the terrain under it (rings 2° apart)."""
    polar, azimuth = np.meshgrid(np.radians(np.arange(0.0, 180.1, 2.0)),
                                 np.radians(np.arange(0.0, 360.0, 2.0)))
    points = centre + RADIUS * np.stack([np.sin(polar) * np.cos(azimuth),
                                         np.sin(polar) * np.sin(azimuth),
                                         -np.cos(polar)], axis=-1)
    return float(np.max(terrain.height(points[..., 0], points[..., 1]) - points[..., 2]))


@pytest.mark.parametrize("y", [0.25, -0.28, 0.31])
def test_sphere_touches_a_trough_wall_at_the_foot_point(y):
    foot = np.array([0.4, y, 3.0 * (abs(y) - 0.35)])
    sphere = FootSphere(TROUGH, RADIUS)
    centre = sphere.centre(foot)
    # touching the wall (the normal of the terrain smoothed by the radius is the wall's to
    # within the smoothing's tail from the trough's bottom, e^(−|y|/r): 2e-8 m at y = 0.25)
    assert _wall_distance(centre) == pytest.approx(RADIUS, abs=1e-7)
    assert np.linalg.norm(centre - foot) == pytest.approx(RADIUS, abs=1e-12)
    assert _sphere_depth(TROUGH, centre) < 1e-7  # and not in it
    # the old placement, r·e_z above the foot point: 2.05 cm into the wall (r(1 − 1/√10))
    assert _wall_distance(foot + [0.0, 0.0, RADIUS]) - RADIUS == pytest.approx(
        -RADIUS * (1 - 1 / np.sqrt(10.0)), abs=1e-12)
    np.testing.assert_allclose(sphere.contact_point(centre), foot, atol=1e-12)


def test_contact_point_inverts_the_placement_on_slopes_and_edges():
    """Foot points on a 35° plane, on a 0.1 m step's 3 cm edge ramp and around it (where
    the normal of the terrain smoothed by the radius turns) and on TOWR's slope: the foot
    point of the sphere placed there is the foot point again. On the plane the sphere is
    out of the terrain (it touches it at the foot point); around an edge it is not (the
    convention's limit, docs/terrain.md: up to 2 cm into a step's edge ramp)."""
    rng = np.random.default_rng(3)
    for terrain, xs in ((SLOPE_35, (-1.0, 1.0)), (STEP, (0.5, 0.75)),
                        (load_terrain("slope"), (0.8, 3.2))):
        sphere = FootSphere(terrain, RADIUS)
        xy = np.column_stack([rng.uniform(*xs, 300), rng.uniform(-0.3, 0.3, 300)])
        feet = np.column_stack([xy, terrain.height(xy[:, 0], xy[:, 1])])
        centres = sphere.centre(feet)
        np.testing.assert_allclose(sphere.contact_point(centres), feet, atol=1e-10)
        np.testing.assert_allclose(np.linalg.norm(centres - feet, axis=1), RADIUS, atol=1e-12)
        if terrain is SLOPE_35:
            assert max(_sphere_depth(terrain, c) for c in centres[::10]) < 1e-12
            # the old placement, r·e_z above the foot point: r(1 − cos 35°) into the plane
            # along its normal, r(1/cos 35° − 1) = 6.6 mm vertically
            assert _sphere_depth(terrain, feet[0] + [0.0, 0.0, RADIUS]) == pytest.approx(
                RADIUS * (np.sqrt(1 + 0.7**2) - 1), rel=1e-3)


def test_level_ground_keeps_the_centre_straight_above_the_foot():
    raised = terrain_from_dict({"name": "raised", "box": [{"height": 0.1}]})
    feet = np.array([[0.3, -0.2, 0.1], [1.7, 0.4, 0.1]])
    for terrain in (None, raised, load_terrain("flat")):
        sphere = FootSphere(terrain, RADIUS)
        np.testing.assert_array_equal(sphere.centre(feet), feet + [0.0, 0.0, RADIUS])
        np.testing.assert_array_equal(sphere.contact_point(feet + [0.0, 0.0, RADIUS]),
                                      feet + [0.0, 0.0, RADIUS] - [0.0, 0.0, RADIUS])


@pytest.fixture(scope="module")
def anymal():
    pytest.importorskip("pinocchio")
    pytest.importorskip("ciplan.sim")
    from ciplan.polish.model import full_robot

    return full_robot("anymal_c")


def _trough_configuration(full):
    """q (18) of ANYmal C standing in the trough: base at the standing height above the
    walls, each sphere touching its wall under its standing foot point (the polish's seed's
    inverse kinematics)."""
    from ciplan.polish.seed import IK_TOLERANCE
    from ciplan.sim.controller import Kinematics
    from ciplan.sim.model import load_models

    from ciplan.polish.model import SymbolicRobot

    models = load_models("anymal_c")
    standing = np.concatenate([np.zeros(6), full.standing])
    flat_feet = np.array(SymbolicRobot(full).feet(standing)).T
    feet = flat_feet.copy()
    feet[:, 2] = 3.0 * (np.abs(feet[:, 1]) - 0.35)
    base = np.array([0.0, 0.0, float(np.mean(feet[:, 2] - flat_feet[:, 2]))])
    centres = FootSphere(TROUGH, full.foot_radius).centre(feet)
    joints = Kinematics(models).leg_ik(base, np.eye(3), centres, full.standing, iterations=100,
                                       tol=IK_TOLERANCE)
    return np.concatenate([base, np.zeros(3), joints]), feet


def test_polish_feet_are_where_the_spheres_touch_a_wall(anymal):
    """The polish's contact points on the trough: the foot points on the walls (so its
    gap rows are zero there), with the spheres touching the walls, not 2 cm inside them."""
    from ciplan.polish.model import SymbolicRobot

    q, feet = _trough_configuration(anymal)
    symbolic = SymbolicRobot(anymal, TROUGH)
    points = np.array(symbolic.feet(q)).T
    np.testing.assert_allclose(points, feet, atol=1e-9)
    np.testing.assert_allclose(TROUGH.gap(points), 0.0, atol=1e-9)
    for centre in np.array(symbolic.centres(q)).T:
        assert _wall_distance(centre) == pytest.approx(anymal.foot_radius, abs=1e-7)
    # the level-ground model's points (the spheres' lowest points) are 6.5 cm above the walls
    lowest = np.array(SymbolicRobot(anymal).feet(q)).T
    np.testing.assert_allclose(TROUGH.gap(lowest), anymal.foot_radius * (np.sqrt(10) - 1),
                               atol=1e-7)  # the smoothing's tail, as above


def test_polish_feet_on_level_ground_are_the_same_function(anymal):
    from ciplan.polish.model import SymbolicRobot

    rng = np.random.default_rng(5)
    plain, flat = SymbolicRobot(anymal), SymbolicRobot(anymal, load_terrain("flat"))
    for _ in range(5):
        q, qd = rng.normal(size=18), rng.normal(size=18)
        np.testing.assert_array_equal(np.array(flat.feet(q)), np.array(plain.feet(q)))
        np.testing.assert_array_equal(np.array(flat.feet_velocity(q, qd)),
                                      np.array(plain.feet_velocity(q, qd)))
        np.testing.assert_array_equal(np.array(flat.centres(q)) - [[0.0], [0.0], [RADIUS]],
                                      np.array(plain.feet(q)))


def test_controller_places_the_spheres_on_the_walls_and_counts_them_down(anymal):
    """The tracking controller's foot targets on the trough are the sphere centres touching
    the walls, and feet standing there count as down (its touchdown test): with the centre
    r·e_z above the foot point the spheres' lowest points stood 6.5 cm above the walls and
    no foot counted as down."""
    pytest.importorskip("qpsolvers")
    from ciplan.sim.controller import WholeBodyController
    from ciplan.sim.model import load_models
    from ciplan.sim.settings import SimSettings
    from ciplan.testing import standing_plan

    plan = standing_plan("anymal_c", horizon=0.4, dt=0.04)  # its feet moved onto the walls
    feet = plan.foot_position.copy()
    feet[..., 2] = 3.0 * (np.abs(feet[..., 1]) - 0.35)
    drop = float(np.mean(feet[0, :, 2] - plan.foot_position[0, :, 2]))
    plan = replace(plan, terrain=TROUGH.describe(), foot_position=feet,
                   base_position=plan.base_position + [0.0, 0.0, drop])
    models = load_models("anymal_c")
    controller = WholeBodyController(plan, models, SimSettings(), mu=0.7)
    reference = controller.reference.at(0.0)
    joints, _ = controller.initial_joints(reference)
    base, _ = controller.base_reference(reference)
    q = controller.kin.configuration(base, reference.rotation, joints)
    out = controller.compute(0.0, q, np.zeros(controller.kin.model.nv),
                             in_contact=np.zeros(4, bool))
    for target in out["feet_target"]:
        assert _wall_distance(target) == pytest.approx(anymal.foot_radius, abs=1e-7)
    controller.kin.update(q, np.zeros(controller.kin.model.nv))
    centres, _ = controller.kin.feet()
    for centre in centres:
        assert _wall_distance(centre) == pytest.approx(anymal.foot_radius, abs=1e-5)
    assert out["stance"].all()
