"""The index of a batch folder: one row per goal, as Parquet (when pyarrow is installed)
and CSV, written atomically."""

from __future__ import annotations

import csv
import io
import logging
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ciplan._atomic import atomic_path, write_text_atomic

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

log = logging.getLogger(__name__)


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
