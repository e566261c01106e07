"""The Plan type and its file format.

File format (version 1): a NumPy ``.npz`` archive (no pickles) with one array per field
below and a ``meta`` entry holding a UTF-8 JSON document::

    meta = {"format": "ciplan-plan", "format_version": 1, "software_version": ...,
            "robot": {...}, "goal": {...}, "terrain": {...}, "status": "verified" | ...,
            "stages": [...per-stage solver statistics...], "settings": {...}}

Arrays (SI units, world frame; N intervals, N+1 time samples; feet LH, RH, LF, RF):

    t                      (N+1,)     s
    base_position          (N+1, 3)   m, CoM
    base_euler_zyx         (N+1, 3)   rad, ordered (yaw, pitch, roll)
    base_linear_velocity   (N+1, 3)   m/s
    base_angular_velocity  (N+1, 3)   rad/s, world frame
    foot_position          (N+1, 4, 3) m
    foot_velocity          (N+1, 4, 3) m/s
    foot_force             (N, 4, 3)  N, force of the ground on the foot; input k acts on [t_k, t_k+1)
    foot_acceleration      (N, 4, 3)  m/s^2
    contact                (N, 4)     contact mode z in [0, 1]
    discovery/<name>       optional: the discovery-stage solution sampled on the same grid
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ciplan import __version__
from ciplan._atomic import atomic_path
from ciplan.errors import PlanFileError

FORMAT_NAME = "ciplan-plan"
FORMAT_VERSION = 1

STATE_FIELDS = ("base_position", "base_euler_zyx", "base_linear_velocity",
                "base_angular_velocity", "foot_position", "foot_velocity")
INPUT_FIELDS = ("foot_force", "foot_acceleration")
TRAJECTORY_FIELDS = STATE_FIELDS + INPUT_FIELDS + ("contact",)


@dataclass
class Plan:
    """A motion plan on a uniform time grid (see the module docstring for the arrays)."""

    t: np.ndarray
    base_position: np.ndarray
    base_euler_zyx: np.ndarray
    base_linear_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    foot_position: np.ndarray
    foot_velocity: np.ndarray
    foot_force: np.ndarray
    foot_acceleration: np.ndarray
    contact: np.ndarray
    robot: dict
    goal: dict
    terrain: dict = field(default_factory=lambda: {"name": "flat", "ground_height": 0.0})
    status: str = "unverified"
    integrator: str = "forward_euler"
    stages: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    software_version: str = __version__
    discovery: dict | None = None
    verification: dict | None = None  # the verifier's report (to_dict) when the planner ran it

    def __post_init__(self):
        self._check_shapes()

    @property
    def n_intervals(self) -> int:
        return len(self.t) - 1

    @property
    def dt(self) -> np.ndarray:
        """Interval lengths, (N,), s."""
        return np.diff(self.t)

    def _check_shapes(self) -> None:
        n = len(self.t) - 1
        if n < 1:
            raise PlanFileError("plan: 't' needs at least two samples")
        expected = {
            "base_position": (n + 1, 3), "base_euler_zyx": (n + 1, 3),
            "base_linear_velocity": (n + 1, 3), "base_angular_velocity": (n + 1, 3),
            "foot_position": (n + 1, 4, 3), "foot_velocity": (n + 1, 4, 3),
            "foot_force": (n, 4, 3), "foot_acceleration": (n, 4, 3), "contact": (n, 4),
        }
        for name, shape in expected.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise PlanFileError(f"plan: '{name}' has shape {value.shape}, expected {shape}")
            if not np.all(np.isfinite(value)):
                raise PlanFileError(f"plan: '{name}' contains NaN or infinite values")
            setattr(self, name, value)
        if np.any(np.diff(self.t) <= 0):
            raise PlanFileError("plan: 't' must be strictly increasing")
        for name, arrays in (self.discovery or {}).items():
            if np.shape(arrays) != expected.get(name, np.shape(arrays)):
                raise PlanFileError(f"plan: 'discovery/{name}' has shape {np.shape(arrays)}")

    def states(self) -> np.ndarray:
        """Stacked states (N+1, 36) in the model's layout."""
        from ciplan.model.srb import pack_state

        return pack_state(self.base_position, self.base_euler_zyx, self.base_linear_velocity,
                          self.base_angular_velocity, self.foot_position, self.foot_velocity)

    def inputs(self) -> np.ndarray:
        """Stacked inputs (N, 24) in the model's layout."""
        n = self.n_intervals
        return np.concatenate([self.foot_force.reshape(n, 12),
                               self.foot_acceleration.reshape(n, 12)], axis=1)

    def meta(self) -> dict:
        return {
            "format": FORMAT_NAME, "format_version": FORMAT_VERSION,
            "software_version": self.software_version, "robot": self.robot, "goal": self.goal,
            "terrain": self.terrain, "status": self.status, "integrator": self.integrator,
            "stages": self.stages, "settings": self.settings, "verification": self.verification,
        }

    def save(self, path: str | Path) -> Path:
        """Write the plan atomically (temporary file, then rename); returns the path."""
        path = Path(path)
        arrays = {name: getattr(self, name) for name in ("t",) + TRAJECTORY_FIELDS}
        for name, value in (self.discovery or {}).items():
            arrays[f"discovery/{name}"] = np.asarray(value, dtype=float)
        meta = json.dumps(self.meta(), default=_json_default)
        arrays["meta"] = np.frombuffer(meta.encode(), dtype=np.uint8)
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as handle:
                np.savez_compressed(handle, **arrays)
        return path


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


def load_plan(path: str | Path) -> Plan:
    """Read a plan file; a truncated, foreign or newer-version file raises PlanFileError."""
    path = Path(path)
    if not path.is_file():
        raise PlanFileError(f"plan file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as archive:
            contents = {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as error:
        raise PlanFileError(f"{path}: not a readable plan file ({error})") from None
    if "meta" not in contents:
        raise PlanFileError(f"{path}: not a ciplan plan file (no 'meta' entry)")
    try:
        meta = json.loads(contents.pop("meta").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError):
        raise PlanFileError(f"{path}: the plan's 'meta' entry is not valid JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise PlanFileError(f"{path}: not a ciplan plan file")
    version = meta.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
        raise PlanFileError(
            f"{path}: plan format version {version} is not supported by this ciplan "
            f"({__version__} reads versions 1..{FORMAT_VERSION}); upgrade ciplan"
        )
    missing = [name for name in ("t",) + TRAJECTORY_FIELDS if name not in contents]
    if missing:
        raise PlanFileError(f"{path}: plan file lacks the arrays {', '.join(missing)}")
    discovery = {name.split("/", 1)[1]: value for name, value in contents.items()
                 if name.startswith("discovery/")} or None
    try:
        return Plan(
            **{name: contents[name] for name in ("t",) + TRAJECTORY_FIELDS},
            robot=meta.get("robot", {}), goal=meta.get("goal", {}),
            terrain=meta.get("terrain", {"name": "flat", "ground_height": 0.0}),
            status=meta.get("status", "unverified"),
            integrator=meta.get("integrator", "forward_euler"),
            stages=meta.get("stages", []), settings=meta.get("settings", {}),
            software_version=meta.get("software_version", "unknown"), discovery=discovery,
            verification=meta.get("verification"),
        )
    except PlanFileError as error:
        raise PlanFileError(f"{path}: {error}") from None


def plan_from_trajectories(t, states: np.ndarray, inputs: np.ndarray, contact: np.ndarray,
                           **meta) -> Plan:
    """A Plan from stacked model states (N+1, 36) and inputs (N, 24)."""
    from ciplan.model.srb import unpack_input, unpack_state

    return Plan(t=np.asarray(t, dtype=float), **unpack_state(np.asarray(states)),
                **unpack_input(np.asarray(inputs)), contact=np.asarray(contact), **meta)

