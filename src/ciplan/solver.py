"""IPOPT options of every solve, from ``SolverSettings`` (one place for both stages)."""

from __future__ import annotations

from ciplan.settings import SolverSettings

MUMPS_SCALING = {"auto": 77, "none": 0, "iterative": 7, "rigorous": 8}
"""MUMPS ICNTL(8) code of each ``solver.mumps_scaling`` choice."""

MUMPS_PERMUTING_SCALING = {"auto": 7, "off": 0}
"""MUMPS ICNTL(6) code of each ``solver.mumps_permuting_scaling`` choice."""

MUMPS_ORDERING = {"metis": 5, "amd": 0, "auto": 7}
"""MUMPS ICNTL(7) code of each ``solver.linear_solver_ordering`` choice."""

CONSTRAINT_REGULARIZATION = 1e-6
"""IPOPT's ``jacobian_regularization_value`` where ``solver.constraint_regularization``
applies: the constraint block of every KKT matrix gets −δ_c with δ_c = 1e-6·μ^0.25
(IPOPT's exponent). On the fixed trots of the seven speed goals 1e-6 to 1e-4 took 167–176
IPOPT iterations in all (docs/speed.md), 3e-7 took 244 and IPOPT's default 1e-8 282 (267
without perturb_always_cd)."""


INTERMEDIATE_TOLERANCES = {
    "loose": {"tol": 1e-3, "constr_viol_tol": 1e-4, "compl_inf_tol": 1e-3},
    "coarse": {"tol": 1e-2, "constr_viol_tol": 1e-3, "compl_inf_tol": 1e-2},
    "final": {}}
"""IPOPT tolerances of a solve whose solution only starts the next solve of a continuation,
by ``solver.intermediate_tolerance`` ("final": none, the final ones); the last solve of each
stage keeps the final ones, and the verifier judges only the plan."""


def intermediate_options(solver: SolverSettings) -> dict:
    """IPOPT overrides of a solve whose solution only starts the next one (empty: the final
    tolerances), see ``solver.intermediate_tolerance``."""
    return dict(INTERMEDIATE_TOLERANCES[solver.intermediate_tolerance])


def ipopt_options(solver: SolverSettings, modes_fixed: bool = False, refinement: bool = False,
                  **overrides) -> dict:
    """The build options of a problem solved with ``solver`` (``NLPBuilder.build``: nlpsol
    options, ``row_bounds``, ``blockwise``, ``derivative_cache`` and ``derivative_compiler``), IPOPT options
    replaced by ``overrides``; ``modes_fixed``: the problem's contact modes are fixed (MR's
    fixed-mode problem), ``refinement``: the problem is one of MR's (relaxed or with fixed
    modes), see ``solver.row_bounds``, ``solver.constraint_regularization`` and
    ``solver.refinement_on_demand``."""
    options = {"max_iter": solver.max_iterations, "max_wall_time": solver.max_wall_time,
               "tol": solver.tolerance, "constr_viol_tol": solver.constraint_tolerance,
               "mumps_pivot_order": MUMPS_ORDERING[solver.linear_solver_ordering],
               "mumps_scaling": MUMPS_SCALING[solver.mumps_scaling],
               "mumps_permuting_scaling": MUMPS_PERMUTING_SCALING[solver.mumps_permuting_scaling],
               "mu_strategy": solver.mu_strategy, "nlp_scaling_method": solver.nlp_scaling,
               "print_level": solver.print_level, "sb": "yes"}
    refinement = refinement or modes_fixed
    if applies(solver.constraint_regularization, modes_fixed, refinement):
        options |= {"perturb_always_cd": "yes",
                    "jacobian_regularization_value": CONSTRAINT_REGULARIZATION}
    if applies(solver.refinement_on_demand, modes_fixed, refinement):
        options["min_refinement_steps"] = 0
    options.update(overrides)
    return {"ipopt": options, "row_bounds": applies(solver.row_bounds, modes_fixed, refinement),
            "blockwise": applies(solver.blockwise_derivatives, modes_fixed, refinement),
            "derivative_cache": solver.derivative_cache,
            "derivative_compiler": solver.derivative_compiler}


def applies(scope: str, modes_fixed: bool, refinement: bool = False) -> bool:
    """Whether a lever with scope "always", "refinement", "fixed_modes" or "never" acts on a
    problem (whose contact modes are fixed or not; one of MR's or not)."""
    return (scope == "always" or (refinement and scope == "refinement")
            or (modes_fixed and scope == "fixed_modes"))


def warm_start_options(mu_init: float) -> dict:
    """IPOPT overrides of a solve warm-started from the primal-dual solution of the last one,
    with barrier parameter ``mu_init`` (small: the start is already near an optimum)."""
    return {"warm_start_init_point": "yes", "mu_init": mu_init,
            "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6}
