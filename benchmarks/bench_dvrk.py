"""A dVRK-model control step against the thesis step, in the same process (issue 22: the
dVRK step <= 1.5x the thesis step).

Thesis: ``scenes.thesis()`` with all rows (walls, chest, self), as ``bench_control.py``.
dVRK: PSM1 of ``create_davinci(model="dvrk")`` towards a 6-D target (the pose at an active
configuration near q0), with the chest, self rows and three boxes near the tool (external
rows), setup joints free (as the thesis run) and locked (surgery). Medians of build + solve +
check per step over ``--repeat`` alternating runs.

Usage: python benchmarks/bench_dvrk.py [--repeat 5]
"""

from __future__ import annotations

import argparse

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.robots.davinci import create_davinci


def step_times(res):
    return res.build_time + res.solve_time + res.check_time


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    scene = ud.scenes.thesis()
    cart = create_davinci(model="dvrk")
    arm = cart.arms[0]
    q = arm.q0.copy()
    act = arm.active_joints
    q[act] += [0.15, 0.1, 0.03, 0.4, 0.3, -0.3]
    for c in arm.couplings:
        q[c.follower] = c.ratio * q[c.leader]
    target = arm.fkm(q)
    tip = target[:3, 3]
    boxes = [ud.Box(ud.trn(tip + off), 0.05, 0.05, 0.05) for off in
             ([0.08, 0, 0], [-0.08, 0.0, 0.0], [0, 0.0, -0.09])]

    def thesis():
        return ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                               chest=scene.chest).run(scene.q_start)

    def dvrk(lock):
        return ud.QPController(arm, target=target, obstacles=boxes, chest=cart.chest,
                               lock_setup=lock).run(arm.q0)

    for f in (thesis, lambda: dvrk(False), lambda: dvrk(True)):
        f()                                          # compile / warm up
    t, d, dl, info = [], [], [], {}
    for _ in range(args.repeat):
        r = thesis()
        t.append(step_times(r))
        info["thesis"] = (r.status, r.steps, float(np.mean(r.n_rows)))
        r = dvrk(False)
        d.append(step_times(r))
        info["dvrk"] = (r.status, r.steps, float(np.mean(r.n_rows)))
        r = dvrk(True)
        dl.append(step_times(r))
        info["dvrk locked"] = (r.status, r.steps, float(np.mean(r.n_rows)))
    med = {k: float(np.median(np.concatenate(v))) for k, v in
           (("thesis", t), ("dvrk", d), ("dvrk locked", dl))}
    for k, v in med.items():
        s, n, rows = info[k]
        print(f"{k:12s} {s:14s} {n:4d} steps, {rows:5.1f} rows/step: {v * 1e6:7.1f} us per step"
              f" = {v / med['thesis']:.2f}x the thesis step")


if __name__ == "__main__":
    main()
