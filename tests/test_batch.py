"""Batch planning: goal lists and their validation, and batches on a LocalCluster on loopback
(2 worker processes) with a cheap stand-in planner: plans and index, resume, failures,
a worker killed mid-batch, the per-goal time limit. One test runs the real planner (fixed
trot gait, two short goals) through the command line."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from ciplan.batch import GoalSpec, load_goals, read_index, run_batch, start_local_cluster
from ciplan.errors import InputError, UnreachableGoalError
from ciplan.plan import load_plan

CIPLAN = [sys.executable, "-m", "ciplan.cli"]


class StandIn:
    """A picklable stand-in planner: a standing plan marked verified, in well under a second.

    Every call leaves a file in ``calls`` (one per attempt). Goals are picked by x:
    ``fail_x`` raises, ``reject_x`` fails verification, ``sleep_x`` sleeps for a minute,
    ``kill_once_x`` kills its own worker process on the first attempt (marker file),
    ``kill_always_x`` on every attempt, and x ≥ 50 is unreachable.
    """

    def __init__(self, calls: Path, fail_x=None, reject_x=None, sleep_x=None,
                 kill_once_x=None, kill_always_x=None):
        self.calls = Path(calls)
        self.fail_x, self.reject_x, self.sleep_x = fail_x, reject_x, sleep_x
        self.kill_once_x, self.kill_always_x = kill_once_x, kill_always_x

    def __call__(self, spec: GoalSpec):
        from ciplan.testing import standing_plan

        self.calls.mkdir(parents=True, exist_ok=True)
        (self.calls / f"{spec.id}.{os.getpid()}.{uuid.uuid4().hex}").touch()
        x = spec.goal.x
        if x == self.kill_once_x:
            marker = self.calls / f"killed-{spec.id}"
            if not marker.exists():
                marker.touch()
                os.kill(os.getpid(), signal.SIGKILL)
        if x == self.kill_always_x:
            os.kill(os.getpid(), signal.SIGKILL)
        if x == self.fail_x:
            raise RuntimeError("stand-in solver blew up")
        if x >= 50:
            raise UnreachableGoalError(f"goal ({x:g}, 0) m is too far")
        if x == self.sleep_x:
            time.sleep(60)
        plan = standing_plan(spec.robot, horizon=spec.goal.horizon, dt=0.1)
        passed = x != self.reject_x
        plan.status = "verified" if passed else "failed_verification"
        plan.verification = {
            "passed": passed, "summary": "PASS (stand-in)" if passed else "FAIL: goal_position",
            "checks": [{"name": "goal_position", "value": 0.01 if passed else 0.5,
                        "tolerance": 0.05, "unit": "m", "passed": passed, "where": "k=10"}],
            "gait": {"from_forces": {"feet": {"LH": {"switches": 2}, "RF": {"switches": 2}}}}}
        plan.stages = [{"stage": "MR", "name": "stand-in", "status": "Solve_Succeeded",
                        "iterations": 3, "build_time": 0.0, "solve_time": 0.01,
                        "max_violation": 1e-9}]
        return plan

    def calls_for(self, goal_id: str) -> int:
        return len(list(self.calls.glob(f"{goal_id}.*")))


def rows_for(xs, **extra) -> list[dict]:
    return [{"x": x, "y": 0.0, "yaw": 0.0, "horizon": 1.0, **extra} for x in xs]


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster (2 worker processes, loopback) shared by the batches below."""
    cluster = start_local_cluster(2)
    yield cluster.scheduler_address
    cluster.close()


def by_x(summary) -> dict[float, dict]:
    return {row["x"]: row for row in summary.rows}


# --- goal lists ------------------------------------------------------------------------------

def test_csv_goal_list(tmp_path):
    path = tmp_path / "goals.csv"
    path.write_text("x,y,yaw,horizon,robot,seed,gait,refinement.dt,config\n"
                    "0.5,0,0,2.0,anymal_c,0,trot,0.05,\n"
                    '0.5,0.2,,2.0,anymal_c,1,,,"{""solver.max_iterations"": 50}"\n'
                    "# a comment\n"
                    "0.7,,free,1.5,go1,2,discover,,\n")
    specs = load_goals(path)
    assert [s.row for s in specs] == [1, 2, 3]
    assert specs[0].settings.refinement.dt == 0.05 and specs[0].gait == "trot"
    assert specs[0].goal.yaw == 0.0 and specs[1].goal.yaw is None and specs[2].goal.yaw is None
    assert specs[1].settings.solver.max_iterations == 50 and specs[1].gait == "discover"
    assert specs[2].robot == "go1" and specs[2].goal.horizon == 1.5 and specs[2].seed == 2
    assert json.loads(specs[1].fields()["config"]) == {"solver": {"max_iterations": 50}}
    # ids: stable, distinct, independent of the row order
    assert len({s.id for s in specs}) == 3
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], lines[4], lines[2], lines[1]]) + "\n")
    assert {s.id for s in load_goals(path)} == {s.id for s in specs}
    # a different base config is a different goal
    assert load_goals(path, config=None)[0].id != load_goals(
        [{"x": 0.7, "y": 0, "yaw": "free", "horizon": 1.5, "robot": "go1", "seed": 2,
          "solver.tolerance": 1e-5}])[0].id


def test_toml_goal_list_and_grid(tmp_path):
    listed = tmp_path / "goals.toml"
    listed.write_text("[config]\nsolver = {max_iterations = 100}\n\n"
                      "[[goals]]\nx = 0.5\nyaw = 0.1\nconfig = {'refinement.dt' = 0.05}\n\n"
                      "[[goals]]\nx = 0.8\nid = 'long-one'\nhorizon = 3.0\n")
    first, second = load_goals(listed)
    assert first.settings.solver.max_iterations == 100 and first.settings.refinement.dt == 0.05
    assert second.id == "long-one" and second.goal.yaw is None and second.goal.horizon == 3.0

    grid = tmp_path / "grid.toml"
    grid.write_text("[grid]\nx = {start = 0.5, stop = 1.0, num = 3}\ny = [0.0, 0.2]\n"
                    "seed = {start = 0, stop = 1, num = 2}\nhorizon = 2.0\nrobot = 'anymal_c'\n"
                    "'refinement.dt' = [0.04, 0.05]\n")
    specs = load_goals(grid)
    assert len(specs) == 3 * 2 * 2 * 2
    assert sorted({s.goal.x for s in specs}) == [0.5, 0.75, 1.0]
    assert {s.seed for s in specs} == {0, 1} and all(isinstance(s.seed, int) for s in specs)
    assert {s.settings.refinement.dt for s in specs} == {0.04, 0.05}
    assert (specs[0].goal.x, specs[-1].goal.x) == (0.5, 1.0)  # first key outermost


@pytest.mark.parametrize("text, expected", [
    ("x,horizon\n0.5,2\n0.5,abc\n", "goals.csv row 2: field 'horizon': not a number"),
    ("x,horizon\n0.5,-1\n", "goals.csv row 1: field 'horizon'"),
    ("x,speed\n0.5,2\n", "goals.csv row 1: unknown field 'speed'"),
    ("x,robot\n0.5,anymal_z\n", "goals.csv row 1: field 'robot'"),
    ("x,refinement.dtt\n0.5,0.1\n", "goals.csv row 1: config: unknown key 'refinement.dtt' (did you mean 'refinement.dt'?)"),
    ("x,solver.max_iterations\n0.5,-3\n", "row 1: config: field 'solver.max_iterations'"),
    ("x,gait\n0.5,gallop\n", "goals.csv row 1: field 'gait'"),
    ("x,seed\n0.5,1.5\n", "goals.csv row 1: field 'seed': expected an integer"),
    ("x,yaw\n0.5,nan\n", "goals.csv row 1: field 'yaw'"),
    ("y\n0.5\n", "goals.csv row 1: field 'x' is required"),
    ("x,config\n0.5,{oops}\n", "goals.csv row 1: field 'config': not a JSON object"),
    ("x\n0.5\n0.6\n0.5\n", "goals.csv row 3: the same goal as goals.csv row 1"),
])
def test_bad_rows_name_row_and_field(tmp_path, text, expected):
    path = tmp_path / "goals.csv"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        load_goals(path)
    assert expected in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("text, expected", [
    ("[grid]\nx = {start = 0.5, stop = 1.0}\n", "grid.x: a range needs exactly the keys"),
    ("[grid]\nx = {start = 0.5, stop = 1.0, num = 0}\n", "grid.x: num must be"),
    ("[grid]\nx = [0.5, 1.0]\nhorizon = [2.0, 0.0]\n",
     "grid point 2 (x=0.5, horizon=0.0): field 'horizon'"),
    ("[[goals]]\nx = 0.5\n[grid]\nx = [1]\n", "either [[goals]] tables or one [grid]"),
    ("[[goals]]\nx = 0.5\n[[goals]]\nx = 'far'\n", "goals.toml goal 2: field 'x'"),
    ("[config]\nsolver = {tol = 1}\n[[goals]]\nx = 0.5\n", "config: unknown key 'solver.tol'"),
])
def test_bad_toml_goal_lists(tmp_path, text, expected):
    path = tmp_path / "goals.toml"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        load_goals(path)
    assert expected in str(error.value)


# --- batches with the stand-in planner -------------------------------------------------------

def test_batch_on_local_cluster_writes_plans_and_index(tmp_path):
    planner = StandIn(tmp_path / "calls")
    summary = run_batch(rows_for([0.1, 0.2, 0.3, 0.4]), tmp_path / "out", workers=2,
                        time_limit=60, planner=planner)
    assert summary.counts == {"verified": 4} and summary.workers == 2 and summary.skipped == 0
    index = read_index(tmp_path / "out")
    assert len(index) == 4 and {row["status"] for row in index} == {"verified"}
    with open(tmp_path / "out" / "index.csv", newline="") as handle:
        assert [row["id"] for row in csv.DictReader(handle)] == [row["id"] for row in index]
    for row in index:
        plan = load_plan(tmp_path / "out" / row["plan_path"])
        assert plan.status == "verified" and row["plan_path"] == f"plans/{row['id']}.npz"
        assert row["pid"] != os.getpid() and row["worker"].startswith("tcp://127.0.0.1:")
        assert row["worst_check"] == "goal_position" and row["gait_switches"] == 4
        assert row["worst_check_ratio"] == pytest.approx(0.2)
    assert sorted(row["row"] for row in index) == [1, 2, 3, 4]


def test_resume_redoes_only_missing_plans(tmp_path, cluster):
    out = tmp_path / "out"
    planner = StandIn(tmp_path / "calls")
    goals = rows_for([0.1, 0.2, 0.3])
    first = run_batch(goals, out, scheduler=cluster, planner=planner)
    assert first.counts == {"verified": 3}
    lost = first.rows[1]
    (out / lost["plan_path"]).unlink()
    again = run_batch(goals, out, scheduler=cluster, planner=planner)
    assert again.skipped == 2 and again.counts == {"verified": 3}
    assert [planner.calls_for(row["id"]) for row in first.rows] == [1, 2, 1]
    assert (out / lost["plan_path"]).is_file()
    # a third run does nothing; goals of another list in the same folder stay in the index
    third = run_batch(goals[:1], out, scheduler=cluster, planner=planner)
    assert third.skipped == 1 and len(read_index(out)) == 3


def test_interrupted_batch_keeps_what_it_did(tmp_path, cluster, monkeypatch):
    import ciplan.batch as batch

    out = tmp_path / "out"
    planner = StandIn(tmp_path / "calls")
    goals = rows_for([0.1, 0.2, 0.3, 0.4, 0.5])
    collect, seen = batch._collect, []

    def collect_then_interrupt(future, spec):
        if len(seen) == 2:
            raise KeyboardInterrupt
        seen.append(spec.id)
        return collect(future, spec)

    monkeypatch.setattr(batch, "_collect", collect_then_interrupt)
    with pytest.raises(batch.BatchInterrupted) as interrupt:
        run_batch(goals, out, scheduler=cluster, planner=planner)
    assert interrupt.value.summary.counts == {"verified": 2, "pending": 3}
    statuses = {row["id"]: row["status"] for row in read_index(out)}
    assert [statuses[goal_id] for goal_id in seen] == ["verified", "verified"]
    assert sorted(statuses.values()) == ["pending"] * 3 + ["verified"] * 2
    monkeypatch.setattr(batch, "_collect", collect)
    again = run_batch(goals, out, scheduler=cluster, planner=planner)
    assert again.skipped == 2 and again.counts == {"verified": 5}
    assert all(planner.calls_for(goal_id) == 1 for goal_id in seen)


def test_failures_are_recorded_and_redone(tmp_path, cluster):
    out = tmp_path / "out"
    planner = StandIn(tmp_path / "calls", fail_x=0.2, reject_x=0.3)
    summary = run_batch(rows_for([0.1, 0.2, 0.3, 99.0, 0.5]), out, scheduler=cluster,
                        planner=planner)
    rows = by_x(summary)
    assert {x: row["status"] for x, row in rows.items()} == {
        0.1: "verified", 0.2: "error", 0.3: "failed_verification", 99.0: "unreachable",
        0.5: "verified"}
    assert rows[0.2]["reason"] == "RuntimeError: stand-in solver blew up"
    assert "too far" in rows[99.0]["reason"]
    assert rows[0.3]["reason"] == "FAIL: goal_position" and rows[0.3]["passed"] is False
    assert load_plan(out / rows[0.3]["plan_path"]).status == "failed_verification"
    assert not (out / "plans" / f"{rows[0.2]['id']}.npz").exists()
    statuses = {row["id"]: row["status"] for row in read_index(out)}
    assert statuses == {row["id"]: row["status"] for row in summary.rows}
    # rerun: the failed ones are attempted again, the verified ones are not
    again = run_batch(rows_for([0.1, 0.2, 0.3, 99.0, 0.5]), out, scheduler=cluster,
                      planner=planner)
    assert again.skipped == 2
    assert [planner.calls_for(rows[x]["id"]) for x in (0.1, 0.2, 0.3, 99.0, 0.5)] == \
        [1, 2, 2, 2, 1]


def test_killed_worker_is_replaced_and_its_goal_retried(tmp_path, cluster):
    planner = StandIn(tmp_path / "calls", kill_once_x=0.2, kill_always_x=0.4)
    summary = run_batch(rows_for([0.1, 0.2, 0.3, 0.4, 0.5]), tmp_path / "out",
                        scheduler=cluster, planner=planner)
    rows = by_x(summary)
    assert {x: row["status"] for x, row in rows.items()} == {
        0.1: "verified", 0.2: "verified", 0.3: "verified", 0.4: "error", 0.5: "verified"}
    killed = rows[0.2]
    assert (tmp_path / "calls" / f"killed-{killed['id']}").exists()
    assert planner.calls_for(killed["id"]) == 2  # killed once, retried once
    assert planner.calls_for(rows[0.4]["id"]) == 2 and "died" in rows[0.4]["reason"]
    assert (tmp_path / "out" / killed["plan_path"]).is_file()


def test_time_limit(tmp_path, cluster):
    planner = StandIn(tmp_path / "calls", sleep_x=0.2)
    started = time.perf_counter()
    summary = run_batch(rows_for([0.1, 0.2, 0.3, 0.4]), tmp_path / "out", scheduler=cluster,
                        planner=planner, time_limit=2.0)
    assert time.perf_counter() - started < 40
    rows = by_x(summary)
    assert {x: row["status"] for x, row in rows.items()} == {
        0.1: "verified", 0.2: "timeout", 0.3: "verified", 0.4: "verified"}
    assert "time limit of 2 s" in rows[0.2]["reason"]
    assert planner.calls_for(rows[0.2]["id"]) == 1


# --- the real planner through the command line ----------------------------------------------

def test_cli_batch_with_the_real_planner(tmp_path):
    """Two short fixed-trot goals on one worker: verified plans, the second reuses the
    problem that the first built (same worker process, no new problem in its cache)."""
    goals = tmp_path / "goals.csv"
    goals.write_text("x,y,yaw,horizon,gait\n0.3,0,0,1.0,trot\n0.3,0.1,,1.0,trot\n")
    out = tmp_path / "out"
    result = subprocess.run(CIPLAN + ["batch", str(goals), "--out", str(out), "--workers", "1",
                                      "--time-limit", "120"],
                            capture_output=True, text=True, timeout=240, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    first, second = sorted(read_index(out), key=lambda row: row["row"])
    assert first["status"] == second["status"] == "verified"
    assert first["pid"] == second["pid"]
    assert first["problems_built"] >= 1 and second["problems_built"] == 0
    from ciplan.verify import verify

    assert verify(load_plan(out / second["plan_path"])).passed

    bad = tmp_path / "bad.csv"
    bad.write_text("x,horizon\n0.3,zero\n")
    result = subprocess.run(CIPLAN + ["batch", str(bad), "--out", str(out)],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert "bad.csv row 1: field 'horizon': not a number" in result.stderr


@pytest.mark.slow
def test_batch_with_discovery(tmp_path):
    """The full pipeline (discovery, then refinement) on two goals of the same structure."""
    summary = run_batch([{"x": 0.5, "yaw": 0.0, "horizon": 2.0},
                         {"x": 0.4, "y": 0.1, "yaw": 0.0, "horizon": 2.0}],
                        tmp_path / "out", workers=1, time_limit=300)
    first, second = summary.rows
    assert first["problems_built"] >= 2 and second["problems_built"] == 0
    assert first["build_time"] > 0 and second["build_time"] == 0
    assert set(summary.counts) <= {"verified", "failed_verification"}
