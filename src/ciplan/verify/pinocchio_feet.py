"""The robot's URDF in pinocchio with a frame at the centre of each foot's collision sphere.

Shared by the verifier's full-robot checks (``full_robot``) and its static joint-torque check
(``joint_torques``); nothing here is the planner's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ciplan.errors import InputError


@dataclass
class FootSphereModel:
    """Pinocchio ``model`` (free-flyer base) of ``urdf`` and its collision ``geometry``;
    ``frames`` the ids of the added sphere-centre frames in the robot's foot order, ``spheres``
    the indices of the foot spheres in ``geometry.geometryObjects``; ``radius`` (4,) m."""

    pin: Any
    model: Any
    urdf: Any
    srdf: Any
    frames: list[int]
    radius: np.ndarray
    geometry: Any
    spheres: list[int]


def foot_sphere_model(robot, frame_prefix: str) -> FootSphereModel:
    """Load ``robot``'s URDF and add an operational frame named ``frame_prefix + foot frame``
    at each foot's collision sphere; a foot frame without a sphere is an InputError."""
    import pinocchio as pin

    from ciplan.robots.urdf_import import description_files

    urdf, srdf = description_files(robot)
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                     package_dirs=[str(p) for p in urdf.resolve().parents])
    frames, radius, sphere_indices = [], [], []
    for frame_name in robot.foot_frames:
        frame_id = model.getFrameId(frame_name)
        spheres = [i for i, g in enumerate(geometry.geometryObjects) if g.parentFrame == frame_id
                   and type(g.geometry).__name__ == "Sphere"]
        if not spheres:
            raise InputError(f"foot frame {frame_name} carries no collision sphere")
        sphere = geometry.geometryObjects[spheres[0]]
        frame = model.frames[frame_id]
        frames.append(model.addFrame(pin.Frame(
            f"{frame_prefix}{frame_name}", frame.parentJoint, frame_id,
            sphere.placement, pin.FrameType.OP_FRAME)))
        radius.append(float(sphere.geometry.radius))
        sphere_indices.append(spheres[0])
    return FootSphereModel(pin, model, urdf, srdf, frames, np.array(radius), geometry,
                           sphere_indices)
