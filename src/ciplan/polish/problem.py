"""The polishing problem: full-robot trajectory optimization with the plan's contact schedule.

Transcription (multiple shooting on the plan's grid, N intervals of length dt):

* nodes ``x_k = (q_k, q̇_k)`` (36 values, :mod:`ciplan.polish.model`), k = 0..N;
* on interval k, held constant: joint torques ``τ_k`` (12, N·m) and foot forces ``f_k``
  (3 × 4, N, world, force of the ground on the foot);
* ``rk4_substeps`` RK4 steps per interval of the forward dynamics
  ``q̈ = M(q)⁻¹(Sᵀτ + Σ Jᵀf − h)``, the state after every substep a variable (multiple
  shooting on the substeps, inputs held over the plan's interval: exactly what the
  full-robot verifier re-integrates). No matrix is inverted: the four stage accelerations of
  a step are variables tied to their stage states by the equations of motion
  ``ID(q_s, q̇_s, a_s, f_k) = (0, τ_k)`` (18 rows each; the first six say the base is
  unactuated), so a step is exactly the explicit RK4 step of the forward dynamics, and
  every function stays small, sparse and cheap to differentiate (:mod:`ciplan.transcription.blocks`).

Constraints (the paper's Sec. V-C list, plus limits): forces zero in swing; in stance the
friction polygon of the terrain's contact frame (``friction_faces``, ``friction_margin``:
by default the SRB planner's pyramid, inside the cone) and a non-negative normal force, on the last
stance interval before a lift-off at most ``liftoff_force_fraction`` of the weight, on its
other stance intervals at least ``stance_force_fraction`` of it; a stance
foot on the terrain (gap zero) at every node of its stance, within ``foothold_tolerance``
of its foothold along the terrain, at rest at the end of every stance interval (where the
verifier checks slip) and, by default, not moving along the terrain at its touchdown
(``touchdown_at_rest``). The tangential position is not also pinned at every node: with forces
held over an interval, position and velocity both fixed ask the held inputs to cancel the
foot's acceleration and its rate of change (six conditions per stance leg on six inputs),
leaving the base no control; IPOPT did not converge with it (docs/polish.md). Swing feet above the terrain at
every node and after every RK4 substep inside their intervals (the plan's own motion between
the nodes), and at the middle of every swing in time at least ``swing_clearance`` above the
terrain under them; joint positions,
velocities and torques within the URDF limits (torques times ``torque_margin``, the rest
left for the tracking controller's feedback); the CoM ends in the goal box (and the yaw in
its tolerance); the start is the seed's (the SRB plan's initial state on the full robot).

With ``stance_contact = "reactions"`` the forces are not held over an interval: each RK4
stage has its own forces (12 per stage, the reactions), tied to the stage by the stance
feet's constraints, their sphere centres not accelerating (``J_c(q_s) a_s + J̇_c(q_s, q̇_s)
q̇_s = 0``, 3 rows per stance foot and stage; the ground forces act at the centres), the
torques still held. The friction polygon and the normal force's bounds hold for every
stage's force. A stance foot is then put on its foothold (gap zero, offset within the
tolerance) and at rest (its whole velocity, normal too: a consistent initial condition, no
impact) at its touchdown node only; the dynamics hold it from there to RK4's accuracy, and
its rows at the later nodes of the stance would repeat the touchdown's (redundant
equalities, which break IPOPT's constraint qualification), so they are left free.

Cost: the SRB plan's CoM and orientation tracked, the footholds, torques, force deviations
from the SRB plan and accelerations regularized, the final state at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.polish.model import SymbolicRobot
from ciplan.refinement.footholds import stance_phases
from ciplan.solver import MUMPS_ORDERING
from ciplan.transcription.blocks import Block, StructuredNLP

RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)
STANCE_CONTACTS = ("held", "reactions")
"""The polish's models of a stance foot (``PolishSettings.stance_contact``)."""
WARM_START_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
                      "ipopt.warm_start_bound_push": 1e-6,
                      "ipopt.warm_start_mult_bound_push": 1e-6}
"""IPOPT's options of a solve started from another solution's primal-dual point."""


@dataclass(frozen=True)
class PolishSettings:
    """Settings of the polishing step (SI units).

    Attributes:
        swing_clearance: least height of a foot above the terrain under it at mid-swing, m.
        swing_sphere_margin: off level ground, how much wider sideways than the foot's
            sphere the polish keeps a swing foot's sphere out of the terrain at every state,
            m (:func:`ciplan.polish.edges.sphere_clearance_function` says why).
        rk4_substeps: RK4 steps per interval of the plan's grid in the first solve (torques
            and forces held over the interval, as the full-robot verifier re-integrates it).
        coarse_rk4_substeps: RK4 substeps of a first, coarser solve (0: none) whose solution
            starts the solve with ``rk4_substeps`` (primal point, and with
            ``warm_start_duals`` its multipliers). Its iterations cost about half as much
            (two substeps against four); docs/polish.md has the measurements.
        warm_start_duals: a solve started from another solution (the coarse one, or a
            re-solve with more substeps) starts from its multipliers too
            (:meth:`PolishProblem.warm_start_from`), IPOPT warm; otherwise from its primal
            point alone.
        integration_tolerance_position, integration_tolerance_velocity: the largest
            integration error of a polished plan, positions (m, rad) and velocities (m/s,
            rad/s), estimated by re-integrating each interval with twice the substeps; a
            plan above either is polished again, from its solution, with the substeps RK4's
            fourth order asks for (:mod:`ciplan.polish.accuracy`). Default: 0.75 of the
            full-robot verifier's tolerances (1e-3, 2e-2), which it checks against its own
            converged RK4; the estimate agreed with that to 6 % on the plans measured
            (docs/polish.md), the rest is margin. ``inf``: never re-solve.
        max_rk4_substeps: the most substeps a re-solve uses.
        foothold_tolerance: a stance foot's largest offset from its foothold along the
            terrain, m (see the module docstring for why it is not zero).
        liftoff_force_fraction: a foot's normal force on its last stance interval before a
            lift-off, at most this fraction of the robot's weight (``inf``: no bound). With
            forces held over an interval, a plan can lift a foot that carried 200-460 N the
            interval before and swing it at 2-3 m/s the interval after; in MuJoCo the foot
            leaves the ground a little late, its leg swings while still loaded, and its
            joint feedback saturated the drives (docs/polish.md).
        w_stance_hold: a stance foot's offset along the terrain at every node of its stance
            phase from where it stood at the phase's first node (1/m²; 0: no such terms).
        touchdown_at_rest: a foot's tangential velocity is zero at its touchdown node too,
            not only at the end of every stance interval (its normal velocity stays free;
            ``stance_contact = "held"`` only: with reactions the whole velocity is zero
            there).
            Without it the polished feet landed at up to 1.4 m/s along the ground and slid
            up to 2 cm (the foothold tolerance's band) in their first stance interval, which
            MuJoCo's feet, held by friction, cannot follow: Go1's turn lagged its planned
            yaw by 0.03 rad per stance and missed its goal (docs/polish.md).
        stance_force_fraction: a foot's normal force on every other stance interval, at
            least this fraction of the robot's weight. Without it the polish unloaded stance
            feet for up to 0.6 s (their force 0-10 N), balancing the robot on the line
            through the other two feet; the tracking controller can then correct a tilt
            only to one side of that line, and three plans fell or drifted in MuJoCo
            (docs/polish.md, "What was found"). 0: no bound.
        friction_faces, friction_margin: stance forces lie in the regular polygon of
            ``friction_faces`` faces inscribed in the friction cone of ``friction_margin``
            times the robot's friction coefficient μ, its corners on the contact frame's
            tangent axes. The default (4 faces, 1) is the pyramid ``|f_t1| + |f_t2| ≤ μ f_N``
            of the SRB planner (contact.FRICTION_FACES), inside Coulomb's cone that the
            verifier judges. Earlier measurements (docs/polish.md) used the paper's pyramid
            (4, √2 then, whose corners reach √2 μ) and the octagon inside 0.8 μ (8, 0.8).
        torque_margin: joint torques are bounded by this fraction of the URDF effort limits.
        velocity_margin: joint velocities by this fraction of the URDF velocity limits.
        w_com, w_orientation: tracking of the SRB plan's CoM (1/m²) and Euler angles (1/rad²).
        w_foothold: a stance foot's offset from its foothold (1/m²).
        w_torque: torques, per (effort limit)².
        w_force: deviation from the SRB plan's forces, per (robot weight)².
        w_acceleration: stage accelerations (s⁴/m², s⁴/rad²).
        w_final_velocity: the final generalized velocity (s²/m², s²/rad²).
        w_posture: joint angles' deviation from the seed's (1/rad²); with ``w_velocity``
            (generalized velocities, s²/m², s²/rad²) it keeps the Gauss-Newton Hessian
            positive definite.
        drop_unbounded_rows: leave the rows without bounds (a swing foot's velocity and
            foothold offset, a landing foot's normal velocity, a stance foot's gaps inside
            its intervals: 718 of the default goal's 24 403) out of IPOPT's problem. They
            constrain nothing, but IPOPT keeps each as an inequality with a slack, in its
            KKT system and in its constraint violation. Measured on three 2 s goals: 0.93-0.97
            of the CPU time with all rows, but the default goal's plan then tracked with
            0.59 of its SRB plan's CoM error (the target: at most half; docs/polish.md).
        max_iterations: IPOPT iterations.
        barrier_strategy: IPOPT's update of the barrier parameter (``mu_strategy``):
            "adaptive" or "monotone" (IPOPT's default). Measured on the default goal:
            adaptive 46 iterations, 29 s CPU; monotone 62, 45 s (docs/polish.md).
        tolerance: IPOPT's convergence tolerance.
        solver: "ipopt" (interior point, MUMPS on the whole KKT system) or "fatrop"
            (interior point, Riccati recursion over the stages), see docs/polish.md.
        hessian: IPOPT's Hessian: "exact" or "limited-memory" (quasi-Newton).
        linear_solver_ordering: MUMPS' fill-reducing ordering of IPOPT's KKT system,
            "metis", "amd" or "auto": METIS took a third of the automatic choice's time for
            the KKT solves of the default goal, to the same solution (docs/polish.md).
        expand: evaluate the problem as one CasADi SX graph (faster evaluation, slower to
            build).
        compiler: C compiler command for the inverse dynamics' Jacobian and Hessian,
            compiled once per robot (about a minute) and cached on disk; "" evaluates them
            with CasADi's interpreter (as does a missing compiler, with a warning). Compiled,
            they evaluate 8-10 × faster (docs/polish.md).
        compiled_cache: directory of the compiled libraries ("": the user's cache,
            ``$XDG_CACHE_HOME/ciplan/compiled`` or ``~/.cache/ciplan/compiled``).
        stance_contact: how a stance foot is held. "held": the contact forces are inputs
            held over each interval, the foot held by rows at the nodes (gap zero, at rest
            at the end of every stance interval); between the nodes it drifts by about
            ȧ T³/12 (the polished walking plans' feet spread 10-21 mm over a stance).
            "reactions": the forces are the reactions of the stance feet's constraints, a
            variable at every RK4 stage with the sphere centre's acceleration zero there
            (``J_c q̈ + J̇_c q̇ = 0``), the foot on its foothold and at rest at its touchdown
            node; the dynamics then hold it to RK4's accuracy. The verifier re-integrates
            the same model. The default since 2026-12-17: the plans of eleven 2 s goals
            measured are strict by the verifier (the spread under 3e-6 m) and tracked in
            MuJoCo, in 27-62 iterations where the held forces took 36-127 (docs/polish.md,
            "Stance feet held by their reactions").
    """

    swing_clearance: float = 0.05
    swing_sphere_margin: float = 0.01
    rk4_substeps: int = 4
    coarse_rk4_substeps: int = 0
    warm_start_duals: bool = False
    integration_tolerance_position: float = 7.5e-4
    integration_tolerance_velocity: float = 1.5e-2
    max_rk4_substeps: int = 8
    foothold_tolerance: float = 0.01
    liftoff_force_fraction: float = 0.1
    stance_force_fraction: float = 0.05
    touchdown_at_rest: bool = True
    friction_faces: int = 4
    friction_margin: float = 1.0
    torque_margin: float = 0.8
    velocity_margin: float = 0.9
    w_com: float = 100.0
    w_orientation: float = 10.0
    w_foothold: float = 100.0
    w_stance_hold: float = 0.0
    w_torque: float = 1.0
    w_force: float = 1.0
    w_acceleration: float = 1e-4
    w_final_velocity: float = 10.0
    w_posture: float = 1e-2
    w_velocity: float = 1e-3
    drop_unbounded_rows: bool = False
    max_iterations: int = 300
    barrier_strategy: str = "adaptive"
    tolerance: float = 1e-6
    solver: str = "ipopt"
    hessian: str = "exact"
    linear_solver_ordering: str = "metis"
    expand: bool = False
    compiler: str = "cc"
    compiled_cache: str = ""
    stance_contact: str = "reactions"

    def __post_init__(self):
        if self.stance_contact not in STANCE_CONTACTS:
            raise ValueError(f"polish settings: stance_contact must be one of "
                             f"{', '.join(STANCE_CONTACTS)}, got {self.stance_contact!r}")
        if self.stance_contact == "reactions" and self.warm_start_duals:
            raise ValueError("polish settings: warm_start_duals is not built for "
                             "stance_contact = 'reactions' (its stage forces); turn one off")
        if self.friction_faces < 3 or not self.friction_margin > 0:
            raise ValueError("polish settings: friction_faces must be at least 3 and "
                             f"friction_margin positive, got {self.friction_faces} and "
                             f"{self.friction_margin}")

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


@dataclass
class Schedule:
    """The plan's contact schedule on the polishing grid (fixed)."""

    stance: np.ndarray
    """(N, 4) bool: foot in contact on interval k."""
    node_stance: np.ndarray
    """(N+1, 4) bool: node on a stance interval (its start or its end)."""
    footholds: np.ndarray
    """(N+1, 4, 3): the foothold of a stance node (NaN elsewhere), m."""
    swings: list[tuple[int, int, int]]
    """(first interval, interval after the last, foot) of every swing."""
    stances: list[tuple[int, int, int]]
    """(first interval, interval after the last, foot) of every stance phase."""

    @classmethod
    def from_plan(cls, stance: np.ndarray, feet: np.ndarray) -> Schedule:
        n = len(stance)
        node_stance = np.zeros((n + 1, 4), bool)
        node_stance[:-1] |= stance
        node_stance[1:] |= stance
        footholds = np.full((n + 1, 4, 3), np.nan)
        for foot in range(4):
            k = 0
            while k <= n:
                same = node_stance[k, foot]
                end = k
                while end + 1 <= n and node_stance[end + 1, foot] == same:
                    end += 1
                if same:  # one foothold per stance phase: its mean planned position
                    footholds[k:end + 1, foot] = feet[k:end + 1, foot].mean(axis=0)
                k = end + 1
        return cls(stance, node_stance, footholds, _runs(~stance), _runs(stance))

    def mid_swing_states(self, substeps: int) -> list[tuple[int, int]]:
        """(state, foot) at the middle of every swing in time: the states after every RK4
        substep numbered from the start (node k is state k · substeps). When the middle
        falls between two states (an odd swing with an odd number of substeps), both."""
        result = []
        for first, end, foot in self.swings:
            middle = substeps * (first + end) / 2
            result += [(state, foot) for state in sorted({int(np.floor(middle)),
                                                          int(np.ceil(middle))})]
        return result


def _runs(in_phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(first interval, interval after the last, foot) of every run of intervals where
    `in_phase` (N, 4) holds."""
    return [(first, end, foot) for foot, first, end in stance_phases(in_phase)]


@dataclass
class Seed:
    """Initial guess and references from the SRB plan (see :mod:`ciplan.polish.seed`)."""

    q: np.ndarray          # (N+1, 18)
    qd: np.ndarray         # (N+1, 18)
    qdd: np.ndarray        # (N, 18) accelerations (every RK4 stage of the interval)
    torque: np.ndarray     # (N, 12)
    force: np.ndarray      # (N, 4, 3)
    com: np.ndarray        # (N+1, 3) the SRB plan's CoM
    euler: np.ndarray      # (N+1, 3) the SRB plan's Euler angles (yaw unwrapped)


@dataclass
class Solution:
    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    force: np.ndarray
    stats: dict
    substeps: int = 0
    """The RK4 substeps of the problem it solves."""
    multipliers: tuple[np.ndarray, np.ndarray] | None = None
    """The NLP's multipliers (of the rows g, of the variables' bounds), to warm-start from."""
    states: np.ndarray | None = None
    """(N m + 1, 36) the states after every substep (node k is state k m)."""
    stage_forces: np.ndarray | None = None
    """(N, 4 m, 4, 3) the ground forces at every RK4 stage (``stance_contact =
    "reactions"``; ``force`` is then their RK4-weighted mean over each interval)."""


FOOT_ROWS = 6
"""Node rows per foot: gap, velocity along the contact frame (tangents, normal), tangential
offset from the foothold (2)."""
NODE_PARAMETERS = 70
"""Parameters of a node: footholds (12), contact frames (36), CoM, Euler and joint
references (18), its stance (4, 0/1)."""
INPUT_PARAMETERS = 12
"""Parameters of an interval's inputs: the SRB plan's forces (12)."""
NODE_ROWS, STEP_ROWS = 4 * FOOT_ROWS, 36 + 72
CONTACT_ROWS = 4 * 12
"""Rows of an RK4 step with reactions: each stage's sphere-centre accelerations (4 × 3 × 4)."""
SUBSTEP_ROWS = 4
"""Rows of a state after an RK4 substep inside an interval: each foot's gap above the terrain."""


@dataclass(frozen=True)
class StageLayout:
    """Where stage k's variables lie in ``w`` and its rows in ``g`` (stage after stage).

    Stage k < N: the node state ``x_k`` (36), then its controls: the states after the first
    m − 1 RK4 substeps of interval k, ``τ_k``, ``f_k`` and the 4 m stage accelerations; stage
    N: ``x_N``. Rows of stage k: first the 36 rows that close the gap to ``x_{k+1}`` (the last
    substep's RK4 defect), then its path rows: the other substeps' defects, every substep's
    equations of motion, interval k's friction rows, node k's rows (k ≥ 1) and the feet's gaps
    at the states inside the interval; stage N: node N's rows and the goal rows. This is the layout of an optimal control problem that
    FATROP's Riccati recursion needs; IPOPT does not care.
    """

    n: int
    m: int
    goal_rows: int
    friction_rows: int
    """Interval rows per foot and force: the friction polygon's faces and the normal force."""
    reactions: bool = False
    """``stance_contact = "reactions"``: forces at every RK4 stage (4 m per interval, after
    the torques, substep after substep), and every step's rows end with its stages' sphere
    centre accelerations (``CONTACT_ROWS``)."""

    @property
    def forces_per_interval(self) -> int:
        """Force variables (12 each) of an interval: 1 held, or one per RK4 stage."""
        return 4 * self.m if self.reactions else 1

    @property
    def step_row_count(self) -> int:
        """Rows of an RK4 step: defect, equations of motion (and sphere-centre accelerations)."""
        return STEP_ROWS + (CONTACT_ROWS if self.reactions else 0)

    @property
    def input_row_count(self) -> int:
        """Rows of an interval's inputs (four feet, every force of the interval)."""
        return 4 * self.friction_rows * self.forces_per_interval

    @property
    def width(self) -> int:
        """Variables of a stage k < N."""
        return 36 * self.m + 12 + 12 * self.forces_per_interval + 72 * self.m

    @property
    def n_w(self) -> int:
        return self.n * self.width + 36

    @property
    def step_path_rows(self) -> int:
        return self.step_row_count * self.m - 36

    @property
    def substep_rows(self) -> int:
        """Gap rows of the states inside an interval."""
        return SUBSTEP_ROWS * (self.m - 1)

    def stage_rows(self) -> np.ndarray:
        """(N+1,) rows of each stage."""
        rows = np.full(self.n + 1, 36 + self.step_path_rows + self.input_row_count + NODE_ROWS
                       + self.substep_rows)
        rows[0] -= NODE_ROWS
        rows[-1] = NODE_ROWS + self.goal_rows
        return rows

    def _row_start(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.stage_rows())[:-1]])

    def state(self, j) -> np.ndarray:
        """(36, len(j)) indices of the states after substep j (0..N m; j = k m is node k)."""
        k, r = np.divmod(np.asarray(j), self.m)
        return (k * self.width + 36 * r)[None, :] + np.arange(36)[:, None]

    def _control(self, k, offset: int, width: int) -> np.ndarray:
        return (np.asarray(k) * self.width + 36 * self.m + offset)[None, :] + \
            np.arange(width)[:, None]

    def torque(self, k) -> np.ndarray:
        return self._control(k, 0, 12)

    def force(self, k) -> np.ndarray:
        """(12 · forces_per_interval, len(k)) indices of interval k's forces."""
        return self._control(k, 12, 12 * self.forces_per_interval)

    def substep_forces(self, j) -> np.ndarray:
        """(12 or 48, len(j)) the forces substep j's RK4 step takes: its interval's held
        forces, or its four stages' reactions."""
        k, r = np.divmod(np.asarray(j), self.m)
        if not self.reactions:
            return self.force(k)
        return self._control(k, 12 + 48 * r, 48)

    def acceleration(self, j) -> np.ndarray:
        """(72, len(j)) indices of substep j's four stage accelerations."""
        k, r = np.divmod(np.asarray(j), self.m)
        return self._control(k, 12 + 12 * self.forces_per_interval + 72 * r, 72)

    def step_rows(self, j) -> np.ndarray:
        """(step_row_count, len(j)) rows of substep j: its RK4 defect (36), its equations of
        motion (72) and with reactions its stages' sphere-centre accelerations (48)."""
        k, r = np.divmod(np.asarray(j), self.m)
        rows = self.step_row_count
        start = self._row_start()[k]
        inner = start + 36 + rows * r  # a substep inside its interval
        last = r == self.m - 1  # the last one closes the gap to the next node
        defect = np.where(last, start, inner)[None, :] + np.arange(36)[:, None]
        motion = np.where(last, start + 36 + rows * r, inner + 36)[None, :] + \
            np.arange(rows - 36)[:, None]
        return np.concatenate([defect, motion])

    def input_rows(self, k) -> np.ndarray:
        start = self._row_start()[np.asarray(k)] + 36 + self.step_path_rows
        return start[None, :] + np.arange(self.input_row_count)[:, None]

    def node_rows(self, j) -> np.ndarray:
        """(NODE_ROWS, len(j)) rows of node j (1..N)."""
        j = np.asarray(j)
        start = self._row_start()[j] + np.where(j < self.n, 36 + self.step_path_rows
                                                + self.input_row_count, 0)
        return start[None, :] + np.arange(NODE_ROWS)[:, None]

    def substep_gap_rows(self, j) -> np.ndarray:
        """(SUBSTEP_ROWS, len(j)) rows of the state after substep j inside its interval (j not
        a multiple of m): the last rows of its stage."""
        k, r = np.divmod(np.asarray(j), self.m)
        start = self._row_start()[k + 1] - self.substep_rows + SUBSTEP_ROWS * (r - 1)
        return start[None, :] + np.arange(SUBSTEP_ROWS)[:, None]

    def goal_row_indices(self) -> np.ndarray:
        return (self._row_start()[self.n] + NODE_ROWS + np.arange(self.goal_rows))[:, None]

    def fatrop_structure(self) -> dict:
        """FATROP's ``N``, ``nx``, ``nu``, ``ng`` for this layout."""
        rows = self.stage_rows()
        return {"N": self.n, "nx": [36] * (self.n + 1),
                "nu": [self.width - 36] * self.n + [0],
                "ng": [int(r) - 36 for r in rows[:-1]] + [int(rows[-1])]}


class PolishProblem:
    """The NLP above for one plan; ``solve()`` runs ``settings.solver`` (IPOPT by default).

    Every RK4 substep, node and interval's inputs is one CasADi function mapped over the
    grid (:mod:`ciplan.transcription.blocks`); what differs between instances (stance or swing,
    footholds, references) enters as their numeric parameters and row bounds.
    """

    def __init__(self, symbolic: SymbolicRobot, seed: Seed, schedule: Schedule, dt: float,
                 mu: float, terrain, goal: dict, settings: PolishSettings,
                 edge_cuts: dict[tuple[int, int], np.ndarray] | None = None):
        """``edge_cuts``: {(foot, state): cut slot} of the swing feet's chords held above an
        edge (:mod:`ciplan.polish.edges`; their rows follow the layout's)."""
        self.sym, self.seed, self.schedule, self.settings = symbolic, seed, schedule, settings
        robot = symbolic.robot
        n = len(schedule.stance)
        self.n, self.dt = n, dt
        m = settings.rk4_substeps
        self.substeps = m
        goal_rows, goal_lower, goal_upper = final_function(symbolic, seed, goal, settings)
        reactions = settings.stance_contact == "reactions"
        self.reactions = reactions
        layout = StageLayout(n, m, len(goal_lower), settings.friction_faces + 1, reactions)
        self.layout = layout
        steps, intervals, nodes = np.arange(n * m), np.arange(n), np.arange(1, n + 1)
        accel_weight = np.sqrt(settings.w_acceleration / (4 * m))
        cache = settings.compiled_cache or None
        contact = (contact_acceleration_derivatives(symbolic, settings.compiler, cache)
                   if reactions else None)
        step = Block(
            _with_residual(rk4_step_function(symbolic, dt / m, reactions), accel_weight),
            np.concatenate([layout.state(steps), layout.state(steps + 1),
                            layout.torque(steps // m), layout.substep_forces(steps),
                            layout.acceleration(steps)]),
            np.zeros((0, n * m)), layout.step_rows(steps),
            rk4_step_derivatives(symbolic, dt / m, accel_weight, inverse_dynamics_derivatives(
                symbolic, settings.compiler, cache), contact))
        self._step, self._accel_weight = step, accel_weight
        node_parameters, input_parameters = self._parameters(terrain)
        node = Block(node_function(symbolic, settings, terrain), layout.state(m * nodes),
                     node_parameters, layout.node_rows(nodes))
        # interval k's forces are judged in the contact frame at node k+1's feet (where the
        # verifier pairs them), so the block sees that node's configuration
        inputs = Block(input_function(symbolic, settings, mu, terrain,
                                      layout.forces_per_interval),
                       np.concatenate([layout.torque(intervals), layout.force(intervals),
                                       layout.state(m * (intervals + 1))[:18]]),
                       input_parameters, layout.input_rows(intervals))
        final = Block(goal_rows, layout.state([n * m]), np.zeros((0, 1)),
                      layout.goal_row_indices())
        blocks = [step, node, inputs, final]
        inside = steps[steps % m != 0]  # the states after a substep inside an interval
        substeps = Block(substep_function(symbolic, terrain), layout.state(inside),
                         np.zeros((0, len(inside))), layout.substep_gap_rows(inside))
        if len(inside):
            blocks.append(substeps)
        self._substeps = substeps
        first_row = int(layout.stage_rows().sum())
        if settings.w_stance_hold > 0:
            blocks.append(self._stance_hold_block(terrain))
        terrain_blocks = self._terrain_blocks(terrain, edge_cuts or {}, first_row)
        self.structured = StructuredNLP(blocks + terrain_blocks, layout.n_w)
        node_lower, node_upper, input_lower, input_upper = self._row_bounds()
        substep_lower, substep_upper = self._substep_bounds(inside)
        self.lbg, self.ubg = np.zeros(self.structured.n_g), np.zeros(self.structured.n_g)
        for block, lower, upper in ((node, node_lower, node_upper),
                                    (inputs, input_lower, input_upper),
                                    (substeps, substep_lower, substep_upper),
                                    (final, goal_lower[:, None], goal_upper[:, None])):
            self.lbg[block.rows], self.ubg[block.rows] = lower, upper
        for block in terrain_blocks:  # rows ≥ 0
            self.ubg[block.rows] = np.inf
        not_rows = np.zeros(len(self.lbg), bool)  # rows that constrain nothing by design
        if reactions:  # a swing foot's centre acceleration: not a row (its force is zero)
            centre_rows = step.rows[STEP_ROWS:].reshape(4, 4, 3, n * m)  # stage, foot, axis
            swinging = np.broadcast_to(~schedule.stance[steps // m].T[None, :, None, :],
                                       centre_rows.shape)
            not_rows[centre_rows[swinging]] = True
            self.lbg[not_rows], self.ubg[not_rows] = -np.inf, np.inf
        self.w = self.structured.w
        unbounded = np.isneginf(self.lbg) & np.isposinf(self.ubg)
        drop = settings.drop_unbounded_rows and settings.solver == "ipopt"
        if drop:
            not_rows = unbounded
        elif not_rows.any() and settings.solver != "ipopt":
            raise ValueError("stance_contact = 'reactions' needs the solver 'ipopt'")
        # the rows of g the solver sees
        self.solver_rows = np.flatnonzero(~not_rows)
        self.nlp = {"x": self.w, "f": self.structured.f,
                    "g": self.structured.g[self.solver_rows.tolist()]}
        self.lbw, self.ubw = self._bounds(robot)

    def _stance_hold_block(self, terrain) -> Block:
        """Cost terms, no rows: at every node k of a foot's stance phase but its first (f),
        its displacement along the terrain (the contact frame's tangents at its foothold)
        from node f (``w_stance_hold``)."""
        schedule, layout, m = self.schedule, self.layout, self.substeps
        pairs = [(first, k, foot) for first, end, foot in schedule.stances
                 for k in range(first + 1, end + 1)]
        firsts, nodes, feet = (np.array(column, dtype=int) for column in zip(*pairs))
        tangents = np.array([terrain_frame(terrain, *schedule.footholds[k, i, :2])[:2]
                             for k, i in zip(nodes, feet)]).reshape(-1, 6)
        return Block(stance_hold_function(self.sym, self.settings.w_stance_hold),
                     np.concatenate([layout.state(m * firsts)[:18],
                                     layout.state(m * nodes)[:18]]),
                     np.concatenate([np.eye(4)[feet], tangents], axis=1).T,
                     np.zeros((0, len(pairs)), int))

    def _terrain_blocks(self, terrain, edge_cuts: dict, first_row: int) -> list[Block]:
        """Rows off level ground, after the layout's (each ≥ 0): every swing foot's sphere
        above the terrain at every state, and the edge cuts of held chords
        (:mod:`ciplan.polish.edges`)."""
        from ciplan.polish.edges import (CUT_ROWS, cut_block_parameters, edge_cut_function,
                                         sphere_clearance_function, swing_sphere_instances)

        if terrain.is_level:
            return []
        layout, blocks = self.layout, []
        states, feet = swing_sphere_instances(self.schedule.stance, self.schedule.node_stance,
                                              self.substeps)
        sphere = sphere_clearance_function(self.sym, terrain, self.settings.swing_sphere_margin)
        if len(states):
            count = sphere.size1_out(0)
            blocks.append(Block(sphere, layout.state(states)[:18], np.eye(4)[feet].T,
                                first_row + np.arange(count * len(states)).reshape(-1, count).T))
            first_row += count * len(states)
        if edge_cuts:
            states = np.array([state for _, state in edge_cuts], dtype=int)
            blocks.append(Block(
                edge_cut_function(self.sym),
                np.concatenate([layout.state(states)[:18], layout.state(states + 1)[:18]]),
                cut_block_parameters(edge_cuts),
                first_row + np.arange(CUT_ROWS * len(states)).reshape(-1, CUT_ROWS).T))
        return blocks

    def _parameters(self, terrain) -> tuple[np.ndarray, np.ndarray]:
        """(NODE_PARAMETERS, N) of nodes 1..N and (INPUT_PARAMETERS, N) of the intervals."""
        seed, schedule, n = self.seed, self.schedule, self.n
        holds = np.nan_to_num(schedule.footholds[1:])  # (N, 4, 3), 0 off stance
        frames = np.tile(np.eye(3), (n, 4, 1, 1))
        for k, i in zip(*np.nonzero(schedule.node_stance[1:])):
            frames[k, i] = terrain_frame(terrain, holds[k, i, 0], holds[k, i, 1])
        node = np.concatenate([holds.reshape(n, 12), frames.reshape(n, 36), seed.com[1:],
                               seed.euler[1:], seed.q[1:, 6:], schedule.node_stance[1:]], axis=1)
        return node.T, seed.force.reshape(n, 12).T

    def _row_bounds(self) -> tuple[np.ndarray, ...]:
        """(rows, N) lower and upper bounds of nodes 1..N's rows and of the intervals' rows."""
        schedule, s, n = self.schedule, self.settings, self.n
        inf = np.inf
        foot, foot_hi = np.zeros((n, 4, FOOT_ROWS)), np.zeros((n, 4, FOOT_ROWS))
        swing = ~schedule.node_stance[1:]
        foot_hi[swing, 0] = inf  # a swing foot above the terrain
        for state, i in schedule.mid_swing_states(self.substeps):
            if state % self.substeps == 0:
                foot[state // self.substeps - 1, i, 0] = s.swing_clearance
        sliding = ~schedule.stance  # velocity free unless the node ends a stance interval
        foot[sliding, 1:4], foot_hi[sliding, 1:4] = -inf, inf
        if s.touchdown_at_rest:  # a touchdown node: tangential velocity zero, normal free
            touchdown = sliding & schedule.node_stance[1:]
            foot[touchdown, 1:3], foot_hi[touchdown, 1:3] = 0.0, 0.0
        foot[swing, 4:6], foot_hi[swing, 4:6] = -inf, inf
        stance = schedule.node_stance[1:]
        foot[stance, 4:6], foot_hi[stance, 4:6] = -s.foothold_tolerance, s.foothold_tolerance
        if self.reactions:
            # a touchdown node: the foot on its foothold (gap, offset) and at rest, normal
            # velocity too (a consistent initial condition, no impact); after it the
            # stance's reactions hold it, so its later nodes' rows would repeat the
            # touchdown's (redundant equalities break IPOPT's constraint qualification);
            # their gap stays a bound, ≥ 0: RK4 lets a held foot drift by micrometres (one
            # went 1.3 μm into the floor over a stance, c_backward_05m_2s, where the
            # verifier allows 1e-6 m)
            touchdown = sliding & stance
            foot[touchdown, 1:4], foot_hi[touchdown, 1:4] = 0.0, 0.0
            foot[~sliding], foot_hi[~sliding] = -inf, inf
            foot[~sliding, 0] = 0.0
        rows = s.friction_faces + 1  # friction polygon (≥ 0) and the normal force
        friction_hi = np.full((n, 4, rows), inf)
        liftoff = np.zeros((n, 4), bool)  # a stance interval followed by a swing interval
        liftoff[:-1] = schedule.stance[:-1] & ~schedule.stance[1:]
        weight = self.sym.robot.mass * 9.81
        friction_hi[liftoff, rows - 1] = s.liftoff_force_fraction * weight
        friction = np.zeros((n, 4, rows))
        friction[schedule.stance & ~liftoff, rows - 1] = s.stance_force_fraction * weight
        # the same bounds on every force of the interval (every RK4 stage's, reactions)
        stages = (self.layout.forces_per_interval, 1)
        return (foot.reshape(n, -1).T, foot_hi.reshape(n, -1).T,
                np.tile(friction.reshape(n, -1).T, stages),
                np.tile(friction_hi.reshape(n, -1).T, stages))

    def _substep_bounds(self, inside: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(SUBSTEP_ROWS, len(inside)) bounds of the feet's gaps at the states inside the
        intervals: a foot swinging on the interval above the terrain (at the swing's middle
        ``swing_clearance`` above it), a stance foot free (its gap is zero at the nodes)."""
        m = self.substeps
        swing = ~self.schedule.stance[inside // m]  # (len(inside), 4)
        lower = np.where(swing, 0.0, -np.inf)
        column = {int(j): c for c, j in enumerate(inside)}
        for state, i in self.schedule.mid_swing_states(m):
            if state in column:
                lower[column[state], i] = self.settings.swing_clearance
        return lower.T, np.full_like(lower.T, np.inf)

    def _bounds(self, robot):
        n, s, seed, m, layout = self.n, self.settings, self.seed, self.substeps, self.layout
        inf = np.inf
        lo, hi = np.full(layout.n_w, -inf), np.full(layout.n_w, inf)
        z_lo = np.full((n * m + 1, 36), -inf)
        z_hi = np.full((n * m + 1, 36), inf)
        z_lo[:, 6:18], z_hi[:, 6:18] = robot.position_lower, robot.position_upper
        speed = s.velocity_margin * robot.velocity_limit
        z_lo[:, 24:36], z_hi[:, 24:36] = -speed, speed
        start = np.concatenate([seed.q[0], seed.qd[0]])
        z_lo[0], z_hi[0] = start, start
        states = layout.state(np.arange(n * m + 1))
        lo[states], hi[states] = z_lo.T, z_hi.T
        effort = s.torque_margin * robot.effort_limit[:, None]
        torques = layout.torque(np.arange(n))
        lo[torques], hi[torques] = -effort, effort
        stages = layout.forces_per_interval
        forces = layout.force(np.arange(n)).reshape(stages, 4, 3, n).transpose(3, 0, 1, 2)
        swing = forces[np.broadcast_to(~self.schedule.stance[:, None], (n, stages, 4))]
        lo[swing], hi[swing] = 0.0, 0.0
        return lo, hi

    def initial_guess(self) -> np.ndarray:
        """The seed, its substep states interpolated linearly between the nodes."""
        seed, n, m = self.seed, self.n, self.substeps
        x = np.concatenate([seed.q, seed.qd], axis=1)
        fraction = (np.arange(n * m + 1) % m / m)[:, None]
        node = np.minimum(np.arange(n * m + 1) // m, n)
        states = (1 - fraction) * x[node] + fraction * x[np.minimum(node + 1, n)]
        return self.pack(states, seed.torque, seed.force,
                         np.repeat(np.tile(seed.qdd, 4), m, axis=0))

    def contact_inputs(self, solution: Solution) -> np.ndarray:
        """What the dynamics of this problem's ``stance_contact`` integrate a solution with
        (:func:`ciplan.polish.accuracy.integrate`): its forces, or the schedule's stance."""
        return self.schedule.stance.astype(float) if self.reactions else solution.force

    def guess_from(self, solution: Solution, dynamics) -> np.ndarray:
        """A start from another solution (of other substeps): its nodes and inputs, the
        substep states, stage accelerations (and with reactions the stage forces) of RK4
        from each node with this problem's substeps (``dynamics``:
        :func:`ciplan.polish.accuracy.forward_dynamics` of its ``stance_contact``)."""
        from ciplan.polish.accuracy import substep_states

        states, accelerations, forces = substep_states(
            dynamics, solution.q, solution.qd, solution.torque, self.contact_inputs(solution),
            self.dt, self.substeps)
        if self.reactions:
            return self.pack(states, solution.torque, forces.reshape(self.n, -1),
                             accelerations)
        return self.pack(states, solution.torque, solution.force, accelerations)

    def warm_start_from(self, solution: Solution, dynamics) -> tuple[np.ndarray, tuple]:
        """(start, multipliers) from another problem's solution (other substeps, same plan):
        the start of :meth:`guess_from` and the solution's multipliers carried over. The
        rows of the nodes, the inputs and the goal, and the defect that closes each interval
        at its next node, are the same rows in both problems, as are the inputs' bounds;
        the feet's gaps are moved to the nearest state in time, those of a swing's middle
        to this problem's middle of that swing; the states' bounds are interpolated in time;
        the multipliers of the RK4 rows inside an interval are those that make the
        Lagrangian stationary in its stage accelerations and inner states
        (:meth:`_inner_multipliers`). The terrain's rows (:mod:`ciplan.polish.edges`: swing
        spheres, edge cuts) start at zero multipliers."""
        source = StageLayout(self.n, solution.substeps, self.layout.goal_rows,
                             self.layout.friction_rows)
        target, n, m = self.layout, self.n, self.substeps
        rows_source, bounds_source = solution.multipliers
        rows, bounds = np.zeros(self.structured.n_g), np.zeros(target.n_w)
        nodes, intervals = np.arange(1, n + 1), np.arange(n)
        for table in ("node_rows", "input_rows"):
            index = nodes if table == "node_rows" else intervals
            rows[getattr(target, table)(index)] = rows_source[getattr(source, table)(index)]
        rows[target.goal_row_indices()] = rows_source[source.goal_row_indices()]
        gap_rows_source, gap_rows = _gap_rows(source), _gap_rows(target)
        gaps = moved_gap_multipliers(self.schedule, np.where(
            gap_rows_source >= 0, rows_source[gap_rows_source], 0.0), solution.substeps, m)
        rows[gap_rows[:, 1:]] = gaps[:, 1:]
        states_source, states = np.arange(n * source.m + 1), np.arange(n * m + 1)
        bounds[target.state(states)] = np.array([
            np.interp(states / m, states_source / source.m, row)
            for row in bounds_source[source.state(states_source)]])
        for variables in ("torque", "force"):
            bounds[getattr(target, variables)(intervals)] = bounds_source[
                getattr(source, variables)(intervals)]
        start = self.guess_from(solution, dynamics)
        closing = rows_source[source.step_rows(source.m * intervals + source.m - 1)[:36]]
        rows[target.step_rows(np.arange(n * m))] = self._inner_multipliers(
            start, closing, gaps, bounds[target.state(states)])
        return start, (rows, bounds)

    def _inner_multipliers(self, w: np.ndarray, closing: np.ndarray, gaps: np.ndarray,
                           state_bounds: np.ndarray) -> np.ndarray:
        """(108, N m) multipliers of every RK4 substep's rows (defect, equations of motion)
        at `w`, backward through each interval from the multipliers of its closing defect
        (36, N): a substep's equations of motion take those that make the Lagrangian
        stationary in its stage accelerations (their 72 × 72 block is block triangular with
        the mass matrices on its diagonal), the defect before it those that make it
        stationary in the state between them, with the multipliers of its feet's gaps
        (4, N m + 1) and of its bounds (36, N m + 1)."""
        step, n, m = self._step, self.n, self.substeps
        v, p = ca.SX.sym("v", 168), ca.SX.sym("p", 0)
        jacobian, _ = step.derivatives(v, p, ca.SX.sym("sigma"), ca.SX.sym("lam", 108))
        values = w[step.variables]  # (168, N m)
        jacobians = np.asarray(ca.densify(ca.Function("step_jacobian", [v], [jacobian]).map(
            n * m)(values))).reshape(108, n * m, 168)
        cost_gradient = 2 * self._accel_weight ** 2 * values[96:]
        states = np.arange(n * m + 1)
        inside = states[states % m != 0]
        inner = np.zeros((36, n * m + 1))  # the gaps' and bounds' gradient at inner states
        if len(inside):
            gap = self._substeps.function
            symbol = ca.MX if gap.is_a("MXFunction") else ca.SX
            x, q = symbol.sym("x", 36), symbol.sym("p", 0)
            gap_jacobian = ca.Function("gap_jacobian", [x], [ca.jacobian(gap(x, q)[0], x)])
            jac = np.asarray(ca.densify(gap_jacobian.map(len(inside))(
                w[self.layout.state(inside)]))).reshape(4, len(inside), 36)
            inner[:, inside] = np.einsum("rjc,rj->cj", jac, gaps[:, inside]) + \
                state_bounds[:, inside]
        multipliers = np.zeros((108, n * m))
        for k in range(n):
            defect = closing[:, k]
            for j in range(k * m + m - 1, k * m - 1, -1):
                jac = jacobians[:, j]
                motion = np.linalg.solve(jac[36:, 96:].T,
                                         -jac[:36, 96:].T @ defect - cost_gradient[:, j])
                multipliers[:, j] = np.concatenate([defect, motion])
                defect = -jac[:, :36].T @ multipliers[:, j] - inner[:, j]
        return multipliers

    def pack(self, states: np.ndarray, torque: np.ndarray, force: np.ndarray,
             accelerations: np.ndarray) -> np.ndarray:
        """The NLP's variables of the states after every substep (N m + 1, 36), the
        intervals' torques (N, 12) and forces (N, 4, 3: with reactions the same at every
        stage; or (N, 48 m), every stage's), the substeps' stage accelerations (N m, 72)."""
        n, m, layout = self.n, self.substeps, self.layout
        w = np.zeros(layout.n_w)
        w[layout.state(np.arange(n * m + 1))] = states.T
        w[layout.torque(np.arange(n))] = torque.T
        force = np.asarray(force).reshape(n, -1)
        if force.shape[1] == 12:
            force = np.tile(force, (1, layout.forces_per_interval))
        w[layout.force(np.arange(n))] = force.T
        w[layout.acceleration(np.arange(n * m))] = accelerations.T
        return w

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, ...]:
        """(q, q̇) at the nodes, torques and forces of the intervals from the NLP's variables
        (with reactions the forces' RK4-weighted mean over each interval, the interval's
        impulse over dt: inside every convex bound the stages' forces meet)."""
        n, m, layout = self.n, self.substeps, self.layout
        w = np.asarray(w).ravel()
        x = w[layout.state(m * np.arange(n + 1))].T
        forces = self.stage_forces(w)
        weights = np.tile(RK4_WEIGHTS, m) / (6 * m)
        return (x[:, :18], x[:, 18:], w[layout.torque(np.arange(n))].T,
                np.einsum("s,ksij->kij", weights, forces) if self.reactions else forces[:, 0])

    def stage_forces(self, w: np.ndarray) -> np.ndarray:
        """(N, forces_per_interval, 4, 3) every force variable of every interval."""
        n, layout = self.n, self.layout
        return np.asarray(w).ravel()[layout.force(np.arange(n))].T.reshape(n, -1, 4, 3)

    def solve(self, options: dict | None = None, initial: np.ndarray | None = None,
              multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> Solution:
        """Solve with ``settings.solver`` (see docs/polish.md for the choice); `options` are
        nlpsol options that replace the defaults, `initial` the start (default: the seed's,
        :meth:`initial_guess`), `multipliers` its multipliers (of g, of the bounds; IPOPT then
        starts warm from the primal-dual point, :meth:`warm_start_from`)."""
        import time

        s = self.settings
        start = time.perf_counter()
        warm = multipliers is not None and s.solver == "ipopt"
        opts = self._solver_options() | (WARM_START_OPTIONS if warm else {}) | (options or {})
        rows = self.solver_rows
        opts.update(self.structured.derivative_functions(
            s.solver, rows if s.solver == "ipopt" else None))
        nlp = ca.nlpsol("polish", s.solver, self.nlp, opts)
        built = time.perf_counter() - start
        start_point = self.initial_guess() if initial is None else initial
        duals = {"lam_g0": multipliers[0][rows], "lam_x0": multipliers[1]} if warm else {}
        lower, upper = self.lbg[rows], self.ubg[rows]
        result = nlp(x0=start_point, lbx=self.lbw, ubx=self.ubw, lbg=lower, ubg=upper, **duals)
        stats = nlp.stats()
        w = np.asarray(result["x"]).ravel()
        g = np.asarray(result["g"]).ravel()
        violation = float(np.max(np.maximum(0, np.maximum(lower - g, g - upper))))
        row_multipliers = np.zeros(len(self.lbg))  # a row the solver did not see: zero
        row_multipliers[rows] = np.asarray(result["lam_g"]).ravel()
        q, qd, torque, force = self.unpack(w)
        evaluations = {key[len("t_proc_"):]: value for key, value in stats.items()
                       if key.startswith("t_proc_nlp_")}
        return Solution(q, qd, torque, force, {
            "solver": s.solver, "return_status": stats.get("return_status"),
            "success": bool(stats.get("success")), "iterations": int(stats.get("iter_count", -1)),
            "cost": float(result["f"]), "constraint_violation": violation,
            "build_time": built, "solve_time": time.perf_counter() - start - built,
            "function_cpu_time": evaluations}, self.substeps,
            (row_multipliers, np.asarray(result["lam_x"]).ravel()),
            w[self.layout.state(np.arange(self.n * self.substeps + 1))].T,
            self.stage_forces(w) if self.reactions else None)

    def _solver_options(self) -> dict:
        s = self.settings
        if s.linear_solver_ordering not in MUMPS_ORDERING:
            raise ValueError(f"unknown linear_solver_ordering {s.linear_solver_ordering!r}: "
                             f"use one of {sorted(MUMPS_ORDERING)}")
        if s.barrier_strategy not in ("adaptive", "monotone"):
            raise ValueError(f"unknown barrier_strategy {s.barrier_strategy!r}: use "
                             "'adaptive' or 'monotone'")
        if s.solver == "ipopt":
            # MUMPS' pivot tolerance 1e-3 (IPOPT's default 1e-6): with the default, the
            # substeps' KKT systems were factored with wrong inertia (Hessian regularization
            # every iteration) and IPOPT crawled at steps of 1e-3 (docs/polish.md).
            return {"expand": s.expand, "ipopt.print_level": 0, "print_time": False,
                    "ipopt.max_iter": s.max_iterations, "ipopt.tol": s.tolerance,
                    "ipopt.hessian_approximation": s.hessian, "ipopt.sb": "yes",
                    "ipopt.mu_strategy": s.barrier_strategy,
                    "ipopt.mumps_pivtol": 1e-3, "ipopt.mumps_pivtolmax": 0.1,
                    "ipopt.mumps_pivot_order": MUMPS_ORDERING[s.linear_solver_ordering]}
        if s.solver == "fatrop":
            # the stage structure is the layout's (StageLayout), given, not detected
            return {"expand": s.expand, "print_time": False, "structure_detection": "manual",
                    **self.layout.fatrop_structure(),
                    "equality": (self.lbg == self.ubg).tolist(),
                    "fatrop": {"max_iter": s.max_iterations, "tol": s.tolerance,
                               "print_level": 0}}
        if s.solver == "sqpmethod":
            return {"expand": s.expand, "print_time": False, "max_iter": s.max_iterations,
                    "tol_pr": s.tolerance, "tol_du": s.tolerance, "print_header": False,
                    "qpsol": "qrqp", "qpsol_options": {"print_iter": False,
                                                       "print_header": False},
                    "convexify_strategy": "regularize"}
        raise ValueError(f"unknown polishing solver {s.solver!r}: use 'ipopt', 'fatrop' or "
                         "'sqpmethod'")


def moved_gap_multipliers(schedule: Schedule, gaps: np.ndarray, source_substeps: int,
                          substeps: int) -> np.ndarray:
    """(4, N m + 1) multipliers of the feet's gap rows at every state of a problem with
    `substeps` from those of one with `source_substeps` (4, N m' + 1; zero where a state has
    no gap row): each at the nearest state in time, except those of a swing's middle (its
    clearance rows, :meth:`Schedule.mid_swing_states`), whose sum is shared by the middle
    states of that swing in the new problem."""
    n = len(schedule.stance)
    moved = np.zeros((4, n * substeps + 1))
    in_middle = np.zeros(gaps.shape, bool)
    for first, end, foot in schedule.swings:
        before, after = ([state for state, f in schedule.mid_swing_states(m)
                          if f == foot and first * m <= state <= end * m]
                         for m in (source_substeps, substeps))
        in_middle[foot, before] = True
        moved[foot, after] += gaps[foot, before].sum() / len(after)
    for foot, state in zip(*np.nonzero(~in_middle & (gaps != 0))):
        moved[foot, int(np.rint(state * substeps / source_substeps))] += gaps[foot, state]
    return moved


def _gap_rows(layout: StageLayout) -> np.ndarray:
    """(4, N m + 1) the rows of the feet's gaps above the terrain at every state (node rows
    and the inner states' rows; −1 at the start, which has none)."""
    n, m = layout.n, layout.m
    rows = np.full((4, n * m + 1), -1)
    rows[:, m::m] = layout.node_rows(np.arange(1, n + 1))[::FOOT_ROWS]
    states = np.arange(n * m + 1)
    inside = states[states % m != 0]
    if len(inside):
        rows[:, inside] = layout.substep_gap_rows(inside)
    return rows


def _rk4_stages(x, accel, h):
    """(positions, velocities, next q, next q̇) of an RK4 step of length h from state x
    (36) with its four stage accelerations (72, stage after stage)."""
    q, qd = x[:18], x[18:]
    a = [accel[18 * s:18 * s + 18] for s in range(4)]
    velocities = [qd, qd + 0.5 * h * a[0], qd + 0.5 * h * a[1], qd + h * a[2]]
    positions = [q, q + 0.5 * h * velocities[0], q + 0.5 * h * velocities[1],
                 q + h * velocities[2]]
    next_q = q + h / 6 * sum(w * v for w, v in zip(RK4_WEIGHTS, velocities))
    next_qd = qd + h / 6 * sum(w * a_s for w, a_s in zip(RK4_WEIGHTS, a))
    return positions, velocities, next_q, next_qd


def rk4_step_function(symbolic: SymbolicRobot, h: float, reactions: bool = False
                      ) -> ca.Function:
    """Residuals of one RK4 step of length h: its defect (36), stage equations of motion (72)
    and, with `reactions`, the stages' sphere-centre accelerations (48, stage after stage).

    Inputs ``x, x_next`` (36), ``τ`` (12), ``f`` (12, foot after foot; with `reactions` 48,
    every stage's) and the four stage accelerations (72, stage after stage); zero residuals
    make ``x_next`` the explicit RK4 step of the forward dynamics from ``x`` (with
    `reactions`: of the dynamics with those feet held whose rows are kept, the other feet's
    forces zero).
    """
    stages = 4 if reactions else 1
    x0, x1 = ca.SX.sym("x0", 36), ca.SX.sym("x1", 36)
    tau, force = ca.SX.sym("tau", 12), ca.SX.sym("f", 12 * stages)
    accel = ca.SX.sym("a", 72)
    positions, velocities, next_q, next_qd = _rk4_stages(x0, accel, h)
    a = [accel[18 * s:18 * s + 18] for s in range(4)]
    forces = [ca.reshape(force[12 * s:12 * s + 12] if reactions else force, 3, 4)
              for s in range(4)]
    actuated = ca.vertcat(ca.SX.zeros(6), tau)
    eom = [symbolic.inverse_dynamics(qs, vs, a_s, f_s) - actuated
           for qs, vs, a_s, f_s in zip(positions, velocities, a, forces)]
    centres = [ca.vec(symbolic.centre_accelerations(qs, vs, a_s))
               for qs, vs, a_s in zip(positions, velocities, a)] if reactions else []
    return ca.Function("rk4_step", [x0, x1, tau, force, accel],
                       [ca.vertcat(x1 - ca.vertcat(next_q, next_qd), *eom, *centres)])


def _with_residual(step: ca.Function, accel_weight: float) -> ca.Function:
    """The RK4 step as a block ``(v, p) -> (residuals, weighted stage accelerations)``."""
    forces = step.size1_in(3)
    v, p = ca.SX.sym("v", 84 + forces + 72), ca.SX.sym("p", 0)
    rows = step(v[:36], v[36:72], v[72:84], v[84:84 + forces], v[84 + forces:])
    return ca.Function("rk4_step_block", [v, p], [rows, accel_weight * v[84 + forces:]])


def inverse_dynamics_derivatives(symbolic: SymbolicRobot, compiler: str = "",
                                 cache_directory=None) -> tuple[ca.Function, ca.Function]:
    """``id_jacobian(u) -> ∂ID/∂u`` and ``id_hessian(u, λ) -> ∇²_u(λᵀ ID)`` of the inverse
    dynamics in their arguments ``u = (q, q̇, q̈, f)`` (66); compiled by `compiler` and cached
    (:mod:`ciplan.polish.compiled`) unless it is "" or compiling fails."""
    u = ca.SX.sym("u", 66)
    dynamics = symbolic.inverse_dynamics(u[:18], u[18:36], u[36:54], ca.reshape(u[54:], 3, 4))
    return _derivative_pair(u, dynamics, ("id_jacobian", "id_hessian"),
                            f"polish_inverse_dynamics_{symbolic.robot.name}", compiler,
                            cache_directory)


def contact_acceleration_derivatives(symbolic: SymbolicRobot, compiler: str = "",
                                     cache_directory=None) -> tuple[ca.Function, ca.Function]:
    """``centre_jacobian(u) -> ∂c̈/∂u`` and ``centre_hessian(u, λ) -> ∇²_u(λᵀ c̈)`` of the
    sphere centres' accelerations ``c̈ = J_c q̈ + J̇_c q̇`` (12) in ``u = (q, q̇, q̈)`` (54);
    compiled and cached as :func:`inverse_dynamics_derivatives` (a library of its own, so
    that the inverse dynamics' library of the held contacts stays the same file)."""
    u = ca.SX.sym("u", 54)
    centres = ca.vec(symbolic.centre_accelerations(u[:18], u[18:36], u[36:54]))
    return _derivative_pair(u, centres, ("centre_jacobian", "centre_hessian"),
                            f"polish_centre_accelerations_{symbolic.robot.name}", compiler,
                            cache_directory)


def _derivative_pair(u: ca.SX, expression: ca.SX, names: tuple[str, str], library: str,
                     compiler: str, cache_directory) -> tuple[ca.Function, ca.Function]:
    """The Jacobian ``names[0](u)`` of ``expression`` and the Hessian ``names[1](u, λ)`` of
    ``λᵀ expression`` in ``u``, compiled into the cached ``library`` by ``compiler`` (none
    when it is "" or compiling fails: CasADi's interpreter)."""
    lam = ca.SX.sym("lam", expression.numel())
    functions = [ca.Function(names[0], [u], [ca.jacobian(expression, u)]),
                 ca.Function(names[1], [u, lam], [ca.hessian(ca.dot(lam, expression), u)[0]])]
    if compiler:
        from ciplan.polish.compiled import compiled_functions

        functions = compiled_functions(functions, library, compiler, cache_directory) or functions
    return functions[0], functions[1]


def rk4_step_derivatives(symbolic: SymbolicRobot, h: float, accel_weight: float,
                         inverse_dynamics: tuple[ca.Function, ca.Function] | None = None,
                         contact: tuple[ca.Function, ca.Function] | None = None):
    """The step block's Jacobian and Hessian by the chain rule through its four stages.

    The block's rows are linear in its variables ``v`` (168; with reactions 204) except for
    the four inverse dynamics calls, whose arguments ``u_s = (q_s, q̇_s, a_s, f_s)`` (66) are
    linear in ``v``: ``u_s = P_s v``. So ``∂c/∂v`` is the linear rows' constant matrix plus
    ``∂ID/∂u (u_s) P_s``, and the Hessian of ``λᵀc`` is ``Σ_s P_sᵀ ∇²_u(λ_sᵀ ID)(u_s) P_s``:
    the inverse dynamics are differentiated in their 66 arguments instead of the block's
    variables (measured: half the operations of differentiating the block as a whole,
    docs/polish.md). With `contact` (:func:`contact_acceleration_derivatives`: the step of
    ``stance_contact = "reactions"``) the stages' sphere-centre accelerations the same way,
    in their 54 arguments ``(q_s, q̇_s, a_s)``.
    """
    id_jacobian, id_hessian = inverse_dynamics or inverse_dynamics_derivatives(symbolic)
    stages = 4 if contact else 1

    def derivatives(v, p, sigma, lam):
        forces = 12 * stages
        accel = v[84 + forces:]
        positions, velocities, next_q, next_qd = _rk4_stages(v[:36], accel, h)
        a = [accel[18 * s:18 * s + 18] for s in range(4)]
        defect = v[36:72] - ca.vertcat(next_q, next_qd)
        actuated = ca.vertcat(ca.SX.zeros(6), v[72:84])
        jac_rows = [ca.evalf(ca.jacobian(defect, v))]
        hess = 2 * sigma * accel_weight ** 2 * ca.diag(ca.vertcat(ca.DM.zeros(84 + forces),
                                                                  ca.DM.ones(72)))
        centre_rows = []
        for s, (qs, vs, a_s) in enumerate(zip(positions, velocities, a)):
            force = v[84 + 12 * s:96 + 12 * s] if contact else v[84:96]
            u_s = ca.vertcat(qs, vs, a_s, force)
            p_s = ca.evalf(ca.jacobian(u_s, v))  # constant: u_s is linear in v
            jac_rows.append(id_jacobian(u_s) @ p_s - ca.evalf(ca.jacobian(actuated, v)))
            hess += p_s.T @ id_hessian(u_s, lam[36 + 18 * s:54 + 18 * s]) @ p_s
            if contact:
                centre_jacobian, centre_hessian = contact
                k_s = p_s[:54, :]  # (q_s, q̇_s, a_s)
                centre_rows.append(centre_jacobian(u_s[:54]) @ k_s)
                hess += k_s.T @ centre_hessian(u_s[:54], lam[STEP_ROWS + 12 * s:
                                                               STEP_ROWS + 12 * s + 12]) @ k_s
        return ca.vertcat(*jac_rows, *centre_rows), hess

    return derivatives


def final_function(symbolic: SymbolicRobot, seed: Seed, goal: dict, settings: PolishSettings):
    """The final node's block ``(x_N, ·) -> (goal rows, weighted velocity)`` and its bounds.

    The CoM ends in the goal's box and the yaw within its tolerance (the rows a goal sets).
    """
    x, p = ca.SX.sym("x", 36), ca.SX.sym("p", 0)
    rows, lower, upper = [], [], []
    if goal.get("x") is not None and goal.get("y") is not None:
        tol = float(goal.get("position_tolerance", 0.05))
        target = np.array([goal["x"], goal["y"]])
        rows.append(symbolic.com(x[:18])[:2])
        lower.append(target - tol)
        upper.append(target + tol)
    if goal.get("yaw") is not None:
        tol = float(goal.get("yaw_tolerance", 0.05))
        yaw = float(goal["yaw"])
        # the seed's final yaw is unwrapped; the goal is matched on the same branch
        yaw += 2 * np.pi * np.round((seed.euler[-1, 0] - yaw) / (2 * np.pi))
        rows.append(x[3])
        lower.append(np.array([yaw - tol]))
        upper.append(np.array([yaw + tol]))
    function = ca.Function("final_block", [x, p], [ca.vertcat(*rows) if rows else ca.SX(0, 1),
                                                   np.sqrt(settings.w_final_velocity) * x[18:]])
    return function, np.concatenate([np.zeros(0), *lower]), np.concatenate([np.zeros(0), *upper])


def node_function(symbolic: SymbolicRobot, settings: PolishSettings, terrain) -> ca.Function:
    """Contact rows and cost residuals of node k (1..N) on its state alone.

    Inputs ``v = x_k`` (36) and the parameters ``p`` (``NODE_PARAMETERS``). Rows, per foot:
    its gap above the terrain, its velocity in the contact frame (tangents, normal) and its
    offset from the foothold along the tangents (``FOOT_ROWS``); which bind (stance, swing)
    is set by their bounds.
    """
    symbol = ca.MX if terrain.needs_mx else ca.SX
    x, p = symbol.sym("v", 36), symbol.sym("p", NODE_PARAMETERS)
    holds, frames = ca.reshape(p[:12], 3, 4), p[12:48]
    com_ref, euler_ref, joints_ref, node_stance = p[48:51], p[51:54], p[54:66], p[66:70]
    feet = symbolic.feet(x[:18])
    feet_velocity = symbolic.feet_velocity(x[:18], x[18:])
    rows, offsets = [], []
    for i in range(4):
        frame = ca.reshape(frames[9 * i:9 * i + 9], 3, 3).T  # rows t1, t2, n
        offset = frame[:2, :] @ (feet[:, i] - holds[:, i])
        offsets.append(node_stance[i] * offset)
        rows += [terrain.gap(feet[:, i]), frame @ feet_velocity[:, i], offset]
    s = settings
    residual = ca.vertcat(
        np.sqrt(s.w_com) * (symbolic.com(x[:18]) - com_ref),
        np.sqrt(s.w_orientation) * (x[3:6] - euler_ref),
        np.sqrt(s.w_posture) * (x[6:18] - joints_ref),
        np.sqrt(s.w_velocity) * x[18:],
        np.sqrt(s.w_foothold) * ca.vertcat(*offsets))
    return ca.Function("node_block", [x, p], [ca.vertcat(*rows), residual])


def stance_hold_function(symbolic: SymbolicRobot, weight: float) -> ca.Function:
    """A foot's weighted displacement along the terrain from one node to another (2
    residuals, no rows).

    Inputs ``v = (q_j, q_k)`` (36) and ``p`` (10): the foot (one-hot, 4) and the rows
    t1, t2 of the contact frame at its foothold (6)."""
    v, p = ca.SX.sym("v", 36), ca.SX.sym("p", 10)
    tangents = ca.reshape(p[4:], 3, 2).T
    displacement = (symbolic.feet(v[18:]) - symbolic.feet(v[:18])) @ p[:4]
    return ca.Function("stance_hold_block", [v, p],
                       [ca.SX(0, 1), np.sqrt(weight) * tangents @ displacement])


def substep_function(symbolic: SymbolicRobot, terrain) -> ca.Function:
    """The feet's gaps above the terrain at a state inside an interval, ``v`` (36); no cost.

    Between the nodes a swing foot moves as the RK4 substeps integrate it (the plan's own
    motion), so its clearance is held there too, not only at the nodes."""
    symbol = ca.MX if terrain.needs_mx else ca.SX
    x, p = symbol.sym("v", 36), symbol.sym("p", 0)
    feet = symbolic.feet(x[:18])
    rows = ca.vertcat(*[terrain.gap(feet[:, i]) for i in range(4)])
    return ca.Function("substep_block", [x, p], [rows, symbol(0, 1)])


def input_function(symbolic: SymbolicRobot, settings: PolishSettings, mu: float,
                   terrain, stages: int = 1) -> ca.Function:
    """Friction rows and cost residuals of interval k's inputs.

    Inputs ``v = (τ_k, f_k, q_{k+1})`` (12 + 12 `stages` + 18: the interval's forces, one set
    held or one per RK4 stage) and the SRB plan's forces ``p`` (``INPUT_PARAMETERS``). Rows,
    per force and foot (``friction_rows``): the ``friction_faces`` faces
    of the regular polygon inscribed in the friction cone of ``friction_margin · mu``, each
    ``≥ 0``, and the normal force, all in the terrain's contact frame at the foot of node
    k+1 (the verifier's pairing of interval k's force with a foot). The frame is taken where
    the foot is, not at its foothold: within the foothold tolerance of a step's edge the
    frame turns (it is blended over ``FRAME_SMOOTHING`` at kinks), and a force inside the
    foothold's cone was measured 0.035 N outside the foot's. On level ground the frame is
    constant and the configuration drops out of the rows. With reactions every stage's
    forces are judged in that frame (the foot is held within the interval), and each
    stage's deviation from the SRB plan's force is weighted by 1/`stages` (the same cost per
    interval as one held force).
    """
    robot = symbolic.robot
    symbol = ca.MX if terrain.needs_mx else ca.SX
    v, p = symbol.sym("v", 30 + 12 * stages), symbol.sym("p", INPUT_PARAMETERS)
    tau, force, q_next, force_ref = v[:12], v[12:12 + 12 * stages], v[12 + 12 * stages:], p
    feet = symbolic.feet(q_next)
    frames = [terrain.frame(feet[0, i], feet[1, i]) for i in range(4)]  # rows t1, t2, n
    rows = []
    faces = settings.friction_faces
    radius = settings.friction_margin * mu * np.cos(np.pi / faces)  # per f_N
    angles = 2 * np.pi * (np.arange(faces) + 0.5) / faces  # corners on t1 and t2
    for stage in range(stages):
        forces = ca.reshape(force[12 * stage:12 * stage + 12], 3, 4)
        for i in range(4):
            local = frames[i] @ forces[:, i]
            rows += [radius * local[2] - np.cos(a) * local[0] - np.sin(a) * local[1]
                     for a in angles] + [local[2]]
    s = settings
    residual = ca.vertcat(np.sqrt(s.w_torque) * tau / robot.effort_limit,
                          np.sqrt(s.w_force / stages) * (force - ca.repmat(force_ref, stages, 1))
                          / (robot.mass * 9.81))
    return ca.Function("input_block", [v, p], [ca.vertcat(*rows), residual])


def terrain_frame(terrain, x: float, y: float) -> np.ndarray:
    """Rows t1, t2, n of the terrain's contact frame at (x, y) (NumPy, 3 × 3)."""
    frame = getattr(terrain, "frame", None)
    if frame is not None:
        return np.asarray(frame(np.asarray(x), np.asarray(y)), dtype=float).reshape(3, 3)
    n = np.asarray(terrain.normal(x, y), dtype=float).ravel()
    t1 = np.array([n[2], 0.0, -n[0]]) / np.hypot(n[2], n[0])
    return np.array([t1, np.cross(n, t1), n])
