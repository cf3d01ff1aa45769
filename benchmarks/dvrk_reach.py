"""6-D reach of the dVRK model with the setup joints locked (issue 22's target: >= 90 %).

For each PSM of ``create_davinci(model="dvrk")``: N random reachable 6-D targets (the tool
pose at random active configurations, the parallelogram's followers from the pitch, the
active joints uniform over ``scale`` x their range about its middle), each run by
``QPController(arm, target, lock_setup=True, chest=cart.chest)`` from q0. Prints the
fraction converged and the final errors; and the same for the thesis model's arms, whose
targets are their own reachable poses turned by a random rotation of ``tilt`` rad about the
tool tip (6-D targets off the 3-DOF manifold, which a wrist would reach).

Usage: python benchmarks/dvrk_reach.py [--n 100] [--scale 0.25] [--tilt 0.2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.robots.davinci import create_davinci


def targets(arm, rng, n, scale):
    lim = arm.joint_limits
    act = arm.active_joints
    mid, half = lim[act].mean(1), (lim[act, 1] - lim[act, 0]) / 2 * scale
    Q = np.tile(arm.q0, (n, 1))
    Q[:, act] = rng.uniform(mid - half, mid + half, (n, act.size))
    for c in arm.couplings:
        Q[:, c.follower] = c.ratio * Q[:, c.leader]
    return arm.fkm(Q)


def tilt(T, rng, angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ R
    return out


def run(cart, arms, tgts, label):
    total = done = 0
    for arm, Ts in zip(arms, tgts):
        ok, pos, ang, t0 = 0, [], [], time.perf_counter()
        for T in Ts:
            res = ud.QPController(arm, target=T, lock_setup=True, chest=cart.chest).run(arm.q0)
            ok += res.status == "converged"
            s = res.summary()
            pos.append(s["final_position_error_m"])
            ang.append(max(s["final_axis_error_deg"]))
        total += len(Ts)
        done += ok
        print(f"{label} {arm.name}: {ok}/{len(Ts)} converged; final position error median "
              f"{1e3 * np.median(pos):.2f} mm (max {1e3 * max(pos):.1f}), axis median "
              f"{np.median(ang):.2f} deg (max {max(ang):.1f}); {time.perf_counter() - t0:.1f} s")
    print(f"{label}: {done}/{total} = {100 * done / total:.1f} % converged")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--scale", type=float, default=0.25)
    ap.add_argument("--tilt", type=float, default=0.2)
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    dv = create_davinci(model="dvrk")
    psms = list(dv.arms)[:3]
    run(dv, psms, [targets(a, rng, args.n, args.scale) for a in psms], "dvrk")
    th = create_davinci()
    arms = list(th.arms)
    run(th, arms, [[tilt(T, rng, args.tilt) for T in targets(a, rng, max(args.n // 5, 5),
                                                               args.scale)] for a in arms],
        "thesis")


if __name__ == "__main__":
    main()
