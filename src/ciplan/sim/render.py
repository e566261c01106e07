"""Offscreen rendering of the simulation to a video (mp4 through imageio-ffmpeg, else GIF).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported; without a
display, :mod:`ciplan.sim` sets ``MUJOCO_GL=egl`` unless the variable is already set
(``osmesa`` is the software alternative). When no backend works, rendering is skipped with
the reason, and the simulation still runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


class VideoRecorder:
    """Collects frames from the model's tracking camera; writes them at ``close``."""

    def __init__(self, model, path: str | Path, width: int, height: int, fps: float):
        from ciplan.sim._gl import import_mujoco

        mujoco = import_mujoco()

        self.path = Path(path)
        self.fps = fps
        if self.path.suffix.lower() not in (".mp4", ".gif"):
            raise ValueError(f"video must end in .mp4 or .gif, got '{self.path.name}'")
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track")
        self.frames: list[np.ndarray] = []
        self.note = ""

    def capture(self, data) -> None:
        self.renderer.update_scene(data, camera=self.camera)
        self.frames.append(self.renderer.render().copy())

    def close(self) -> Path:
        """Write the video; an mp4 without ffmpeg becomes a GIF next to it."""
        import imageio.v2 as imageio

        self.renderer.close()
        path = self.path
        if path.suffix.lower() == ".mp4":
            try:
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                path = path.with_suffix(".gif")
                self.note = "imageio-ffmpeg is not installed: wrote a GIF instead of mp4"
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix.lower() == ".mp4":
            imageio.mimwrite(path, self.frames, fps=self.fps, macro_block_size=1)
        else:
            imageio.mimwrite(path, self.frames, duration=1.0 / self.fps, loop=0)
        return path
