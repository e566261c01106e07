"""Polishing on the full robot (ciplan.polish) and the full-robot verifier checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytestmark = pytest.mark.sim
pin = pytest.importorskip("pinocchio")
# ciplan.sim before MuJoCo: it picks MuJoCo's OpenGL backend (EGL when headless), which MuJoCo
# fixes when first imported; imported first here, at collection, MuJoCo took GLFW and the
# video test of the default suite skipped ("no OpenGL here").
pytest.importorskip("ciplan.sim")
pytest.importorskip("mujoco")

from ciplan.plan import load_plan
from ciplan.polish import polish_plan
from ciplan.polish.model import SymbolicRobot, full_robot
from ciplan.sim.controller import euler_zyx_matrix
from ciplan.sim.model import load_models
from ciplan.testing import standing_plan
from ciplan.verify import verify


def _euler_rate_map(e):
    yaw, pitch, _ = e
    return np.array([[0, -np.sin(yaw), np.cos(yaw) * np.cos(pitch)],
                     [0, np.cos(yaw), np.sin(yaw) * np.cos(pitch)],
                     [1, 0, -np.sin(pitch)]])


@pytest.mark.parametrize("robot", ["anymal_c", "go1"])
def test_symbolic_model_matches_pinocchio(robot):
    """Feet, CoM and inverse dynamics of the CasADi model against pinocchio's RNEA."""
    symbolic = SymbolicRobot(full_robot(robot))
    models = load_models(robot)
    model, data = models.pin_model, models.pin_model.createData()
    rng = np.random.default_rng(1)
    q = np.concatenate([rng.normal(size=3), 0.3 * rng.normal(size=3),
                        models.standing_q + 0.2 * rng.normal(size=12)])
    qd, qdd = rng.normal(size=18), rng.normal(size=18)
    forces = 50 * rng.normal(size=(3, 4))

    def pin_state(q, qd):
        rotation = euler_zyx_matrix(q[3:6])
        qp = pin.neutral(model)
        qp[:3], qp[3:7] = q[:3], pin.Quaternion(rotation).coeffs()
        qp[models.pin_q_index] = q[6:]
        v = np.zeros(model.nv)
        v[:3] = rotation.T @ qd[:3]
        v[3:6] = rotation.T @ _euler_rate_map(q[3:6]) @ qd[3:6]
        v[models.pin_v_index] = qd[6:]
        return qp, v

    # pinocchio's acceleration of the same motion: d/dt v(q(t), q̇(t)) along q̈
    h = 1e-6
    qp, v = pin_state(q, qd)
    _, v_plus = pin_state(q + h * qd, qd + h * qdd)
    _, v_minus = pin_state(q - h * qd, qd - h * qdd)
    a = (v_plus - v_minus) / (2 * h)
    tau = pin.rnea(model, data, qp, v, a)
    pin.framesForwardKinematics(model, data, qp)
    pin.computeJointJacobians(model, data, qp)
    feet = []
    for i, (frame, offset) in enumerate(zip(models.foot_frame_ids, models.foot_offsets)):
        placement = data.oMf[frame]
        arm = placement.rotation @ offset
        feet.append(placement.translation + arm - [0, 0, models.foot_radius])
        jac = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        tau -= (jac[:3] - pin.skew(arm) @ jac[3:]).T @ forces[:, i]
    np.testing.assert_allclose(np.array(symbolic.feet(q)), np.array(feet).T, atol=1e-12)
    np.testing.assert_allclose(np.array(symbolic.com(q)).ravel(),
                               pin.centerOfMass(model, data, qp), atol=1e-12)
    # generalized forces map by the transpose of v = B(q) q̇ (power is the same)
    rotation = euler_zyx_matrix(q[3:6])
    b = np.zeros((18, model.nv))
    b[:3, :3] = rotation
    b[3:6, 3:6] = (rotation.T @ _euler_rate_map(q[3:6])).T
    b[np.arange(6, 18), models.pin_v_index] = 1.0
    expected = b @ tau
    mine = np.array(symbolic.inverse_dynamics(q, qd, qdd, forces)).ravel()
    np.testing.assert_allclose(mine, expected, atol=1e-6 * np.abs(expected).max())


def test_rk4_step_derivatives_equal_casadi_ad():
    """The step block's chain-rule Jacobian and Hessian equal CasADi's AD of the block."""
    import casadi as ca

    from ciplan.polish.problem import _with_residual, rk4_step_derivatives, rk4_step_function

    symbolic = SymbolicRobot(full_robot("anymal_c"))
    h, weight = 0.01, 0.005
    block = _with_residual(rk4_step_function(symbolic, h), weight)
    v, p, sigma, lam = (ca.SX.sym(name, size) for name, size in
                        (("v", 168), ("p", 0), ("sigma", 1), ("lam", 108)))
    c, r = block(v, p)
    ad = ca.Function("ad", [v, sigma, lam], [
        ca.jacobian(c, v), ca.hessian(sigma * ca.sumsqr(r) + ca.dot(lam, c), v)[0]])
    chain = ca.Function("chain", [v, sigma, lam],
                        list(rk4_step_derivatives(symbolic, h, weight)(v, p, sigma, lam)))
    rng = np.random.default_rng(3)
    point = (0.3 * rng.normal(size=168), 0.7, rng.normal(size=108))
    for expected, mine in zip(ad(*point), chain(*point)):
        np.testing.assert_allclose(np.array(mine), np.array(expected),
                                   atol=1e-12 * float(ca.norm_inf(expected)))


def test_rk4_step_derivatives_with_reactions_equal_casadi_ad():
    """The same with ``stance_contact = "reactions"``: every stage's forces, and the sphere
    centres' accelerations as rows, through their own (compiled) derivatives."""
    import casadi as ca

    from ciplan.polish.problem import (_with_residual, contact_acceleration_derivatives,
                                       rk4_step_derivatives, rk4_step_function)

    symbolic = SymbolicRobot(full_robot("anymal_c"))
    h, weight = 0.01, 0.005
    block = _with_residual(rk4_step_function(symbolic, h, reactions=True), weight)
    v, p, sigma, lam = (ca.SX.sym(name, size) for name, size in
                        (("v", 204), ("p", 0), ("sigma", 1), ("lam", 156)))
    c, r = block(v, p)
    ad = ca.Function("ad", [v, sigma, lam], [
        ca.jacobian(c, v), ca.hessian(sigma * ca.sumsqr(r) + ca.dot(lam, c), v)[0]])
    chain = ca.Function("chain", [v, sigma, lam], list(rk4_step_derivatives(
        symbolic, h, weight, None, contact_acceleration_derivatives(symbolic, "cc"))(
        v, p, sigma, lam)))
    rng = np.random.default_rng(3)
    point = (0.3 * rng.normal(size=204), 0.7, rng.normal(size=156))
    for expected, mine in zip(ad(*point), chain(*point)):
        np.testing.assert_allclose(np.array(mine), np.array(expected),
                                   atol=1e-12 * float(ca.norm_inf(expected)))


def test_compiled_rk4_step_derivatives_equal_the_interpreted_ones():
    """The step block's derivatives with the compiled inverse dynamics equal those with
    CasADi's interpreter (compiling takes about a minute on a machine without the library in
    its cache; the polishes of this module then reuse it)."""
    import shutil

    import casadi as ca

    from ciplan.polish.problem import inverse_dynamics_derivatives, rk4_step_derivatives

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    symbolic = SymbolicRobot(full_robot("anymal_c"))
    compiled = inverse_dynamics_derivatives(symbolic, "cc")
    assert all(f.is_a("External") for f in compiled)
    v, p, sigma, lam = (ca.SX.sym(name, size) for name, size in
                        (("v", 168), ("p", 0), ("sigma", 1), ("lam", 108)))
    outputs = []
    for functions in (None, compiled):
        outputs.append(ca.Function("d", [v, sigma, lam], list(rk4_step_derivatives(
            symbolic, 0.01, 0.005, functions)(v, p, sigma, lam))))
    rng = np.random.default_rng(4)
    point = (0.3 * rng.normal(size=168), 0.7, rng.normal(size=108))
    for expected, mine in zip(outputs[0](*point), outputs[1](*point)):
        np.testing.assert_allclose(np.array(mine), np.array(expected),
                                   atol=1e-12 * float(ca.norm_inf(expected)))


@pytest.fixture(scope="module")
def polished_standing():
    return polish_plan(standing_plan("anymal_c", horizon=0.4, dt=0.04))


def test_polished_standing_plan_is_verified(polished_standing):
    plan = polished_standing
    assert plan.polished and plan.stages[-1]["success"], plan.stages[-1]
    # at rest, four RK4 substeps are well within the integration tolerance: one solve
    assert [entry["rk4_substeps"] for entry in plan.stages[-1]["solves"]] == [4]
    report = verify(plan)
    assert report.passed, report.summary_line()
    names = {check.name for check in report.checks}
    assert {"fk_feet", "rk4_dynamics_position", "rk4_dynamics_velocity", "joint_torque_limit",
            "joint_position_limit", "joint_velocity_limit"} <= names
    assert "dynamics" not in names  # the SRB dynamics do not apply to the full robot


STANDS_UP = ("with the stance forces as the feet's reactions (the default) the polish can move "
             "the base with the feet held, and the torque cost straightens the standing "
             "robot's legs: the base rises 6.3 mm in 0.4 s, joint speeds up to 0.19 rad/s, at "
             "rest at the end; without the torque cost it stays at rest, with w_com 1e4 it "
             "moves 0.09 mm (docs/polish.md)")


def _assert_at_rest(plan):
    # The start is the SRB plan's pose on the full robot (inverse kinematics), which is not
    # exactly the full robot's equilibrium: the polished plan may settle, by well under a
    # millimetre (measured: joint speeds up to 3.6e-3 rad/s, the base 0.15 mm).
    assert np.abs(plan.joint_velocity).max() < 5e-3
    assert np.abs(plan.base_linear_velocity).max() < 1e-3
    assert np.ptp(plan.base_position, axis=0).max() < 2e-4


@pytest.mark.xfail(strict=True, reason=STANDS_UP)
def test_polished_standing_plan_is_at_rest(polished_standing):
    _assert_at_rest(polished_standing)


def test_standing_plan_polished_with_held_forces_is_at_rest(polished_standing_held):
    _assert_at_rest(polished_standing_held)


def test_polished_joints_put_the_feet_on_the_planned_feet(polished_standing):
    """Forward kinematics (pinocchio, straight from the URDF) of the polished joints."""
    plan = polished_standing
    models = load_models("anymal_c")
    model, data = models.pin_model, models.pin_model.createData()
    index = [model.joints[model.getJointId(n)].idx_q for n in plan.joint_names]
    for k in range(plan.n_intervals + 1):
        q = pin.neutral(model)
        q[index] = plan.joint_position[k]
        com_in_base = pin.centerOfMass(model, data, q)
        rotation = euler_zyx_matrix(plan.base_euler_zyx[k])
        q[:3] = plan.base_position[k] - rotation @ com_in_base
        q[3:7] = pin.Quaternion(rotation).coeffs()
        pin.framesForwardKinematics(model, data, q)
        for i, frame in enumerate(models.foot_frame_ids):
            placement = data.oMf[frame]
            point = (placement.translation + placement.rotation @ models.foot_offsets[i]
                     - [0, 0, models.foot_radius])
            np.testing.assert_allclose(point, plan.foot_position[k, i], atol=1e-6)


def test_polished_torques_respect_the_urdf_limits(polished_standing):
    limits = load_models("anymal_c").effort_limit
    assert np.all(np.abs(polished_standing.joint_torque) <= limits + 1e-9)


def test_zeroed_torques_fail_the_verifier(polished_standing):
    broken = replace(polished_standing, joint_torque=np.zeros_like(polished_standing.joint_torque))
    report = verify(broken)
    assert not report.passed
    failed = {check.name for check in report.failed()}
    assert "rk4_dynamics_velocity" in failed


@pytest.fixture(scope="module")
def polished_standing_held():
    """The standing plan polished with its forces held over the intervals (the contact
    model before ``stance_contact = "reactions"``, the default)."""
    from ciplan.polish import PolishSettings

    return polish_plan(standing_plan("anymal_c", horizon=0.4, dt=0.04),
                       PolishSettings(stance_contact="held"))


def test_standing_plan_polished_with_reactions_is_verified_with_its_model(polished_standing):
    """``stance_contact = "reactions"`` (the default): recorded in the plan's polish
    settings, and the verifier re-integrates that model (its stance feet held, their
    reactions checked); the plan's forces are the reactions' RK4-weighted means. Zeroed
    torques fail it."""
    plan = polished_standing
    assert plan.stages[-1]["success"] and plan.stages[-1]["settings"]["stance_contact"] == \
        "reactions"
    report = verify(plan)
    assert report.passed, report.summary_line()
    assert report.info["full_robot"]["stance_contact"] == "reactions"
    checks = {check.name: check for check in report.checks}
    assert {"reaction_friction_cone", "reaction_pushing_force"} <= set(checks)
    assert checks["stance_foot_spread"].value < 1e-6
    # the plan's forces are the reactions' means over each interval (its impulse over dt):
    # with gravity they change the CoM's momentum by what the plan's CoM velocities say
    mass = full_robot(plan.robot).mass
    momentum = mass * np.diff(plan.base_linear_velocity, axis=0) / plan.dt[:, None]
    np.testing.assert_allclose(plan.foot_force.sum(axis=1) - [0.0, 0.0, mass * 9.81],
                               momentum, atol=0.05)
    broken = replace(plan, joint_torque=np.zeros_like(plan.joint_torque))
    assert "rk4_dynamics_velocity" in {check.name for check in verify(broken).failed()}
    # the reactions' tangential part (0.3 N on this plan) outside a friction cone of 1e-4
    slippery = replace(plan, robot=dict(plan.robot, mu=1e-4))
    assert "reaction_friction_cone" in {check.name for check in verify(slippery).failed()}


def test_plans_polished_before_the_contact_setting_verify_with_held_forces(
        polished_standing_held):
    """A polished plan without ``stance_contact`` in its settings (polished before it) is
    re-integrated with its forces held, as before."""
    plan = polished_standing_held
    stage = dict(plan.stages[-1])
    stage["settings"] = {key: value for key, value in stage["settings"].items()
                         if key != "stance_contact"}
    old = replace(plan, stages=list(plan.stages[:-1]) + [stage])
    report = verify(old)
    assert report.passed, report.summary_line()
    assert report.info["full_robot"]["stance_contact"] == "held"
    assert "reaction_friction_cone" not in {check.name for check in report.checks}


def test_rows_without_bounds_left_out_polish_the_same_motion(polished_standing):
    """``drop_unbounded_rows``: IPOPT does not see the rows without bounds (here the stance
    feet's gaps inside the intervals), and the standing plan polishes to the same motion;
    those rows' multipliers are zero."""
    from ciplan.polish import PolishSettings, polishing_problems

    settings = PolishSettings(drop_unbounded_rows=True)
    problems, _, _ = polishing_problems(standing_plan("anymal_c", horizon=0.4, dt=0.04),
                                        settings)
    problem = problems(settings.rk4_substeps, settings)
    left_out = np.setdiff1d(np.arange(len(problem.lbg)), problem.solver_rows)
    assert len(left_out) and np.all(np.isinf(problem.lbg[left_out]))
    solution = problem.solve()
    assert solution.stats["success"], solution.stats
    np.testing.assert_allclose(solution.q[:, 6:], polished_standing.joint_position, atol=1e-5)
    np.testing.assert_allclose(solution.torque, polished_standing.joint_torque, atol=1e-3)
    assert np.all(solution.multipliers[0][left_out] == 0)


def test_sliding_stance_feet_fail_the_verifier(polished_standing):
    """The standing plan's robot moved 6 mm forward over its second half, joints unchanged:
    every stance foot slides with it (the plan's feet moved too, so the forward kinematics
    agree), which ``stance_foot_spread`` judges from the joint angles."""
    plan = polished_standing
    checks = {check.name: check for check in verify(plan).checks}
    assert checks["stance_foot_spread"].passed, checks["stance_foot_spread"]
    slide = np.zeros((plan.n_intervals + 1, 3))
    slide[plan.n_intervals // 2:, 0] = 0.006
    sliding = replace(plan, base_position=plan.base_position + slide,
                      foot_position=plan.foot_position + slide[:, None, :])
    checks = {check.name: check for check in verify(sliding).checks}
    assert checks["fk_feet"].passed
    spread = checks["stance_foot_spread"]
    assert not spread.passed and spread.value >= 0.006 - 1e-4, spread


def test_polished_controller_keeps_its_commanded_support_torques_within_the_margin(
        polished_standing):
    """The wrench QP bounds the feed-forward torque the polished controller commands,
    ``τ_plan − Jᵀ(f − f_plan)``: here the plan's first knee torque is offset by −30 N·m
    (−45.6 N·m against the margin's 40: the plan polished, say, with a torque margin of
    0.5 of the effort limit, which the controller takes from the plan), so the QP has to
    move force off that foot (measured: the controller before commanded −45.6 N·m)."""
    from ciplan.sim.controller import PolishedPlanController
    from ciplan.sim.settings import SimSettings

    torque = polished_standing.joint_torque.copy()
    torque[:, 2] -= 30.0
    stages = [dict(stage) for stage in polished_standing.stages]
    stages[-1]["settings"] = dict(stages[-1]["settings"], torque_margin=0.5)
    plan = replace(polished_standing, joint_torque=torque, stages=stages)
    models = load_models("anymal_c")
    controller = PolishedPlanController(plan, models, SimSettings(), float(plan.robot["mu"]))
    node = 2
    t = float(plan.t[node] - plan.t[0])
    reference = controller.reference.at(t)
    base, _ = controller.base_reference(reference)
    joints = plan.joint_position[node]
    q = controller.kin.configuration(base, reference.rotation, joints)
    out = controller.compute(t, q, np.zeros(controller.kin.model.nv), np.ones(4, bool))
    assert out["stance"].all()
    excess = np.abs(out["tau_ff"]) - 0.5 * models.effort_limit
    assert excess.max() <= 1e-6, f"{excess.max():.3f} N·m over the margin"


def test_support_legs_take_references_on_the_measured_feet(polished_standing):
    """With ``stance_foothold_correction`` = 1, feet that stand 2 cm off their planned
    footholds (the whole robot shifted) give support-leg references that put the feet there
    from the reference base (first order: to a millimetre), once phased in."""
    from ciplan.sim.controller import STANCE_CORRECTION_RAMP, PolishedPlanController
    from ciplan.sim.settings import SimSettings

    plan = polished_standing
    models = load_models("anymal_c")
    controller = PolishedPlanController(
        plan, models, replace(SimSettings(), stance_foothold_correction=1.0),
        float(plan.robot["mu"]))
    kin, shift = controller.kin, np.array([0.02, -0.01, 0.0])
    for t in (0.1, 0.1 + STANCE_CORRECTION_RAMP):
        reference = controller.reference.at(t)
        base, _ = controller.base_reference(reference)
        joints = plan.joint_position[int(np.searchsorted(plan.t - plan.t[0], t))]
        q = kin.configuration(base + shift, reference.rotation, joints)
        out = controller.compute(t, q, np.zeros(kin.model.nv), np.ones(4, bool))
    kin.update(q, np.zeros(kin.model.nv))
    measured, _ = kin.feet()
    kin.update(kin.configuration(base, reference.rotation, out["q_ref"]), np.zeros(kin.model.nv))
    referenced, _ = kin.feet()
    assert np.abs(referenced - measured)[:, :2].max() < 1e-3
    assert np.abs(out["q_ref"] - joints).max() > 0.01  # the references did move


def test_swing_legs_take_references_at_the_planned_height(polished_standing):
    """A foot planned in swing (intervals 3-6 of the standing plan), the base 2 cm below its
    reference: at mid-swing the swing leg's reference puts the foot at the plan's height
    above the ground on the measured base (first order: to a millimetre) with
    ``swing_height_correction`` = 1, and 2 cm low without it (the plan's joint angles)."""
    from ciplan.sim.controller import PolishedPlanController
    from ciplan.sim.settings import SimSettings

    contact = polished_standing.contact.copy()
    contact[3:7, 1] = 0.0
    plan = replace(polished_standing, contact=contact)
    models = load_models("anymal_c")
    t = float(plan.t[5] - plan.t[0])  # the swing's middle
    heights = []
    for share in (0.0, 1.0):
        controller = PolishedPlanController(
            plan, models, replace(SimSettings(), swing_height_correction=share),
            float(plan.robot["mu"]))
        kin, reference = controller.kin, controller.reference.at(t)
        base, _ = controller.base_reference(reference)
        sunk = kin.configuration(base - [0.0, 0.0, 0.02], reference.rotation,
                                 plan.joint_position[5])
        out = controller.compute(t, sunk, np.zeros(kin.model.nv), np.array([1, 0, 1, 1], bool))
        assert not out["stance"][1]
        kin.update(kin.configuration(base - [0.0, 0.0, 0.02], reference.rotation, out["q_ref"]),
                   np.zeros(kin.model.nv))
        feet, _ = kin.feet()
        heights.append(feet[1, 2] - models.foot_radius - plan.foot_position[5, 1, 2])
        np.testing.assert_array_equal(out["q_ref"][[0, 1, 2, 6, 7, 8, 9, 10, 11]],
                                      plan.joint_position[5][[0, 1, 2, 6, 7, 8, 9, 10, 11]])
    assert abs(heights[0] + 0.02) < 1e-3
    assert abs(heights[1]) < 1e-3


def test_polished_plan_round_trips_and_old_plans_load(tmp_path, polished_standing):
    path = polished_standing.save(tmp_path / "polished.npz")
    loaded = load_plan(path)
    assert loaded.joint_names == polished_standing.joint_names
    np.testing.assert_array_equal(loaded.joint_torque, polished_standing.joint_torque)
    with np.load(path) as archive:  # NumPy alone reads it
        assert archive["joint_position"].shape == (loaded.n_intervals + 1, 12)
    srb = load_plan(standing_plan("anymal_c", horizon=0.4).save(tmp_path / "srb.npz"))
    assert not srb.polished and srb.joint_position is None


def test_version_1_plan_files_still_load(tmp_path):
    import json

    path = standing_plan("anymal_c", horizon=0.4).save(tmp_path / "srb.npz")
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    meta["format_version"] = 1
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(tmp_path / "v1.npz", **arrays)
    plan = load_plan(tmp_path / "v1.npz")
    assert not plan.polished and plan.n_intervals == 20


@pytest.fixture(scope="module")
def default_plans():
    """The default goal (1 m forward, 2 s): its SRB plan and that plan polished (in the
    default suite: about a minute of CPU for both)."""
    import ciplan

    srb = ciplan.plan((1.0, 0.0, 0.0), progress=False)
    return srb, polish_plan(srb)


def test_default_plan_polished_passes_the_full_robot_verifier(default_plans):
    """Every check of the verifier, the stance feet's spread among them."""
    _, polished = default_plans
    assert polished.stages[-1]["success"], polished.stages[-1]
    report = verify(polished)
    assert report.passed, report.summary_line()


def test_default_plan_polished_stance_feet_do_not_slide(default_plans):
    """The stance feet held by their reactions (``stance_contact``): within the verifier's
    2 mm over every stance (with forces held over the intervals they spread 20.7 mm here,
    docs/polish.md)."""
    _, polished = default_plans
    spread = next(c for c in verify(polished).checks if c.name == "stance_foot_spread")
    assert spread.passed, spread


def test_default_plan_polished_unloads_its_feet_before_lift_off(default_plans):
    """The normal force on a foot's last stance interval before a lift-off is at most
    ``liftoff_force_fraction`` of the weight (flat ground: the force's z component)."""
    from ciplan.polish import PolishSettings

    _, polished = default_plans
    stance = polished.contact > 0.5
    liftoff = stance[:-1] & ~stance[1:]
    assert liftoff.any()
    bound = PolishSettings().liftoff_force_fraction * full_robot(polished.robot).mass * 9.81
    forces = polished.foot_force[:-1][liftoff][:, 2]
    # 1e-4 N: IPOPT's default constraint violation tolerance (measured: 1e-6 N under the bound)
    assert np.all(forces <= bound + 1e-4), f"{forces.max():.1f} N against {bound:.1f} N"


@pytest.fixture(scope="module")
def default_tracking(default_plans):
    """MuJoCo tracking reports of the default goal's SRB plan and of its polished plan."""
    from ciplan.sim import simulate

    srb, polished = default_plans
    return simulate(srb), simulate(polished)


def test_default_plan_polished_is_tracked(default_tracking):
    """The polished default plan tracked in MuJoCo (every check of the simulation)."""
    _, polished_report = default_tracking
    assert polished_report.success, polished_report.failed_checks


def test_default_plan_polished_meets_the_tracking_targets(default_tracking):
    """No torque saturation, and at most half the SRB plan's CoM tracking error."""
    srb_report, polished_report = default_tracking
    assert polished_report.saturation_time == 0.0
    assert polished_report.max_position_error <= 0.5 * srb_report.max_position_error


@pytest.mark.slow
@pytest.mark.parametrize("robot, goal", [
    ("anymal_b", (1.0, 0.0, 0.0)),
    ("go1", (0.0, 0.0, 1.5708)),
    ("go1", (0.5, 0.0, 0.0)),
    ("hyq", (1.0, 0.0, 0.0))])
def test_other_robots_polished_plans_are_verified_and_tracked(robot, goal):
    """The other robots' 2 s goals of the benchmark suite, polished, verified and tracked."""
    import ciplan
    from ciplan.sim import simulate

    polished = polish_plan(ciplan.plan(goal, robot=robot, progress=False))
    failed = {check.name for check in verify(polished).failed()}
    assert not failed, failed  # the stance spread included (reactions, docs/polish.md)
    tracking = simulate(polished)
    assert tracking.success, tracking.failed_checks


def test_mid_swing_states_are_the_middle_of_the_swing_in_time():
    """A swing over intervals 2..6 (five) has its middle in interval 4: with four substeps
    the state after its second substep; with five, between two states, so both."""
    from ciplan.polish.problem import Schedule

    stance = np.ones((10, 4), bool)
    stance[2:7, 1] = False
    schedule = Schedule.from_plan(stance, np.zeros((11, 4, 3)))
    assert schedule.swings == [(2, 7, 1)]
    assert schedule.mid_swing_states(4) == [(18, 1)]
    assert schedule.mid_swing_states(5) == [(22, 1), (23, 1)]


def test_default_plan_polished_loads_its_stance_feet(default_plans):
    """Every stance interval but the last before a lift-off carries at least
    ``stance_force_fraction`` of the weight on each stance foot (flat ground: f_z)."""
    from ciplan.polish import PolishSettings

    _, polished = default_plans
    assert all(entry["stance_force_fraction"] > 0 for entry in polished.stages[-1]["solves"])
    stance = polished.contact > 0.5
    loaded = stance.copy()
    loaded[:-1] &= stance[1:]
    bound = PolishSettings().stance_force_fraction * full_robot(polished.robot).mass * 9.81
    forces = polished.foot_force[loaded][:, 2]
    assert np.all(forces >= bound - 1e-4), f"{forces.min():.1f} N against {bound:.1f} N"


def test_default_plan_polished_lands_its_feet_at_rest(default_plans):
    """At every touchdown node the foot's velocity along the ground is zero
    (``touchdown_at_rest``; flat ground: its x and y components), as at the end of every
    stance interval: the polished feet do not slide in, as MuJoCo's feet cannot."""
    _, polished = default_plans
    stance = polished.contact > 0.5
    touchdown = np.zeros_like(stance)
    touchdown[1:] = stance[1:] & ~stance[:-1]  # interval k starts a stance: node k lands
    assert touchdown.any()
    speeds = np.linalg.norm(polished.foot_velocity[:-1][touchdown][:, :2], axis=1)
    # 1e-4 m/s: IPOPT's constraint violation tolerance is 1e-4 (before: up to 1.3 m/s)
    assert speeds.max() <= 1e-4, f"{speeds.max():.2e} m/s"


def test_verifier_checks_swing_feet_between_the_nodes(default_plans):
    """The swing feet along the re-integrated dynamics pass; a clearance the plan was not
    polished for fails at the swings' middles."""
    from dataclasses import replace

    _, polished = default_plans
    names = {check.name: check for check in verify(polished).checks}
    assert "swing_path_penetration" in names and names["swing_path_penetration"].passed
    stages = [dict(stage) for stage in polished.stages]
    stages[-1]["settings"] = dict(stages[-1]["settings"], swing_clearance=0.2)
    failed_before = {name for name, check in names.items() if not check.passed}
    failed = {check.name for check in verify(replace(polished, stages=stages)).failed()}
    added = failed - failed_before
    assert added and added <= {"swing_clearance", "swing_clearance_between_nodes"}
