"""Terrain: height h(x, y) and contact frame, from primitives that add up.

Primitives (``primitives``): ``Box`` (flat top with linear edge ramps; a negative height is a
pit), ``gap`` (a box 1.5 m deep), ``Ramp`` (a plane over a footprint) and ``Grid`` (an
elevation map, bilinear). A terrain is their sum (``surface.Terrain``), given in Python, as a
TOML file or by a built-in name (``load_terrain``). The terrain as written, with its edge
ramps, is the physical terrain that refinement, the verifier, the viewer and the simulator
use; motion discovery may see it smoothed (``Terrain.smoothed``).

TOML (heights in m, world frame; footprints [min, max), ``inf``/``-inf`` allowed, ``y``
defaults to all y)::

    name = "step_and_gap"      # optional
    edge = 0.03                # optional: default edge ramp width of boxes and gaps, m
    [[box]]
    x = [0.7, 4.2]
    height = 0.5
    [[gap]]
    x = [1.0, 1.5]
    [[ramp]]
    x = [1.0, 2.0]
    along = "x"
    height = [0.0, 0.7]
    [grid]
    file = "map.npy"           # rows along y, columns along x; relative to the TOML file
    resolution = 0.02
    origin = [-1.0, -1.5]
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ciplan._toml import read_toml_file
from ciplan.errors import InputError
from ciplan.terrain.primitives import GAP_DEPTH, Box, Grid, Ramp, gap
from ciplan.terrain.surface import FlatGround, Terrain

DEFAULT_EDGE = 0.03
"""Default edge ramp width of boxes and gaps, m."""

_TROUGH_HALF_WIDTH = 2.0  # m: lateral extent of the built-in inclined planes
INF = math.inf


def _chimney_plane(x, slope, offset, name_y=_TROUGH_HALF_WIDTH):
    """The plane z = slope·(y − offset) for x in ``x``, over |y| < name_y (a ramp along y)."""
    y0, y1 = -name_y, name_y
    return Ramp(x=x, y=(y0, y1), along="y", height=(slope * (y0 - offset), slope * (y1 - offset)))


def _v_trough() -> tuple:
    """z = 3·(|y| − 0.35) for x in [1.0, 2.5): two planes meeting 1.05 m below the ground."""
    w = _TROUGH_HALF_WIDTH
    return (Ramp(x=(1.0, 2.5), y=(-w, 0.0), along="y", height=(3 * (w - 0.35), -1.05)),
            Ramp(x=(1.0, 2.5), y=(0.0, w), along="y", height=(-1.05, 3 * (w - 0.35))))


BUILTINS = {
    "flat": lambda: (),
    "block": lambda: (Box(x=(0.7, 4.2), height=0.5, edge=DEFAULT_EDGE),),
    "stairs": lambda: (Box(x=(1.0, 2.4), height=0.2, edge=DEFAULT_EDGE),
                       Box(x=(1.4, 2.4), height=0.2, edge=DEFAULT_EDGE)),
    "gap": lambda: (gap(x=(1.0, 1.5), edge=DEFAULT_EDGE),),
    "slope": lambda: (Ramp(x=(1.0, 2.0), height=(0.0, 0.7)),
                      Ramp(x=(2.0, 3.0), height=(0.7, 0.0))),
    "towr_chimney": lambda: (_chimney_plane((1.0, 2.5), 3.0, 0.5),),
    "towr_chimney_lr": lambda: (_chimney_plane((0.5, 1.5), 2.0, 0.5),
                                _chimney_plane((1.5, 2.5), -2.0, -0.5)),
    "v_trough": _v_trough,
}
"""Named terrains. TOWR's geometry for block, stairs, gap, slope and its two chimneys (whose
planes are steeper than a μ = 0.7 friction cone: no plan should exist); ``v_trough`` is a real
chimney that a robot can cross only by bracing its feet on both walls."""


def builtin_terrain(name: str) -> Terrain:
    if name not in BUILTINS:
        raise InputError(f"unknown terrain '{name}'; built-in terrains: {', '.join(BUILTINS)}, "
                         "or give a TOML file")
    return Terrain(BUILTINS[name](), name)


def load_terrain(source: str | Path | Terrain | None) -> Terrain:
    """A built-in name, a TOML file path, a Terrain (returned as is) or None (flat ground)."""
    if source is None:
        return FlatGround()
    if isinstance(source, Terrain):
        return source
    text = str(source)
    if text in BUILTINS:
        return builtin_terrain(text)
    path = Path(text)
    if path.suffix.lower() != ".toml" and not path.exists():
        raise InputError(f"unknown terrain '{text}'; built-in terrains: {', '.join(BUILTINS)}, "
                         "or give a TOML file")
    return terrain_from_file(path)


_KEYS = {"box": {"x", "y", "height", "edge"}, "gap": {"x", "y", "edge"},
         "ramp": {"x", "y", "along", "height"}, "grid": {"file", "resolution", "origin"}}


def terrain_from_file(path: str | Path) -> Terrain:
    """A terrain from a TOML file; every problem raises InputError with a one-line message."""
    path = Path(path)
    data = read_toml_file(path, "terrain")
    return terrain_from_dict(data, str(path), base=path.parent)


def _read_grid_file(table: dict, origin: str, base: Path | None) -> np.ndarray:
    file = table.get("file")
    if not isinstance(file, str):
        raise InputError(f"{origin}: [grid] needs file = \"heights.npy\" (a 2-D NumPy array)")
    grid_path = (base / file) if base is not None else Path(file)
    if not grid_path.is_file():
        raise InputError(f"{origin}: [grid] file not found: {grid_path}")
    try:
        return np.load(grid_path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise InputError(f"{origin}: [grid] file {grid_path} is not a NumPy .npy array "
                         f"({error})") from None


def _number_pair(value, key: str, where: str):
    if (not isinstance(value, list | tuple) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) or v is None
                       for v in value)):
        raise InputError(f"{where}: {key} must be a pair of numbers [min, max], got {value!r}")
    return tuple(-INF if v is None and i == 0 else INF if v is None else float(v)
                 for i, v in enumerate(value))


def terrain_from_dict(data: dict, origin: str = "terrain", base: Path | None = None) -> Terrain:
    """A terrain from a parsed TOML table or a plan's description (InputError if invalid)."""
    if not isinstance(data, dict):
        raise InputError(f"{origin}: expected a table describing a terrain")
    unknown = set(data) - set(_KEYS) - {"name", "edge", "ground_height"}
    if unknown:
        raise InputError(f"{origin}: unknown terrain entry '{sorted(unknown)[0]}'; known: "
                         f"name, edge, {', '.join(_KEYS)}")
    name = data.get("name", "terrain")
    if not isinstance(name, str):
        raise InputError(f"{origin}: name must be a string, got {name!r}")
    edge = data.get("edge", DEFAULT_EDGE)
    if not isinstance(edge, int | float) or isinstance(edge, bool) or not (0 <= edge < INF):
        raise InputError(f"{origin}: edge must be a width ≥ 0 m, got {edge!r}")
    primitives: list = []
    ground = data.get("ground_height", 0.0)  # plans written before terrain primitives existed
    if ground:
        primitives.append(Box(height=float(ground), edge=0.0))
    for kind in ("box", "gap", "ramp"):
        tables = data.get(kind, [])
        if isinstance(tables, dict):
            tables = [tables]
        if not isinstance(tables, list):
            raise InputError(f"{origin}: {kind} must be an array of tables ([[{kind}]])")
        for index, table in enumerate(tables, start=1):
            where = f"{origin}: [[{kind}]] #{index}"
            if not isinstance(table, dict):
                raise InputError(f"{where}: expected a table")
            extra = set(table) - _KEYS[kind]
            if extra:
                raise InputError(f"{where}: unknown key '{sorted(extra)[0]}'; known: "
                                 f"{', '.join(sorted(_KEYS[kind]))}")
            try:
                args = {key: _number_pair(table[key], key, where)
                        for key in ("x", "y") if key in table}
                if kind == "box":
                    if "height" not in table:
                        raise InputError(f"{where}: needs height (m)")
                    primitives.append(Box(**args, height=_scalar(table["height"], "height", where),
                                          edge=_scalar(table.get("edge", edge), "edge", where)))
                elif kind == "gap":
                    primitives.append(gap(**args, edge=_scalar(table.get("edge", edge), "edge",
                                                               where)))
                else:
                    if "height" not in table:
                        raise InputError(f"{where}: needs height = [start, end] (m)")
                    primitives.append(Ramp(**args, along=table.get("along", "x"),
                                           height=_number_pair(table["height"], "height", where)))
            except ValueError as error:
                raise InputError(f"{where}: {error}") from None
    if "grid" in data:
        table = data["grid"]
        where = f"{origin}: [grid]"
        if not isinstance(table, dict):
            raise InputError(f"{where}: expected a table")
        extra = set(table) - _KEYS["grid"] - {"heights"}
        if extra:
            raise InputError(f"{where}: unknown key '{sorted(extra)[0]}'; known: file, "
                             "resolution, origin")
        heights = (np.asarray(table["heights"], dtype=float) if "heights" in table
                   else _read_grid_file(table, origin, base))
        try:
            primitives.append(Grid(heights, _scalar(table.get("resolution"), "resolution", where),
                                   tuple(table.get("origin", (0.0, 0.0)))))
        except ValueError as error:
            raise InputError(f"{where}: {error}") from None
    return Terrain(tuple(primitives), name)


def _scalar(value, key: str, where: str) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool) or math.isnan(value):
        raise InputError(f"{where}: {key} must be a number, got {value!r}")
    return float(value)


def terrain_from_description(description: dict | None) -> Terrain:
    """The terrain a plan records (None or {"name": "flat"}: flat ground, as old plans load)."""
    if not description:
        return FlatGround()
    if not isinstance(description, dict):
        raise InputError(f"plan terrain: expected a table, got {type(description).__name__}")
    name = description.get("name")
    if isinstance(name, str) and name in BUILTINS and name != "flat" and set(description) <= {
            "name", "ground_height"}:
        return builtin_terrain(name)
    try:
        return terrain_from_dict(description, "plan terrain")
    except (TypeError, ValueError) as error:  # damaged entries of a plan file
        raise InputError(f"plan terrain: invalid description ({error})") from None


__all__ = [
    "BUILTINS",
    "GAP_DEPTH",
    "Box",
    "FlatGround",
    "Grid",
    "Ramp",
    "Terrain",
    "builtin_terrain",
    "gap",
    "load_terrain",
    "terrain_from_description",
    "terrain_from_dict",
    "terrain_from_file",
]
