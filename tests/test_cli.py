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
