"""How far the shanks of an SRB plan's legs stay above its terrain, with pinocchio as the model.

Nothing here is shared with the planner's condition (``ciplan.conditions``
``shanks_clear_terrain``, ``ciplan.model.legs``): pinocchio reads the URDF's collision
geometry, the legs' joint angles are the verifier's own (``joint_torques.plan_postures``, at
samples 1..N, where the plan's forces act), and each shank solid is judged by points of its
own surface, not by the capsule around it that the planner takes. The shank of a leg is
every collision solid on the body its knee joint moves (the foot's link fixed to it
included) but the foot sphere, which is the contact.

A solid is clear of a height-map terrain when every point of it is above the terrain under
that point; the lowest point of the solid on each vertical line is on its surface, so the
surface's points, ``SURFACE_SPACING`` apart, are the ones checked (a point's clearance is its
height above the terrain as written under it, m; negative: inside the terrain).
"""

from __future__ import annotations

import itertools

import numpy as np

from ciplan.errors import InputError

SURFACE_SPACING = 0.01
"""Largest distance between neighbouring surface points of a solid, m: between two points
the surface can dip below them by at most r(1 − cos(spacing / 2r)), 0.2 mm on ANYmal C's 6 cm
knee housing (on level ground; ANYmal C: 1,450 points per leg, about 1 s for a plan of 3 s)."""


def _circle(radius: float) -> np.ndarray:
    """(M, 2) points of a circle of ``radius``, at most ``SURFACE_SPACING`` apart."""
    count = max(16, int(np.ceil(2 * np.pi * radius / SURFACE_SPACING)))
    angles = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    return radius * np.column_stack([np.cos(angles), np.sin(angles)])


def _steps(low: float, high: float) -> np.ndarray:
    return np.linspace(low, high, max(2, int(np.ceil((high - low) / SURFACE_SPACING)) + 1))


def _disc(radius: float) -> np.ndarray:
    """(M, 2) points filling a disc (its rim and rings inside it)."""
    rings = [_circle(r) for r in _steps(0.0, radius)[1:]]
    return np.vstack([np.zeros((1, 2))] + rings)


def sphere_points(radius: float) -> np.ndarray:
    """(M, 3) points of the surface of a sphere of ``radius`` about its centre, rings of
    latitude at most ``SURFACE_SPACING`` apart, m."""
    rings = []
    for polar in _steps(0.0, np.pi):
        ring = _circle(radius * np.sin(polar))
        rings.append(np.column_stack([ring, np.full(len(ring), radius * np.cos(polar))]))
    return np.vstack(rings)


def surface_points(geometry) -> np.ndarray:
    """(M, 3) points of the surface of a coal solid in its own frame, m: a sphere, a box, a
    cylinder or capsule (axis z); InputError for another shape."""
    kind = type(geometry).__name__
    if kind == "Sphere":
        return sphere_points(float(geometry.radius))
    if kind in ("Cylinder", "Capsule"):
        r, half = float(geometry.radius), float(geometry.halfLength)
        ring = _circle(r)
        side = np.vstack([np.column_stack([ring, np.full(len(ring), z)])
                          for z in _steps(-half, half)])
        if kind == "Cylinder":
            disc = _disc(r)
            ends = [np.column_stack([disc, np.full(len(disc), z)]) for z in (-half, half)]
        else:
            ends = []
            for sign in (-1.0, 1.0):
                for a in _steps(0.0, 0.5 * np.pi):
                    ends.append(np.column_stack([np.cos(a) * ring,
                                                 np.full(len(ring), sign * (half + r * np.sin(a)))]))
        return np.vstack([side] + ends)
    if kind == "Box":
        half = np.asarray(geometry.halfSide, dtype=float)
        faces = []
        for axis in range(3):
            u, v = [j for j in range(3) if j != axis]
            grid_u, grid_v = np.meshgrid(_steps(-half[u], half[u]), _steps(-half[v], half[v]))
            for sign in (-1.0, 1.0):
                face = np.zeros((grid_u.size, 3))
                face[:, u], face[:, v], face[:, axis] = grid_u.ravel(), grid_v.ravel(), sign * half[axis]
                faces.append(face)
        return np.vstack(faces)
    raise InputError(f"the shank check knows spheres, capsules, cylinders and boxes, not a {kind}")


class ShankModel:
    """Each leg's shank solids in pinocchio: their surface points in their joint's frame."""

    def __init__(self, legs):
        model, geometry = legs.model, legs.geometry
        self.legs = legs
        self.knees, self.points = [], []
        for leg, frame in enumerate(legs.frames):
            knee = model.frames[frame].parentJoint
            pieces = []
            for index, solid in enumerate(geometry.geometryObjects):
                if solid.parentJoint != knee or index == legs.foot_spheres[leg]:
                    continue
                local = surface_points(solid.geometry)
                placement = solid.placement
                pieces.append(local @ np.array(placement.rotation).T
                              + np.array(placement.translation))
            self.knees.append(knee)
            self.points.append(np.vstack(pieces) if pieces else np.zeros((0, 3)))
        if not any(len(points) for points in self.points):
            raise InputError("the robot's URDF gives its shanks no collision solid")

    def world_points(self, q: np.ndarray) -> list[np.ndarray]:
        """Per leg, (M, 3) its shank's surface points at configuration q, world, m."""
        pin, model, data = self.legs.pin, self.legs.model, self.legs.data
        pin.forwardKinematics(model, data, q)
        result = []
        for knee, points in zip(self.knees, self.points):
            frame = data.oMi[knee]
            result.append(points @ np.array(frame.rotation).T + np.array(frame.translation))
        return result


def shank_clearance(plan, robot, terrain, rotations: np.ndarray) -> np.ndarray:
    """(N, 4) the least clearance of each leg's shank above the terrain at samples 1..N of
    ``plan`` (rotations (N+1, 3, 3) its base orientations), m (negative: in the terrain)."""
    from ciplan.verify.joint_torques import LegTorqueModel, plan_postures

    legs = LegTorqueModel(robot)
    shanks = ShankModel(legs)
    postures, _ = plan_postures(plan, legs, terrain, rotations)
    points = np.array([np.vstack(shanks.world_points(q)) for q in postures])  # (N, M, 3)
    heights = terrain.height(points[..., 0], points[..., 1])
    gaps = points[..., 2] - heights
    ends = np.cumsum([0] + [len(p) for p in shanks.points])
    return np.column_stack([gaps[:, a:b].min(axis=1, initial=np.inf)
                            for a, b in itertools.pairwise(ends)])
