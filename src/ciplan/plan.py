"""The Plan type and its file format.

File format (version 2; version 1 files, which hold no joints, still load): a NumPy
``.npz`` archive (no pickles) with one array per field below and a ``meta`` entry holding a
UTF-8 JSON document::

    meta = {"format": "ciplan-plan", "format_version": 2, "software_version": ...,
            "robot": {...}, "goal": {...}, "terrain": {...}, "status": "verified" | ...,
            "stages": [...per-stage solver statistics...], "settings": {...},
            "verification": {...}, "attempts": [...]}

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
Polished plans (``ciplan polish``, full robot) add the meta entry ``joint_names`` (URDF joint
names, n_j of them) and the arrays
    joint_position         (N+1, n_j) rad
    joint_velocity         (N+1, n_j) rad/s
    joint_torque           (N, n_j)   N m; input k acts on [t_k, t_k+1)
with base, feet, forces and contact those of the polished motion.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ciplan import __version__
from ciplan._atomic import atomic_path
from ciplan.errors import PlanFileError

FORMAT_NAME = "ciplan-plan"
FORMAT_VERSION = 2

STATE_FIELDS = ("base_position", "base_euler_zyx", "base_linear_velocity",
                "base_angular_velocity", "foot_position", "foot_velocity")
INPUT_FIELDS = ("foot_force", "foot_acceleration")
TRAJECTORY_FIELDS = STATE_FIELDS + INPUT_FIELDS + ("contact",)
JOINT_FIELDS = ("joint_position", "joint_velocity", "joint_torque")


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
    terrain: dict = field(default_factory=lambda: {"name": "flat"})
    status: str = "unverified"
    integrator: str = "forward_euler"
    stages: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    software_version: str = __version__
    discovery: dict | None = None
    verification: dict | None = None  # the verifier's report (to_dict) when the planner ran it
    attempts: list = field(default_factory=list)  # every attempt of the planner (see pipeline)
    joint_names: list | None = None  # polished plans: the joint arrays below, URDF names
    joint_position: np.ndarray | None = None
    joint_velocity: np.ndarray | None = None
    joint_torque: np.ndarray | None = None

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
        present = [name for name in JOINT_FIELDS if getattr(self, name) is not None]
        if present and (len(present) < len(JOINT_FIELDS) or not self.joint_names):
            raise PlanFileError("plan: joint arrays need all of joint_names, "
                                f"{', '.join(JOINT_FIELDS)}; got {', '.join(present)}")
        if present:
            n_j = len(self.joint_names)
            for name, rows in zip(JOINT_FIELDS, (n + 1, n + 1, n)):
                value = np.asarray(getattr(self, name), dtype=float)
                if value.shape != (rows, n_j) or not np.all(np.isfinite(value)):
                    raise PlanFileError(f"plan: '{name}' has shape {value.shape} or non-finite "
                                        f"values, expected finite ({rows}, {n_j})")
                setattr(self, name, value)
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

    @property
    def polished(self) -> bool:
        """True for a full-robot plan (joint trajectories and torques)."""
        return self.joint_position is not None

    def meta(self) -> dict:
        joints = {"joint_names": list(self.joint_names)} if self.polished else {}
        return joints | {
            "format": FORMAT_NAME, "format_version": FORMAT_VERSION,
            "software_version": self.software_version, "robot": self.robot, "goal": self.goal,
            "terrain": self.terrain, "status": self.status, "integrator": self.integrator,
            "stages": self.stages, "settings": self.settings, "verification": self.verification,
            "attempts": self.attempts,
        }

    def save(self, path: str | Path) -> Path:
        """Write the plan atomically (temporary file, then rename); returns the path."""
        path = Path(path)
        arrays = {name: getattr(self, name) for name in ("t",) + TRAJECTORY_FIELDS}
        for name, value in (self.discovery or {}).items():
            arrays[f"discovery/{name}"] = np.asarray(value, dtype=float)
        if self.polished:
            arrays.update({name: getattr(self, name) for name in JOINT_FIELDS})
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


_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip member, or an empty zip archive
_NPY_MAGIC = b"\x93NUMPY"

# Types of the meta entries (the goal's numbers are checked one by one below).
_META_TYPES = {"robot": dict, "goal": dict, "terrain": dict, "status": str, "integrator": str,
               "stages": list, "settings": dict, "software_version": str, "verification": dict,
               "attempts": list, "joint_names": list}
_GOAL_NUMBERS = ("x", "y", "yaw", "horizon", "position_tolerance", "yaw_tolerance")


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    """All arrays of an .npz archive; anything that is not a readable archive raises."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(8)
    except OSError as error:
        reason = (error.strerror or str(error)).lower()
        raise PlanFileError(f"{path}: cannot read the file ({reason})") from None
    if not head:
        raise PlanFileError(f"{path}: not a readable plan file (the file is empty)")
    if head.startswith(_NPY_MAGIC):
        raise PlanFileError(f"{path}: not a readable plan file (a single NumPy array, "
                            ".npy, not an .npz archive)")
    if not head.startswith(_ZIP_MAGIC):
        raise PlanFileError(f"{path}: not a readable plan file (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except ValueError as error:
        if "pickle" in str(error):
            raise PlanFileError(f"{path}: not a readable plan file (it holds Python objects, "
                                "which plan files never do; not loaded, for safety)") from None
        raise PlanFileError(f"{path}: not a readable plan file (damaged: {_short(error)})"
                            ) from None
    except (zipfile.BadZipFile, EOFError):
        raise PlanFileError(f"{path}: not a readable plan file (damaged or truncated: the "
                            ".npz archive is incomplete or corrupt)") from None
    except OSError as error:
        raise PlanFileError(f"{path}: cannot read the file ({_short(error)})") from None
    except MemoryError:
        raise PlanFileError(f"{path}: not a readable plan file (damaged: an array too "
                            "large to load)") from None
    except Exception as error:  # noqa: BLE001 - zlib.error, struct.error, ...: all damage
        raise PlanFileError(f"{path}: not a readable plan file (damaged: "
                            f"{type(error).__name__}: {_short(error)})") from None


def _short(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= 120 else text[:117] + "..."


def _check_meta(path: Path, meta: dict) -> None:
    for key, kind in _META_TYPES.items():
        value = meta.get(key)
        if value is not None and not isinstance(value, kind):
            raise PlanFileError(f"{path}: damaged plan file (meta '{key}' should be a "
                                f"{kind.__name__}, got {type(value).__name__})")
    for key in _GOAL_NUMBERS:
        value = (meta.get("goal") or {}).get(key)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
            raise PlanFileError(f"{path}: damaged plan file (goal '{key}' should be a finite "
                                f"number, got {value!r:.40})")
    if meta.get("terrain"):
        from ciplan.errors import InputError
        from ciplan.terrain import terrain_from_description

        try:
            terrain_from_description(meta["terrain"])
        except InputError as error:
            raise PlanFileError(f"{path}: damaged plan file ({error})") from None
    for key in ("stages", "attempts"):
        if any(not isinstance(item, dict) for item in meta.get(key) or []):
            raise PlanFileError(f"{path}: damaged plan file (meta '{key}' should hold tables)")


def _check_arrays(path: Path, contents: dict[str, np.ndarray]) -> None:
    for name, value in contents.items():
        if value.dtype.kind not in "biuf":
            raise PlanFileError(f"{path}: damaged plan file (array '{name}' holds "
                                f"{value.dtype} values, expected numbers)")
    if contents["t"].ndim != 1:
        raise PlanFileError(f"{path}: damaged plan file ('t' has shape {contents['t'].shape}, "
                            "expected one dimension)")


def load_plan(path: str | Path) -> Plan:
    """Read a plan file; a truncated, foreign or newer-version file raises PlanFileError.

    Only PlanFileError (a CiplanError) leaves this function, whatever the file holds.
    """
    path = Path(path)
    if path.is_dir():
        raise PlanFileError(f"plan file {path}: is a folder, expected a .npz plan file")
    if not path.is_file():
        raise PlanFileError(f"plan file not found: {path}")
    contents = _read_arrays(path)
    if "meta" not in contents:
        raise PlanFileError(f"{path}: not a ciplan plan file (no 'meta' entry)")
    try:
        meta = json.loads(contents.pop("meta").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError, RecursionError):
        raise PlanFileError(f"{path}: the plan's 'meta' entry is not valid JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise PlanFileError(f"{path}: not a ciplan plan file")
    version = meta.get("format_version")
    if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION:
        raise PlanFileError(
            f"{path}: plan format version {version} is newer than this ciplan ({__version__}) "
            f"reads (versions 1..{FORMAT_VERSION}); upgrade ciplan"
        )
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise PlanFileError(f"{path}: damaged plan file (format version {version!r:.40} is not "
                            f"a version number; this ciplan reads 1..{FORMAT_VERSION})")
    missing = [name for name in ("t",) + TRAJECTORY_FIELDS if name not in contents]
    if missing:
        raise PlanFileError(f"{path}: plan file lacks the arrays {', '.join(missing)}")
    _check_meta(path, meta)
    _check_arrays(path, contents)
    discovery = {name.split("/", 1)[1]: value for name, value in contents.items()
                 if name.startswith("discovery/")} or None
    try:
        return Plan(
            **{name: contents[name] for name in ("t",) + TRAJECTORY_FIELDS},
            robot=meta.get("robot") or {}, goal=meta.get("goal") or {},
            terrain=meta.get("terrain") or {"name": "flat"},
            status=meta.get("status") or "unverified",
            integrator=meta.get("integrator") or "forward_euler",
            stages=meta.get("stages") or [], settings=meta.get("settings") or {},
            software_version=meta.get("software_version") or "unknown", discovery=discovery,
            verification=meta.get("verification"), attempts=meta.get("attempts") or [],
            joint_names=meta.get("joint_names"),
            **{name: contents.get(name) for name in JOINT_FIELDS},
        )
    except PlanFileError as error:
        raise PlanFileError(f"{path}: {error}") from None


def plan_from_trajectories(t, states: np.ndarray, inputs: np.ndarray, contact: np.ndarray,
                           **meta) -> Plan:
    """A Plan from stacked model states (N+1, 36) and inputs (N, 24)."""
    from ciplan.model.srb import unpack_input, unpack_state

    return Plan(t=np.asarray(t, dtype=float), **unpack_state(np.asarray(states)),
                **unpack_input(np.asarray(inputs)), contact=np.asarray(contact), **meta)

