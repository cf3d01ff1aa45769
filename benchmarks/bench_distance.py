"""Speed of all distance rows of one control step on the thesis scene (issue 3).

Rows of one step: arm index 1 against the 5 walls (mu = 0.5 m), the chest's 5 boxes
(mu = 0.5 m) and itself (mu_auto = 0.25 m), warm-started from the previous step, computed
(a) repeatedly at the start configuration, (b) along the thesis trajectory (the q of each
step of the all-rows run, dt = 30 ms as in the thesis) and (c) along the same experiment run
at a kilohertz (dt = 1 ms, the rate a surgical controller runs at: smaller motion per step,
better warm starts). Prints the median per step, with the arm's forward kinematics and
given the step's frames (as the controller calls the engine), the pair counts, the per-pair
cost and how many steps had a pair that the first sweep left open (those take a Newton step).

Baseline in the same run: the same rows computed pair by pair with the single-pair
`ud.distance` in a Python loop (the thesis's structure, sampled and extrapolated) and, when
the optional upstream package is installed (pip install uaibot==1.2.7), its C++
compute_dist / compute_dist_auto on the same scene.

Usage: python benchmarks/bench_distance.py
"""

from __future__ import annotations

import time

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.robots.distance_rows import ArmDistances


def median_time(fun, reps):
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fun()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def along(eng, arm, traj, reps, frames):
    """Median time per step (and mean pair count, share of steps with a pair the first sweep
    left open) of the rows along ``traj``, each step warm-started from the previous one;
    with ``frames`` the step's frames are given, as the controller passes them."""
    per_step, n_pairs, open_steps = [], [], 0
    for _ in range(reps):
        eng.reset_warm_start()
        for q in traj:
            F = arm.frames(q) if frames else None
            t = time.perf_counter()
            r = eng.compute(q, F=F, check=False)
            per_step.append(time.perf_counter() - t)
            n_pairs.append(sum(len(v) for v in r.values()))
            open_steps += max(int(v.iterations.max()) if len(v) else 1 for v in r.values()) > 1
    return float(np.median(per_step)), float(np.mean(n_pairs)), open_steps / (reps * len(traj))


def main() -> None:
    scene = ud.scenes.thesis()
    arm = scene.arm
    ctrl = ud.QPController(arm, target=scene.target, obstacles=scene.walls, chest=scene.chest)
    run = ctrl.run(scene.q_start)
    traj = run.q
    eng = ctrl.distances          # the controller's own engine: same mu, tol and max_iter
    print(f"narrow phase settings of the controller: tol {eng.tol} m, max_iter {eng.max_iter}")

    # (a) start configuration, warm
    eng.compute(scene.q_start)
    t_start = median_time(lambda: eng.compute(scene.q_start, check=False), 500)
    F0 = arm.frames(scene.q_start)
    t_start_f = median_time(lambda: eng.compute(scene.q_start, F=F0, check=False), 500)
    t_fk = median_time(lambda: arm.frames(scene.q_start), 2000)
    rows = eng.compute(scene.q_start)
    counts = {k: len(v) for k, v in rows.items()}

    # (b) along the thesis trajectory (dt = 30 ms), (c) the same experiment at 1 kHz
    fast = ud.QPController(arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest).run(scene.q_start, dt=0.001, max_steps=30000)
    t_traj, mean_pairs, open_traj = along(eng, arm, traj, 3, frames=False)
    t_traj_f, _, _ = along(eng, arm, traj, 3, frames=True)
    t_khz, _, open_khz = along(eng, arm, fast.q, 1, frames=False)
    t_khz_f, _, _ = along(eng, arm, fast.q, 1, frames=True)

    # baseline: the same pairs one by one (Python loop over pairs), sampled steps
    def loop_rows(q):
        prims = arm.primitives(q)
        flat = [(l, p) for l, ps in enumerate(prims) for p in ps]
        out = []
        for fam, obstacles, mu in (("external", scene.walls, 0.5), ("chest", scene.chest.primitives, 0.5)):
            for _, p in flat:
                for o in obstacles:
                    lo_a, hi_a = p.aabb()
                    lo_b, hi_b = o.aabb()
                    if ud.collision.aabb_distance(lo_a, hi_a, lo_b, hi_b)[0] < mu:
                        out.append(ud.distance(p, o, tol=1e-6).distance)
        for i, (la, pa) in enumerate(flat):
            for lb, pb in flat[i + 1:]:
                if lb - la >= 2:
                    lo_a, hi_a = pa.aabb()
                    lo_b, hi_b = pb.aabb()
                    if ud.collision.aabb_distance(lo_a, hi_a, lo_b, hi_b)[0] < 0.25:
                        out.append(ud.distance(pa, pb, tol=1e-6).distance)
        return out
    sample = traj[:: max(1, len(traj) // 10)]
    t_loop = float(np.median([median_time(lambda q=q: loop_rows(q), 1) for q in sample]))

    us = 1e6
    print("thesis scene, arm index 1: 5 walls (mu 0.5 m), chest 5 boxes (mu 0.5 m), self (mu 0.25 m)")
    print(f"  rows at the start configuration: {counts} (total {sum(counts.values())})")
    print("  median per step, all rows, warm-started; 'with FK' includes the arm's forward")
    print(f"  kinematics ({t_fk * us:.1f} us), 'given frames' is how the controller calls it (its")
    print("  step computes the frames once, for the task and the distances):")
    print(f"    start configuration:                    with FK {t_start * us:6.1f} us   "
          f"given frames {t_start_f * us:6.1f} us")
    print(f"    thesis trajectory, dt 30 ms ({len(traj)} x 3):  with FK {t_traj * us:6.1f} us   "
          f"given frames {t_traj_f * us:6.1f} us   ({mean_pairs:.0f} pairs on average, "
          f"{t_traj / mean_pairs * us:.2f} us per pair; {open_traj:.0%} of the steps have a "
          f"pair the first sweep leaves open)")
    print(f"    same experiment at 1 kHz ({fast.steps}):     with FK {t_khz * us:6.1f} us   "
          f"given frames {t_khz_f * us:6.1f} us   ({open_khz:.0%} of the steps have an open pair)")
    print(f"  baseline, Python loop over pairs with ud.distance: median {t_loop * 1e3:.2f} ms per step"
          f"  -> batched (30 ms trajectory, with FK) is {t_loop / t_traj:.0f}x faster")
    _user_calls(scene, traj)
    try:
        _upstream(scene, traj, t_traj)
    except ImportError:
        print("  upstream uaibot not installed (pip install uaibot==1.2.7): no C++ comparison")


def _user_calls(scene, traj):
    """The calls a user loops over: compute_dist (walls, max_dist 0.5) and ud.distance (one
    pair), against the same computation through a fresh engine per call (what each
    compute_dist call cost before engines were cached)."""
    arm, walls = scene.arm, scene.walls
    sample = traj[:: max(1, len(traj) // 30)]
    arm.compute_dist(walls, sample[0], 0.5)
    t_call = float(np.median([median_time(lambda q=q: arm.compute_dist(walls, q, 0.5), 200)
                              for q in sample]))

    def fresh(q):
        return ArmDistances(arm, obstacles=walls, max_dist=0.5).compute(q)["external"]

    t_fresh = float(np.median([median_time(lambda q=q: fresh(q), 5) for q in sample[:10]]))
    a, b = walls[0], arm.primitives(sample[0])[8][0]
    ud.distance(a, b)
    t_pair = median_time(lambda: ud.distance(a, b), 2000)
    print(f"  arm.compute_dist(walls, q, 0.5) in a loop: median {t_call * 1e6:.1f} us per call "
          f"(a fresh engine per call: {t_fresh * 1e6:.0f} us, {t_fresh / t_call:.0f}x); "
          f"ud.distance(wall, tool cylinder): {t_pair * 1e6:.1f} us")


def _upstream(scene, traj, t_ours):
    import uaibot as ub  # optional: only for this comparison

    robot = ub.Robot.create_davinci()
    arm_u = robot.list_of_objects[1] if hasattr(robot, "list_of_objects") else robot.arms[1]
    walls = [ub.Box(htm=np.matrix(w.htm), width=w.width, depth=w.depth, height=w.height)
             for w in scene.walls]
    chest = [ub.Box(htm=np.matrix(b.htm), width=b.width, depth=b.depth, height=b.height)
             for b in scene.chest.primitives]

    def step(q):
        qm = np.matrix(q).reshape(-1, 1)
        for o in walls + chest:
            arm_u.compute_dist(o, q=qm, max_dist=0.5, mode="c++")
        arm_u.compute_dist_auto(q=qm, max_dist=0.25, mode="c++")

    sample = traj[:: max(1, len(traj) // 30)]
    step(sample[0])
    t_up = float(np.median([median_time(lambda q=q: step(q), 1) for q in sample]))
    print(f"  upstream uaibot 1.2.7 (C++ compute_dist x10 + compute_dist_auto): median "
          f"{t_up * 1e3:.2f} ms per step -> ours is {t_up / t_ours:.1f}x faster")


if __name__ == "__main__":
    main()
