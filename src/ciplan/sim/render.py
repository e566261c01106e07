"""Offscreen rendering of the simulation to a video (.mp4 through imageio-ffmpeg, or .gif).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported; without a
display, :mod:`ciplan.sim` sets ``MUJOCO_GL=egl`` unless the variable is already set
(``osmesa`` is the software alternative). When no backend works, rendering is skipped with
the reason, and the simulation still runs.

The video is written in the format its name asks for, or not at all: :func:`check_video_path`
refuses a path that cannot be written, before the simulation runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ciplan._atomic import atomic_path, check_parent_folder, check_writable
from ciplan.errors import OutputError

VIDEO_SUFFIXES = (".mp4", ".gif")


def check_video_path(path: str | Path, label: str = "video") -> Path:
    """Raise OutputError (or MissingExtraError) unless a video can be written at ``path``:
    a name ending in .mp4 or .gif, in an existing writable folder, and for .mp4 the
    imageio-ffmpeg encoder installed. ``label`` names the path in the message."""
    from ciplan.extras import missing_extra

    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise OutputError(f"{label} {path}: must end in .mp4 or .gif")
    check_parent_folder(path, label)
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ModuleNotFoundError:
            raise missing_extra("sim", "imageio_ffmpeg", "an .mp4 video") from None
    return check_writable(path, "video")


class VideoRecorder:
    """Collects frames from the model's tracking camera; writes them at ``close``."""

    def __init__(self, model, path: str | Path, width: int, height: int, fps: float):
        from ciplan.sim._gl import import_mujoco

        mujoco = import_mujoco()

        self.path = Path(path)
        self.fps = fps
        check_video_path(self.path)
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track")
        self.frames: list[np.ndarray] = []

    def capture(self, data) -> None:
        self.renderer.update_scene(data, camera=self.camera)
        self.frames.append(self.renderer.render().copy())

    def close(self) -> Path:
        """Write the video in the format its name asks for (atomically: the old file or the
        new one, never a torn one)."""
        import imageio.v2 as imageio

        self.renderer.close()
        with atomic_path(self.path) as tmp:
            if self.path.suffix.lower() == ".mp4":
                imageio.mimwrite(tmp, self.frames, fps=self.fps, macro_block_size=1)
            else:
                imageio.mimwrite(tmp, self.frames, duration=1.0 / self.fps, loop=0)
        return self.path
