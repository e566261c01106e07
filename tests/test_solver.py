"""IPOPT options from the solver settings: where the constraint regularization acts, and that a
regularized solve still meets the strict tolerances."""

import numpy as np
import pytest

from ciplan.settings import SolverSettings
from ciplan.solver import CONSTRAINT_REGULARIZATION, ipopt_options
from ciplan.transcription.nlp import NLPBuilder


@pytest.mark.parametrize(("scope", "modes_fixed", "regularized"), [
    ("fixed_modes", True, True), ("fixed_modes", False, False), ("always", False, True),
    ("never", True, False)])
def test_constraint_regularization_acts_where_its_setting_says(scope, modes_fixed, regularized):
    options = ipopt_options(SolverSettings(constraint_regularization=scope), modes_fixed)["ipopt"]
    assert (options.get("perturb_always_cd") == "yes") is regularized
    assert (options.get("jacobian_regularization_value") == CONSTRAINT_REGULARIZATION) is regularized


def test_an_override_wins_over_the_regularization():
    options = ipopt_options(SolverSettings(constraint_regularization="always"),
                            perturb_always_cd="no")["ipopt"]
    assert options["perturb_always_cd"] == "no"


def test_a_regularized_solve_of_dependent_rows_meets_the_strict_tolerances():
    """min (x−1)² + (y−2)² with x + y = 1 twice (a rank-deficient Jacobian, as the active set
    of a fixed gait): the optimum x = 0, y = 1, each row held to the constraint tolerance."""
    solver = SolverSettings(constraint_regularization="always")
    builder = NLPBuilder()
    x = builder.variable("x", 1)
    y = builder.variable("y", 1)
    builder.constraint("sum", x + y, lb=1.0, ub=1.0)
    builder.constraint("sum_again", 2 * x + 2 * y, lb=2.0, ub=2.0)
    builder.cost("distance", (x - 1) ** 2 + (y - 2) ** 2)
    builder.build(ipopt_options(solver))
    values, stats, _ = builder.solve("dependent rows", {})
    assert stats.success
    np.testing.assert_allclose([values["x"][0, 0], values["y"][0, 0]], [0.0, 1.0], atol=1e-6)
    assert max(v["value"] for v in stats.violations.values()) <= solver.constraint_tolerance


@pytest.mark.parametrize(("scope", "modes_fixed", "on_demand"), [
    ("fixed_modes", True, True), ("fixed_modes", False, False), ("always", False, True),
    ("never", True, False)])
def test_refinement_on_demand_acts_where_its_setting_says(scope, modes_fixed, on_demand):
    options = ipopt_options(SolverSettings(refinement_on_demand=scope), modes_fixed)["ipopt"]
    assert (options.get("min_refinement_steps") == 0) is on_demand
