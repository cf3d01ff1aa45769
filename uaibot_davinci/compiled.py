"""The compiled per-step kernels: whether this machine has them cached, and compiling them.

numba compiles each kernel the first time it runs and caches the machine code (``cache=True``,
in ``__pycache__`` beside the source, or numba's user cache folder where that is read-only),
so only the first run on a machine pays for it (several seconds); later processes load the
cache (well under a second). :func:`compile_kernels` runs one small step of every kernel, so
that a notebook or a command can pay that cost up front, and say so.
"""

from __future__ import annotations

import os
import time

__all__ = ["kernels_cached", "compile_kernels", "compile_seconds", "KERNEL_MODULES"]

#: The modules that hold compiled kernels.
KERNEL_MODULES = ("uaibot_davinci.collision.kernels", "uaibot_davinci.robots.kernels",
                  "uaibot_davinci.control.kernels")


def _marker():
    """The file that records a complete compilation of this version of the kernels: in the
    folder numba caches them in, named after the digest of the kernels' sources."""
    import importlib

    from ._numba import cache_folder, kernel_digest

    importlib.import_module(KERNEL_MODULES[0])
    folder = cache_folder()
    if folder is None:
        raise OSError("no kernel cache folder")
    return folder / f"uaibot_davinci-kernels-{kernel_digest()}.ok"


def compile_seconds() -> float:
    """Seconds this process has spent compiling kernels (0.0 when every kernel it used came
    from the cache); each compilation also prints one line on stderr
    (``UAIBOT_DAVINCI_COMPILE_NOTICE=0`` silences them)."""
    from .compile_clock import compile_seconds as seconds

    return seconds()


def kernels_cached() -> bool:
    """True when this machine has compiled this version of the kernels (imports numba).
    Always True with ``NUMBA_DISABLE_JIT=1`` (nothing to compile)."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return True
    try:
        return _marker().exists()
    except (AttributeError, StopIteration, OSError):   # another numba layout: assume not
        return False


def compile_kernels() -> float:
    """Compile (or load from the cache) every per-step kernel by running a tiny controller
    step and the public distance calls; returns the seconds it took."""
    t0 = time.perf_counter()
    import numpy as np

    from . import scenes
    from .collision import Ball, Box, Cylinder
    from .collision.distance import distance
    from .collision.projections import project
    from .collision.aabb import aabb
    from .collision.primitives import pack
    from .control.controller import QPController

    scene = scenes.thesis()
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                        chest=scene.chest, other_arms=[scene.davinci.arms[2]])
    ctrl.run(scene.q_start, max_steps=2)
    QPController(scene.arm, target=scene.target, solver="daqp", lock_setup=True).run(
        scene.q_start, max_steps=1)
    scene.arm.frames(np.stack([scene.q_start, scene.q_start]))
    a, b = Box(width=0.1, depth=0.2, height=0.3), Cylinder(radius=0.1, height=0.2)
    distance(a, b)
    arr = pack([a, b, Ball(radius=0.1)])
    project(arr, np.zeros((3, 3)))
    aabb(arr)
    from .analysis import min_distance
    min_distance(scene.arm, scene.walls, np.stack([scene.q_start, scene.q_start]))
    took = time.perf_counter() - t0
    if os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0"):
        try:
            _marker().touch()
        except (AttributeError, StopIteration, OSError):
            pass
    return took
