"""The four-arm promise on many held-out scenes (issue 12): scenes.random_four_arms(seed) for a
range of seeds, run through MultiArmController with its defaults, every configuration of
every run checked with ``scenes.four_arm_clearance`` at a tight tolerance (certified lower
bounds: dist - gap; minus the depth for an overlap), and the same scenes without arm-to-arm
rows as the baseline that shows the check can fail.

Prints, with and without the arm-to-arm rows, the statuses and how many runs came below
d_safe - 0.1 mm (the guarantee's promise), below d_safe - 1 mm (issue 12's check) and inside
(< 0), then per family the closest distance over all runs.

Usage: python benchmarks/bench_multi_safety.py [--seeds 0 20] [--steps 300] [--dt 0.03]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import uaibot_davinci as ud

D_SAFE = 0.01
#: the promise of the guarantee (d_safe - 0.1 mm, as bench_safety), and issue 12's check
PROMISE = D_SAFE - 1e-4
CHECK = D_SAFE - 1e-3


def check(scene, res) -> dict[str, float]:
    """Closest certified distance per family over every configuration of the run."""
    Q = [np.vstack([r.q, r.q_final[None, :]]) for r in res.runs]
    worst = {"arms": np.inf, "obstacles": np.inf, "chest": np.inf, "self": np.inf}
    for k in range(Q[0].shape[0]):
        c = ud.scenes.four_arm_clearance(scene.davinci, [q[k] for q in Q], scene.obstacles,
                                         scene.chest)
        for f, v in c.items():
            worst[f] = min(worst[f], v)
    return worst


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs=2, default=(0, 20))
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--dt", type=float, default=0.03)
    args = ap.parse_args()
    rows = {True: [], False: []}
    t0 = time.perf_counter()
    for seed in range(*args.seeds):
        scene = ud.scenes.random_four_arms(seed)
        cart = scene.davinci
        for arm_rows in (True, False):
            ctrl = ud.MultiArmController(cart.arms, scene.targets, obstacles=scene.obstacles,
                                         chest=scene.chest, arm_rows=arm_rows,
                                         arm_pairs_excluded=cart.arm_pairs_excluded)
            res = ctrl.run(scene.q_start, dt=args.dt, max_steps=args.steps)
            w = check(scene, res)
            rows[arm_rows].append((seed, res.status, res.steps, w))
            print(f"seed {seed:3d} arm_rows={arm_rows!s:5s} {res.status:13s} {res.steps:4d} "
                  "steps  closest: " + ", ".join(f"{f} {1e3 * v:7.2f} mm" for f, v in w.items()),
                  flush=True)
    print(f"\n{args.seeds[1] - args.seeds[0]} scenes, dt {args.dt}, up to {args.steps} steps "
          f"({time.perf_counter() - t0:.0f} s)")
    for arm_rows, label in ((True, "with arm-to-arm rows"), (False, "without them")):
        runs = rows[arm_rows]
        worst = np.array([min(w.values()) for _, _, _, w in runs])
        statuses = {}
        for _, st, _, _ in runs:
            statuses[st] = statuses.get(st, 0) + 1
        print(f"  {label}: statuses {statuses}; runs below d_safe - 0.1 mm "
              f"{int(np.sum(worst < PROMISE))}, below d_safe - 1 mm {int(np.sum(worst < CHECK))}, "
              f"inside (< 0) {int(np.sum(worst < 0))}")
        for f in runs[0][3]:
            vals = np.array([w[f] for _, _, _, w in runs])
            print(f"    {f:9s} worst {1e3 * vals.min():8.2f} mm; runs below d_safe - 0.1 mm "
                  f"{int(np.sum(vals < PROMISE))}, inside {int(np.sum(vals < 0))}")


if __name__ == "__main__":
    main()
