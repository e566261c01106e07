"""The verifier's tolerances and its report: one result per strict check, with where."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ciplan.errors import InputError

if TYPE_CHECKING:
    from rich.table import Table


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of the strict checks (SI units). Every check passes when value ≤ tolerance.

    Attributes:
        dynamics_defect: max |x[k+1] − f_dt(x[k], u[k], dt_k)| over all state entries and
            intervals, with f_dt the plan's own integrator (forward Euler). Mixed units (m,
            rad, m/s, rad/s); 1e-6 is what a converged interior-point solve reaches easily
            (IPOPT's default constraint tolerance is 1e-8 on the scaled problem).
        loaded_force_fraction: a foot is *loaded* in interval k when its normal force exceeds
            this fraction of the robot's weight m·g (dimensionless); 1e-3, i.e. 0.1 % of m·g
            (0.5 N for ANYmal C): far above solver noise, far below any useful support force.
        contact_gap: a loaded foot's gap φ at the step end, m (1 mm).
        contact_slip_speed: a loaded foot's tangential speed at the step end, m/s (1 mm/s).
        friction_fraction: friction cone violation ‖(f_t1, f_t2)‖ − μ f_N allowed, as a
            fraction of m·g (dimensionless); 1e-6.
        penetration: largest allowed terrain penetration −φ at any sample and anywhere on a
            foot's path between samples, m (1e-6).
        foot_velocity_margin: allowed excess of |ṙ| per axis over the robot's
            max_foot_velocity (x, y) or max_foot_vertical_velocity (z), m/s (1e-6).
        kinematic_box: allowed excess of a foot outside its base-frame box, m (1e-6).
        force_limit_margin: allowed excess of f_N over the robot's max_normal_force, N (1e-6).
        unilateral_fraction: allowed pulling force −f_N as a fraction of m·g (1e-6).
        default_position_tolerance: goal x-y tolerance when the goal has no
            ``position_tolerance`` field, m (0.05).
        default_yaw_tolerance: goal yaw tolerance when the goal has no ``yaw_tolerance``
            field, rad (0.05).
        goal_margin: allowed excess over the goal's position (m) and yaw (rad) tolerance, as for
            every other bound (1e-6): a plan on the edge of its terminal box, within the
            solver's own tolerance, meets the goal.
        mode_integrality: max over modes of min(|z|, |1 − z|) (dimensionless); 1e-3.
        phase_duration: allowed shortfall of a swing or stance below the robot's shortest
            one, s (1e-6; durations are sums of interval lengths, exact to rounding).
        initial_state: max |x[0] − x_standing| over the state entries, mixed units (1e-6;
            the planner fixes the initial state, so it holds to rounding).
        horizon: allowed mismatch of the plan's time span and the goal's horizon, s (1e-6).
        path_samples: points per interval at which a foot's straight path between two
            samples (the plan's own interpolation) is checked against the terrain.
        rk4_substeps: RK4 substeps per interval for the (not strict) RK4 defect figure.
        joint_torque_ratio: largest static joint torque at the planned posture as a fraction
            of the URDF effort limit (1.0: the limit itself; the planner keeps
            ``refinement.joint_torque_margin`` of it, leaving the rest for what the static
            torques neglect). Judged where the plan's planner bounded the joint torques.
        leg_reach: largest distance of a foot-sphere centre, at the joint angles the
            torque check finds, from where the plan puts it, m (1e-6).
        shank_penetration: deepest point of a shank's collision solids below the terrain
            at the planned posture, m (1e-6, as the feet's ``penetration``; the planner
            keeps ``refinement.shank_clearance`` above it). Judged where the plan's planner
            kept the shanks clear.
    """

    dynamics_defect: float = 1e-6
    loaded_force_fraction: float = 1e-3
    contact_gap: float = 1e-3
    contact_slip_speed: float = 1e-3
    friction_fraction: float = 1e-6
    penetration: float = 1e-6
    foot_velocity_margin: float = 1e-6
    kinematic_box: float = 1e-6
    force_limit_margin: float = 1e-6
    unilateral_fraction: float = 1e-6
    default_position_tolerance: float = 0.05
    default_yaw_tolerance: float = 0.05
    mode_integrality: float = 1e-3
    goal_margin: float = 1e-6
    phase_duration: float = 1e-6
    initial_state: float = 1e-6
    horizon: float = 1e-6
    path_samples: int = 20
    rk4_substeps: int = 10
    joint_torque_ratio: float = 1.0
    leg_reach: float = 1e-6
    shank_penetration: float = 1e-6

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InputError(f"tolerance '{item.name}' must be a finite number ≥ 0, "
                                 f"got {value!r}")
        for name in ("rk4_substeps", "path_samples"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise InputError(f"tolerance '{name}' must be a positive integer, got {value!r}")


@dataclass
class CheckResult:
    """One strict check: its worst value, the tolerance it is held to, and where it occurs
    (foot, sample or interval index k and its time, e.g. "LF, k=17, t=0.68 s")."""

    name: str
    value: float
    tolerance: float
    unit: str
    passed: bool
    where: str


@dataclass
class VerificationReport:
    """All checks of one plan, its gait statistics and informative (not strict) figures."""

    passed: bool
    checks: list[CheckResult]
    gait: dict
    info: dict

    def failed(self) -> list[CheckResult]:
        return [check for check in self.checks if not check.passed]

    def to_dict(self) -> dict:
        """A JSON-ready dict (non-finite numbers become None)."""
        return jsonable({"passed": self.passed, "summary": self.summary_line(),
                         "checks": [asdict(check) for check in self.checks],
                         "gait": self.gait, "info": self.info})

    @classmethod
    def from_dict(cls, data: dict) -> VerificationReport:
        """The report again from :meth:`to_dict` (e.g. a plan's stored ``verification``)."""
        checks = [CheckResult(c["name"], math.nan if c["value"] is None else c["value"],
                              math.nan if c["tolerance"] is None else c["tolerance"],
                              c["unit"], c["passed"], c["where"]) for c in data["checks"]]
        return cls(passed=bool(data["passed"]), checks=checks, gait=data.get("gait", {}),
                   info=data.get("info", {}))

    def summary_line(self) -> str:
        failed = self.failed()
        if not failed:
            return f"PASS: all {len(self.checks)} checks passed"
        names = ", ".join(f"{check.name} ({check.where})" for check in failed)
        return f"FAIL: {len(failed)} of {len(self.checks)} checks failed: {names}"

    def table(self) -> Table:
        """The checks as a terminal table that fits 80 columns (units wrap, not places)."""
        from rich.table import Table

        table = Table(title="plan verification", box=None, pad_edge=False,
                      padding=(0, 1, 0, 0), header_style="bold underline")
        table.add_column("check", no_wrap=True)
        for column in ("worst", "tolerance"):
            table.add_column(column, justify="right", no_wrap=True)
        table.add_column("unit", max_width=10)
        table.add_column("result", no_wrap=True)
        table.add_column("where", min_width=12, overflow="fold")
        for check in self.checks:
            result = "[green]pass[/]" if check.passed else "[bold red]FAIL[/]"
            table.add_row(check.name, f"{check.value:.3g}", f"{check.tolerance:.3g}", check.unit,
                          result, check.where)
        return table


def jsonable(value: Any) -> Any:
    """``value`` with NumPy types as Python ones and non-finite floats as None."""
    if isinstance(value, dict):
        return {str(key): jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
