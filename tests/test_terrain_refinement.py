"""MR off level ground: footholds held on smooth cells of the terrain, and the cuts that keep a
swing segment above an edge between its samples (refinement/footholds.py, swing_paths.py)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from ciplan.model.srb import LAYOUT
from ciplan.refinement.footholds import foothold_bounds, foothold_cell, stance_phases
from ciplan.refinement.swing_paths import CUT_MARGIN, cut_parameters, edge_cut_rows, edge_dips
from ciplan.terrain import Box, Ramp, Terrain

STEP = Terrain((Box(x=(0.6, 10.0), height=0.1),), "step")


def test_a_stance_on_an_edge_ramp_is_held_on_the_nearest_flat_cell():
    step = STEP
    assert step.smooth_cell(0.61, 0.0) == ((0.6, 0.63), (-math.inf, math.inf))
    # on the ramp (slope 3.3, steeper than μ = 0.7): the nearer flat side, within reach
    assert foothold_cell(step, 0.625, 0.0, max_slope=0.7) == ((0.63, 9.97), (-math.inf, math.inf))
    assert foothold_cell(step, 0.605, 0.0, max_slope=0.7) == ((-math.inf, 0.6), (-math.inf, math.inf))
    assert foothold_cell(step, 0.5, 0.0, max_slope=0.7) == ((-math.inf, 0.6), (-math.inf, math.inf))
    modes = np.array([[1, 1, 0, 1], [1, 0, 0, 1], [0, 0, 1, 1]], dtype=float)
    assert stance_phases(modes) == [(0, 0, 2), (1, 0, 1), (2, 2, 3), (3, 0, 3)]
    states = np.zeros((LAYOUT.nx, 4))
    states[LAYOUT.foot(0, LAYOUT.foot_position).start] = 0.625  # LH on the ramp
    lb, ub = foothold_bounds(step, states, modes, max_slope=0.7)
    row = LAYOUT.foot(0, LAYOUT.foot_position).start
    # inside both convex edges of the top by the width where the contact frame still leans
    # (slope jump 0.1/0.03: 5 mm · ln(66.7 − 1) = 20.9 mm, frame_margin)
    assert lb[row, 1:3] == pytest.approx([0.63 + 0.020923, 0.63 + 0.020923], abs=1e-6)
    assert ub[row, 1:3] == pytest.approx([9.97 - 0.020923, 9.97 - 0.020923], abs=1e-6)
    assert np.isinf(lb[row, [0, 3]]).all()  # knot 0 and knots after the stance stay free



def _states_with_foot_path(foot: int, path: np.ndarray) -> np.ndarray:
    """States (nx, len(path)) with one foot on ``path`` (K, 3) and the others far away."""
    states = np.zeros((LAYOUT.nx, len(path)))
    for i in range(4):
        states[LAYOUT.foot(i, LAYOUT.foot_position)] = np.array([[-5.0], [0.0], [0.0]])
    states[LAYOUT.foot(foot, LAYOUT.foot_position)] = path.T
    return states


def test_a_segment_through_the_edge_between_eighths_is_found_and_cut_exactly():
    # from the edge ramp up onto the step: over the ridge at x = 0.63 the straight segment is
    # below the top, yet all its eighths are above the terrain
    p0, p1 = np.array([0.575, 0.0, 0.092]), np.array([0.665, 0.0, 0.105])
    s_ridge = (0.63 - 0.575) / 0.09
    assert p0[2] + s_ridge * (p1[2] - p0[2]) < 0.1 - 5e-5
    samples = p0 + np.linspace(0, 1, 9)[:, None] * (p1 - p0)
    assert (samples[:, 2] - STEP.height(samples[:, 0], samples[:, 1]) >= -1e-12).all()
    states = _states_with_foot_path(2, np.array([p0, p1]))
    dips = edge_dips(STEP, states)
    assert list(dips) == [(2, 0)]
    axis, c, gap = dips[(2, 0)]
    assert (axis, c) == (0, 0.63)
    assert gap == pytest.approx(p0[2] + s_ridge * (p1[2] - p0[2]) - 0.1)

    # the cut's rows, evaluated by CasADi on the same states: d0 ≤ 0 ≤ d1 held, and the cut
    # equals (d1 − d0)·(gap − margin)
    parameters = cut_parameters(STEP, states, {(2, 0): (axis, c)})
    slot = parameters[:, 2:3]
    assert slot[3, 0] == pytest.approx(0.1 + CUT_MARGIN, abs=1e-12) and slot[4, 0] == 1.0
    starts_before, ends_after, cut = (float(row) for row in edge_cut_rows(
        ca.DM(p0[:, None]), ca.DM(p1[:, None]), ca.DM(slot)))
    d0, d1 = p0[0] - 0.63, p1[0] - 0.63
    assert (starts_before, ends_after) == pytest.approx((-d0, d1))
    assert cut == pytest.approx((d1 - d0) * (gap - CUT_MARGIN))
    # an inactive slot imposes nothing
    assert all(float(row) == 0.0 for row in edge_cut_rows(
        ca.DM(p0[:, None]), ca.DM(p1[:, None]), ca.DM(np.zeros((5, 1)))))
    # the slot of a segment going the other way is oriented so that d0 ≤ 0 ≤ d1 again
    back = _states_with_foot_path(2, np.array([p1, p0]))
    reverse = cut_parameters(STEP, back, {(2, 0): (0, 0.63)})[:, 2]
    assert reverse[0] == -1.0 and reverse[0] * p1[0] - reverse[2] <= 0 <= reverse[0] * p0[0] - reverse[2]


def test_a_segment_into_a_footprint_that_jumps_down_is_judged_by_the_higher_side():
    """The V trough's entry: a ramp's footprint starts at x = 1 with no edge ramp, so at
    y = 0.25 the terrain jumps from the ground (0) to the wall (−0.3) there. A segment that
    reaches x = 1 at −0.1 is through the ground's face, although above the wall at the line."""
    trough = Terrain((Ramp(x=(1.0, 2.5), y=(0.0, 2.0), along="y", height=(-1.05, 4.95)),), "wall")
    assert float(trough.height(1.0, 0.25)) == pytest.approx(-0.3)
    p0, p1 = np.array([0.95, 0.25, 0.0]), np.array([1.05, 0.25, -0.2])
    dips = edge_dips(trough, _states_with_foot_path(1, np.array([p0, p1])))
    assert list(dips) == [(1, 0)]
    axis, c, gap = dips[(1, 0)]
    assert (axis, c) == (0, 1.0) and gap == pytest.approx(-0.1)
    slot = cut_parameters(trough, _states_with_foot_path(1, np.array([p0, p1])),
                          {(1, 0): (axis, c)})[:, 1]
    assert slot[3] == pytest.approx(CUT_MARGIN, abs=1e-8)  # the ground's side, not the wall's
    # leaving where the wall is the higher side (y = 0.4: 0.15 m up inside, 0 beyond x = 2.5)
    out = _states_with_foot_path(1, np.array([[2.45, 0.4, 0.2], [2.55, 0.4, 0.05]]))
    assert edge_dips(trough, out)[(1, 0)][2] == pytest.approx(0.125 - 0.15)


def test_segments_above_the_edge_or_not_crossing_it_have_no_dip():
    over = _states_with_foot_path(0, np.array([[0.58, 0.0, 0.05], [0.66, 0.0, 0.16]]))
    assert edge_dips(STEP, over) == {}
    on_top = _states_with_foot_path(0, np.array([[0.7, 0.0, 0.1], [0.8, 0.0, 0.1]]))
    assert edge_dips(STEP, on_top) == {}


def test_a_held_foothold_stands_where_the_contact_frame_is_its_faces_own():
    from ciplan.refinement.footholds import FRAME_TILT, frame_margin

    for height in (0.1, 0.2, -0.1):
        step = Terrain((Box(x=(0.6, 10.0), height=height),), "step")
        for line, face in ((0.63, 1.0), (0.6, -1.0)):  # beside the top's edge, before the step
            margin = frame_margin(step, 0, line, 0.0)
            assert 0.015 < margin < 0.03

            def lean(terrain, x):
                normal = terrain.normal(np.array(x), np.array(0.0))
                return abs(normal[0] / normal[2])  # the frame's slope; the faces' is 0

            assert lean(step, line + face * margin) == pytest.approx(FRAME_TILT, rel=0.02)
            assert lean(step, line + face * 0.004) > 1.0  # 4 mm from the edge: past 45°
    gentle = Terrain((Ramp(x=(0.6, 3.0), height=(0.0, 0.42)),), "ramp")  # 10°: slope 0.175
    assert 0.0 < frame_margin(gentle, 0, 0.6, 0.0) < 0.006


def test_a_round_foot_is_held_away_from_the_foot_of_a_step_and_from_a_leaning_frame():
    from ciplan.refinement.footholds import frame_margin, is_valley

    assert is_valley(STEP, 0, 0.6, 0.0)  # the floor meets the rising ramp
    assert not is_valley(STEP, 0, 0.63, 0.0)  # the ramp meets the top: a convex edge
    modes = np.ones((2, 4))
    states = np.zeros((LAYOUT.nx, 3))
    row = LAYOUT.foot(1, LAYOUT.foot_position).start
    states[row] = 0.5  # RH on the floor before the step
    lb, ub = foothold_bounds(STEP, states, modes, max_slope=0.7, edge_margin=0.03)
    assert ub[row, 1] == pytest.approx(0.57)
    states[row] = 0.7  # on the top: the convex edge needs no foot radius, but the frame's
    lb, ub = foothold_bounds(STEP, states, modes, max_slope=0.7, edge_margin=0.03)
    assert lb[row, 1] == pytest.approx(0.63 + frame_margin(STEP, 0, 0.63, 0.0))
    assert 0.63 + 0.015 < lb[row, 1] < 0.63 + 0.03


def test_a_stance_over_a_gap_is_held_on_the_nearest_ground_within_reach():
    """A 0.2 m gap from x = 0.7 (1.5 m deep, 3 cm edge ramps). With the base 0.48 m up, ANYmal
    C's feet reach down to 0.48 − 0.81 m: a stance over the gap's bottom is moved to the
    ground beyond the nearer edge; with no depth limit it stays on the bottom."""
    from ciplan.robots import load_robot
    from ciplan.terrain import gap

    terrain = Terrain((gap(x=(0.7, 0.9)),), "gap")
    lowest = 0.48 - load_robot("anymal_c").foot_reach
    assert -0.4 < lowest < -0.3
    assert foothold_cell(terrain, 0.76, 0.1, 0.7, lowest) == ((-math.inf, 0.7), (-math.inf, math.inf))
    assert foothold_cell(terrain, 0.86, 0.1, 0.7, lowest) == ((0.9, math.inf), (-math.inf, math.inf))
    assert foothold_cell(terrain, 0.76, 0.1, 0.7) == ((0.73, 0.87), (-math.inf, math.inf))
    assert foothold_cell(terrain, 0.5, 0.1, 0.7, lowest) == ((-math.inf, 0.7), (-math.inf, math.inf))


def test_only_a_held_solve_stopped_at_its_cap_close_to_feasible_is_continued():
    from ciplan.refinement.problem import NEARLY_FEASIBLE, _nearly_feasible
    from ciplan.transcription.nlp import SolveStats

    def stats(status, worst):
        return SolveStats(name="MR", status=status, success=False, iterations=400, objective=1.0,
                          build_time=0.0, solve_time=1.0, function_time=0.5, costs={},
                          violations={"dynamics": {"value": worst, "where": "k=3"}})

    assert _nearly_feasible(stats("Maximum_Iterations_Exceeded", 5e-6))
    assert not _nearly_feasible(stats("Maximum_Iterations_Exceeded", 10 * NEARLY_FEASIBLE))
    assert not _nearly_feasible(stats("Infeasible_Problem_Detected", 5e-6))


def _start_standing_at(feet_x, forces):
    """A start (X, U) of len(forces) steps: feet at ``feet_x``, 2 cm above the ground, pushing
    with ``forces`` (steps, 4, 3), N."""
    n_steps = len(forces)
    X = np.zeros((LAYOUT.nx, n_steps + 1))
    U = np.zeros((LAYOUT.nu, n_steps))
    for i in range(4):
        position = LAYOUT.foot(i, LAYOUT.foot_position)
        X[position.start], X[position.start + 2] = feet_x[i], 0.02
        U[LAYOUT.foot(i, LAYOUT.foot_force)] = forces[:, i].T
    return X, U


def test_a_start_carries_its_forces_on_the_stance_feet_of_its_schedule_within_their_pyramids():
    from ciplan.refinement.problem import _carry_forces_by_stance_feet
    from ciplan.robots import load_robot

    robot = load_robot("anymal_c")
    step = Terrain((Box(x=(0.6, 10.0), height=0.15),), "step")
    modes = np.ones((6, 4))
    modes[2:4, [0, 3]] = 0.0  # LH and RF swing on steps 2 and 3
    rng = np.random.default_rng(0)
    forces = rng.normal(0.0, 40.0, (6, 4, 3)) + [0.0, 0.0, 120.0]
    # LF on the step's steep edge ramp (x 0.6-0.63): its force must turn into that pyramid
    X, U = _start_standing_at([-0.3, -0.3, 0.61, 0.4], forces)
    _carry_forces_by_stance_feet(X, U, modes, robot, step)
    for k in range(6):
        for i in range(4):
            force = U[LAYOUT.foot(i, LAYOUT.foot_force), k]
            foot = X[LAYOUT.foot(i, LAYOUT.foot_position), k + 1]
            if modes[k, i] < 0.5:
                np.testing.assert_array_equal(force, 0.0)
                continue
            assert foot[2] == pytest.approx(float(step.height(foot[0], foot[1])))
            t1, t2, n = step.frame(foot[0], foot[1])
            assert -1e-9 <= n @ force <= robot.max_normal_force + 1e-9
            assert max(abs(t1 @ force), abs(t2 @ force)) <= robot.mu * (n @ force) + 1e-9
    # on level ground, with forces well inside the pyramids, each step's total force is kept
    gentle = np.tile([5.0, -3.0, 120.0], (6, 4, 1))
    X, U = _start_standing_at([-0.3, -0.3, 0.4, 0.4], gentle)
    _carry_forces_by_stance_feet(X, U, modes, robot, step)
    totals = sum(U[LAYOUT.foot(i, LAYOUT.foot_force)] for i in range(4))
    np.testing.assert_allclose(totals, np.tile([[20.0], [-12.0], [480.0]], (1, 6)), atol=1e-9)
