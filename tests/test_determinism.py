"""Determinism: the same goal, settings and seed give the same plan on the same machine.

IPOPT with MUMPS is deterministic for a fixed number of threads, but the number of OpenMP
threads changes the result (measured: a different local solution, 43 against 70 IPOPT
iterations, with ``OMP_NUM_THREADS=1`` against the default on a 2-core machine), so a
fresh process is compared with the same environment as this one, and two fresh processes
with ``OMP_NUM_THREADS=1`` with each other; see docs/errors.md. The fixed-gait path (no
discovery stage) keeps this fast: about 3 s per plan.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ciplan.plan import TRAJECTORY_FIELDS, load_plan

GOAL = (0.3, 0.0, 0.0)
HORIZON = 1.0

SCRIPT = textwrap.dedent(f"""
    import sys
    from ciplan.pipeline import plan
    from ciplan.refinement.modes import trot_schedule
    from ciplan.robots import load_robot
    from ciplan.settings import PlannerSettings

    robot = load_robot("anymal_c")
    dt = PlannerSettings().refinement.dt
    modes = trot_schedule(round({HORIZON} / dt), dt, robot)
    plan({GOAL!r}, horizon={HORIZON}, modes=modes, seed=0).save(sys.argv[1])
""")


def _plan():
    from ciplan.pipeline import plan
    from ciplan.refinement.modes import trot_schedule
    from ciplan.robots import load_robot
    from ciplan.settings import PlannerSettings

    robot = load_robot("anymal_c")
    dt = PlannerSettings().refinement.dt
    modes = trot_schedule(round(HORIZON / dt), dt, robot)
    return plan(GOAL, horizon=HORIZON, modes=modes, seed=0)


def _assert_same(a, b) -> None:
    assert a.status == b.status
    for name in ("t",) + TRAJECTORY_FIELDS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-9,
                                   err_msg=name)
    assert [s["iterations"] for s in a.stages] == [s["iterations"] for s in b.stages]


@pytest.fixture(scope="module")
def first():
    return _plan()


def test_same_plan_twice_in_one_process(first):
    """The second run reuses the cached CasADi problem: same result."""
    _assert_same(first, _plan())


def _plan_in_subprocess(path, **env):
    result = subprocess.run([sys.executable, "-c", SCRIPT, str(path)],
                            env=dict(os.environ, **env), capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    return load_plan(path)


def test_same_plan_in_a_fresh_process(first, tmp_path):
    """Same environment (same thread count) as this process: the same plan."""
    _assert_same(first, _plan_in_subprocess(tmp_path / "plan.npz"))


def test_same_plan_in_fresh_processes_with_one_thread(tmp_path):
    one = _plan_in_subprocess(tmp_path / "a.npz", OMP_NUM_THREADS="1")
    _assert_same(one, _plan_in_subprocess(tmp_path / "b.npz", OMP_NUM_THREADS="1"))
