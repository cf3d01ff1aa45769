"""Time spent compiling kernels in this process, and a clock that leaves it out.

numba compiles a kernel the first time a process needs it (unless it is cached): seconds,
inside whatever call needed it. :mod:`uaibot_davinci._numba` reports each compilation here
(outermost compilations only: a kernel's callees compile inside it); the controllers time
their steps with :func:`step_clock`, so that a first step's compilation never lands in the
build, solve or check times a run records. No numba import here: ``import uaibot_davinci``
stays light.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["compile_seconds", "step_clock", "compiling_started", "compiling_ended"]


class _Clock:
    depth = 0
    started = 0.0
    total = 0.0


_CLOCK = _Clock()


def compiling_started(name: str) -> None:
    """A kernel ``name`` starts compiling (a cache miss): the first of a nest says so on
    stderr (``UAIBOT_DAVINCI_COMPILE_NOTICE=0`` silences it) and starts the clock."""
    if _CLOCK.depth == 0:
        _CLOCK.started = time.perf_counter()
        if os.environ.get("UAIBOT_DAVINCI_COMPILE_NOTICE", "1") != "0":
            print(f"uaibot_davinci: compiling {name} for this machine (first use only: "
                  "numba caches it)", file=sys.stderr, flush=True)
    _CLOCK.depth += 1


def compiling_ended() -> None:
    """The compilation begun by the matching :func:`compiling_started` is done."""
    if _CLOCK.depth == 0:
        return
    _CLOCK.depth -= 1
    if _CLOCK.depth == 0:
        _CLOCK.total += time.perf_counter() - _CLOCK.started


def compile_seconds() -> float:
    """Seconds this process has spent compiling kernels so far (0.0 when every kernel came
    from the cache); the difference of two readings is what compiled in between."""
    if _CLOCK.depth:
        return _CLOCK.total + time.perf_counter() - _CLOCK.started
    return _CLOCK.total


def step_clock() -> float:
    """``time.perf_counter()`` minus :func:`compile_seconds`: differences of it time work
    without the kernels' first compilation."""
    if _CLOCK.depth:
        return _CLOCK.started - _CLOCK.total
    return time.perf_counter() - _CLOCK.total
