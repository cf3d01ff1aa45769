"""Moving obstacles (issue 19), held out: random thesis-like scenes with a cube coming at the arm.

For every scene of ``scenes.random_thesis(seed)`` whose start is clear, a 4 cm cube starts
6-12 cm from a random primitive of the arm (at the start configuration) and moves towards it
at a random speed (``--speeds``, m/s) for 3 s, then stays; the arm goes for its target with
``ud.MovingObstacle`` among the walls. Every configuration of each run, and ``--samples``
points of every step's straight path (the cube where it is at that time: constant velocity
within the step), are checked with coal's exact signed distances (``bench_safety``'s
``CoalReference`` for walls, chest and self; the cube with coal directly). Also: whether the
distance a step reports for the external family is ever above the truth (stale).

Prints numbers, no pass/fail:

    python benchmarks/bench_moving_safety.py [--scenes 20] [--dt 0.03 0.1]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import coal  # noqa: E402

import uaibot_davinci as ud  # noqa: E402
from bench_safety import TOL_PROMISE, CoalReference, _coal_shape  # noqa: E402


def cube_for(scene: ud.scenes.Scene, rng: np.random.Generator, speed: float):
    """A 4 cm cube 6-12 cm from a random arm primitive, coming at it at ``speed`` m/s for
    3 s; None when its start is closer than 3 cm to the arm or a wall."""
    arm, q = scene.arm, scene.q_start
    prims = [p for link in arm.primitives(q) for p in link]
    target = prims[int(rng.integers(len(prims)))].htm[:3, 3]
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    start = target + rng.uniform(0.06, 0.12) * u
    cube = ud.Box(ud.trn(start), 0.04, 0.04, 0.04)
    mo = ud.MovingObstacle(cube, lambda t: ud.trn(start - speed * min(t, 3.0) * u))
    at0 = mo.primitive_at(0.0, 1.0)
    if min(ud.distance(p, at0).distance for p in prims + list(scene.walls)) < 0.03:
        return None
    return mo


class CubeReference:
    """Exact signed distances between the arm's primitives and the moving cube, by coal."""

    def __init__(self, arm: ud.Manipulator, mo: ud.MovingObstacle) -> None:
        self.arm, self.mo = arm, mo
        self.shapes = [_coal_shape(int(k), h) for k, h in zip(arm.primitive_kind,
                                                                arm.primitive_half)]
        self.cube = _coal_shape(int(mo.primitive.kind), mo.primitive.half)
        self.req = coal.DistanceRequest()
        self.req.enable_signed_distance = True
        self.res = coal.DistanceResult()

    def min_at(self, q: np.ndarray, t: float, dt: float) -> float:
        H = self.arm.primitive_htm_from_frames(self.arm.frames(q[None]))[0]
        C = self.mo.htm_at(t, dt)
        tc = coal.Transform3s(np.ascontiguousarray(C[:3, :3]), np.ascontiguousarray(C[:3, 3]))
        best = np.inf
        for s, h in zip(self.shapes, H):
            if np.linalg.norm(h[:3, 3] - C[:3, 3]) > 0.6:
                continue
            self.res.clear()
            ta = coal.Transform3s(np.ascontiguousarray(h[:3, :3]),
                                  np.ascontiguousarray(h[:3, 3]))
            best = min(best, coal.distance(s, ta, self.cube, tc, self.req, self.res))
        return best


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=300)
    ap.add_argument("--dt", type=float, nargs="+", default=[0.03, 0.1])
    ap.add_argument("--speeds", type=float, nargs=2, default=[0.01, 0.05])
    ap.add_argument("--samples", type=int, default=5, help="points per step's path")
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args(argv)
    rows = []
    seed, done, t_run = args.seed0, 0, 0.0
    while done < args.scenes:
        scene = ud.scenes.random_thesis(seed)
        rng = np.random.default_rng(seed)
        seed += 1
        if not ud.scenes.start_is_clear(scene):
            continue
        mo = cube_for(scene, rng, float(rng.uniform(*args.speeds)))
        if mo is None:
            continue
        done += 1
        walls = CoalReference(scene.arm, scene.walls, scene.chest)
        cube = CubeReference(scene.arm, mo)
        for dt in args.dt:
            ctrl = ud.QPController(scene.arm, target=scene.target,
                                   obstacles=list(scene.walls) + [mo], chest=scene.chest)
            t0 = time.perf_counter()
            res = ctrl.run(scene.q_start, dt=dt, max_steps=args.steps)
            t_run += time.perf_counter() - t0
            Q = np.vstack([res.q, res.q_final[None]])
            best, _ = walls.min_by_family(Q)
            cube_d = np.array([cube.min_at(q, k * dt, dt) for k, q in enumerate(Q)])
            ends = min(float(best.min()), float(cube_d.min()))
            # the path: walls, chest and self from coal, the cube where it is at that time
            s = np.linspace(0.0, 1.0, args.samples)[1:-1]
            along = ends
            for k in range(len(Q) - 1):
                P = Q[k] + s[:, None] * (Q[k + 1] - Q[k])
                b, _ = walls.min_by_family(P)
                along = min(along, float(b.min()),
                            min(cube.min_at(p, (k + si) * dt, dt) for p, si in zip(P, s)))
            truth_ext = np.minimum(best[:-1, 0], cube_d[:-1])
            rep = res.min_dist_external
            fin = np.isfinite(rep) & np.isfinite(truth_ext)
            stale = float(np.max(rep[fin] - truth_ext[fin])) if fin.any() else 0.0
            rows.append((seed - 1, dt, res.status, res.steps, ends - res.d_safe,
                         along - res.d_safe, stale, float(cube_d.min()),
                         int(np.sum(res.softened))))
    for dt in args.dt:
        rr = [r for r in rows if r[1] == dt]
        st = Counter(r[2] for r in rr)
        ends = np.array([r[4] for r in rr])
        along = np.array([r[5] for r in rr])
        stale = np.array([r[6] for r in rr])
        print(f"dt {dt} s, {len(rr)} scenes with a moving cube ({args.speeds[0]:g}-"
              f"{args.speeds[1]:g} m/s): " + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
        d_safe = 0.01
        print(f"  runs below d_safe - 0.1 mm at steps' ends {int(np.sum(ends < -TOL_PROMISE))}, "
              f"along steps' paths {int(np.sum(along < -TOL_PROMISE))}; inside an obstacle "
              f"(< 0) at ends {int(np.sum(ends + d_safe < 0))}, along paths "
              f"{int(np.sum(along + d_safe < 0))}; worst margin ends "
              f"{1e3 * ends.min():+.3f} mm, paths {1e3 * along.min():+.3f} mm")
        print(f"  closest the cube came (over runs: min / median) "
              f"{1e3 * min(r[7] for r in rr):.3f} / {1e3 * np.median([r[7] for r in rr]):.3f}"
              f" mm; reported external distance above the truth by at most "
              f"{stale.max():.2e} m; softened steps {sum(r[8] for r in rr)}")
        for r in rr:
            if min(r[4], r[5]) < -TOL_PROMISE:
                print(f"  BELOW: seed {r[0]} ({r[2]}, {r[3]} steps): ends {1e3 * r[4]:+.3f} mm, "
                      f"path {1e3 * r[5]:+.3f} mm")
    print(f"controller time in all runs: {t_run:.1f} s")


if __name__ == "__main__":
    main()
