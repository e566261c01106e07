"""Goal lists of a batch: CSV or TOML (a list or a grid), validated row by row, and the
stable goal id (a hash of the normalized goal)."""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ciplan.errors import InputError
from ciplan.goal import Goal, make_goal
from ciplan.settings import PlannerSettings, load_settings, settings_from_dict

GOAL_FIELDS = ("x", "y", "yaw", "horizon", "robot", "seed", "gait", "position_tolerance",
               "yaw_tolerance", "config", "id")
"""Columns / keys of a goal row; a column whose name contains a dot is a setting override."""

GAITS = ("discover", "trot")
"""``discover``: the full pipeline; ``trot``: a fixed trot schedule (discovery skipped)."""

_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


@dataclass(frozen=True)
class GoalSpec:
    """One validated goal of a batch, with everything a worker needs to plan it."""

    row: int                      # 1-based position in the goal list
    id: str                       # stable id, the plan file's name
    goal: Goal
    robot: str                    # shipped robot name or robot file path, as given
    seed: int
    gait: str                     # one of GAITS
    settings: PlannerSettings     # base config with this row's overrides applied
    overrides: dict = field(default_factory=dict)  # this row's overrides (nested)

    def fields(self) -> dict:
        """The goal columns of the index."""
        return {"row": self.row, "id": self.id, "x": self.goal.x, "y": self.goal.y,
                "yaw": self.goal.yaw, "horizon": self.goal.horizon, "robot": self.robot,
                "seed": self.seed, "gait": self.gait,
                "position_tolerance": self.goal.position_tolerance,
                "yaw_tolerance": self.goal.yaw_tolerance,
                "config": json.dumps(self.overrides, sort_keys=True) if self.overrides else None}


def load_goals(source: str | Path | Sequence[dict], config: PlannerSettings | str | Path | None
               = None) -> list[GoalSpec]:
    """Read and validate a goal list: a CSV file, a TOML file, or a list of dicts (rows).

    CSV: a header row with the columns of :data:`GOAL_FIELDS` (only ``x`` is required) plus
    optional setting columns with dotted names (``refinement.dt``); ``yaw`` empty or ``free``
    leaves the yaw free; ``config`` is a JSON object of setting overrides.

    TOML: ``[[goals]]`` tables with the same keys (``config`` a table), or a ``[grid]`` table
    whose values are a scalar, a list, or a range ``{start, stop, num}`` (inclusive, evenly
    spaced) per field: the goals are the cartesian product, first key outermost. A top-level
    ``[config]`` table holds setting overrides for every goal.

    Every row is validated before anything runs; the first bad row raises InputError naming
    the row and the field.
    """
    base = config if isinstance(config, PlannerSettings) else load_settings(config)
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.is_file():
            raise InputError(f"goal list not found: {path}")
        suffix = path.suffix.lower()
        if suffix == ".csv":
            rows, common = _read_csv(path), {}
            labels = [f"{path.name} row {i}" for i in range(1, len(rows) + 1)]
        elif suffix == ".toml":
            rows, common, labels = _read_toml(path)
        else:
            raise InputError(f"{path}: goal list must be a .csv or .toml file")
    else:
        rows, common = [dict(row) for row in source], {}
        labels = [f"goal row {i}" for i in range(1, len(rows) + 1)]
    if not rows:
        raise InputError(f"{source}: the goal list is empty")
    base_dict = base.model_dump(mode="json")
    robots: dict[str, Any] = {}
    specs, seen = [], {}
    for number, (row, label) in enumerate(zip(rows, labels), start=1):
        spec = _make_spec(number, label, row, common, base_dict, robots)
        if spec.id in seen:
            raise InputError(f"{label}: the same goal as {seen[spec.id]} (goal id {spec.id}); "
                             "give it another seed or remove it")
        seen[spec.id] = label
        specs.append(spec)
    return specs


def _read_csv(path: Path) -> list[dict]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    if not reader.fieldnames:
        raise InputError(f"{path}: no header row")
    header = [name.strip() for name in reader.fieldnames]
    rows = []
    for number, raw in enumerate(reader, start=1):
        if None in raw:
            raise InputError(f"{path.name} row {number}: more cells than header columns")
        rows.append({name: (value.strip() if isinstance(value, str) else value)
                     for name, value in zip(header, raw.values())
                     if value is not None and str(value).strip() != ""})
    return rows


def _read_toml(path: Path) -> tuple[list[dict], dict, list[str]]:
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: not valid TOML: {error}") from None
    unknown = sorted(set(data) - {"goals", "grid", "config"})
    if unknown:
        raise InputError(f"{path}: unknown top-level key '{unknown[0]}' "
                         "(expected [[goals]], [grid] and [config])")
    common = data.get("config", {})
    if not isinstance(common, dict):
        raise InputError(f"{path}: 'config' must be a table of settings")
    if ("goals" in data) == ("grid" in data):
        raise InputError(f"{path}: give either [[goals]] tables or one [grid] table")
    if "goals" in data:
        goals = data["goals"]
        if not isinstance(goals, list) or not all(isinstance(g, dict) for g in goals):
            raise InputError(f"{path}: 'goals' must be an array of tables ([[goals]])")
        return goals, common, [f"{path.name} goal {i}" for i in range(1, len(goals) + 1)]
    grid = data["grid"]
    if not isinstance(grid, dict):
        raise InputError(f"{path}: 'grid' must be a table")
    axes = {name: _grid_values(value, f"{path.name} grid.{name}")
            for name, value in grid.items()}
    rows, labels = [], []
    for number, values in enumerate(itertools.product(*axes.values()), start=1):
        row = dict(zip(axes, values))
        rows.append(row)
        shown = ", ".join(f"{k}={v!r}" for k, v in row.items() if len(axes[k]) > 1)
        labels.append(f"{path.name} grid point {number}" + (f" ({shown})" if shown else ""))
    return rows, common, labels


def _grid_values(value: Any, where: str) -> list:
    if isinstance(value, list):
        if not value:
            raise InputError(f"{where}: empty list")
        return value
    if isinstance(value, dict) and where.endswith(".config"):
        return [value]
    if isinstance(value, dict):
        missing = [key for key in ("start", "stop", "num") if key not in value]
        extra = sorted(set(value) - {"start", "stop", "num"})
        if missing or extra:
            raise InputError(f"{where}: a range needs exactly the keys start, stop and num"
                             + (f" (missing {', '.join(missing)})" if missing else "")
                             + (f" (unknown {', '.join(extra)})" if extra else ""))
        start, stop, num = value["start"], value["stop"], value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise InputError(f"{where}: num must be a positive integer (got {num!r})")
        for key, item in (("start", start), ("stop", stop)):
            if isinstance(item, bool) or not isinstance(item, (int, float)) \
                    or not math.isfinite(item):
                raise InputError(f"{where}: {key} must be a finite number (got {item!r})")
        if num == 1:
            return [start]
        values = [start + (stop - start) * i / (num - 1) for i in range(num)]
        if all(isinstance(v, int) for v in (start, stop)) and all(
                abs(v - round(v)) < 1e-9 for v in values):
            return [round(v) for v in values]
        return [round(v, 12) for v in values]
    return [value]


def _number(value: Any, name: str, where: str, integer: bool = False) -> float | int:
    if isinstance(value, bool):
        raise InputError(f"{where}: field '{name}': expected a number (got {value!r})")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise InputError(f"{where}: field '{name}': not a number (got {value!r})") from None
    if not isinstance(value, (int, float)):
        raise InputError(f"{where}: field '{name}': expected a number (got {value!r})")
    if integer:
        if not math.isfinite(value) or value != int(value):
            raise InputError(f"{where}: field '{name}': expected an integer (got {value!r})")
        return int(value)
    return float(value)


def _nest(overrides: dict, where: str) -> dict:
    """Setting overrides with dotted keys (``refinement.dt``) as nested tables."""
    nested: dict = {}
    for key, value in overrides.items():
        if isinstance(value, dict):
            value = _nest(value, where)
        parts = str(key).split(".")
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(f"{where}: config key '{key}' conflicts with another key")
        if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]] = _merge(node[parts[-1]], value)
        else:
            node[parts[-1]] = value
    return nested


def _merge(base: dict, overrides: dict) -> dict:
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _cell_value(value: Any) -> Any:
    """A CSV cell of a setting column: JSON when it parses (numbers, booleans, lists)."""
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def _make_spec(number: int, where: str, row: dict, common: dict, base_dict: dict,
               robots: dict) -> GoalSpec:
    from ciplan.robots import load_robot

    unknown = [key for key in row if key not in GOAL_FIELDS and "." not in str(key)]
    if unknown:
        raise InputError(f"{where}: unknown field '{unknown[0]}' "
                         f"(known: {', '.join(GOAL_FIELDS)}, or a dotted setting name)")
    if "x" not in row or row["x"] is None or row["x"] == "":
        raise InputError(f"{where}: field 'x' is required")
    x = _number(row["x"], "x", where)
    y = _number(row.get("y", 0.0), "y", where)
    yaw_raw = row.get("yaw")
    if yaw_raw is None or (isinstance(yaw_raw, str) and yaw_raw.strip().lower() in
                           ("", "free", "none", "null")):
        yaw = None
    else:
        yaw = _number(yaw_raw, "yaw", where)
    horizon = _number(row.get("horizon", 2.0), "horizon", where)
    tolerances = {name: _number(row[name], name, where)
                  for name in ("position_tolerance", "yaw_tolerance") if name in row}
    try:
        goal = make_goal(x, y, yaw, horizon=horizon, **tolerances)
    except InputError as error:
        raise InputError(f"{where}: {str(error).removeprefix('goal: ')}") from None
    seed = _number(row.get("seed", 0), "seed", where, integer=True)
    robot = str(row.get("robot", "anymal_c")).strip()
    if robot not in robots:
        try:
            robots[robot] = load_robot(robot)
        except InputError as error:
            raise InputError(f"{where}: field 'robot': {error}") from None
    gait = str(row.get("gait", "discover")).strip().lower()
    if gait not in GAITS:
        raise InputError(f"{where}: field 'gait': expected one of {', '.join(GAITS)} "
                         f"(got {row['gait']!r})")

    config = row.get("config", {})
    if isinstance(config, str):
        try:
            config = json.loads(config) if config.strip() else {}
        except json.JSONDecodeError as error:
            raise InputError(f"{where}: field 'config': not a JSON object ({error})") from None
    if not isinstance(config, dict):
        raise InputError(f"{where}: field 'config': expected a table of settings "
                         f"(got {config!r})")
    dotted = {key: _cell_value(value) for key, value in row.items() if "." in str(key)}
    overrides = _merge(_nest(common, where), _nest(config, where))
    overrides = _merge(overrides, _nest(dotted, where))
    settings = settings_from_dict(_merge(base_dict, overrides), origin=f"{where}: config")

    if "id" in row and str(row["id"]).strip():
        goal_id = str(row["id"]).strip()
        if not _ID_PATTERN.match(goal_id):
            raise InputError(f"{where}: field 'id': use letters, digits, '.', '_' and '-' "
                             f"only, at most 100 characters (got {goal_id!r})")
    else:
        goal_id = goal_hash(goal, robots[robot].model_dump_json(), seed, gait, settings)
    return GoalSpec(row=number, id=goal_id, goal=goal, robot=robot, seed=seed, gait=gait,
                    settings=settings, overrides=overrides)


def goal_hash(goal: Goal, robot_json: str, seed: int, gait: str,
              settings: PlannerSettings) -> str:
    """A stable 12-hex-digit id of a normalized goal (same inputs, same id, on any machine)."""
    document = {"goal": goal.model_dump(mode="json"), "robot": json.loads(robot_json),
                "seed": seed, "gait": gait, "settings": settings.model_dump(mode="json")}
    text = json.dumps(document, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]
