"""Import MuJoCo with a working OpenGL backend, or with rendering disabled.

MuJoCo sets up the backend named by ``MUJOCO_GL`` (egl, osmesa, glfw) when it is first
imported, and that import fails when the backend's system library is missing. Simulation
does not need OpenGL, so on such a failure MuJoCo is imported again with rendering disabled
and the reason is kept, to be reported as "rendering skipped".
"""

from __future__ import annotations

import os
import sys

_state: dict = {"problem": None}


def _forget(prefixes: tuple[str, ...]) -> None:
    for name in list(sys.modules):
        if name.split(".")[0] in prefixes:
            del sys.modules[name]


def import_mujoco():
    """The ``mujoco`` module; see :func:`rendering_problem` for why rendering may be off."""
    try:
        import mujoco

        return mujoco
    except ImportError as error:
        if "mujoco" in str(error) and "OpenGL" not in str(error):
            raise
        problem = error
    except Exception as error:  # PyOpenGL raises AttributeError etc. without the library
        problem = error
    backend = os.environ.get("MUJOCO_GL", "")
    _state["problem"] = (f"OpenGL backend MUJOCO_GL={backend or '(default)'} is unusable "
                         f"({type(problem).__name__}: {problem})")
    _forget(("mujoco", "OpenGL"))
    os.environ["MUJOCO_GL"] = "disable"
    import mujoco

    return mujoco


def rendering_problem() -> str | None:
    """Why MuJoCo was imported without OpenGL, or None."""
    return _state["problem"]
