"""IPOPT options from the solver settings: where the constraint regularization acts, and that a
regularized solve still meets the strict tolerances."""

import numpy as np
import pytest

from ciplan.settings import SolverSettings
from ciplan.solver import CONSTRAINT_REGULARIZATION, intermediate_options, ipopt_options
from ciplan.transcription.nlp import NLPBuilder


@pytest.mark.parametrize(("scope", "modes_fixed", "refinement", "regularized"), [
    ("fixed_modes", True, True, True), ("fixed_modes", False, True, False),
    ("refinement", False, True, True), ("refinement", True, True, True),
    ("refinement", False, False, False), ("always", False, False, True),
    ("never", True, True, False)])
def test_constraint_regularization_acts_where_its_setting_says(scope, modes_fixed, refinement,
                                                               regularized):
    options = ipopt_options(SolverSettings(constraint_regularization=scope), modes_fixed,
                            refinement)["ipopt"]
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


def _recorded_solves(monkeypatch) -> list[tuple[str, dict]]:
    """Replace IPOPT by a stand-in that records each solve's name and overrides and returns
    its start as the solution (converged), so a continuation runs without solving."""
    from ciplan.transcription.nlp import SolveStats

    solves = []

    def solve(builder, name, initial, multipliers=None, ipopt_overrides=None, monitor=None):
        solves.append((name, dict(ipopt_overrides or {})))
        stats = SolveStats(name=name, status="Solve_Succeeded", success=True, iterations=1,
                           objective=0.0, build_time=0.0, solve_time=0.0, function_time=0.0)
        values = {key: np.asarray(value, dtype=float) for key, value in initial.items()}
        return values, stats, {"lam_x": np.zeros(builder.n_variables),
                               "lam_g": np.zeros(builder.n_constraints)}

    monkeypatch.setattr(NLPBuilder, "solve", solve)
    return solves


def test_final_intermediate_tolerances_override_nothing():
    assert SolverSettings().intermediate_tolerance == "final"
    assert intermediate_options(SolverSettings()) == {}


@pytest.mark.parametrize(("choice", "tol", "constr_viol_tol"), [("loose", 1e-3, 1e-4),
                                                                 ("coarse", 1e-2, 1e-3)])
def test_intermediate_tolerances_of_each_choice(choice, tol, constr_viol_tol):
    options = intermediate_options(SolverSettings(intermediate_tolerance=choice))
    assert options == {"tol": tol, "constr_viol_tol": constr_viol_tol, "compl_inf_tol": tol}


def test_only_the_solves_that_start_another_are_loose(monkeypatch):
    """With 'loose', MD preliminary, MD main before its last weight and MR before its last ε
    get the intermediate tolerances; the last solve of each stage keeps the final ones; MD
    main's warm solves start at discovery.warm_start_mu."""
    from ciplan.discovery import discover
    from ciplan.goal import make_goal
    from ciplan.model import SRBModel
    from ciplan.refinement import refine
    from ciplan.robots import load_robot
    from ciplan.settings import settings_from_dict
    from ciplan.solver import INTERMEDIATE_TOLERANCES
    from ciplan.terrain import FlatGround

    solves = _recorded_solves(monkeypatch)
    settings = settings_from_dict({"solver": {"intermediate_tolerance": "loose"},
                                   "discovery": {"warm_start_mu": 1e-2}}, "test")
    model, terrain, goal = SRBModel(load_robot("anymal_c")), FlatGround(), make_goal(0.2, 0, 0, 0.6)
    x0 = model.nominal_state()
    problems: dict = {}
    md = discover(model, terrain, x0, goal, settings.discovery, settings.costs, settings.solver,
                  problems=problems)
    refine(model, terrain, x0, goal, md.trajectory, settings.refinement, settings.costs,
           settings.solver)
    names = [name for name, _ in solves]
    weights, epsilons = settings.discovery.w_contact, settings.refinement.epsilons
    assert len(names) == 1 + len(weights) + len(epsilons)
    last = {len(weights), len(names) - 1}  # MD main's last weight, MR's last ε
    (preliminary,) = [problem for key, problem in problems.items() if key[1]]
    options = [preliminary.builder._options["ipopt"] | solves[0][1],
               *(overrides for _, overrides in solves[1:])]
    for index, (name, overrides) in enumerate(zip(names, options)):
        loose = all(overrides.get(key) == value
                    for key, value in INTERMEDIATE_TOLERANCES["loose"].items())
        final = (overrides.get("tol", settings.solver.tolerance) == settings.solver.tolerance
                 and "compl_inf_tol" not in overrides
                 and overrides.get("constr_viol_tol", settings.solver.constraint_tolerance)
                 == settings.solver.constraint_tolerance)
        assert loose or final, name
        assert loose is (index not in last), name
        if 1 < index <= len(weights):
            assert overrides["mu_init"] == settings.discovery.warm_start_mu, name


def test_the_refinement_scope_regularizes_mr_and_not_md(monkeypatch):
    """constraint_regularization = 'refinement': MR's relaxed problem is regularized, MD's
    problems are not."""
    from ciplan.discovery import discover
    from ciplan.goal import make_goal
    from ciplan.model import SRBModel
    from ciplan.refinement import refine
    from ciplan.robots import load_robot
    from ciplan.settings import settings_from_dict
    from ciplan.terrain import FlatGround

    _recorded_solves(monkeypatch)
    settings = settings_from_dict({"solver": {"constraint_regularization": "refinement"}}, "test")
    model, terrain, goal = SRBModel(load_robot("anymal_c")), FlatGround(), make_goal(0.2, 0, 0, 0.6)
    x0 = model.nominal_state()
    md_problems: dict = {}
    mr_problems: dict = {}
    md = discover(model, terrain, x0, goal, settings.discovery, settings.costs, settings.solver,
                  problems=md_problems)
    refine(model, terrain, x0, goal, md.trajectory, settings.refinement, settings.costs,
           settings.solver, problems=mr_problems)
    for problems, regularized in ((md_problems, False), (mr_problems, True)):
        assert problems
        for problem in problems.values():
            options = problem.builder._options["ipopt"]
            assert (options.get("perturb_always_cd") == "yes") is regularized
