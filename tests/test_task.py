"""The task in a built NLP (``ciplan.task.TaskParameters``): the start and the terminal box as
bounds of the state block's first and last columns, the reference and goal as parameters."""

import numpy as np
import pytest

from ciplan.goal import make_goal
from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.robots import load_robot
from ciplan.task import N_GOAL, N_REF, TERMINAL_BOX_MARGIN, TaskParameters, reference_columns
from ciplan.terrain import FlatGround
from ciplan.transcription.nlp import NLPBuilder

YAW = LAYOUT.base_euler.start


@pytest.fixture(scope="module")
def model():
    return SRBModel(load_robot("anymal_c"))


def task_in_builder(model, n_columns: int = 5):
    builder = NLPBuilder()
    builder.variable("X", LAYOUT.nx, n_columns)
    task = TaskParameters(builder, model, np.linspace(0.0, 2.0, n_columns - 1))
    return builder, task


@pytest.mark.parametrize("yaw", [0.4, None])
def test_start_and_terminal_box_bound_the_first_and_last_columns(model, yaw):
    builder, task = task_in_builder(model)
    x0 = model.nominal_state()
    goal = make_goal(1.0, -0.5, yaw, horizon=2.0)
    task.set(x0, goal, FlatGround())
    lb, ub = builder.bounds("X")
    np.testing.assert_array_equal(lb[:, 0], x0)
    np.testing.assert_array_equal(ub[:, 0], x0)
    box = goal.position_tolerance - TERMINAL_BOX_MARGIN
    np.testing.assert_allclose(lb[0:2, -1], [1.0 - box, -0.5 - box])
    np.testing.assert_allclose(ub[0:2, -1], [1.0 + box, -0.5 + box])
    if yaw is None:
        assert (lb[YAW, -1], ub[YAW, -1]) == (-np.inf, np.inf)
    else:
        yaw_box = goal.yaw_tolerance - TERMINAL_BOX_MARGIN
        np.testing.assert_allclose([lb[YAW, -1], ub[YAW, -1]], [yaw - yaw_box, yaw + yaw_box])
    assert np.isinf(lb[:, 1:-1]).all() and np.isinf(ub[:, 1:-1]).all()  # the path is free


def test_reference_and_goal_are_parameters_of_the_given_times(model):
    builder, task = task_in_builder(model, n_columns=6)
    assert task.reference.shape == (N_REF, 5) and task.goal.shape == (N_GOAL, 1)
    x0 = model.nominal_state()
    goal = make_goal(0.8, 0.0, 0.0, horizon=2.0)
    task.set(x0, goal, FlatGround())
    expected = reference_columns(model, x0, goal, task.reference_times, FlatGround())
    np.testing.assert_array_equal(builder.parameter_value("reference"), expected)
    np.testing.assert_allclose(expected[0], np.linspace(0.0, 0.8, 5))  # base x along the line
    np.testing.assert_array_equal(builder.parameter_value("goal")[:4, 0], [0.8, 0.0, 0.0, 1.0])
