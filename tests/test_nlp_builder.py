"""NLPBuilder bookkeeping: offsets, sizes, values by name, and violations by name and time."""

import os
import shutil
import time

import casadi as ca
import numpy as np
import pytest

from ciplan.transcription.derivative_cache import DerivativeCache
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


def _gated_problem(row_bounds: bool, **options) -> NLPBuilder:
    """min (f−2)² + (y−1)² with a gate f − 3z ≤ 0.5 on a mode z fixed to 0 (a bound on f once z
    is fixed), a row −2y ≤ 1 (a bound y ≥ −0.5 with a negative coefficient) and a nonlinear
    row y + f² ≥ 0 (two free variables: stays a row). Optimum f = 0.5, y = 1; the gate's
    multiplier is 2·(2 − f) = 3. ``options``: more build options."""
    builder = NLPBuilder()
    f = builder.variable("f", 1)
    y = builder.variable("y", 1)
    z = builder.variable("z", 1, lb=0.0, ub=0.0)
    builder.constraint("gate", f - 3 * z, lb=-np.inf, ub=0.5)
    builder.constraint("scaled", -2 * y, lb=-np.inf, ub=1.0)
    builder.constraint("link", y + f ** 2, lb=0.0, ub=np.inf)
    builder.cost("distance", (f - 2) ** 2 + (y - 1) ** 2)
    builder.build({"row_bounds": row_bounds, **options})
    return builder


def test_rows_that_bound_one_free_variable_become_bounds_with_the_same_solution():
    """The gate and the scaled row are handed to IPOPT as bounds; the solution, the reports
    and the multipliers of every row are those of the problem solved with all its rows."""
    _, full_stats, full_lam = _gated_problem(False).solve("rows", {})
    builder = _gated_problem(True)
    values, stats, lam = builder.solve("bounds", {})
    assert full_stats.success and stats.success
    assert (full_stats.rows_as_bounds, stats.rows_as_bounds) == (0, 2)
    np.testing.assert_allclose([values["f"][0, 0], values["y"][0, 0]], [0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(lam["lam_g"], full_lam["lam_g"], atol=1e-6)
    np.testing.assert_allclose(lam["lam_g"], [3.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(lam["lam_x"], full_lam["lam_x"], atol=1e-6)
    assert set(stats.violations) == {"gate", "scaled", "link", "variable_bounds"}
    # warm start from the multipliers of all rows: the same optimum
    warm, warm_stats, _ = builder.solve("warm", values, lam,
                                        ipopt_overrides={"warm_start_init_point": "yes"})
    assert warm_stats.success and warm_stats.rows_as_bounds == 2
    np.testing.assert_allclose([warm["f"][0, 0], warm["y"][0, 0]], [0.5, 1.0], atol=1e-6)


def test_a_row_bound_that_crosses_the_variable_bound_stays_a_row():
    """f ≥ 1 as a bound and the gate f ≤ 0.5: infeasible, so the gate is left to IPOPT, which
    says so, rather than handed over as crossing bounds."""
    builder = _gated_problem(True)
    builder.set_bounds("f", lb=1.0)
    _, stats, _ = builder.solve("infeasible", {})
    assert not stats.success
    assert stats.rows_as_bounds == 1  # the scaled row only
    assert stats.violations["gate"]["value"] > 0.1


def assert_derivatives_equal_casadis(builder: NLPBuilder, points: int = 3,
                                     parameters: np.ndarray | None = None) -> None:
    """The derivatives the builder hands IPOPT (∇f, the Jacobian, the upper triangle of the
    Lagrangian's Hessian) have the values, to 1e-12 of each matrix's largest entry, of those
    CasADi's nlpsol builds itself from the same NLP, at random points and multipliers (and
    random parameters, or ``parameters``)."""
    reference = ca.nlpsol("reference", "ipopt", builder._nlp,
                          {"expand": True, "print_time": False, "ipopt": {"print_level": 0}})
    rng = np.random.default_rng(0)
    n_p = builder._nlp["p"].numel()
    for _ in range(points):
        point = [rng.normal(size=builder.n_variables),
                 rng.normal(size=n_p) if parameters is None else parameters,
                 rng.normal(size=1), rng.normal(size=builder.n_constraints)]
        for name in ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l"):
            ours, theirs = builder._solver.get_function(name), reference.get_function(name)
            arguments = point[:ours.n_in()]
            for mine, casadis in zip(ours.call(arguments), theirs.call(arguments)):
                assert mine.shape == casadis.shape, name
                difference = np.abs(np.asarray((mine - casadis).nonzeros()))
                scale = max(np.abs(np.asarray(casadis.nonzeros())).max(initial=0.0), 1.0)
                assert difference.max(initial=0.0) <= 1e-12 * scale, (name, difference.max())


def test_built_derivatives_equal_casadis_own():
    """Rows and costs as one SX graph: reverse-mode Jacobian, upper-triangle Hessian."""
    builder = NLPBuilder()
    x = builder.variable("x", 3, 2)
    a = builder.parameter("a", 2, 1, [[0.5], [-1.0]])
    builder.constraint("curve", ca.sin(x[0, :]) * x[1, :] + a[0] * x[2, :] ** 2, lb=-1.0, ub=1.0)
    builder.constraint("link", x[:, 1] - ca.exp(x[:, 0] * a[1]), lb=0.0, ub=0.0)
    builder.cost("effort", ca.sumsqr(x) + a[1] * ca.sum1(ca.cos(x[:, 1])))
    builder.build({"blockwise": True})
    assert not builder.blocks
    assert_derivatives_equal_casadis(builder)


def _mapped_problem(curved_graph: bool = False) -> NLPBuilder:
    """Rows mapped over columns: of variables in another order and numbers (derived
    blockwise), of a combination of variables and of a parameter (left to the SX graph:
    linear, or with ``curved_graph`` the same nonlinear function), beside another row and
    a cost."""
    builder = NLPBuilder()
    x = builder.variable("x", 2, 5)
    u = builder.variable("u", 1, 4)
    a = builder.parameter("a", 1, 4, 0.5)
    xs, us, c = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("c")
    step = ca.Function("step", [xs, us, c], [ca.vertcat(ca.sin(xs[0]) * xs[1] + c * us ** 3,
                                                        ca.exp(xs[1] * us) - xs[0] ** 2)])
    linear = ca.Function("linear", [xs, us, c], [c * xs - us])
    numbers = ca.DM(np.linspace(0.5, 2.0, 4)).T
    builder.mapped_constraint("step", step, (x[::-1, 1:], u, numbers), lb=-1.0, ub=1.0)
    in_graph = step if curved_graph else linear
    builder.mapped_constraint("midpoint", in_graph, (0.5 * (x[:, :-1] + x[:, 1:]), u, numbers))
    builder.mapped_constraint("scaled", in_graph, (x[:, 1:], u, a))
    builder.constraint("sum", ca.sum2(u) + x[0, 0], lb=0.0, ub=2.0)
    builder.cost("effort", ca.sumsqr(u) + ca.sum1(ca.sum2(ca.cos(x))))
    builder.build({"blockwise": True})
    return builder


def test_mapped_rows_of_variables_and_numbers_are_derived_blockwise():
    """Only the mapped rows whose arguments are variables and numbers become blocks."""
    builder = _mapped_problem()
    names = [builder._groups[i].name for i in builder.blocks]
    assert names == ["step"]
    block = builder.blocks[0]
    np.testing.assert_array_equal(block.variables[:, 0], [3, 2, 10])  # x[1, 1], x[0, 1], u[0]
    np.testing.assert_array_equal(block.rows, np.arange(8).reshape(4, 2).T)


def test_a_block_whose_second_derivatives_meet_the_graphs_rows_joins_the_graph():
    assert not _mapped_problem(curved_graph=True).blocks


def test_blockwise_derivatives_equal_casadis_own():
    assert_derivatives_equal_casadis(_mapped_problem())
    assert_derivatives_equal_casadis(_mapped_problem(curved_graph=True))


def assert_same_bits(blockwise: NLPBuilder, whole: NLPBuilder, points: int = 2) -> None:
    """The derivatives of two builds of one NLP have the same bits at random points and
    multipliers (the builders' own parameter values)."""
    rng = np.random.default_rng(1)
    for _ in range(points):
        point = [rng.normal(size=whole.n_variables), whole._parameter_vector(),
                 rng.normal(size=1), rng.normal(size=whole.n_constraints)]
        for name in ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l"):
            ours, theirs = (b._solver.get_function(name) for b in (blockwise, whole))
            arguments = point[:ours.n_in()]
            for mine, reference in zip(ours.call(arguments), theirs.call(arguments)):
                assert mine.sparsity() == reference.sparsity(), name
                np.testing.assert_array_equal(mine.nonzeros(), reference.nonzeros(), name)


def _stages(blockwise: bool) -> NLPBuilder:
    """Two mapped groups whose second derivatives meet in each column's x (one of them
    over one column more), a linear one, a cost over the same x."""
    builder = NLPBuilder()
    x = builder.variable("x", 2, 6)
    u = builder.variable("u", 1, 5)
    xs, us, ys = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("y", 2)
    step = ca.Function("step", [xs, us, ys], [ys - xs * ca.cos(xs[::-1] * us)])
    box = ca.Function("box", [xs], [ca.vertcat(ca.sin(xs[0] * xs[1]), ca.exp(xs[1]) * xs[0])])
    builder.mapped_constraint("step", step, (x[:, :-1], u, x[:, 1:]))
    builder.mapped_constraint("linear", ca.Function("linear", [xs, us], [xs[0] - us]),
                              (x[:, 1:], u), lb=-1.0, ub=1.0)
    builder.mapped_constraint("box", box, (x,), lb=-2.0, ub=2.0)
    builder.cost("effort", ca.sumsqr(ca.sin(x)) + ca.sumsqr(u))
    builder.build({"blockwise": blockwise})
    return builder


def test_blocks_that_meet_give_the_whole_builds_bits():
    """Blocks whose second derivatives meet in a variable are merged instance by instance
    (``blocks.merge_overlapping``), so the Hessian is summed as the whole graph sums it."""
    from ciplan.transcription.blocks import merge_overlapping

    blockwise = _stages(blockwise=True)
    merged = merge_overlapping(list(blockwise.blocks.values()))
    assert sorted(block.instances for block in merged) == [1, 5, 5]  # step+box, linear, box
    assert_same_bits(blockwise, _stages(blockwise=False))


def _distance_problem(target: float, cache, compiler: str = "") -> NLPBuilder:
    """min (x − target)² + (y − 2)² subject to x + y³/10 + 0.9·y ≤ 1 (a nonlinear row, so
    that the Hessian carries its multiplier), built with its derivatives kept in the folder
    ``cache`` ("": none) and compiled there later by ``compiler`` ("": not)."""
    builder = NLPBuilder()
    x = builder.variable("x", 1)
    y = builder.variable("y", 1)
    builder.constraint("sum", x + y ** 3 / 10 + y * 0.9, lb=-np.inf, ub=1.0)
    builder.cost("distance", (x - target) ** 2 + (y - 2) ** 2)
    builder.build({"derivative_cache": str(cache), "derivative_compiler": compiler})
    return builder


def _solution(builder: NLPBuilder) -> list[float]:
    values, stats, _ = builder.solve("s", {})
    assert stats.success
    return [values["x"][0, 0], values["y"][0, 0]]


def test_a_later_build_reads_the_stored_derivatives(tmp_path, monkeypatch):
    first = _distance_problem(3.0, tmp_path)
    files = list(tmp_path.glob("*.casadi"))
    assert len(files) == 1
    expected = _solution(first)

    def not_derived(*args):
        raise AssertionError("derived again although stored")

    monkeypatch.setattr(ca, "hessian", not_derived)
    later = _distance_problem(3.0, tmp_path)
    np.testing.assert_allclose(_solution(later), expected, atol=1e-8)
    assert list(tmp_path.glob("*.casadi")) == files


def test_another_problem_gets_its_own_file(tmp_path):
    _distance_problem(3.0, tmp_path)
    other = _distance_problem(-1.0, tmp_path)
    assert len(list(tmp_path.glob("*.casadi"))) == 2
    np.testing.assert_allclose(_solution(other), _solution(_distance_problem(-1.0, "")),
                               atol=1e-8)


@pytest.mark.parametrize("damage", ["garbage", "another problem's"])
def test_an_unusable_stored_file_is_derived_again(tmp_path, damage):
    """A torn or foreign file under the problem's name: the build derives the derivatives
    again, solves right and stores a good file in its place."""
    _distance_problem(3.0, tmp_path)
    (path,) = tmp_path.glob("*.casadi")
    if damage == "garbage":
        path.write_bytes(b"not a CasADi file" * 100)
    else:
        foreign = NLPBuilder()
        z = foreign.variable("z", 3)
        foreign.constraint("c", ca.sum1(z ** 2), lb=0.0, ub=4.0)
        foreign.cost("f", ca.sumsqr(z - 1))
        foreign.build({"derivative_cache": str(tmp_path / "foreign")})
        (foreign_file,) = (tmp_path / "foreign").glob("*.casadi")
        path.write_bytes(foreign_file.read_bytes())
    rebuilt = _distance_problem(3.0, tmp_path)
    np.testing.assert_allclose(_solution(rebuilt), _solution(_distance_problem(3.0, "")),
                               atol=1e-8)
    assert DerivativeCache(tmp_path).load(path.stem, 2, 0, 1) is not None


def test_an_unwritable_cache_folder_does_not_stop_the_build(tmp_path, caplog):
    blocker = tmp_path / "a file"
    blocker.write_text("")
    builder = _distance_problem(3.0, blocker / "cache")
    np.testing.assert_allclose(_solution(builder), _solution(_distance_problem(3.0, "")),
                               atol=1e-8)
    assert "cannot write" in caplog.text


def test_the_least_recently_used_files_go_beyond_the_size_limit(tmp_path, monkeypatch):
    import ciplan.transcription.derivative_cache as derivative_cache

    _distance_problem(3.0, tmp_path)
    (first,) = tmp_path.glob("*.casadi")
    monkeypatch.setattr(derivative_cache, "MAX_BYTES", first.stat().st_size + 1)
    os.utime(first, (1.0, 1.0))
    _distance_problem(-1.0, tmp_path)
    remaining = list(tmp_path.glob("*.casadi"))
    assert len(remaining) == 1 and remaining[0] != first


needs_compiler = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler 'cc'")


@needs_compiler
def test_compiled_derivatives_serve_a_later_build_with_the_same_solution(tmp_path, monkeypatch):
    """The stored derivatives compiled into a library: a later build loads it (nothing
    derived, no serialized file left), finds the same rows to hand over as bounds (the
    stored dependency pattern) and reaches the same solution and multipliers."""
    first = _gated_problem(True, derivative_cache=str(tmp_path))
    values, stats, lam = first.solve("derived", {})
    (serialized,) = tmp_path.glob("*.casadi")
    assert DerivativeCache(tmp_path).compile(serialized.stem, "cc")
    assert not serialized.exists() and (tmp_path / f"{serialized.stem}.so").is_file()

    def not_derived(*args):
        raise AssertionError("derived again although compiled")

    monkeypatch.setattr(ca, "hessian", not_derived)
    later = _gated_problem(True, derivative_cache=str(tmp_path))
    assert later._solver.get_function("nlp_hess_l").class_name() == "External"
    later_values, later_stats, later_lam = later.solve("compiled", {})
    assert later_stats.success and later_stats.rows_as_bounds == stats.rows_as_bounds == 2
    assert later_stats.iterations == stats.iterations
    for name in ("f", "y"):
        np.testing.assert_array_equal(later_values[name], values[name])
    np.testing.assert_array_equal(later_lam["lam_g"], lam["lam_g"])


@needs_compiler
def test_a_new_problem_is_compiled_by_a_process_of_its_own(tmp_path):
    """The build returns at once; the detached process leaves the library and no marker."""
    _distance_problem(3.0, tmp_path, compiler="cc")
    deadline = time.monotonic() + 120
    while (list(tmp_path.glob("*.compiling")) or not list(tmp_path.glob("*.so"))) \
            and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(list(tmp_path.glob("*.so"))) == 1
    assert not list(tmp_path.glob("*.compiling")) and not list(tmp_path.glob("*.casadi"))
    np.testing.assert_allclose(_solution(_distance_problem(3.0, tmp_path)),
                               _solution(_distance_problem(3.0, "")), atol=1e-8)


def test_without_the_compiler_the_derivatives_stay_serialized(tmp_path, caplog):
    caplog.set_level("INFO", logger="ciplan")
    builder = NLPBuilder()
    x = builder.variable("x", 1)
    builder.cost("distance", (x - 1) ** 2)
    builder.build({"derivative_cache": str(tmp_path), "derivative_compiler": "no-such-cc"})
    assert len(list(tmp_path.glob("*.casadi"))) == 1 and not list(tmp_path.glob("*.compiling"))
    assert "no C compiler 'no-such-cc'" in caplog.text


def test_an_unloadable_library_is_removed_and_the_serialized_file_serves(tmp_path, monkeypatch):
    _distance_problem(3.0, tmp_path)
    (serialized,) = tmp_path.glob("*.casadi")
    library = tmp_path / f"{serialized.stem}.so"
    library.write_bytes(b"not a shared library" * 100)
    expected = _solution(_distance_problem(3.0, ""))

    def not_derived(*args):
        raise AssertionError("derived again although stored")

    monkeypatch.setattr(ca, "hessian", not_derived)
    np.testing.assert_allclose(_solution(_distance_problem(3.0, tmp_path)), expected, atol=1e-8)
    assert not library.exists() and serialized.exists()
