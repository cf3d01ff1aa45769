"""Batched ``compute_dist``: 1,000 configurations in one compiled call against a Python loop
of single calls, side by side in the same run (issue 20, item 8).

Configurations: the thesis arm near its start (q_start plus N(0, 0.1 rad) per joint, a
fixed seed) against the thesis's 5 walls, at the library's default ``max_dist`` (inf: every
pair measured) and at the controller's mu (0.5 m). For each: the loop
``[arm.compute_dist(walls, q, max_dist) for q in Q]``, the batch
``arm.compute_dist(walls, Q, max_dist)`` (a DistanceRowsBatch: the flat rows), and the batch
with every configuration's DistanceRows built (``[batch[b] for b in range(len(batch))]``,
what a caller that wants B separate results pays). Medians of ``--repeat`` runs, the three
alternated so that the machine's noise falls on all of them alike; the ratios are loop /
batch. The batch's rows equal the loop's bit for bit (checked here, and in
tests/robots/test_distance_engine.py).

Usage: python benchmarks/bench_compute_dist.py [--repeat 7] [--configs 1000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import uaibot_davinci as ud


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--configs", type=int, default=1000)
    args = ap.parse_args()
    scene = ud.scenes.thesis()
    arm, walls = scene.arm, scene.walls
    rng = np.random.default_rng(0)
    Q = scene.q_start + rng.normal(scale=0.1, size=(args.configs, arm.n))
    for mu in (np.inf, 0.5):
        loop = lambda: [arm.compute_dist(walls, q, max_dist=mu) for q in Q]   # noqa: E731
        batch = lambda: arm.compute_dist(walls, Q, max_dist=mu)              # noqa: E731

        def batch_items() -> list:
            b = batch()
            return [b[i] for i in range(len(b))]

        one, many = loop(), batch_items()                 # compiled and cached engines
        assert all(np.array_equal(a.dist, b.dist) and np.array_equal(a.jac, b.jac)
                   for a, b in zip(one, many))
        times: dict[str, list[float]] = {"loop": [], "batch": [], "batch+items": []}
        for _ in range(args.repeat):
            for name, fun in (("loop", loop), ("batch", batch), ("batch+items", batch_items)):
                t = time.perf_counter()
                fun()
                times[name].append(time.perf_counter() - t)
        med = {k: float(np.median(v)) for k, v in times.items()}
        rows = len(batch().rows)
        print(f"max_dist {mu:g} m: {len(Q)} configurations, {rows / len(Q):.0f} rows each")
        for k, v in med.items():
            print(f"  {k:12s} {v * 1e3:8.1f} ms  ({v / len(Q) * 1e6:6.1f} us per configuration)")
        print(f"  ratio loop / batch: {med['loop'] / med['batch']:.2f}x; loop / batch with "
              f"every item built: {med['loop'] / med['batch+items']:.2f}x")


if __name__ == "__main__":
    main()
