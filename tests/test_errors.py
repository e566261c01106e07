"""Bad input at the command line: one line on stderr naming the problem, the right exit code.

Table-driven: each case is a command line (with ``{placeholders}`` for files made in a temp
folder), a fragment of the expected message and the exit code. The commands run in-process
through ``ciplan.cli.main`` (what the ``ciplan`` script calls) with the planner's solvers
replaced by a tripwire, so no case can start a solve. ``docs/errors.md`` lists the messages
and names the case that exercises each.
"""

from __future__ import annotations

import importlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import ciplan.pipeline
from ciplan.cli import main
from ciplan.errors import CiplanError, InputError, OutputError, SolveError
from ciplan.plan import FORMAT_VERSION, load_plan
from ciplan.robots import shipped_robots
from ciplan.testing import standing_plan

ROBOT_TOML = (Path(ciplan.__file__).parent / "robots" / "data" / "anymal_c.toml").read_text()


def _robot_file(path: Path, key: str, value: str) -> Path:
    lines = [f"{key} = {value}" if line.split("=")[0].strip() == key else line
             for line in ROBOT_TOML.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _rewrite_meta(source: Path, target: Path, **changes) -> Path:
    with np.load(source) as archive:
        arrays = {name: archive[name] for name in archive.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    meta.update(changes)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with open(target, "wb") as handle:
        np.savez_compressed(handle, **arrays)
    return target


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Every file the cases refer to, by placeholder name."""
    d = tmp_path_factory.mktemp("inputs")
    good = standing_plan("anymal_c", horizon=0.4).save(d / "good.npz")
    srb_only = dict(standing_plan("anymal_c", horizon=0.4).robot, name="custom_quadruped",
                    urdf="", foot_frames=[])
    _rewrite_meta(good, d / "good_custom.npz", robot=srb_only)
    # imported without an SRDF, its feet cannot reach the ground 2 m below the base
    no_standing_pose = dict(standing_plan("go1", horizon=0.4).robot, name="tall_go1", srdf="",
                            standing_base_height=2.0)
    _rewrite_meta(good, d / "no_standing_pose.npz", robot=no_standing_pose)
    data = good.read_bytes()
    (d / "truncated.npz").write_bytes(data[: len(data) // 2])
    (d / "garbage.npz").write_bytes(b"this is not a plan file at all " * 20)
    (d / "empty.npz").write_bytes(b"")
    with open(d / "single.npz", "wb") as handle:
        np.save(handle, np.arange(4.0))
    np.savez(d / "foreign.npz", a=np.arange(3))
    np.savez(d / "pickled.npz", meta=np.array([{"a": 1}], dtype=object))
    _rewrite_meta(good, d / "newer.npz", format_version=FORMAT_VERSION + 1)
    _rewrite_meta(good, d / "othermeta.npz", format="someone-elses-format")
    _rewrite_meta(good, d / "badgoal.npz", goal={"x": "far"})
    with np.load(good) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["meta"] = np.frombuffer(b"{not json", dtype=np.uint8)
    np.savez(d / "badjson.npz", **arrays)

    configs = {
        "cfg_unknown_key": "[solver]\nmax_iteration = 1\n",
        "cfg_unknown_table": "[solvers]\nmax_iterations = 10\n",
        "cfg_unknown_far": "[solver]\nbogus = 1\n",
        "cfg_string_for_int": '[solver]\nmax_iterations = "3000"\n',
        "cfg_float_for_int": "[solver]\nmax_iterations = 3.5\n",
        "cfg_bool_for_float": "[refinement]\ndt = true\n",
        "cfg_nan": "[solver]\ntolerance = nan\n",
        "cfg_inf": "[solver]\nmax_wall_time = inf\n",
        "cfg_negative_dt": "[refinement]\ndt = -0.04\n",
        "cfg_zero_iterations": "[solver]\nmax_iterations = 0\n",
        "cfg_bad_choice": '[solver]\nlinear_solver_ordering = "fastest"\n',
        "cfg_table_is_number": "solver = 3\n",
        "cfg_empty_list": "[discovery]\nw_contact = []\n",
        "cfg_bad_toml": "[solver\nmax_iterations = 1\n",
    }
    for name, text in configs.items():
        (d / f"{name}.toml").write_text(text)
    (d / "cfg_not_utf8.toml").write_bytes(b"\xff\xfe[solver]\n")
    (d / "conf_dir.toml").mkdir()
    (d / "plan_dir.npz").mkdir()
    _robot_file(d / "robot_mu0.toml", "mu", "0.0")
    _robot_file(d / "robot_mu_negative.toml", "mu", "-0.5")
    _robot_file(d / "robot_mass_nan.toml", "mass", "nan")
    _robot_file(d / "robot_mu_string.toml", "mu", '"high"')
    (d / "robot_broken.toml").write_text("name = 'x'\n[feet\n")
    (d / "goals_csv.csv").write_text("x,y\n0.5,0\n")
    (d / "a_file").write_text("a plain file, used where a folder is expected\n")
    (d / "sim_bad.toml").write_text("[controller\n")
    return {path.stem: path for path in d.iterdir()} | {"tmp": d}


NO_TRACEBACK = "Traceback"

# (id, argv, expected fragment of stderr, exit code)
CASES = [
    # --- plan: goal and horizon
    ("plan-horizon-zero", ["plan", "--horizon", "0"], "field 'horizon': Input should be greater than 0 (got 0.0)", 2),
    ("plan-horizon-negative", ["plan", "--horizon", "-1"], "field 'horizon': Input should be greater than 0 (got -1.0)", 2),
    ("plan-horizon-nan", ["plan", "--horizon", "nan"], "field 'horizon': Input should be a finite number (got nan)", 2),
    ("plan-horizon-inf", ["plan", "--horizon", "inf"], "field 'horizon': Input should be a finite number (got inf)", 2),
    ("plan-horizon-too-long", ["plan", "--horizon", "100"], "field 'horizon': Input should be less than or equal to 30", 2),
    ("plan-goal-nan", ["plan", "--goal", "nan", "0"], "field 'x': Input should be a finite number (got nan)", 2),
    ("plan-goal-inf", ["plan", "--goal", "0", "-inf"], "field 'y': Input should be a finite number (got -inf)", 2),
    ("plan-yaw-nan", ["plan", "--yaw", "nan"], "field 'yaw': Input should be a finite number (got nan)", 2),
    ("plan-negative-seed", ["plan", "--seed", "-1"], "--seed must be a non-negative integer, got -1", 2),
    ("plan-unknown-gait", ["plan", "--gait", "gallop"], "unknown gait 'gallop'; known: discover, trot", 2),
    ("plan-yaw-and-free-yaw", ["plan", "--yaw", "1", "--free-yaw"], "--yaw and --free-yaw contradict", 2),
    ("plan-unreachable", ["plan", "--goal", "50", "0", "--horizon", "1"], "no horizon up to 30 s is enough", 2),
    ("plan-unreachable-turn", ["plan", "--goal", "0", "0", "--yaw", "3", "--horizon", "0.5"], "lengthen the horizon", 2),
    ("plan-yaw-twice", ["plan", "--goal", "0", "0", "1.5", "--yaw", "1"], "the yaw is given twice", 2),
    ("plan-unreachable-turn-goal-yaw", ["plan", "--goal", "0", "0", "3", "--horizon", "0.5"], "lengthen the horizon", 2),
    # --- plan: robots
    ("plan-unknown-robot", ["plan", "--robot", "spot"], "unknown robot 'spot'; known robots: " + ", ".join(shipped_robots()), 2),
    ("plan-robot-missing-file", ["plan", "--robot", "{tmp}/nope.toml"], "robot file not found", 2),
    ("plan-robot-mu-zero", ["plan", "--robot", "{robot_mu0}"], "field 'mu': Input should be greater than 0", 2),
    ("plan-robot-mu-negative", ["plan", "--robot", "{robot_mu_negative}"], "field 'mu': Input should be greater than 0", 2),
    ("plan-robot-mass-nan", ["plan", "--robot", "{robot_mass_nan}"], "field 'mass'", 2),
    ("plan-robot-mu-string", ["plan", "--robot", "{robot_mu_string}"], "field 'mu': Input should be a valid number", 2),
    ("plan-robot-bad-toml", ["plan", "--robot", "{robot_broken}"], "not valid TOML", 2),
    # --- plan: config files
    ("plan-config-unknown-key", ["plan", "--config", "{cfg_unknown_key}"], "unknown key 'solver.max_iteration' (did you mean 'solver.max_iterations'?); 'ciplan config --defaults' lists every setting", 2),
    ("plan-config-unknown-table", ["plan", "--config", "{cfg_unknown_table}"], "unknown key 'solvers' (did you mean 'solver'?)", 2),
    ("plan-config-unknown-far", ["plan", "--config", "{cfg_unknown_far}"], "unknown key 'solver.bogus'; 'ciplan config --defaults' lists every setting", 2),
    ("plan-config-string-for-int", ["plan", "--config", "{cfg_string_for_int}"], "field 'solver.max_iterations': Input should be a valid integer (got '3000')", 2),
    ("plan-config-float-for-int", ["plan", "--config", "{cfg_float_for_int}"], "field 'solver.max_iterations': Input should be a valid integer (got 3.5)", 2),
    ("plan-config-bool-for-float", ["plan", "--config", "{cfg_bool_for_float}"], "field 'refinement.dt': Input should be a valid number (got True)", 2),
    ("plan-config-nan", ["plan", "--config", "{cfg_nan}"], "field 'solver.tolerance': Input should be a finite number (got nan)", 2),
    ("plan-config-inf", ["plan", "--config", "{cfg_inf}"], "field 'solver.max_wall_time': Input should be a finite number (got inf)", 2),
    ("plan-config-negative-dt", ["plan", "--config", "{cfg_negative_dt}"], "field 'refinement.dt': Input should be greater than 0 (got -0.04)", 2),
    ("plan-config-zero-iterations", ["plan", "--config", "{cfg_zero_iterations}"], "field 'solver.max_iterations': Input should be greater than 0 (got 0)", 2),
    ("plan-config-bad-choice", ["plan", "--config", "{cfg_bad_choice}"], "field 'solver.linear_solver_ordering': Input should be 'metis', 'amd' or 'auto' (got 'fastest')", 2),
    ("plan-config-table-is-number", ["plan", "--config", "{cfg_table_is_number}"], "field 'solver': Input should be", 2),
    ("plan-config-empty-list", ["plan", "--config", "{cfg_empty_list}"], "field 'discovery.w_contact': Tuple should have at least 1 item", 2),
    ("plan-config-bad-toml", ["plan", "--config", "{cfg_bad_toml}"], "not valid TOML: Expected ']'", 2),
    ("plan-config-not-utf8", ["plan", "--config", "{cfg_not_utf8}"], "not valid TOML: not UTF-8 text", 2),
    ("plan-config-missing", ["plan", "--config", "{tmp}/nope.toml"], "config file not found", 2),
    ("plan-config-folder", ["plan", "--config", "{conf_dir}"], "is a folder, expected a TOML file", 2),
    # --- plan: outputs are checked before any solve
    ("plan-out-folder", ["plan", "--out", "{tmp}"], "is a folder, expected a file name", 2),
    ("plan-out-under-file", ["plan", "--out", "{a_file}/plan.npz"], "is not a folder", 2),
    ("plan-out-suffix", ["plan", "--out", "plan.txt"], "--out plan.txt: expected a file name ending in .npz", 2),
    ("plan-out-missing-folder", ["plan", "--out", "/nonexistent/dir/plan.npz"], "folder /nonexistent/dir does not exist; create it first", 2),
    ("plan-report-missing-folder", ["plan", "--report", "{tmp}/nowhere/r.html"], "does not exist; create it first", 2),
    ("plan-report-suffix", ["plan", "--report", "{tmp}/r.txt"], "expected a file name ending in .html", 2),
    ("plan-report-under-file", ["plan", "--report", "{a_file}/r.html"], "is not a folder", 2),
    ("plan-usage-error", ["plan", "--horizon", "soon"], "Invalid value for '--horizon'", 2),
    ("plan-unknown-option", ["plan", "--bogus"], "no such option --bogus; see 'ciplan plan --help'", 2),
    ("plan-misspelt-option", ["plan", "--horizn", "3"], "no such option --horizn (did you mean --horizon?)", 2),
    ("plan-flag-given-a-value", ["plan", "--free-yaw", "true"], "unexpected extra argument", 2),
    # --- verify: plan files
    ("verify-missing", ["verify", "{tmp}/nope.npz"], "plan file not found", 2),
    ("verify-folder", ["verify", "{plan_dir}"], "is a folder, expected a .npz plan file", 2),
    ("verify-empty", ["verify", "{empty}"], "not a readable plan file (the file is empty)", 2),
    ("verify-garbage", ["verify", "{garbage}"], "not a readable plan file (not an .npz archive)", 2),
    ("verify-npy", ["verify", "{single}"], "not a readable plan file (a single NumPy array", 2),
    ("verify-truncated", ["verify", "{truncated}"], "not a readable plan file (damaged or truncated", 2),
    ("verify-pickled", ["verify", "{pickled}"], "it holds Python objects", 2),
    ("verify-foreign-npz", ["verify", "{foreign}"], "not a ciplan plan file (no 'meta' entry)", 2),
    ("verify-other-format", ["verify", "{othermeta}"], "not a ciplan plan file", 2),
    ("verify-meta-not-json", ["verify", "{badjson}"], "'meta' entry is not valid JSON", 2),
    ("verify-newer-version", ["verify", "{newer}"], f"plan format version {FORMAT_VERSION + 1} is newer than this ciplan", 2),
    ("verify-bad-goal-meta", ["verify", "{badgoal}"], "damaged plan file (goal 'x' should be a finite number", 2),
    # --- plot, view, report
    ("plot-garbage", ["plot", "{garbage}", "--out", "{tmp}/figs"], "not a readable plan file", 2),
    ("plot-out-is-file", ["plot", "{good}", "--out", "{a_file}"], "exists and is not a folder", 2),
    ("plot-bad-format", ["plot", "{good}", "--out", "{tmp}/figs", "--format", "gif"], "--format gif: choose from", 2),
    ("view-missing", ["view", "{tmp}/nope.npz", "--out", "{tmp}/v.html"], "plan file not found", 2),
    ("view-out-folder", ["view", "{good}", "--out", "{tmp}"], "is a folder", 2),
    ("view-out-suffix", ["view", "{good}", "--out", "{tmp}/v.png"], "expected a file name ending in .html", 2),
    ("view-out-under-file", ["view", "{good}", "--out", "{a_file}/v.html"], "is not a folder", 2),
    ("view-out-missing-folder", ["view", "{good}", "--out", "{tmp}/nowhere/v.html"], "does not exist; create it first", 2),
    ("plot-out-missing-parent", ["plot", "{good}", "--out", "{tmp}/nowhere/figs"], "does not exist; create it first", 2),
    ("view-force-scale", ["view", "{good}", "--out", "{tmp}/v.html", "--force-scale", "0"], "--force-scale 0.0: must be positive", 2),
    ("view-triangles", ["view", "{good}", "--out", "{tmp}/v.html", "--triangles", "10"], "--triangles 10: must be at least 100", 2),
    ("report-truncated", ["report", "{truncated}", "--out", "{tmp}/r.html"], "damaged or truncated", 2),
    ("report-out-under-file", ["report", "{good}", "--out", "{a_file}/r.html"], "is not a folder", 2),
    # --- simulate (the checks before MuJoCo is needed)
    ("simulate-missing", ["simulate", "{tmp}/nope.npz"], "plan file not found", 2),
    ("polish-negative-clearance", ["polish", "{good}", "--out", "{tmp}/p.npz", "--swing-clearance", "-0.1"], "--swing-clearance must be ≥ 0 m", 2),
    ("simulate-video-suffix", ["simulate", "{good}", "--video", "{tmp}/v.avi"], "v.avi: must end in .mp4 or .gif", 2),
    ("simulate-video-no-folder", ["simulate", "{good}", "--video", "{tmp}/nowhere/v.gif"], "does not exist; create it first", 2),
    ("simulate-video-under-file", ["simulate", "{good}", "--video", "{a_file}/v.gif"], "is not a folder", 2),
    ("simulate-video-unwritable", ["simulate", "{good}", "--video", "/proc/v.gif"], "cannot write video /proc/v.gif", 2),
    ("simulate-robot-without-model", ["simulate", "{good_custom}"], "robot 'custom_quadruped' names no URDF", 2),
    ("simulate-no-standing-pose", ["simulate", "{no_standing_pose}"], "robot 'tall_go1' has no standing pose by inverse kinematics: --base-height 2 m: foot LH cannot reach the ground", 2),
    ("polish-missing", ["polish", "{tmp}/nope.npz", "--out", "{tmp}/p.npz"], "plan file not found", 2),
    ("polish-out-suffix", ["polish", "{good}", "--out", "{tmp}/p.txt"], ".npz", 2),
    ("simulate-bad-settings", ["simulate", "{good}", "--settings", "{sim_bad}"], "sim_bad.toml", 2),
    # --- robot import (the checks before the URDF is read)
    ("robot-import-mu-zero", ["robot", "import", "anymal_c", "--out", "{tmp}/r.toml", "--mu", "0"], "--mu must be positive", 2),
    ("robot-import-mu-nan", ["robot", "import", "anymal_c", "--out", "{tmp}/r.toml", "--mu", "nan"], "--mu must be positive, got nan", 2),
    # --- config
    ("config-neither", ["config"], "give either --defaults", 2),
    ("config-both", ["config", "--defaults", "--config", "{cfg_nan}"], "give either --defaults", 2),
    ("config-checks-the-file", ["config", "--config", "{cfg_unknown_key}"], "did you mean 'solver.max_iterations'?", 2),
    # --- batch
    ("batch-missing-goals", ["batch", "{tmp}/nope.csv", "--out", "{tmp}/b"], "goal list not found", 2),
    ("batch-out-missing-parent", ["batch", "{goals_csv}", "--out", "{tmp}/nowhere/runs"], "does not exist; create it first", 2),
    ("batch-not-a-goal-list", ["batch", "{garbage}", "--out", "{tmp}/b"], "goal list must be a .csv or .toml file", 2),
]


def _sim_available() -> bool:
    try:
        import ciplan.sim  # noqa: F401
    except Exception:
        return False
    return True


@pytest.fixture
def no_solves(monkeypatch):
    """Any case that reached a solve would be a bug in the case (and slow): fail instead."""
    def tripwire(*args, **kwargs):
        raise AssertionError("a bad-input case reached the solver")

    monkeypatch.setattr(ciplan.pipeline, "discover", tripwire)
    monkeypatch.setattr(ciplan.pipeline, "refine", tripwire)


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``ciplan ARGV`` run in-process through ``main``."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    captured = capsys.readouterr()
    code = exit_info.value.code
    return (0 if code is None else int(code)), captured.out, captured.err


@pytest.mark.parametrize("argv, fragment, code", [case[1:] for case in CASES],
                         ids=[case[0] for case in CASES])
def test_bad_input_gives_one_line_and_exit_code(argv, fragment, code, files, capsys, no_solves,
                                                monkeypatch):
    if argv[0] == "simulate" and not _sim_available():
        pytest.skip("the sim extra is not installed")
    monkeypatch.chdir(files["tmp"])
    argv = [arg.format(**files) for arg in argv]
    before = sorted(p.name for p in files["tmp"].iterdir())
    exit_code, _, err = run_cli(argv, capsys)
    assert exit_code == code, err
    assert fragment in err, err
    assert NO_TRACEBACK not in err
    assert "allow_pickle" not in err and "Errno" not in err
    assert err.strip().count("\n") == 0, err
    assert err.startswith("error: "), err
    assert sorted(p.name for p in files["tmp"].iterdir()) == before, "an output was written"


def test_every_command_is_covered():
    """Each command of the app has at least one bad-input case above."""
    import typer.main

    from ciplan.cli import app

    group = typer.main.get_command(app)
    names = set(group.list_commands(None)) - {"robots"}  # 'robots' takes no input
    names = {"robot import" if name == "robot" else name for name in names}
    covered = {" ".join(case[1][:2]) if case[1][0] == "robot" else case[1][0] for case in CASES}
    assert names <= covered, names - covered


def test_robots_command_runs(capsys):
    code, out, err = run_cli(["robots"], capsys)
    assert code == 0, err
    assert "anymal_c" in out


def test_robot_file_error_shows_the_value(files, capsys):
    _, _, err = run_cli(["plan", "--robot", str(files["robot_mu0"])], capsys)
    assert "(got 0.0)" in err


def test_debug_shows_the_traceback(capsys):
    """``ciplan --debug ...`` re-raises the error (Python prints the traceback)."""
    with pytest.raises(InputError, match="unknown robot 'spot'"):
        main(["--debug", "plan", "--robot", "spot"])


def test_unexpected_error_is_one_line_pointing_to_debug(monkeypatch, files, capsys):
    """A bug (an exception that is not the project's) still gives one line, exit code 1."""
    plan_module = importlib.import_module("ciplan.plan")  # ciplan.plan is also a function

    def broken(path):
        raise ZeroDivisionError("something internal")

    monkeypatch.setattr(plan_module, "load_plan", broken)
    code, _, err = run_cli(["verify", str(files["good"])], capsys)
    assert code == 1
    assert err.startswith("internal error: ZeroDivisionError: something internal")
    assert "--debug" in err and err.strip().count("\n") == 0


def test_unanticipated_os_error_is_one_line(monkeypatch, files, capsys):
    """E.g. a permission error where no command checks for one (root can read anything, so the
    unreadable file is simulated)."""
    plan_module = importlib.import_module("ciplan.plan")  # ciplan.plan is also a function

    def unreadable(path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(plan_module, "load_plan", unreadable)
    code, _, err = run_cli(["verify", str(files["good"])], capsys)
    assert code == 2
    assert err.strip() == f"error: cannot access {files['good']}: permission denied"


def test_unreadable_config_file(files, tmp_path, capsys, no_solves):
    config = tmp_path / "secret.toml"
    config.write_text("[solver]\n")
    config.chmod(0)
    if os.access(config, os.R_OK):
        pytest.skip("running as root: every file is readable")
    code, _, err = run_cli(["plan", "--config", str(config)], capsys)
    assert code == 2 and "cannot read it" in err


def test_verify_passes_on_a_good_plan(files, capsys):
    code, out, err = run_cli(["verify", str(files["good"])], capsys)
    assert code == 0, out + err


# --- Ctrl-C --------------------------------------------------------------------------------

def test_ctrl_c_in_plan_exits_130_with_one_line(monkeypatch, tmp_path, capsys):
    """KeyboardInterrupt inside the plan command: exit code 130, one line, no file."""
    def interrupted_plan(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ciplan.pipeline.Planner, "plan", interrupted_plan)
    out = tmp_path / "plan.npz"
    code, _, err = run_cli(["plan", "--out", str(out)], capsys)
    assert code == 130
    assert err.strip() == "interrupted (Ctrl-C): no output file was written or changed"
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_swallowed_by_the_solver_still_stops_the_plan(monkeypatch, tmp_path, capsys):
    """CasADi turns a Ctrl-C inside IPOPT into a failed solve; the planner's one Ctrl-C
    mechanism must still stop the plan at its next solve (not run the remaining stages), and
    the plan command report the interruption."""
    from ciplan.transcription.nlp import NLPBuilder

    stages_started = []

    def plan_once_with_swallowing_solver(self, *args):
        stages_started.append("MD preliminary")
        try:  # what CasADi does: the handler raises inside the solve, the solve "fails"
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)
        except KeyboardInterrupt:
            pass
        builder = NLPBuilder()  # the next solve, a real (tiny) one: must raise
        x = builder.variable("x", 1)
        builder.cost("square", (x - 1) ** 2)
        builder.build()
        builder.solve("MD main", {}, monitor=self.monitor)
        stages_started.append("MD main")
        raise SolveError("MD main: did not converge")

    monkeypatch.setattr(ciplan.pipeline.Planner, "_plan_once", plan_once_with_swallowing_solver)
    # a terminal user's Ctrl-C: under `nohup ... &` the suite starts with SIGINT ignored, which
    # the planner respects (it installs no handler then), so give the test a terminal's handler
    inherited = signal.getsignal(signal.SIGINT)
    if inherited is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        handler_before = signal.getsignal(signal.SIGINT)
        code, _, err = run_cli(["plan", "--out", str(tmp_path / "plan.npz")], capsys)
        handler_after = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, inherited)
    assert code == 130, err
    assert stages_started == ["MD preliminary"]
    assert err.strip() == "interrupted (Ctrl-C): no output file was written or changed"
    assert handler_after is handler_before  # the planner restored the handler it found


def test_ctrl_c_in_other_commands_exits_130(monkeypatch, files, capsys):
    plan_module = importlib.import_module("ciplan.plan")  # ciplan.plan is also a function

    def interrupted(path):
        raise KeyboardInterrupt

    monkeypatch.setattr(plan_module, "load_plan", interrupted)
    for argv in (["verify", str(files["good"])],
                 ["view", str(files["good"]), "--out", str(files["tmp"] / "never.html")]):
        code, _, err = run_cli(argv, capsys)
        assert code == 130, argv
        assert err.strip().startswith("interrupted (Ctrl-C)")
    assert not (files["tmp"] / "never.html").exists()


@pytest.mark.slow
def test_sigint_during_a_real_solve(tmp_path):
    """The real thing: SIGINT to ``ciplan plan`` while IPOPT runs (about 20 s)."""
    out = tmp_path / "plan.npz"
    process = subprocess.Popen(
        [sys.executable, "-m", "ciplan.cli", "plan", "--goal", "0.5", "0", "--horizon", "1.5",
         "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # wait until a solve has started (the progress lines go to stdout)
    seen = ""
    deadline = time.monotonic() + 120
    while "solving" not in seen and time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        seen += line
    time.sleep(2.0)
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    assert process.returncode == 130, err
    lines = [line for line in err.splitlines() if "KeyboardInterruptException" not in line]
    assert lines == ["interrupted (Ctrl-C): no output file was written or changed"], err
    assert list(tmp_path.iterdir()) == []


# --- library errors are the project's own -----------------------------------------------------

def test_error_types():
    assert issubclass(OutputError, InputError) and OutputError.exit_code == 2
    assert issubclass(SolveError, CiplanError) and SolveError.exit_code == 1


def test_load_plan_messages_name_the_file(files):
    for name in ("garbage", "truncated", "empty", "newer", "pickled"):
        with pytest.raises(CiplanError, match=str(files[name].name)):
            load_plan(files[name])


# --- atomic writes ----------------------------------------------------------------------------

def test_atomic_write_refuses_folders_and_file_parents(tmp_path):
    from ciplan._atomic import atomic_path, check_writable, write_text_atomic

    (tmp_path / "a_file").write_text("x")
    for target, fragment in ((tmp_path, "is a folder"),
                             (tmp_path / "a_file" / "out.txt", "is not a folder")):
        with pytest.raises(OutputError, match=fragment):
            write_text_atomic(target, "data")
        with pytest.raises(OutputError, match=fragment):
            check_writable(target)
    with pytest.raises(OutputError, match="is not a folder"):
        with atomic_path(tmp_path / "a_file" / "deeper" / "out.txt"):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux /proc")
def test_special_folder_refusing_files_is_caught_up_front(capsys, no_solves):
    from ciplan._atomic import check_writable

    with pytest.raises(OutputError, match="cannot write"):
        check_writable("/proc/plan.npz")
    code, _, err = run_cli(["plan", "--out", "/proc/plan.npz"], capsys)
    assert code == 2 and err.startswith("error: cannot write plan file /proc/plan.npz")


@pytest.mark.parametrize("failure", [RuntimeError("writer failed"), KeyboardInterrupt()])
def test_failed_or_interrupted_write_keeps_the_old_file(tmp_path, failure):
    from ciplan._atomic import atomic_path

    target = tmp_path / "plan.npz"
    target.write_bytes(b"old")
    with pytest.raises(type(failure)):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half of the new")
            raise failure
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.npz"]


def test_atomic_write_keeps_or_sets_usual_permissions(tmp_path):
    from ciplan._atomic import write_text_atomic

    existing = tmp_path / "kept.html"
    existing.write_text("old")
    existing.chmod(0o640)
    write_text_atomic(existing, "new")
    assert existing.stat().st_mode & 0o777 == 0o640
    fresh = tmp_path / "sub" / "fresh.html"
    write_text_atomic(fresh, "é ünïcode")
    mask = os.umask(0o022)
    os.umask(mask)
    assert fresh.stat().st_mode & 0o777 == 0o666 & ~mask
    assert fresh.read_text(encoding="utf-8") == "é ünïcode"


def test_goal_takes_an_optional_yaw():
    """`--goal X Y YAW` is `--goal X Y --yaw YAW` (a yaw given both ways: see CASES)."""
    from ciplan.cli import _goal_yaw_as_option

    assert _goal_yaw_as_option(["plan", "--goal", "1", "-0.5", "-1.2", "--horizon", "2"]) == [
        "plan", "--goal", "1", "-0.5", "--yaw", "-1.2", "--horizon", "2"]
    assert _goal_yaw_as_option(["plan", "--goal", "1", "0", "--horizon", "2"]) == [
        "plan", "--goal", "1", "0", "--horizon", "2"]
