"""The condition registry: each condition's forms (hard, penalty, gated by the modes,
complementarity) on tiny problems whose answers are known, and the level-ground decision."""

import math

import casadi as ca
import numpy as np
import pytest

from ciplan.conditions import (
    add_gated,
    add_hard,
    add_limits,
    complementarity,
    conditions,
    penalty,
    residual_on,
)
from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.robots import load_robot
from ciplan.terrain import FlatGround, Ramp, Terrain
from ciplan.transcription.forward_euler import ForwardEuler
from ciplan.transcription.hermite_simpson import HermiteSimpson
from ciplan.transcription.nlp import NLPBuilder, Samples

SLOPE = Terrain((Ramp(x=(-10.0, 10.0), height=(-10 * math.tan(0.17), 10 * math.tan(0.17))),),
                "slope")
LH = 0


@pytest.fixture(scope="module")
def model():
    return SRBModel(load_robot("anymal_c"))


def one_sample(with_modes: bool = False) -> tuple[NLPBuilder, Samples, ca.MX | None]:
    """A builder with one state X (nx, 1), one input U (nu, 1) and, if asked, modes Z (4, 1)."""
    builder = NLPBuilder()
    builder.set_grid("step", [0.0])
    X = builder.variable("X", LAYOUT.nx, 1, grid="step")
    U = builder.variable("U", LAYOUT.nu, 1, grid="step")
    Z = builder.variable("Z", 4, 1, lb=0.0, ub=1.0, grid="step") if with_modes else None
    return builder, Samples(X, U, "step", ("X",), ("U",)), Z


def force_z_row(foot: int) -> int:
    return LAYOUT.foot(foot, LAYOUT.foot_force).start + 2


def test_every_condition_has_one_label_and_one_bound_pair_per_residual_row(model):
    for terrain in (FlatGround(), SLOPE):
        for condition in conditions(model.robot, terrain).values():
            rows = condition.residual.size1_out(0)
            assert condition.residual.name_in() == ["i0", "i1"]  # (x, u)
            assert condition.residual.size1_in(0) == LAYOUT.nx
            assert condition.residual.size1_in(1) == LAYOUT.nu
            assert len(condition.labels) == rows == condition.lower.size == condition.upper.size
            assert np.all(condition.lower <= condition.upper), condition.name
            if condition.feet:
                assert len(condition.feet) == rows


def test_level_ground_turns_gap_and_force_into_variable_bounds_once(model):
    """On level ground the gap is r_z − h and the normal force f_z: the registry says so
    (variable rows), and a hard condition is then bounds, not rows; off level ground rows."""
    flat, slope = conditions(model.robot, FlatGround(0.1)), conditions(model.robot, SLOPE)
    assert "base_tilt" not in flat and "base_tilt" in slope
    for name in ("no_penetration", "normal_force_limit"):
        assert flat[name].variable_rows is not None
        assert slope[name].variable_rows is None
    builder, samples, _ = one_sample()
    add_hard(builder, flat["no_penetration"], samples)
    add_hard(builder, flat["normal_force_limit"], samples)
    assert builder.n_constraints == 0
    lb, _ = builder.bounds("X")
    feet_z = [LAYOUT.foot(i, LAYOUT.foot_position).start + 2 for i in range(4)]
    np.testing.assert_array_equal(lb[feet_z, 0], 0.1)  # the floor's height
    lb, ub = builder.bounds("U")
    np.testing.assert_array_equal(ub[[force_z_row(i) for i in range(4)], 0],
                                  model.robot.max_normal_force)
    builder, samples, _ = one_sample()
    add_hard(builder, slope["no_penetration"], samples)
    assert builder.n_constraints == 4


def test_kinematic_penalty_vanishes_exactly_where_the_hard_form_holds(model):
    """MD's preliminary penalty of the kinematic box is zero inside the box and grows as the
    square of the distance outside it; the hard form's violation says the same."""
    box = conditions(model.robot, FlatGround())["kinematic_box"]
    builder, samples, _ = one_sample()
    add_hard(builder, box, samples)
    builder.build()
    penalty_of = ca.Function("p", [samples.states, samples.inputs],
                             [penalty(box, samples, 3.0)])
    x = model.nominal_state()
    u = np.zeros(LAYOUT.nu)
    assert float(penalty_of(x, u)) == 0.0
    assert builder.check({"X": x[:, None], "U": u[:, None]})["kinematic_box"]["value"] == 0.0
    # the LH foot 5 cm beyond the box's lower x edge (the base is level, yaw 0: base axes)
    feet_in_base = np.asarray(box.residual(x, u)).ravel()
    outside = x.copy()
    outside[LAYOUT.foot(LH, LAYOUT.foot_position).start] += box.lower[0] - feet_in_base[0] - 0.05
    assert float(penalty_of(outside, u)) == pytest.approx(3.0 * 0.05**2, rel=1e-9)
    report = builder.check({"X": outside[:, None], "U": u[:, None]})["kinematic_box"]
    assert report["value"] == pytest.approx(0.05) and report["where"].startswith("LH x")


def test_gated_force_is_zero_in_swing_and_up_to_big_m_in_stance(model):
    """(27) f_N ≤ M_f·z on a tiny problem: maximize the LH normal force with its mode fixed.
    In swing (z = 0) the most is 0, in stance (z = 1) the big-M, the robot's force limit."""
    robot = model.robot
    force = conditions(robot, SLOPE)["normal_force_limit"]  # a row, not a bound, off level
    for mode, most in ((0.0, 0.0), (1.0, robot.max_normal_force)):
        builder, samples, Z = one_sample(with_modes=True)
        add_gated(builder, force, samples, Z)
        x = model.nominal_state(terrain=SLOPE)
        builder.set_bounds("X", lb=x[:, None], ub=x[:, None])
        others = [r for r in range(LAYOUT.nu) if r != force_z_row(LH)]
        builder.set_bounds("U", lb=0.0, ub=0.0, rows=others)  # only f_z of LH is free
        builder.set_bounds("Z", lb=mode, ub=mode)
        builder.cost("most_force", -samples.inputs[force_z_row(LH)])
        builder.build()
        values, stats, _ = builder.solve("gated force", {})
        assert stats.success
        # on the slope f_N = n·f < f_z, so f_z may exceed the big-M: judge f_N itself
        normal = float(force.residual(values["X"], values["U"])[LH])
        assert normal == pytest.approx(most, abs=1e-6)


def test_gated_gap_and_slip_close_in_stance_only(model):
    """(28)-(29): φ ≤ M_φ(1 − z) and |v_T| ≤ M_v(1 − z): a raised, sliding foot violates
    them in stance by its height and its speed, and not at all in swing."""
    registry = conditions(model.robot, FlatGround())
    builder, samples, Z = one_sample(with_modes=True)
    add_gated(builder, registry["no_penetration"], samples, Z)
    add_gated(builder, registry["slip"], samples, Z)
    builder.build()
    x = model.nominal_state()
    x[LAYOUT.foot(LH, LAYOUT.foot_position).start + 2] += 0.03  # 3 cm up
    x[LAYOUT.foot(LH, LAYOUT.foot_velocity).start] = -0.2  # sliding backwards at 0.2 m/s
    values = {"X": x[:, None], "U": np.zeros((LAYOUT.nu, 1))}
    stance = builder.check({**values, "Z": np.ones((4, 1))})
    assert stance["contact_closes_gap"] == {"value": pytest.approx(0.03), "where": "LH, t=0.00 s"}
    assert stance["contact_stops_slip_neg"]["value"] == pytest.approx(0.2)
    assert stance["contact_stops_slip_neg"]["where"] == "LH t1, t=0.00 s"
    assert stance["contact_stops_slip_pos"]["value"] == 0.0
    swing = builder.check({**values, "Z": np.zeros((4, 1))})
    assert max(item["value"] for item in swing.values()) == 0.0


def test_limits_beside_the_gated_rows_leave_out_only_what_those_rows_imply(model):
    """Off level ground MR keeps no-penetration's φ ≥ 0 as rows and drops the force's rows
    (f_N ≥ 0 follows from the friction pyramid, f_N ≤ M_f from the gated row); without
    modes (the Posa baseline) the force keeps its rows, 0 ≤ f_N ≤ f_max."""
    registry = conditions(model.robot, SLOPE)
    for gated, expected in ((True, {"no_penetration"}),
                            (False, {"no_penetration", "normal_force_limit"})):
        builder, samples, _ = one_sample()
        for name in ("no_penetration", "normal_force_limit"):
            add_limits(builder, registry[name], samples, gated)
        builder.build()
        assert set(builder.check({})) - {"variable_bounds"} == expected


def test_complementarity_products_of_the_normalized_force(model):
    """The Posa-style rows (f_N/m·g)·φ ≤ ε and (f_N/m·g)·|v_T| ≤ ε from the same entries."""
    robot = model.robot
    registry = conditions(robot, FlatGround())
    builder, samples, _ = one_sample()
    force = registry["normal_force_limit"]
    complementarity(builder, force, registry["no_penetration"], samples, 1e-3, robot.weight,
                    "complementarity_gap")
    complementarity(builder, force, registry["slip"], samples, 1e-3, robot.weight,
                    "complementarity_slip")
    builder.build()
    x, u = model.nominal_state(), np.zeros(LAYOUT.nu)
    x[LAYOUT.foot(LH, LAYOUT.foot_position).start + 2] += 0.02
    x[LAYOUT.foot(LH, LAYOUT.foot_velocity).start + 1] = 0.1
    u[force_z_row(LH)] = robot.weight / 2
    report = builder.check({"X": x[:, None], "U": u[:, None]})
    assert report["complementarity_gap"]["value"] == pytest.approx(0.5 * 0.02 - 1e-3)
    assert report["complementarity_slip_pos"]["value"] == pytest.approx(0.5 * 0.1 - 1e-3)
    assert report["complementarity_slip_pos"]["where"] == "LH t2, t=0.00 s"
    assert report["complementarity_slip_neg"]["value"] == 0.0


def test_transcriptions_give_each_grid_its_samples(model):
    """Forward Euler judges a step's input with the state it leads to, and the state grid
    at every knot; Hermite-Simpson judges both at all 2K+1 points."""
    builder = NLPBuilder()
    euler = ForwardEuler(builder, model.f_dt, 5, 1.0)
    steps, knots = euler.samples("sample"), euler.samples("state")
    assert (steps.count, steps.grid, knots.count, knots.grid) == (5, "step", 6, "knot")
    assert knots.input_blocks == () and steps.input_blocks == ("U",)
    X = np.arange(LAYOUT.nx * 6, dtype=float).reshape(LAYOUT.nx, 6)
    shown = ca.Function("s", [euler.X], [steps.states, euler.between_steps(0.25).states])
    after, between = (np.asarray(value) for value in shown(X))
    np.testing.assert_array_equal(after, X[:, 1:])
    np.testing.assert_allclose(between, X[:, :-1] + 0.25 * (X[:, 1:] - X[:, :-1]))
    hs = HermiteSimpson(NLPBuilder(), model.f_ct, 4, 1.0)
    points = hs.samples("sample")
    assert (points.count, points.grid, points.state_blocks) == (9, "point", ("X", "Xm"))
    with pytest.raises(ValueError, match="unknown condition grid"):
        euler.samples("midpoint")
    gap = conditions(model.robot, SLOPE)["no_penetration"]
    assert residual_on(gap, steps).shape == (4, 5)
