"""Stage MD pieces that need no solve: the periodic initialization and the cost gates."""

import casadi as ca
import numpy as np
import pytest

from ciplan.contact import relaxed_log_barrier, smooth_step
from ciplan.discovery.initialization import knot_count, periodic_initial_guess
from ciplan.goal import make_goal
from ciplan.model import SRBModel
from ciplan.model.srb import LAYOUT
from ciplan.robots import load_robot
from ciplan.settings import DiscoverySettings


@pytest.fixture(scope="module")
def model():
    return SRBModel(load_robot("anymal_c"))


def _guess(model, goal, seed=0):
    settings = DiscoverySettings()
    knots = np.linspace(0, goal.horizon, knot_count(goal.horizon, settings) + 1)
    return knots, periodic_initial_guess(model, model.nominal_state(), goal, knots, settings, seed)


def test_pattern_alternates_and_is_shifted_by_one_knot_between_diagonal_pairs(model):
    goal = make_goal(1.0, 0.0, 0.0, 2.0)
    knots, guess = _guess(model, goal)
    mid = 0.5 * (knots[:-1] + knots[1:])
    forces = guess.input(mid)[:, LAYOUT.foot_force].reshape(len(mid), 4, 3)[..., 2]
    bump = DiscoverySettings().init_force_bump * model.robot.weight
    # each interval bulges by ±bump, alternating, in phase within a diagonal pair
    np.testing.assert_allclose(np.abs(forces), bump, rtol=1e-3)
    assert np.all(np.sign(forces[1:]) == -np.sign(forces[:-1]))
    lh, rh, lf, rf = forces.T
    np.testing.assert_allclose(lh, rf, atol=1e-2)
    np.testing.assert_allclose(rh, lf, atol=1e-2)
    np.testing.assert_allclose(lh[1:], rh[:-1], atol=1e-2)  # shifted by one knot
    assert np.all(np.sign(lh) == -np.sign(rh))  # the two diagonal pairs alternate
    # the foot height bulges in anti-phase with the force (a foot rises while unloaded)
    heights = guess.state(mid)[:, LAYOUT.foot_position].reshape(len(mid), 4, 3)[..., 2]
    assert np.all(np.sign(heights[:, 0]) == -np.sign(lh))


def test_commanded_quantities_interpolate_linearly_and_the_pattern_ignores_the_goal(model):
    goal_a = make_goal(1.0, 0.5, 0.3, 2.0)
    goal_b = make_goal(-0.4, 0.2, None, 2.0)
    knots, guess_a = _guess(model, goal_a)
    _, guess_b = _guess(model, goal_b)
    X = guess_a.state(knots)
    np.testing.assert_allclose(X[:, 0], knots / 2.0 * 1.0, atol=5e-3)
    np.testing.assert_allclose(X[:, 1], knots / 2.0 * 0.5, atol=5e-3)
    np.testing.assert_allclose(X[:, 3], knots / 2.0 * 0.3, atol=5e-3)
    force = LAYOUT.foot_force
    np.testing.assert_allclose(guess_a.input(knots)[:, force], guess_b.input(knots)[:, force])
    np.testing.assert_allclose(guess_a.input_spline.slopes, guess_b.input_spline.slopes)


def test_noise_is_seeded(model):
    goal = make_goal(1.0, 0.0, 0.0, 2.0)
    knots, first = _guess(model, goal, seed=3)
    _, again = _guess(model, goal, seed=3)
    _, other = _guess(model, goal, seed=4)
    np.testing.assert_array_equal(first.state(knots), again.state(knots))
    assert np.abs(first.state(knots)[1:] - other.state(knots)[1:]).max() > 0


def test_smooth_step_and_relaxed_barrier():
    x = ca.SX.sym("x")
    step = ca.Function("g", [x], [smooth_step(x, 5.0, 3.0)])
    assert float(step(0.0)) == pytest.approx(0.5 + 0.5 * np.tanh(-3.0))
    assert float(step(15.0)) == pytest.approx(0.5)
    assert float(step(100.0)) > 0.999
    barrier = ca.Function("B", [x], [relaxed_log_barrier(x, 0.05)])
    assert float(barrier(0.2)) == pytest.approx(-np.log(0.2))
    # value and slope continuous at δ, finite below zero
    eps = 1e-7
    assert float(barrier(0.05 - eps)) == pytest.approx(float(barrier(0.05 + eps)), abs=1e-5)
    slope_below = (float(barrier(0.05 - eps)) - float(barrier(0.05 - 3 * eps))) / (2 * eps)
    assert slope_below == pytest.approx(-1 / 0.05, rel=1e-3)
    assert np.isfinite(float(barrier(-1.0)))


def test_main_sub_stage_solves_are_capped_off_level_ground(model):
    """The preliminary cap everywhere; the main sub-stage's own cap off level ground only."""
    from ciplan.discovery.problem import DiscoveryProblem
    from ciplan.settings import PlannerSettings
    from ciplan.terrain import FlatGround, Ramp, Terrain

    settings = PlannerSettings()
    ramp = Terrain((Ramp(x=(0.3, 1.0), along="x", height=(0.0, 0.1)),), "ramp")
    caps = {}
    for name, terrain in (("flat", FlatGround()), ("ramp", ramp)):
        for preliminary in (True, False):
            problem = DiscoveryProblem(model, terrain, 0.5, settings.discovery, settings.costs,
                                       settings.solver, preliminary)
            caps[name, preliminary] = problem.builder._options["ipopt"]["max_iter"]
    discovery = settings.discovery
    assert caps["flat", True] == caps["ramp", True] == discovery.preliminary_max_iterations
    assert caps["flat", False] == settings.solver.max_iterations
    assert caps["ramp", False] == discovery.main_max_iterations_off_level


@pytest.mark.parametrize("preliminary", [True, False])
def test_blockwise_derivatives_equal_casadis_own_on_md(model, preliminary):
    """MD's problems built blockwise (``solver.blockwise_derivatives = "always"``: the
    conditions on the collocation points as blocks, the collocation in the SX graph) hand
    IPOPT the derivatives CasADi derives from the whole NLP, to 1e-12."""
    from ciplan.discovery.problem import DiscoveryProblem
    from ciplan.settings import PlannerSettings
    from ciplan.terrain import FlatGround
    from tests.test_nlp_builder import assert_derivatives_equal_casadis

    settings = PlannerSettings()
    solver = settings.solver.model_copy(update={"blockwise_derivatives": "always"})
    problem = DiscoveryProblem(model, FlatGround(), 0.5, settings.discovery, settings.costs,
                               solver, preliminary)
    builder = problem.builder
    assert "friction_pyramid" in {builder._groups[i].name for i in builder.blocks}
    assert_derivatives_equal_casadis(builder, points=2, parameters=builder._parameter_vector())
