"""Matplotlib figures of a plan; :func:`write_figures` saves them all as PNG and SVG.

Every ``*_figure(plan)`` function returns a :class:`matplotlib.figure.Figure` attached to the
Agg canvas. No pyplot state is used, so this works headless and in threads; the caller owns
the figure. Feet are always LH, RH, LF, RF with the same colours (``FOOT_COLORS``).

Time conventions: states live on the samples ``t`` (N+1); inputs and contact modes act on
the intervals [t_k, t_k+1) and are drawn as steps over those intervals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, Polygon, Rectangle

from ciplan._atomic import atomic_path
from ciplan.robots import FOOT_NAMES
from ciplan.viz._common import (
    CONTACT_THRESHOLD,
    FOOT_COLORS,
    contact_runs,
    footholds,
    goal_of,
    ground_height,
    nominal_feet,
    normal_tangential,
)

FOOT_LINESTYLES = ("-", "--", "-.", ":")
"""Line styles per foot, so that feet moving together (a trot's diagonal pairs) stay visible."""

LOG_FLOOR = 1e-10
"""Complementarity products below this (including exact zeros) are drawn at this value."""


def _figure(width: float, height: float) -> Figure:
    figure = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _steps(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval values (N, ...) as a step line over t (N+1): x (2N,), y (2N, ...)."""
    x = np.repeat(t, 2)[1:-1]
    y = np.repeat(values, 2, axis=0)
    return x, y


def _shade_swing(axes, t: np.ndarray, contact_of_foot: np.ndarray) -> None:
    """Light grey bands where the foot is in swing (contact below threshold)."""
    swing = np.r_[0, (contact_of_foot < CONTACT_THRESHOLD).astype(int), 0]
    edges = np.flatnonzero(np.diff(swing))
    for a, b in zip(edges[::2], edges[1::2]):
        axes.axvspan(t[a], t[b], color="0.9", lw=0, zorder=0)


# --------------------------------------------------------------------------------------------
# gait diagram


def gait_figure(plan) -> Figure:
    """Contact state of each foot over time as horizontal bars (one row per foot)."""
    figure = _figure(8.0, 2.8)
    axes = figure.add_subplot()
    runs = contact_runs(plan.t, plan.contact)
    rows = list(range(len(FOOT_NAMES)))[::-1]  # LH on top
    for foot, row in enumerate(rows):
        axes.broken_barh(runs[foot], (row - 0.35, 0.7), facecolors=FOOT_COLORS[foot],
                         edgecolors="black", linewidth=0.5)
        # the relaxed mode value as a thin line, to show modes between 0 and 1
        x, z = _steps(plan.t, plan.contact[:, foot])
        axes.plot(x, row - 0.35 + 0.7 * np.clip(z, 0, 1), color="black", lw=0.6, alpha=0.5)
    axes.set_yticks(rows, FOOT_NAMES)
    axes.set_ylim(-0.6, len(FOOT_NAMES) - 0.4)
    axes.set_xlim(plan.t[0], plan.t[-1])
    axes.set_xlabel("time [s]")
    axes.set_ylabel("foot")
    axes.grid(axis="x", alpha=0.3)
    stance = plan.contact >= CONTACT_THRESHOLD
    duty = ", ".join(f"{name} {100 * stance[:, i].mean():.0f}%"
                     for i, name in enumerate(FOOT_NAMES))
    axes.set_title(f"Gait diagram: bars = stance (contact mode z ≥ {CONTACT_THRESHOLD:g}), "
                   f"line = z\nduty factor {duty}", fontsize=10)
    return figure


# --------------------------------------------------------------------------------------------
# complementarity feasibility (paper Fig. 4)


def _products(arrays, plan) -> tuple[np.ndarray, np.ndarray]:
    """(f_N·φ, f_N·‖v_T‖), each (N, 4), computed by the verifier."""
    from ciplan.verify import complementarity_products

    products = complementarity_products(arrays, plan.robot, plan.terrain)
    return (np.asarray(products["force_gap"], dtype=float),
            np.asarray(products["force_slip"], dtype=float))


def _discovery_arrays(plan) -> dict | None:
    """The discovery solution as plan-like arrays (missing names taken from the plan)."""
    if not plan.discovery:
        return None
    needed = ("foot_position", "foot_velocity", "foot_force")
    if not all(name in plan.discovery for name in needed):
        return None
    arrays = {name: getattr(plan, name) for name in
              ("t", "base_position", "base_euler_zyx", "base_linear_velocity",
               "base_angular_velocity", "foot_position", "foot_velocity", "foot_force",
               "foot_acceleration", "contact")}
    arrays.update({name: np.asarray(value, dtype=float) for name, value in plan.discovery.items()})
    return arrays


def complementarity_figure(plan, floor: float = LOG_FLOOR) -> Figure:
    """Per foot, f_N·φ and f_N·‖v_T‖ over time, log scale: discovery (top) and refined (bottom).

    Without discovery arrays in the plan only the refined row is drawn (and the title says so).
    Values ≤ ``floor`` (exact zeros included) are drawn at ``floor``.
    """
    discovery = _discovery_arrays(plan)
    rows = []
    if discovery is not None:
        rows.append(("discovery solution", _products(discovery, plan)))
    rows.append(("refined plan", _products(plan, plan)))
    figure = _figure(10.0, 3.0 * len(rows) + 0.6)
    grid = figure.subplots(len(rows), 2, sharex=True, sharey="col", squeeze=False)
    columns = (("f_N · φ", "N·m", "normal force × gap"),
               ("f_N · ‖v_T‖", "N·m/s", "normal force × tangential foot speed"))
    for r, (label, products) in enumerate(rows):
        for c, (symbol, unit, meaning) in enumerate(columns):
            axes = grid[r, c]
            values = np.abs(products[c])
            x, y = _steps(plan.t, np.maximum(values, floor))
            for foot, name in enumerate(FOOT_NAMES):
                axes.plot(x, y[:, foot], color=FOOT_COLORS[foot], lw=1.2, label=name,
                          ls=FOOT_LINESTYLES[foot])
            axes.set_yscale("log")
            axes.set_ylabel(f"{symbol} [{unit}]\n(values ≤ {floor:.0e} drawn at {floor:.0e})",
                            fontsize=8)
            worst = float(values.max(initial=0.0))
            header = f"{meaning}\n" if r == 0 else ""
            axes.set_title(f"{header}{label}: max {worst:.2e} {unit}", fontsize=9)
            axes.grid(True, which="major", alpha=0.3)
            if r == len(rows) - 1:
                axes.set_xlabel("time [s]")
    for c in range(2):  # one y range per column, so both rows compare at a glance
        top = max(float(np.abs(products[c]).max(initial=0.0)) for _, products in rows)
        grid[0, c].set_ylim(floor / 3, max(top * 3, floor * 30))
    handles, labels = grid[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8)
    title = ("Complementarity feasibility (0 = satisfied; force on [t_k, t_k+1) "
             "times the foot state at t_k+1)")
    if discovery is None:
        title += "\nplan has no discovery-stage arrays: refined plan only"
    figure.suptitle(title, fontsize=11)
    return figure


# --------------------------------------------------------------------------------------------
# contact forces


def forces_figure(plan) -> Figure:
    """Per foot, the normal force f_N and the friction-cone margin μ f_N − ‖f_T‖ over time."""
    mu = float((plan.robot or {}).get("mu", np.nan))
    normal, tangential = normal_tangential(plan, plan.foot_position[:-1], plan.foot_force)
    margin = mu * normal - np.linalg.norm(tangential, axis=-1)
    f_max = (plan.robot or {}).get("max_normal_force")
    figure = _figure(9.0, 7.5)
    grid = figure.subplots(4, 1, sharex=True)
    for foot, (axes, name) in enumerate(zip(grid, FOOT_NAMES)):
        _shade_swing(axes, plan.t, plan.contact[:, foot])
        x, fn = _steps(plan.t, normal[:, foot])
        _, m = _steps(plan.t, margin[:, foot])
        axes.plot(x, fn, color=FOOT_COLORS[foot], lw=1.6, label="f_N (normal force)")
        axes.plot(x, m, color="black", lw=1.0, ls="--",
                  label=f"μ f_N − ‖f_T‖∞ (friction margin, μ = {mu:g})")
        axes.axhline(0.0, color="0.4", lw=0.6)
        if f_max:
            axes.axhline(float(f_max), color="red", lw=0.8, ls=":", label="f_N limit")
        worst = float(margin[:, foot].min())
        axes.set_ylabel(f"{name} [N]")
        axes.set_title(f"{name}: max f_N {normal[:, foot].max():.0f} N, "
                       f"min friction margin {worst:.1f} N", fontsize=9, loc="left")
        axes.grid(True, alpha=0.3)
    grid[0].legend(loc="upper right", fontsize=7, ncols=3)
    grid[-1].set_xlabel("time [s]  (grey bands: swing)")
    figure.suptitle("Contact forces per foot (ground on foot) and friction-cone margin "
                    "(≥ 0 inside the cone)", fontsize=11)
    return figure


# --------------------------------------------------------------------------------------------
# base motion and foot heights


def base_figure(plan) -> Figure:
    """Base (CoM) position, linear velocity and yaw/pitch/roll over time."""
    figure = _figure(9.0, 7.0)
    grid = figure.subplots(3, 1, sharex=True)
    axis_colors = ("tab:red", "tab:green", "tab:blue")
    for i, name in enumerate("xyz"):
        grid[0].plot(plan.t, plan.base_position[:, i], color=axis_colors[i], label=name)
        grid[1].plot(plan.t, plan.base_linear_velocity[:, i], color=axis_colors[i],
                     label=f"v_{name}")
    speed = np.linalg.norm(plan.base_linear_velocity[:, :2], axis=1)
    grid[1].plot(plan.t, speed, color="black", lw=0.8, ls="--", label="horizontal speed")
    goal = goal_of(plan)
    if goal is not None:
        grid[0].plot([plan.t[-1]] * 2, [goal["x"], goal["y"]], "k*", ms=9,
                     label="goal x, y")
    for i, name in enumerate(("yaw", "pitch", "roll")):
        grid[2].plot(plan.t, np.degrees(plan.base_euler_zyx[:, i]), label=name,
                     color=("black", "tab:purple", "tab:olive")[i], lw=1.6 if i == 0 else 1.0)
    if goal is not None and goal["yaw"] is not None:
        grid[2].axhline(np.degrees(goal["yaw"]), color="black", ls=":", lw=0.8,
                        label="goal yaw")
    grid[0].set_ylabel("position [m]")
    grid[1].set_ylabel("velocity [m/s]")
    grid[2].set_ylabel("orientation [deg]")
    grid[2].set_xlabel("time [s]")
    grid[0].set_title("Base (CoM) position, world frame", fontsize=9, loc="left")
    grid[1].set_title("Base linear velocity, world frame", fontsize=9, loc="left")
    grid[2].set_title("Base orientation (ZYX Euler angles)", fontsize=9, loc="left")
    for axes in grid:
        axes.grid(True, alpha=0.3)
        axes.legend(loc="upper left", fontsize=7, ncols=4)
    figure.suptitle("Base motion", fontsize=11)
    return figure


def foot_heights_figure(plan) -> Figure:
    """Height of each foot above the ground over time, stance intervals marked."""
    figure = _figure(9.0, 3.6)
    axes = figure.add_subplot()
    heights = plan.foot_position[..., 2] - ground_height(plan, plan.foot_position[..., :2])
    for foot, name in enumerate(FOOT_NAMES):
        axes.plot(plan.t, heights[:, foot], color=FOOT_COLORS[foot], lw=1.4, label=name,
                  ls=FOOT_LINESTYLES[foot])
    runs = contact_runs(plan.t, plan.contact)
    low = min(float(heights.min()), 0.0)
    for foot in range(4):
        y = low - 0.006 * (foot + 1)
        for start, length in runs[foot]:
            axes.plot([start, start + length], [y, y], color=FOOT_COLORS[foot], lw=2.5,
                      solid_capstyle="butt")
    axes.axhline(0.0, color="0.3", lw=0.8)
    axes.set_xlabel("time [s]")
    axes.set_ylabel("foot height above ground φ [m]")
    axes.set_xlim(plan.t[0], plan.t[-1])
    axes.grid(True, alpha=0.3)
    axes.legend(loc="upper right", fontsize=8, ncols=4)
    axes.set_title("Foot heights (bars below zero: stance intervals per foot)", fontsize=10)
    return figure


# --------------------------------------------------------------------------------------------
# top-down view


def top_view_figure(plan) -> Figure:
    """Top-down view: base path, heading arrows, footholds, goal box and goal yaw arrow."""
    figure = _figure(8.0, 7.0)
    axes = figure.add_subplot()
    xy = plan.base_position[:, :2]
    yaw = plan.base_euler_zyx[:, 0]
    axes.plot(xy[:, 0], xy[:, 1], color="black", lw=1.5, label="base path (CoM)", zorder=3)
    stance = nominal_feet(plan.robot)
    span = float(np.ptp(stance[:, 0]) + np.ptp(stance[:, 1])) / 2 or 0.5
    arrow = 0.18 * span
    every = max(1, len(plan.t) // 8)
    picks = np.r_[np.arange(0, len(plan.t), every), len(plan.t) - 1]
    axes.quiver(xy[picks, 0], xy[picks, 1], np.cos(yaw[picks]), np.sin(yaw[picks]),
                angles="xy", scale_units="xy", scale=1 / arrow, width=0.003, color="0.35",
                label="heading", zorder=4)
    # body footprint (nominal stance rectangle) at start and end
    corners = stance[[2, 3, 1, 0], :2]  # LF, RF, RH, LH: a closed outline
    for k, style in ((0, ":"), (len(plan.t) - 1, "-")):
        c, s = np.cos(yaw[k]), np.sin(yaw[k])
        world = xy[k] + corners @ np.array([[c, s], [-s, c]])
        axes.add_patch(Polygon(world, closed=True, fill=False, ls=style, lw=0.8, ec="0.5"))
    for foot, (name, holds) in enumerate(zip(FOOT_NAMES, footholds(plan))):
        if len(holds):
            axes.scatter(holds[:, 0], holds[:, 1], s=36, color=FOOT_COLORS[foot],
                         edgecolors="black", linewidths=0.5, label=f"{name} footholds",
                         zorder=5)
    axes.plot(*xy[0], "o", color="black", ms=6, label="start", zorder=6)
    goal = goal_of(plan)
    if goal is not None:
        tol = goal["position_tolerance"]
        axes.add_patch(Rectangle((goal["x"] - tol, goal["y"] - tol), 2 * tol, 2 * tol,
                                 fill=True, fc=(0.1, 0.7, 0.1, 0.15), ec="green", lw=1.2,
                                 label=f"goal box (±{tol:g} m)", zorder=2))
        axes.plot(goal["x"], goal["y"], "+", color="green", ms=10, mew=2, zorder=6)
        if goal["yaw"] is not None:
            gy = goal["yaw"]
            tip = (goal["x"] + 2 * arrow * np.cos(gy), goal["y"] + 2 * arrow * np.sin(gy))
            axes.add_patch(FancyArrowPatch((goal["x"], goal["y"]), tip, arrowstyle="-|>",
                                           mutation_scale=15, color="green", lw=2, zorder=6,
                                           label=f"goal yaw {np.degrees(gy):.0f}°"
                                                 f" (±{np.degrees(goal['yaw_tolerance']):.0f}°)"))
    axes.set_aspect("equal", adjustable="datalim")
    axes.autoscale_view()
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="best", fontsize=7)
    axes.set_title("Top view: base path, heading, footholds and goal\n"
                   "(outlines: nominal stance at start, dotted, and end, solid)", fontsize=10)
    return figure


# --------------------------------------------------------------------------------------------

FIGURES = {
    "gait": gait_figure,
    "complementarity": complementarity_figure,
    "forces": forces_figure,
    "base": base_figure,
    "foot_heights": foot_heights_figure,
    "top_view": top_view_figure,
}
"""File stem → figure function, in the order the report shows them."""


def save_figure(figure: Figure, target: str | Path, dpi: int = 120) -> Path:
    """Save a figure atomically; the format follows the file extension."""
    target = Path(target)
    with atomic_path(target) as tmp:
        figure.savefig(tmp, format=target.suffix.lstrip(".") or "png", dpi=dpi)
    return target


def write_figures(plan, out_dir: str | Path,
                  formats: tuple[str, ...] = ("png", "svg")) -> list[Path]:
    """Write every figure of :data:`FIGURES` as ``<out_dir>/<name>.<format>``; returns the paths."""
    out_dir = Path(out_dir)
    drawn = {name: draw(plan) for name, draw in FIGURES.items()}  # all or nothing on errors
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, figure in drawn.items():
        for fmt in formats:
            written.append(save_figure(figure, out_dir / f"{name}.{fmt}"))
    return written
