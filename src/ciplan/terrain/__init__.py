"""Terrain: the gap function φ(r) and the contact frame (normal and two tangents).

The stages and the verifier only talk to a :class:`Terrain`; flat ground is the first one.
A height map (steps, stairs, slopes) is another subclass with its own ``height`` and
``normal``; nothing else changes. Methods take CasADi symbols or NumPy arrays.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class Terrain:
    """Interface: height h(x, y) in m and the unit surface normal n(x, y)."""

    name = "terrain"
    is_flat = False

    def height(self, x, y):
        raise NotImplementedError

    def normal(self, x, y):
        raise NotImplementedError

    def gap(self, foot_position):
        """φ(r) = r_z − h(r_x, r_y), m (vertical gap; exact normal distance on flat ground)."""
        return foot_position[2] - self.height(foot_position[0], foot_position[1])

    def tangents(self, x, y):
        """Two unit tangent directions spanning the surface at (x, y)."""
        n = self.normal(x, y)
        t1 = ca.vertcat(n[2], 0, -n[0]) / ca.sqrt(n[2] ** 2 + n[0] ** 2)
        t2 = ca.cross(n, t1)
        return t1, t2

    def decompose(self, foot_position, vector):
        """(normal component, [tangent-1 component, tangent-2 component]) of a 3-vector."""
        x, y = foot_position[0], foot_position[1]
        n = self.normal(x, y)
        t1, t2 = self.tangents(x, y)
        return ca.dot(n, vector), ca.vertcat(ca.dot(t1, vector), ca.dot(t2, vector))

    def describe(self) -> dict:
        return {"name": self.name}


class FlatGround(Terrain):
    """Horizontal ground at a constant height (m)."""

    name = "flat"
    is_flat = True

    def __init__(self, ground_height: float = 0.0):
        self.ground_height = float(ground_height)

    def height(self, x, y):
        return self.ground_height + 0 * x

    def normal(self, x, y):
        return ca.DM([0.0, 0.0, 1.0])

    def decompose(self, foot_position, vector):
        return vector[2], vector[0:2]

    def decompose_numpy(self, foot_positions: np.ndarray, vectors: np.ndarray):
        """NumPy version for arrays (..., 3): (normal (...), tangential (..., 2))."""
        return vectors[..., 2], vectors[..., :2]

    def gap_numpy(self, foot_positions: np.ndarray) -> np.ndarray:
        return foot_positions[..., 2] - self.ground_height

    def describe(self) -> dict:
        return {"name": self.name, "ground_height": self.ground_height}


def terrain_from_description(description: dict | None) -> Terrain:
    if not description or description.get("name", "flat") == "flat":
        return FlatGround((description or {}).get("ground_height", 0.0))
    from ciplan.errors import InputError

    raise InputError(f"unknown terrain '{description.get('name')}'; known terrains: flat")
