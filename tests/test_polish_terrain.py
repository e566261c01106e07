"""The polish on terrain: friction in the frame where the foot is, the swing feet's spheres and
their chords over a step's edge, and the verifier's checks of them (fast: no plan solved)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

pytestmark = pytest.mark.sim
pytest.importorskip("pinocchio")
pytest.importorskip("ciplan.sim")

from ciplan.polish.edges import (chord_dips, cut_slots, sphere_clearance_function,
                                 swing_sphere_instances)
from ciplan.polish.model import SymbolicRobot, full_robot
from ciplan.polish.problem import PolishSettings, input_function
from ciplan.sim.model import load_models
from ciplan.terrain import Terrain
from ciplan.terrain.primitives import Box

STEP = Terrain((Box(x=(0.6, 10.0), height=0.1),), "step")


@pytest.fixture(scope="module")
def anymal():
    symbolic = SymbolicRobot(full_robot("anymal_c"))
    q = np.concatenate([[0.0, 0.0, 0.0], np.zeros(3), load_models("anymal_c").standing_q])
    q[2] = -float(np.array(symbolic.feet(q))[2].min())  # feet on z = 0
    return symbolic, q


def _feet(symbolic, q) -> np.ndarray:
    return np.array(symbolic.feet(q)).T  # (4, 3)


def test_friction_rows_use_the_frame_at_the_foot(anymal):
    """A stance foot on the step's edge ramp: its friction rows are those of the ramp's
    frame where the foot is (a tangential force along the flat ground's x, which the flat
    frame would call pure friction, is partly normal on the ramp)."""
    symbolic, q = anymal
    front = _feet(symbolic, q)[2]
    q = q.copy()
    q[0] = 0.615 - front[0]  # LF over the middle of the ramp (x 0.6 .. 0.63)
    q[2] += float(STEP.height(0.615, front[1]))
    settings = PolishSettings()
    block = input_function(symbolic, settings, 0.7, STEP)
    force = np.zeros((3, 4))
    force[:, 2] = [-60.0, 0.0, 100.0]
    rows = np.array(block(np.concatenate([np.zeros(12), force.T.ravel(), q]),
                          np.zeros(12))[0]).ravel()
    frame = np.asarray(STEP.frame(0.615, _feet(symbolic, q)[2, 1]))
    local = frame @ force[:, 2]
    faces = settings.friction_faces
    radius = settings.friction_margin * 0.7 * np.cos(np.pi / faces)
    angles = 2 * np.pi * (np.arange(faces) + 0.5) / faces
    expected = [radius * local[2] - np.cos(a) * local[0] - np.sin(a) * local[1]
                for a in angles] + [local[2]]
    per_foot = faces + 1
    np.testing.assert_allclose(rows[2 * per_foot:3 * per_foot], expected, atol=1e-9)
    assert abs(local[2] - 100.0) > 10.0  # the ramp's frame is not the flat one


def test_sphere_rows_see_a_ramp_the_contact_point_clears(anymal):
    """A foot whose lowest point is 1 cm above the flat ground just before a step's edge
    ramp, its sphere reaching into the ramp: the point's gap is positive, a sphere row
    negative; on flat ground every row is positive."""
    symbolic, q = anymal
    radius = symbolic.robot.foot_radius
    block = sphere_clearance_function(symbolic, STEP, 0.0)
    front = _feet(symbolic, q)[2]
    on_flat = np.array(block(q, np.eye(4)[2])[0]).ravel()
    assert on_flat.min() > 0.0
    near = q.copy()
    near[0] = 0.6 - 0.5 * radius - front[0]  # the sphere's front half over the ramp
    near[2] += 0.01
    point = _feet(symbolic, near)[2]
    assert STEP.gap(point) > 0.009
    assert float(np.array(block(near, np.eye(4)[2])[0]).min()) < 0.0
    # the margin widens the sphere sideways only: a foot 2 mm above flat ground is clear
    low = q.copy()
    low[2] += 0.002
    assert np.array(sphere_clearance_function(symbolic, STEP, 0.01)(
        low, np.eye(4)[2])[0]).min() > 0.0


def test_swing_sphere_instances_are_the_swing_states():
    """Foot 1 swings over intervals 2..3 (of 5): with two substeps, the states inside those
    intervals (5, 7) and the node inside the swing (state 6), none of the other feet."""
    stance = np.ones((5, 4), bool)
    stance[2:4, 1] = False
    node_stance = np.zeros((6, 4), bool)
    node_stance[:-1] |= stance
    node_stance[1:] |= stance
    states, feet = swing_sphere_instances(stance, node_stance, 2)
    assert sorted(zip(states.tolist(), feet.tolist())) == [(5, 1), (6, 1), (7, 1)]


def test_a_chord_over_the_step_edge_is_found_and_held():
    """A swing foot's chord from the ramp's face to the top that cuts the ridge (x = 0.63) is
    a dip; its cut holds the crossing in that chord above the edge, and a chord above the
    ridge is none."""
    substeps = 2
    feet = np.zeros((5, 4, 3))
    feet[:, :, 0] = -1.0
    path = np.array([[0.55, 0, 0.05], [0.62, 0, 0.08], [0.645, 0, 0.1005], [0.7, 0, 0.12],
                     [0.75, 0, 0.1]])
    feet[:, 2] = path
    swinging = np.zeros((2, 4), bool)
    swinging[:, 2] = True
    dips = chord_dips(STEP, feet, swinging, substeps)
    assert [(d.foot, d.axis, d.line, d.interval) for d in dips] == [(2, 0, 0.63, 0)]
    slots = cut_slots(STEP, feet, dips, substeps)
    assert list(slots) == [(2, 1)]
    a_x, _, c, edge_height, active = slots[(2, 1)]
    assert (a_x, c, active) == (1.0, 0.63, 1.0) and edge_height == pytest.approx(0.1, abs=1e-5)
    high = feet.copy()
    high[2, 2, 2] = 0.14
    assert chord_dips(STEP, high, swinging, substeps) == []


def test_edge_cut_rows_on_the_polish_chord(anymal):
    """The polish's cut block is MR's cut on the chosen foot's chord between two
    configurations: positive when the chord passes over the edge, negative through it."""
    from ciplan.polish.edges import cut_block_parameters, edge_cut_function

    symbolic, q = anymal
    front = _feet(symbolic, q)[2]
    start, end = q.copy(), q.copy()
    start[0], start[2] = 0.62 - front[0], q[2] + 0.08  # LF over the ramp, 8 cm up
    end[0], end[2] = 0.645 - front[0], q[2] + 0.1005
    block = edge_cut_function(symbolic)
    slot = {(2, 0): np.array([1.0, 0.0, 0.63, 0.1, 1.0])}
    parameters = cut_block_parameters(slot)[:, 0]
    rows = np.array(block(ca.vertcat(start, end), parameters)[0]).ravel()
    assert rows[0] > 0 and rows[1] > 0 and rows[2] < 0  # crossing held, below the ridge
    end[2] += 0.05
    assert np.array(block(ca.vertcat(start, end), parameters)[0]).ravel()[2] > 0


@pytest.mark.slow
def test_step_plan_polished_is_verified_and_tracked():
    """A fixed trot up the 0.1 m step (1 m in 2 s), polished: every check of the verifier
    but the stance feet's spread (its swing spheres above the step's edge among them) and
    tracked in MuJoCo on the step."""
    import ciplan
    from ciplan.polish import polish_plan
    from ciplan.sim import simulate

    srb = ciplan.plan((1.0, 0.0, 0.0), horizon=2.0, gait="trot", terrain=STEP, progress=False)
    polished = polish_plan(srb)
    report = ciplan.verify(polished)
    # every check but the stance feet's spread: the reactions (the default) hold the
    # stance feet on level ground, not yet measured on the step (docs/polish.md)
    assert {check.name for check in report.failed()} <= {"stance_foot_spread"}, \
        report.summary_line()
    assert "swing_foot_sphere_penetration" in {check.name for check in report.checks}
    tracking = simulate(polished)
    assert tracking.success, tracking.failed_checks
