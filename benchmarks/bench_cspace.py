"""Benchmark of analysis.cspace_distance_map: a 100 x 100 map of arm index 1 against the five
walls of the thesis scene, against two baselines measured in the same run.

- map: ``cspace_distance_map`` (batched frames, AABB lower bounds, exact distances only for
  pairs that can still be the minimum of their configuration); median of ``repeats`` runs.
- loop: the per-configuration loop ``min(arm.compute_dist(walls, q).dist)`` (every pair,
  max_dist = inf) on a random subsample of the cells, extrapolated to the whole grid.
- unpruned: one ``distance_pairs`` call over every (primitive, wall) pair of a subsample of
  cells (batched, but no pruning), extrapolated.

Prints numbers only (no asserts).

    python3 benchmarks/bench_cspace.py [n_grid] [joint_i joint_j]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uaibot_davinci import scenes  # noqa: E402
from uaibot_davinci.analysis import cspace_distance_map  # noqa: E402
from uaibot_davinci.collision import PrimitiveArrays, distance_pairs, pack  # noqa: E402


def main(argv: list[str]) -> None:
    n = int(argv[0]) if argv else 100
    pairs = [(int(argv[1]), int(argv[2]))] if len(argv) >= 3 else [(1, 2), (4, 5), (0, 1)]
    repeats, n_loop, n_unpruned = 3, 200, 400
    scene = scenes.thesis()
    arm, walls, q = scene.arm, scene.walls, scene.q_start
    rng = np.random.default_rng(0)
    print(f"arm index 1 ({arm.n_primitives} primitives) x {len(walls)} walls, grid {n} x {n} "
          f"= {n * n} configurations, {n * n * arm.n_primitives * len(walls)} pairs")
    obst = pack(walls)
    ia, ib = [x.ravel() for x in np.meshgrid(np.arange(arm.n_primitives), np.arange(len(obst)),
                                             indexing="ij")]
    for joints in pairs:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            m = cspace_distance_map(arm, walls, q, joints, grid=(n, n))
            times.append(time.perf_counter() - t0)
        t_map = float(np.median(times))
        Q = m.configurations().reshape(-1, arm.n)
        D = m.dist.ravel()

        cells = rng.choice(Q.shape[0], n_loop, replace=False)
        t0 = time.perf_counter()
        d_loop = np.array([arm.compute_dist(walls, Q[c]).dist.min() for c in cells])
        t_loop = (time.perf_counter() - t0) / n_loop * Q.shape[0]

        cells_u = rng.choice(Q.shape[0], n_unpruned, replace=False)
        t0 = time.perf_counter()
        H = arm.primitive_htm_from_frames(arm.frames(Q[cells_u]))          # (S, m, 4, 4)
        kind = np.tile(arm.primitive_arrays(q).kind, n_unpruned)
        half = np.tile(arm.primitive_arrays(q).half, (n_unpruned, 1))
        world = PrimitiveArrays(kind, H[..., :3, :3].reshape(-1, 3, 3), H[..., :3, 3].reshape(-1, 3),
                                half)
        rows = (np.arange(n_unpruned)[:, None] * arm.n_primitives + ia[None, :]).ravel()
        res = distance_pairs(world.take(rows), obst.take(np.tile(ib, n_unpruned)), max_iter=500)
        d_unpruned = res.dist.reshape(n_unpruned, -1).min(axis=1)
        t_unpruned = (time.perf_counter() - t0) / n_unpruned * Q.shape[0]

        err = max(np.abs(d_loop - D[cells]).max(), np.abs(d_unpruned - D[cells_u]).max())
        print(f"\njoints {joints} (thesis q{joints[0] + 1}, q{joints[1] + 1}):")
        print(f"  map                 {t_map:7.3f} s  (median of {repeats}; "
              f"{m.exact_pairs} exact pair distances = "
              f"{100 * m.exact_pairs / m.candidate_pairs:.1f}% of all pairs; "
              f"{100 * m.collision_fraction:.1f}% of cells in collision)")
        print(f"  loop compute_dist   {t_loop:7.3f} s  (extrapolated from {n_loop} cells)  "
              f"ratio {t_loop / t_map:6.1f}x")
        print(f"  batched, unpruned   {t_unpruned:7.3f} s  (extrapolated from {n_unpruned} cells) "
              f"ratio {t_unpruned / t_map:6.1f}x")
        print(f"  largest difference map vs baselines on the sampled cells: {err:.2e} m")


if __name__ == "__main__":
    main(sys.argv[1:])
