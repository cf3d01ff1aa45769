"""Batched ``compute_dist``: 1,000 configurations in one compiled call against a Python loop
of single calls, side by side in the same run (issue 20, item 8).

Configurations: the thesis arm against the thesis's 5 walls, at the library's default
``max_dist`` (inf: every pair measured) and at the controller's mu (0.5 m), in two batches:

- ``random``: q_start plus N(0, 0.1 rad) per joint (a fixed seed), each independent of the
  one before it (the headline case, as measured since the batch was built);
- ``path``: 1,000 evenly spaced points of a straight joint-space path from q_start, each
  joint moving N(0, 0.3 rad) in all (a trajectory, or a row of a C-space grid).

For each: the loop ``[arm.compute_dist(walls, q, max_dist) for q in Q]``, the batch
``arm.compute_dist(walls, Q, max_dist)`` (a DistanceRowsBatch: the flat rows, each
configuration measured cold: equal to the loop bit for bit, checked here), the batch with
``warm_start=True`` (each pair started from its witness point at the previous configuration:
every distance certified to tol, checked here against the loop to tol) and the cold batch
with every configuration's DistanceRows built (``[batch[b] for b in range(len(batch))]``,
what a caller that wants B separate results pays). Medians of ``--repeat`` runs, the four
alternated so that the machine's noise falls on all of them alike, in wall time and in the
process's CPU time (``--clock cpu``: less sensitive to other processes on a loaded machine);
the ratios are loop / batch.

Usage: python benchmarks/bench_compute_dist.py [--repeat 7] [--configs 1000] [--clock wall]
"""

from __future__ import annotations

import argparse
import inspect
import time

import numpy as np

import uaibot_davinci as ud


def batches(scene, B: int) -> dict[str, np.ndarray]:
    """The benchmark's two batches of B configurations (see the module docstring)."""
    rng = np.random.default_rng(0)
    q0, n = scene.q_start, scene.arm.n
    rand = q0 + rng.normal(scale=0.1, size=(B, n))
    step = rng.normal(scale=0.3, size=n)
    path = q0 + np.linspace(0.0, 1.0, B)[:, None] * step
    return {"random": rand, "path": path}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--configs", type=int, default=1000)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall")
    args = ap.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    scene = ud.scenes.thesis()
    arm, walls = scene.arm, scene.walls
    tol = ud.collision.DEFAULT_TOL
    # (a checkout without warm starts, e.g. an older main measured alternately: its batch
    # stands in for the warm one)
    has_warm = "warm_start" in inspect.signature(arm.compute_dist).parameters
    for label, Q in batches(scene, args.configs).items():
        for mu in (np.inf, 0.5):
            loop = lambda: [arm.compute_dist(walls, q, max_dist=mu) for q in Q]   # noqa: E731
            batch = lambda: arm.compute_dist(walls, Q, max_dist=mu)              # noqa: E731
            warm = lambda: arm.compute_dist(walls, Q, max_dist=mu,               # noqa: E731
                                            **({"warm_start": True} if has_warm else {}))

            def batch_items() -> list:
                b = batch()
                return [b[i] for i in range(len(b))]

            one, many, hot = loop(), batch_items(), warm()   # compiled and cached engines
            assert all(np.array_equal(a.dist, b.dist) and np.array_equal(a.jac, b.jac)
                       for a, b in zip(one, many))
            flat = np.concatenate([a.dist for a in one])
            assert np.array_equal(hot.offsets, batch().offsets)
            worst = float(np.abs(hot.rows.dist - flat).max()) if len(flat) else 0.0
            assert worst <= 1.001 * tol, worst
            times: dict[str, list[float]] = {"loop": [], "batch": [], "batch warm": [],
                                             "batch+items": []}
            for _ in range(args.repeat):
                for name, fun in (("loop", loop), ("batch", batch), ("batch warm", warm),
                                  ("batch+items", batch_items)):
                    t = clock()
                    fun()
                    times[name].append(clock() - t)
            med = {k: float(np.median(v)) for k, v in times.items()}
            rows = len(flat)
            sweeps = (float(np.mean(batch().rows.iterations)), float(np.mean(hot.rows.iterations)))
            print(f"{label}, max_dist {mu:g} m: {len(Q)} configurations, {rows / len(Q):.0f} "
                  f"rows each, sweeps per pair {sweeps[0]:.3f} cold, {sweeps[1]:.3f} warm; "
                  f"max |warm - single| {worst:.1e} m ({args.clock} clock)")
            for k, v in med.items():
                print(f"  {k:12s} {v * 1e3:8.1f} ms  ({v / len(Q) * 1e6:6.1f} us per "
                      f"configuration)")
            print(f"  ratio loop / batch: {med['loop'] / med['batch']:.2f}x; warm: "
                  f"{med['loop'] / med['batch warm']:.2f}x; with every item built: "
                  f"{med['loop'] / med['batch+items']:.2f}x")


if __name__ == "__main__":
    main()
