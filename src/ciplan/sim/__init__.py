"""Tracking a plan on the full robot in MuJoCo (the ``sim`` extra).

    >>> from ciplan.sim import simulate
    >>> report = simulate(plan, robot="anymal_c", video="out.mp4")
    >>> report.success, report.to_dict()["base_position_rmse_m"]

See ``docs/simulation.md`` for the controller design, its gains and what success means.
MuJoCo and pinocchio are imported on first use, not with this package.
"""

from __future__ import annotations

import os

from ciplan.sim.settings import SimSettings

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    # Headless: MuJoCo reads this once, when first imported. EGL works with Mesa's
    # software or hardware drivers; MUJOCO_GL=osmesa is the alternative.
    os.environ["MUJOCO_GL"] = "egl"


def simulate(plan, robot: str | None = None, video=None, settings: SimSettings | None = None,
             record: bool = False):
    """Track `plan` on the full robot in MuJoCo; returns a :class:`TrackingReport`.

    `robot` defaults to the plan's robot.

    `video` is an ``.mp4`` or ``.gif`` path (or None); `settings` a :class:`SimSettings`;
    `record` keeps the control-rate time series in ``report.timeline``.
    """
    from ciplan.sim.run import simulate as _simulate

    return _simulate(plan, robot=robot, video=video, settings=settings, record=record)


def __getattr__(name):
    if name == "TrackingReport":
        from ciplan.sim.report import TrackingReport

        return TrackingReport
    if name == "load_models":
        from ciplan.sim.model import load_models

        return load_models
    raise AttributeError(name)


__all__ = ["SimSettings", "TrackingReport", "load_models", "simulate"]
