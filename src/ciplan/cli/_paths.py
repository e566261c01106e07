"""Output paths of the commands, checked before any work (one line, exit code 2 otherwise).

Decision: an output file's folder must exist (a mistyped ``--out /nonexistnt/plan.npz``
should not create folders, perhaps at the filesystem root); an output folder (``plot
--out``, ``batch --out``) is created when missing, but its parent must exist.
"""

from __future__ import annotations

from pathlib import Path

from ciplan._atomic import check_parent_folder, check_writable
from ciplan.errors import OutputError


def output_file(path: Path, option: str, suffixes: tuple[str, ...], what: str) -> Path:
    """Refuse ``path`` unless it names a writable file of one of ``suffixes`` in an existing
    folder; ``option`` is the option's name for the message (``--out``)."""
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder, expected a file name")
    if path.suffix.lower() not in suffixes:
        raise OutputError(f"{option} {path}: expected a file name ending in "
                          f"{' or '.join(suffixes)}")
    check_parent_folder(path, option)
    return check_writable(path, what)


def output_folder(path: Path, option: str) -> Path:
    """Refuse ``path`` unless it is a folder, or can be made as one in an existing folder."""
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: exists and is not a folder")
    if not path.exists():
        check_parent_folder(path, option)
    return path
