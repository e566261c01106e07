"""Batch planning: many goals, one plan file each, an index, on a Dask cluster.

``run_batch(goals, out_dir)`` plans every goal of a goal list (CSV, TOML list or TOML grid,
see :func:`load_goals`) and writes::

    out_dir/plans/<goal id>.npz     one plan file per goal (atomic), see ciplan.plan
    out_dir/index.parquet           one row per goal (atomic, rewritten as goals complete)
    out_dir/index.csv               the same rows as CSV

Goals run as one Dask task each on long-lived worker processes (one thread each), so the
CasADi problems that the pipeline caches per process (``ciplan.pipeline._PROBLEM_CACHE``) are
built once per worker and reused by every later goal of the same structure (robot, horizon,
settings). Without a scheduler address a ``LocalCluster`` is started on loopback.

The goal id is a hash of the normalized goal (goal, robot parameters, seed, gait, effective
settings), so it is stable across runs and reorderings of the goal list: rerunning the same
batch skips the goals whose index row is ``verified`` and whose plan file is present, and
redoes the others. Every goal ends in one of the statuses of :data:`STATUSES`; a failure of
one goal never stops the batch.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import logging
import math
import os
import re
import tempfile
import threading
import time
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ciplan._atomic import atomic_path, write_text_atomic
from ciplan.errors import InputError, UnreachableGoalError
from ciplan.goal import Goal, make_goal
from ciplan.settings import PlannerSettings, load_settings, settings_from_dict

if TYPE_CHECKING:
    from ciplan.plan import Plan

STATUSES = ("verified", "failed_verification", "unreachable", "error", "timeout")
"""Final statuses of a goal; ``pending`` marks a goal of the batch not done yet."""

GOAL_FIELDS = ("x", "y", "yaw", "horizon", "robot", "seed", "gait", "position_tolerance",
               "yaw_tolerance", "config", "id")
"""Columns / keys of a goal row; a column whose name contains a dot is a setting override."""

GAITS = ("discover", "trot")
"""``discover``: the full pipeline; ``trot``: a fixed trot schedule (discovery skipped)."""

DEFAULT_TIME_LIMIT = 300.0
"""Per-goal wall-clock limit of the batch, s."""

INDEX_COLUMNS: tuple[tuple[str, str], ...] = (
    ("row", "int"), ("id", "str"), ("x", "float"), ("y", "float"), ("yaw", "float"),
    ("horizon", "float"), ("robot", "str"), ("seed", "int"), ("gait", "str"),
    ("position_tolerance", "float"), ("yaw_tolerance", "float"), ("config", "str"),
    ("status", "str"), ("reason", "str"), ("passed", "bool"), ("verdict", "str"),
    ("failed_checks", "int"), ("worst_check", "str"), ("worst_check_value", "float"),
    ("worst_check_tolerance", "float"), ("worst_check_ratio", "float"),
    ("gait_switches", "int"), ("solver_max_violation", "float"), ("stage_statuses", "str"),
    ("iterations", "int"), ("build_time", "float"), ("solve_time", "float"),
    ("wall_time", "float"), ("problems_built", "int"), ("worker", "str"), ("pid", "int"),
    ("finished_at", "str"), ("plan_path", "str"),
)
"""Columns of the index, in order, with their types (None / empty: not applicable)."""

_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")
log = logging.getLogger(__name__)


# --- goal lists ------------------------------------------------------------------------------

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


# --- the task (runs in the worker processes) ---------------------------------------------------

Planner = Callable[[GoalSpec], "Plan"]
"""A planner for the batch: GoalSpec → Plan (status and verification set, or verified here)."""


def default_planner(spec: GoalSpec) -> Plan:
    """The project's pipeline (``ciplan.pipeline.plan``); ``gait = trot`` fixes the schedule."""
    from ciplan.pipeline import plan

    return plan(spec.goal, robot=spec.robot, config=spec.settings, seed=spec.seed, progress=False,
                gait=spec.gait)


def _cached_problems() -> int:
    import sys

    pipeline = sys.modules.get("ciplan.pipeline")
    cache = getattr(pipeline, "_PROBLEM_CACHE", None) or {}
    return sum(len(problems) for problems in cache.values())


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or "(no message)"
    return f"{type(error).__name__}: {text}"[:500]


def _plan_figures(plan: Plan) -> dict:
    """Verdict, worst check, gait switches and solver figures of a plan, for the index."""
    verification = plan.verification or {}
    checks = [c for c in verification.get("checks", []) if c.get("value") is not None]

    def ratio(check):
        tolerance = check.get("tolerance") or 0.0
        return check["value"] / tolerance if tolerance > 0 else math.inf

    figures: dict[str, Any] = {
        "passed": bool(verification.get("passed", plan.status == "verified")),
        "verdict": verification.get("summary"),
        "failed_checks": sum(1 for c in verification.get("checks", []) if not c.get("passed")),
    }
    if checks:
        worst = max(checks, key=ratio)
        figures.update(worst_check=worst.get("name"), worst_check_value=worst["value"],
                       worst_check_tolerance=worst.get("tolerance"),
                       worst_check_ratio=ratio(worst) if math.isfinite(ratio(worst)) else None)
    feet = ((verification.get("gait") or {}).get("from_forces") or {}).get("feet") or {}
    if feet:
        figures["gait_switches"] = int(sum(foot.get("switches", 0) for foot in feet.values()))
    stages = plan.stages or []
    if stages:
        figures.update(
            solver_max_violation=stages[-1].get("max_violation"),
            stage_statuses="; ".join(f"{s.get('stage', '')} {s.get('name', '')}: "
                                     f"{s.get('status', '')}".strip() for s in stages),
            iterations=int(sum(s.get("iterations", 0) for s in stages)),
            build_time=float(sum(s.get("build_time", 0.0) for s in stages)),
            solve_time=float(sum(s.get("solve_time", 0.0) for s in stages)))
    return figures


def _plan_bytes(plan: Plan) -> bytes:
    with tempfile.TemporaryDirectory(prefix="ciplan-batch-") as folder:
        return plan.save(Path(folder) / "plan.npz").read_bytes()


def plan_task(spec: GoalSpec, time_limit: float | None, planner: Planner | None = None) -> dict:
    """Plan one goal in this process and return its index record (with the plan's bytes).

    Never raises for a failure of the goal: the record's status and reason say what happened.
    The planner runs in a thread of this (long-lived) process, so the pipeline's problem cache
    persists across tasks; the solver's ``max_wall_time`` is lowered to the time limit, and a
    planner still running at the limit is recorded as ``timeout`` with ``restart_worker`` set
    so that the caller replaces this worker process (its solve cannot be interrupted).
    """
    planner = planner or default_planner
    while _RUNAWAY:  # a timed-out solve of this process that was not stopped by a restart:
        _RUNAWAY[0].join()  # wait, the cached problems must not be used by two threads
        _RUNAWAY.pop(0)
    if time_limit is not None and spec.settings.solver.max_wall_time > time_limit:
        solver = spec.settings.solver.model_copy(update={"max_wall_time": float(time_limit)})
        spec = dataclasses.replace(
            spec, settings=spec.settings.model_copy(update={"solver": solver}))
    record: dict[str, Any] = {"id": spec.id, "pid": os.getpid(), "worker": _worker_address()}
    built_before = _cached_problems()
    started = time.perf_counter()
    box: dict[str, Any] = {}

    def run():
        try:
            box["plan"] = planner(spec)
        except BaseException as error:  # noqa: BLE001 - reported in the record
            box["error"] = error

    thread = threading.Thread(target=run, name=f"ciplan-batch-{spec.id}", daemon=True)
    thread.start()
    thread.join(time_limit)
    record["wall_time"] = time.perf_counter() - started
    record["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    if thread.is_alive():
        _RUNAWAY.append(thread)
        record.update(status="timeout", restart_worker=True,
                      reason=f"still planning after the time limit of {time_limit:g} s")
        return record
    record["problems_built"] = max(0, _cached_problems() - built_before)
    if "error" in box:
        error = box["error"]
        status = "unreachable" if isinstance(error, UnreachableGoalError) else "error"
        record.update(status=status, reason=_one_line(error))
        return record
    plan = box.get("plan")
    try:
        if plan is None:
            raise TypeError("the planner returned no plan")
        if plan.verification is None:
            from ciplan.verify import verify

            report = verify(plan)
            plan.status = "verified" if report.passed else "failed_verification"
            plan.verification = report.to_dict()
        record.update(_plan_figures(plan))
        status = plan.status if plan.status == "verified" else "failed_verification"
        reason = None if status == "verified" else record.get("verdict")
        hit_wall = [s for s in plan.stages if "walltime" in str(s.get("status", "")).lower()]
        if status != "verified" and hit_wall:
            status = "timeout"
            reason = (f"{hit_wall[0].get('name', 'a solve')} stopped at the solver's wall-time "
                      f"limit ({spec.settings.solver.max_wall_time:g} s); {reason}")
        record.update(status=status, reason=reason, plan_bytes=_plan_bytes(plan))
    except Exception as error:  # noqa: BLE001 - a bad plan is this goal's failure only
        record.update(status="error", reason="could not record the plan: " + _one_line(error))
    return record


_RUNAWAY: list[threading.Thread] = []
"""Planner threads of this process still running after their goal timed out."""


def _worker_address() -> str | None:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


# --- the index ---------------------------------------------------------------------------------

def _typed(value: Any, kind: str) -> Any:
    if value is None or (isinstance(value, str) and value == ""):
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    try:
        if kind == "int":
            return int(float(value))
        if kind == "float":
            value = float(value)
            return value if math.isfinite(value) else None
        if kind == "bool":
            return value if isinstance(value, bool) else str(value).lower() in ("true", "1")
    except (TypeError, ValueError):
        return None
    return str(value)


def write_index(rows: Iterable[dict], out_dir: str | Path) -> tuple[Path | None, Path]:
    """Write index.parquet (when pyarrow is installed) and index.csv atomically."""
    out_dir = Path(out_dir)
    names = [name for name, _ in INDEX_COLUMNS]
    table = [{name: _typed(row.get(name), kind) for name, kind in INDEX_COLUMNS}
             for row in rows]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=names, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in table)
    csv_path = out_dir / "index.csv"
    write_text_atomic(csv_path, buffer.getvalue())
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None, csv_path
    types = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}
    schema = pa.schema([(name, types[kind]) for name, kind in INDEX_COLUMNS])
    parquet_path = out_dir / "index.parquet"
    with atomic_path(parquet_path) as tmp:
        pq.write_table(pa.Table.from_pylist(table, schema=schema), tmp)
    return parquet_path, csv_path


def read_index(out_dir: str | Path) -> list[dict]:
    """The rows of a batch folder's index (Parquet if readable, else CSV; [] when none)."""
    out_dir = Path(out_dir)
    parquet_path, csv_path = out_dir / "index.parquet", out_dir / "index.csv"
    if parquet_path.is_file():
        try:
            import pyarrow.parquet as pq

            return pq.read_table(parquet_path).to_pylist()
        except Exception as error:  # noqa: BLE001 - fall back to the CSV copy
            log.warning("%s unreadable (%s); using %s", parquet_path, error, csv_path)
    if csv_path.is_file():
        kinds = dict(INDEX_COLUMNS)
        with open(csv_path, newline="") as handle:
            return [{name: _typed(value, kinds.get(name, "str")) for name, value in row.items()}
                    for row in csv.DictReader(handle)]
    return []


# --- running a batch -------------------------------------------------------------------------

@dataclass
class BatchSummary:
    """What a batch did: counts per status, the index paths and the rows of its goals."""

    out_dir: Path
    index_parquet: Path | None
    index_csv: Path
    total: int
    skipped: int
    counts: dict[str, int]
    wall_time: float
    workers: int
    rows: list[dict]
    interrupted: bool = False

    @property
    def ran(self) -> int:
        return self.total - self.skipped

    @property
    def all_verified(self) -> bool:
        return self.counts.get("verified", 0) == self.total

    def table(self):
        from rich.table import Table

        table = Table(title="batch", caption=f"{self.total} goals, {self.skipped} already done; "
                      f"{self.wall_time:.1f} s on {self.workers} worker(s)")
        table.add_column("status")
        table.add_column("goals", justify="right")
        for status in STATUSES + ("pending",):
            if self.counts.get(status):
                table.add_row(status, str(self.counts[status]))
        return table


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def start_local_cluster(workers: int | None = None, **options):
    """A LocalCluster for batches: ``workers`` processes (default: the cores available) with
    one thread each, on loopback, no dashboard; a task whose worker dies is retried once
    (``allowed-failures`` 1) and each worker holds only the task it runs (saturation 1).

    The scheduler's HTTP server (health checks) listens on a free port: with the default
    8787 a second cluster on the machine would warn "Port 8787 is already in use"."""
    import dask
    from distributed import LocalCluster

    workers = workers or _cpu_count()
    settings = {"distributed.scheduler.allowed-failures": 1,
                "distributed.scheduler.worker-saturation": 1.0,
                "distributed.admin.tick.limit": "30s"}
    with dask.config.set(settings):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                            scheduler_kwargs={"dashboard": False},
                            silence_logs=logging.ERROR, **options)


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None):
    from distributed import Client

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as error:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {error}") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = start_local_cluster(workers)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _pending_row(spec: GoalSpec) -> dict:
    return {**spec.fields(), "status": "pending"}


def _is_done(row: dict | None, out_dir: Path) -> bool:
    if not row or row.get("status") != "verified" or not row.get("plan_path"):
        return False
    return (out_dir / row["plan_path"]).is_file()


def run_batch(goals: str | Path | Sequence[dict] | Sequence[GoalSpec], out_dir: str | Path,
              workers: int | None = None, scheduler: str | None = None,
              time_limit: float | None = DEFAULT_TIME_LIMIT, planner: Planner | None = None,
              config: PlannerSettings | str | Path | None = None, progress: bool = False,
              console=None) -> BatchSummary:
    """Plan every goal of ``goals`` on a Dask cluster; see the module docstring.

    ``goals``: a goal-list file, a list of row dicts, or GoalSpecs from :func:`load_goals`.
    ``workers``: processes of the LocalCluster (default: the cores available); ignored with
    ``scheduler`` (``tcp://host:port`` of a running cluster). ``time_limit``: seconds per goal
    (None: none). ``planner``: GoalSpec → Plan (default: the pipeline); it must be importable
    or picklable on the workers. ``config``: base settings under the rows' overrides.
    ``progress``: show a Rich progress bar on ``console``.
    """
    if time_limit is not None and not time_limit > 0:
        raise InputError(f"--time-limit must be positive (got {time_limit!r})")
    if scheduler is None and workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1 (got {workers})")
    if not isinstance(goals, (str, Path)) and goals \
            and all(isinstance(goal, GoalSpec) for goal in goals):
        specs = list(goals)
    else:
        specs = load_goals(goals, config)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: is a file, expected a folder")
    (out_dir / "plans").mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    previous = {row["id"]: row for row in read_index(out_dir) if row.get("id")}
    ids = {spec.id for spec in specs}
    rows: dict[str, dict] = {}
    todo: list[GoalSpec] = []
    for spec in specs:
        if _is_done(previous.get(spec.id), out_dir):
            rows[spec.id] = {**previous[spec.id], "row": spec.row}
        else:
            rows[spec.id] = _pending_row(spec)
            todo.append(spec)
    others = [row for key, row in previous.items() if key not in ids]
    skipped = len(specs) - len(todo)

    def all_rows() -> list[dict]:
        return list(rows.values()) + others

    write_index(all_rows(), out_dir)
    n_workers, interrupted = 0, False
    if todo:
        with _client(workers, scheduler) as client:
            n_workers = len(client.scheduler_info().get("workers", {})) or (workers or 0)
            try:
                _execute(client, todo, rows, out_dir, time_limit, planner, all_rows,
                         progress, console, skipped)
            except KeyboardInterrupt:
                interrupted = True
            finally:
                write_index(all_rows(), out_dir)
    parquet_path, csv_path = write_index(all_rows(), out_dir)
    batch_rows = [rows[spec.id] for spec in specs]
    counts: dict[str, int] = {}
    for row in batch_rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    summary = BatchSummary(out_dir=out_dir, index_parquet=parquet_path, index_csv=csv_path,
                           total=len(specs), skipped=skipped, counts=counts,
                           wall_time=time.perf_counter() - started, workers=n_workers,
                           rows=batch_rows, interrupted=interrupted)
    if interrupted:
        raise BatchInterrupted(summary)
    return summary


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``summary`` holds what was done (the index is written)."""

    def __init__(self, summary: BatchSummary):
        super().__init__("batch interrupted")
        self.summary = summary


def _execute(client, todo: list[GoalSpec], rows: dict[str, dict], out_dir: Path,
             time_limit: float | None, planner: Planner | None, all_rows, progress: bool,
             console, skipped: int) -> None:
    """Submit the goals, at most one per worker thread in flight, and record each result.

    Keeping no more tasks in flight than the cluster has threads means that no worker holds
    queued goals: a worker that dies takes only the goal it was running with it (Dask would
    otherwise charge its death to every goal assigned to it, see ``allowed-failures``).
    """
    from collections import deque

    from distributed import as_completed

    token = f"{os.getpid()}-{time.time_ns()}"
    queue = deque(todo)
    futures: dict[str, tuple[Any, GoalSpec]] = {}
    pending = as_completed()
    bar = _progress_bar(progress, console)
    failed = done = unsaved = 0
    last_written = last_polled = 0.0
    running, slots = 0, _threads(client, 1)
    with bar:
        task = bar.add_task("planning", total=len(todo), failed=0, running=0)
        while queue or futures:
            while queue and len(futures) < slots:
                spec = queue.popleft()
                future = client.submit(plan_task, spec, time_limit, planner,
                                       key=f"ciplan-plan-{spec.id}-{token}", pure=False)
                futures[future.key] = (future, spec)
                pending.add(future)
            batch = pending.next_batch(block=False) if pending.has_ready() else []
            for future in batch:
                _, spec = futures.pop(future.key)
                record = _collect(future, spec)
                future.release()  # before any restart, or Dask would recompute the lost result
                if record.pop("restart_worker", False) and record.get("worker"):
                    _restart_worker(client, record)
                path = out_dir / "plans" / f"{spec.id}.npz"
                data = record.pop("plan_bytes", None)
                if data is not None:
                    with atomic_path(path) as tmp:
                        tmp.write_bytes(data)
                    record["plan_path"] = str(path.relative_to(out_dir))
                elif path.exists():
                    path.unlink()  # a plan of an earlier attempt would contradict this row
                rows[spec.id] = {**spec.fields(), **record}
                done += 1
                failed += record["status"] != "verified"
            unsaved += len(batch)
            now = time.monotonic()
            if unsaved and now - last_written > 0.5:
                write_index(all_rows(), out_dir)
                last_written, unsaved = now, 0
            if now - last_polled > 1.0:
                running = _running(client, futures)
                slots = _threads(client, slots)
                last_polled = now
            bar.update(task, completed=done, failed=failed, running=running)
            if not batch:
                time.sleep(0.05)
        bar.update(task, completed=done, failed=failed, running=0)


def _threads(client, default: int) -> int:
    """Worker threads of the cluster now (``default`` while no worker is connected)."""
    try:
        return sum(client.nthreads().values()) or default
    except Exception:  # noqa: BLE001 - keep the previous figure
        return default


def _collect(future, spec: GoalSpec) -> dict:
    from distributed import KilledWorker

    try:
        record = future.result()
    except KilledWorker as error:
        return {"id": spec.id, "status": "error",
                "reason": f"the worker process died while planning this goal, twice "
                          f"(retried once): {_one_line(error)}"}
    except Exception as error:  # noqa: BLE001 - cancelled, lost, unpicklable...
        return {"id": spec.id, "status": "error", "reason": _one_line(error)}
    return record


def _restart_worker(client, record: dict) -> None:
    """Replace the worker process of a timed-out goal (its solve runs on in that process)."""
    try:
        outcome = client.restart_workers([record["worker"]], raise_for_error=False)
        if outcome and any(value != "OK" for value in outcome.values()):
            record["reason"] += f" (worker restart: {next(iter(outcome.values()))})"
    except Exception as error:  # noqa: BLE001 - reported, the batch goes on
        record["reason"] += f" (the worker could not be restarted: {_one_line(error)})"


def _running(client, futures: dict) -> int:
    try:
        processing = client.processing()
    except Exception:  # noqa: BLE001 - only for the progress bar
        return 0
    return sum(1 for keys in processing.values() for key in keys if key in futures)


def _progress_bar(enabled: bool, console):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task) -> Text:
            if not task.elapsed or not task.completed:
                return Text("--/min")
            return Text(f"{task.completed / task.elapsed * 60:.1f}/min")

    return Progress(TextColumn("{task.description}"), BarColumn(bar_width=20),
                    MofNCompleteColumn(), TextColumn("failed {task.fields[failed]}"),
                    TextColumn("running {task.fields[running]}"), RateColumn(),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                    console=console, disable=not enabled)
