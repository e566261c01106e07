"""The legs of the full robot at an SRB posture: where each foot is in the base frame and the
static joint torques its ground force asks for.

The SRB model has no legs. To bound the joint torques at a planned posture, the leg joint
angles θ (12, leg order LH, RH, LF, RF, hip to knee) that put each foot where the plan has it
are taken from the full robot's kinematics (``ciplan.polish.model``, read from the URDF; no
second forward kinematics here). Conventions, as the polish and the simulation take them:

* the base link origin is ``p = c − R c_B`` (c the plan's CoM, c_B the whole-body CoM in the
  base frame at the standing joint angles: the SRB's CoM is fixed in its body);
* the plan's foot point is where the foot sphere touches the terrain: its centre is
  ``foot + radius · n`` (world), n the normal of the terrain smoothed by the radius there
  (``sphere_normal``), which is ``e_z`` on level ground, where the foot point is the
  sphere's lowest point. On a steep face the two differ: with the centre radius·e_z above
  a foot point on the V trough's slope-3 walls the sphere reached 2 cm into the wall along
  its normal, and the foot adapter's rim 2.1 cm, so that no plan standing on the walls
  passed the verifier's shank check (measured on a fixed trot inside the trough: that check
  alone failed; with the centre along the normal the same task verifies). With the blended
  contact frame's normal instead of the smoothed one, a foot passing over a step's 3 cm
  edge ramp had its centre swing 3 cm within the ramp, and the fallback that plans the
  moderate suite's 0.1 m step down (MR from the periodic guess) stopped 3e-2 off; with the
  smoothed normal it verifies as before. In swing the same centre keeps the sphere above
  the terrain's tangent plane wherever the foot point is above the terrain (with the
  centre radius·e_z above it, a swinging sphere near a wall went 1.7 cm into it);
* the ground force acts through the foot-sphere centre (the polish's equations of motion);
* static torques, leg inertia and weight neglected, as the SRB neglects them:
  ``τ_i = −J_i(θ_i)ᵀ Rᵀ f_i`` (N·m), the torque the drives give against the force f_i of
  the ground on foot i (world, N), J_i = ∂(centre_i in the base frame)/∂θ_i;
* each shank (the body the knee joint moves, with every link fixed to it) is the collision
  geometry the simulation gives it, but the foot sphere (the contact), each solid taken as
  the capsule around it (``shank_capsules``): a cylinder or capsule as itself, a sphere as a
  capsule of length 0, a box as the capsule along its longest side whose radius is half the
  diagonal of its cross-section. Each capsule is represented by points of its axis at most
  ``SHANK_POINT_SPACING`` apart, each with the capsule's radius, but those whose ball lies
  inside the foot sphere (the foot, which may touch the terrain, meets it first).

Needs the robot's URDF and the ``sim`` extra (``full_robot`` reads the URDF through the
simulation's loader).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ciplan.model.rotations import rotation_matrix
from ciplan.model.srb import LAYOUT
from ciplan.terrain import Terrain


def sphere_normal(terrain: Terrain, radius: float, x, y):
    """The unit normal (3,) along which a sphere of ``radius`` m touching ``terrain`` at (x, y)
    has its centre: that of the terrain smoothed by the radius (``Terrain.smoothed``), which
    is a broad face's own normal (the V trough's walls) but turns gradually around an edge
    narrower than the sphere, as the sphere rolls over it (a box's 3 cm edge ramp), where the
    blended contact frame turns within its 5 mm (symbolic or NumPy)."""
    return terrain.smoothed(radius).normal(x, y)


CONTACT_NEWTON_STEPS = 3
"""Newton steps of :meth:`FootSphere.contact_point`, from the foot point the normal at the
centre gives (exact on a plane). Measured on 5000 random foot points each of the 0.1 m and
0.2 m steps, TOWR's stairs and slope and a box's corner: largest error 3e-5 to 2e-4 m from
that start, after one step 3e-9 to 2.5e-7, after two 1e-16 to 3e-13 (quadratic), so the
third leaves it at rounding, well inside the verifier's 1e-6 for the feet of the joints.
A fixed point iteration instead (the foot point from the normal at the last one) converged
by 0.2-0.66 per iteration (TOWR's slope at its top), 40 iterations for 1e-9 there."""


class FootSphere:
    """A foot sphere of ``radius`` m on ``terrain`` (None: level ground), placed as MR's leg
    postures and the verifiers place it: touching the terrain at the foot point, its centre
    ``foot + radius · n`` (``sphere_normal``; ``e_z`` on level ground).

    Symbolic (CasADi 3-vectors) or NumPy (..., 3). The polish and the simulator know the
    centre (the joints give it) and need the foot point: :meth:`contact_point` inverts the
    placement. Where the terrain is concave more sharply than the sphere (the bottom of the
    V trough, 1.05 m down, or of a gap) a centre touches two faces and has no single foot
    point: no foot reaches there."""

    def __init__(self, terrain: Terrain | None, radius: float):
        self.terrain, self.radius = terrain, float(radius)
        self.level = terrain is None or terrain.is_level

    def offset(self, foot):
        """radius · n at ``foot``: the centre's offset from the foot point, m."""
        if self.level:
            if _is_symbolic(foot):
                return ca.DM([0.0, 0.0, self.radius])
            return np.broadcast_to([0.0, 0.0, self.radius], np.shape(foot))
        if _is_symbolic(foot):
            return self.radius * sphere_normal(self.terrain, self.radius, foot[0], foot[1])
        foot = np.asarray(foot, dtype=float)
        if not foot.size:
            return np.zeros(foot.shape)
        return self.radius * sphere_normal(self.terrain, self.radius, foot[..., 0], foot[..., 1])

    def centre(self, foot):
        """The sphere's centre when it touches the terrain at ``foot``, m."""
        return foot + self.offset(foot)

    def contact_point(self, centre):
        """The foot point of a sphere centred at ``centre``: the p with
        ``p + radius · n(p) = centre`` (Newton's method in p's x and y), m."""
        if self.level:
            drop = ca.DM([0.0, 0.0, self.radius]) if _is_symbolic(centre) else np.array(
                [0.0, 0.0, self.radius])
            return centre - drop
        if _is_symbolic(centre):
            return self._contact_function(centre)
        centre = np.asarray(centre, dtype=float)
        if not centre.size:
            return centre.copy()
        flat = centre.reshape(-1, 3)
        points = np.asarray(self._contact_function.map(len(flat))(flat.T), dtype=float)
        return points.T.reshape(centre.shape)

    @cached_property
    def _contact_function(self) -> ca.Function:
        """centre (3) → foot point (3): :meth:`contact_point`'s expression, built once."""
        symbol = ca.MX if self.terrain.needs_mx else ca.SX
        xy, target = symbol.sym("xy", 2), symbol.sym("centre_xy", 2)
        smoothed = self.terrain.smoothed(self.radius)
        normal = smoothed.normal(xy[0], xy[1])
        residual = xy + self.radius * normal[:2] - target
        newton = ca.Function("sphere_newton_step", [xy, target], [
            xy - ca.solve(ca.jacobian(residual, xy), residual)])
        normal_at = ca.Function("sphere_normal", [xy], [normal])
        centre = symbol.sym("centre", 3)
        point = centre[:2] - self.radius * normal_at(centre[:2])[:2]
        for _ in range(CONTACT_NEWTON_STEPS):
            point = newton(point, centre[:2])
        return ca.Function("sphere_contact_point", [centre],
                           [centre - self.radius * normal_at(point)])


def _is_symbolic(value) -> bool:
    return isinstance(value, ca.SX | ca.MX)


IK_TOLERANCE = 1e-9
"""Largest foot error of :meth:`Legs.joint_angles`, m."""

SHANK_POINT_SPACING = 0.15
"""Largest distance between neighbouring points of a shank capsule's axis, m (ANYmal C: 2
points on the knee's drive housing, 2 on the shank's box, 3 on the 0.28 m foot adapter, whose
lowest lies inside the foot sphere and is left out)."""


@dataclass(frozen=True)
class Legs:
    """The full robot's legs as CasADi functions of the leg joint angles θ (12,)."""

    foot_centres: ca.Function
    """θ (12) → (3, 4): foot-sphere centres in the base frame (origin at the base link), m."""
    static_torques: ca.Function
    """(θ (12), forces in the base frame (3, 4)) → (12,): −J_i(θ_i)ᵀ f_i, N·m."""
    com_in_base: np.ndarray
    """Whole-body CoM in the base frame at the standing joint angles, m."""
    foot_radius: float
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    standing: np.ndarray
    """Standing joint angles (12,), rad."""
    branch_lower: np.ndarray
    branch_upper: np.ndarray
    """The joint range the postures keep (12,), rad: the URDF's, with each knee on the side of
    its straight angle where it stands (``knee_branch_bounds``)."""
    shank_points: ca.Function
    """θ (12) → (3, P): the points of the shanks' capsule axes, base frame, m."""
    shank_radius: np.ndarray
    """(P,) the radius of each shank point's capsule, m."""
    shank_legs: tuple[int, ...]
    """The leg (foot index) of each shank point."""

    def base_link_pose(self, x):
        """(origin (3,), rotation (3, 3)) of the base link of the plan state x (36,): the
        origin ``c − R c_B``, world, m (symbolic)."""
        rotation = rotation_matrix(x[LAYOUT.base_euler])
        return x[LAYOUT.base_position] - rotation @ ca.DM(self.com_in_base), rotation

    def shank_points_in_world(self, x, theta):
        """(3, P) the shank points at the plan state x (36,) and joint angles θ (12,), world,
        m (symbolic)."""
        origin, rotation = self.base_link_pose(x)
        return origin + rotation @ self.shank_points(theta)

    def centre_targets(self, x, terrain: Terrain | None = None):
        """(3, 4) where the plan state x (36,) puts each foot-sphere centre in the base frame:
        Rᵀ (r_i + radius·n_i − c) + c_B, n_i the normal a sphere of the foot's radius meets
        under foot i (:class:`FootSphere`; e_z on level ground or without a terrain), m
        (symbolic)."""
        rotation = rotation_matrix(x[LAYOUT.base_euler])
        sphere = FootSphere(terrain, self.foot_radius)
        columns = []
        for i in range(4):
            lifted = (sphere.centre(x[LAYOUT.foot(i, LAYOUT.foot_position)])
                      - x[LAYOUT.base_position])
            columns.append(rotation.T @ lifted + ca.DM(self.com_in_base))
        return ca.horzcat(*columns)

    def drive_torques(self, x, u, theta):
        """(12,) static joint torques −J_i(θ_i)ᵀ Rᵀ f_i at the posture θ, N·m (symbolic)."""
        rotation = rotation_matrix(x[LAYOUT.base_euler])
        forces = ca.horzcat(*[rotation.T @ u[LAYOUT.foot(i, LAYOUT.foot_force)]
                              for i in range(4)])
        return self.static_torques(theta, forces)

    @cached_property
    def _newton_functions(self) -> tuple[ca.Function, ca.Function]:
        """θ → the centres (12,), θ → their Jacobian (12, 12): the functions of
        :meth:`joint_angles`, built once."""
        theta = ca.SX.sym("theta", 12)
        centres = ca.vec(self.foot_centres(theta))
        return (ca.Function("centres", [theta], [centres]),
                ca.Function("jacobian", [theta], [ca.jacobian(centres, theta)]))

    def joint_angles(self, states: np.ndarray, guess: np.ndarray | None = None,
                     iterations: int = 50, terrain: Terrain | None = None) -> np.ndarray:
        """(K, 12) joint angles putting the feet of states (K, 36) where they are on
        ``terrain`` (``centre_targets``; Newton on each leg from ``guess`` (12,) or the
        standing angles, each sample from the last, within the branch bounds; a foot out of
        reach gets the closest posture the steps reach), rad."""
        residual, jacobian = self._newton_functions
        symbol = ca.MX if terrain is not None and terrain.needs_mx else ca.SX
        x = symbol.sym("x", LAYOUT.nx)
        targets = ca.Function("targets", [x], [ca.vec(self.centre_targets(x, terrain))])
        theta = np.array(self.standing if guess is None else guess, dtype=float)
        result = np.zeros((len(states), 12))
        for k, state in enumerate(np.asarray(states, dtype=float)):
            target = np.asarray(targets(state)).ravel()
            for _ in range(iterations):
                error = target - np.asarray(residual(theta)).ravel()
                if np.abs(error).max() < IK_TOLERANCE:
                    break
                full = np.asarray(jacobian(theta))
                for i in range(4):
                    rows = slice(3 * i, 3 * i + 3)
                    block = full[rows, rows]
                    step = np.linalg.solve(block.T @ block + 1e-8 * np.eye(3),
                                           block.T @ error[rows])
                    theta[rows] += np.clip(step, -0.3, 0.3)
                theta = np.clip(theta, self.branch_lower, self.branch_upper)
            result[k] = theta
        return result


def _capsule(kind: str, size: np.ndarray, position: np.ndarray, rotation: np.ndarray):
    """(axis end a, axis end b, radius) of the capsule around a collision solid of MuJoCo type
    ``kind`` ("sphere", "capsule", "cylinder" or "box"; MuJoCo's ``size``), placed at
    ``position``, ``rotation`` in its body's frame, m."""
    if kind == "sphere":
        return position, position, float(size[0])
    if kind in ("capsule", "cylinder"):
        half = float(size[1]) * rotation[:, 2]
        return position - half, position + half, float(size[0])
    longest = int(np.argmax(size[:3]))
    others = [size[j] for j in range(3) if j != longest]
    half = float(size[longest]) * rotation[:, longest]
    return position - half, position + half, float(np.hypot(*others))


def shank_capsules(robot) -> list[list[tuple[np.ndarray, np.ndarray, float]]]:
    """Per leg (foot order), the capsules (a, b, radius) around the collision solids of the
    body its knee joint moves, but its foot sphere: axis ends in the knee joint's frame, m.
    Read from the robot's MuJoCo model (the URDF's collision geometry, meshes as their
    bounding boxes, links fixed to the shank merged into it: ``ciplan.sim.model``)."""
    from ciplan.errors import InputError
    from ciplan.sim._gl import import_mujoco
    from ciplan.sim.model import load_models

    mujoco = import_mujoco()
    models = load_models(robot)
    model = models.mj_model
    kinds = {int(getattr(mujoco.mjtGeom, f"mjGEOM_{kind.upper()}")): kind
             for kind in ("sphere", "capsule", "cylinder", "box")}
    legs = []
    for leg in range(4):
        knee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                 models.joint_names[3 * leg + 2])
        body = model.jnt_bodyid[knee]
        capsules = []
        for geom in range(model.ngeom):
            if model.geom_bodyid[geom] != body or geom in models.foot_geom_ids:
                continue
            kind = kinds.get(int(model.geom_type[geom]))
            if kind is None:
                raise InputError(f"robot '{robot.name}': a collision solid of the shank of "
                                 f"joint {models.joint_names[3 * leg + 2]} is neither a "
                                 "sphere, capsule, cylinder nor box")
            rotation = np.zeros(9)
            mujoco.mju_quat2Mat(rotation, model.geom_quat[geom])
            capsules.append(_capsule(kind, np.array(model.geom_size[geom]),
                                     np.array(model.geom_pos[geom]), rotation.reshape(3, 3)))
        legs.append(capsules)
    return legs


def _axis_points(a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """Points from a to b at most ``SHANK_POINT_SPACING`` apart (a alone if b = a)."""
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        return [a]
    count = int(np.ceil(length / SHANK_POINT_SPACING)) + 1
    return [a + (b - a) * s for s in np.linspace(0.0, 1.0, count)]


KNEE_SAMPLES = 4001
"""Knee angles sampled over a turn to find each leg's straight knee (``knee_branch_bounds``)."""


def knee_branch_bounds(foot_centres: ca.Function, hip_origins: ca.Function,
                       standing: np.ndarray, lower: np.ndarray,
                       upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (12,) joint bounds that keep each knee on its standing side of straight.

    A leg of three joints reaches most foot points with its knee bent either way, and the two
    ways meet where the knee is straight (the foot as far from the hip flexion axis as the
    leg reaches). Near there the two branches are close, so a joint speed limit does not keep
    a leg on its branch: MR's fixed trot on the V trough (v_trough_5) carried the right hind
    knee from +0.26 to −0.80 rad in one step as the leg stretched back at the edge of its
    reach, and stood it loaded at −1.64 rad (0.60 of the effort limit), where the verifier's
    legs, and the simulator's and the polish's, which all follow the legs from the standing
    posture, keep it at +1.09 rad and ask 1.43 of the limit for the same force. A plan file
    carries no joint angles, so the branch the legs stand on is the one every consumer can
    rebuild: the standing one. The straight angle is the knee angle of the largest distance
    from the hip flexion joint to the foot centre (sampled over a turn around the standing
    knee, ``KNEE_SAMPLES``), which depends on the knee angle alone."""
    lower, upper = np.array(lower, dtype=float), np.array(upper, dtype=float)
    for leg in range(4):
        knee = 3 * leg + 2
        angles = standing[knee] + np.linspace(-np.pi, np.pi, KNEE_SAMPLES)
        postures = np.tile(standing[:, None], (1, KNEE_SAMPLES))
        postures[knee] = angles
        centres = np.asarray(foot_centres.map(KNEE_SAMPLES)(postures))[:, leg::4]  # (3, S)
        hips = np.asarray(hip_origins.map(KNEE_SAMPLES)(postures))[:, 3 * leg + 1::12]
        straight = float(angles[np.argmax(np.linalg.norm(centres - hips, axis=0))])
        if standing[knee] > straight:
            lower[knee] = max(lower[knee], straight)
        else:
            upper[knee] = min(upper[knee], straight)
    return lower, upper


def legs_of(robot) -> Legs:
    """The legs of ``robot`` (a Robot with a URDF) from its URDF (``ciplan.polish.model``)."""
    from ciplan.polish.model import SymbolicRobot, full_robot

    full = full_robot(robot)
    symbolic = SymbolicRobot(full)
    theta = ca.SX.sym("theta", 12)
    at_origin = ca.vertcat(ca.SX.zeros(6), theta)  # base link at the origin, unrotated
    centres = symbolic.feet(at_origin) + ca.DM([0.0, 0.0, full.foot_radius])
    forces = ca.SX.sym("forces_in_base", 3, 4)
    torques = ca.vertcat(*[
        -ca.jacobian(centres[:, i], theta[3 * i:3 * i + 3]).T @ forces[:, i] for i in range(4)])
    origins, rotations = symbolic.joint_frames(at_origin)
    points, radius, point_legs = [], [], []
    for leg, capsules in enumerate(shank_capsules(robot)):
        knee, foot = 3 * leg + 2, np.asarray(full.foot_offset[leg])  # both in the knee's frame
        for a, b, capsule_radius in capsules:
            for point in _axis_points(a, b):
                if np.linalg.norm(point - foot) + capsule_radius <= full.foot_radius:
                    continue  # inside the foot sphere: the foot meets the terrain first
                points.append(origins[:, knee] + rotations[:, 3 * knee:3 * knee + 3] @ point)
                radius.append(capsule_radius)
                point_legs.append(leg)
    foot_centres = ca.Function("foot_centres", [theta], [centres])
    standing = np.asarray(full.standing, dtype=float)
    branch_lower, branch_upper = knee_branch_bounds(
        foot_centres, ca.Function("joint_origins", [theta], [origins]), standing,
        full.position_lower, full.position_upper)
    return Legs(foot_centres=foot_centres,
                static_torques=ca.Function("static_torques", [theta, forces], [torques]),
                com_in_base=np.asarray(full.com_in_base, dtype=float),
                foot_radius=float(full.foot_radius),
                effort_limit=np.asarray(full.effort_limit, dtype=float),
                velocity_limit=np.asarray(full.velocity_limit, dtype=float),
                position_lower=np.asarray(full.position_lower, dtype=float),
                position_upper=np.asarray(full.position_upper, dtype=float),
                standing=standing, branch_lower=branch_lower, branch_upper=branch_upper,
                shank_points=ca.Function("shank_points", [theta], [ca.horzcat(*points)]),
                shank_radius=np.array(radius), shank_legs=tuple(point_legs))
