"""Robot parameter files and their loader.

A robot is a small TOML file (see ``data/anymal_c.toml``) with the single-rigid-body (SRB)
parameters derived from the robot's real URDF: mass, composite inertia, nominal stance and
limits. ``load_robot`` takes a shipped name (``anymal_c``) or a path to such a file.
"""

from __future__ import annotations

import tomllib
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ciplan.errors import InputError, validation_message

FOOT_NAMES = ("LH", "RH", "LF", "RF")
"""Foot order used everywhere: left hind, right hind, left front, right front."""

Vector3 = tuple[float, float, float]


class FootLimits(BaseModel):
    """Kinematic box of one foot in the base frame, relative to the CoM (m)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
    nominal: Vector3 = Field(description="nominal foot position in the base frame, m")
    box_min: Vector3 = Field(description="lower corner of the reachable box, base frame, m")
    box_max: Vector3 = Field(description="upper corner of the reachable box, base frame, m")


class Robot(BaseModel):
    """SRB parameters and limits of a legged robot (SI units).

    Positions are in the base frame with its origin at the CoM of the whole robot at the
    nominal (standing) configuration; the base frame axes are the base link's.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: str
    description: str = ""
    source: str = Field("", description="where the numbers come from (URDF, SRDF state)")
    mass: float = Field(gt=0, description="total mass, kg")
    inertia: tuple[Vector3, Vector3, Vector3] = Field(
        description="composite rotational inertia about the CoM, base frame, kg m^2"
    )
    gravity: float = Field(9.81, gt=0, description="magnitude of gravity, m/s^2")
    nominal_base_height: float = Field(gt=0, description="CoM height above flat ground, m")
    mu: float = Field(gt=0, description="friction coefficient")
    max_normal_force: float = Field(gt=0, description="normal force limit per foot, N")
    max_foot_velocity: float = Field(gt=0, description="horizontal foot speed limit per axis (x, y), m/s")
    max_foot_vertical_velocity: float = Field(gt=0, description="vertical foot speed limit, m/s")
    min_swing_duration: float = Field(gt=0, description="shortest swing phase, s")
    min_stance_duration: float = Field(gt=0, description="shortest stance phase, s")
    foot_radius: float = Field(0.0, ge=0, description="radius of the feet's contact spheres, m "
                               "(0: point feet); off level ground a foothold keeps this far from "
                               "the terrain's edges")
    urdf: str = Field("", description="the full robot's URDF: a path inside example-robot-data's "
                                      "robots folder, or a file path (empty: SRB only)")
    srdf: str = Field("", description="its SRDF (with the standing state, srdf_state), same "
                                      "convention; empty: standing by inverse kinematics")
    foot_frames: tuple[str, ...] = Field((), description="URDF foot frames, foot order LH, RH, LF, RF")
    srdf_state: str = Field("standing", description="the SRDF reference configuration of the "
                            "standing pose (with an SRDF)")
    standing_base_height: float | None = Field(
        None, gt=0, description="without an SRDF: height of the base link's origin above flat "
        "ground in the standing pose found by inverse kinematics (feet below the hip flexion "
        "joints), m; absent when an SRDF state is the pose")
    feet: dict[str, FootLimits]

    @field_validator("feet")
    @classmethod
    def _four_named_feet(cls, feet: dict[str, FootLimits]) -> dict[str, FootLimits]:
        if tuple(feet) != FOOT_NAMES:
            raise ValueError(f"feet must be exactly {FOOT_NAMES} in that order, got {tuple(feet)}")
        return feet

    @field_validator("foot_frames")
    @classmethod
    def _four_foot_frames(cls, frames: tuple[str, ...]) -> tuple[str, ...]:
        if frames and len(frames) != len(FOOT_NAMES):
            raise ValueError(f"foot_frames must name {len(FOOT_NAMES)} frames ({FOOT_NAMES}), "
                             f"got {len(frames)}")
        return frames

    @field_validator("inertia")
    @classmethod
    def _positive_definite(cls, inertia):
        matrix = np.asarray(inertia, dtype=float)
        if not np.allclose(matrix, matrix.T, atol=1e-9) or np.linalg.eigvalsh(matrix).min() <= 0:
            raise ValueError("inertia must be symmetric positive definite")
        return inertia

    @cached_property
    def inertia_matrix(self) -> np.ndarray:
        """Body-frame inertia about the CoM, (3, 3), kg m^2."""
        return np.asarray(self.inertia, dtype=float)

    @cached_property
    def nominal_feet(self) -> np.ndarray:
        """Nominal foot positions in the base frame, (4, 3), m."""
        return np.array([self.feet[name].nominal for name in FOOT_NAMES])

    @cached_property
    def box_min(self) -> np.ndarray:
        return np.array([self.feet[name].box_min for name in FOOT_NAMES])

    @cached_property
    def box_max(self) -> np.ndarray:
        return np.array([self.feet[name].box_max for name in FOOT_NAMES])

    @cached_property
    def foot_reach(self) -> float:
        """The farthest a foot can be from the CoM (its kinematic box's farthest corner), m,
        whatever the base's attitude."""
        corners = np.stack([np.where(np.array([i, j, k]) > 0, self.box_max, self.box_min)
                            for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        return float(np.linalg.norm(corners, axis=-1).max())

    @cached_property
    def foot_velocity_limits(self) -> np.ndarray:
        """Per-axis foot speed limits (x, y, z), world frame, m/s: eq. (17) as a box."""
        return np.array([self.max_foot_velocity, self.max_foot_velocity,
                         self.max_foot_vertical_velocity])

    @property
    def weight(self) -> float:
        """m·g, N."""
        return self.mass * self.gravity

    def summary(self) -> dict:
        """A plain dict of the parameters, for plan files and reports (unset optional
        fields left out)."""
        return self.model_dump(mode="json", exclude_none=True)


def _data_dir():
    return resources.files("ciplan.robots") / "data"


def shipped_robots() -> list[str]:
    """Names of the robots shipped with the package."""
    return sorted(p.name.removesuffix(".toml") for p in _data_dir().iterdir() if p.name.endswith(".toml"))


def robot_from_dict(data: dict, origin: str = "robot") -> Robot:
    try:
        return Robot.model_validate(data)
    except ValidationError as error:
        raise InputError(validation_message(error, origin, Robot)) from None


def load_robot(name_or_path: str | Path | Robot) -> Robot:
    """A shipped robot by name (e.g. ``anymal_c``) or a robot TOML file by path."""
    if isinstance(name_or_path, Robot):
        return name_or_path
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name.endswith(".toml") or path.exists():
        if not path.is_file():
            raise InputError(f"robot file not found: {path}")
        raw = path.read_bytes()
        origin = str(path)
    else:
        candidate = _data_dir() / f"{text_name}.toml"
        if not candidate.is_file():
            raise InputError(
                f"unknown robot '{text_name}'; known robots: {', '.join(shipped_robots())}"
            )
        raw = candidate.read_bytes()
        origin = f"robot '{text_name}'"
    try:
        data = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{origin}: not valid TOML: {error}") from None
    return robot_from_dict(data, origin)
