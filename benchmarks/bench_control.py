"""Speed of the full control step (task + all rows + solve) on the thesis run.

For every installed QP backend: runs the thesis experiment with all rows and prints the
median build, solve and full-step time per step (and the no-collision-rows run for the
thesis's Table 2). Baselines measured in the same process, each printed as a ratio:

- the same controller with the thesis's solver, cvxopt;
- mink 1.3.0 on the same scene (``benchmarks/mink_baseline.py``: an MJCF built from our model
  data, FrameTask + ConfigurationLimit + CollisionAvoidanceLimit + coupling equalities, daqp),
  when mink and mujoco are installed (pip install mink==1.3.0 mujoco);
- upstream uaibot 1.2.7's C++ distances (compute_dist per obstacle + compute_dist_auto) plus a
  cvxopt solve, on the same configurations, when it is installed (pip install uaibot==1.2.7).

And the step's floor (``benchmarks/step_floor.py``): its compiled kernels' own time plus
daqp's own setup and solve time, and the ratio step / floor.

Usage: python benchmarks/bench_control.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import sys
from pathlib import Path

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.control.qp import available_solvers

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run_once(scene, solver, **switches):
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, solver=solver, **switches)
    return ctrl.run(scene.q_start)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scene = ud.scenes.thesis()
    run_once(scene, None)                     # compiles (or loads) the kernels
    solvers = [s for s in ("daqp", "quadprog", "proxqp", "osqp", "cvxopt")
               if s in available_solvers()]
    print(f"thesis run, arm index 1, all rows; medians over {args.repeat} runs of every step")
    print("step = build + solve + check (the guarantee: the result checked against the true "
          "distances at q + dt qdot,\n  whose measurement is the next step's distances)")
    print(f"{'solver':10s} {'status':10s} {'steps':>5s} {'build us':>9s} {'solve us':>9s} "
          f"{'check us':>9s} {'step us':>9s} {'rows min/mean/max':>18s}")
    steps = {}
    for solver in solvers:
        b, s, c = [], [], []
        for _ in range(args.repeat):
            res = run_once(scene, solver)
            b.append(res.build_time)
            s.append(res.solve_time)
            c.append(res.check_time)
        b, s, c = np.concatenate(b), np.concatenate(s), np.concatenate(c)
        steps[solver] = float(np.median(b + s + c))
        rows = res.summary()["rows"]
        print(f"{solver:10s} {res.status:10s} {res.steps:5d} {np.median(b) * 1e6:9.1f} "
              f"{np.median(s) * 1e6:9.1f} {np.median(c) * 1e6:9.1f} {steps[solver] * 1e6:9.1f} "
              f"{rows['min']:5.0f}/{rows['mean']:5.1f}/{rows['max']:4.0f}")
    best = min(steps, key=steps.get)
    off = [run_once(scene, best, guarantee=False) for _ in range(args.repeat)]
    t_off = float(np.median(np.concatenate([r.build_time + r.solve_time for r in off])))
    print(f"without the guarantee ({best}): {t_off * 1e6:.0f} us per step, {off[0].steps} steps "
          f"-> the guarantee costs {steps[best] / t_off:.2f}x the step without it")
    if "cvxopt" in steps:
        print(f"fastest: {best}, {steps[best] * 1e6:.0f} us per step = "
              f"{steps['cvxopt'] / steps[best]:.1f}x faster than the same controller with cvxopt")
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, solver=best)
    khz = ctrl.run(scene.q_start, dt=0.001, max_steps=30000)
    print(f"the same experiment at 1 kHz (dt = 1 ms, {best}): {khz.status} after {khz.steps} steps, "
          f"median step {np.median(khz.build_time + khz.solve_time + khz.check_time) * 1e6:.0f} us "
          f"(build {np.median(khz.build_time) * 1e6:.0f}, solve {np.median(khz.solve_time) * 1e6:.0f}), "
          f"closest wall {khz.min_dist_external.min():.4f} m")
    free = run_once(scene, best, external=False, chest_rows=False, self_collision=False)
    print(f"no collision rows ({best}): build {np.mean(free.build_time) * 1e6:.1f} us "
          f"({np.std(free.build_time) * 1e6:.1f}), solve {np.mean(free.solve_time) * 1e6:.1f} us "
          f"({np.std(free.solve_time) * 1e6:.1f}) mean (std); thesis: 200 (50) / 1090 (440) us")
    res = run_once(scene, best)
    print(f"all rows ({best}): build {np.mean(res.build_time) * 1e6:.1f} us "
          f"({np.std(res.build_time) * 1e6:.1f}), solve {np.mean(res.solve_time) * 1e6:.1f} us "
          f"({np.std(res.solve_time) * 1e6:.1f}) mean (std); thesis: 323480 (21790) / 2090 (450) us")
    if "daqp" in steps:
        _floor(steps["daqp"])
    try:
        from mink_baseline import mink_step_times
        mk = mink_step_times(repeat=args.repeat)
        print(f"mink 1.3.0, same scene ({mk['n_collision_pairs']} collision pairs, daqp): "
              f"{mk['median_step_s'] * 1e6:.0f} us per step, {mk['steps']} steps -> ours "
              f"({best}, {steps[best] * 1e6:.0f} us) is {mk['median_step_s'] / steps[best]:.1f}x "
              "faster")
    except ImportError as exc:
        print(f"mink not installed ({exc}; pip install mink==1.3.0 mujoco): no mink comparison")
    try:
        _upstream(scene, res, steps[best])
    except ImportError:
        print("upstream uaibot not installed (pip install uaibot==1.2.7): no C++ comparison")


def _floor(t_step):
    """The step's floor (``benchmarks/step_floor.py``, in its own process: it wraps the
    kernels before first use) and the step's ratio to it."""
    import subprocess

    out = subprocess.run([sys.executable, str(Path(__file__).resolve().parent / "step_floor.py")],
                         capture_output=True, text=True, check=False)
    try:
        floor, kern, solve, n = out.stdout.split()[-4:]
    except ValueError:
        print(f"floor: not measured ({out.stderr.strip().splitlines()[-1:]})")
        return
    print(f"floor (daqp): {float(floor):.1f} us per step = compiled kernels {float(kern):.1f} "
          f"+ daqp's own setup and solve {float(solve):.1f} (median over {n} steps) -> step / "
          f"floor = {t_step * 1e6 / float(floor):.2f}")
    for line in out.stderr.splitlines():
        if line.startswith("daqp's own reading"):
            print(f"  ({line})")


def _upstream(scene, res, t_ours):
    import uaibot as ub  # optional, for this comparison only

    robot = ub.Robot.create_davinci()
    arm_u = robot.list_of_objects[1]
    obstacles = [ub.Box(htm=np.matrix(b.htm), width=b.width, depth=b.depth, height=b.height)
                 for b in list(scene.walls) + scene.chest.primitives]
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, solver="cvxopt")
    ctrl.reset(scene.q_start)
    times = []
    for q in res.q[:: max(1, res.steps // 40)]:
        qm = np.matrix(q).reshape(-1, 1)
        t = time.perf_counter()
        for o in obstacles:
            arm_u.compute_dist(o, q=qm, max_dist=0.5, mode="c++")
        arm_u.compute_dist_auto(q=qm, max_dist=0.25, mode="c++")
        t_dist = time.perf_counter() - t
        qp = ctrl.build(q)
        t = time.perf_counter()
        ud.control.solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, "cvxopt")
        times.append(t_dist + time.perf_counter() - t)
    t_up = float(np.median(times))
    print(f"upstream C++ distances + cvxopt solve: {t_up * 1e3:.2f} ms per step -> ours is "
          f"{t_up / t_ours:.1f}x faster")


if __name__ == "__main__":
    main()
