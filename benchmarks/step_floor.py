"""The thesis step's floor: the time of its compiled kernels alone plus daqp's own solve.

Runs the thesis experiment once with every compiled entry of ``robots.kernels`` and
``control.kernels`` and daqp's ``solve`` wrapped: each call's arguments are copied, and the
call then replayed through a compiled harness, ``loop(args, 1)`` against ``loop(args, 0)``
(the same dispatch, so their difference is the kernel's compiled time without numba's
argument handling), from fresh copies each time (the kernels write into their state);
daqp's part is what it reports itself (``setup_time + solve_time``: its C code, without its
Python wrapper), each solve replayed the same way from fresh copies of its arguments (the
median of ``repeat``; in the run itself, right after the deep copies of the kernels'
arguments, daqp's own reading is up to twice as long: its data are out of cache, which a
step that is not instrumented does not pay; that reading is printed too, on stderr). The
floor of a step is the sum over that step's calls; printed: the median over the steps.

Wrapping must happen before any controller touches the kernels (``LazyModule`` copies a
module's namespace on first use), so run this in its own process:
``python benchmarks/step_floor.py`` prints ``floor_us kernels_us daqp_us steps``.
"""

from __future__ import annotations

import copy
import sys
import time

import numpy as np

HARNESS = {}


def _harness(kernel):
    """A compiled ``loop(args, n)`` that calls ``kernel(*args)`` n times."""
    import numba

    if kernel not in HARNESS:
        @numba.njit
        def loop(args, n):
            for _ in range(n):
                kernel(*args)
        HARNESS[kernel] = loop
    return HARNESS[kernel]


def _wrap(mod, name, log):
    kernel = getattr(mod, name)

    def wrapped(*args):
        log.append((kernel, copy.deepcopy(args)))
        return kernel(*args)
    setattr(mod, name, wrapped)


def kernel_seconds(kernel, args, repeat: int = 5) -> float:
    """Median of ``loop(args, 1) - loop(args, 0)`` over ``repeat`` fresh copies of args."""
    loop = _harness(kernel)
    loop(copy.deepcopy(args), 1)             # compiles the harness
    out = []
    for _ in range(repeat):
        a1, a0 = copy.deepcopy(args), copy.deepcopy(args)
        t = time.perf_counter()
        loop(a0, 0)
        t0 = time.perf_counter() - t
        t = time.perf_counter()
        loop(a1, 1)
        out.append(time.perf_counter() - t - t0)
    return float(np.median(out))


def daqp_seconds(solve, args, repeat: int = 5) -> float:
    """Median of daqp's own ``setup_time + solve_time`` over ``repeat`` solves of fresh copies
    of ``args`` (the first solve warms the caches, as the step's own data are warm)."""
    solve(*copy.deepcopy(args))
    out = []
    for _ in range(repeat):
        info = solve(*copy.deepcopy(args))[3]
        out.append(info["setup_time"] + info["solve_time"])
    return float(np.median(out))


def main() -> None:
    import daqp
    from numba.core.registry import CPUDispatcher

    import uaibot_davinci as ud
    import uaibot_davinci.control.kernels as ck
    import uaibot_davinci.robots.kernels as rk

    steps: list[list] = []
    for mod in (ck, rk):
        for name in dir(mod):
            if isinstance(getattr(mod, name), CPUDispatcher):
                _wrap(mod, name, steps)
    solve = daqp.solve
    daqp_times: list[tuple[int, float, tuple]] = []

    def daqp_solve(*args, **kw):
        out = solve(*args, **kw)
        daqp_times.append((len(steps), out[3]["setup_time"] + out[3]["solve_time"],
                           copy.deepcopy(args) if not kw else None))
        return out
    daqp.solve = daqp_solve
    scene = ud.scenes.thesis()
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, solver="daqp")
    ctrl.run(scene.q_start, max_steps=2)        # compiles; its calls are not counted
    steps.clear()
    daqp_times.clear()
    marks = []                     # the calls of step i: steps[marks[i]:marks[i + 1]]
    step_from = ctrl.step_from

    def marked(*args, **kw):
        marks.append(len(steps))
        return step_from(*args, **kw)
    ctrl.step_from = marked
    ctrl.run(scene.q_start)
    marks.append(len(steps))
    n_steps = len(marks) - 1
    per_call = [kernel_seconds(k, a) for k, a in steps]
    kern = [sum(per_call[marks[i]:marks[i + 1]]) for i in range(n_steps)]
    solve_of = [0.0] * n_steps
    in_run = [0.0] * n_steps
    for at, t, args in daqp_times:
        i = min(max(int(np.searchsorted(marks, at, side="right")) - 1, 0), n_steps - 1)
        in_run[i] += t
        solve_of[i] += t if args is None else daqp_seconds(solve, args)
    floor = np.array(kern) + np.array(solve_of)
    print(f"daqp's own reading in the instrumented run: {np.median(in_run) * 1e6:.1f} us per "
          f"step (replayed: {np.median(solve_of) * 1e6:.1f})", file=sys.stderr)
    print(f"{np.median(floor) * 1e6:.1f} {np.median(kern) * 1e6:.1f} "
          f"{np.median(solve_of) * 1e6:.1f} {n_steps}")


if __name__ == "__main__":
    main()
