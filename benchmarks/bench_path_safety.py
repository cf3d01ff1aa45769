"""The whole step guarded (issue 19): every step's straight joint path checked, not only its ends.

The controller integrates q <- q + dt qdot, so between two recorded configurations the arm
moves along the straight joint path q + s dt qdot, s in [0, 1]. At large dt a thin wall can
be crossed inside one step while both ends are clear. This benchmark runs random thesis-like
scenes (``scenes.random_thesis``) with thin walls (every wall ``--thickness`` thick, default
2 mm) at large steps and checks, with coal's exact signed distances (``bench_safety``'s
``CoalReference``: walls, chest, self), ``--samples`` points of every step's path.

Prints numbers, no pass/fail:

    python benchmarks/bench_path_safety.py [--scenes 20] [--dt 0.5 1.0] [--thickness 0.002]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import uaibot_davinci as ud  # noqa: E402
from bench_safety import TOL_PROMISE, CoalReference  # noqa: E402


def thin(scene: ud.scenes.Scene, thickness: float) -> list:
    """The scene's walls with their thin side (``width``, along the wall's local x) set to
    ``thickness`` m."""
    out = []
    for w in scene.walls:
        half = np.array(w.half, dtype=float)
        out.append(ud.Box(w.htm, 2.0 * float(thickness), 2.0 * half[1], 2.0 * half[2],
                          name=w.name))
    return out


def path_minimum(ref: CoalReference, res: ud.RunResult, samples: int) -> tuple[float, float]:
    """(smallest signed distance over every step's straight path, over the steps' ends), m,
    all families."""
    Q = np.vstack([res.q, res.q_final[None]])
    s = np.linspace(0.0, 1.0, samples)[:, None]
    along, ends = np.inf, np.inf
    for k in range(len(Q) - 1):
        best, _ = ref.min_by_family(Q[k] + s * (Q[k + 1] - Q[k]))
        along = min(along, float(best.min()))
        ends = min(ends, float(best[[0, -1]].min()))
    return along, ends


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--dt", type=float, nargs="+", default=[0.5, 1.0])
    ap.add_argument("--thickness", type=float, default=0.002)
    ap.add_argument("--samples", type=int, default=41, help="points per step's path")
    args = ap.parse_args(argv)
    rows = []
    seed, done = args.seed0, 0
    t_run = 0.0
    while done < args.scenes:
        scene = ud.scenes.random_thesis(seed)
        seed += 1
        walls = thin(scene, args.thickness)
        scene = ud.scenes.Scene(scene.davinci, scene.arm, scene.arm_index, walls, scene.chest,
                                scene.target, scene.q_start)
        if not ud.scenes.start_is_clear(scene):
            continue
        done += 1
        ref = CoalReference(scene.arm, walls, scene.chest)
        for dt in args.dt:
            ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=walls,
                                   chest=scene.chest)
            t0 = time.perf_counter()
            res = ctrl.run(scene.q_start, dt=dt)
            t_run += time.perf_counter() - t0
            along, ends = path_minimum(ref, res, args.samples)
            rows.append((seed - 1, dt, res.status, res.steps, along - res.d_safe,
                         ends - res.d_safe, int(np.sum(res.step_fraction < 1.0))))
    for dt in args.dt:
        rr = [r for r in rows if r[1] == dt]
        st = Counter(r[2] for r in rr)
        along = np.array([r[4] for r in rr])
        ends = np.array([r[5] for r in rr])
        print(f"dt {dt} s, {len(rr)} scenes, walls {1e3 * args.thickness:g} mm thick: "
              + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
        print(f"  runs below d_safe - 0.1 mm along a step's path: "
              f"{int(np.sum(along < -TOL_PROMISE))} (at the steps' ends: "
              f"{int(np.sum(ends < -TOL_PROMISE))}); inside (< 0) along a path: "
              f"{int(np.sum(along + 0.01 < 0))}")
        print(f"  worst margin (distance - d_safe) along paths {1e3 * along.min():+.3f} mm, "
              f"at ends {1e3 * ends.min():+.3f} mm; steps shortened "
              f"{sum(r[6] for r in rr)} of {sum(r[3] for r in rr)}")
        for r in rr:
            if r[4] < -TOL_PROMISE:
                print(f"  BELOW: seed {r[0]} ({r[2]}, {r[3]} steps): along {1e3 * r[4]:+.3f} mm,"
                      f" ends {1e3 * r[5]:+.3f} mm")
    print(f"controller time in all runs: {t_run:.1f} s")


if __name__ == "__main__":
    main()
