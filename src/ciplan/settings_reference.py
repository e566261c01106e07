"""The settings reference, generated from the settings models themselves (so it cannot go
stale): a commented TOML file of every setting (``ciplan config --defaults``), the same as
Markdown (docs/settings.md), and "did you mean" for a misspelt key.

Every field of a settings model (pydantic) has a description that gives its meaning and its
unit; the reference adds the type, the allowed range and the default.
"""

from __future__ import annotations

import difflib
import textwrap
import typing
from collections.abc import Iterator

import annotated_types
import tomli_w
from pydantic import BaseModel


def _is_table(annotation) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _toml_value(value) -> str:
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def _kind(annotation) -> str:
    """The type of a field in words: 'number', 'integer', 'true/false', one of '...', list."""
    if typing.get_origin(annotation) is typing.Literal:
        return "one of " + ", ".join(f"'{choice}'" for choice in typing.get_args(annotation))
    if typing.get_origin(annotation) is tuple:
        return "list of " + _kind(typing.get_args(annotation)[0]) + "s"
    return {bool: "true/false", int: "integer", float: "number", str: "text"}.get(
        annotation, getattr(annotation, "__name__", str(annotation)))


_BOUNDS = ((annotated_types.Gt, "gt", ">"), (annotated_types.Ge, "ge", "≥"),
           (annotated_types.Lt, "lt", "<"), (annotated_types.Le, "le", "≤"),
           (annotated_types.MinLen, "min_length", "at least"))


def _range(metadata) -> str:
    parts = [f"{symbol} {getattr(item, name):g}" for item in metadata
             for kind, name, symbol in _BOUNDS if isinstance(item, kind)]
    return ", ".join(parts)


def walk(model: type[BaseModel], prefix: str = "") -> Iterator[tuple[str, type[BaseModel]]]:
    """(dotted table name, model) of ``model``'s tables, depth first ('' for the top)."""
    yield prefix, model
    for name, field in model.model_fields.items():
        if _is_table(field.annotation):
            yield from walk(field.annotation, f"{prefix}.{name}" if prefix else name)


def _settings(model: type[BaseModel], values: BaseModel):
    """(name, value, kind, range, description) of the non-table fields of ``model``."""
    for name, field in model.model_fields.items():
        if not _is_table(field.annotation):
            yield (name, getattr(values, name), _kind(field.annotation), _range(field.metadata),
                   " ".join((field.description or "").split()))


def _lookup(values: BaseModel, table: str) -> BaseModel:
    for part in filter(None, table.split(".")):
        values = getattr(values, part)
    return values


def _first_line(model: type[BaseModel]) -> str:
    return " ".join((model.__doc__ or "").strip().split("\n\n")[0].split())


def commented_toml(values: BaseModel, title: str, width: int = 79) -> str:
    """Every setting of ``values`` as TOML, each preceded by its meaning, unit, type and
    range as comments. Loading the result gives ``values`` back."""
    lines = [f"# {line}" for line in textwrap.wrap(title, width - 2)]
    for table, model in walk(type(values)):
        rows = list(_settings(model, _lookup(values, table)))
        if not rows:
            continue
        lines.append("")
        lines += [f"# {line}" for line in textwrap.wrap(_first_line(model), width - 2)]
        lines += [f"[{table}]"] if table else []
        for name, value, kind, bounds, description in rows:
            facts = "(" + kind + (f", {bounds}" if bounds else "") + ")"
            comment = textwrap.wrap(description, width - 2, break_on_hyphens=False) or [""]
            if len(comment[-1]) + 1 + len(facts) <= width - 2:
                comment[-1] = f"{comment[-1]} {facts}".strip()
            else:
                comment += textwrap.wrap(facts, width - 2, break_on_hyphens=False)
            lines += [""] + [f"# {line}" for line in comment]
            lines.append(f"{name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def markdown(values: BaseModel, title: str, intro: str) -> str:
    """Every setting of ``values`` as Markdown tables, one per settings table."""
    lines = [f"# {title}", "", intro, ""]
    for table, model in walk(type(values)):
        rows = list(_settings(model, _lookup(values, table)))
        if not rows:
            continue
        lines += [f"## `[{table}]`" if table else "## top level", "", _first_line(model), "",
                  "| setting | default | type, range | meaning and unit |",
                  "|---|---|---|---|"]
        for name, value, kind, bounds, description in rows:
            facts = kind + (f", {bounds}" if bounds else "")
            cell = description.replace("|", "\\|")
            lines.append(f"| `{name}` | `{_toml_value(value)}` | {facts} | {cell} |")
        lines.append("")
    return "\n".join(lines)


def suggestion(model: type[BaseModel], location: tuple, moved: dict[str, str] | None = None) -> str:
    """" (did you mean 'solver.max_iterations'?)" for an unknown key at ``location`` (the
    key path of a validation error), " (moved to 'costs.w_yaw')" for a key that ``moved``
    (old dotted key → new) names, or "" when no known key is close."""
    dotted = ".".join(str(part) for part in location)
    if moved and dotted in moved:
        return f" (moved to '{moved[dotted]}')"
    *parents, key = [str(part) for part in location] or [""]
    for part in parents:
        field = model.model_fields.get(part)
        if field is None or not _is_table(field.annotation):
            return ""
        model = field.annotation
    close = difflib.get_close_matches(key, list(model.model_fields), n=1, cutoff=0.6)
    return f" (did you mean '{'.'.join([*parents, close[0]])}'?)" if close else ""
