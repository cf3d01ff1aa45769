"""The kernels' cache: every kernel module is covered by the stamp, a first compilation is
announced and counted, a cached one is silent and costs no compile time."""

import importlib
import os
import pkgutil
import subprocess
import sys

import numba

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
