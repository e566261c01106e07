"""Terrain primitives, named terrains and terrain files: heights and frames against hand
values and finite differences; bad files give one-line errors."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from ciplan.errors import InputError
from ciplan.terrain import (
    BUILTINS,
    Box,
    FlatGround,
    Grid,
    Ramp,
    Terrain,
    builtin_terrain,
    gap,
    load_terrain,
    terrain_from_description,
    terrain_from_file,
)


def test_box_edges_ramp_linearly_inside_the_footprint():
    box = Terrain((Box(x=(1.0, 2.0), height=0.3, edge=0.1),))
    x = np.array([0.99, 1.0, 1.05, 1.1, 1.5, 1.9, 1.95, 2.0, 2.01])
    np.testing.assert_allclose(box.height(x, 0 * x),
                               [0, 0, 0.15, 0.3, 0.3, 0.3, 0.15, 0, 0], atol=1e-12)


def test_box_bounded_in_y_and_a_pit():
    pit = Terrain((Box(x=(0.0, 1.0), y=(-0.5, 0.5), height=-0.2, edge=0.0),))
    assert pit.height(0.5, 0.0) == pytest.approx(-0.2)
    assert pit.height(0.5, 0.6) == 0.0
    assert pit.height(1.0, 0.0) == 0.0  # half-open: max excluded
    assert pit.height(0.0, 0.0) == pytest.approx(-0.2)  # min included


def test_gap_is_a_box_1_5_m_deep():
    terrain = Terrain((gap(x=(1.0, 1.5), edge=0.03),))
    assert terrain.height(1.25, 3.0) == pytest.approx(-1.5)
    assert terrain.height(0.9, 0.0) == 0.0


def test_ramp_plane_and_zero_outside():
    terrain = Terrain((Ramp(x=(1.0, 2.0), height=(0.0, 0.7)),))
    np.testing.assert_allclose(terrain.height(np.array([0.5, 1.0, 1.5, 1.999, 2.0]), 0.0),
                               [0, 0, 0.35, 0.6993, 0], atol=1e-12)
    along_y = Terrain((Ramp(x=(0.0, 1.0), y=(-1.0, 1.0), along="y", height=(-1.0, 1.0)),))
    assert along_y.height(0.5, 0.5) == pytest.approx(0.5)


def test_primitives_add_up_named_stairs():
    stairs = builtin_terrain("stairs")
    np.testing.assert_allclose(stairs.height(np.array([0.5, 1.2, 1.8, 2.5]), 0.0),
                               [0, 0.2, 0.4, 0], atol=1e-12)


def test_grid_bilinear_inside_zero_outside():
    heights = np.array([[0.0, 1.0], [2.0, 3.0]])  # rows along y, columns along x
    terrain = Terrain((Grid(heights, resolution=0.5, origin=(1.0, 2.0)),))
    assert terrain.needs_mx
    assert terrain.height(1.25, 2.0) == pytest.approx(0.5)      # between columns
    assert terrain.height(1.0, 2.25) == pytest.approx(1.0)      # between rows
    assert terrain.height(1.25, 2.25) == pytest.approx(1.5)     # bilinear centre
    assert terrain.height(0.5, 2.0) == 0.0
    x, y = ca.MX.sym("x"), ca.MX.sym("y")
    assert float(ca.Function("h", [x, y], [terrain.height(x, y)])(1.5, 2.5)) == pytest.approx(3.0)


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_normal_against_finite_differences(name):
    terrain = builtin_terrain(name).faces()  # the faces' exact normals
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.5, -1.0], [3.5, 1.0], size=(200, 2))
    step = 1e-6
    x, y = points[:, 0], points[:, 1]
    h_x = (terrain.height(x + step, y) - terrain.height(x - step, y)) / (2 * step)
    h_y = (terrain.height(x, y + step) - terrain.height(x, y - step)) / (2 * step)
    # away from kinks the central difference is the derivative
    smooth = ((np.abs(h_x - (terrain.height(x + step, y) - terrain.height(x, y)) / step) < 1e-4)
              & (np.abs(h_y - (terrain.height(x, y + step) - terrain.height(x, y)) / step) < 1e-4))
    expected = np.stack([-h_x, -h_y, np.ones_like(h_x)], axis=1)
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(terrain.normal(x, y)[smooth], expected[smooth], atol=1e-6)
    frame = terrain.frame(x, y)
    np.testing.assert_allclose(frame @ frame.transpose(0, 2, 1), np.broadcast_to(np.eye(3), frame.shape),
                               atol=1e-12)


def test_slope_frame_hand_values():
    terrain = builtin_terrain("slope")
    angle = math.atan(0.7)
    frame = terrain.frame(1.5, 0.0)
    np.testing.assert_allclose(frame[2], [-math.sin(angle), 0, math.cos(angle)], atol=1e-12)
    np.testing.assert_allclose(frame[0], [math.cos(angle), 0, math.sin(angle)], atol=1e-12)
    np.testing.assert_allclose(frame[1], [0, 1, 0], atol=1e-12)
    # a force straight up of 100 N on the slope: normal 100 cos α, along-slope 100 sin α
    normal, tangential = terrain.decompose(np.array([1.5, 0.0, 0.35]), np.array([0, 0, 100.0]))
    assert normal == pytest.approx(100 * math.cos(angle))
    np.testing.assert_allclose(tangential, [100 * math.sin(angle), 0], atol=1e-10)


def test_symbolic_and_numeric_agree():
    terrain = builtin_terrain("stairs").smoothed(0.02)
    r = ca.SX.sym("r", 3)
    gap_fn = ca.Function("gap", [r], [terrain.gap(r)])
    for point in ([1.01, 0.0, 0.3], [1.4, 0.2, 0.1], [0.0, 0.0, 0.0]):
        assert float(gap_fn(point)) == pytest.approx(float(terrain.gap(np.array(point))))


def test_smoothing_converges_to_the_terrain_as_written():
    exact = builtin_terrain("block")
    x = np.linspace(0.5, 1.0, 101)
    errors = [np.abs(exact.smoothed(s).height(x, 0.0) - exact.height(x, 0.0)).max()
              for s in (0.05, 0.01, 0.001)]
    assert errors[0] > errors[1] > errors[2]
    # the softplus corner lies σ·ln 2 off the ramp's kink, times the ramp's slope (0.5 / 0.03)
    assert errors[2] == pytest.approx(0.001 * math.log(2) * 0.5 / 0.03, rel=0.05)


def test_level_terrains():
    assert FlatGround().is_flat and FlatGround().is_level
    raised = FlatGround(0.1)
    assert raised.is_level and not raised.is_flat and raised.level_height == pytest.approx(0.1)
    assert not builtin_terrain("block").is_level


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_description_round_trip(name):
    terrain = builtin_terrain(name)
    again = terrain_from_description(terrain.describe())
    x = np.linspace(-1, 4, 57)
    y = np.linspace(-1, 1, 57)
    np.testing.assert_array_equal(again.height(x, y), terrain.height(x, y))


def test_old_plan_descriptions_load_as_flat():
    assert terrain_from_description({"name": "flat", "ground_height": 0.0}).is_flat
    assert terrain_from_description(None).is_flat


def test_terrain_file_with_every_primitive(tmp_path):
    np.save(tmp_path / "map.npy", np.full((3, 4), 0.05))
    (tmp_path / "t.toml").write_text(
        'name = "mix"\nedge = 0.02\n'
        '[[box]]\nx = [0.7, inf]\ny = [-inf, 1.0]\nheight = 0.1\n'
        '[[gap]]\nx = [3.0, 3.4]\n'
        '[[ramp]]\nx = [5.0, 6.0]\nalong = "x"\nheight = [0.0, 0.2]\n'
        '[grid]\nfile = "map.npy"\nresolution = 0.1\norigin = [-1.0, -1.0]\n')
    terrain = terrain_from_file(tmp_path / "t.toml")
    assert terrain.name == "mix"
    assert terrain.height(1.0, 0.0) == pytest.approx(0.1)
    assert terrain.height(3.2, 0.0) == pytest.approx(-1.4)
    assert terrain.height(5.5, 0.0) == pytest.approx(0.1 + 0.1)  # box + ramp
    assert terrain.height(-0.9, -0.9) == pytest.approx(0.05)
    again = terrain_from_description(terrain.describe())
    assert again.height(-0.9, -0.9) == pytest.approx(0.05)


@pytest.mark.parametrize("text, message", [
    ('[[wall]]\nx = [0, 1]\n', "unknown terrain entry 'wall'"),
    ('[[box]]\nx = [2.0, 1.0]\nheight = 0.2\n', "inverted"),
    ('[[box]]\nx = [0.0, 1.0]\nheight = nan\n', "height"),
    ('[grid]\nfile = "missing.npy"\nresolution = 0.1\n', "file not found"),
    ('[[ramp]]\nx = [-inf, 1.0]\nheight = [0, 1]\n', "must be finite"),
    ('[[box]]\nx = [0.0, 1.0]\n', "needs height"),
    ('[[box]]\nx = [0, 1]\nheight = 0.1\ncolour = "red"\n', "unknown key 'colour'"),
    ('[[box]\n', "not valid TOML"),
])
def test_bad_terrain_files_one_line(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        terrain_from_file(path)
    assert message in str(error.value)
    assert "\n" not in str(error.value)


def test_load_terrain_names_and_unknown_names():
    assert load_terrain("gap").name == "gap"
    assert load_terrain(None).is_flat
    with pytest.raises(InputError, match="unknown terrain 'moon'"):
        load_terrain("moon")


@pytest.mark.parametrize("name, refused", [("towr_chimney", True), ("towr_chimney_lr", True),
                                           ("v_trough", False), ("stairs", False),
                                           ("flat", False)])
def test_support_check_refuses_planes_steeper_than_friction(name, refused):
    from ciplan.robots import load_robot
    from ciplan.terrain.support import unsupported_point

    point = unsupported_point(builtin_terrain(name), load_robot("anymal_c"), (0, 0), (3.5, 0))
    assert (point is not None) == refused
    if refused:
        assert 0.5 <= point[0] <= 2.5  # inside the steep band


def test_planning_across_a_chimney_ends_at_once_with_a_clear_message():
    import ciplan
    from ciplan.errors import UnreachableGoalError

    with pytest.raises(UnreachableGoalError, match="steeper than the friction cone"):
        ciplan.plan((3.0, 0.0, 0.0), horizon=4.0, terrain="towr_chimney")


@pytest.mark.parametrize("text", ['[[wall]]\nx = [0, 1]\n', '[[box]]\nx = [2.0, 1.0]\nheight = 0.2\n',
                                  '[grid]\nfile = "missing.npy"\nresolution = 0.1\n',
                                  '[[box]]\nx = [0.0, 1.0]\nheight = nan\n'])
def test_cli_bad_terrain_file_exits_2_with_one_line_and_no_plan(tmp_path, text):
    import subprocess
    import sys

    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "plan.npz"
    result = subprocess.run([sys.executable, "-m", "ciplan.cli", "plan", "--terrain", str(path),
                             "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and str(path) in result.stderr
    assert not out.exists()


@pytest.mark.sim
@pytest.mark.parametrize("name", ["stairs", "gap", "v_trough", "left_ledge"])
def test_mujoco_height_field_is_the_terrain(name):
    mujoco = pytest.importorskip("mujoco")
    from ciplan.sim.terrain import add_terrain

    terrain = (Terrain((Box(x=(0.5, 2.0), y=(0.3, math.inf), height=0.2),)) if name == "left_ledge"
               else builtin_terrain(name))  # the ledge tells the field's rows from its columns
    spec = mujoco.MjSpec()
    add_terrain(spec, terrain, np.array([[0.0, 0.0, 0.5], [3.0, 0.2, 0.5]]),
                {"contype": 0, "conaffinity": 1})
    model = spec.compile()
    nrow, ncol = model.hfield_nrow[0], model.hfield_ncol[0]
    size = model.hfield_size[0]
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    centre = model.geom_pos[geom]
    elevation = centre[2] + size[2] * model.hfield_data.reshape(nrow, ncol)
    xs = centre[0] + np.linspace(-size[0], size[0], ncol)
    ys = centre[1] + np.linspace(-size[1], size[1], nrow)
    expected = terrain.height(*np.meshgrid(xs, ys))
    np.testing.assert_allclose(elevation, expected, atol=1e-5)


def test_contact_frame_blends_across_a_kink_and_is_exact_away_from_it():
    """The contact normal turns continuously over the edge ramp of a step (no jump between
    points 1 mm apart) and equals the faces' normal a few blend widths from the kinks."""
    from ciplan.terrain.surface import FRAME_SMOOTHING

    terrain = Terrain((Box(x=(1.0, 5.0), height=0.1, edge=0.03),))
    x = np.arange(0.85, 1.2, 0.001)
    normals = terrain.normal(x, 0 * x)
    assert np.abs(np.diff(normals, axis=0)).max() < 0.1
    faces = terrain.faces().normal(x, 0 * x)
    # the blend's tails decay like exp(−distance/σ): within 1e-3 from 10 σ on
    away = (np.abs(x - 1.0) > 10 * FRAME_SMOOTHING) & (np.abs(x - 1.03) > 10 * FRAME_SMOOTHING)
    np.testing.assert_allclose(normals[away], faces[away], atol=1e-3)
    assert np.abs(np.diff(faces, axis=0)).max() > 0.5  # the faces' normal does jump


@pytest.mark.parametrize("name", ["block", "stairs", "gap", "slope", "v_trough"])
def test_height_is_affine_inside_each_smooth_cell(name):
    """Between kink lines the exact height is smooth: on these terrains affine, so its value
    at a cell's centre is the mean of its values at points mirrored about the centre."""
    terrain = builtin_terrain(name)
    rng = np.random.default_rng(0)
    for x, y in rng.uniform((-0.5, -1.0), (3.5, 1.0), size=(200, 2)):
        (x_lo, x_hi), (y_lo, y_hi) = terrain.smooth_cell(x, y)
        assert x_lo <= x < x_hi and y_lo <= y < y_hi
        half = 0.4 * min(x - x_lo, x_hi - x, y - y_lo, y_hi - y, 0.1)
        dx, dy = rng.uniform(-half, half, 2)
        centre = terrain.height(x, y)
        mirrored = 0.5 * (terrain.height(x + dx, y + dy) + terrain.height(x - dx, y - dy))
        assert centre == pytest.approx(mirrored, abs=1e-12)



def test_a_problem_over_a_map_has_the_derivatives_of_its_constraints():
    """Friction and gap rows of four feet over a gentle map (a 10° rise), built as the stages
    build them: the constraint Jacobian that IPOPT gets equals central differences of the
    constraints. (Expanded to SX, CasADi's linear interpolant gave entries of 1e251 here.)"""
    from ciplan.conditions import conditions, residual_on
    from ciplan.model.srb import LAYOUT, SRBModel
    from ciplan.robots import load_robot
    from ciplan.transcription.nlp import NLPBuilder, Samples

    xs = -1.0 + 0.02 * np.arange(150)
    heights = np.repeat(np.clip(0.1763 * (xs - 0.5), 0.0, 0.15)[None, :], 100, axis=0)
    terrain = Terrain((Grid(heights, resolution=0.02, origin=(-1.0, -1.0)),), "map")
    assert not terrain.expandable
    robot = load_robot("anymal_c")
    model = SRBModel(robot)
    registry = conditions(robot, terrain)
    builder = NLPBuilder()
    X = builder.variable("X", LAYOUT.nx, 3)
    U = builder.variable("U", LAYOUT.nu, 3)
    samples = Samples(X, U, "knot", ("X",), ("U",))
    for name in ("friction_pyramid", "no_penetration"):
        builder.constraint(name, residual_on(registry[name], samples), lb=-np.inf, ub=np.inf)
    builder.build(expand=terrain.expandable)
    rng = np.random.default_rng(0)
    states = np.stack([model.nominal_state(position_xy=(0.4 + 0.2 * k, 0.0), terrain=terrain)
                       for k in range(3)], axis=1)
    inputs = rng.uniform(50, 150, (LAYOUT.nu, 3))
    w = builder._pack({"X": states, "U": inputs}, "init")
    p = builder._parameter_vector()
    solver = builder._solver
    jacobian = np.asarray(ca.DM(solver.get_function("nlp_jac_g")(w, p)[1]).full())
    g = solver.get_function("nlp_g")
    step = 1e-6
    for column in range(len(w)):
        e = np.zeros_like(w)
        e[column] = step
        central = (np.asarray(g(w + e, p)).ravel() - np.asarray(g(w - e, p)).ravel()) / (2 * step)
        assert np.abs(jacobian[:, column] - central).max() < 1e-5 * max(1.0, np.abs(central).max())


def test_discovery_over_a_map_has_the_hessian_of_its_costs():
    """Motion discovery's costs over a map (a 10° rise), built as the stage builds them: the
    cost Hessian IPOPT gets is finite and equals central differences of the cost gradient
    along random directions. (Its contact terms on SX symbols evaluated the map's
    interpolant in SX form: NaN in 6300 entries of this Hessian at the periodic guess.)"""
    from ciplan.discovery.initialization import periodic_initial_guess
    from ciplan.discovery.problem import DiscoveryProblem, standing_on
    from ciplan.goal import make_goal
    from ciplan.model.srb import SRBModel
    from ciplan.robots import load_robot
    from ciplan.settings import PlannerSettings

    xs = -1.0 + 0.02 * np.arange(150)
    heights = np.repeat(np.clip(0.1763 * (xs - 0.3), 0.0, 0.15)[None, :], 100, axis=0)
    terrain = Terrain((Grid(heights, resolution=0.02, origin=(-1.0, -1.0)),), "map")
    settings, model = PlannerSettings(), SRBModel(load_robot("anymal_c"))
    problem = DiscoveryProblem(model, terrain, 1.0, settings.discovery, settings.costs,
                               settings.solver, True, 0.02)
    start = standing_on(model.nominal_state(terrain=terrain), problem.stage_terrain)
    goal = make_goal(0.5, 0.0, 0.0, horizon=1.0)
    problem.set_task(start, goal)
    guess = periodic_initial_guess(model, start, goal, problem.transcription.knot_times,
                                   settings.discovery, 0, problem.stage_terrain)
    builder = problem.builder
    w, p = builder._pack(problem.initial_values(guess), "init"), builder._parameter_vector()
    solver = builder._solver
    hessian = solver.get_function("nlp_hess_l")(w, p, 1.0, np.zeros(builder.n_constraints))
    upper = np.asarray(ca.DM(hessian).full())
    full = upper + np.triu(upper, 1).T
    assert np.isfinite(full).all()
    gradient = solver.get_function("nlp_grad_f")
    rng, step = np.random.default_rng(1), 1e-6
    for _ in range(3):
        direction = rng.standard_normal(len(w))
        direction /= np.linalg.norm(direction)
        central = (np.asarray(gradient(w + step * direction, p)[1]).ravel()
                   - np.asarray(gradient(w - step * direction, p)[1]).ravel()) / (2 * step)
        product = full @ direction
        assert np.abs(product - central).max() < 1e-4 * max(1.0, np.abs(central).max())


def test_standing_over_a_gap_holds_the_unsupported_feet_at_the_others_height():
    """Base at x = 0.5 m before a 0.2 m gap from x = 0.7: the front feet (x ≈ 0.86) are over
    the 1.5 m deep gap, deeper than a leg reaches: held at the hind feet's height, the base
    at its nominal height above them. A 0.5 m block (within a leg's reach) is stood on as is."""
    from ciplan.model.srb import SRBModel
    from ciplan.robots import load_robot

    model = SRBModel(load_robot("anymal_c"))
    base, euler, feet = model.standing_pose((0.5, 0.0), 0.0, Terrain((gap(x=(0.7, 0.9)),), "gap"))
    np.testing.assert_allclose(feet[:, 2], 0.0, atol=1e-12)
    assert base[2] == pytest.approx(model.robot.nominal_base_height)
    np.testing.assert_allclose(euler[1:], 0.0, atol=1e-12)
    base, _, feet = model.standing_pose((0.5, 0.0), 0.0, Terrain((Box(x=(0.7, 4.2), height=0.5),), "block"))
    np.testing.assert_allclose(feet[:, 2], [0.0, 0.0, 0.5, 0.5], atol=1e-12)
    assert base[2] == pytest.approx(model.robot.nominal_base_height + 0.25)


def test_the_reference_on_a_plane_stands_each_foot_at_its_nominal_place_in_the_base_frame():
    """The reference's pose (``turned_stance_pose``) on a 35° plane (slope 0.7, TOWR's slope
    faces) under a base turned by 0.3 rad: every foot on the terrain, at its nominal place in
    the pitched and rolled base frame (so inside its kinematic box); the start's convention
    (``standing_pose``: feet straight below the level stance, the base pitched like them)
    puts the hind feet up to 23 cm outside their boxes on TOWR's slope.
    Straddling a 0.5 m block's edge (within a leg's reach) the feet stand on both levels,
    inside their boxes."""
    from ciplan.model.rotations import rotation_matrix
    from ciplan.model.srb import SRBModel
    from ciplan.robots import load_robot

    model = SRBModel(load_robot("anymal_c"))
    plane = Terrain((Ramp(x=(-5.0, 5.0), along="x", height=(-3.5, 3.5)),), "plane")
    base, euler, feet = model.turned_stance_pose((0.2, 0.1), 0.3, plane)
    np.testing.assert_allclose(feet[:, 2], plane.height(feet[:, 0], feet[:, 1]), atol=1e-12)
    rotation = np.asarray(rotation_matrix(list(euler)))
    np.testing.assert_allclose((feet - base) @ rotation, model.robot.nominal_feet, atol=1e-5)
    block = Terrain((Box(x=(0.7, 4.2), height=0.5),), "block")
    base, euler, feet = model.turned_stance_pose((0.5, 0.0), 0.0, block)
    np.testing.assert_allclose(feet[:, 2], [0.0, 0.0, 0.5, 0.5], atol=1e-12)
    assert model.box_excess(base, np.asarray(rotation_matrix(list(euler))), feet) <= 0.0
