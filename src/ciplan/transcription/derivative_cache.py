"""IPOPT's derivatives of a built problem kept on disk, for later processes (opt-in).

Deriving ∇f, the constraint Jacobian and the Lagrangian's Hessian as SX graphs is most of a
build: measured 0.52 s of CPU for the fixed trot of 2 s; reading them back with CasADi's
serialization 0.34 s (a file of 35 MB), loading them compiled into a shared library about
1 ms (docs/speed.md). The files' names are a hash of the problem itself (the serialized MX
graph of f and g over the variables and parameters, and the CasADi version), so a changed
problem, robot, grid or setting never reads another's derivatives; a file that cannot be
read or does not fit the problem is removed and the derivatives are derived again.

A problem first met is derived and stored serialized (writing costs about as much as
reading); with a C compiler, a process of its own (low priority, detached: the plan does
not wait for it) then compiles the stored derivatives into ``KEY.so`` (``COMPILE_FLAGS``)
and removes the serialized file: about 90 s of CPU and 7.5 MB for the fixed trot of 2 s.
The compiled functions give the same bits as CasADi's interpreter (measured on the fixed
trot's three functions and plans), so a plan does not depend on which file served it. A later process loads the library if there is one, else the serialized
file. Beyond ``MAX_BYTES`` in all the least recently used files go. The iteration callback
(progress) is no part of what is stored.
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca

from ciplan._atomic import atomic_path
from ciplan._compile import compile_library
from ciplan.errors import OutputError

logger = logging.getLogger("ciplan")

FORMAT = 2
"""Version of the file layout (part of every key): the functions of ``NAMES``."""

NAMES = ("grad_f", "jac_g", "hess_lag", "jac_g_dependency")
"""The stored functions, in file order (nlpsol's option names, and ``dependency_function``)."""

FUNCTION_NAMES = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l",
                  "jac_g_dependency": "nlp_jac_g_dependency"}
"""The functions' own names (those ``NLPBuilder`` gives them: the symbols of a library)."""

MAX_BYTES = 1 << 30
"""Largest total size of a cache folder (1 GiB: some 20–40 problems)."""

SUFFIX = ".casadi"
"""Serialized derivatives (CasADi's FileSerializer)."""

LIBRARY_SUFFIX = ".so"
"""Compiled derivatives (a shared library of the three functions)."""

COMPILE_FLAGS = ("-Og", "-shared", "-fPIC")
"""The compiler's flags. Measured on the fixed trot of 2 s (10 MB of C, docs/speed.md):
``-Og`` compiles in about 90 s of CPU and the solve takes 0.38 s against 0.41 s with the
interpreter; ``-O0`` compiles in 22 s but the solve takes 0.47 s (the unoptimized code is
twice the size and evaluates slower inside IPOPT); ``-O1`` took 221 s and more."""

COMPILE_LOCK = ".compile.lock"
"""The file whose lock a compiling process holds (compiles of one folder queue)."""

COMPILE_STALE_S = 3600.0
"""A compile marker older than this (s) is taken for one whose process died."""


def problem_key(x: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX) -> str:
    """The hash that names a problem's file (measured 4 ms for the fixed trot of 2 s)."""
    problem = ca.Function("nlp", [x, p], [f, g])
    text = f"ciplan derivatives {FORMAT}, CasADi {ca.__version__}\n{problem.serialize()}"
    return hashlib.sha256(text.encode()).hexdigest()


def dependency_function(jac_g: ca.Function) -> ca.Function:
    """A function whose output has the sparsity of d vec(J)/dx, J the constraint Jacobian of
    ``jac_g`` (which entry of J depends on which variable; ``row_bounds.JacobianStructure``):
    CasADi takes the derivatives of a compiled function as dense (measured: 25 s for the
    fixed trot's row analysis, and no row found), so the pattern is stored with it."""
    x = ca.SX.sym("x", jac_g.size1_in(0))
    return ca.Function(FUNCTION_NAMES["jac_g_dependency"], [x], [ca.SX(jac_g.jac_sparsity(1, 0))])


def _fits(functions: dict[str, ca.Function], n_x: int, n_p: int, n_g: int) -> bool:
    """Whether loaded functions have the inputs and outputs of this problem's derivatives."""
    grad_f, jac_g, hess_lag, dependency = (functions[name] for name in NAMES)
    inputs = [(n_x, 1), (n_p, 1)]
    return (grad_f.n_in() == 2 and [grad_f.size_in(i) for i in range(2)] == inputs
            and grad_f.n_out() == 2 and grad_f.size_out(1) == (n_x, 1)
            and jac_g.n_in() == 2 and [jac_g.size_in(i) for i in range(2)] == inputs
            and jac_g.n_out() == 2 and jac_g.size_out(1) == (n_g, n_x)
            and hess_lag.n_in() == 4 and hess_lag.size_in(3) == (n_g, 1)
            and hess_lag.n_out() == 1 and hess_lag.size_out(0) == (n_x, n_x)
            and dependency.n_in() == 1 and dependency.n_out() == 1
            and dependency.size_out(0) == (n_g * n_x, n_x))


class DerivativeCache:
    """The derivative files of one folder (created when first written)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder).expanduser()

    def path(self, key: str) -> Path:
        """The serialized derivatives of problem ``key``."""
        return self.folder / f"{key}{SUFFIX}"

    def library(self, key: str) -> Path:
        """The compiled derivatives of problem ``key``."""
        return self.folder / f"{key}{LIBRARY_SUFFIX}"

    def _marker(self, key: str) -> Path:
        return self.folder / f"{key}.compiling"

    def load(self, key: str, n_x: int, n_p: int, n_g: int) -> dict[str, ca.Function] | None:
        """The stored derivatives of problem ``key``, compiled if they are, or None
        (missing, unreadable, or not this problem's: such a file is removed)."""
        for path, read in ((self.library(key), _read_library), (self.path(key), _read_serialized)):
            if not path.is_file():
                continue
            try:
                functions = read(path)
                if not _fits(functions, n_x, n_p, n_g):
                    raise ValueError("the functions do not fit the problem")
            except Exception as error:  # noqa: BLE001 - any unreadable file is derived again
                logger.debug("derivative cache: %s unusable (%s)", path, error)
                path.unlink(missing_ok=True)
                continue
            os.utime(path)  # recently used
            return functions
        return None

    def compile_later(self, key: str, compiler: str) -> None:
        """Compile the stored derivatives of ``key`` in a detached process of low priority
        (``compile``), unless a library exists, another process compiles them, or there is
        no ``compiler`` (then the serialized file serves, with a note on the logger)."""
        if not compiler or self.library(key).is_file():
            return
        executable = shutil.which(compiler)
        if executable is None:
            logger.info("derivative cache: no C compiler %r, the derivatives stay serialized",
                        compiler)
            return
        marker = self._marker(key)
        try:
            if time.time() - marker.stat().st_mtime < COMPILE_STALE_S:
                return  # being compiled
            marker.unlink(missing_ok=True)
        except FileNotFoundError:
            pass
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
            source_root = str(Path(__file__).resolve().parents[2])  # where ciplan is imported from
            path = os.pathsep.join(filter(None, [source_root, os.environ.get("PYTHONPATH")]))
            subprocess.Popen(
                [sys.executable, "-m", "ciplan.transcription.derivative_cache",
                 str(self.folder), key, executable], start_new_session=True,
                env={**os.environ, "PYTHONPATH": path}, stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except OSError as error:  # another process won the marker, or no process can start
            logger.debug("derivative cache: not compiling %s (%s)", key, error)

    def compile(self, key: str, compiler: str) -> bool:
        """Compile the serialized derivatives of ``key`` into its library (written under a
        temporary name, then renamed), then remove the serialized file; False, with a
        warning, when there is nothing to compile or compiling fails."""
        try:
            functions = _read_serialized(self.path(key))
            generator = ca.CodeGenerator(f"derivatives_{key[:16]}.c")
            for name in NAMES:
                generator.add(functions[name])
            compile_library(generator.dump(), compiler, COMPILE_FLAGS, self.library(key),
                            check=_read_library, preexec_fn=_large_stack)
        except Exception as error:  # noqa: BLE001 - the serialized file goes on serving
            logger.warning("derivative cache: compiling %s failed (%s)", key,
                           str(error).splitlines()[0] if str(error) else type(error).__name__)
            return False
        self.path(key).unlink(missing_ok=True)
        self._trim()
        return True

    def save(self, key: str, functions: dict[str, ca.Function]) -> None:
        """Store the derivatives of problem ``key`` (atomically), then trim the folder; a
        folder that cannot be written is reported on the "ciplan" logger, not raised."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with atomic_path(self.path(key)) as tmp:
                writer = ca.FileSerializer(str(tmp))
                for name in NAMES:
                    writer.pack(functions[name])
                del writer  # closes the file
            self._trim()
        except (OSError, OutputError) as error:
            logger.warning("derivative cache: cannot write %s (%s)", self.folder, error)

    def _trim(self) -> None:
        """Remove the least recently used files while the folder holds more than MAX_BYTES."""
        files = []
        for path in [*self.folder.glob(f"*{SUFFIX}"), *self.folder.glob(f"*{LIBRARY_SUFFIX}")]:
            try:
                stat = path.stat()
            except OSError:
                continue
            files.append((stat.st_mtime, stat.st_size, path))
        total = sum(size for _, size, _ in files)
        for _, size, path in sorted(files):
            if total <= MAX_BYTES:
                break
            path.unlink(missing_ok=True)
            total -= size


def _large_stack() -> None:
    """Let the compiler's process grow its stack up to the hard limit: gcc 12 crashed
    (segmentation fault in cc1) with the usual 8 MiB on the fixed trot of 4 s, whose
    Hessian is one C function of 17 MB."""
    _, hard = resource.getrlimit(resource.RLIMIT_STACK)
    resource.setrlimit(resource.RLIMIT_STACK, (hard, hard))


def _read_serialized(path: Path) -> dict[str, ca.Function]:
    reader = ca.FileDeserializer(str(path))
    return {name: reader.unpack() for name in NAMES}


def _read_library(path: Path) -> dict[str, ca.Function]:
    return {name: ca.external(function_name, str(path))
            for name, function_name in FUNCTION_NAMES.items()}


def main(argv: list[str]) -> int:
    """``python -m ciplan.transcription.derivative_cache FOLDER KEY COMPILER``: compile one
    problem's stored derivatives (what ``compile_later`` starts), at low priority, one
    compile at a time per folder (a lock on its ``COMPILE_LOCK`` file). A failed
    compile leaves its marker, so that later processes do not try again for
    ``COMPILE_STALE_S``."""
    folder, key, compiler = argv
    os.nice(19)
    cache = DerivativeCache(folder)
    with open(cache.folder / COMPILE_LOCK, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one compile at a time per folder
        if not cache.compile(key, compiler):
            return 1
    cache._marker(key).unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
