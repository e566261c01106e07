"""Swing feet over the terrain's edges between the polish's states.

The polish keeps a swing foot above the terrain at every node and after every RK4 substep
(states 0.01 s apart on a 0.04 s grid with four substeps). Between two such states the foot
moves along the RK4 path, close to the straight chord that joins them; on a face of the
terrain a chord whose ends are above it stays above it, but over a ridge (a step's top edge)
it can cut through: a 0.1 m step's polished plan sent a swing foot 7 mm into the edge between
two substep states, where the verifier's re-integrated path goes (docs/polish.md). MR has the
same problem with its own straight segments between grid points, and its rule applies to the
chords unchanged (:mod:`ciplan.refinement.swing_paths`, the crossing of a kink line held
inside the chord and above the edge there, as a cut): after a solve, every chord of a swing
foot that dips below the terrain at a kink line gets that cut, and the polish is solved again
from its solution. The cuts stay on for the solves that follow (with other substeps, each at
the chord of that solve's path that crosses the same line in the same interval).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.refinement.swing_paths import cut_slot, edge_cut_rows, segment_dips

SPHERE_POLAR_ANGLES = np.radians(np.arange(10.0, 91.0, 10.0))
"""Polar angles (from straight down) of the points of a swing foot's sphere kept above the
terrain besides its lowest point (the contact point, whose gap the polish already bounds).
Next to a face of slope s the sphere first meets it at the polar angle atan(s) (a box's 3 cm
edge ramp: 73° for a 0.1 m step, 81° for 0.2 m), round a ridge at any angle below the
face's: the ridge pokes between two sampled points Δ apart by at most r(1 − cos(Δ/2)),
0.1 mm on ANYmal C's 3 cm feet at 10°. Measured with 30°, 55°, 75°, 90°: a 0.1 m step's
ridge 1.6 mm into a polished swing sphere between the 30° and 55° points."""
SPHERE_AZIMUTHS = np.radians([0.0, 90.0, 180.0, 270.0])
"""Azimuths of those points: along ±x and ±y, the directions in which the primitives'
edges and ramps rise (an elevation map's slopes may lie between them)."""

CUT_ROWS = 3
"""Rows of one cut: the crossing after the chord's start, before its end, above the edge."""
CUT_PARAMETERS = 9
"""Parameters of one cut: its slot (a_x, a_y, c, h_c, active) and the foot (one-hot, 4)."""


@dataclass(frozen=True)
class HeldCrossing:
    """A swing foot's crossing of a kink line that a cut holds above the edge."""

    foot: int
    axis: int
    """0: the line x = c, 1: y = c."""
    line: float
    """c, m."""
    interval: int
    """The plan's interval in which the foot crosses the line."""


def chord_dips(terrain, feet: np.ndarray, swinging: np.ndarray, substeps: int
               ) -> list[HeldCrossing]:
    """The crossings where a swing foot's chord between two successive states passes below
    the terrain as written: ``feet`` (N m + 1, 4, 3) the contact points at every state,
    ``swinging`` (N, 4) a foot swinging on interval k."""
    dips = []
    for foot in range(feet.shape[1]):
        path = feet[:, foot]
        for state, (axis, line, _) in segment_dips(terrain, path[:-1], path[1:]).items():
            if swinging[state // substeps, foot]:
                dips.append(HeldCrossing(foot, axis, line, state // substeps))
    return dips


def cut_slots(terrain, feet: np.ndarray, held: list[HeldCrossing], substeps: int
              ) -> dict[tuple[int, int], np.ndarray]:
    """{(foot, state): cut slot (5,)} of the held crossings on a path ``feet`` (N m + 1, 4,
    3): each at the chord (state → state + 1) of its interval that crosses its line, the
    first one if several do; a crossing that the path no longer makes in its interval is
    dropped (the next solve's dips find it again if it matters)."""
    slots = {}
    for crossing in held:
        path = feet[:, crossing.foot]
        states = crossing.interval * substeps + np.arange(substeps)
        side = path[:, crossing.axis] - crossing.line
        crosses = states[side[states] * side[states + 1] <= 0]
        if crosses.size:
            state = int(crosses[0])
            slots[(crossing.foot, state)] = cut_slot(terrain, path[state], path[state + 1],
                                                     crossing.axis, crossing.line)
    return slots


def cut_block_parameters(slots: dict[tuple[int, int], np.ndarray]) -> np.ndarray:
    """(CUT_PARAMETERS, cuts) of the slots, in their dictionary's order."""
    columns = []
    for (foot, _), slot in slots.items():
        columns.append(np.concatenate([slot, np.eye(4)[foot]]))
    return np.array(columns).T.reshape(CUT_PARAMETERS, len(columns))


def edge_cut_function(symbolic) -> ca.Function:
    """The block of one cut: ``v = (q_s, q_{s+1})`` (36), the configurations at the chord's
    ends, ``p`` (``CUT_PARAMETERS``); rows (``CUT_ROWS``, each ≥ 0) of MR's edge cut on the
    chosen foot's chord (:func:`ciplan.refinement.swing_paths.edge_cut_rows`); no cost."""
    symbol = ca.MX if symbolic.feet.is_a("MXFunction") else ca.SX  # over an elevation map
    v, p = symbol.sym("v", 36), symbol.sym("p", CUT_PARAMETERS)
    start = symbolic.feet(v[:18]) @ p[5:9]
    end = symbolic.feet(v[18:]) @ p[5:9]
    rows = edge_cut_rows(start, end, p[:5])
    return ca.Function("edge_cut_block", [v, p], [ca.vertcat(*rows), symbol(0, 1)])


MAX_CUT_ROUNDS = 3
"""Solves with more cuts after the first one, at most (MR's count)."""


class EdgeGuard:
    """The chords of a plan's swing feet against a terrain's edges (see the module
    docstring): ``stance`` (N, 4) the contact schedule, ``symbolic`` the polish's robot."""

    def __init__(self, terrain, symbolic, stance: np.ndarray):
        self.terrain, self.swinging = terrain, ~np.asarray(stance, bool)
        self._feet = symbolic.feet

    def feet(self, states: np.ndarray) -> np.ndarray:
        """(S, 4, 3) contact points of states (S, 36)."""
        count = len(states)
        return np.array(self._feet.map(count)(states[:, :18].T)).reshape(
            3, count, 4).transpose(1, 2, 0)

    def dips(self, states: np.ndarray, substeps: int) -> list[HeldCrossing]:
        """:func:`chord_dips` of the states after every substep (N m + 1, 36)."""
        return chord_dips(self.terrain, self.feet(states), self.swinging, substeps)

    def slots(self, states: np.ndarray, held: list[HeldCrossing], substeps: int
              ) -> dict[tuple[int, int], np.ndarray]:
        """:func:`cut_slots` of the held crossings on the path of ``states``."""
        return cut_slots(self.terrain, self.feet(states), held, substeps)


def sphere_directions() -> np.ndarray:
    """(3, K) unit vectors from a foot sphere's centre to its sampled points (see
    ``SPHERE_POLAR_ANGLES``, ``SPHERE_AZIMUTHS``)."""
    polar, azimuth = np.meshgrid(SPHERE_POLAR_ANGLES, SPHERE_AZIMUTHS)
    return np.stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                     -np.cos(polar)]).reshape(3, -1)


def sphere_clearance_function(symbolic, terrain, margin: float) -> ca.Function:
    """The block of one swing foot's sphere at one state: ``v = q`` (18), ``p`` the foot
    (one-hot, 4); rows: the gap above the terrain of each sampled point of the sphere
    (:func:`sphere_directions`), its horizontal offsets from the centre widened by
    ``margin`` m (each ≥ 0); no cost.

    Why: the polish's feet are points (where the spheres touch the terrain), MuJoCo's and
    the robot's are spheres. On level ground and gentle slopes the two agree (on a plane of
    slope s a sphere whose lowest point is g above it is clear when g ≥ r(√(1 + s²) − 1):
    0.5 mm on 10°), but beside a step's edge ramp (73° for a 0.1 m step) the point can pass
    7 cm above the ramp's face while the sphere cuts into it: a 0.1 m step's polished plan
    put a swing sphere 1.5 cm into the step, and MuJoCo's front foot caught the edge there.

    Why the margin, sideways only: the rows hold at the polish's states (0.01 s apart);
    between two of them a foot moving at 1.5 m/s cut 2.7 mm into the rounded reach of a
    step's ridge (the sagitta of a 2.5 cm chord in a 3 cm circle), and MuJoCo's swing feet
    lag their references by a few millimetres. Widening the sphere downwards too would keep
    a foot off flat ground right after its lift-off and before its touchdown."""
    symbol = ca.MX if terrain.needs_mx else ca.SX
    v, p = symbol.sym("v", 18), symbol.sym("p", 4)
    radius = symbolic.robot.foot_radius
    centre = symbolic.centres(v) @ p
    widened = sphere_directions() * np.array([[radius + margin], [radius + margin], [radius]])
    points = [centre + ca.DM(d) for d in widened.T]
    rows = ca.vertcat(*[terrain.gap(point) for point in points])
    return ca.Function("foot_sphere_block", [v, p], [rows, symbol(0, 1)])


def swing_sphere_instances(stance: np.ndarray, node_stance: np.ndarray,
                           substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """(states, feet) of every swing foot at every state after the start: the states
    inside an interval it swings on and the nodes inside its swings (states numbered as
    the polish's: node k is state k · substeps)."""
    n = len(stance)
    states = np.arange(1, n * substeps + 1)
    inside = states % substeps != 0
    swinging = np.where(inside[:, None], ~stance[np.minimum(states // substeps, n - 1)],
                        ~node_stance[states // substeps])
    rows, feet = np.nonzero(swinging)
    return states[rows], feet
