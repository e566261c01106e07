"""Stage MR on a problem small enough to reason about: ANYmal C standing in place for 0.4 s
(10 steps). What the math says: a foot whose mode is 0 carries no force (big-M gating of
(27)); a foot whose mode is 1 ends its step on the ground and at rest ((28), (29)); after the
ε continuation every mode satisfies z(1 − z) ≤ ε (31); the fixed-mode re-solve returns the
rounded modes exactly, with the same physics."""

import numpy as np
import pytest

from ciplan.goal import make_goal
from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.plan import plan_from_trajectories
from ciplan.refinement import refine
from ciplan.refinement.problem import RefinementProblem
from ciplan.robots import load_robot
from ciplan.settings import PlannerSettings
from ciplan.terrain import FlatGround
from ciplan.verify import verify

LH, RH, LF, RF = range(4)


@pytest.fixture(scope="module")
def setup():
    robot = load_robot("anymal_c")
    model = SRBModel(robot)
    return model, model.nominal_state(), make_goal(0.0, 0.0, 0.0, horizon=0.4), {}


def run(setup, settings: PlannerSettings, **kwargs):
    model, x0, goal, problems = setup
    return refine(model, FlatGround(), x0, goal, None, settings.refinement, settings.costs,
                  settings.solver, problems=problems, **kwargs)


def as_plan(setup, result):
    model, _, goal, _ = setup
    return plan_from_trajectories(result.times, result.states, result.inputs, result.modes,
                                  robot=model.robot.summary(), goal=goal.model_dump(),
                                  terrain=FlatGround().describe())


def normal_forces(result) -> np.ndarray:
    return result.inputs[:, LAYOUT.foot_force].reshape(-1, 4, 3)[..., 2]


def test_big_m_gates_force_gap_and_slip_by_the_modes(setup):
    modes = np.ones((10, 4))
    modes[2:8, LF] = 0.0  # LF swings for 6 steps (0.24 s)
    result = run(setup, PlannerSettings(), given_modes=modes)
    assert result.success
    forces = normal_forces(result)
    assert np.abs(forces[2:8, LF]).max() < 1e-6  # f_N ≤ M_f z = 0 in swing
    weight = setup[0].robot.weight
    np.testing.assert_allclose(forces[2:8].sum(axis=1), weight, rtol=0.05)  # three feet carry it
    feet = result.states[:, LAYOUT.foot_position].reshape(-1, 4, 3)
    velocities = result.states[:, LAYOUT.foot_velocity].reshape(-1, 4, 3)
    stance_ends = np.flatnonzero(modes[:, LF] == 1) + 1  # φ(k+1) ≤ M_φ (1 − z(k)) = 0
    assert np.abs(feet[stance_ends, LF, 2]).max() < 1e-6
    assert np.abs(velocities[stance_ends, LF, :2]).max() < 1e-6
    report = verify(as_plan(setup, result))
    assert report.passed, report.summary_line()


def test_epsilon_continuation_ends_with_nearly_binary_modes(setup):
    settings = PlannerSettings()
    result = run(setup, settings)  # from z = 0.5 everywhere
    assert result.success
    epsilon = settings.refinement.epsilons[-1]
    relaxed = result.modes
    assert (relaxed * (1 - relaxed)).max() <= epsilon + 1e-8  # (31)
    # standing still gains nothing from a swing and pays for the switches: all stance
    np.testing.assert_allclose(relaxed, 1.0, atol=2 * epsilon)


def test_fixed_mode_rows_handed_over_as_bounds_solve_the_same_problem(setup):
    """With the modes fixed, the gated rows that bound one variable go to IPOPT as bounds
    (solver.row_bounds); the plan is the one solved with every row a row."""
    modes = np.ones((10, 4))
    modes[2:8, LF] = 0.0
    base = PlannerSettings()
    rows = base.model_copy(update={"solver": base.solver.model_copy(update={"row_bounds": "never"})})
    model, x0, goal, _ = setup
    results = [refine(model, FlatGround(), x0, goal, None, settings.refinement, settings.costs,
                      settings.solver, problems={}, given_modes=modes)
               for settings in (rows, base)]
    assert all(result.success for result in results)
    assert [results[0].stages[-1].rows_as_bounds, results[1].stages[-1].rows_as_bounds > 100] \
        == [0, True]
    assert results[1].stages[-1].objective == pytest.approx(results[0].stages[-1].objective,
                                                            rel=1e-6)
    # the same optimum: the objective agrees to 1e-6. The states were compared to 1e-4 until
    # friction became the pyramid inside the cone (contact.FRICTION_FACES); since then the
    # two solves differ by 2.1e-4 m/s in the swinging foot's velocity, also with IPOPT's tol
    # at 1e-9 (objectives then equal to 1e-9): a flat direction of the optimum, not solver
    # slack. So the motion is compared to 1e-3 (loosened from 1e-4, measured)
    np.testing.assert_allclose(results[1].states, results[0].states, atol=1e-3)
    assert verify(as_plan(setup, results[1])).passed


def test_fixed_mode_resolve_returns_the_rounded_modes(setup):
    base = PlannerSettings()
    settings = base.model_copy(update={"refinement": base.refinement.model_copy(
        update={"fixed_mode_resolve": "always"})})
    result = run(setup, settings)
    assert [s.name for s in result.stages][-1] == "MR (modes fixed)" and result.success
    assert set(np.unique(result.modes)) <= {0.0, 1.0}
    report = verify(as_plan(setup, result))
    assert report.passed, report.summary_line()
    forces = normal_forces(result)
    assert np.abs(forces[result.modes == 0]).max(initial=0.0) < 1e-6


def test_fix_modes_sets_and_frees_the_mode_bounds(setup):
    model, x0, goal, _ = setup
    settings = PlannerSettings()
    problem = RefinementProblem(model, FlatGround(), goal.horizon, settings.refinement,
                                settings.costs, settings.solver)
    modes = np.ones((problem.n_steps, 4))
    modes[3:8, RH] = 0.0
    problem.fix_modes(modes)
    lb, ub = problem.builder.bounds("Z")
    np.testing.assert_array_equal(lb, modes.T)
    np.testing.assert_array_equal(ub, modes.T)
    problem.fix_modes(None)
    lb, ub = problem.builder.bounds("Z")
    np.testing.assert_array_equal(lb[:, [0, -1]], 1.0)  # stance at the ends
    np.testing.assert_array_equal(lb[:, 1:-1], 0.0)
    np.testing.assert_array_equal(ub, 1.0)


def test_md_to_mr_hand_off_turns_the_discovered_motion_into_a_valid_schedule(setup):
    """A discovery solution in which LF is lifted 5 cm and unloaded at the knots of
    t = 0.64 .. 0.96 s: the refinement starts from the schedule with LF in swing on exactly
    the steps that end with the foot up (15 .. 23), all else stance; the plan's stored MD
    pattern marks LF unloaded on the steps that start unloaded (16 .. 24)."""
    from ciplan.pipeline import discovery_contact
    from ciplan.refinement.problem import initial_modes
    from ciplan.testing import standing_forces
    from ciplan.transcription.splines import HermiteSpline, Trajectory

    model, x0, _, _ = setup
    knots = np.linspace(0.0, 2.0, 51)
    states = np.tile(x0, (51, 1))
    inputs = np.zeros((51, LAYOUT.nu))
    inputs[:, LAYOUT.foot_force] = standing_forces(model.robot, x0).ravel()
    lifted = slice(16, 25)
    states[lifted, LAYOUT.foot(LF, LAYOUT.foot_position).start + 2] = 0.05
    inputs[lifted, LAYOUT.foot(LF, LAYOUT.foot_force)] = 0.0
    discovery = Trajectory(HermiteSpline(knots, states, np.zeros_like(states)),
                           HermiteSpline(knots, inputs, np.zeros_like(inputs)))
    settings = PlannerSettings()
    times = np.linspace(0.0, 2.0, 51)  # the MR grid of a 2 s horizon (0.04 s steps)
    modes = initial_modes(discovery, times, model.robot, settings.refinement, FlatGround(),
                          settings.costs.swing_height)
    expected = np.ones((50, 4))
    expected[15:24, LF] = 0.0
    np.testing.assert_array_equal(modes, expected)
    pattern = discovery_contact(discovery, times, model.robot, settings)
    expected[15:24, LF], expected[16:25, LF] = 1.0, 0.0
    np.testing.assert_array_equal(pattern, expected)


@pytest.mark.parametrize("horizon, fixed_modes", [(2.0, True), (0.4, False)])
def test_blockwise_derivatives_equal_casadis_own_on_mr(setup, horizon, fixed_modes):
    """MR's problems (the fixed trot's of 2 s, a relaxed one) built blockwise hand IPOPT the
    derivatives CasADi derives from the whole NLP, to 1e-12 (the dynamics and the kinematic
    box as blocks)."""
    from tests.test_nlp_builder import assert_derivatives_equal_casadis

    model = setup[0]
    settings = PlannerSettings()
    solver = settings.solver.model_copy(update={"blockwise_derivatives": "always"})
    problem = RefinementProblem(model, FlatGround(), horizon, settings.refinement,
                                settings.costs, solver, fixed_modes=fixed_modes)
    builder = problem.builder
    blocks = {builder._groups[i].name for i in builder.blocks}
    assert {"dynamics", "kinematic_box"} <= blocks
    assert_derivatives_equal_casadis(builder, points=2, parameters=builder._parameter_vector())


def test_blockwise_fixed_trot_has_the_whole_builds_bits(setup):
    """The fixed trot's problem of 2 s (the default, blockwise) hands IPOPT derivatives with
    the same bits as the same problem derived whole, so the plans are the same."""
    from tests.test_nlp_builder import assert_same_bits

    model = setup[0]
    settings = PlannerSettings()
    problems = [RefinementProblem(model, FlatGround(), 2.0, settings.refinement, settings.costs,
                                  settings.solver.model_copy(update={"blockwise_derivatives": mode}),
                                  fixed_modes=True).builder for mode in ("fixed_modes", "never")]
    assert problems[0].blocks and not problems[1].blocks
    assert_same_bits(*problems)
