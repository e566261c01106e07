"""The planning task as both stages pose it: start, reference and goal.

The reference x_ref is the linear interpolation of the commanded quantities (base x, y and
yaw) from the start to the goal, and the robot standing on the terrain there
(``SRBModel.turned_stance_pose``: nominal stance, base height and attitude following the terrain).
It is one column per time point of ``N_REF`` rows: [base x, y, yaw, base v_x, v_y, yaw rate,
foot x-y of LH, RH, LF, RF, base z, pitch, roll]. The goal is one column of ``N_GOAL`` rows
(``goal_vector``). In a built NLP the task is parameters and bounds (``TaskParameters``), so
one built problem serves every goal of its horizon.
"""

from __future__ import annotations

import numpy as np

from ciplan.goal import Goal
from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.terrain import Terrain
from ciplan.transcription.nlp import NLPBuilder

N_REF = 17
N_GOAL = 7

TERMINAL_BOX_MARGIN = 1e-4
"""How far inside the goal's tolerances (m, rad) the optimizer's terminal box lies: plans often
end on the box's edge, and IPOPT meets bounds only to its constraint tolerance (1e-8), so
without the margin a plan could end a few nm outside the tolerance the user asked for."""


def reference_pose(model: SRBModel, x0: np.ndarray, goal: Goal, t: np.ndarray,
                   terrain: Terrain | None = None) -> dict:
    """Linear interpolation of the commanded base quantities, and the rates that go with it.

    Along the way the robot stands as ``SRBModel.turned_stance_pose`` puts it on the terrain
    (None: flat ground at height 0): the nominal stance turned with the base, its feet on the
    terrain, base height and attitude following them, so the reference follows steps and
    slopes without any task-specific knowledge.
    """
    horizon = goal.horizon
    s = np.clip(t / horizon, 0.0, 1.0)[:, None]
    start_xy = x0[LAYOUT.base_position][:2]
    start_yaw = x0[LAYOUT.base_euler][0]
    goal_yaw = goal.yaw if goal.yaw_commanded else start_yaw
    xy = start_xy + s * (np.array([goal.x, goal.y]) - start_xy)
    yaw = start_yaw + s[:, 0] * (goal_yaw - start_yaw)
    velocity_xy = np.tile((np.array([goal.x, goal.y]) - start_xy) / horizon, (len(t), 1))
    yaw_rate = np.full(len(t), (goal_yaw - start_yaw) / horizon)
    poses = [model.turned_stance_pose(xy[j], angle, terrain) for j, angle in enumerate(yaw)]
    feet = np.array([pose[2] for pose in poses])
    return {"xy": xy, "yaw": yaw, "velocity_xy": velocity_xy, "yaw_rate": yaw_rate,
            "feet_xy": feet[..., :2], "feet_z": feet[..., 2],
            "base_z": np.array([pose[0][2] for pose in poses]),
            "pitch_roll": np.array([pose[1][1:] for pose in poses])}


def reference_columns(model: SRBModel, x0: np.ndarray, goal: Goal, times: np.ndarray,
                      terrain: Terrain | None = None) -> np.ndarray:
    """The reference (N_REF, len(times)) for a task."""
    ref = reference_pose(model, x0, goal, times, terrain)
    return np.concatenate([ref["xy"], ref["yaw"][:, None], ref["velocity_xy"],
                           ref["yaw_rate"][:, None], ref["feet_xy"].reshape(-1, 8),
                           ref["base_z"][:, None], ref["pitch_roll"]], axis=1).T


def goal_vector(model: SRBModel, x0: np.ndarray, goal: Goal,
                terrain: Terrain | None = None) -> list[float]:
    """The goal as a parameter column: x, y, yaw, yaw commanded (0 or 1), and the standing base
    height (m), pitch and roll (rad) there (``SRBModel.turned_stance_pose``)."""
    ref = reference_pose(model, x0, goal, np.array([goal.horizon]), terrain)
    return [goal.x, goal.y, goal.yaw or 0.0, float(goal.yaw_commanded), float(ref["base_z"][0]),
            *map(float, ref["pitch_roll"][0])]


def set_terminal_box(builder: NLPBuilder, name: str, column: int, goal: Goal) -> None:
    """Terminal box (20)/(34) on base x-y (and yaw when commanded) as bounds of one state column."""
    lb, ub = builder.bounds(name)
    position_box = max(goal.position_tolerance - TERMINAL_BOX_MARGIN, 0.5 * goal.position_tolerance)
    yaw_box = max(goal.yaw_tolerance - TERMINAL_BOX_MARGIN, 0.5 * goal.yaw_tolerance)
    lb[0:2, column] = [goal.x - position_box, goal.y - position_box]
    ub[0:2, column] = [goal.x + position_box, goal.y + position_box]
    yaw_row = LAYOUT.base_euler.start
    if goal.yaw_commanded:
        lb[yaw_row, column] = goal.yaw - yaw_box
        ub[yaw_row, column] = goal.yaw + yaw_box
    else:
        lb[yaw_row, column], ub[yaw_row, column] = -np.inf, np.inf


class TaskParameters:
    """The task in a built NLP: the reference and goal parameters, the initial state and the
    terminal box as bounds of the state block ``X`` (its first and last columns).

    ``reference_times`` (s) are the columns of the reference parameter, one per sample of the
    transcription's running cost.
    """

    def __init__(self, builder: NLPBuilder, model: SRBModel, reference_times: np.ndarray):
        self.builder, self.model = builder, model
        self.reference_times = np.asarray(reference_times, dtype=float)
        self.reference = builder.parameter("reference", N_REF, len(self.reference_times))
        self.goal = builder.parameter("goal", N_GOAL, 1)

    def set(self, x0: np.ndarray, goal: Goal, terrain: Terrain) -> None:
        """Initial state and goal: bounds and parameters of the built NLP (no rebuild)."""
        builder = self.builder
        builder.set_bounds("X", lb=x0, ub=x0, cols=0)
        set_terminal_box(builder, "X", builder.bounds("X")[0].shape[1] - 1, goal)
        builder.set_parameter("reference", reference_columns(self.model, x0, goal,
                                                             self.reference_times, terrain))
        builder.set_parameter("goal", goal_vector(self.model, x0, goal, terrain))
