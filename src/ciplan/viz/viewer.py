"""An animated 3D view of a plan as one self-contained HTML page (Plotly animation frames).

The page embeds plotly.js inline, so it opens offline from a ``file://`` URL with no server
and no network. It shows the robot, the feet (filled marker: in contact), contact forces as
red lines (``force_scale`` m per N, 1 mm/N by default), footholds, the base path, the ground
or terrain, the goal box and yaw, and play/pause buttons with a time slider (Plotly's own
``updatemenus`` and ``sliders``).

The robot is drawn with its visual meshes from its URDF, posed by the plan's joints or, for
an SRB-only plan, by inverse kinematics of its feet (:mod:`ciplan.viz.robot_meshes`), one
Mesh3d trace whose vertices each frame replaces. When the meshes cannot be drawn (pinocchio
or example-robot-data not installed, a robot file without a URDF, ...) the robot is a box
oriented by the base Euler angles (its footprint is the rectangle of the robot's nominal hip
points, i.e. the nominal foot x, y at base level) with legs as lines from the hips at the
body corners to the feet, and the title's second line says why.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from ciplan._atomic import atomic_path
from ciplan.errors import InputError
from ciplan.robots import FOOT_NAMES
from ciplan.viz._common import (
    CONTACT_THRESHOLD,
    FOOT_COLORS,
    footholds,
    goal_of,
    ground_height,
    nominal_feet,
    rotation_matrices,
    terrain_of,
)
from ciplan.viz.robot_meshes import TRIANGLE_BUDGET, robot_animation

VIEWER_DIV_ID = "ciplan-viewer"

# Pausing interrupts the running Plotly.animate call, whose promise plotly.js then rejects
# with no reason; nothing handles it, so browsers log "Uncaught (in promise) undefined".
# Mark exactly those reason-less rejections as handled (any other error still shows).
_QUIET_INTERRUPTED_ANIMATION = (
    "window.addEventListener('unhandledrejection', function (event) {"
    " if (event.reason === undefined) { event.preventDefault(); } });"
)
_HTML_OPTIONS = dict(include_plotlyjs=True, div_id=VIEWER_DIV_ID, auto_play=False,
                     post_script=_QUIET_INTERRUPTED_ANIMATION,
                     config={"displaylogo": False, "responsive": True})
MAX_FRAMES = 200
BOX_AND_STICKS = "robot drawn as a box with stick legs"
"""How the note on the robot's drawing (``figure.layout.meta["robot_drawing"]``, also the
title's second line) starts when the meshes could not be drawn."""
BODY_HALF_HEIGHT = 0.06  # m; the SRB model has no body shape, this only draws a slab

# the 8 box corners as (±x, ±y, ±z) sign patterns and the 12 triangles of its faces
_CORNER_SIGNS = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 3, 7], [1, 7, 5]])
_EDGES = [0, 1, 3, 2, 0, 4, 5, 7, 6, 4, None, 1, 5, None, 3, 7, None, 2, 6]


def _body_geometry(plan):
    """Hip points (4, 3) and the box centre (3,) / half sizes (3,) in the base frame."""
    hips = nominal_feet(plan.robot).copy()
    hips[:, 2] = 0.0
    low, high = hips.min(axis=0), hips.max(axis=0)
    half = (high - low) / 2
    half[2] = BODY_HALF_HEIGHT
    return hips, (low + high) / 2, half


def _frame_indices(n_samples: int, max_frames: int) -> np.ndarray:
    if n_samples <= max_frames:
        return np.arange(n_samples)
    return np.unique(np.linspace(0, n_samples - 1, max_frames).round().astype(int))


def _polyline(points_list):
    """Segments [(a, b), ...] as x, y, z lists separated by None (one line trace)."""
    xs, ys, zs = [], [], []
    for a, b in points_list:
        xs += [a[0], b[0], None]
        ys += [a[1], b[1], None]
        zs += [a[2], b[2], None]
    return xs, ys, zs


def _robot_drawing(plan, frames_at: np.ndarray, triangle_budget: int):
    """(RobotAnimation or None, the title's note on how the robot is drawn)."""
    try:
        animation = robot_animation(plan, frames_at, triangle_budget)
    except InputError as error:
        return None, f"{BOX_AND_STICKS}: {error}"
    except Exception as error:  # a broken mesh file must not cost the page
        return None, (f"{BOX_AND_STICKS}: its meshes could not be drawn "
                      f"({type(error).__name__}: {error})")
    note = (f"robot meshes from its URDF ({len(animation.faces)} of "
            f"{animation.original_triangles} triangles), {animation.source}")
    if animation.ik_misses:
        note += f"; {animation.ik_misses} foot targets not reached, previous angles kept"
    return animation, note


def viewer_figure(plan, force_scale: float = 0.001, max_frames: int = MAX_FRAMES,
                  triangle_budget: int = TRIANGLE_BUDGET):
    """The animated Plotly figure (``plotly.graph_objects.Figure``) of a plan."""
    import plotly.graph_objects as go

    hips, centre, half = _body_geometry(plan)
    rotations = rotation_matrices(plan.base_euler_zyx)
    base = plan.base_position
    feet = plan.foot_position
    n = plan.n_intervals
    # forces and modes act on intervals; the last sample shows the last interval's values
    forces = np.concatenate([plan.foot_force, plan.foot_force[-1:]], axis=0)
    contact = np.concatenate([plan.contact, plan.contact[-1:]], axis=0)
    corners_body = centre + _CORNER_SIGNS * half  # (8, 3)
    frames_at = _frame_indices(len(plan.t), max_frames)
    animation, robot_note = _robot_drawing(plan, frames_at, triangle_budget)
    frame_of_sample = {int(k): frame for frame, k in enumerate(frames_at)}

    def force_trace(k: int):
        tips = feet[k] + force_scale * forces[k]
        xs, ys, zs = _polyline(zip(feet[k], tips))
        return go.Scatter3d(x=xs, y=ys, z=zs, mode="lines", line=dict(color="#d62728", width=6),
                            name=f"contact force ({force_scale * 1000:g} mm/N)",
                            hoverinfo="skip")

    def mesh_traces(k: int, first: bool) -> list:
        vertices = animation.vertices[frame_of_sample[k]]
        if first:  # faces and colours are sent once; each frame replaces the vertices
            robot = go.Mesh3d(
                x=vertices[:, 0], y=vertices[:, 1], z=vertices[:, 2],
                i=animation.faces[:, 0], j=animation.faces[:, 1], k=animation.faces[:, 2],
                facecolor=animation.face_colors, flatshading=True, name="robot",
                showlegend=True, hoverinfo="skip",
                lighting=dict(ambient=0.55, diffuse=0.7, specular=0.15, roughness=0.6))
        else:
            robot = go.Mesh3d(x=vertices[:, 0], y=vertices[:, 1], z=vertices[:, 2])
        on = contact[k] >= CONTACT_THRESHOLD
        foot_markers = go.Scatter3d(
            x=feet[k, :, 0], y=feet[k, :, 1], z=feet[k, :, 2], mode="markers", name="feet",
            text=list(FOOT_NAMES),
            marker=dict(size=[9 if c else 5 for c in on], color=list(FOOT_COLORS),
                        symbol=["circle" if c else "circle-open" for c in on]),
            hovertemplate="%{text} foot<br>x %{x:.3f} m<br>y %{y:.3f} m<br>z %{z:.3f} m"
                          "<extra></extra>")
        return [robot, foot_markers, force_trace(k)]

    def box_traces(k: int) -> list:
        rot = rotations[k]
        corners = base[k] + corners_body @ rot.T
        hips_world = base[k] + hips @ rot.T
        traces = [
            go.Mesh3d(x=corners[:, 0], y=corners[:, 1], z=corners[:, 2],
                      i=_FACES[:, 0], j=_FACES[:, 1], k=_FACES[:, 2], color="#8c9cb0",
                      opacity=0.55, flatshading=True, name="base", hoverinfo="skip"),
            go.Scatter3d(x=[None if e is None else corners[e, 0] for e in _EDGES],
                         y=[None if e is None else corners[e, 1] for e in _EDGES],
                         z=[None if e is None else corners[e, 2] for e in _EDGES],
                         mode="lines", line=dict(color="#2b3a4a", width=4), name="base",
                         showlegend=False, hoverinfo="skip"),
        ]
        for foot, name in enumerate(FOOT_NAMES):
            on = contact[k, foot] >= CONTACT_THRESHOLD
            traces.append(go.Scatter3d(
                x=[hips_world[foot, 0], feet[k, foot, 0]],
                y=[hips_world[foot, 1], feet[k, foot, 1]],
                z=[hips_world[foot, 2], feet[k, foot, 2]],
                mode="lines+markers", name=f"{name} leg",
                line=dict(color=FOOT_COLORS[foot], width=7),
                marker=dict(size=[3, 9 if on else 5], color=FOOT_COLORS[foot],
                            symbol=["circle", "circle" if on else "circle-open"]),
                hovertemplate=f"{name} foot<br>x %{{x:.3f}} m<br>y %{{y:.3f}} m"
                              f"<br>z %{{z:.3f}} m<extra></extra>"))
        traces.append(force_trace(k))
        return traces

    def dynamic_traces(k: int, first: bool = False) -> list:
        return box_traces(k) if animation is None else mesh_traces(k, first)

    static = []
    # ground patch
    everything = np.concatenate([base, feet.reshape(-1, 3)], axis=0)
    goal = goal_of(plan)
    xy_points = everything[:, :2]
    if goal is not None:
        xy_points = np.vstack([xy_points, [[goal["x"], goal["y"]]]])
    lo, hi = xy_points.min(axis=0) - 0.3, xy_points.max(axis=0) + 0.3
    # level ground: a coarse patch; terrain: every 2 cm (at most 250 samples a side), so
    # that step edges and gaps are drawn where they are
    terrain = terrain_of(plan)
    samples = [12, 12] if terrain.is_level else [
        int(np.clip((hi[i] - lo[i]) / 0.02, 12, 250)) for i in range(2)]
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], samples[0]),
                         np.linspace(lo[1], hi[1], samples[1]))
    gz = ground_height(plan, np.stack([gx, gy], axis=-1))
    static.append(go.Surface(x=gx, y=gy, z=gz, showscale=False, opacity=0.6,
                             colorscale=([[0, "#dcdcd2"], [1, "#dcdcd2"]] if terrain.is_level
                                         else [[0, "#9c9c8c"], [1, "#e8e8dc"]]), name="ground",
                             hoverinfo="skip", showlegend=False))
    static.append(go.Scatter3d(x=base[:, 0], y=base[:, 1], z=base[:, 2], mode="lines",
                               line=dict(color="black", width=3, dash="dot"),
                               name="base path", hoverinfo="skip"))
    for foot, (name, holds) in enumerate(zip(FOOT_NAMES, footholds(plan))):
        if len(holds):
            static.append(go.Scatter3d(
                x=holds[:, 0], y=holds[:, 1], z=holds[:, 2], mode="markers",
                marker=dict(size=4, color=FOOT_COLORS[foot], symbol="square", opacity=0.8),
                name=f"{name} footholds"))
    if goal is not None:
        tol = goal["position_tolerance"]
        gz0 = float(ground_height(plan, np.array([goal["x"], goal["y"]])))
        box_x = goal["x"] + tol * np.array([-1, 1, 1, -1, -1])
        box_y = goal["y"] + tol * np.array([-1, -1, 1, 1, -1])
        static.append(go.Scatter3d(x=box_x, y=box_y, z=np.full(5, gz0 + 0.002), mode="lines",
                                   line=dict(color="green", width=5),
                                   name=f"goal box (±{tol:g} m)"))
        z_goal = gz0 + float(np.median(base[:, 2] - ground_height(plan, base[:, :2])))
        gxs, gys, gzs = [goal["x"]], [goal["y"]], [z_goal]
        if goal["yaw"] is not None:
            length = 0.3
            gxs.append(goal["x"] + length * np.cos(goal["yaw"]))
            gys.append(goal["y"] + length * np.sin(goal["yaw"]))
            gzs.append(z_goal)
        static.append(go.Scatter3d(
            x=gxs, y=gys, z=gzs, mode="lines+markers", line=dict(color="green", width=8),
            marker=dict(size=[7] + [3] * (len(gxs) - 1), color="green", symbol="diamond"),
            name="goal" + ("" if goal["yaw"] is None else
                           f" (yaw {np.degrees(goal['yaw']):.0f}°)")))

    first = dynamic_traces(int(frames_at[0]), first=True)
    n_static = len(static)
    dynamic_ids = list(range(n_static, n_static + len(first)))
    figure = go.Figure(data=static + first)
    figure.frames = [go.Frame(data=dynamic_traces(int(k)), traces=dynamic_ids, name=f"f{k}")
                     for k in frames_at]

    # fixed axis ranges (a changing range would make the view jump while playing)
    pad = 0.15
    drawn_lo, drawn_hi = everything.min(axis=0), everything.max(axis=0) + [0, 0, BODY_HALF_HEIGHT]
    if animation is not None:
        drawn_lo = np.minimum(drawn_lo, animation.vertices.min(axis=(0, 1)))
        drawn_hi = np.maximum(drawn_hi, animation.vertices.max(axis=(0, 1)))
    span_lo = np.minimum(drawn_lo, np.r_[lo, gz.min()]) - pad
    span_hi = np.maximum(drawn_hi, np.r_[hi, gz.max()]) + pad
    extent = span_hi - span_lo
    ratio = extent / extent.max()
    step_ms = max(20, int(1000 * float(np.mean(np.diff(plan.t))) *
                          (len(plan.t) - 1) / max(len(frames_at) - 1, 1)))
    play = dict(label="▶ Play", method="animate",
                args=[None, {"frame": {"duration": step_ms, "redraw": True},
                             "fromcurrent": True, "transition": {"duration": 0},
                             "mode": "immediate"}])
    pause = dict(label="❚❚ Pause", method="animate",
                 args=[[None], {"frame": {"duration": 0, "redraw": False},
                                "mode": "immediate", "transition": {"duration": 0}}])
    slider_steps = [dict(method="animate", label=f"{plan.t[k]:.2f}",
                         args=[[f"f{k}"], {"frame": {"duration": 0, "redraw": True},
                                           "mode": "immediate", "transition": {"duration": 0}}])
                    for k in frames_at]
    status = getattr(plan, "status", "")
    robot_name = (plan.robot or {}).get("name", "robot")
    figure.update_layout(
        title=dict(text=f"{robot_name}: {n} intervals, {plan.t[-1] - plan.t[0]:.2f} s, "
                        f"status {status}<br><sup>{html.escape(robot_note, quote=False)}</sup>",
                   x=0.02),
        scene=dict(
            xaxis=dict(title=dict(text="x [m]"), range=[span_lo[0], span_hi[0]]),
            yaxis=dict(title=dict(text="y [m]"), range=[span_lo[1], span_hi[1]]),
            zaxis=dict(title=dict(text="z [m]"), range=[span_lo[2], span_hi[2]]),
            aspectmode="manual", aspectratio=dict(x=ratio[0], y=ratio[1], z=ratio[2]),
            camera=dict(eye=dict(x=-1.2, y=-1.6, z=0.9)),
        ),
        margin=dict(l=0, r=0, t=60, b=0), height=650,
        legend=dict(x=0.01, y=0.92, bgcolor="rgba(255,255,255,0.7)"),
        uirevision="keep",
        meta={"robot_drawing": robot_note},
        updatemenus=[dict(type="buttons", direction="left", showactive=False, x=0.02,
                          y=0.02, xanchor="left", yanchor="bottom", pad=dict(r=10, t=10),
                          buttons=[play, pause])],
        sliders=[dict(active=0, x=0.2, y=0.02, len=0.78, xanchor="left", yanchor="bottom",
                      currentvalue=dict(prefix="t = ", suffix=" s", visible=True,
                                        font=dict(size=14, color="#222")),
                      # one step per frame: per-step labels would overlap, the current
                      # value above the slider shows the time instead
                      font=dict(color="rgba(0,0,0,0)"), ticklen=3,
                      pad=dict(t=10, b=10), steps=slider_steps)],
    )
    return figure


def viewer_html_fragment(plan, **options) -> str:
    """The viewer as an HTML ``<div>`` with plotly.js inline (for embedding in a page)."""
    return viewer_figure(plan, **options).to_html(full_html=False, **_HTML_OPTIONS)


def write_viewer_html(plan, path: str | Path, **options) -> Path:
    """Write the self-contained animated 3D viewer page to ``path`` (atomically)."""
    return write_figure_html(viewer_figure(plan, **options), path)


def write_figure_html(figure, path: str | Path) -> Path:
    """Write a :func:`viewer_figure` as the self-contained viewer page (atomically)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        figure.write_html(tmp, full_html=True, **_HTML_OPTIONS)
    return path
