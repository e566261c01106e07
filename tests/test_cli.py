"""The command line as a new user meets it: missing extras, settings reference, output paths,
80-column output, flags and suggestions (issue "a user's first hour")."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from ciplan.testing import standing_plan


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    return standing_plan("anymal_c", horizon=0.4).save(
        tmp_path_factory.mktemp("plans") / "standing.npz")


def run_without(modules: list[str], argv: list[str], cwd) -> subprocess.CompletedProcess:
    """``ciplan ARGV`` in a fresh interpreter where importing ``modules`` fails exactly as it
    does when their package is not installed (``ModuleNotFoundError``)."""
    script = textwrap.dedent(f"""
        import sys
        for name in {modules!r}:
            sys.modules[name] = None  # import raises ModuleNotFoundError, as when absent
        from ciplan.cli import main
        main({argv!r})
    """)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.mark.parametrize("argv, modules, extra", [
    (["view", "{plan}", "--out", "v.html"], ["plotly"], "viz"),
    (["report", "{plan}", "--out", "r.html"], ["plotly"], "viz"),
    (["simulate", "{plan}"], ["mujoco"], "sim"),
    (["batch", "goals.csv", "--out", "runs"], ["distributed"], "dask"),
    (["robot", "import", "anymal_c", "--out", "r.toml"], ["pinocchio"], "robots"),
    (["plan", "--simulate"], ["mujoco"], "sim"),
    (["plan", "--report", "r.html"], ["plotly"], "viz"),
    (["polish", "{plan}", "--out", "p.npz"], ["mujoco"], "sim"),
    (["plan", "--polish"], ["pinocchio"], "sim"),
])
def test_missing_extra_is_bad_input_naming_the_extra(argv, modules, extra, plan_file, tmp_path):
    (tmp_path / "goals.csv").write_text("x,y\n0.5,0\n")
    argv = [arg.format(plan=plan_file) for arg in argv]
    result = run_without(modules, argv, tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert f"needs the '{extra}' extra ({modules[0]} is not installed)" in lines[0]
    assert f"pip install 'ciplan[{extra}]'" in lines[0]
    assert "internal error" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["goals.csv"], "an output was written"


def test_an_unanticipated_missing_extra_is_still_bad_input():
    """A module of an extra missing deeper down than the commands check is the same error."""
    from ciplan.cli import _unexpected_error_line

    line = _unexpected_error_line(ModuleNotFoundError("No module named 'plotly'", name="plotly"))
    assert line.startswith("error: ") and "'viz' extra" in line
    line = _unexpected_error_line(ModuleNotFoundError("No module named 'zzz'", name="zzz"))
    assert line.startswith("internal error: ")


# --- the settings reference ---------------------------------------------------------------


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``ciplan ARGV`` run in-process through ``main``."""
    from ciplan.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    captured = capsys.readouterr()
    return int(exit_info.value.code or 0), captured.out, captured.err


def test_config_defaults_round_trips_through_config(tmp_path, capsys):
    from ciplan.settings import PlannerSettings, load_settings

    code, text, _ = run_cli(["config", "--defaults"], capsys)
    assert code == 0
    path = tmp_path / "settings.toml"
    path.write_text(text)
    assert load_settings(path) == PlannerSettings()
    code, again, _ = run_cli(["config", "--config", str(path)], capsys)
    assert code == 0 and again == text
    # every setting is there, each with a comment, and the lines fit 80 columns
    for table in ("discovery", "refinement", "solver"):
        names = PlannerSettings.model_fields[table].annotation.model_fields
        assert f"[{table}]" in text
        for name in names:
            line = text.index(f"\n{name} = ", text.index(f"[{table}]"))
            assert text[:line].rstrip().splitlines()[-1].startswith("# ")
    assert max(len(line) for line in text.splitlines()) <= 80


def test_config_of_a_file_shows_its_values_and_round_trips(tmp_path, capsys):
    from ciplan.settings import load_settings

    path = tmp_path / "mine.toml"
    path.write_text('[solver]\nmax_iterations = 77\n[discovery]\nw_contact = [1.0, 2.0]\n'
                    '[refinement]\nmode_init = "half"\n')
    code, text, _ = run_cli(["config", "--config", str(path)], capsys)
    assert code == 0
    assert "\nmax_iterations = 77\n" in text and "\nw_contact = [1.0, 2.0]\n" in text
    (tmp_path / "dumped.toml").write_text(text)
    assert load_settings(tmp_path / "dumped.toml") == load_settings(path)


def test_docs_settings_md_is_current(capsys):
    """docs/settings.md is the output of ``ciplan config --defaults --markdown``."""
    from pathlib import Path

    code, text, _ = run_cli(["config", "--defaults", "--markdown"], capsys)
    assert code == 0
    committed = Path(__file__).parents[1] / "docs" / "settings.md"
    assert committed.read_text() == text, (
        "docs/settings.md is stale: regenerate it with "
        "'ciplan config --defaults --markdown > docs/settings.md'")
    assert "| `max_iterations` | `3000` |" in text


@pytest.mark.parametrize("key, suggestion", [
    ("solver.max_iteration", "solver.max_iterations"),
    ("discovery.knot_intervall", "discovery.knot_interval"),
    ("refinment.dt", "refinement"),
])
def test_unknown_settings_key_suggests_the_closest(key, suggestion):
    from ciplan.errors import InputError
    from ciplan.settings import settings_from_dict

    table, _, name = key.partition(".")
    with pytest.raises(InputError, match=f"did you mean '{suggestion}'"):
        settings_from_dict({table: {name: 1}})


@pytest.mark.parametrize("key, new_key", [
    ("discovery.w_terminal", "costs.w_terminal"),
    ("discovery.swing_height", "costs.swing_height"),
])
def test_a_moved_settings_key_names_its_new_place(key, new_key):
    from ciplan.errors import InputError
    from ciplan.settings import settings_from_dict

    table, _, name = key.partition(".")
    with pytest.raises(InputError, match=f"unknown key '{key}' \\(moved to '{new_key}'\\)"):
        settings_from_dict({table: {name: 1.0}})
    new_table, _, new_name = new_key.partition(".")
    assert getattr(getattr(settings_from_dict({new_table: {new_name: 1.0}}), new_table),
                   new_name) == 1.0


def test_batch_cluster_has_no_dashboard_and_no_port_warning():
    """A second cluster on the machine (port 8787 taken) starts without a warning."""
    import socket
    import warnings

    pytest.importorskip("distributed")
    from ciplan.batch import start_local_cluster

    with socket.socket() as taken:
        taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            taken.bind(("127.0.0.1", 8787))
        except OSError:
            pass  # already taken by someone else: the same situation
        taken.listen()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            cluster = start_local_cluster(1)
            try:
                page = _http_status(f"http://127.0.0.1:{cluster.scheduler.http_server.port}"
                                    "/status")
            finally:
                cluster.close()
    assert not [w for w in caught if "already in use" in str(w.message)]
    assert page == 404, "the dashboard's status page is served"


def _http_status(url: str) -> int:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as error:
        return error.code


# --- the plan command: attempts, --json, --quiet, 80 columns -----------------------------

TESTS = __import__("pathlib").Path(__file__).parent


def test_every_attempt_is_kept_in_the_plan_and_shown(monkeypatch, tmp_path, capsys):
    import fake_planner

    from ciplan.plan import load_plan

    starts = fake_planner.install(monkeypatch.setattr, failing={0})
    out = tmp_path / "plan.npz"
    code, stdout, err = run_cli(["plan", "--out", str(out)], capsys)
    assert code == 0, err
    assert starts == ["discovery", "periodic"]
    attempts = load_plan(out).attempts
    assert [a["status"] for a in attempts] == ["failed_verification", "verified"]
    assert [a["start"] for a in attempts] == ["discovery", "periodic"]
    assert "dynamics" in [check["name"] for check in attempts[0]["failed_checks"]]
    assert attempts[1]["failed_checks"] == []
    assert all(a["stages"] and a["verdict"] for a in attempts)
    assert "attempt 1: MD → MR, seed 0: failed verification" in stdout
    assert "attempt 2: MR from the periodic guess, seed 0: verified" in stdout


def test_a_failed_plan_names_each_attempts_checks_and_what_to_try(monkeypatch, tmp_path,
                                                                   capsys):
    import fake_planner

    from ciplan.plan import load_plan

    fake_planner.install(monkeypatch.setattr, failing={0, 1})
    out = tmp_path / "plan.npz"
    code, _, err = run_cli(["plan", "--out", str(out), "--save-infeasible"], capsys)
    assert code == 1
    assert "plan FAILED verification after 2 attempts; saved anyway" in err
    assert "attempt 1: MD → MR, seed 0: failed verification: dynamics" in err
    assert "attempt 2: MR from the periodic guess, seed 0: failed verification: dynamics" in err
    assert "try: a longer --horizon (now 2 s), another --seed" in err
    assert len(load_plan(out).attempts) == 2


def test_retry_progress_names_the_failed_checks(monkeypatch):
    import fake_planner

    import ciplan

    fake_planner.install(monkeypatch.setattr, failing={0})
    messages = []
    result = ciplan.plan((1.0, 0.0, 0.0), progress=messages.append)
    assert result.status == "verified" and len(result.attempts) == 2
    retry = [m for m in messages if m.startswith("retry 1/1")]
    assert retry and "dynamics" in retry[0] and "now periodic start" in retry[0]


def test_plan_json_and_quiet(monkeypatch, tmp_path, capsys):
    import json

    import fake_planner

    fake_planner.install(monkeypatch.setattr, failing=set())
    code, stdout, _ = run_cli(["plan", "--json", "--out", str(tmp_path / "a.npz")], capsys)
    assert code == 0
    outcome = json.loads(stdout)
    assert outcome["status"] == "verified" and outcome["plan_file"] == str(tmp_path / "a.npz")
    assert outcome["verification"]["passed"] is True and len(outcome["attempts"]) == 1
    code, stdout, _ = run_cli(["plan", "-q", "--out", str(tmp_path / "b.npz")], capsys)
    assert code == 0
    assert stdout.strip().splitlines() == [f"verified plan written to {tmp_path / 'b.npz'}"]
    code, stdout, _ = run_cli(["plan", "-q", "--out", str(tmp_path / "b.npz")], capsys)
    assert "(replacing the file that was there)" in stdout


def test_plan_and_verify_output_fits_80_columns(tmp_path):
    """In an 80-column terminal nothing is cut: the 'where' column and the stage names stay."""
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(TESTS)!r})
        import fake_planner
        fake_planner.install(setattr, failing={{0}})
        from ciplan.cli import main
        main(sys.argv[1:])
    """)
    env = {**__import__("os").environ, "COLUMNS": "80", "TERM": "xterm"}
    result = subprocess.run([sys.executable, "-c", script, "plan", "--out", "p.npz"],
                            capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    verify = subprocess.run([sys.executable, "-m", "ciplan.cli", "verify", "p.npz"],
                            capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    for text in (result.stdout, verify.stdout):
        lines = text.splitlines()
        assert max(len(line) for line in lines) <= 80, text
        assert "…" not in text, text
        header = next(line for line in lines if line.startswith("check "))
        assert header.split()[-1] == "where"
    assert "dynamics_collocation" in result.stdout and "[k=7]" in result.stdout
    assert "MR solve (periodic)" in result.stdout


def test_version_and_flags_take_no_value(capsys):
    import ciplan

    code, out, _ = run_cli(["--version"], capsys)
    assert code == 0 and out.strip() == f"ciplan {ciplan.__version__}"
    for command in (["plan"], ["verify"], ["simulate"], ["config"], ["batch"], ["view"],
                    ["robot", "import"]):
        code, out, _ = run_cli([*command, "--help"], capsys)
        assert code == 0
        assert "<bool>" not in out, out
        assert max(len(line) for line in out.splitlines()) <= 80, out


def test_placeholders_are_upper_case_words():
    """Every value an option or argument takes is shown as an upper-case word (PLAN, FILE)."""
    import re

    import typer.main

    from ciplan.cli import app

    group = typer.main.get_command(app)
    commands = [group.get_command(None, name) for name in group.list_commands(None)]
    commands += [sub for command in commands if hasattr(command, "list_commands")
                 for sub in (command.get_command(None, n) for n in command.list_commands(None))]
    for command in commands:
        for param in command.params:
            if getattr(param, "is_flag", False) or param.name == "help":
                continue
            assert param.metavar and re.fullmatch(r"[A-Z][A-Z0-9_ |\[\]]*", param.metavar), (
                command.name, param.name, param.metavar)


# --- the Python API's progress ------------------------------------------------------------


def test_python_api_progress_goes_through_logging_and_can_be_off(monkeypatch, caplog, capsys):
    import logging

    import fake_planner

    import ciplan

    fake_planner.install(monkeypatch.setattr, failing={0})
    with caplog.at_level(logging.INFO, logger="ciplan"):
        ciplan.plan((1.0, 0.0, 0.0))
    messages = [r.getMessage() for r in caplog.records if r.name == "ciplan"]
    assert any(m.startswith("retry 1/1: the plan failed verification (dynamics") for m in messages)
    caplog.clear()
    fake_planner.install(monkeypatch.setattr, failing={0})
    with caplog.at_level(logging.INFO, logger="ciplan"):
        ciplan.plan((1.0, 0.0, 0.0), progress=False)
    assert not [r for r in caplog.records if r.name == "ciplan"]
    assert "retry" not in capsys.readouterr().err


def test_python_api_progress_is_shown_without_logging_set_up(tmp_path):
    """A script or notebook that never configured logging still sees the progress."""
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(TESTS)!r})
        import fake_planner, ciplan
        fake_planner.install(setattr, failing={{0}})
        ciplan.plan((1.0, 0.0, 0.0))
        fake_planner.install(setattr, failing={{0}})
        print("silent from here", file=sys.stderr)
        ciplan.plan((1.0, 0.0, 0.0), progress=False)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    shown, silent = result.stderr.split("silent from here")
    assert "ciplan: retry 1/1: the plan failed verification" in shown
    assert "retry" not in silent


# --- documents that must match the code ---------------------------------------------------

DOCS = TESTS.parent / "docs"


def test_plan_format_reader_reads_a_plan(tmp_path):
    """The NumPy-only reader of docs/plan-format.md, run as written, on a saved plan."""
    import re

    import numpy as np

    from ciplan.plan import FORMAT_VERSION, JOINT_FIELDS, load_plan

    text = (DOCS / "plan-format.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len([line for line in code.splitlines() if line.strip()]) <= 12
    namespace: dict = {}
    exec(compile(code, "plan-format.md", "exec"), namespace)  # noqa: S102 - our own document
    path = standing_plan("anymal_c", horizon=0.4).save(tmp_path / "p.npz")
    arrays, meta = namespace["read_plan"](path)
    plan = load_plan(path)
    for name in ("t", "base_position", "foot_force", "contact"):
        np.testing.assert_array_equal(arrays[name], getattr(plan, name))
    assert meta["goal"] == plan.goal and meta["format_version"] == FORMAT_VERSION
    polished_only = set(JOINT_FIELDS)  # a standing plan is not polished
    documented = set(re.findall(r"^\| `(\w+)` \| \(", text, re.M))
    assert documented == set(arrays) | polished_only, (
        "the array table of docs/plan-format.md is stale")
    keys = set(re.findall(r"^\| `(\w+)` \| (?:string|integer|object|list) \|", text, re.M))
    assert keys == set(meta) | {"joint_names"}, "the meta table of docs/plan-format.md is stale"


def test_docs_robots_table_is_the_robot_files(capsys):
    """docs/robots.md shows the robot files' numbers (it said 1.00 m/s for ANYmal C's 1.63)."""
    code, table, _ = run_cli(["robots", "--markdown"], capsys)
    assert code == 0
    assert table in (DOCS / "robots.md").read_text(), (
        "docs/robots.md is stale: paste the output of 'ciplan robots --markdown'")
    assert "| `anymal_c` | ANYbotics ANYmal C | 52.13 |" in table and "1.63 / 0.81" in table


def test_readme_lists_every_command_with_its_extra_and_document():
    """The README's "What you can do" table has a row for each command of the app (it had
    none for 'ciplan polish'), each naming an extra of pyproject.toml (or none) and linking
    documents that exist."""
    import re
    import tomllib

    import typer.main

    from ciplan.cli import app

    readme = (TESTS.parent / "README.md").read_text()
    section = readme.split("## What you can do", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| `ciplan ")]
    listed = {re.match(r"\| `ciplan ([a-z]+(?: import)?)", row).group(1) for row in rows}
    group = typer.main.get_command(app)
    names = {"robot import" if name == "robot" else name for name in group.list_commands(None)}
    assert listed == names, (names - listed, listed - names)
    extras = tomllib.loads((TESTS.parent / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    for row in rows:
        extra = row.split("|")[3].strip()
        assert extra == "—" or extra.strip("`") in extras, row
        links = re.findall(r"\]\(([^)]+)\)", row)
        assert links and all((TESTS.parent / link).is_file() for link in links), row


def test_report_shows_every_attempt(monkeypatch):
    pytest.importorskip("plotly")
    import fake_planner

    import ciplan
    from ciplan.viz.report import report_html

    fake_planner.install(monkeypatch.setattr, failing={0})
    page = report_html(ciplan.plan((1.0, 0.0, 0.0), progress=False))
    assert "<h2>Attempts</h2>" in page and "Stages of attempt 1" in page
    assert "failed_verification" in page and "dynamics" in page
    assert "MR solve (discovery)" in page  # the first attempt's stages are kept


# --- the simulation video -----------------------------------------------------------------


@pytest.mark.sim
def test_simulate_writes_the_video_format_asked_for_and_nothing_else(plan_file, tmp_path,
                                                                     capsys):
    """An .mp4 is an MP4 (not a GIF beside it), and another file of the same stem is kept."""
    pytest.importorskip("ciplan.sim")  # first: it picks MuJoCo's OpenGL backend
    pytest.importorskip("mujoco")
    (tmp_path / "out.gif").write_bytes(b"someone else's GIF")
    settings = tmp_path / "sim.toml"
    settings.write_text("settle_time = 0.0\nvideo_width = 160\nvideo_height = 120\n")
    code, out, err = run_cli(["simulate", str(plan_file), "--video", str(tmp_path / "out.mp4"),
                              "--settings", str(settings), "--json"], capsys)
    assert code == 0, err
    assert (tmp_path / "out.gif").read_bytes() == b"someone else's GIF"
    import json

    report = json.loads(out)
    if report["video"] is None:
        pytest.skip(f"no OpenGL here: {report['rendering']}")
    assert (tmp_path / "out.mp4").read_bytes()[4:8] == b"ftyp"  # an MP4 container
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.gif", "out.mp4", "sim.toml"]


def test_simulate_checks_the_video_before_the_simulation(plan_file, tmp_path, capsys,
                                                         monkeypatch):
    """An unwritable or unsupported video path ends the command before MuJoCo runs."""
    pytest.importorskip("ciplan.sim")
    import ciplan.sim.run

    def tripwire(*args, **kwargs):
        raise AssertionError("the simulation ran")

    monkeypatch.setattr(ciplan.sim.run, "load_models", tripwire)
    for video, message in (("/proc/out.gif", "cannot write video"),
                           (str(tmp_path / "out.avi"), "must end in .mp4 or .gif"),
                           (str(tmp_path / "no" / "out.gif"), "does not exist")):
        code, _, err = run_cli(["simulate", str(plan_file), "--video", video], capsys)
        assert code == 2 and message in err, err


def test_base_install_plans_verifies_and_plots_without_any_extra(tmp_path):
    """The quick start's path needs no extra: plan (a quick fixed trot), verify, plot."""
    from ciplan.extras import EXTRA_MODULES

    absent = sorted({module for modules in EXTRA_MODULES.values() for module in modules})
    for argv in (["plan", "--goal", "0.3", "0", "--horizon", "1", "--gait", "trot", "-q"],
                 ["verify", "plan.npz", "-q"], ["plot", "plan.npz", "--format", "png"],
                 ["robots"], ["config", "--defaults"]):
        result = run_without(absent, argv, tmp_path)
        assert result.returncode == 0, (argv, result.stderr)
    assert (tmp_path / "plan.npz").is_file() and list((tmp_path / "figures").glob("*.png"))
