"""Stage MR, motion refinement with relaxed integer contact modes (paper Sec. V-B)."""

from ciplan.refinement.problem import RefinementProblem, RefinementResult, refine

__all__ = ["RefinementProblem", "RefinementResult", "refine"]
