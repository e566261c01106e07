"""The optional extras of pyproject.toml and the modules each brings (a missing one is bad
input, not a bug: the user is told which extra to install and how)."""

from __future__ import annotations

import importlib.util

from ciplan.errors import InputError

EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "viz": ("plotly",),
    "sim": ("mujoco", "pinocchio", "imageio", "imageio_ffmpeg", "qpsolvers"),
    "robots": ("pinocchio",),
    "dask": ("dask", "distributed"),
}
"""Extra name → the top-level modules it installs that ciplan imports (pyproject.toml).
example-robot-data (robots, sim) is data without a module of its own on some platforms;
``ciplan.robots.urdf_import.erd_models_dir`` reports it missing the same way."""


class MissingExtraError(InputError):
    """An optional dependency is not installed (exit code 2)."""


def install_hint(extra: str) -> str:
    """The pip command that installs ``extra``."""
    return f"pip install 'ciplan[{extra}]' (in a source checkout: pip install '.[{extra}]')"


def missing_extra(extra: str, module: str, purpose: str) -> MissingExtraError:
    """The one-line error for ``purpose`` (e.g. "ciplan view") lacking ``module``."""
    return MissingExtraError(f"{purpose} needs the '{extra}' extra ({module} is not "
                             f"installed); install it with: {install_hint(extra)}")


def require_extra(extra: str, purpose: str) -> None:
    """Raise MissingExtraError naming ``extra`` when one of its modules is not installed.

    Called at the start of a command, before any work, so that a missing extra stops the
    command at once (not after a 30 s solve). The modules are found, not imported: MuJoCo,
    for one, picks its OpenGL backend when first imported, which ``ciplan.sim`` sets up.
    """
    for module in EXTRA_MODULES[extra]:
        if not _installed(module):
            raise missing_extra(extra, module, purpose)


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a broken installation counts as missing
        return False


def extra_of_module(name: str | None) -> str | None:
    """The first extra that installs the top-level module of ``name``, or None."""
    root = (name or "").split(".")[0]
    return next((extra for extra, modules in EXTRA_MODULES.items() if root in modules), None)
