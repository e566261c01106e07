"""The polish's integration error estimate and its choice of RK4 substeps."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.sim
pytest.importorskip("pinocchio")
pytest.importorskip("ciplan.sim")

from ciplan.polish.accuracy import ForwardDynamics, integrate, integration_error, substeps_for
from ciplan.polish.model import SymbolicRobot, full_robot


@pytest.fixture(scope="module")
def anymal():
    symbolic = SymbolicRobot(full_robot("anymal_c"))
    return symbolic, ForwardDynamics(symbolic)


def _motion(symbolic, count: int, seed: int = 0):
    """Random states near standing, torques and forces (polish coordinates)."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([[0.0, 0.0, 0.5], [0.1, 0.05, 0.02], symbolic.robot.standing])
    q = q + 0.05 * rng.normal(size=(count, 18))
    return (q, 0.3 * rng.normal(size=(count, 18)), 10 * rng.normal(size=(count, 12)),
            50 * rng.normal(size=(count, 12)))


def test_integration_is_the_transcriptions_rk4_step(anymal):
    """Each substep of `integrate` zeroes the polish's RK4 step residuals (defect and the four
    stages' equations of motion)."""
    from ciplan.polish.problem import rk4_step_function

    symbolic, dynamics = anymal
    q, qd, torque, force = _motion(symbolic, 3)
    result = integrate(dynamics, np.concatenate([q, qd], axis=1), torque, force, 0.04, 2)
    step = rk4_step_function(symbolic, 0.02)
    for k in range(3):
        for j in range(2):
            residual = np.array(step(result.states[k, j], result.states[k, j + 1], torque[k],
                                     force[k], result.accelerations[k, j].ravel()))
            assert np.abs(residual).max() < 1e-9


def test_rk4s_error_falls_with_its_fourth_order(anymal):
    """Twice the substeps, about a sixteenth of the error (against 64 substeps): the rule of
    :func:`substeps_for` and of the step-doubling estimate."""
    symbolic, dynamics = anymal
    q, qd, torque, force = _motion(symbolic, 4, seed=1)
    nodes = np.concatenate([q, qd], axis=1)

    def end(substeps):
        return integrate(dynamics, nodes, torque, force, 0.04, substeps).states[:, -1]

    reference = end(64)
    coarse, fine = (np.abs(end(m) - reference)[:, 18:].max() for m in (4, 8))
    assert 12 < coarse / fine < 20


def test_integration_error_of_an_exact_plan_is_rk4s(anymal):
    """`integration_error` of nodes made by RK4 with m substeps is 16/15 of their difference
    to RK4 with 2m substeps (step doubling)."""
    symbolic, dynamics = anymal
    q, qd, torque, force = _motion(symbolic, 1, seed=2)
    nodes = np.concatenate([q, qd], axis=1)
    coarse = integrate(dynamics, nodes, torque, force, 0.04, 4).states[0, -1]
    fine = integrate(dynamics, nodes, torque, force, 0.04, 8).states[0, -1]
    plan_q, plan_qd = np.stack([q[0], coarse[:18]]), np.stack([qd[0], coarse[18:]])
    error = integration_error(dynamics, plan_q, plan_qd, torque, force.reshape(1, 4, 3),
                              0.04, 4)
    np.testing.assert_allclose(error[0], [16 / 15 * np.abs(fine - coarse)[:18].max(),
                                          16 / 15 * np.abs(fine - coarse)[18:].max()],
                               rtol=1e-12)


@pytest.mark.parametrize("error, substeps, expected", [
    ((0.0, 0.0), 4, 5),            # at least one more
    ((1e-3, 2e-2 * 1.01), 4, 5),   # just above: one more
    ((1e-3, 2e-2 * 16), 4, 8),     # 16 × the tolerance: twice the substeps
    ((1e-3 * 16.5, 0.0), 4, 9),    # a little more than 16 ×: rounded up
    ((1e-3 * 1.9, 0.0), 4, 5),     # 1.9 × needs 4.70: five
])
def test_substeps_follow_rk4s_fourth_order(error, substeps, expected):
    assert substeps_for(np.array(error), (1e-3, 2e-2), substeps) == expected


def test_a_plan_above_the_integration_tolerance_is_polished_again_with_more_substeps():
    """A standing plan with a velocity tolerance no RK4 meets: solved with four substeps,
    then from that solution with the most substeps allowed, and verified."""
    from ciplan.polish import PolishSettings, polish_plan
    from ciplan.testing import standing_plan
    from ciplan.verify import verify

    settings = PolishSettings(integration_tolerance_velocity=1e-15, max_rk4_substeps=5)
    polished = polish_plan(standing_plan("anymal_c", horizon=0.4, dt=0.04), settings)
    stage = polished.stages[-1]
    assert [entry["rk4_substeps"] for entry in stage["solves"]] == [4, 5]
    assert stage["rk4_substeps"] == 5 and stage["success"]
    assert stage["iterations"] == sum(entry["iterations"] for entry in stage["solves"])
    report = verify(polished)
    assert report.passed, report.summary_line()


def test_constrained_dynamics_hold_the_stance_feet(anymal):
    """The reactions' dynamics (``stance_contact = "reactions"``): the equations of motion
    hold with the forces they return, the stance feet's sphere centres do not accelerate and
    the swing feet carry no force."""
    from ciplan.polish.accuracy import ConstrainedDynamics

    symbolic, _ = anymal
    q, qd, torque, _ = _motion(symbolic, 3, seed=5)
    stance = np.array([[1, 1, 1, 1], [1, 0, 0, 1], [0, 1, 1, 0]], bool)
    accelerations, forces = ConstrainedDynamics(symbolic)(q, qd, torque, stance)
    for k in range(3):
        generalized = np.asarray(symbolic.inverse_dynamics(
            q[k], qd[k], accelerations[k], forces[k].reshape(4, 3).T)).ravel()
        np.testing.assert_allclose(generalized, np.concatenate([np.zeros(6), torque[k]]),
                                   atol=1e-9 * np.abs(generalized).max())
        centres = np.asarray(symbolic.centre_accelerations(q[k], qd[k], accelerations[k])).T
        assert np.abs(centres[stance[k]]).max() < 1e-9
        assert np.all(forces[k].reshape(4, 3)[~stance[k]] == 0.0)


def test_integration_with_reactions_is_the_transcriptions_rk4_step(anymal):
    """Each substep of `integrate` with the reactions' dynamics zeroes the polish's RK4 step
    residuals with reactions (defect, equations of motion and the stance feet's sphere-centre
    accelerations, the swing feet's rows left out)."""
    from ciplan.polish.accuracy import ConstrainedDynamics
    from ciplan.polish.problem import rk4_step_function

    symbolic, _ = anymal
    q, qd, torque, _ = _motion(symbolic, 2, seed=6)
    stance = np.array([[1, 0, 0, 1], [1, 1, 1, 1]], bool)
    result = integrate(ConstrainedDynamics(symbolic), np.concatenate([q, qd], axis=1), torque,
                       stance, 0.04, 2)
    step = rk4_step_function(symbolic, 0.02, reactions=True)
    for k in range(2):
        held = np.tile(np.repeat(stance[k], 3), 4)  # the rows of the feet held, every stage
        for j in range(2):
            residual = np.array(step(result.states[k, j], result.states[k, j + 1], torque[k],
                                     result.forces[k, j].ravel(),
                                     result.accelerations[k, j].ravel())).ravel()
            assert np.abs(residual[:108]).max() < 1e-9
            assert np.abs(residual[108:][held]).max() < 1e-9
