"""Property-based robustness tests (hypothesis).

* random settings dicts (known and unknown keys, nested tables, values of every type) and
  random TOML files: ``settings_from_dict`` / ``load_settings`` return settings or raise
  :class:`InputError`, nothing else;
* random corruptions of a plan file (truncation, flipped bytes, changed meta JSON fields):
  ``load_plan`` returns a plan or raises :class:`PlanFileError`, nothing else, and a plan it
  returns can be verified without any other exception;
* random reachable goals on the fixed-gait path: a verified plan or a clean failure (slow);
* a writer killed (SIGKILL) at a random moment while saving a big plan over the same path:
  the path always holds a complete plan (old or new); only hidden ``.<name>.*`` temporaries
  may be left behind.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ciplan.errors import CiplanError, InputError, PlanFileError
from ciplan.plan import load_plan
from ciplan.settings import PlannerSettings, load_settings, settings_from_dict
from ciplan.testing import standing_plan
from ciplan.verify import verify

# --- random settings ---------------------------------------------------------------------------

FIELDS = {table: list(model.model_fields) for table, model in (
    ("costs", PlannerSettings.model_fields["costs"].annotation),
    ("discovery", PlannerSettings.model_fields["discovery"].annotation),
    ("refinement", PlannerSettings.model_fields["refinement"].annotation),
    ("solver", PlannerSettings.model_fields["solver"].annotation))}

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**30, max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(["metis", "amd", "auto", "half", "discovery_forces", "", "nan", "1e3"]),
    st.binary(max_size=4), st.complex_numbers(max_magnitude=10))
values = st.recursive(scalars, lambda children: st.one_of(
    st.lists(children, max_size=4), st.tuples(children, children),
    st.dictionaries(st.text(max_size=8), children, max_size=3)), max_leaves=12)
keys = st.one_of(st.sampled_from(sorted({k for ks in FIELDS.values() for k in ks})),
                 st.text(max_size=10), st.integers(), st.none())


@st.composite
def settings_dicts(draw):
    """Mostly well-formed tables with a few bad entries, sometimes garbage throughout."""
    data = {}
    for table in draw(st.lists(st.sampled_from(sorted(FIELDS) + ["extra", ""]), max_size=4)):
        if draw(st.integers(0, 9)) == 0:
            data[table] = draw(values)
            continue
        names = FIELDS.get(table, ["x"])
        entries = draw(st.dictionaries(st.one_of(st.sampled_from(names), keys), values,
                                       max_size=4))
        data[table] = entries
    if draw(st.booleans()):
        data[draw(keys)] = draw(values)
    return data


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(settings_dicts())
def test_random_settings_dicts_raise_only_input_error(data):
    try:
        result = settings_from_dict(data)
    except InputError as error:
        message = str(error)
        assert "\n" not in message and message.startswith("config: ")
        return
    assert isinstance(result, PlannerSettings)
    for table in result.model_dump().values():  # whatever passed is finite where numeric
        for value in table.values():
            for item in (value if isinstance(value, tuple) else (value,)):
                if isinstance(item, float):
                    assert math.isfinite(item)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(FIELDS)), st.data())
def test_valid_values_are_accepted_and_kept(table, data):
    """The other direction: a valid value of a known field is accepted unchanged."""
    name = data.draw(st.sampled_from(FIELDS[table]))
    default = getattr(getattr(PlannerSettings(), table), name)
    if isinstance(default, bool):
        value = data.draw(st.booleans())
    elif isinstance(default, int):
        value = default + data.draw(st.integers(0, 3))
    elif isinstance(default, float):
        value = default * data.draw(st.floats(1.0, 2.0))
    else:
        value = default
    try:
        result = settings_from_dict({table: {name: list(value) if isinstance(value, tuple)
                                             else value}})
    except InputError as error:  # only an upper bound may refuse a larger value
        assert "less than" in str(error), error
        return
    assert getattr(getattr(result, table), name) == value


toml_text = st.one_of(
    st.text(max_size=200),
    st.lists(st.sampled_from([
        "[solver]", "[discovery]", "[refinement]", "[[solver]]", "max_iterations = 10",
        "max_iterations = 'x'", "tolerance = nan", "tolerance = -inf", "dt = 0.02", "dt = 0",
        "w_contact = [1e3, 1e4]", "w_contact = []", "w_contact = [[1]]", "bogus = true",
        "epsilons = [1e-3, 'a']", "x = {a = 1}", "= 3", "[solver.nested]", "retries = 99",
        'mode_init = "half"', "print_level = 5", "a.b.c = 1",
    ]), max_size=8).map("\n".join),
    st.binary(max_size=64).map(lambda b: b.decode("latin-1")))


@settings(max_examples=150, deadline=None)
@given(toml_text)
def test_random_toml_files_raise_only_input_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("toml") / "config.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        load_settings(path)
    except InputError as error:
        assert "\n" not in str(error).strip()


# --- random plan-file corruptions ----------------------------------------------------------------

@pytest.fixture(scope="module")
def plan_bytes(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("plan") / "good.npz"
    standing_plan("anymal_c", horizon=0.3).save(path)
    return path.read_bytes()


def _load_and_verify(path: Path) -> None:
    """load_plan, then verify: each may refuse the file, only with the project's errors."""
    try:
        plan = load_plan(path)
    except PlanFileError as error:
        assert "\n" not in str(error)
        return
    try:
        verify(plan)
    except CiplanError:
        pass


@settings(max_examples=150, deadline=None, suppress_health_check=[
    HealthCheck.function_scoped_fixture])
@given(st.data())
def test_truncated_or_flipped_plan_files(plan_bytes, tmp_path, data):
    raw = bytearray(plan_bytes)
    if data.draw(st.booleans(), label="truncate"):
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="length")]
    else:
        for _ in range(data.draw(st.integers(1, 8), label="flips")):
            index = data.draw(st.integers(0, len(raw) - 1))
            raw[index] ^= data.draw(st.integers(1, 255))
    path = tmp_path / "corrupt.npz"
    path.write_bytes(bytes(raw))
    _load_and_verify(path)


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=False,
              allow_infinity=False), st.text(max_size=8)),
    lambda children: st.one_of(st.lists(children, max_size=3),
                               st.dictionaries(st.text(max_size=6), children, max_size=3)),
    max_leaves=8)
META_KEYS = ["format", "format_version", "software_version", "robot", "goal", "terrain",
             "status", "integrator", "stages", "settings", "verification"]


@settings(max_examples=120, deadline=None, suppress_health_check=[
    HealthCheck.function_scoped_fixture])
@given(st.data())
def test_changed_meta_fields(plan_bytes, tmp_path, data):
    source = tmp_path / "good.npz"
    source.write_bytes(plan_bytes)
    with np.load(source) as archive:
        arrays = {name: archive[name] for name in archive.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    for _ in range(data.draw(st.integers(1, 3), label="changes")):
        key = data.draw(st.sampled_from(META_KEYS), label="key")
        action = data.draw(st.sampled_from(["delete", "replace", "inner"]), label="action")
        if action == "delete":
            meta.pop(key, None)
        elif action == "inner" and isinstance(meta.get(key), dict) and meta[key]:
            inner = data.draw(st.sampled_from(sorted(meta[key])), label="inner key")
            meta[key][inner] = data.draw(json_values, label="inner value")
        else:
            meta[key] = data.draw(json_values, label="value")
    if data.draw(st.booleans(), label="drop an array"):
        arrays.pop(data.draw(st.sampled_from(sorted(set(arrays) - {"meta"}))))
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    path = tmp_path / "changed.npz"
    with open(path, "wb") as handle:
        np.savez_compressed(handle, **arrays)
    _load_and_verify(path)


# --- random reachable goals on the fixed-gait path ---------------------------------------------

@pytest.mark.slow
@settings(max_examples=4, deadline=None, derandomize=True)
@given(x=st.floats(-0.3, 0.3), y=st.floats(-0.1, 0.1), yaw=st.floats(-0.2, 0.2),
       horizon=st.sampled_from([1.0, 1.2]))
def test_random_reachable_goals_plan_with_the_verdict_as_status(x, y, yaw, horizon):
    """Small goals on a fixed trot: planning raises nothing (every goal is reachable and the
    input valid), and the plan's status is exactly the verifier's verdict."""
    from ciplan.pipeline import plan
    from ciplan.refinement.modes import trot_schedule
    from ciplan.robots import load_robot

    robot = load_robot("anymal_c")
    dt = PlannerSettings().refinement.dt
    modes = trot_schedule(round(horizon / dt), dt, robot)
    result = plan((x, y, yaw), horizon=horizon, modes=modes)
    assert result.status in ("verified", "failed_verification")
    assert verify(result).passed == (result.status == "verified")


# --- a writer killed mid-write ------------------------------------------------------------------

WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from ciplan.plan import Plan
    n = int(sys.argv[2])
    rng = np.random.default_rng(0)
    def arrays(shape):
        return rng.normal(size=shape)
    plan = Plan(t=np.linspace(0.0, 1.0, n + 1), base_position=arrays((n + 1, 3)),
                base_euler_zyx=arrays((n + 1, 3)), base_linear_velocity=arrays((n + 1, 3)),
                base_angular_velocity=arrays((n + 1, 3)), foot_position=arrays((n + 1, 4, 3)),
                foot_velocity=arrays((n + 1, 4, 3)), foot_force=arrays((n, 4, 3)),
                foot_acceleration=arrays((n, 4, 3)), contact=rng.uniform(size=(n, 4)),
                robot={"name": "anymal_c"}, goal={"x": 1.0})
    count = 0
    while True:
        plan.status = f"save {count}"
        plan.save(sys.argv[1])
        count += 1
        print(count, flush=True)
""")


@pytest.mark.parametrize("seed", range(4))
def test_killed_writer_never_leaves_a_torn_plan(tmp_path, seed):
    """Decision (docs/errors.md): temporaries of a killed writer are left, not cleaned up by
    later writes, because another process may be writing the same target at that moment."""
    target = tmp_path / "big.npz"
    process = subprocess.Popen([sys.executable, "-c", WRITER, str(target), "40000"],
                               stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == "1"  # one complete save exists
        time.sleep(random.Random(seed).uniform(0.0, 1.0))
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    plan = load_plan(target)  # complete, old or new
    assert plan.status.startswith("save ") and plan.n_intervals == 40000
    strays = [p.name for p in tmp_path.iterdir() if p != target]
    assert all(name.startswith(".big.npz.") and name.endswith(".npz") for name in strays), strays
    assert len(strays) <= 1
    assert (target.stat().st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
