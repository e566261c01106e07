"""The plan's terrain in MuJoCo: a height field sampled from the terrain as written.

Every primitive (boxes with their edge ramps, gaps, ramps, grids) becomes one MuJoCo height
field over the region the plan covers (its base path widened by ``MARGIN``), sampled every
``RESOLUTION`` m, so the simulator's ground is the planner's and the verifier's terrain, not a
re-modelled copy. Level ground stays MuJoCo's infinite plane (at the level height).
"""

from __future__ import annotations

import numpy as np

RESOLUTION = 0.01
"""Sample spacing of the height field, m (a third of the default 3 cm edge ramp)."""
MARGIN = 1.5
"""How far around the plan's base path the height field reaches, m."""
BASE_DEPTH = 0.5
"""Thickness of the height field's solid base below its lowest point, m."""


def height_samples(terrain, x_range, y_range, resolution: float = RESOLUTION):
    """(xs, ys, heights (len(ys), len(xs))) of the terrain on a regular grid, m."""
    xs = np.arange(x_range[0], x_range[1] + 0.5 * resolution, resolution)
    ys = np.arange(y_range[0], y_range[1] + 0.5 * resolution, resolution)
    heights = terrain.height(*np.meshgrid(xs, ys))
    return xs, ys, np.asarray(heights, dtype=float)


def add_terrain(spec, terrain, base_path: np.ndarray, geom_options: dict) -> None:
    """Add the ground geom "floor" to a MuJoCo spec: a plane for level terrain, else a height
    field over the plan's region (the x-y extent of ``base_path`` (P, ≥2) widened by
    ``MARGIN``). ``geom_options``: friction, solref, condim, rgba, ... ."""
    import mujoco

    if terrain.is_level:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                pos=[0, 0, terrain.level_height], **geom_options)
        return
    low, high = base_path[:, :2].min(axis=0) - MARGIN, base_path[:, :2].max(axis=0) + MARGIN
    xs, ys, heights = height_samples(terrain, (low[0], high[0]), (low[1], high[1]))
    bottom, top = float(heights.min()), float(heights.max())
    relief = max(top - bottom, 1e-3)
    spec.add_hfield(name="terrain", size=[0.5 * (xs[-1] - xs[0]), 0.5 * (ys[-1] - ys[0]),
                                          relief, BASE_DEPTH],
                    nrow=len(ys), ncol=len(xs),
                    userdata=((heights - bottom) / relief).ravel().tolist())
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                            pos=[0.5 * (xs[0] + xs[-1]), 0.5 * (ys[0] + ys[-1]), bottom],
                            **geom_options)
