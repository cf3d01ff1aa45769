"""The kernels' cache: every kernel module is covered by the stamp, a first compilation is
announced and counted, a cached one is silent and costs no compile time."""

import importlib
import os
import pkgutil
import subprocess
import sys

import numba
import pytest

import uaibot_davinci
from uaibot_davinci import _numba

FIRST_USE = ("import numpy as np, uaibot_davinci as ud; "
             "from uaibot_davinci.compiled import compile_seconds; "
             "arm = ud.scenes.thesis().arm; arm.frames(np.zeros(arm.n)); "
             "print(compile_seconds())")


def test_every_module_with_compiled_kernels_is_stamped():
    """A kernel's cache is keyed on all kernel sources: every package module that holds a
    numba dispatcher must be among them, or editing it would leave stale callers cached."""
    with_kernels = set()
    for info in pkgutil.walk_packages(uaibot_davinci.__path__, "uaibot_davinci."):
        mod = importlib.import_module(info.name)
        for value in vars(mod).values():
            if isinstance(value, numba.core.dispatcher.Dispatcher) \
                    and value.py_func.__module__ == info.name:
                rel = os.path.relpath(mod.__file__, os.path.dirname(uaibot_davinci.__file__))
                with_kernels.add(rel.replace(os.sep, "/"))
    assert with_kernels, "no compiled kernels found"
    assert with_kernels <= set(_numba.kernel_sources())


def test_first_compilation_is_announced_and_counted_then_cached(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env.pop("UAIBOT_DAVINCI_COMPILE_NOTICE", None)
    env.pop("NUMBA_DISABLE_JIT", None)
    cold = subprocess.run([sys.executable, "-c", FIRST_USE], env=env, capture_output=True,
                          text=True, check=True)
    assert float(cold.stdout) > 0.0
    assert "uaibot_davinci: compiling dh_frames" in cold.stderr
    warm = subprocess.run([sys.executable, "-c", FIRST_USE], env=env, capture_output=True,
                          text=True, check=True)
    assert float(warm.stdout) == 0.0
    assert "compiling" not in warm.stderr
    quiet = subprocess.run([sys.executable, "-c", FIRST_USE],
                           env=dict(env, NUMBA_CACHE_DIR=str(tmp_path / "other"),
                                    UAIBOT_DAVINCI_COMPILE_NOTICE="0"),
                           capture_output=True, text=True, check=True)
    assert float(quiet.stdout) > 0.0 and "compiling" not in quiet.stderr


def test_a_first_steps_compilation_stays_out_of_its_recorded_times(tmp_path):
    """With an empty cache the first step compiles for seconds; the step's recorded build,
    solve and check times leave that out (they are a step's, not the compiler's)."""
    code = ("import uaibot_davinci as ud; from uaibot_davinci.compiled import compile_seconds; "
            "s = ud.scenes.thesis(); r = ud.QPController(s.arm, target=s.target, "
            "obstacles=s.walls, chest=s.chest).run(s.q_start, max_steps=2); "
            "print(compile_seconds(), (r.build_time + r.solve_time + r.check_time).max())")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), UAIBOT_DAVINCI_COMPILE_NOTICE="0")
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    compiling, slowest_step = map(float, out.stdout.split())
    assert compiling > 1.0
    assert slowest_step < 0.05 * compiling


NEEDS_JIT = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="compiles kernels")


@NEEDS_JIT
def test_a_callee_is_compiled_for_plain_argument_types_only():
    """A kernel called with a literal (a constant, or a counter that starts at 0) is compiled
    once, for the plain type; numba alone compiles it again for ``Literal[int](0)``."""
    from numba.core import types

    @_numba.njit
    def callee(k):
        return k + 1

    @_numba.njit
    def caller(n):
        k = 0
        for _ in range(n):
            k = callee(k)
        return callee(0) + callee(k) + k

    @numba.njit
    def plain_callee(k):
        return k + 1

    @numba.njit
    def plain_caller(n):
        return plain_callee(0) + n

    assert caller(3) == 1 + 4 + 3
    assert [tuple(s) for s in callee.signatures] == [(types.int64,)]
    # the behaviour this avoids: numba's own dispatcher compiles the literal signature
    assert plain_caller(2) == 3
    assert any(isinstance(t, types.Literal) for s in plain_callee.signatures for t in s)


@NEEDS_JIT
def test_an_internal_helper_runs_inside_kernels_and_refuses_python_calls():
    """``@njit(internal=True)``: compiled without numba's Python wrapper; kernels call it,
    a call from Python raises TypeError (instead of reaching the missing wrapper)."""

    @_numba.njit(internal=True)
    def twice(x):
        return 2.0 * x

    @_numba.njit
    def entry(x):
        return twice(x) + 1.0

    assert entry(1.5) == 4.0
    assert len(twice.signatures) == 1
    try:
        twice(1.5)
    except TypeError as e:
        assert "internal=True" in str(e)
    else:
        raise AssertionError("a Python call of an internal helper must raise TypeError")
    assert entry(2.5) == 6.0          # and kernels still call it afterwards


ONE_PAIR_LOOP = (
    "import uaibot_davinci as ud; from uaibot_davinci.robots.kernels import cart, pairs, rows; "
    "s = ud.scenes.thesis(); ud.QPController(s.arm, target=s.target, obstacles=s.walls, "
    "chest=s.chest).run(s.q_start, max_steps=1); f = ud.scenes.four_arms(); "
    "ud.MultiArmController(f.davinci.arms, f.targets, obstacles=f.obstacles, chest=f.chest)"
    ".run(f.q_start, max_steps=1); "
    "print(len(rows.frames_rows_step.signatures), len(cart.cart_rows_step.signatures), "
    "len(pairs.pair_rows.signatures))")


@NEEDS_JIT
def test_the_one_arm_and_the_cart_row_kernels_compile_one_pair_loop(tmp_path):
    """The cart's row kernel and an engine's own (``robots.kernels.pairs.pair_rows`` called
    from both, the same argument types from both): with an empty cache, a thesis step (one
    arm's engine) and a four-arm step (the cart) compile one pair loop (a second
    specialisation, as with the cart's former int32 tables, would compile the whole loop
    again)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), UAIBOT_DAVINCI_COMPILE_NOTICE="0")
    out = subprocess.run([sys.executable, "-c", ONE_PAIR_LOOP], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out == ["1", "1", "1"]


NO_DEPTH_SEARCH = (
    "import importlib, uaibot_davinci as ud; "
    "p = importlib.import_module('uaibot_davinci.collision.kernels.penetration'); "
    "s = ud.scenes.thesis(); ud.QPController(s.arm, target=s.target, obstacles=s.walls, "
    "chest=s.chest).run(s.q_start, max_steps=1); "
    "before = (len(p.penetration.signatures), len(p.overlap_result.signatures)); "
    "shaft = s.arm.primitives(s.q_start)[8][1]; "
    "ball = ud.Ball(shaft.htm, 0.005); "
    "rows = s.arm.compute_dist([ball], s.q_start); "
    "print(*before, len(p.overlap_result.signatures), repr(rows.min_dist), "
    "repr(ud.distance(shaft, ball).distance))")


@NEEDS_JIT
def test_the_row_kernels_compile_the_depth_search_only_when_a_pair_overlaps(tmp_path):
    """The row kernels reach an overlapping pair's depth through Python
    (``penetration.overlap_later``): a first thesis step (no pair overlaps) compiles no
    depth search; a pair inside (a 5 mm ball at the tool shaft's centre, 10 mm inside its
    10 mm radius: depth 15 mm) compiles it then, and its row has the depth the primitive
    distance (the depth search compiled in) gives, and the closed form."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), UAIBOT_DAVINCI_COMPILE_NOTICE="0")
    out = subprocess.run([sys.executable, "-c", NO_DEPTH_SEARCH], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out[:3] == ["0", "0", "1"]
    row, pair = float(out[3]), float(out[4])
    assert row == pair
    assert row == pytest.approx(-0.015, abs=1e-9)
