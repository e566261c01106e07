"""The full robot from its URDF, in MuJoCo (for simulation) and pinocchio (for control).

The URDF comes from ``example-robot-data``. MuJoCo cannot take it as it is; the fixes made
here, in memory (the installed file is never changed), are:

* visuals are dropped: their ``.dae`` meshes are not readable by MuJoCo;
* collision meshes (HyQ's trunk and upper legs are ``.dae``) become their bounding boxes
  (loaded with coal, the mesh library pinocchio uses); the other collision shapes are
  primitives (boxes, cylinders, spheres), which is all the simulation needs;
* inertials are merged per rigid body: every link hanging from a moving body by fixed joints
  gets its ``<inertial>`` added (parallel-axis theorem, exactly) into one inertial on that
  moving body, as pinocchio does when it parses the URDF. Some single links carry tensors
  that MuJoCo rejects (ANYmal C's ``hatch`` link's tensor has all six entries 0.001, which
  is singular; the depth cameras' tensors break the triangle inequality); their merged sums
  are valid, so no mass or inertia is changed or dropped;
* inertia is never computed from geoms (``inertiafromgeom="false"``): links without an
  ``<inertial>`` are massless, as in the URDF (MuJoCo would otherwise give ANYmal C 81.5 kg
  instead of the URDF's 52.1 kg);
* the import gives a fixed base: a free joint is added to the root link; a ground plane with
  the plan's friction, one torque motor per joint (``ctrlrange`` = the URDF effort limit), a
  site at each foot sphere's centre and a tracking camera are added.

The robot's URDF, SRDF and foot frames come from its robot file (``urdf``, ``srdf``,
``foot_frames``); every shipped robot (ANYmal C, ANYmal B, HyQ, Go1) names them. A robot
imported from a URDF alone stands in the pose its import found by inverse kinematics
(``standing_base_height``, see :func:`standing_joint_angles`).
Self-collisions between the robot's own geoms are off; every robot geom collides with the
ground, and contacts of anything other than the foot spheres are reported as failures.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ciplan.errors import InputError
from ciplan.robots import Robot
from ciplan.sim.terrain import add_terrain
from ciplan.terrain import FlatGround, Terrain, terrain_from_description

FOOT_ORDER = ("LH", "RH", "LF", "RF")
"""Plan foot order (left hind, right hind, left front, right front)."""
CONTACT_SOLREF = [0.004, 1.0]
"""MuJoCo contact time constant (s) and damping ratio: stiffer than the default (0.02 s),
so that a loaded foot sinks about a millimetre, not a centimetre, into the ground."""


def simulated_robot(robot: str | Path | dict | Robot) -> Robot:
    """The robot to build: a shipped name, a robot file path, a Robot, or a plan's robot
    entry (the dict of ``Robot.summary``, as the verifier reads it); InputError if unknown
    or malformed."""
    from ciplan.verify.checks import resolve_robot

    try:
        return resolve_robot(robot if isinstance(robot, (dict, Robot)) else str(robot))
    except InputError as error:
        raise InputError(f"simulation: {error}") from None


def locate_description(robot: str | Path | dict | Robot) -> tuple[Path, Path | None]:
    """Paths of the robot's URDF and SRDF (from its robot file); InputError if missing."""
    from ciplan.robots.urdf_import import description_files

    robot = simulated_robot(robot)
    try:
        return description_files(robot)
    except InputError as error:
        raise InputError(f"simulation: {error}") from None


# --- URDF preprocessing ------------------------------------------------------------------

def _floats(text: str | None, n: int = 3) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.zeros(n)


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
    origin = element.find("origin") if element is not None else None
    if origin is None:
        return np.eye(3), np.zeros(3)
    return _rpy_matrix(_floats(origin.get("rpy"))), _floats(origin.get("xyz"))


def _inertial(link) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass, CoM, inertia about the CoM) of a link in its own frame, or None."""
    element = link.find("inertial")
    if element is None:
        return None
    mass = float(element.find("mass").get("value"))
    rot, com = _origin(element)
    i = element.find("inertia")
    get = lambda key: float(i.get(key, 0.0))  # noqa: E731
    tensor = np.array([[get("ixx"), get("ixy"), get("ixz")],
                       [get("ixy"), get("iyy"), get("iyz")],
                       [get("ixz"), get("iyz"), get("izz")]])
    return mass, com, rot @ tensor @ rot.T


def merge_fixed_inertials(root: ET.Element) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """Merge every link's inertial into the moving body it is rigidly attached to (in place).

    Returns {moving link: (mass, CoM, inertia about the CoM)} in that link's frame.
    """
    links = {link.get("name"): link for link in root.findall("link")}
    parent_joint = {j.find("child").get("link"): j for j in root.findall("joint")}

    def anchor(name):
        """(moving link, rotation, translation) of link `name` relative to its moving body."""
        rot, pos = np.eye(3), np.zeros(3)
        while name in parent_joint and parent_joint[name].get("type") == "fixed":
            joint = parent_joint[name]
            r_j, p_j = _origin(joint)
            rot, pos = r_j @ rot, r_j @ pos + p_j
            name = joint.find("parent").get("link")
        return name, rot, pos

    sums: dict[str, list] = {}
    for name, link in links.items():
        inertial = _inertial(link)
        if inertial is None:
            continue
        mass, com, tensor = inertial
        body, rot, pos = anchor(name)
        c = rot @ com + pos
        acc = sums.setdefault(body, [0.0, np.zeros(3), np.zeros((3, 3))])
        # Inertia about the body origin: rotated tensor plus the point-mass term.
        acc[0] += mass
        acc[1] += mass * c
        acc[2] += rot @ tensor @ rot.T + mass * (c @ c * np.eye(3) - np.outer(c, c))
        link.remove(link.find("inertial"))
    merged = {}
    for body, (mass, moment, tensor) in sums.items():
        if mass <= 0:
            continue
        com = moment / mass
        about_com = tensor - mass * (com @ com * np.eye(3) - np.outer(com, com))
        about_com = 0.5 * (about_com + about_com.T)
        merged[body] = (mass, com, about_com)
        element = ET.SubElement(links[body], "inertial")
        ET.SubElement(element, "origin", xyz=" ".join(f"{v:.12g}" for v in com), rpy="0 0 0")
        ET.SubElement(element, "mass", value=f"{mass:.12g}")
        ET.SubElement(element, "inertia", ixx=f"{about_com[0, 0]:.12g}",
                      ixy=f"{about_com[0, 1]:.12g}", ixz=f"{about_com[0, 2]:.12g}",
                      iyy=f"{about_com[1, 1]:.12g}", iyz=f"{about_com[1, 2]:.12g}",
                      izz=f"{about_com[2, 2]:.12g}")
    return merged


def _mesh_file(filename: str, urdf: Path) -> Path:
    """A URDF mesh reference (``package://name/rest`` or a path) as a file path."""
    if filename.startswith("package://"):
        package, _, rest = filename.removeprefix("package://").partition("/")
        for folder in urdf.resolve().parents:
            if folder.name == package and (folder / rest).is_file():
                return folder / rest
        raise InputError(f"{urdf}: mesh {filename} not found in a folder '{package}' above it")
    path = Path(filename.removeprefix("file://"))
    return path if path.is_absolute() else urdf.parent / path


def mesh_collisions_to_boxes(root: ET.Element, urdf: Path) -> int:
    """Replace every collision mesh by its axis-aligned bounding box (in place); the count."""
    import coal

    replaced = 0
    for collision in root.iter("collision"):
        geometry = collision.find("geometry")
        mesh = geometry.find("mesh") if geometry is not None else None
        if mesh is None:
            continue
        scale = _floats(mesh.get("scale"), 3) if mesh.get("scale") else np.ones(3)
        bvh = coal.MeshLoader().load(str(_mesh_file(mesh.get("filename"), urdf)), scale)
        bvh.computeLocalAABB()
        low, high = np.asarray(bvh.aabb_local.min_), np.asarray(bvh.aabb_local.max_)
        rot, pos = _origin(collision)
        centre = pos + rot @ (0.5 * (low + high))
        origin = collision.find("origin")
        if origin is None:
            origin = ET.SubElement(collision, "origin")
        origin.set("xyz", " ".join(f"{v:.9g}" for v in centre))
        geometry.remove(mesh)
        ET.SubElement(geometry, "box", size=" ".join(f"{v:.9g}" for v in high - low))
        replaced += 1
    return replaced


def mujoco_ready_urdf(urdf: Path) -> str:
    """The URDF text with the fixes above (visuals dropped, collision meshes as boxes,
    inertials merged per body)."""
    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    mesh_collisions_to_boxes(root, urdf)
    merge_fixed_inertials(root)
    return ET.tostring(root, encoding="unicode")


def standing_joint_angles(robot: Robot, urdf: Path, srdf: Path | None,
                          names: list[str]) -> dict[str, float]:
    """Joint angles (rad) of the robot's standing pose, by URDF joint name (of ``names``):
    the pose its import took (``ciplan.robots.urdf_import.standing_joint_angles``, the same
    function), that is its SRDF's ``srdf_state``, or without an SRDF the pose found by
    inverse kinematics, feet below the hips at the robot file's ``standing_base_height``.
    InputError when there is no such pose."""
    from ciplan.robots.urdf_import import standing_joint_angles as imported_pose

    if srdf is None and robot.srdf:
        raise InputError(f"simulation: robot '{robot.name}': SRDF not found: {robot.srdf}")
    try:
        angles = imported_pose(urdf, srdf, robot.foot_frames, robot.srdf_state,
                               robot.standing_base_height)
    except InputError as error:
        how = "by inverse kinematics" if srdf is None else "in its SRDF"
        raise InputError(f"simulation: robot '{robot.name}' has no standing pose {how}: "
                         f"{error}; import it again with `ciplan robot import`") from None
    return {name: angle for name, angle in angles.items() if name in names}


# --- the two models -------------------------------------------------------------------------

@dataclass
class RobotModels:
    """MuJoCo model (simulation) and pinocchio model (control) of the same URDF.

    Joint vectors of the controller are in *leg order*: feet in plan order (LH, RH, LF, RF),
    each HAA, HFE, KFE; ``mj_qpos_index``/``mj_dof_index``/``pin_q_index``/``pin_v_index``
    map them into the two models' vectors.
    """

    urdf: Path
    mj_model: object
    pin_model: object
    joint_names: list[str]
    mj_qpos_index: np.ndarray
    mj_dof_index: np.ndarray
    mj_actuator_index: np.ndarray
    pin_q_index: np.ndarray
    pin_v_index: np.ndarray
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    foot_frame_ids: list[int]
    foot_offsets: np.ndarray
    """Foot-sphere centres in their foot frames, (4, 3), m."""
    foot_radius: float
    foot_geom_ids: list[int]
    foot_site_ids: list[int]
    robot_geom_ids: np.ndarray
    floor_geom_id: int
    base_body_id: int
    standing_q: np.ndarray
    com_offset: np.ndarray

    @property
    def mass(self) -> float:
        return float(np.sum(self.mj_model.body_mass))


def _root_link(root: ET.Element) -> str:
    """The URDF link that is no joint's child (the floating base)."""
    children = {joint.find("child").get("link") for joint in root.findall("joint")}
    roots = [link.get("name") for link in root.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise InputError(f"simulation: the URDF has {len(roots)} root links, expected one")
    return roots[0]


def _foot_sphere(root: ET.Element, link_name: str) -> tuple[np.ndarray, float]:
    """Centre (link frame) and radius of the collision sphere of a foot link."""
    link = root.find(f"link[@name='{link_name}']")
    spheres = [] if link is None else [
        c for c in link.findall("collision") if c.find("geometry/sphere") is not None]
    if not spheres:
        raise InputError(f"simulation: foot link '{link_name}' has no collision sphere")
    return _origin(spheres[0])[1], float(spheres[0].find("geometry/sphere").get("radius"))


def _build_mujoco(urdf_text: str, mu: float, physics_dt: float, base_link: str,
                  foot_sites: dict[str, tuple[str, np.ndarray]], terrain, region: np.ndarray):
    from ciplan.sim._gl import import_mujoco

    mujoco = import_mujoco()

    spec = mujoco.MjSpec.from_string(urdf_text)
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.discardvisual = False
    spec.option.timestep = physics_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = 0
    spec.body(base_link).add_freejoint(name="root")
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 1, 0
        geom.friction = [mu, 0.005, 0.0001]
        geom.condim = 3
        geom.solref = CONTACT_SOLREF
        geom.rgba = [0.55, 0.55, 0.6, 1.0]
    add_terrain(spec, terrain, region, dict(friction=[mu, 0.005, 0.0001], contype=0,
                                            conaffinity=1, condim=3, solref=CONTACT_SOLREF,
                                            rgba=[0.8, 0.8, 0.8, 1], material="grid"))
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                               rgb1=[0.82, 0.82, 0.8], rgb2=[0.62, 0.64, 0.66],
                               width=512, height=512)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.65, 0.8],
                     rgb2=[0.15, 0.15, 0.2], width=256, height=256)
    material = spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.0)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    # No shadows: with software OpenGL they cost four times the rest of a frame.
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.6, 0.6, 0.6], castshadow=False)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    for name, (body, offset) in foot_sites.items():
        spec.body(body).add_site(name=f"{name}_foot", pos=list(offset), size=[0.01, 0, 0])
    # Tracking camera: keeps its offset to the CoM (the offset is taken at the model's
    # reference pose, base at the origin), from the front right, looking slightly down.
    eye, target = np.array([1.2, -1.9, 0.55]), np.array([0.0, 0.0, -0.05])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    spec.worldbody.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                              pos=list(eye), xyaxes=list(right) + list(up))
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            spec.add_actuator(name=joint.name, target=joint.name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT, gainprm=[1] + [0] * 9,
                              biastype=mujoco.mjtBias.mjBIAS_NONE, ctrllimited=1,
                              ctrlrange=[-1.0, 1.0])
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    return spec


@lru_cache(maxsize=4)
def _cached(robot_json: str, mu: float, physics_dt: float, terrain_description: str,
            region: tuple[float, float, float, float]) -> RobotModels:
    from ciplan.sim._gl import import_mujoco

    mujoco = import_mujoco()
    import pinocchio as pin

    robot = Robot.model_validate_json(robot_json)
    urdf, srdf = locate_description(robot)
    foot_frames = robot.foot_frames
    pin_model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    names = []
    for frame_name in foot_frames:
        chain, joint = [], pin_model.frames[pin_model.getFrameId(frame_name)].parentJoint
        while joint > 1:  # joint 1 is the free flyer
            chain.append(pin_model.names[joint])
            joint = pin_model.parents[joint]
        if len(chain) != 3:
            raise InputError(f"simulation: foot frame '{frame_name}' is not on a leg of three "
                             "joints")
        names += chain[::-1]

    # The foot point: the centre of each foot's collision sphere (in the foot link frame).
    root = ET.parse(urdf).getroot()
    spheres = [_foot_sphere(root, frame_name) for frame_name in foot_frames]
    foot_offsets = np.array([centre for centre, _ in spheres])
    radius = float(np.mean([r for _, r in spheres]))
    base_link = _root_link(root)

    spec = _build_mujoco(mujoco_ready_urdf(urdf), mu, physics_dt, base_link,
                         {foot: (frame_name, offset) for foot, frame_name, offset
                          in zip(FOOT_ORDER, foot_frames, foot_offsets)},
                         terrain_from_description(json.loads(terrain_description)),
                         np.array([region[:2], region[2:]]))
    mj_model = spec.compile()

    jid = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    aid = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names]
    pid = [pin_model.getJointId(n) for n in names]
    effort = np.array([pin_model.effortLimit[pin_model.joints[i].idx_v] for i in pid])
    velocity = np.array([pin_model.velocityLimit[pin_model.joints[i].idx_v] for i in pid])
    for k, a in enumerate(aid):
        mj_model.actuator_ctrlrange[a] = [-effort[k], effort[k]]
        mj_model.actuator_forcerange[a] = [-effort[k], effort[k]]
        mj_model.actuator_forcelimited[a] = 1

    site_ids = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, f"{f}_foot")
                for f in FOOT_ORDER]
    foot_geoms = []
    for s in site_ids:
        body = mj_model.site_bodyid[s]
        site_pos = mj_model.site_pos[s]
        candidates = [g for g in range(mj_model.ngeom) if mj_model.geom_bodyid[g] == body
                      and mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
                      and np.allclose(mj_model.geom_pos[g], site_pos, atol=1e-6)]
        if len(candidates) != 1:
            raise RuntimeError("simulation: could not identify the foot sphere geoms")
        foot_geoms.append(candidates[0])
    floor = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    robot_geoms = np.array([g for g in range(mj_model.ngeom) if g != floor])

    frame_ids = [pin_model.getFrameId(frame_name) for frame_name in foot_frames]
    standing = standing_joint_angles(robot, urdf, srdf, names)
    q = pin.neutral(pin_model)
    for n, value in standing.items():
        q[pin_model.joints[pin_model.getJointId(n)].idx_q] = value
    pin_data = pin_model.createData()
    com_offset = np.array(pin.centerOfMass(pin_model, pin_data, q))  # base at the origin

    return RobotModels(
        urdf=urdf, mj_model=mj_model, pin_model=pin_model, joint_names=names,
        mj_qpos_index=np.array([mj_model.jnt_qposadr[j] for j in jid]),
        mj_dof_index=np.array([mj_model.jnt_dofadr[j] for j in jid]),
        mj_actuator_index=np.array(aid),
        pin_q_index=np.array([pin_model.joints[i].idx_q for i in pid]),
        pin_v_index=np.array([pin_model.joints[i].idx_v for i in pid]),
        effort_limit=effort, velocity_limit=velocity,
        position_lower=np.array([pin_model.lowerPositionLimit[pin_model.joints[i].idx_q]
                                 for i in pid]),
        position_upper=np.array([pin_model.upperPositionLimit[pin_model.joints[i].idx_q]
                                 for i in pid]),
        foot_frame_ids=frame_ids, foot_offsets=foot_offsets, foot_radius=radius,
        foot_geom_ids=foot_geoms, foot_site_ids=site_ids, robot_geom_ids=robot_geoms,
        floor_geom_id=floor, base_body_id=mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY,
                                                            base_link),
        standing_q=np.array([q[pin_model.joints[i].idx_q] for i in pid]),
        com_offset=com_offset,
    )


def load_models(robot: str | Path | dict | Robot = "anymal_c", mu: float = 0.7,
                physics_dt: float = 0.0005, terrain: Terrain | None = None,
                region=(0.0, 0.0, 0.0, 0.0)) -> RobotModels:
    """Build (once per robot, friction, step and terrain) the MuJoCo and pinocchio models.

    ``robot``: as :func:`simulated_robot` takes it (a plan's own robot entry included, so
    that a robot imported from a file is built from that file, not from a shipped name).
    ``terrain`` (None: flat ground) is built over ``region`` = (x_min, y_min, x_max, y_max),
    m, the plan's base path (``sim.terrain.add_terrain`` widens it); level ground ignores it.
    """
    terrain = terrain or FlatGround()
    region = tuple(round(float(v), 1) for v in region) if not terrain.is_level else (0.0,) * 4
    return _cached(simulated_robot(robot).model_dump_json(), float(mu), float(physics_dt),
                   json.dumps(terrain.describe()), region)
