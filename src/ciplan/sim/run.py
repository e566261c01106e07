"""The simulation loop: place the robot at the plan's start, track the plan, measure."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ciplan.errors import InputError
from ciplan.robots import Robot
from ciplan.sim.controller import PolishedPlanController, WholeBodyController, matrix_euler_zyx
from ciplan.sim.model import FOOT_ORDER, load_models
from ciplan.sim.report import Check, TrackingReport
from ciplan.sim.settings import SimSettings
from ciplan.terrain import terrain_from_description


TIMELINE_KEYS = ("t", "com", "com_ref", "euler", "euler_ref", "stance", "planned_stance",
                 "in_contact", "forces", "forces_ref", "feet", "feet_ref", "q", "q_ref", "tau_ff", "torque")


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def plan_robot(plan, robot: str | Path | None = None) -> Robot:
    """The robot a plan is tracked on: the plan's own robot entry (so that a robot imported
    from a URDF is built from its files, whatever its name), or ``robot`` (a shipped name or
    a robot file), which must then have the plan's robot name; ANYmal C for a plan that
    names no robot. InputError otherwise."""
    from ciplan.sim.model import simulated_robot

    if robot is None:
        return simulated_robot(plan.robot or "anymal_c")
    chosen = simulated_robot(robot)
    planned = (plan.robot or {}).get("name", chosen.name)
    if planned != chosen.name:
        given = "" if str(robot) == chosen.name else f" ({robot})"
        raise InputError(f"simulation: the plan is for robot '{planned}', not "
                         f"'{chosen.name}'{given}")
    return chosen


def simulate(plan, robot: str | Path | None = None, video: str | Path | None = None,
             settings: SimSettings | None = None, record: bool = False) -> TrackingReport:
    """Track `plan` on the full robot in MuJoCo and report how it went.

    The robot starts at the plan's initial state on the plan's terrain with the plan's friction
    (``plan.robot['mu']``), the whole-body controller tracks the plan for its horizon plus
    ``settings.settle_time`` (holding the final state), and a video from a tracking camera
    is written to `video` (``.mp4`` or ``.gif``) when an OpenGL backend works. `robot`
    (a shipped name or robot file) defaults to the plan's robot (:func:`plan_robot`). With
    `record`, the report's ``timeline`` holds the control-rate time series (see
    :class:`TrackingReport`).
    """
    from ciplan.sim._gl import import_mujoco, rendering_problem
    from ciplan.sim.render import check_video_path

    if video is not None:  # before the simulation, not after it
        check_video_path(video)
    mujoco = import_mujoco()
    settings = settings or SimSettings()
    wall_start = time.perf_counter()
    robot = plan_robot(plan, robot)
    robot_params = plan.robot or robot.summary()
    mu = float(robot_params.get("mu", robot.mu))
    nominal_height = float(robot_params.get("nominal_base_height", robot.nominal_base_height))
    terrain = terrain_from_description(plan.terrain)
    path = plan.base_position[:, :2]
    models = load_models(robot, mu, settings.physics_dt, terrain,
                         (*path.min(axis=0), *path.max(axis=0)))
    model = models.mj_model
    data = mujoco.MjData(model)
    # a polished plan: its joints and torques as feed-forward; an SRB plan: IK and wrench QP
    controller = (PolishedPlanController if plan.polished else WholeBodyController)(
        plan, models, settings, mu)

    # --- initial state: the plan's base pose and velocity, joints from IK of its feet
    ref0 = controller.reference.at(0.0)
    joints, joint_velocity = controller.initial_joints(ref0)
    base, base_velocity = controller.base_reference(ref0)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, ref0.rotation.reshape(-1))
    data.qpos[:3], data.qpos[3:7] = base, quat
    data.qpos[models.mj_qpos_index] = joints
    data.qvel[:3] = base_velocity
    data.qvel[3:6] = ref0.rotation.T @ ref0.angular_velocity
    data.qvel[models.mj_dof_index] = joint_velocity
    mujoco.mj_forward(model, data)

    # --- rendering
    recorder, rendering = None, "not requested"
    if video is not None and rendering_problem():
        rendering = f"skipped: {rendering_problem()}; install the system GL libraries " \
                    "(see docs/simulation.md) or set MUJOCO_GL"
    elif video is not None:
        try:
            from ciplan.sim.render import VideoRecorder

            recorder = VideoRecorder(model, video, settings.video_width,
                                     settings.video_height, settings.video_fps)
            rendering = "ok"
        except Exception as error:  # no OpenGL backend: simulate anyway
            rendering = f"skipped: no OpenGL context ({type(error).__name__}: {error}); " \
                        "set MUJOCO_GL=egl or MUJOCO_GL=osmesa with the matching system GL"
            recorder = None

    duration = controller.reference.end + settings.settle_time
    n_steps = int(round(duration / settings.physics_dt))
    per_control = settings.physics_steps_per_control
    frame_every = max(1, int(round(1.0 / (settings.video_fps * settings.physics_dt))))
    limit = models.effort_limit
    foot_geoms = set(models.foot_geom_ids)
    foot_index = {g: i for i, g in enumerate(models.foot_geom_ids)}
    floor = models.floor_geom_id

    errors, yaw_errors = [], []
    min_height, max_tilt = np.inf, 0.0
    slip = np.zeros(4)
    anchors: list[np.ndarray | None] = [None] * 4
    non_foot: dict[str, float] = {}
    peak = np.zeros(12)
    saturated_steps = 0
    terminated = False
    out = None
    pin_q = np.zeros(models.pin_model.nq)
    pin_v = np.zeros(models.pin_model.nv)
    in_contact = np.zeros(4, dtype=bool)
    rot_buffer = np.zeros(9)
    timeline: dict[str, list] | None = {k: [] for k in TIMELINE_KEYS} if record else None
    step = 0
    for step in range(n_steps):
        t = step * settings.physics_dt
        if step % per_control == 0:
            mujoco.mju_quat2Mat(rot_buffer, data.qpos[3:7])
            rot = rot_buffer.reshape(3, 3)
            pin_q[:3] = data.qpos[:3]
            w, x, y, z = data.qpos[3:7]
            pin_q[3:7] = (x, y, z, w)
            pin_q[models.pin_q_index] = data.qpos[models.mj_qpos_index]
            pin_v[:3] = rot.T @ data.qvel[:3]
            pin_v[3:6] = data.qvel[3:6]
            pin_v[models.pin_v_index] = data.qvel[models.mj_dof_index]
            in_contact[:] = False
            for c in data.contact[:data.ncon]:
                pair = (c.geom1, c.geom2)
                if floor not in pair:
                    continue
                other = pair[1] if pair[0] == floor else pair[0]
                if other in foot_geoms:
                    in_contact[foot_index[other]] = True
                else:
                    body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY,
                                             model.geom_bodyid[other])
                    non_foot.setdefault(body, t)
            out = controller.compute(t, pin_q, pin_v, in_contact)

            # measurements at the control rate
            ref = out["reference"]
            com = data.subtree_com[models.base_body_id]
            euler = matrix_euler_zyx(rot)
            errors.append(np.linalg.norm(com - ref.com))
            yaw_errors.append(float(_wrap(euler[0] - ref.euler[0])))
            min_height = min(min_height, com[2] - float(terrain.height(com[0], com[1])))
            max_tilt = max(max_tilt, abs(euler[1]), abs(euler[2]))
            for i in range(4):
                xy = data.site_xpos[models.foot_site_ids[i]][:2].copy()
                if out["planned_stance"][i] and in_contact[i]:
                    if anchors[i] is None:
                        anchors[i] = xy
                    slip[i] = max(slip[i], float(np.linalg.norm(xy - anchors[i])))
                else:
                    anchors[i] = None
            if timeline is not None:
                values = (t, com.copy(), ref.com, euler, ref.euler, out["stance"],
                          out["planned_stance"], in_contact.copy(), out["forces"], ref.forces,
                          data.site_xpos[models.foot_site_ids], out["feet_target"],
                          data.qpos[models.mj_qpos_index], out["q_ref"], out["tau_ff"])
                for key, value in zip(TIMELINE_KEYS, values):
                    timeline[key].append(np.array(value, dtype=float))
            fallen = (min_height < settings.min_height_fraction * nominal_height
                      or max_tilt > settings.max_tilt)
            if fallen or non_foot:
                terminated = True
                break

        q_j = data.qpos[models.mj_qpos_index]
        dq_j = data.qvel[models.mj_dof_index]
        tau = out["tau_ff"] + out["kp"] * (out["q_ref"] - q_j) + out["kd"] * (out["dq_ref"] - dq_j)
        clipped = np.clip(tau, -limit, limit)
        if np.any(np.abs(tau) > limit):
            saturated_steps += 1
        peak = np.maximum(peak, np.abs(clipped))
        if timeline is not None and step % per_control == 0:
            timeline["torque"].append(clipped.copy())
        data.ctrl[models.mj_actuator_index] = clipped
        mujoco.mj_step(model, data)
        if recorder is not None and step % frame_every == 0:
            try:
                recorder.capture(data)
            except Exception as error:
                rendering = f"skipped: rendering failed ({type(error).__name__}: {error})"
                recorder = None

    video_path = None
    if recorder is not None:
        try:
            video_path = str(recorder.close())
        except Exception as error:
            rendering = f"skipped: could not write the video ({type(error).__name__}: {error})"

    simulated = (step + 1) * settings.physics_dt if not terminated else step * settings.physics_dt
    com = data.subtree_com[models.base_body_id].copy()
    final_yaw = float(matrix_euler_zyx(data.xmat[models.base_body_id].reshape(3, 3))[0])
    errors_a, yaw_a = np.array(errors), np.abs(np.array(yaw_errors))

    goal = plan.goal or None
    goal_position_error = goal_yaw_error = None
    checks = [
        Check("no fall: CoM height", min_height, settings.min_height_fraction * nominal_height,
              bool(min_height >= settings.min_height_fraction * nominal_height), "m",
              "minimum"),
        Check("no fall: roll/pitch", max_tilt, settings.max_tilt,
              bool(max_tilt <= settings.max_tilt), "rad", "maximum"),
        Check("only feet touch the ground", float(len(non_foot)), 0.0, not non_foot, "bodies",
              ", ".join(non_foot) if non_foot else ""),
        Check("CoM tracking error", float(errors_a.max()), settings.max_position_error,
              bool(errors_a.max() <= settings.max_position_error), "m", "maximum"),
        Check("yaw tracking error", float(yaw_a.max()), settings.max_yaw_error,
              bool(yaw_a.max() <= settings.max_yaw_error), "rad", "maximum"),
        Check("foot slip in stance", float(slip.max()), settings.max_foot_slip,
              bool(slip.max() <= settings.max_foot_slip), "m", "maximum"),
        Check("plan completed", simulated, duration, not terminated, "s"),
    ]
    if goal and goal.get("x") is not None and goal.get("y") is not None:
        goal_position_error = float(np.hypot(com[0] - goal["x"], com[1] - goal["y"]))
        bound = float(goal.get("position_tolerance", 0.0)) + settings.goal_position_slack
        checks.append(Check("goal position", goal_position_error, bound,
                            goal_position_error <= bound, "m", "final, xy"))
        if goal.get("yaw") is not None:
            goal_yaw_error = float(abs(_wrap(final_yaw - goal["yaw"])))
            bound = float(goal.get("yaw_tolerance", 0.0)) + settings.goal_yaw_slack
            checks.append(Check("goal yaw", goal_yaw_error, bound, goal_yaw_error <= bound,
                                "rad", "final"))

    return TrackingReport(
        robot=robot.name, checks=checks, simulated_time=simulated,
        plan_horizon=controller.reference.end, terminated_early=terminated,
        final_base_position=com, final_yaw=final_yaw, goal=goal,
        goal_position_error=goal_position_error, goal_yaw_error=goal_yaw_error,
        position_rmse=float(np.sqrt(np.mean(errors_a ** 2))),
        yaw_rmse=float(np.sqrt(np.mean(yaw_a ** 2))),
        max_position_error=float(errors_a.max()), max_yaw_error=float(yaw_a.max()),
        min_base_height=float(min_height), max_tilt=float(max_tilt), foot_slip=slip,
        non_foot_contacts=sorted(non_foot), joint_names=models.joint_names,
        peak_torque=peak, effort_limit=limit.copy(),
        saturation_time=saturated_steps * settings.physics_dt,
        wall_time=time.perf_counter() - wall_start, video=video_path, rendering=rendering,
        settings=settings.to_dict(),
        timeline=None if timeline is None else {k: np.array(v) for k, v in timeline.items()},
    )


__all__ = ["FOOT_ORDER", "simulate"]
