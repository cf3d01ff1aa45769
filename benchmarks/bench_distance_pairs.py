"""Benchmark of the narrow phase: ud.distance on one pair, collision.distance_pairs on ~150
random box/cylinder pairs, cold and warm.

Prints median wall times (no asserts). Warm = started from the previous call's witness points
after a small random motion of every primitive (as between two 1 kHz control steps), and
from the exact previous answer (no motion). The kernels are compiled by numba on the first
call (cached in __pycache__ afterwards); the timings are taken after a warm-up call.

    python3 benchmarks/bench_distance_pairs.py [n_pairs]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uaibot_davinci.collision import Box, Cylinder, distance_pairs, pack  # noqa: E402
from uaibot_davinci.collision.distance import distance  # noqa: E402


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def random_prim(rng: np.random.Generator, centre: np.ndarray):
    htm = np.eye(4)
    htm[:3, :3] = random_rotation(rng)
    htm[:3, 3] = centre
    if rng.random() < 0.5:
        return Box(htm, *rng.uniform(0.02, 0.3, 3))
    return Cylinder(htm, rng.uniform(0.005, 0.1), rng.uniform(0.05, 0.5))


def small_motion(rng: np.random.Generator, prims: list, step: float = 1e-3, ang: float = 2e-3):
    out = []
    for p in prims:
        m = np.eye(4)
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        th = rng.uniform(-ang, ang)
        m[:3, :3] = np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k
        c = p.htm[:3, 3]
        m[:3, 3] = c - m[:3, :3] @ c + rng.uniform(-step, step, 3)   # rotate about the centre
        out.append(p.moved(m))
    return out


def median_time(fn, repeat: int = 200) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 150
    rng = np.random.default_rng(0)
    prims_a, prims_b = [], []
    for _ in range(n):
        ca = rng.uniform(-0.5, 0.5, 3)
        d = rng.standard_normal(3)
        prims_a.append(random_prim(rng, ca))
        prims_b.append(random_prim(rng, ca + d / np.linalg.norm(d) * rng.uniform(0.1, 0.6)))
    a, b = pack(prims_a), pack(prims_b)
    a2, b2 = pack(small_motion(rng, prims_a)), pack(small_motion(rng, prims_b))

    cold = distance_pairs(a, b)
    warm_same = distance_pairs(a, b, warm_a=cold.point_a)
    warm_moved = distance_pairs(a2, b2, warm_a=cold.point_a)
    t_cold = median_time(lambda: distance_pairs(a, b))
    t_same = median_time(lambda: distance_pairs(a, b, warm_a=cold.point_a))
    t_moved = median_time(lambda: distance_pairs(a2, b2, warm_a=cold.point_a))

    def it(res):
        return (f"iterations median {np.median(res.iterations):.0f}, max {res.iterations.max()}, "
                f"converged {res.converged.sum()}/{len(res)}, intersecting {res.intersecting.sum()}")

    # one pair from Python: the user function on two objects, cold and warm
    box = Box(np.eye(4), 0.2, 0.2, 0.2)
    cyl_htm = np.eye(4)
    cyl_htm[:3, 3] = [0.5, 0.1, 0.05]
    cyl = Cylinder(cyl_htm, 0.05, 0.3)
    one = distance(box, cyl)
    t_one = median_time(lambda: distance(box, cyl), repeat=5000)
    t_one_w = median_time(lambda: distance(box, cyl, warm_start=one), repeat=5000)
    print(f"ud.distance, one box/cylinder pair: cold {t_one * 1e6:.1f} us/call "
          f"({one.iterations} iterations), warm {t_one_w * 1e6:.1f} us/call")
    print(f"distance_pairs, {n} random box/cylinder pairs (numpy {np.__version__})")
    print(f"  cold            : {t_cold * 1e6:8.1f} us  ({t_cold / n * 1e9:6.0f} ns/pair)  {it(cold)}")
    print(f"  warm, moved 1 mm: {t_moved * 1e6:8.1f} us  ({t_moved / n * 1e9:6.0f} ns/pair)  "
          f"{it(warm_moved)}")
    print(f"  warm, same pose : {t_same * 1e6:8.1f} us  ({t_same / n * 1e9:6.0f} ns/pair)  "
          f"{it(warm_same)}")

    # the controller's usual case: no pair overlaps (overlaps add a separating-axis search)
    sep = ~cold.intersecting
    a_s, b_s, a2_s, b2_s = a.take(sep), b.take(sep), a2.take(sep), b2.take(sep)
    m = int(sep.sum())
    cold_s = distance_pairs(a_s, b_s)
    t_cold = median_time(lambda: distance_pairs(a_s, b_s))
    t_moved = median_time(lambda: distance_pairs(a2_s, b2_s, warm_a=cold_s.point_a))
    t_same = median_time(lambda: distance_pairs(a_s, b_s, warm_a=cold_s.point_a))
    w_moved = distance_pairs(a2_s, b2_s, warm_a=cold_s.point_a)
    w_same = distance_pairs(a_s, b_s, warm_a=cold_s.point_a)
    x = np.ones((3, n))
    t_call = median_time(lambda: x * x, repeat=2000)
    print(f"  (baseline: one small numpy multiply takes {t_call * 1e6:.2f} us on this machine now)")
    print(f"the {m} separated pairs only")
    print(f"  cold            : {t_cold * 1e6:8.1f} us  ({t_cold / m * 1e9:6.0f} ns/pair)  {it(cold_s)}")
    print(f"  warm, moved 1 mm: {t_moved * 1e6:8.1f} us  ({t_moved / m * 1e9:6.0f} ns/pair)  "
          f"{it(w_moved)}")
    print(f"  warm, same pose : {t_same * 1e6:8.1f} us  ({t_same / m * 1e9:6.0f} ns/pair)  "
          f"{it(w_same)}")
    # a 1 kHz step of a 0.1 m/s, 0.2 rad/s motion, and the looser tolerance tol=1e-6
    a3 = pack(small_motion(rng, [p for p, s in zip(prims_a, sep) if s], 1e-4, 2e-4))
    b3 = pack(small_motion(rng, [p for p, s in zip(prims_b, sep) if s], 1e-4, 2e-4))
    for tol in (1e-7, 1e-6):
        t_w = median_time(lambda: distance_pairs(a3, b3, warm_a=cold_s.point_a, tol=tol))
        r = distance_pairs(a3, b3, warm_a=cold_s.point_a, tol=tol)
        print(f"  warm, 0.1 mm, tol={tol:.0e}: {t_w * 1e6:6.1f} us  ({t_w / m * 1e9:6.0f} ns/pair)  {it(r)}")
    for tol in (1e-6,):
        t_w = median_time(lambda: distance_pairs(a2_s, b2_s, warm_a=cold_s.point_a, tol=tol))
        r = distance_pairs(a2_s, b2_s, warm_a=cold_s.point_a, tol=tol)
        print(f"  warm, 1 mm, tol={tol:.0e}  : {t_w * 1e6:6.1f} us  ({t_w / m * 1e9:6.0f} ns/pair)  {it(r)}")


if __name__ == "__main__":
    main()
