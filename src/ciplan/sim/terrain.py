"""The plan's terrain in MuJoCo: a height field sampled from the terrain as written.

Every primitive (boxes with their edge ramps, gaps, ramps, grids) becomes one MuJoCo height
field over the region the plan covers (its base path widened by ``MARGIN``), sampled every
``RESOLUTION`` m, so the simulator's ground is the planner's and the verifier's terrain, not a
re-modelled copy. Level ground stays MuJoCo's infinite plane (at the level height).

:class:`FootGround` is the same terrain as the tracking controller's spherical feet meet it
(where a foot sphere rests, and its contact frame there).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import grey_dilation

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


FOOT_MAP_RESOLUTION = 0.005
"""Sample spacing of :class:`FootGround`'s map, m (a sixth of the 3 cm foot radius)."""
FOOT_MAP_MARGIN = 0.5
"""How far around the plan's footholds :class:`FootGround`'s map reaches, m."""


class FootGround:
    """The terrain as the controller's spherical feet meet it.

    ``rest_height(xy)`` is the lowest height of a foot-sphere centre above (x, y) that keeps
    the sphere out of the terrain: the terrain dilated by the sphere,
    ``max over |d| ≤ r of h(xy + d) + √(r² − |d|²)`` (on level ground h + r; next to a step
    edge, higher than the terrain under the centre). Its slope gives the sphere's contact
    normal where it rests: ``n ∝ (−∂rest/∂x, −∂rest/∂y, 1)``, the terrain's normal on a plane
    and the direction from an edge to the centre on an edge. Sampled every
    ``FOOT_MAP_RESOLUTION`` m over the plan's footholds widened by ``FOOT_MAP_MARGIN``,
    bilinear in between, clamped at the map's border; level ground needs no map.
    """

    def __init__(self, terrain, radius: float, feet_xy: np.ndarray):
        from ciplan.model.legs import FootSphere

        self.radius = float(radius)
        self.sphere = FootSphere(terrain, radius)
        """Where the planner puts a foot sphere touching the terrain at a foot point."""
        self.level = float(terrain.level_height) if terrain.is_level else None
        if self.level is not None:
            return
        low = feet_xy.reshape(-1, 2).min(axis=0) - FOOT_MAP_MARGIN
        high = feet_xy.reshape(-1, 2).max(axis=0) + FOOT_MAP_MARGIN
        res = FOOT_MAP_RESOLUTION
        reach = int(np.ceil(self.radius / res))
        xs, ys, heights = height_samples(terrain, (low[0] - reach * res, high[0] + reach * res),
                                         (low[1] - reach * res, high[1] + reach * res), res)
        ny, nx = heights.shape[0] - 2 * reach, heights.shape[1] - 2 * reach
        # the dilation by the sphere: a grey dilation with the sphere's cap as its structure
        offsets = np.arange(-reach, reach + 1) * res
        squared = offsets[:, None] ** 2 + offsets[None, :] ** 2
        disc = squared <= self.radius ** 2
        cap = np.sqrt(np.clip(self.radius ** 2 - squared, 0.0, None))
        rest = grey_dilation(heights, footprint=disc, structure=np.where(disc, cap, 0.0))
        self.origin = np.array([xs[reach], ys[reach]])
        self.rest = rest[reach:reach + ny, reach:reach + nx]
        self.heights = heights[reach:reach + ny, reach:reach + nx]

    def _cells(self, xy: np.ndarray):
        """Column i, row j of the lower-left map sample of each point xy (…, 2), and the
        point's weights wx, wy (0 → 1) across its cell."""
        top = np.array(self.rest.shape[::-1]) - 1 - 1e-9  # (nx − 1, ny − 1), inside
        scaled = np.clip((xy - self.origin) / FOOT_MAP_RESOLUTION, 0.0, top)
        cell = np.floor(scaled).astype(int)
        weight = scaled - cell
        return cell[..., 0], cell[..., 1], weight[..., 0], weight[..., 1]

    def _bilinear(self, grid: np.ndarray, xy: np.ndarray) -> np.ndarray:
        i, j, wx, wy = self._cells(xy)
        return ((1 - wy) * ((1 - wx) * grid[j, i] + wx * grid[j, i + 1])
                + wy * ((1 - wx) * grid[j + 1, i] + wx * grid[j + 1, i + 1]))

    def height(self, xy) -> np.ndarray:
        """Terrain height under points xy (…, 2), m."""
        xy = np.asarray(xy, float)
        if self.level is not None:
            return np.full(xy.shape[:-1], self.level)
        return self._bilinear(self.heights, xy)

    def rest_height(self, xy) -> np.ndarray:
        """Lowest foot-sphere centre height above points xy (…, 2) clear of the terrain, m."""
        xy = np.asarray(xy, float)
        if self.level is not None:
            return np.full(xy.shape[:-1], self.level + self.radius)
        return self._bilinear(self.rest, xy)

    def contact_frames(self, xy) -> np.ndarray:
        """Contact frames (…, 3, 3), rows t1, t2, n, of a foot sphere resting at xy (…, 2)."""
        xy = np.asarray(xy, float)
        normal = np.zeros(xy.shape[:-1] + (3,))
        normal[..., 2] = 1.0
        if self.level is None:
            i, j, wx, wy = self._cells(xy)
            g = self.rest
            normal[..., 0] = -((1 - wy) * (g[j, i + 1] - g[j, i])
                               + wy * (g[j + 1, i + 1] - g[j + 1, i])) / FOOT_MAP_RESOLUTION
            normal[..., 1] = -((1 - wx) * (g[j + 1, i] - g[j, i])
                               + wx * (g[j + 1, i + 1] - g[j, i + 1])) / FOOT_MAP_RESOLUTION
            normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        # t1: the world x axis projected on the tangent plane (n is never horizontal here:
        # a terrain height field has n_z > 0), t2 = n × t1
        t1 = np.zeros_like(normal)
        t1[..., 0] = 1.0
        t1 -= normal[..., 0:1] * normal
        t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
        t2 = np.cross(normal, t1)
        return np.stack([t1, t2, normal], axis=-2)
