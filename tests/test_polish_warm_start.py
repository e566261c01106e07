"""The polish's warm start from a solution with other RK4 substeps (primal and multipliers)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

pytestmark = pytest.mark.sim
pytest.importorskip("pinocchio")
pytest.importorskip("ciplan.sim")

from ciplan.polish import PolishSettings, polishing_problems
from ciplan.polish.accuracy import ForwardDynamics
from ciplan.polish.problem import Schedule, moved_gap_multipliers
from ciplan.testing import standing_plan


@pytest.fixture(scope="module")
def standing():
    """The standing plan's problem factory, its forward dynamics and its solution with two
    RK4 substeps (forces held: the multipliers' warm start is built for that model only)."""
    problem, symbolic, _ = polishing_problems(standing_plan("anymal_c", horizon=0.4, dt=0.04),
                                           PolishSettings(stance_contact="held"))
    solution = problem(2, PolishSettings(stance_contact="held")).solve()
    assert solution.stats["success"], solution.stats
    return problem, ForwardDynamics(symbolic), solution


def _lagrangian_gradient(problem, w, multipliers):
    """∇_w (f + λ_gᵀ g + λ_wᵀ w) of the problem's NLP at w (CasADi's sign convention)."""
    functions = problem.structured.derivative_functions("ipopt")
    _, jacobian = functions["jac_g"](w, [])
    _, gradient = functions["grad_f"](w, [])
    rows, bounds = multipliers
    return (np.asarray(gradient).ravel() + np.asarray(ca.mtimes(jacobian.T, ca.DM(rows))).ravel()
            + bounds)


def test_warm_start_of_the_same_problem_is_its_solution(standing):
    """From a solution with the same substeps, the start is the solution and the multipliers
    the solver's, those of the RK4 rows recovered from the stationarity in the stage
    accelerations and the inner states alone."""
    problem, dynamics, solution = standing
    same = problem(2, PolishSettings(stance_contact="held"))
    start, (rows, bounds) = same.warm_start_from(solution, dynamics)
    rows_solver, bounds_solver = solution.multipliers
    q, _, torque, _ = same.unpack(start)
    np.testing.assert_allclose(q, solution.q, atol=1e-12)
    np.testing.assert_allclose(torque, solution.torque, atol=1e-12)
    scale = np.abs(rows_solver).max()
    assert np.abs(rows - rows_solver).max() < 1e-6 * scale
    np.testing.assert_allclose(bounds, bounds_solver, atol=1e-12)


def test_warm_start_with_more_substeps_is_stationary_inside_the_intervals(standing):
    """With four substeps from two, the Lagrangian's gradient in every stage acceleration and
    every state inside an interval is zero (the multipliers of the new RK4 rows make it so);
    at the nodes and inputs it is small against the multipliers."""
    problem, dynamics, solution = standing
    finer = problem(4, PolishSettings(stance_contact="held"))
    start, multipliers = finer.warm_start_from(solution, dynamics)
    gradient = _lagrangian_gradient(finer, start, multipliers)
    layout, n = finer.layout, finer.n
    states = np.arange(n * 4 + 1)
    inner = layout.state(states[states % 4 != 0]).ravel()
    accelerations = layout.acceleration(np.arange(n * 4)).ravel()
    scale = np.abs(multipliers[0]).max()
    assert np.abs(gradient[accelerations]).max() < 1e-9 * scale
    assert np.abs(gradient[inner]).max() < 1e-9 * scale
    nodes = layout.state(states[4::4]).ravel()
    assert np.abs(gradient[nodes]).max() < 0.05 * scale


def test_warm_started_solve_converges(standing):
    problem, dynamics, solution = standing
    finer = problem(4, PolishSettings(stance_contact="held"))
    start, multipliers = finer.warm_start_from(solution, dynamics)
    warm = finer.solve(initial=start, multipliers=multipliers)
    assert warm.stats["success"], warm.stats


def test_swing_clearance_multipliers_move_to_the_swings_middle():
    """A swing of foot 1 over intervals 1-3: its middle in time, 2.5 intervals, is state 5
    with two substeps and state 10 with four, where its clearance's multiplier goes; another
    gap multiplier (node 1, the swing's lift-off) stays at its node."""
    stance = np.ones((5, 4), bool)
    stance[1:4, 1] = False
    schedule = Schedule.from_plan(stance, np.zeros((6, 4, 3)))
    gaps = np.zeros((4, 11))
    gaps[1, 5] = -3.0   # the middle of the swing, two substeps
    gaps[1, 2] = -1.0   # node 1
    moved = moved_gap_multipliers(schedule, gaps, 2, 4)
    assert [state for state, foot in schedule.mid_swing_states(4) if foot == 1] == [10]
    expected = np.zeros((4, 21))
    expected[1, 10] = -3.0
    expected[1, 4] = -1.0
    np.testing.assert_allclose(moved, expected)
