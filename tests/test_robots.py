"""Shipped robot files, the loader's errors, and (with pinocchio) the URDF derivation."""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest

from ciplan.errors import InputError
from ciplan.robots import FOOT_NAMES, load_robot, shipped_robots

SHIPPED = shipped_robots()


def test_the_urdf_derived_robots_are_shipped():
    assert {"anymal_c", "anymal_b", "hyq", "go1"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_robot_is_consistent(name):
    robot = load_robot(name)
    assert robot.name == name
    assert robot.source.startswith("example-robot-data")
    assert np.linalg.eigvalsh(robot.inertia_matrix).min() > 0
    # Triangle inequality of a physical rigid body's principal moments.
    moments = np.linalg.eigvalsh(robot.inertia_matrix)
    assert moments[0] + moments[1] >= moments[2]
    feet = robot.nominal_feet
    assert list(robot.feet) == list(FOOT_NAMES)
    assert np.all(robot.box_min < feet) and np.all(feet < robot.box_max)
    assert np.all(feet[:, 2] < 0)  # feet below the CoM ...
    assert np.allclose(feet[:, 2], -robot.nominal_base_height, atol=1e-4)  # ... on the ground
    assert np.all(robot.box_max[:, 2] < 0)
    # LH, RH behind LF, RF; LH, LF on the left.
    assert feet[0, 0] < 0 < feet[2, 0] and feet[1, 0] < 0 < feet[3, 0]
    assert feet[0, 1] > 0 > feet[1, 1] and feet[2, 1] > 0 > feet[3, 1]
    assert robot.min_swing_duration == robot.min_stance_duration > 0
    # Legs can hold the robot: four feet bear at least the weight.
    assert 4 * robot.max_normal_force > robot.weight


def test_anymal_c_numbers_are_the_urdf_ones():
    robot = load_robot("anymal_c")
    assert robot.mass == pytest.approx(52.13485, abs=1e-4)
    assert robot.source != "provisional"
    assert robot.min_swing_duration == pytest.approx(0.2, abs=1e-3)


def test_unknown_robot_names_the_known_ones():
    with pytest.raises(InputError, match=r"unknown robot 'no_such_robot'; known robots: .*anymal_c"):
        load_robot("no_such_robot")


def test_missing_robot_file(tmp_path):
    with pytest.raises(InputError, match="robot file not found"):
        load_robot(tmp_path / "absent.toml")


def _shipped_dict(name: str) -> dict:
    text = (resources.files("ciplan.robots") / "data" / f"{name}.toml").read_text()
    return tomllib.loads(text)


def test_malformed_robot_file_is_an_input_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("name = \"broken\"\nmass = [1,\n")
    with pytest.raises(InputError, match=r"broken.toml: not valid TOML"):
        load_robot(path)


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: d.update(mass=-1.0), "mass"),
    (lambda d: d.update(inertia=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), "inertia"),
    (lambda d: d["feet"].pop("RF"), "feet"),
    (lambda d: d.update(wheels=4), "wheels"),
])
def test_invalid_robot_fields_are_named(tmp_path, change, field):
    data = _shipped_dict("anymal_c")
    change(data)
    import tomli_w

    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(InputError, match=rf"bad.toml: (field|unknown key) '{field}"):
        load_robot(path)


# --- derivation from the URDF (needs the robots extra) --------------------------------------

@pytest.fixture(scope="module")
def anymal_c_derivation():
    pytest.importorskip("pinocchio")
    from ciplan.robots.urdf_import import derive_robot

    try:
        return derive_robot("anymal_c")
    except InputError as error:  # example-robot-data missing
        pytest.skip(str(error))


@pytest.mark.robots
def test_regenerated_anymal_c_matches_shipped_file(anymal_c_derivation):
    """Tolerances: 1e-4 kg, 1e-5 kg m^2, 1e-4 m, 1 N, 0.01 m/s, 1 ms (the file is rounded)."""
    fresh = anymal_c_derivation.robot
    shipped = load_robot("anymal_c")
    assert fresh.mass == pytest.approx(shipped.mass, abs=1e-4)
    np.testing.assert_allclose(fresh.inertia_matrix, shipped.inertia_matrix, atol=1e-5)
    assert fresh.nominal_base_height == pytest.approx(shipped.nominal_base_height, abs=1e-4)
    np.testing.assert_allclose(fresh.nominal_feet, shipped.nominal_feet, atol=1e-4)
    np.testing.assert_allclose(fresh.box_min, shipped.box_min, atol=1e-4)
    np.testing.assert_allclose(fresh.box_max, shipped.box_max, atol=1e-4)
    assert fresh.mu == shipped.mu
    assert fresh.max_normal_force == pytest.approx(shipped.max_normal_force, abs=1.0)
    assert fresh.max_foot_velocity == pytest.approx(shipped.max_foot_velocity, abs=0.01)
    assert fresh.min_swing_duration == pytest.approx(shipped.min_swing_duration, abs=1e-3)


@pytest.mark.robots
def test_mass_is_the_sum_of_urdf_link_masses(anymal_c_derivation):
    import pinocchio as pin

    from ciplan.robots.urdf_import import ERD_ROBOTS, erd_models_dir

    model = pin.buildModelFromUrdf(str(erd_models_dir() / ERD_ROBOTS["anymal_c"].urdf),
                                   pin.JointModelFreeFlyer())
    link_masses = sum(inertia.mass for inertia in model.inertias)
    assert anymal_c_derivation.link_mass_sum == pytest.approx(link_masses, rel=1e-12)
    assert anymal_c_derivation.robot.mass == pytest.approx(link_masses, abs=1e-5)


@pytest.mark.robots
def test_anymal_c_leg_length_constant_is_current(anymal_c_derivation):
    from ciplan.robots.urdf_import import ANYMAL_C_LEG_LENGTH

    assert anymal_c_derivation.leg_length == pytest.approx(ANYMAL_C_LEG_LENGTH, abs=1e-4)


@pytest.mark.robots
def test_inertia_is_ccrba_about_the_com_in_base_axes(anymal_c_derivation):
    """Independent check: sum of link inertias shifted to the CoM (parallel axis theorem)."""
    import pinocchio as pin

    from ciplan.robots.urdf_import import ERD_ROBOTS, erd_models_dir

    base = erd_models_dir()
    model = pin.buildModelFromUrdf(str(base / ERD_ROBOTS["anymal_c"].urdf),
                                   pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(model, str(base / ERD_ROBOTS["anymal_c"].srdf), False)
    q = np.array(model.referenceConfigurations["standing"])
    q[:7] = [0, 0, 0, 0, 0, 0, 1]
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q)
    total = np.zeros((3, 3))
    for joint in range(1, model.njoints):
        placement = data.oMi[joint]
        inertia = model.inertias[joint]
        rotation = placement.rotation
        centre = placement.act(inertia.lever) - com
        total += rotation @ inertia.inertia @ rotation.T
        total += inertia.mass * (centre @ centre * np.eye(3) - np.outer(centre, centre))
    np.testing.assert_allclose(anymal_c_derivation.robot.inertia_matrix, total, atol=2e-6)


@pytest.mark.robots
def test_boxes_are_mirror_symmetric(anymal_c_derivation):
    robot = anymal_c_derivation.robot
    # Left/right mirror about the CoM's y (the CoM sits 0.1 mm left of the base's x-z plane).
    mid = 0.5 * (robot.nominal_feet[0, 1] + robot.nominal_feet[1, 1])
    np.testing.assert_allclose(robot.box_min[0, 1] - mid, -(robot.box_max[1, 1] - mid), atol=2e-5)
    np.testing.assert_allclose(robot.box_min[:, 2], robot.box_min[0, 2], atol=2e-5)


@pytest.mark.robots
def test_import_command_writes_a_loadable_file(tmp_path, anymal_c_derivation):
    from ciplan.cli import main

    out = tmp_path / "go1_copy.toml"
    with pytest.raises(SystemExit) as exit_info:
        main(["robot", "import", "go1", "--out", str(out), "--name", "go1_copy"])
    assert exit_info.value.code in (0, None)
    robot = load_robot(out)
    assert robot.name == "go1_copy"
    shipped = load_robot("go1")
    assert robot.mass == shipped.mass
    np.testing.assert_allclose(robot.box_max, shipped.box_max, atol=1e-4)
    assert out.read_text().startswith("# go1_copy: single-rigid-body parameters")


@pytest.mark.robots
@pytest.mark.parametrize(("args", "message"), [
    (["no_such_robot"], "unknown robot 'no_such_robot'"),
    (["anymal_c", "--state", "crouching"], "no state 'crouching'"),
    (["anymal_c", "--feet", "LH=LH_FOOT"], "feet must map exactly"),
    (["anymal_c", "--feet", "LH"], "--feet: expected"),
    (["anymal_c", "--mu", "-1"], "--mu must be positive"),
    (["anymal_c", "--out", "."], "is a folder"),
    (["{go1_urdf}", "--feet", "{go1_feet}", "--base-height", "2"],
     "foot LH cannot reach the ground 2 m below the base"),  # no standing pose by IK
])
def test_import_command_bad_input(tmp_path, capsys, anymal_c_derivation, args, message):
    from ciplan.cli import main
    from ciplan.robots.urdf_import import ERD_ROBOTS, erd_models_dir

    go1 = ERD_ROBOTS["go1"]
    args = [arg.format(go1_urdf=erd_models_dir() / go1.urdf,
                       go1_feet=",".join(f"{k}={v}" for k, v in go1.feet.items()))
            for arg in args]
    out = tmp_path / "robot.toml"
    with pytest.raises(SystemExit) as exit_info:
        main(["robot", "import", *args, *([] if "--out" in args else ["--out", str(out)])])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert message in error and len(error.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.robots
def test_urdf_path_needs_feet(tmp_path, anymal_c_derivation):
    from ciplan.robots.urdf_import import ERD_ROBOTS, derive_robot, erd_models_dir

    urdf = erd_models_dir() / ERD_ROBOTS["anymal_c"].urdf
    with pytest.raises(InputError, match="needs --feet"):
        derive_robot(urdf)
    srdf = erd_models_dir() / ERD_ROBOTS["anymal_c"].srdf
    with pytest.raises(InputError, match="needs --feet"):
        derive_robot(urdf, srdf=srdf)
    with pytest.raises(InputError, match="no frame 'NOPE'"):
        derive_robot(urdf, srdf=srdf, feet={**ERD_ROBOTS["anymal_c"].feet, "RF": "NOPE"})
    garbage = tmp_path / "garbage.urdf"
    garbage.write_text("<robot")
    with pytest.raises(InputError, match="not a readable URDF"):
        derive_robot(garbage, srdf=srdf, feet=ERD_ROBOTS["anymal_c"].feet)


@pytest.mark.robots
def test_random_points_of_the_anymal_c_boxes_are_reachable(anymal_c_derivation):
    """Beyond the 5x5x5 grid the derivation checks: random box points, IK from standing."""
    import pinocchio as pin

    from ciplan.robots.urdf_import import ERD_ROBOTS, _Importer, erd_models_dir

    known, base = ERD_ROBOTS["anymal_c"], erd_models_dir()
    importer = _Importer(base / known.urdf, base / known.srdf, known.feet, "standing")
    com = pin.centerOfMass(importer.model, importer.data, importer.q0).copy()
    robot = load_robot("anymal_c")
    rng = np.random.default_rng(1)
    for index, leg in enumerate(importer.legs):
        for _ in range(40):
            point = rng.uniform(robot.box_min[index], robot.box_max[index]) + com
            centre = point + np.array([0.0, 0.0, leg.radius])
            assert importer._ik(leg, centre, [importer.q0[leg.q_index]]) is not None, (
                leg.name, point - com)


# --- a URDF without an SRDF: the standing pose by inverse kinematics ----------------------


@pytest.fixture(scope="module")
def go1_without_srdf(tmp_path_factory):
    """Go1's URDF alone (no SRDF): the robot file derived from it, written and loaded."""
    pytest.importorskip("pinocchio")
    from ciplan.robots.urdf_import import ERD_ROBOTS, derive_robot, erd_models_dir, write_robot

    try:
        urdf = erd_models_dir() / ERD_ROBOTS["go1"].urdf
    except InputError as error:
        pytest.skip(str(error))
    derivation = derive_robot(urdf, feet=ERD_ROBOTS["go1"].feet, name="go1_urdf_only")
    path = write_robot(derivation, tmp_path_factory.mktemp("robots") / "go1_urdf_only.toml")
    return derivation, path


@pytest.mark.robots
def test_urdf_without_srdf_stands_with_feet_below_the_hips(go1_without_srdf):
    """Same mass as with the SRDF; the feet below the hips; the legs at 85 % of their length;
    the standing configuration's feet touch the ground together (the IK reached them)."""
    derivation, path = go1_without_srdf
    robot, shipped = load_robot(path), load_robot("go1")
    assert robot.mass == pytest.approx(shipped.mass, abs=1e-4)
    assert "standing pose by IK" in robot.source and "85 %" in robot.source
    assert derivation.foot_height_spread < 2e-4  # four contacts on one plane, within the IK
    feet = robot.nominal_feet
    np.testing.assert_allclose(feet[:, 2], feet[0, 2], atol=2e-4)
    assert np.all(feet[[0, 2], 1] > 0) and np.all(feet[[1, 3], 1] < 0)  # left is left
    assert np.all(feet[:2, 0] < 0) and np.all(feet[2:, 0] > 0)  # hind is behind
    # the CoM height above the contacts: legs neither folded nor beyond their length
    assert 0.5 * derivation.leg_length < robot.nominal_base_height < derivation.leg_length
    for index in range(4):  # the nominal foot is inside its own kinematic box
        assert np.all(robot.box_min[index] <= feet[index] + 1e-9)
        assert np.all(feet[index] <= robot.box_max[index] + 1e-9)


@pytest.mark.robots
def test_urdf_without_srdf_base_height_is_the_one_asked_for(tmp_path):
    pytest.importorskip("pinocchio")
    from ciplan.robots.urdf_import import ERD_ROBOTS, derive_robot, erd_models_dir

    urdf = erd_models_dir() / ERD_ROBOTS["go1"].urdf
    low = derive_robot(urdf, feet=ERD_ROBOTS["go1"].feet, base_height=0.28).robot
    high = derive_robot(urdf, feet=ERD_ROBOTS["go1"].feet, base_height=0.33).robot
    # the base origin moves by the difference; the CoM follows it up to the legs' shift
    assert high.nominal_base_height - low.nominal_base_height == pytest.approx(0.05, abs=0.01)
    with pytest.raises(InputError, match="cannot reach the ground"):
        derive_robot(urdf, feet=ERD_ROBOTS["go1"].feet, base_height=2.0)
    with pytest.raises(InputError, match="--base-height is for a URDF without an SRDF"):
        derive_robot("go1", base_height=0.3)


@pytest.mark.robots
def test_robot_imported_without_srdf_plans_and_verifies(go1_without_srdf, tmp_path, capsys):
    """The command line end to end: import from the URDF alone, then plan with the file (the
    fixed trot keeps this quick; the slow test below runs the method itself)."""
    from ciplan.cli import main
    from ciplan.plan import load_plan
    from ciplan.robots.urdf_import import ERD_ROBOTS, erd_models_dir

    out = tmp_path / "mine.toml"
    feet = ",".join(f"{k}={v}" for k, v in ERD_ROBOTS["go1"].feet.items())
    with pytest.raises(SystemExit) as exit_info:
        main(["robot", "import", str(erd_models_dir() / ERD_ROBOTS["go1"].urdf), "--feet", feet,
              "--out", str(out)])
    assert exit_info.value.code in (0, None), capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", "--robot", str(out), "--goal", "0.3", "0", "--horizon", "1",
              "--gait", "trot", "--out", str(tmp_path / "plan.npz"), "--quiet"])
    assert exit_info.value.code in (0, None), capsys.readouterr().err
    plan = load_plan(tmp_path / "plan.npz")
    assert plan.status == "verified" and plan.robot["name"] == "go1"  # the URDF's name


@pytest.mark.robots
@pytest.mark.slow
def test_robot_imported_without_srdf_plans_by_the_method(go1_without_srdf):
    import ciplan

    _, path = go1_without_srdf
    plan = ciplan.plan((0.3, 0.0, 0.0), robot=path, horizon=1.0, progress=False)
    assert plan.status == "verified" and ciplan.verify(plan).passed
