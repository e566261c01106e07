"""Reading a TOML file of the user's, with one-line errors (settings, terrains)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ciplan.errors import InputError


def read_toml_file(path: str | Path, kind: str) -> dict:
    """The parsed table of the TOML file ``path``; every problem raises InputError naming
    the ``kind`` of file ("config", "terrain") or the file."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{kind} file {path}: is a folder, expected a TOML file")
    if not path.is_file():
        raise InputError(f"{kind} file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as error:
        raise InputError(f"{kind} file {path}: cannot read it ({error.strerror or error})") from None
    except UnicodeDecodeError as error:
        raise InputError(f"{path}: not valid TOML: not UTF-8 text (byte {error.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{path}: not valid TOML: {error}") from None
