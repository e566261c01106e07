"""Single-rigid-body (SRB) quadruped model, eqs. (1)-(6) of the paper."""

from ciplan.model.rotations import euler_rate_matrix, rotation_matrix
from ciplan.model.srb import SRBModel, StateLayout

__all__ = ["SRBModel", "StateLayout", "euler_rate_matrix", "rotation_matrix"]
