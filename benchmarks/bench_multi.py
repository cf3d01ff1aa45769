"""Speed of one four-arm step (issue 12) against the single-arm thesis step, same process.

Runs ``scenes.four_arms()`` with MultiArmController (all four arms in one QP: their walls,
chest, self and arm-to-arm rows, the guarantee on) and the thesis run with QPController, each
``--repeat`` times, and prints the median step (build + solve + check) of each and their ratio.
Last, a softened four-arm step: the same scene with ``arm_pairs_excluded=()`` (the columns'
by-design overlaps given rows: every step infeasible), against the normal four-arm step.
Also the four-arm step's parts, how many rows the lazy solve gathered, the whole loop per
step (``run``: recording included) and ``step()`` called from Python in a loop (its input
checks and result object included).

Usage: python benchmarks/bench_multi.py [--repeat 3] [--steps 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import uaibot_davinci as ud


def step_times(res) -> np.ndarray:
    return res.build_time + res.solve_time + res.check_time


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args()
    four = ud.scenes.four_arms()
    cart = four.davinci
    thesis = ud.scenes.thesis()

    def multi(**kw):                # (the cart's by-design exclusions by default)
        return ud.MultiArmController(cart.arms, four.targets, obstacles=four.obstacles,
                                     chest=four.chest, **kw)

    def single():
        return ud.QPController(thesis.arm, target=thesis.target, obstacles=thesis.walls,
                               chest=thesis.chest)

    multi().run(four.q_start, max_steps=5)           # compiles (or loads) the kernels
    single().run(thesis.q_start, max_steps=5)
    m_steps, s_steps, parts, wall, calls = [], [], [], [], []
    for _ in range(args.repeat):
        ctrl = multi()
        t0 = time.perf_counter()
        res = ctrl.run(four.q_start, max_steps=args.steps)
        wall.append((time.perf_counter() - t0) / max(res.steps, 1))
        m_steps.append(step_times(res))
        parts.append(np.vstack([res.build_time, res.solve_time, res.check_time]))
        s_steps.append(step_times(single().run(thesis.q_start)))
        ctrl, qs = multi(), [q.copy() for q in four.q_start]
        for k in range(args.steps):
            t0 = time.perf_counter()
            out = ctrl.step(qs, 0.03, k * 0.03)
            calls.append(time.perf_counter() - t0)
            qs = [q + 0.03 * v for q, v in zip(qs, out.qdot)]
    m = float(np.median(np.concatenate(m_steps)))
    s = float(np.median(np.concatenate(s_steps)))
    b, so, c = np.median(np.hstack(parts), axis=1)
    print(f"four-arm scene, {args.steps} steps x {args.repeat}: {res.status}, rows per step "
          f"median {int(np.median(res.n_rows))}, closest pair of arms "
          f"{min(v.min() for v in res.min_dist_arms.values()):.4f} m")
    print(f"  four-arm step median {m * 1e6:7.1f} us  (build {b * 1e6:.0f}, solve {so * 1e6:.0f}, "
          f"check {c * 1e6:.0f}; whole loop {np.median(wall) * 1e6:.0f} us per step; step() "
          f"from Python {np.median(calls) * 1e6:.0f} us)")
    print(f"  thesis step median   {s * 1e6:7.1f} us  (one arm, same process)")
    print(f"  ratio four-arm / one arm: {m / s:.2f}x")
    # an infeasible start: every by-design overlap given a row, so every step is softened
    soft = multi(arm_pairs_excluded=()).run(four.q_start, max_steps=60)
    sm = float(np.median(step_times(soft)))
    print(f"  softened four-arm step (arm_pairs_excluded=(): {int(soft.softened.sum())}/"
          f"{soft.steps} softened) median {sm * 1e6:7.1f} us (solve "
          f"{np.median(soft.solve_time) * 1e6:.0f}): {sm / m:.2f}x the four-arm step")


if __name__ == "__main__":
    main()
