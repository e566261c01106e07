"""CasADi functions compiled to C once and kept in a cache on disk.

The polish spends most of its function-evaluation time in the inverse dynamics' Jacobian
and Hessian (four calls per RK4 substep, hundreds of substeps, every iteration). Compiled
with ``-O1`` they evaluate 8-10 × faster than CasADi's interpreter (docs/polish.md), but
compiling them takes about a minute: it pays only when the library is reused. The library
depends on the robot alone (not on the goal, horizon, time step or weights), so it is
compiled once per robot and reused by every polish of it.

The cache key is a hash of the generated C source, the compiler command and the CasADi
version: a changed URDF, a new CasADi or other flags give another file, so a stale library
is never loaded. Without a compiler, or when compiling or loading fails, the caller gets
``None`` and a warning, and evaluates the functions with CasADi's interpreter.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca

from ciplan._compile import compile_library

logger = logging.getLogger("ciplan")

OPTIMIZATION = "-O1"
"""gcc's optimization level for the generated code. Measured on ANYmal C's inverse-dynamics
Hessian (135 000 operations): ``-O0`` compiles in 6 s but evaluates only 1.2 × faster than the
interpreter; ``-O1`` compiles in 40 s CPU and evaluates 10 × faster (docs/polish.md)."""


def default_cache_directory() -> Path:
    """``$XDG_CACHE_HOME/ciplan/compiled`` (``~/.cache/ciplan/compiled`` when unset)."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "ciplan" / "compiled"


def compiled_functions(functions: list[ca.Function], name: str, compiler: str,
                       cache_directory: str | Path | None = None) -> list[ca.Function] | None:
    """`functions` compiled into one shared library of the cache (built if missing).

    ``compiler`` is the C compiler's command (e.g. ``"cc"``); ``None`` is returned, with a
    warning naming the reason, when it is not found or when compiling or loading fails.
    """
    executable = shutil.which(compiler)
    if executable is None:
        logger.warning("no C compiler %r found: the polish evaluates its derivatives with "
                       "CasADi's interpreter (slower); install one or set compiler=''",
                       compiler)
        return None
    name = re.sub(r"\W", "_", name)
    generator = ca.CodeGenerator(f"{name}.c")
    for function in functions:
        generator.add(function)
    source = generator.dump()
    key = hashlib.sha256(f"{source}\n{executable}\n{OPTIMIZATION}\n{ca.__version__}"
                         .encode()).hexdigest()[:16]
    directory = Path(cache_directory) if cache_directory else default_cache_directory()
    library = directory / f"{name}_{key}.so"
    try:
        if library.exists():
            try:
                return _load(functions, library)
            except RuntimeError:  # unreadable (e.g. truncated by a full disk): build again
                logger.warning("the compiled library %s does not load; compiling it again",
                               library)
        _build(source, executable, library)
        return _load(functions, library)
    except (OSError, RuntimeError, subprocess.SubprocessError) as error:
        logger.warning("compiling %s failed (%s): the polish evaluates its derivatives with "
                       "CasADi's interpreter (slower)", name, str(error).splitlines()[0])
        return None


def _load(functions: list[ca.Function], library: Path) -> list[ca.Function]:
    return [ca.external(function.name(), str(library)) for function in functions]


def _build(source: str, compiler: str, library: Path) -> None:
    """Compile `source` into `library` (``_compile.compile_library``: never half-written)."""
    logger.info("compiling %s once for this robot (about a minute) into %s", library.stem,
                library.parent)
    compile_library(source, compiler, (OPTIMIZATION, "-shared", "-fPIC"), library)
