"""The result of a tracking simulation: named checks, metrics, a Rich table and JSON."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ciplan.sim.model import FOOT_ORDER


@dataclass
class Check:
    """One pass/fail criterion: measured value against its bound."""

    name: str
    value: float
    bound: float
    passed: bool
    unit: str = ""
    detail: str = ""

    def to_dict(self) -> dict:
        return {"name": self.name, "value": _num(self.value), "bound": _num(self.bound),
                "passed": bool(self.passed), "unit": self.unit, "detail": self.detail}


def _num(value):
    if value is None:
        return None
    value = float(value)
    return value if np.isfinite(value) else None


@dataclass
class TrackingReport:
    """What happened when the plan was tracked on the full robot in MuJoCo.

    ``success`` is true when every check passed (see ``checks``): no fall (CoM height and
    roll/pitch within bounds), only the feet touched the ground, the CoM and yaw stayed
    near the plan, stance feet did not slip, and the final base pose met the goal.
    """

    robot: str
    checks: list[Check]
    simulated_time: float
    plan_horizon: float
    terminated_early: bool
    final_base_position: np.ndarray
    final_yaw: float
    goal: dict | None
    goal_position_error: float | None
    goal_yaw_error: float | None
    position_rmse: float
    yaw_rmse: float
    max_position_error: float
    max_yaw_error: float
    min_base_height: float
    max_tilt: float
    foot_slip: np.ndarray
    non_foot_contacts: list[str]
    joint_names: list[str]
    peak_torque: np.ndarray
    effort_limit: np.ndarray
    saturation_time: float
    wall_time: float
    video: str | None = None
    rendering: str = "not requested"
    settings: dict = field(default_factory=dict)
    timeline: dict | None = None
    """With ``simulate(..., record=True)``: arrays at the control rate, first axis time:
    ``t``; ``com``/``com_ref`` (measured / planned CoM); ``euler``/``euler_ref`` (yaw, pitch,
    roll); ``stance`` (feet carrying force), ``planned_stance``, ``in_contact`` (touching);
    ``forces``/``forces_ref`` (QP / plan ground forces, (4, 3)); ``feet``/``feet_ref``
    (measured foot-sphere centres / the controller's targets, (4, 3)); ``q``/``q_ref``
    (joint angles / their references, leg order); ``tau_ff`` and ``torque``
    (applied, clipped, at the tick's first physics step), N m, leg order."""

    @property
    def success(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed_checks(self) -> list[str]:
        return [c.name for c in self.checks if not c.passed]

    @property
    def peak_torque_ratio(self) -> float:
        return float(np.max(self.peak_torque / self.effort_limit))

    def to_dict(self) -> dict:
        return {
            "success": self.success,
            "failed_checks": self.failed_checks,
            "robot": self.robot,
            "checks": [c.to_dict() for c in self.checks],
            "simulated_time_s": _num(self.simulated_time),
            "plan_horizon_s": _num(self.plan_horizon),
            "terminated_early": self.terminated_early,
            "final_base_position_m": [_num(v) for v in self.final_base_position],
            "final_yaw_rad": _num(self.final_yaw),
            "goal": self.goal,
            "goal_position_error_m": _num(self.goal_position_error),
            "goal_yaw_error_rad": _num(self.goal_yaw_error),
            "base_position_rmse_m": _num(self.position_rmse),
            "yaw_rmse_rad": _num(self.yaw_rmse),
            "max_base_position_error_m": _num(self.max_position_error),
            "max_yaw_error_rad": _num(self.max_yaw_error),
            "min_base_height_m": _num(self.min_base_height),
            "max_tilt_rad": _num(self.max_tilt),
            "foot_slip_m": {f: _num(v) for f, v in zip(FOOT_ORDER, self.foot_slip)},
            "non_foot_contacts": self.non_foot_contacts,
            "peak_torque_Nm": {n: _num(v) for n, v in zip(self.joint_names, self.peak_torque)},
            "effort_limit_Nm": {n: _num(v) for n, v in zip(self.joint_names, self.effort_limit)},
            "peak_torque_ratio": _num(self.peak_torque_ratio),
            "saturation_time_s": _num(self.saturation_time),
            "wall_time_s": _num(self.wall_time),
            "video": self.video,
            "rendering": self.rendering,
            "settings": self.settings,
        }

    def table(self):
        """A Rich table of the checks and the main metrics."""
        from rich.table import Table

        verdict = "[bold green]success[/]" if self.success else "[bold red]FAILED[/]"
        table = Table(title=f"tracking in MuJoCo ({self.robot}): {verdict}")
        for column in ("check", "value", "bound", "result"):
            table.add_column(column)
        for c in self.checks:
            table.add_row(c.name + (f" ({c.detail})" if c.detail else ""),
                          f"{c.value:.4g} {c.unit}", f"{c.bound:.4g} {c.unit}",
                          "[green]ok[/]" if c.passed else "[red]fail[/]")
        table.add_section()
        fb = self.final_base_position
        rows = [
            ("simulated", f"{self.simulated_time:.2f} s of {self.plan_horizon:.2f} s plan"
             + (" (stopped early)" if self.terminated_early else "")),
            ("final base (CoM) x, y, z / yaw",
             f"{fb[0]:.3f}, {fb[1]:.3f}, {fb[2]:.3f} m / {self.final_yaw:.3f} rad"),
        ]
        if self.goal:
            yaw = self.goal.get("yaw")
            rows.append(("goal x, y / yaw",
                         f"{self.goal.get('x', 0):.3f}, {self.goal.get('y', 0):.3f} m / "
                         + ("free" if yaw is None else f"{yaw:.3f} rad")))
        rows += [
            ("base position RMSE / yaw RMSE",
             f"{self.position_rmse:.4f} m / {self.yaw_rmse:.4f} rad"),
            ("foot slip LH RH LF RF", " ".join(f"{v * 1000:.1f}" for v in self.foot_slip)
             + " mm"),
            ("peak torque / limit",
             f"{np.max(self.peak_torque):.1f} / {np.min(self.effort_limit):.0f} N·m "
             f"({100 * self.peak_torque_ratio:.0f} %)"),
            ("time in torque saturation", f"{self.saturation_time:.3f} s"),
            ("video", (self.video + ("" if self.rendering == "ok" else f" ({self.rendering})"))
             if self.video else f"none ({self.rendering})"),
            ("wall time", f"{self.wall_time:.1f} s"),
        ]
        for name, value in rows:
            table.add_row(name, value, "", "")
        return table
