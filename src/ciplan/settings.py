"""Typed, frozen, documented settings of the planner (SI units), loadable from TOML.

A config file has up to four tables, each optional, each field optional: the settings both
stages share, then those of each stage::

    [costs]                # cost weights of both stages
    w_terminal = 1000.0
    [discovery]            # stage MD
    knot_interval = 0.08
    [refinement]           # stage MR
    dt = 0.04
    [solver]               # IPOPT, for every solve
    max_iterations = 3000

Unknown keys, wrong types and NaN/infinite numbers are rejected with the field's name; a key
that moved to another table is rejected with its new place (``MOVED_KEYS``).

Descriptions give a setting's meaning and unit; why a default is what it is (the
measurements behind it) is written in a comment beside the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ciplan._toml import read_toml_file
from ciplan.errors import InputError, short_repr, validation_message

_STRICT = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class CostSettings(BaseModel):
    """The costs both stages share: the weights of regularization L_reg (9) and terminal cost
    L_f (8), and the nominal swing height."""

    model_config = _STRICT
    w_base_xy: float = Field(50.0, ge=0, description="weight on base x-y error to the linear reference, 1/(m² s)")
    w_base_height: float = Field(50.0, ge=0, description="weight on CoM height error to nominal, 1/(m² s)")
    w_yaw: float = Field(20.0, ge=0, description="weight on yaw error to the linear reference, 1/(rad² s)")
    w_roll_pitch: float = Field(10.0, ge=0, description="weight on roll and pitch, 1/(rad² s)")
    w_base_velocity: float = Field(1.0, ge=0, description="weight on base velocity error, s/m²")
    w_angular_velocity: float = Field(1.0, ge=0, description="weight on base angular velocity, s/rad²")
    w_foot_position: float = Field(5.0, ge=0, description="weight on foot x-y offset from the nominal stance under the reference base, 1/(m² s)")
    w_foot_velocity: float = Field(0.05, ge=0, description="weight on foot velocity, s/m²")
    w_force: float = Field(1e-2, ge=0, description="weight on (f / m·g)², 1/s")
    w_foot_acceleration: float = Field(1e-4, ge=0, description="weight on foot acceleration, s³/m²")
    w_force_rate: float = Field(1e-5, ge=0, description="weight on (ḟ / m·g)², s")
    w_acceleration_rate: float = Field(1e-7, ge=0, description="weight on foot jerk, s⁵/m²")
    w_terminal: float = Field(1e3, ge=0, description="terminal weight on base pose (1/m², 1/rad²) and velocities (s²/m², s²/rad²)")
    w_terminal_foot_height: float = Field(
        1e4, ge=0, description="terminal weight on foot heights, 1/m²: without it the discovery "
        "stage ends with feet in the air, which no stance-at-end refinement can repair")
    swing_height: float = Field(
        0.08, gt=0, description="h_nominal: desired swing foot height, m (the target of the "
        "discovery stage's ground-clearance cost; the refinement's mode initialization "
        "measures foot heights against it)")


class DiscoverySettings(BaseModel):
    """Stage MD (paper Sec. V-A): Hermite-Simpson collocation with soft contact physics."""

    model_config = _STRICT
    # The discovered gait inherits the period of the initial pattern (one phase per knot
    # interval): 0.2 s makes its phases as long as the shortest swing that the refinement
    # allows; 0.08 s gave ~6 Hz one-interval phases that the refinement could not turn into a
    # valid gait (measured: local infeasibility), and 2.5x the problem size.
    knot_interval: float = Field(
        0.2, gt=0, description="target time between knots, s (the discovered gait inherits one "
        "phase per knot interval from the initial pattern)")
    noise_std: float = Field(1e-3, ge=0, description="std of the Gaussian noise of the initial guess (SI units)")
    init_force_bump: float = Field(
        0.5, gt=0, description="height of the periodic normal-force bulges of the initial guess, "
        "in m·g per foot (knot slopes ±4·bump/h)")
    init_height_bump: float = Field(
        0.05, gt=0, description="height of the periodic foot-height bulges of the initial guess, m")
    # --- contact physics L_CP (10), ground clearance L_GC (11)
    # (1e4, 1e5) with terrain_smoothing (0.02, 0.005, 0): solve CPU 103.0 -> 88.6 s on the
    # seven goals of benchmarks/speed.py, less on six (benchmarks/results/
    # pipeline_levers_speed8.md), but on the 19 of goals.toml 17/19 by MD -> MR against 18/19:
    # the π turn in 3 s went to the fallback (suite_speed8.md). (1e3, 1e5): 96.8 s.
    w_contact: tuple[float, ...] = Field(
        (1e3, 1e4, 1e5), min_length=1,
        description="continuation of the contact-physics weight, 1/(m² s) (one main solve each)")
    contact_gate_scale: float = Field(0.01, gt=0, description="a of g(f_N) in L_CP, in m·g")
    contact_gate_offset: float = Field(3.0, description="b of g(f_N) in L_CP")
    w_clearance: float = Field(1.0, ge=0, description="weight of the ground-clearance barrier, 1/s")
    clearance_gate_scale: float = Field(0.01, gt=0, description="a of g(−f_N) in L_GC, in m·g")
    clearance_gate_offset: float = Field(-2.0, description="b of g(−f_N) in L_GC")
    barrier_relaxation: float = Field(0.05, gt=0, description="δ of the relaxed log barrier, m")
    terrain_smoothing: tuple[float, ...] = Field(
        (0.02, 0.005, 0.001, 0.0), min_length=1,
        description="σ of the terrain that discovery sees, m: the softplus width of the edge "
        "corners (0: the terrain as written), first for the preliminary sub-stage, then one "
        "per main solve of the w_contact continuation (the last repeats); level ground is "
        "never smoothed")
    # A smooth terrain lets the solver feel a step or a gap before a foot reaches it;
    # sharpening it to the terrain as written keeps the discovered footholds off the steep
    # edge ramps, where refinement (which sees the terrain as written) cannot load a foot.
    # --- preliminary sub-stage
    preliminary_limit_factor: float = Field(2.0, ge=1, description="factor on f_N,limit and v_limit in the preliminary sub-stage")
    # The paper's reading; with hard collocation the preliminary solve wandered off, base
    # 11 m up, in 500 iterations.
    preliminary_soft_dynamics: bool = Field(
        True, description="also soften the collocation constraints in the preliminary sub-stage")
    preliminary_max_iterations: int = Field(500, gt=0, description="IPOPT iteration cap of the preliminary sub-stage")
    # Five goals of benchmarks/speed.py (benchmarks/results/pipeline_levers_screen1.md), MD
    # main's warm solves alone: mu_init 1e-4 2370 IPOPT iterations in all, 1e-3 2038, 1e-2
    # 1954 (the largest weight's solve 146 -> 56 on (1, 0, 0)): from 1e-4 the first steps are
    # cut short by the fraction to the boundary. The 3 s and 4 s goals
    # (pipeline_levers_long_goals.md): 73.3 -> 55.1 s of solve CPU with 1e-2. 1e-2 passed the
    # 19 goals of benchmarks/goals.toml (19/19 strict, 18/19 by MD -> MR) and the slow terrain
    # tests; with the polish of the stance-load bound (docs/polish.md) the default goal's plan
    # of 1e-2, polished, tracks with 0.40 of the SRB plan's CoM error (tests/test_polish.py
    # asks for at most half; before that polish it was 0.77). Hence 1e-2 is the default
    # (docs/speed.md); with solver.intermediate_tolerance 'loose' it is the opt-in pair.
    warm_start_mu: float = Field(
        1e-2, gt=0, description="IPOPT mu_init of MD main's warm-started solves (each contact "
        "weight after the first, from the last one's primal-dual solution); 1e-4 was the "
        "default until 2026-12-17 (docs/speed.md)")
    # Off level ground every main sub-stage solve measured past 1000 iterations ended at the
    # iteration or wall-time cap without converging (two maps below, the V trough at 1674 and
    # 2083), and on the maps the next, sharper one converged from where it stopped. Over two
    # elevation maps (1 m in 2 s; with solver.max_iterations 3000 / with this cap of 1000):
    # a 10° rise, one solve at 3000 / 1000, the next converged to the same objective (817.8)
    # in 219 / 62 iterations, both verified by MD → MR, CPU 214 / 151 s; a 5 cm step, one
    # solve at the 300 s wall limit (2060 iterations) / at 1000, both verified, CPU 190 / 163 s.
    main_max_iterations_off_level: int = Field(
        1000, gt=0, description="IPOPT iteration cap of each main sub-stage solve off level "
        "ground (the next, sharper solve continues from where a capped one stopped)")
    # MUMPS scaling 8 in MD changes the local optimum that MD hands to MR. 19-goal suite, same
    # machine and load, MR on scaling 8 both times: with IPOPT's scaling in MD, MD → MR itself
    # planned 18/19 (hyq_forward_1m_2s: relaxed MR in 93 iterations; go1_turn_left_90_2s from
    # the fallback, as with either scaling), median 24.2 s, 430 iterations, MuJoCo 12/13 (the
    # π turn fails: CoM error 0.16 m); with scaling 8 in MD 17/19 (the HyQ walk's MR at the
    # 400 cap), 21.6 s, 421 iterations, MuJoCo 13/13. IPOPT's scaling in the preliminary
    # sub-stage alone also planned the HyQ walk, and the π turn's track failed with it too.
    mumps_scaling: Literal["ipopt", "solver"] = Field(
        "ipopt", description="MUMPS scaling of MD's solves: 'ipopt' IPOPT's own (ICNTL(8) = 77, "
        "ICNTL(6) = 7), 'solver' solver.mumps_scaling and solver.mumps_permuting_scaling")
    # A stiffer penalty leaves the preliminary solution closer to the dynamics, so the main
    # sub-stage starts nearer its feasible set. Measured on the four goals of the issues (seed
    # 0 / seed 1, MD median): 1e3 27.4 s (two preliminary solves at the 500 cap, one main
    # sub-stage of 911 iterations), 1e4 13.5 / 12.1 s, 3e4 11.5 / 9.2 s, 1e5 22.1 s.
    w_soft_constraints: float = Field(
        3e4, gt=0, description="quadratic penalty weight of the collocation constraints in the "
        "preliminary sub-stage, on residuals in state units (rates times the knot interval), "
        "1/(state unit)²")
    # Measured with the earlier collocation penalty of 1e3 on the 19 goals of
    # benchmarks/goals.toml (every plan strict either way): 1e3 left feet ~5 cm outside the box
    # on a backward walk, after which the main sub-stage was infeasible; MD → MR itself
    # planned 15/19 goals with 1e3, 16/19 with 3e3, 18/19 with 1e4 (but not the default goal).
    # With the collocation penalty at 3e4, 3e3 planned 18/19 by MD → MR.
    w_soft_kinematics: float = Field(
        3e3, gt=0, description="quadratic penalty weight of the kinematic box in the "
        "preliminary sub-stage, 1/m²")


class RefinementSettings(BaseModel):
    """Stage MR (paper Sec. V-B): forward Euler, relaxed integer contact modes, big-M."""

    model_config = _STRICT
    dt: float = Field(0.04, gt=0, description="time step of the direct transcription, s")
    mode_init: Literal["discovery_schedule", "discovery_forces", "half"] = Field(
        "discovery_schedule",
        description="start of the modes: 'half': Z = 0.5 everywhere (the paper); "
        "'discovery_forces': z = 1 where the discovery stage's normal force exceeds "
        "mode_init_threshold; 'discovery_schedule': the binary schedule closest to the "
        "discovery motion that satisfies the mode constraints (33) (see "
        "refinement.problem.initial_modes for the measurements behind the default)")
    mode_init_threshold: float = Field(0.05, gt=0, description="normal force threshold of the mode initialization, in m·g")
    epsilons: tuple[float, ...] = Field((1e-3, 1e-6), min_length=1, description="ε continuation of z(1 − z) ≤ ε (31)")
    # 'auto': at ε = 1e-6 the big-M bounds already hold f_N, φ and slip far inside the
    # verifier's tolerances, so the re-solve buys nothing measurable after a clean ε solve.
    fixed_mode_resolve: Literal["auto", "always", "never"] = Field(
        "auto", description="round the modes and re-solve the smooth problem that remains: "
        "'auto' only when the last ε solve failed or left a mode farther than 1e-3 from 0 or 1, "
        "or, off level ground, left a swing segment dipping through an edge")
    stance_at_start: bool = Field(True, description="all feet in contact in the first interval")
    stance_at_end: bool = Field(True, description="all feet in contact in the last interval")
    min_feet_in_contact: int = Field(2, ge=0, le=4, description="fewest feet in contact at any step")
    min_phase_durations: bool = Field(True, description="enforce the robot's shortest swing and stance durations")
    # Measured on the 19-goal suite with 0.08: MD → MR planned the same 16/19 goals, but fewer
    # plans tracked in MuJoCo (8/13 against 11/13; the tracking controller lifts swing feet by
    # its own bump), so it is off by default.
    swing_clearance_fraction: float = Field(
        0.0, ge=0, description="mid-swing ground clearance, as a fraction of the nominal base "
        "height (0: off, the paper's formulation), imposed through the modes against foot "
        "scuffing (refinement/modes.py)")
    w_mode_switch: float = Field(1.0, ge=0, description="P of the switch cost L_FC (23), per switch")
    # Measured: every MR solve that converged took at most 140 iterations; those that ended
    # infeasible ran 270-1760 iterations (up to 270 s) before saying so, so the cap hands a
    # hopeless start to the retry policy sooner.
    max_iterations: int = Field(
        400, gt=0, description="IPOPT iteration cap of each MR solve (and solver.max_iterations "
        "if lower)")
    # Off level ground every ε solve measured so far either converged within 160 iterations
    # (the 15° ramp) or ran to the 400 cap a few millimetres from feasibility (steps of 0.1
    # and 0.15 m, from MD and from the periodic guess: 75-100 s each), and the held-foothold
    # solve after it finishes what it starts (footholds.py); a fixed gait's first solve, with
    # free footholds, ran to the cap as well (the trot up a 0.15 m step: 400 iterations, 82 s).
    unheld_max_iterations_off_level: int = Field(
        200, gt=0, description="IPOPT iteration cap, off level ground, of the solves before "
        "the footholds are held (the ε solves, a fixed gait's first solve): the fixed-mode "
        "solve with held footholds takes over from a stalled one")
    # The SRB bounds each foot only by its normal force (max_normal_force); on steps and
    # slopes, while two feet carry the robot, the moderate suite's plans asked for up to 2.5x
    # the legs' effort limits at their posture, and most did not track (docs/terrain.md).
    joint_torque_limit: Literal["off_level", "always", "never"] = Field(
        "off_level", description="bound the static joint torques −J(θ)ᵀRᵀf at the planned "
        "posture (θ: leg joint angles, decision variables of MR with one forward-kinematics "
        "row per foot and step) by joint_torque_margin times the URDF effort limits: "
        "'off_level' only off level ground, 'always', 'never'; needs the robot's URDF and "
        "the 'sim' extra")
    joint_torque_margin: float = Field(
        0.8, gt=0, le=1, description="fraction of the URDF effort limits MR's joint torques "
        "may reach (the polish's torque_margin): the rest is left for the leg inertia and "
        "weight the static torques neglect and for the tracking controller")
    # In MuJoCo the knee's drive housing met the floor in front of a step (0.2 m up, 0.1 m
    # down) where the SRB's plan, without legs, had no reason to keep it off (docs/terrain.md).
    shank_clearance: float = Field(
        0.01, ge=0, description="least height of the shanks' collision solids (the capsules "
        "around them, from the robot's URDF) above the terrain under them, m, at every MR "
        "step where MR bounds the joint torques (joint_torque_limit): it has their posture "
        "there")


def joint_torques_bounded_on(mode: str, level_ground: bool) -> bool:
    """Whether ``refinement.joint_torque_limit`` = ``mode`` bounds the joint torques on a
    terrain (``level_ground``: it is level)."""
    return mode == "always" or (mode == "off_level" and not level_ground)


class SolverSettings(BaseModel):
    """IPOPT and time limits of each solve, both stages."""

    model_config = _STRICT
    max_iterations: int = Field(3000, gt=0, description="IPOPT iteration limit per solve")
    max_wall_time: float = Field(300.0, gt=0, description="IPOPT wall-time limit per solve, s")
    tolerance: float = Field(1e-6, gt=0, description="IPOPT tol")
    constraint_tolerance: float = Field(1e-8, gt=0, description="IPOPT constr_viol_tol")
    linear_solver_ordering: Literal["metis", "amd", "auto"] = Field(
        "metis", description="MUMPS pivot ordering; METIS measured 2.8x cheaper per iteration than auto")
    # With 'rigorous' and mumps_permuting_scaling 'off' the fixed trot on flat ground took 31
    # and 29 IPOPT iterations on two goals where IPOPT's scaling took 300 and 346 (median wall
    # ratio 2.1 over seven goals, benchmarks/results/speed.md), and the fixed trots onto a
    # 0.1 m step, a raised floor and a 10° slope verified in 150, 39 and 116 (IPOPT's: 400,
    # the cap, and not verified; 143; 67).
    mumps_scaling: Literal["auto", "none", "iterative", "rigorous"] = Field(
        "rigorous", description="MUMPS scaling of the KKT matrix (MR, and MD where "
        "discovery.mumps_scaling = 'solver'), ICNTL(8) = 77 ('auto': "
        "MUMPS chooses, IPOPT's default), 0, 7 or 8 (row and column scaling, iterative or "
        "its more rigorous variant)")
    mumps_permuting_scaling: Literal["auto", "off"] = Field(
        "off", description="MUMPS permuting scaling, ICNTL(6) = 7 ('auto', IPOPT's default) "
        "or 0; see mumps_scaling")
    # 'adaptive' with nlp_scaling 'none' took fewer iterations on 6 of the 7 goals of
    # benchmarks/speed.py (fixed trot median 27 against 32), but MD → MR lost the 4 s goal to
    # the fallback, so both stay at IPOPT's defaults; either one alone was worse on
    # (1, 1, π/2) in 3 s (MD main 331 → 689 and 547 iterations).
    mu_strategy: Literal["monotone", "adaptive"] = Field(
        "monotone", description="IPOPT barrier parameter update (mu_strategy)")
    nlp_scaling: Literal["gradient-based", "none"] = Field(
        "gradient-based", description="IPOPT NLP scaling (nlp_scaling_method); see "
        "mu_strategy. The gradient-based scaling only scales down, so with 'none' IPOPT's "
        "tolerance applies to the unscaled problem; constraint_tolerance is absolute either way")
    # Fixed trot on the seven goals of benchmarks/speed.py (benchmarks/results/speed_trot.md):
    # 7/7 strict either way, median CPU of a cold plan 2.40 -> 1.87 s, of a warm one 1.60 ->
    # 1.04 s. In every solve ('always') the rule also takes 12 rows of MD main and 88 of MR's
    # relaxed solves, which moves their path: the HyQ walk of benchmarks/goals.toml then went
    # to the fallback (MR relaxed at the 400 cap; 114 iterations with every row a row), so by
    # default it acts on the fixed-mode problem only.
    row_bounds: Literal["fixed_modes", "always", "never"] = Field(
        "fixed_modes", description="hand each constraint row that bounds a single free "
        "variable to IPOPT as that variable's bounds (MR's contact conditions once the modes "
        "are fixed): 'fixed_modes' in MR's problem with fixed modes (a fixed gait, the "
        "fixed-mode re-solve), 'always' in every problem, 'never'; every row is still judged "
        "in the reports")
    # Fixed trot on the seven goals of benchmarks/speed.py, each MR solve from the same start
    # (docs/speed.md): 7/7 converged either way, the same optima, 267 -> 169 IPOPT iterations
    # in all and 1.3-2.8 -> 1.0-1.1 factorizations per iteration (the rank-deficient active set
    # no longer sends IPOPT through its inertia correction). In MD's problems too
    # (benchmarks/results/pipeline_levers_inertia*.md): five 2 s goals, solve CPU 63.2 ->
    # 52.2 s, but the 3 s and 4 s goals 77.9 -> 82.7 s, so no scope of its own for MD.
    # 'refinement' (the default since 2026-12-17): in MR's relaxed ε solves as well, MD as
    # before. MD -> MR on the seven goals of benchmarks/speed.py (benchmarks/results/
    # pipeline_levers_speed8b.md): MR relaxed 662 -> 528 iterations, fewer on all seven, solve
    # CPU 110.0 -> 97.8 s, 7/7 strict; the 19 goals of goals.toml 19/19 strict, 18/19 by
    # MD -> MR as before (suite_speed8_mr_regularized.md); the default goal's polished plan
    # tracks with 0.36 of the SRB plan's CoM error (0.40 with 'fixed_modes').
    constraint_regularization: Literal["fixed_modes", "refinement", "always", "never"] = Field(
        "refinement", description="regularize the constraint rows of every KKT system IPOPT "
        "solves (perturb_always_cd, delta_c = 1e-6 * mu^0.25) instead of only those it finds "
        "singular; a step's perturbation, not a change of what a solution must satisfy: "
        "'fixed_modes' in MR's problem with fixed modes, 'refinement' in every MR problem "
        "(the relaxed ε solves too), 'always' in every problem, 'never'")
    # The fixed-mode MR solves of the seven goals of benchmarks/speed.py from the same start
    # (benchmarks/results/ipopt_options_trot_speed5.md): 7/7 strict either way, 181 -> 171
    # IPOPT iterations in all, CPU 4.00 -> 3.42 s. IPOPT still refines a solve whose residual
    # is too large (residual_ratio_max); the regularized KKT matrices rarely need it.
    refinement_on_demand: Literal["fixed_modes", "always", "never"] = Field(
        "fixed_modes", description="let IPOPT refine the solution of a KKT system only when "
        "its residual is too large (min_refinement_steps = 0) instead of at least once: "
        "'fixed_modes' in MR's problem with fixed modes, 'always' in every problem, 'never'")
    # The same derivatives bit for bit (tests), so the same plans. Fixed trot, seven goals of
    # benchmarks/speed.py (docs/speed.md): cold median CPU 2.04 -> 1.07 s, the same
    # iterations; pipeline with 'always': the same iterations in every stage, MR's relaxed
    # builds 18.1 -> 6.4 s in all, MD's 18.4 -> 20.7 s (its blocks are the linear rows: the
    # kinematic box meets the collocation rows and stays whole), hence 'refinement'.
    blockwise_derivatives: Literal["refinement", "fixed_modes", "always", "never"] = Field(
        "refinement", description="derive each mapped constraint group (the dynamics, the "
        "conditions on samples) once for one step and map its Jacobian and Hessian over the "
        "steps, instead of deriving the whole expanded NLP at once: 'refinement' in MR's "
        "problems, 'fixed_modes' in MR's problem with fixed modes only, 'always' in every "
        "expanded problem, 'never'; the same derivatives bit for bit; not with "
        "derivative_cache (which stores the whole NLP's)")
    # MD → MR on the seven goals of benchmarks/speed.py with MD main's warm barrier parameter
    # 1e-2 (benchmarks/results/pipeline_levers_speed8.md, 7/7 strict by MD -> MR each): solve
    # CPU 103.0 s with 'final', 90.1 s with 'loose', 80.5 s with 'coarse' (none gained on the
    # 4 s goal). Opt-in: either changes the default goal's plan, and that plan polished
    # (tests/test_polish.py) then tracks in MuJoCo with 1.27 ('loose') and 1.19 ('coarse')
    # times the SRB plan's CoM error, where the test asks for at most 0.5 ('final': 0.40).
    intermediate_tolerance: Literal["coarse", "loose", "final"] = Field(
        "final", description="IPOPT tolerances of the solves whose solution only starts the "
        "next solve (MD preliminary, MD main's contact weights before the last, MR's ε before "
        "the last): 'coarse' (tol 1e-2, constr_viol_tol 1e-3, compl_inf_tol 1e-2), 'loose' "
        "(tol 1e-3, constr_viol_tol 1e-4, compl_inf_tol 1e-3; solver.INTERMEDIATE_TOLERANCES) "
        "or 'final' (tolerance and constraint_tolerance, as every last solve of a stage has)")
    # Measured on the fixed trot of 2 s (docs/speed.md): reading the derivatives 0.32-0.36 s
    # of CPU against 0.64-0.87 s to derive them (34 MB). Off by default: it writes tens of MB
    # per problem into a folder of the user's.
    derivative_cache: str = Field(
        "", description="folder where the derivatives IPOPT needs of each built problem are "
        "kept for later processes (named by a hash of the problem; a stale or unreadable "
        "file is derived again; at most 1 GiB, the least recently used files go); '' : off")
    # Measured on the fixed trot of 2 s (docs/speed.md): the compiled derivatives load in
    # about 1 ms against 0.34 s serialized, evaluate a little faster and give the same bits;
    # the compile takes about 90 s of CPU once per problem, in a process of its own.
    derivative_compiler: str = Field(
        "cc", description="C compiler that compiles the derivatives of derivative_cache into "
        "a shared library, in a detached low-priority process after the problem is first "
        "stored (later processes load it instead of the serialized file); '' or a compiler "
        "that is not found: they stay serialized")
    print_level: int = Field(0, ge=0, le=12, description="IPOPT print_level (0: silent, 5: per iteration)")
    retries: int = Field(1, ge=0, le=5, description="extra attempts when the plan fails: MR "
                         "from the periodic guess first, then MD → MR with the next seeds")
    # Measured on a 0.15 m step (1.2 m in 3 s): MD → MR failed (294 s), MR from the periodic
    # guess verified after 377 s more, the fixed trot alone verified in 146 s.
    terrain_fallback_gait: Literal["trot", "none"] = Field(
        "trot", description="off level ground, when every attempt of 'retries' failed: one "
        "last attempt with this fixed gait (MR alone; the plan's settings.start says so), or "
        "'none'")


class PlannerSettings(BaseModel):
    """All settings of one planning run."""

    model_config = _STRICT
    costs: CostSettings = CostSettings()
    discovery: DiscoverySettings = DiscoverySettings()
    refinement: RefinementSettings = RefinementSettings()
    solver: SolverSettings = SolverSettings()


MOVED_KEYS = {f"discovery.{name}": f"costs.{name}" for name in CostSettings.model_fields}
"""Keys of earlier versions that live in another table now (old key → new key): the cost
weights both stages use moved from [discovery] to [costs]."""


def _first_error(error: ValidationError, origin: str) -> InputError:
    return InputError(validation_message(
        error, origin, PlannerSettings, "; 'ciplan config --defaults' lists every setting",
        MOVED_KEYS))


def _as_tuples(value):
    """TOML arrays (lists) as tuples, recursively, so that strict validation accepts them."""
    if isinstance(value, dict):
        return {key: _as_tuples(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return tuple(_as_tuples(item) for item in value)
    return value


def settings_from_dict(data: dict, origin: str = "config") -> PlannerSettings:
    """Validated settings from a dict (e.g. a parsed TOML file); raises InputError only.

    Validation is strict: a string, a boolean or a float where an integer is expected is
    rejected rather than converted (``max_iterations = "3000"``, ``= true`` or ``= 3.5``), as
    are unknown keys, NaN and infinite numbers and out-of-range values; integers are
    accepted for real numbers. The message names the first bad field and its value.
    """
    if not isinstance(data, dict):
        raise InputError(f"{origin}: expected a table of settings, got {short_repr(data)}")
    try:
        return PlannerSettings.model_validate(_as_tuples(data), strict=True)
    except ValidationError as error:
        raise _first_error(error, origin) from None
    except (TypeError, ValueError, RecursionError) as error:  # e.g. keys that are not strings
        raise InputError(f"{origin}: invalid settings ({short_repr(error, 100)})") from None


def load_settings(path: str | Path | None) -> PlannerSettings:
    """Settings from a TOML file (None: the defaults); any problem raises InputError."""
    if path is None:
        return PlannerSettings()
    data = read_toml_file(path, "config")
    return settings_from_dict(data, str(path))
