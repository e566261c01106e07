"""Atomic file writes: write a temporary file beside the target, then rename over it.

A reader of the target sees the old file or the new one, never a torn one: the new content
is written to ``.<name>.<random><suffix>`` in the target's folder, flushed to disk, and
renamed onto the target in one step (``os.replace``). On an error or Ctrl-C the temporary
is removed. Only a hard kill (SIGKILL, power loss) between the creation of the temporary
and the rename can leave one behind: such hidden ``.<name>.*`` files are never read by
ciplan, are not cleaned up automatically (another process may be writing the same target
at that moment) and can be deleted when no ciplan process runs (see ``docs/errors.md``).

The new file gets the permissions of the file it replaces, or the usual ones of a new file
(0o666 minus the umask), not the private 0o600 of a temporary file.

Paths that cannot be written raise :class:`ciplan.errors.OutputError` (one line, naming the
path and the reason) instead of an ``OSError``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

from ciplan.errors import OutputError

# OSError numbers that mean "this output cannot be written here", raised while writing.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM,
                 errno.EFBIG, errno.EIO}


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _reason(error: OSError) -> str:
    return (error.strerror or str(error)).lower()


def check_parent_folder(path: Path, label: str) -> None:
    """Raise OutputError unless the folder that would hold ``path`` exists (``label`` names
    the path in the message, e.g. the option that gave it)."""
    parent = path.absolute().parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"{label} {path}: {parent} is not a folder")
    if not parent.exists():
        raise OutputError(f"{label} {path}: folder {path.parent} does not exist; create it "
                          "first (mkdir -p)")


def check_writable(target: str | Path, what: str = "output file") -> Path:
    """Raise OutputError unless ``target`` could be written as a file (checked up front).

    The target must not be a folder, and its nearest existing ancestor must be a writable
    folder (missing folders are created on write). When the folder exists, a temporary file
    is created in it and removed again, to catch folders that refuse files whatever their
    permissions say (read-only mounts, /proc).
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(f"cannot write {what} {target}: is a folder, expected a file name")
    parent = target.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"cannot write {what} {target}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {what} {target}: folder {parent} is not writable")
    if parent == target.parent:  # probe: some folders refuse files whatever access() says
        try:
            fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=parent)
        except OSError as error:
            raise OutputError(f"cannot write {what} {target}: {_reason(error)}") from None
        os.close(fd)
        os.unlink(probe)
    return target


def _make_parent(target: Path) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocking = next((p for p in reversed(target.parents) if p.exists() and not p.is_dir()),
                        target.parent)
        raise OutputError(f"cannot write {target}: {blocking} is not a folder") from None
    except OSError as error:
        raise OutputError(f"cannot write {target}: cannot create folder {target.parent} "
                          f"({_reason(error)})") from None


@contextlib.contextmanager
def atomic_path(target: str | Path, suffix: str | None = None):
    """Yield a temporary path in the target's folder; on success rename it onto the target.

    An interrupted write (exception, Ctrl-C, kill) leaves the old file or no file, never a
    torn one. ``suffix`` keeps the extension that some writers insist on (e.g. ``.npz``).
    Raises OutputError when the target cannot be written (see the module docstring).
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(f"cannot write {target}: is a folder, expected a file name")
    _make_parent(target)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.",
                                        suffix=suffix or target.suffix, dir=target.parent)
    except OSError as error:
        raise OutputError(f"cannot write {target}: {_reason(error)}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        try:
            yield tmp
            with open(tmp, "rb+") as handle:
                os.fsync(handle.fileno())
            try:
                mode = stat.S_IMODE(target.stat().st_mode)
            except OSError:
                mode = 0o666 & ~_umask()
            os.chmod(tmp, mode)
            os.replace(tmp, target)
        except OSError as error:
            if isinstance(error, IsADirectoryError) or error.errno in _WRITE_ERRNOS:
                raise OutputError(f"cannot write {target}: {_reason(error)}") from None
            raise
        _sync_folder(target.parent)
    finally:
        tmp.unlink(missing_ok=True)


def _sync_folder(folder: Path) -> None:
    """Flush the rename to disk (best effort: not every platform can open a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text_atomic(target: str | Path, text: str) -> None:
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes_atomic(target: str | Path, data: bytes) -> None:
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
