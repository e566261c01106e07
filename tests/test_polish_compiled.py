"""Compiled derivatives of the polish (ciplan.polish.compiled): cache, reuse and fallback."""

from __future__ import annotations

import logging
import shutil

import casadi as ca
import numpy as np
import pytest

from ciplan.polish.compiled import compiled_functions

needs_compiler = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


def _functions(scale: float = 2.0) -> list[ca.Function]:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    value = ca.vertcat(ca.sin(x[0]) * x[1], scale * x[2] * y[0] + y[1] ** 2)
    return [ca.Function("small_value", [x, y], [value]),
            ca.Function("small_jacobian", [x, y], [ca.jacobian(value, ca.vertcat(x, y))])]


def _agree(compiled, interpreted):
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=3), rng.normal(size=2)
    for mine, reference in zip(compiled, interpreted):
        np.testing.assert_array_equal(np.array(mine(x, y)), np.array(reference(x, y)))


@needs_compiler
def test_compiled_functions_equal_the_interpreted_ones_and_are_reused(tmp_path):
    functions = _functions()
    compiled = compiled_functions(functions, "small", "cc", tmp_path)
    assert compiled is not None
    _agree(compiled, functions)
    (library,) = tmp_path.glob("small_*.so")
    built = library.stat().st_mtime_ns
    again = compiled_functions(_functions(), "small", "cc", tmp_path)
    _agree(again, functions)
    assert library.stat().st_mtime_ns == built  # loaded from the cache, not rebuilt
    # other functions (a changed robot) get another library, never the stale one
    changed = _functions(scale=3.0)
    _agree(compiled_functions(changed, "small", "cc", tmp_path), changed)
    assert len(list(tmp_path.glob("small_*.so"))) == 2


@needs_compiler
def test_an_unreadable_cached_library_is_rebuilt(tmp_path, caplog):
    functions = _functions()
    compiled_functions(functions, "small", "cc", tmp_path)
    (library,) = tmp_path.glob("small_*.so")
    library.write_bytes(b"not a library")
    with caplog.at_level(logging.WARNING, logger="ciplan"):
        _agree(compiled_functions(functions, "small", "cc", tmp_path), functions)
    assert "does not load" in caplog.text


def test_a_missing_compiler_falls_back_with_a_warning(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="ciplan"):
        assert compiled_functions(_functions(), "small", "no-such-compiler-here", tmp_path) is None
    assert "no C compiler 'no-such-compiler-here'" in caplog.text
    assert not list(tmp_path.iterdir())


@needs_compiler
def test_a_failing_compiler_falls_back_with_a_warning(tmp_path, caplog):
    failing = tmp_path / "failing-cc"
    failing.write_text("#!/bin/sh\necho broken >&2\nexit 1\n")
    failing.chmod(0o755)
    cache = tmp_path / "cache"
    with caplog.at_level(logging.WARNING, logger="ciplan"):
        assert compiled_functions(_functions(), "small", str(failing), cache) is None
    assert "compiling small failed" in caplog.text and "broken" in caplog.text
    assert not list(cache.glob("*.so"))  # no half-written library left in the cache
