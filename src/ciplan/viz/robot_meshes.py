"""The full robot's visual meshes posed along a plan, for the 3D viewer.

The robot file's URDF (``urdf``, in example-robot-data) is read with pinocchio: its kinematic
model with a free-flyer base and its visual geometry (``.dae``/``.stl`` meshes loaded by coal,
the mesh library pinocchio uses, and primitive boxes, cylinders and spheres). The meshes are
decimated by vertex clustering with one cell size for the whole robot, the finest that keeps
it within a triangle budget (:data:`TRIANGLE_BUDGET`), so that a page stays a few MB however
detailed the robot's meshes are (Go1's weigh 679 000 triangles). Every frame is posed by
forward kinematics (``pin.updateGeometryPlacements``):

* a polished plan (``joint_names``, ``joint_position``) gives the joint angles; its base
  position is the whole-body CoM at those angles, so the base link sits at
  ``p = c − R c_B(θ)`` with ``c_B(θ)`` the CoM in the base frame;
* an SRB-only plan gives the base pose and the feet: the base link sits at
  ``p = c − R c_B`` (``c_B`` at the standing pose, the SRB model's body) and each leg's
  angles come from inverse kinematics of its foot-sphere centre (the plan's foot point plus
  the foot radius up, as the polishing seed takes it), by the leg IK of ``ciplan robot
  import`` (the one that checks the kinematic box), warm-started from the previous frame.
  A target it does not reach to 0.1 mm keeps the previous frame's angles and is counted.

Needs pinocchio and example-robot-data (the ``robots`` extra); without them, or for a robot
file that names no URDF, :func:`robot_animation` raises InputError saying why, and the viewer
draws its box and sticks instead.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ciplan.errors import InputError
from ciplan.extras import missing_extra
from ciplan.viz._common import FOOT_COLORS, rotation_matrices

TRIANGLE_BUDGET = 4000
"""Triangles of the whole robot after decimation."""
WELD_CELL = 1e-6
"""Clustering cell (m) that only merges the repeated vertices of a mesh file."""
MAX_CELL = 0.2
"""Coarsest clustering cell searched (m)."""
BASE_COLOR = "#5d6b7c"
"""Colour of the parts fixed to the base link; each leg's parts get its foot's colour (the
same as in the figures) mixed half with grey."""
PURPOSE = "drawing the robot's meshes"


@dataclass(frozen=True)
class RobotAnimation:
    """The robot's decimated meshes posed at the requested plan samples."""

    vertices: np.ndarray
    """(n_frames, n_vertices, 3) world positions, m, float32."""
    faces: np.ndarray
    """(n_triangles, 3) vertex indices."""
    face_colors: list[str]
    parts: dict[str, slice]
    """Visual object name (pinocchio's, e.g. ``LF_FOOT_0``) -> its rows of ``vertices``."""
    source: str
    """How the joints were obtained (for the page's title line)."""
    ik_misses: int
    """Leg targets the IK did not reach (SRB-only plans), summed over frames and legs."""
    original_triangles: int
    cell: float
    """Clustering cell of the decimation, m."""


@dataclass(frozen=True)
class _Part:
    name: str
    geometry_index: int
    vertices: np.ndarray  # (V, 3) in the geometry object's frame, m
    faces: np.ndarray
    color: str


@dataclass(frozen=True)
class _LoadedRobot:
    standing: object  # ciplan.robots.urdf_import.standing_model(...)
    visual_model: object
    parts: tuple[_Part, ...]
    com_standing: np.ndarray  # whole-body CoM in the base frame at standing, m
    original_triangles: int
    cell: float  # clustering cell, m


def _import(module: str, extra: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise missing_extra(extra, module, PURPOSE) from None


def robot_animation(plan, samples: np.ndarray,
                    triangle_budget: int = TRIANGLE_BUDGET) -> RobotAnimation:
    """The robot's meshes at the plan samples ``samples`` (indices into ``plan.t``).

    InputError (one line, the reason) when the meshes cannot be drawn: a missing extra, a
    plan without a robot, a robot file without a URDF, unreadable meshes.
    """
    from ciplan.verify.checks import resolve_robot

    pin = _import("pinocchio", "robots")
    robot = resolve_robot(plan.robot or {})
    loaded = _load(robot.model_dump_json(), int(triangle_budget))
    model = loaded.standing.model
    data = model.createData()
    visual_data = loaded.visual_model.createData()
    samples = np.asarray(samples, dtype=int)
    rotations = rotation_matrices(plan.base_euler_zyx[samples])
    if plan.polished:
        joints, source, misses = _plan_joints(pin, plan, model, samples), "the plan's joints", 0

        def com_in_base(q):  # the whole-body CoM at the plan's joints (q's base at the origin)
            return pin.centerOfMass(model, data, q)
    else:
        joints, misses = _leg_ik(plan, loaded, samples, rotations)
        source = "legs by inverse kinematics"

        def com_in_base(q):  # the SRB model's body: the CoM where it is at standing
            return loaded.com_standing
    n_vertices = sum(len(part.vertices) for part in loaded.parts)
    posed = np.empty((len(samples), n_vertices, 3), dtype=np.float32)
    for frame, (k, rotation, q) in enumerate(zip(samples, rotations, joints)):
        q = q.copy()
        q[:3] = plan.base_position[k] - rotation @ com_in_base(q)
        q[3:7] = pin.Quaternion(rotation).coeffs()
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, loaded.visual_model, visual_data)
        start = 0
        for part in loaded.parts:
            placement = visual_data.oMg[part.geometry_index]
            end = start + len(part.vertices)
            posed[frame, start:end] = part.vertices @ placement.rotation.T + placement.translation
            start = end
    faces, parts, colors, offset = [], {}, [], 0
    for part in loaded.parts:
        faces.append(part.faces + offset)
        parts[part.name] = slice(offset, offset + len(part.vertices))
        colors += [part.color] * len(part.faces)
        offset += len(part.vertices)
    return RobotAnimation(vertices=posed, faces=np.concatenate(faces), face_colors=colors,
                          parts=parts, source=source, ik_misses=misses,
                          original_triangles=loaded.original_triangles, cell=loaded.cell)


def _plan_joints(pin, plan, model, samples) -> np.ndarray:
    """Configurations (n_frames, nq), base at the origin, leg joints from the plan."""
    names = list(plan.joint_names)
    unknown = [name for name in names if not model.existJointName(name)]
    if unknown:
        raise InputError(f"the plan's joint {unknown[0]} is not in the robot's URDF")
    index = [model.joints[model.getJointId(name)].idx_q for name in names]
    q = np.tile(np.array(pin.neutral(model), dtype=float), (len(samples), 1))
    q[:, index] = plan.joint_position[samples]
    return q


def _leg_ik(plan, loaded: _LoadedRobot, samples, rotations) -> tuple[np.ndarray, int]:
    """Configurations (n_frames, nq), base at the origin, legs by IK; and the misses."""
    standing = loaded.standing
    up = np.array([0.0, 0.0, 1.0])
    joints = standing.q0.copy()
    frames, misses = [], 0
    for k, rotation in zip(samples, rotations):
        base_link = plan.base_position[k] - rotation @ loaded.com_standing
        for foot, leg in enumerate(standing.legs):
            centre = plan.foot_position[k, foot] + leg.radius * up
            solution = standing.leg_ik(foot, rotation.T @ (centre - base_link),
                                       joints[leg.q_index])
            if solution is None:
                misses += 1
            else:
                joints[leg.q_index] = solution
        frames.append(joints.copy())
    return np.array(frames), misses


@lru_cache(maxsize=4)
def _load(robot_json: str, triangle_budget: int) -> _LoadedRobot:
    """The robot's model at standing and its decimated visual meshes (once per robot)."""
    from ciplan.robots import Robot
    from ciplan.robots.urdf_import import description_files, standing_model

    pin = _import("pinocchio", "robots")
    robot = Robot.model_validate_json(robot_json)
    urdf, srdf = description_files(robot)
    if robot.srdf and srdf is None:
        raise InputError(f"robot '{robot.name}': SRDF not found: {robot.srdf}")
    standing = standing_model(urdf, srdf, robot.foot_frames, robot.srdf_state,
                              robot.standing_base_height)
    try:
        visual_model = pin.buildGeomFromUrdf(
            standing.model, str(urdf), pin.GeometryType.VISUAL,
            package_dirs=[str(folder) for folder in urdf.resolve().parents])
    except Exception as error:  # pinocchio raises plain exceptions for missing meshes
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise InputError(f"{urdf}: visual meshes not loadable: {first_line}") from None
    leg_of_joint = {joint: foot for foot, leg in enumerate(standing.legs) for joint in leg.joints}
    shapes, files = [], {}
    for index, obj in enumerate(visual_model.geometryObjects):
        key = (obj.meshPath, tuple(np.round(obj.meshScale, 9)))
        is_file = Path(obj.meshPath).suffix != ""  # primitives are named BOX, SPHERE, ...
        shape = files.get(key) if is_file else None
        if shape is None:
            shape = _shape(obj.geometry)
            if is_file:
                files[key] = shape
        if shape is not None:
            foot = leg_of_joint.get(obj.parentJoint)
            color = BASE_COLOR if foot is None else _mix(FOOT_COLORS[foot], "#8c8c8c")
            shapes.append((obj.name, index, shape, color))
    if not shapes:
        raise InputError(f"{urdf}: no visual meshes or primitive shapes")
    original = sum(len(faces) for _, _, (_, faces), _ in shapes)
    cell = _cell_for_budget([shape for _, _, shape, _ in shapes], triangle_budget)
    parts = tuple(_Part(name, index, *_clustered(*shape, cell), color)
                  for name, index, shape, color in shapes)
    standing_data = standing.model.createData()
    com = np.array(pin.centerOfMass(standing.model, standing_data, standing.q0), dtype=float)
    return _LoadedRobot(standing, visual_model, parts, com, original, cell)


def _cell_for_budget(shapes, triangle_budget: int) -> float:
    """The smallest clustering cell (m, within 10 %) that leaves at most ``triangle_budget``
    triangles in all; WELD_CELL when the meshes fit as they are."""
    def triangles(cell: float) -> int:
        counts = {}
        for vertices, faces in shapes:  # a mesh file used by several links is counted once
            if id(faces) not in counts:
                counts[id(faces)] = len(_clustered(vertices, faces, cell)[1])
        return sum(counts[id(faces)] for _, faces in shapes)

    if triangles(WELD_CELL) <= triangle_budget:
        return WELD_CELL
    fits, too_fine = MAX_CELL, WELD_CELL
    while fits / too_fine > 1.1:
        cell = float(np.sqrt(fits * too_fine))
        if triangles(cell) <= triangle_budget:
            fits = cell
        else:
            too_fine = cell
    return fits


def _shape(geometry) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (V, 3), faces (F, 3)) of a coal geometry in its own frame, or None for a
    kind not drawn (planes, half-spaces, octrees, which no shipped robot's visuals use)."""
    kind = type(geometry).__name__
    if kind.startswith("BVHModel"):
        vertices = np.asarray(geometry.vertices(), dtype=float)
        triangles = [geometry.tri_indices(i) for i in range(geometry.num_tris)]
        return vertices, np.array([[t[0], t[1], t[2]] for t in triangles], dtype=np.int64)
    if kind == "Box":
        half = np.asarray(geometry.halfSide, dtype=float)
        return _box(half)
    if kind == "Sphere":
        return _revolved(np.full(7, float(geometry.radius)) * np.sin(np.linspace(0, np.pi, 7)),
                         -float(geometry.radius) * np.cos(np.linspace(0, np.pi, 7)))
    if kind == "Cylinder":
        radius, half = float(geometry.radius), float(geometry.halfLength)
        return _revolved(np.array([0.0, radius, radius, 0.0]), np.array([-half, -half, half, half]))
    return None


def _clustered(vertices: np.ndarray, faces: np.ndarray, cell: float):
    """Vertex clustering: the vertices in each cube of side ``cell`` (m, a grid in the mesh's
    frame) merged into their mean; the faces that collapse or repeat, and unused vertices,
    dropped. Parts smaller than a cell vanish, which edge-collapse decimation cannot do:
    these CAD meshes are many small closed pieces (Go1's trunk stalls at 30 000 of its
    351 000 triangles under quadric edge collapse)."""
    grid = np.floor(vertices / cell).astype(np.int64)
    cluster = _row_ids(grid - grid.min(axis=0))
    faces = cluster[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    if not len(faces):  # the part is smaller than a cell
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    _, first = np.unique(_row_ids(np.sort(faces, axis=1)), return_index=True)
    faces = faces[np.sort(first)]
    n = int(cluster.max()) + 1
    used, faces = np.unique(faces, return_inverse=True)
    weights = np.bincount(cluster, minlength=n)
    means = np.stack([np.bincount(cluster, vertices[:, axis], minlength=n)
                      for axis in range(3)], axis=1) / np.maximum(weights, 1)[:, None]
    return means[used], faces.reshape(-1, 3)


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """For non-negative integer rows (R, 3), ids 0.. numbering the distinct rows: one int64
    key per row when the values fit (fast), else NumPy's row-wise unique."""
    span = rows.max(axis=0) + 1
    if float(np.prod(span.astype(float))) < 2.0**62:
        keys = (rows[:, 0] * span[1] + rows[:, 1]) * span[2] + rows[:, 2]
        return np.unique(keys, return_inverse=True)[1].ravel()
    return np.unique(rows, axis=0, return_inverse=True)[1].ravel()


_BOX_CORNERS = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)],
                        dtype=float)
_BOX_FACES = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                       [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])


def _box(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _BOX_CORNERS * half, _BOX_FACES.copy()


def _revolved(radii: np.ndarray, heights: np.ndarray, sides: int = 12):
    """A surface of revolution about z through the profile (radius, height) points."""
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rings = [np.column_stack([r * np.cos(angles), r * np.sin(angles), np.full(sides, z)])
             for r, z in zip(radii, heights)]
    vertices = np.concatenate(rings)
    faces = []
    for ring in range(len(rings) - 1):
        for side in range(sides):
            a, b = ring * sides + side, ring * sides + (side + 1) % sides
            faces += [[a, b, a + sides], [b, b + sides, a + sides]]
    return _clustered(vertices, np.array(faces), WELD_CELL)


def _mix(color: str, other: str) -> str:
    """The half-and-half mix of two ``#rrggbb`` colours."""
    a = np.array([int(color[i:i + 2], 16) for i in (1, 3, 5)])
    b = np.array([int(other[i:i + 2], 16) for i in (1, 3, 5)])
    return "#" + "".join(f"{v:02x}" for v in (a + b) // 2)
