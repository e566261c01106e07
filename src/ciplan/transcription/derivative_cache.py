"""IPOPT's derivatives of a built problem kept on disk, for later processes (opt-in).

Deriving ∇f, the constraint Jacobian and the Lagrangian's Hessian as SX graphs is most of a
build: measured 0.64–0.87 s of CPU for the fixed trot of 2 s; reading them back with
CasADi's serialization 0.32–0.36 s (a file of 34 MB), see docs/speed.md. The file's name is a hash of the problem itself (the serialized MX graph of
f and g over the variables and parameters, and the CasADi version), so a changed problem,
robot, grid or setting never reads another's derivatives; a file that cannot be read or
does not fit the problem is removed and the derivatives are derived again. Writing a new
file costs about as much as reading one, once. Beyond ``MAX_BYTES`` in all the least
recently used files go. The iteration callback (progress) is no part of what is stored.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

import casadi as ca

from ciplan._atomic import atomic_path
from ciplan.errors import OutputError

logger = logging.getLogger("ciplan")

FORMAT = 1
"""Version of the file layout (part of every key): the three functions of ``NAMES``."""

NAMES = ("grad_f", "jac_g", "hess_lag")
"""The stored functions, in file order (nlpsol's option names)."""

MAX_BYTES = 1 << 30
"""Largest total size of a cache folder (1 GiB: some 20–40 problems)."""

SUFFIX = ".casadi"


def problem_key(x: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX) -> str:
    """The hash that names a problem's file (measured 4 ms for the fixed trot of 2 s)."""
    problem = ca.Function("nlp", [x, p], [f, g])
    text = f"ciplan derivatives {FORMAT}, CasADi {ca.__version__}\n{problem.serialize()}"
    return hashlib.sha256(text.encode()).hexdigest()


def _fits(functions: dict[str, ca.Function], n_x: int, n_p: int, n_g: int) -> bool:
    """Whether loaded functions have the inputs and outputs of this problem's derivatives."""
    grad_f, jac_g, hess_lag = (functions[name] for name in NAMES)
    inputs = [(n_x, 1), (n_p, 1)]
    return (grad_f.n_in() == 2 and [grad_f.size_in(i) for i in range(2)] == inputs
            and grad_f.n_out() == 2 and grad_f.size_out(1) == (n_x, 1)
            and jac_g.n_in() == 2 and [jac_g.size_in(i) for i in range(2)] == inputs
            and jac_g.n_out() == 2 and jac_g.size_out(1) == (n_g, n_x)
            and hess_lag.n_in() == 4 and hess_lag.size_in(3) == (n_g, 1)
            and hess_lag.n_out() == 1 and hess_lag.size_out(0) == (n_x, n_x))


class DerivativeCache:
    """The derivative files of one folder (created when first written)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder).expanduser()

    def path(self, key: str) -> Path:
        return self.folder / f"{key}{SUFFIX}"

    def load(self, key: str, n_x: int, n_p: int, n_g: int) -> dict[str, ca.Function] | None:
        """The stored derivatives of problem ``key``, or None (missing, unreadable, or not
        this problem's: such a file is removed)."""
        path = self.path(key)
        if not path.is_file():
            return None
        try:
            reader = ca.FileDeserializer(str(path))
            functions = {name: reader.unpack() for name in NAMES}
            if not _fits(functions, n_x, n_p, n_g):
                raise ValueError("the functions do not fit the problem")
        except Exception as error:  # noqa: BLE001 - any unreadable file is derived again
            logger.debug("derivative cache: %s unusable (%s), deriving again", path, error)
            path.unlink(missing_ok=True)
            return None
        os.utime(path)  # recently used
        return functions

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
        for path in self.folder.glob(f"*{SUFFIX}"):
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
