"""The robot's meshes in the 3D viewer and report (ciplan.viz.robot_meshes), and the box-and-
sticks drawing when they cannot be drawn."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
from synthetic import trot_plan

from ciplan.errors import InputError
from ciplan.viz.report import report_html
from ciplan.viz.viewer import viewer_figure, write_viewer_html

pytest.importorskip("plotly")

FOOT_FOLLOW_TOLERANCE = 1e-3
"""m: a foot mesh is rigid on its link, so its centroid keeps one distance to the planned
foot-sphere centre over the whole plan, to this; a leg that did not follow the plan would
change it by the foot's travel (0.24-0.42 m in the trot)."""
FOOT_MESH_REACH = 0.1
"""m: the centroid of a foot link's mesh is within this of its foot-sphere centre (ANYmal C's
foot mesh reaches up the shank: 7.4 cm; HyQ's is the sphere: 5 mm)."""
MAX_MESH_BYTES_PER_FRAME = 50_000
"""Page bytes per animation frame that the meshes add (float32 vertices, base64): measured
about 40 kB for ANYmal C at the 4000-triangle budget."""


@pytest.fixture(scope="module")
def trot():
    return trot_plan()


@pytest.fixture
def without_pinocchio(monkeypatch):
    """As if the robots extra were not installed: ``import pinocchio`` raises ImportError."""
    monkeypatch.setitem(sys.modules, "pinocchio", None)


def _robot_trace(figure):
    return next(trace for trace in figure.data if trace.name == "robot")


def _foot_distances(plan, animation) -> np.ndarray:
    """(n_frames, 4) distance of each foot link mesh's centroid to the planned sphere centre."""
    centres = plan.foot_position + np.array([0.0, 0.0, plan.robot["foot_radius"]])
    return np.stack([np.linalg.norm(
        animation.vertices[:, animation.parts[f"{frame}_0"]].mean(axis=1) - centres[:, foot],
        axis=1) for foot, frame in enumerate(plan.robot["foot_frames"])], axis=1)


@pytest.mark.robots
def test_viewer_draws_the_meshes_of_a_shipped_robot(trot):
    pytest.importorskip("pinocchio")
    from ciplan.viz.robot_meshes import TRIANGLE_BUDGET, robot_animation

    figure = viewer_figure(trot)
    robot = _robot_trace(figure)
    assert robot.type == "mesh3d"
    assert 1000 < len(robot.i) <= TRIANGLE_BUDGET
    assert len(robot.facecolor) == len(robot.i)
    assert "robot meshes from its URDF" in figure.layout.title.text
    assert "legs by inverse kinematics" in figure.layout.title.text
    # each frame replaces the robot's vertices (faces stay), the feet and the forces
    assert {len(frame.data) for frame in figure.frames} == {3}
    animation = robot_animation(trot, np.arange(len(trot.t)))
    last = figure.frames[-1].data[0]
    assert last.i is None
    np.testing.assert_array_equal(np.asarray(last.z), animation.vertices[-1, :, 2])
    assert np.ptp(animation.vertices[:, :, 0].mean(axis=1)) > 0.3  # the robot walks


@pytest.mark.robots
@pytest.mark.parametrize("robot", ["anymal_c", "hyq"])
def test_foot_meshes_follow_the_planned_feet(robot):
    """SRB-only plan: legs by inverse kinematics put each foot link's mesh on the plan's foot."""
    pytest.importorskip("pinocchio")
    from ciplan.viz.robot_meshes import robot_animation

    plan = trot_plan(robot=robot)
    animation = robot_animation(plan, np.arange(len(plan.t)))
    assert animation.ik_misses == 0
    distances = _foot_distances(plan, animation)
    assert distances.max() < FOOT_MESH_REACH
    assert np.ptp(distances, axis=0).max() < FOOT_FOLLOW_TOLERANCE, np.ptp(distances, axis=0)
    travel = np.ptp(plan.foot_position[:, :, 0], axis=0)
    assert travel.min() > 0.2  # the check above would fail by this much for a still leg


@pytest.mark.sim
def test_polished_plan_meshes_move_with_its_joints(trot):
    """A plan with joint trajectories (made here with the simulation's leg IK, other code than
    the viewer's) is drawn from its joints: the foot meshes follow its feet."""
    pin = pytest.importorskip("pinocchio")
    pytest.importorskip("ciplan.sim")
    pytest.importorskip("mujoco")
    from ciplan.sim.controller import Kinematics
    from ciplan.sim.model import load_models
    from ciplan.viz._common import rotation_matrices
    from ciplan.viz.robot_meshes import robot_animation

    models = load_models("anymal_c")
    kinematics = Kinematics(models)
    data = models.pin_model.createData()
    centres = trot.foot_position + np.array([0.0, 0.0, models.foot_radius])
    joints, com = models.standing_q.copy(), []
    positions = []
    for k, rotation in enumerate(rotation_matrices(trot.base_euler_zyx)):
        base_link = trot.base_position[k] - rotation @ models.com_offset
        joints = kinematics.leg_ik(base_link, rotation, centres[k], joints, iterations=50)
        q = kinematics.configuration(base_link, rotation, joints)
        com.append(np.array(pin.centerOfMass(models.pin_model, data, q)))
        positions.append(joints.copy())
    positions = np.array(positions)
    polished = dataclasses.replace(
        trot, base_position=np.array(com), joint_names=list(models.joint_names),
        joint_position=positions, joint_velocity=np.gradient(positions, trot.t, axis=0),
        joint_torque=np.zeros((trot.n_intervals, 12)))
    # the CoM moves in the base with the legs: drawing at the standing CoM would be off
    assert np.abs(np.array(com) - trot.base_position).max() > 2 * FOOT_FOLLOW_TOLERANCE

    animation = robot_animation(polished, np.arange(len(trot.t)))
    assert animation.source == "the plan's joints"
    distances = _foot_distances(polished, animation)
    assert distances.max() < FOOT_MESH_REACH
    assert np.ptp(distances, axis=0).max() < FOOT_FOLLOW_TOLERANCE, np.ptp(distances, axis=0)


def test_without_pinocchio_the_viewer_draws_box_and_sticks(trot, without_pinocchio, tmp_path):
    figure = viewer_figure(trot)
    title = figure.layout.title.text
    assert "robot drawn as a box with stick legs" in title
    assert "'robots' extra (pinocchio is not installed)" in title
    # every frame updates the same dynamic traces (body, edges, 4 legs, forces)
    assert {len(frame.data) for frame in figure.frames} == {7}
    assert not any(trace.name == "robot" for trace in figure.data)
    # the body box follows the base: its mean corner is within the box of the base position
    body = figure.frames[-1].data[0]
    centre = np.array([np.mean(body.x), np.mean(body.y), np.mean(body.z)])
    assert np.linalg.norm(centre[:2] - trot.base_position[-1, :2]) < 0.05
    path = write_viewer_html(trot, tmp_path / "plan.html")
    assert "box with stick legs" in path.read_text()
    assert "box with stick legs" in report_html(trot)


@pytest.mark.robots
def test_a_robot_without_urdf_is_drawn_as_box_and_sticks(trot):
    pytest.importorskip("pinocchio")
    srb_only = dataclasses.replace(trot, robot=dict(trot.robot, urdf="", srdf="",
                                                    foot_frames=[]))
    figure = viewer_figure(srb_only)
    assert "box with stick legs: robot 'anymal_c' names no URDF" in figure.layout.title.text
    assert {len(frame.data) for frame in figure.frames} == {7}


@pytest.mark.robots
def test_without_example_robot_data_the_viewer_draws_box_and_sticks(trot, monkeypatch):
    pytest.importorskip("pinocchio")
    from ciplan.robots import urdf_import

    def not_installed():
        raise InputError("example-robot-data is not installed; install it with: "
                                     "pip install 'ciplan[robots]'")

    monkeypatch.setattr(urdf_import, "erd_models_dir", not_installed)
    # another robot entry than the other tests', so that no loaded robot is reused
    plan = dataclasses.replace(trot, robot=dict(trot.robot, description="no data"))
    figure = viewer_figure(plan)
    assert ("box with stick legs: example-robot-data is not installed"
            in figure.layout.title.text)


@pytest.mark.robots
def test_page_size_stays_bounded(trot, tmp_path, monkeypatch):
    """The meshes add at most MAX_MESH_BYTES_PER_FRAME per frame to the page."""
    pytest.importorskip("pinocchio")
    with_meshes = write_viewer_html(trot, tmp_path / "meshes.html").stat().st_size
    monkeypatch.setitem(sys.modules, "pinocchio", None)
    boxes = write_viewer_html(trot, tmp_path / "boxes.html").stat().st_size
    frames = len(trot.t)
    assert 0 < with_meshes - boxes < MAX_MESH_BYTES_PER_FRAME * frames, (with_meshes, boxes)


@pytest.mark.robots
def test_report_embeds_the_mesh_viewer(trot):
    pytest.importorskip("pinocchio")
    text = report_html(trot)
    assert '"type":"mesh3d"' in text and '"name":"robot"' in text
    assert "robot meshes from its URDF" in text


@pytest.mark.robots
def test_view_command_says_why_on_the_terminal(trot, tmp_path):
    pytest.importorskip("pinocchio")
    from typer.testing import CliRunner

    from ciplan.cli import app

    srb_only = dataclasses.replace(trot, robot=dict(trot.robot, urdf="", srdf="",
                                                    foot_frames=[]))
    path = srb_only.save(tmp_path / "srb_only.npz")
    result = CliRunner().invoke(app, ["view", str(path), "--out", str(tmp_path / "v.html")])
    assert result.exit_code == 0, result.output
    assert "note: robot drawn as a box with stick legs: robot 'anymal_c' names no URDF" in (
        result.stderr)
    assert (tmp_path / "v.html").is_file()
