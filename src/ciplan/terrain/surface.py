"""A terrain: the sum of its primitives' heights, with its contact frame.

The gap of a foot is VERTICAL: φ(r) = r_z − h(r_x, r_y) (m). It is zero exactly on the surface
and positive above it, smooth wherever h is, and needs no closest-point projection (an inner
optimization) as the normal distance would; complementarity only needs φ = 0 in contact and
φ ≥ 0 everywhere, which both hold exactly. Forces and velocities are split in the contact
frame (rows t1, t2, n): n the unit upward normal of the surface (blended over
``FRAME_SMOOTHING`` at kinks), t1 = (1, 0, h_x)/‖·‖ its x-direction tangent, t2 = n × t1.

Methods take CasADi symbols (SX, or MX when a grid is present) or NumPy arrays (broadcast).
"""

from __future__ import annotations

import json
import math
from functools import cached_property

import casadi as ca
import numpy as np

from ciplan.terrain.primitives import Box, Grid, Ramp

FRAME_SMOOTHING = 0.005
"""σ (m) of the surface whose normal is the contact frame's. The height is the terrain as
written, but the normal of a piecewise-linear surface jumps at its kinks (a step's edge
ramp meets the flat at an angle): at an edge the physical contact normal can be any
direction between the two faces', and a softplus blend over a few millimetres picks one
continuously, which gives the optimizer a direction out of a foothold on a steep ramp.
More than a few σ from a kink the frame is the exact one."""


def _is_symbolic(value) -> bool:
    return isinstance(value, ca.SX | ca.MX)


class Terrain:
    """Height h(x, y) (m) as the sum of ``primitives``, optionally smoothed by σ (m)."""

    def __init__(self, primitives: tuple = (), name: str = "flat", smoothing: float = 0.0,
                 frame_smoothing: float = FRAME_SMOOTHING):
        self.primitives = tuple(primitives)
        self.name = name
        self.smoothing = float(smoothing)
        self.frame_smoothing = float(frame_smoothing)

    # ---- structure --------------------------------------------------------------------------
    @property
    def expandable(self) -> bool:
        """False for a terrain with a map: problems over it are built with MX symbols and solved
        without expanding them to SX (CasADi's SX form of the map's linear interpolant gave
        wrong constraint derivatives, entries up to 1e251 against finite differences on a
        fixed trot over a gentle map, and NaN on a step; as MX they agree to 1e-10)."""
        return not self.needs_mx

    @property
    def needs_mx(self) -> bool:
        """A grid's interpolant is an MX operation: problems must then use MX symbols."""
        return any(isinstance(p, Grid) for p in self.primitives)

    @property
    def is_level(self) -> bool:
        """Constant height everywhere (flat ground, raised or not): the gap is then affine in
        the foot height and the frame constant, so conditions can be plain bounds."""
        return all(isinstance(p, Box) and p.x[0] == -math.inf and p.x[1] == math.inf
                   and p.y[0] == -math.inf and p.y[1] == math.inf for p in self.primitives)

    @property
    def is_flat(self) -> bool:
        """Flat ground at height 0."""
        return self.is_level and self.level_height == 0.0

    @property
    def level_height(self) -> float:
        if not self.is_level:
            raise ValueError(f"terrain '{self.name}' is not level")
        return float(sum(p.height for p in self.primitives))

    def smoothed(self, sigma: float) -> Terrain:
        """The same terrain with its edges smoothed by σ m (motion discovery's continuation),
        built once per σ (its compiled functions with it: the simulator asks for the foot
        sphere's normal at every control step)."""
        sigma = float(sigma)
        if sigma not in self._smoothed:
            self._smoothed[sigma] = Terrain(self.primitives, self.name, sigma,
                                            self.frame_smoothing)
        return self._smoothed[sigma]

    @cached_property
    def _smoothed(self) -> dict[float, Terrain]:
        """The terrains :meth:`smoothed` has built, by σ."""
        return {}

    def faces(self) -> Terrain:
        """The same terrain with the exact normal of its faces (no blend at kinks): for
        judging what a face can carry, where a kink line of zero width cannot count."""
        return self._faces

    @cached_property
    def _faces(self) -> Terrain:
        """``faces()``, built once (its compiled functions with it)."""
        return Terrain(self.primitives, self.name, self.smoothing, frame_smoothing=0.0)

    @cached_property
    def kink_lines(self) -> tuple[np.ndarray, np.ndarray]:
        """Sorted x and y lines (m) of the exact terrain's kinks: between them, in each cell
        of the grid they make, the height is smooth (affine, or bilinear at box corners and in
        an elevation map's cells)."""
        xs, ys = set(), set()
        for primitive in self.primitives:
            kink_x, kink_y = primitive.kinks()
            xs.update(kink_x)
            ys.update(kink_y)
        return np.array(sorted(xs)), np.array(sorted(ys))

    def smooth_cell(self, x: float, y: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The cell [x_lo, x_hi) × [y_lo, y_hi) of ``kink_lines`` that holds (x, y), m
        (±inf where no line bounds it)."""
        cell = []
        for lines, value in zip(self.kink_lines, (x, y)):
            index = int(np.searchsorted(lines, value, side="right"))
            cell.append((float(lines[index - 1]) if index > 0 else -math.inf,
                         float(lines[index]) if index < len(lines) else math.inf))
        return cell[0], cell[1]

    # ---- symbolic definition, written once ----------------------------------------------------
    def _height_expression(self, x, y):
        total = 0 * x
        for primitive in self.primitives:
            total = total + primitive.height_at(x, y, self.smoothing)
        return total

    def _frame_expression(self, x, y):
        sigma = max(self.smoothing, self.frame_smoothing)
        h = 0 * x
        for primitive in self.primitives:
            h = h + primitive.height_at(x, y, sigma)
        h_x, h_y = ca.jacobian(h, x), ca.jacobian(h, y)
        normal = ca.vertcat(-h_x, -h_y, 1) / ca.sqrt(1 + h_x ** 2 + h_y ** 2)
        t1 = ca.vertcat(1, 0, h_x) / ca.sqrt(1 + h_x ** 2)
        t2 = ca.cross(normal, t1)
        return ca.horzcat(t1, t2, normal).T

    @cached_property
    def _functions(self) -> tuple[ca.Function, ca.Function]:
        symbol = ca.MX if self.needs_mx else ca.SX
        x, y = symbol.sym("x"), symbol.sym("y")
        return (ca.Function("terrain_height", [x, y], [self._height_expression(x, y)]),
                ca.Function("terrain_frame", [x, y], [self._frame_expression(x, y)]))

    # ---- evaluation -------------------------------------------------------------------------
    def height(self, x, y):
        """h(x, y), m."""
        if _is_symbolic(x) or _is_symbolic(y):
            if self.needs_mx and not (isinstance(x, ca.MX) or isinstance(y, ca.MX)):
                raise TypeError("a grid terrain needs MX symbols")
            return self._functions[0](x, y)
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if not self.primitives:
            return np.zeros(x.shape)
        values = self._functions[0](x.reshape(1, -1), y.reshape(1, -1))
        return np.asarray(values, dtype=float).reshape(x.shape)

    def frame(self, x, y):
        """Contact frame, rows t1, t2, n: CasADi 3x3, or NumPy (..., 3, 3)."""
        if _is_symbolic(x) or _is_symbolic(y):
            return self._functions[1](x, y)
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if not self.primitives:
            return np.broadcast_to(np.eye(3), x.shape + (3, 3)).copy()
        n = x.size
        values = np.asarray(self._functions[1].map(n)(x.reshape(1, -1), y.reshape(1, -1)))
        # map stacks the 3x3 results horizontally: (3, 3n) → (n, 3, 3)
        return values.reshape(3, n, 3).transpose(1, 0, 2).reshape(x.shape + (3, 3))

    def normal(self, x, y):
        """Unit upward surface normal: CasADi 3-vector or NumPy (..., 3)."""
        frame = self.frame(x, y)
        return frame[2, :].T if _is_symbolic(frame) else frame[..., 2, :]

    def gap(self, foot_position):
        """φ(r) = r_z − h(r_x, r_y), m: symbolic 3-vector, or NumPy (..., 3) → (...)."""
        if _is_symbolic(foot_position):
            return foot_position[2] - self.height(foot_position[0], foot_position[1])
        r = np.asarray(foot_position, dtype=float)
        return r[..., 2] - self.height(r[..., 0], r[..., 1])

    def decompose(self, foot_position, vector):
        """(normal component, tangential components (t1, t2)) of a vector at a foot.

        Symbolic: (scalar, 2-vector). NumPy (..., 3) inputs: ((...), (..., 2)).
        """
        if _is_symbolic(foot_position) or _is_symbolic(vector):
            if self.is_level:
                return vector[2], vector[0:2]
            rotation = self.frame(foot_position[0], foot_position[1])
            local = rotation @ vector
            return local[2], local[0:2]
        r, v = np.asarray(foot_position, dtype=float), np.asarray(vector, dtype=float)
        local = np.einsum("...ij,...j->...i", self.frame(r[..., 0], r[..., 1]), v)
        return local[..., 2], local[..., :2]

    # ---- description ------------------------------------------------------------------------
    def describe(self) -> dict:
        """Complete JSON-able description (infinite bounds as null); rebuilt by
        ``terrain_from_description``."""
        lists: dict[str, list] = {}
        grid = None
        for primitive in self.primitives:
            if isinstance(primitive, Grid):
                grid = primitive.describe()
            else:
                lists.setdefault(primitive.kind, []).append(_nulls(primitive.describe()))
        description = {"name": self.name, **lists}
        if grid is not None:
            description["grid"] = grid
        return description

    def fingerprint(self) -> str:
        """A key that differs when the terrain differs (for caches of built problems)."""
        return json.dumps({**self.describe(), "smoothing": self.smoothing,
                           "frame_smoothing": self.frame_smoothing}, sort_keys=True)

    def bounding_heights(self, x_range: tuple[float, float], y_range: tuple[float, float],
                         resolution: float = 0.01) -> tuple[float, float]:
        """Lowest and highest terrain height (m) sampled over a rectangle."""
        xs = np.arange(x_range[0], x_range[1] + resolution, resolution)
        ys = np.arange(y_range[0], y_range[1] + resolution, resolution)
        heights = self.height(*np.meshgrid(xs, ys))
        return float(heights.min()), float(heights.max())

    def __repr__(self) -> str:
        return f"Terrain({self.name!r}, {len(self.primitives)} primitives, σ={self.smoothing:g})"


def _nulls(description: dict) -> dict:
    """Infinite interval bounds as None (JSON has no infinity)."""
    out = {}
    for key, value in description.items():
        if key in ("x", "y"):
            value = [None if not math.isfinite(v) else v for v in value]
        out[key] = value
    return out


def FlatGround(ground_height: float = 0.0) -> Terrain:
    """Level ground at ``ground_height`` m (a box without edges when raised)."""
    if ground_height == 0.0:
        return Terrain((), "flat")
    return Terrain((Box(height=ground_height, edge=0.0),), "raised_floor")


__all__ = ["Box", "FlatGround", "Grid", "Ramp", "Terrain"]
