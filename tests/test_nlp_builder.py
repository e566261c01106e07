"""NLPBuilder bookkeeping: offsets, sizes, values by name, and violations by name and time."""

import casadi as ca
import numpy as np
import pytest

from ciplan.transcription.nlp import NLPBuilder


@pytest.fixture()
def builder():
    b = NLPBuilder()
    b.set_grid("knot", [0.0, 0.5, 1.0])
    b.set_grid("step", [0.0, 0.5])
    X = b.variable("X", 2, 3, lb=-1.0, ub=1.0, grid="knot",
                   labels=("foot_velocity LH x", "foot_velocity LH y"))
    U = b.variable("U", 1, 2, grid="step")
    b.constraint("pyramid", X[:, 1:] - ca.repmat(U, 2, 1), lb=0.0, ub=np.inf, grid="step",
                 labels=("LF +t1", "LF -t1"))
    b.constraint("total", ca.sum2(U), lb=1.0, ub=1.0, labels=("sum of U",))
    b.cost("effort", ca.sumsqr(U))
    b.build()
    return b


def test_offsets_sizes_and_values_by_name(builder):
    assert builder.n_variables == 2 * 3 + 1 * 2
    assert builder.n_constraints == 2 * 2 + 1
    w = np.arange(8.0)
    values = builder.unpack(w)
    # column-major blocks in declaration order: X (2, 3) at 0..5, U (1, 2) at 6..7
    np.testing.assert_array_equal(values["X"], [[0, 2, 4], [1, 3, 5]])
    np.testing.assert_array_equal(values["U"], [[6, 7]])


def test_violations_name_the_condition_row_and_time(builder):
    X = np.array([[0.0, 0.3, 0.0], [0.0, 0.0, 3.0]])  # LH y = 3 at t = 1 s: bound 1 exceeded
    U = np.array([[0.2, 0.7]])  # the pyramid rows X − U ≥ 0 fail most at LF +t1, t = 0.5 s
    report = builder.check({"X": X, "U": U})
    assert report["variable_bounds"] == {"value": pytest.approx(2.0),
                                         "where": "foot_velocity[LH y, t=1.00 s]"}
    assert report["pyramid"] == {"value": pytest.approx(0.7), "where": "LF +t1, t=0.50 s"}
    assert report["total"] == {"value": pytest.approx(0.1), "where": "sum of U"}
    clean = builder.check({"X": np.full((2, 3), 0.5), "U": np.array([[0.5, 0.5]])})
    assert max(item["value"] for item in clean.values()) == 0.0


def test_unlabelled_variable_is_named_by_block_and_grid():
    b = NLPBuilder()
    b.variable("slack", 2, 2, lb=0.0, ub=0.0, grid="interval")  # no times for this grid
    b.build()
    assert b.check({"slack": np.array([[0.0, 0.0], [0.0, 1.0]])})["variable_bounds"]["where"] \
        == "slack[row 1, interval 1]"


def test_warm_start_variant_solves_the_same_problem():
    """A solve with other IPOPT options (a variant reusing the built derivatives) reaches the
    optimum of the same NLP, with the current parameter values: min (x−a)² + (y−2)² subject
    to x + y ≤ 1, whose optimum for a = 3 is x = 1, y = 0 and for a = 0 is x = −0.5, y = 1.5."""
    builder = NLPBuilder()
    x = builder.variable("x", 1)
    y = builder.variable("y", 1)
    a = builder.parameter("a", 1, 1, 3.0)
    builder.constraint("sum", x + y, lb=-np.inf, ub=1.0)
    builder.cost("distance", (x - a) ** 2 + (y - 2) ** 2)
    builder.build()
    cold, cold_stats, multipliers = builder.solve("cold", {})
    warm_options = {"warm_start_init_point": "yes", "mu_init": 1e-5}
    warm, warm_stats, _ = builder.solve("warm", cold, multipliers, ipopt_overrides=warm_options)
    assert cold_stats.success and warm_stats.success
    for values in (cold, warm):
        np.testing.assert_allclose([values["x"][0, 0], values["y"][0, 0]], [1.0, 0.0], atol=1e-6)
    builder.set_parameter("a", 0.0)
    moved, moved_stats, _ = builder.solve("moved", {}, ipopt_overrides=warm_options)
    assert moved_stats.success
    np.testing.assert_allclose([moved["x"][0, 0], moved["y"][0, 0]], [-0.5, 1.5], atol=1e-6)
    assert moved_stats.costs["distance"] == pytest.approx(0.5, abs=1e-6)
