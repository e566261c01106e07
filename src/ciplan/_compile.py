"""Generated C code compiled into a shared library of a cache folder, atomically.

The source and the compiler's output live in a temporary folder beside the library; only a
library that compiled (and, if asked, passed ``check``) is renamed into place, so a
concurrent or interrupted build never leaves a half-written library for another process.
Used by the polish's compiled derivatives (``polish/compiled.py``) and the derivative cache
(``transcription/derivative_cache.py``).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path


def compile_library(source: str, compiler: str, flags: Sequence[str], library: Path,
                    check: Callable[[Path], object] | None = None,
                    preexec_fn: Callable[[], None] | None = None) -> None:
    """Compile C ``source`` with ``compiler`` and ``flags`` into ``library``; RuntimeError
    (naming the compiler's exit code and message) when it does not compile. ``check`` is
    called on the built library before it replaces ``library`` (e.g. to load it once);
    ``preexec_fn`` runs in the compiler's process before it starts."""
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=library.parent) as work:
        c_file, output = Path(work) / "source.c", Path(work) / library.name
        c_file.write_text(source)
        result = subprocess.run([compiler, *flags, str(c_file), "-o", str(output)],
                                capture_output=True, text=True, check=False,
                                preexec_fn=preexec_fn)
        if result.returncode != 0:
            raise RuntimeError(f"{compiler} exited with {result.returncode}: "
                               f"{result.stderr.strip()[:200]}")
        if check is not None:
            check(output)
        os.replace(output, library)
