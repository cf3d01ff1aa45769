"""With and without collision rows: the thesis's comparison (section 4, Table 2, Figures 21-27).

Both runs start at the thesis's start pose and track the same target. The second keeps only
the joint-limit and coupling rows, so it converges too, but through the walls.

Run:  python examples/04_comparison.py [--out DIR]     (default DIR: out/examples/04_comparison/)
Writes: DIR/table.md (Table 2 and the other numbers, also printed), DIR/comparison.html
(distances, task error, rows and timing of both runs overlaid), DIR/animation_all_rows.html,
DIR/animation_no_collision_rows.html (with the closest wall segment drawn in every frame:
Figure 24's collisions) and DIR/comparison.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci import analysis

NAME = "04_comparison"
RUNS = {
    "all": {},                                           # every constraint family
    "joint limits + passive only": dict(external=False, chest_rows=False, self_collision=False),
}


def parse_out() -> Path:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=f"out/examples/{NAME}", help="output folder")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def collision_intervals(t: np.ndarray, d: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals (s) during which the distance d (T,) is zero."""
    hit = np.concatenate([[False], d <= 0.0, [False]])
    starts, ends = np.flatnonzero(~hit[:-1] & hit[1:]), np.flatnonzero(hit[:-1] & ~hit[1:])
    return [(float(t[a]), float(t[b - 1])) for a, b in zip(starts, ends)]


def main() -> None:
    out = parse_out()
    scene = ud.scenes.thesis()
    results = {}
    for label, switches in RUNS.items():
        ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                               chest=scene.chest, **switches)
        t0 = time.perf_counter()
        res = results[label] = ctrl.run(scene.q_start)
        wall = time.perf_counter() - t0
        print(f"[{label}] {res.status} after {res.steps} steps: {wall:.2f} s wall for "
              f"{res.steps * res.dt:.2f} s simulated")

    # Table 2 with the median build and solve time per step (what a step costs: the first
    # step loads caches and would dominate a mean), steps, closest wall and rows; the wall
    # distance is recomputed over every pair (no pruning) along the whole trajectory
    table = analysis.comparison_table(results, obstacles=scene.walls, timing="median")
    print("\n" + table)
    print("\nthesis Table 2 (pure Python, mean (std) per step): all 0.32348 (0.02179) / 0.00209 "
          "(0.00045) s; joint limits + passive 0.00020 (0.00005) / 0.00109 (0.00044) s")
    # each step ends by measuring the distances at its end (with collision rows also checking
    # the step against them), and the next step's build reuses that measurement (kinematics,
    # distances): a build is its rows' assembly, and build + check is what a step's rows cost
    for label, res in results.items():
        b, c = np.median(res.build_time) * 1e3, np.median(res.check_time) * 1e3
        print(f"  {label}: check {c:.4f} ms/step (median); build + check {b + c:.4f} ms")

    # when did the run without collision rows hit a wall, and with which primitive?
    # (the thesis sees two collisions: the needle through a wall, a primitive at the end)
    free = results["joint limits + passive only"]
    d_free = analysis.min_distance(scene.arm, scene.walls, free.q)   # (T,) m, all pairs
    hits = collision_intervals(free.t, d_free)
    print(f"without collision rows the arm touches a wall during {len(hits)} interval(s): "
          + ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in hits))
    rows_free = [scene.arm.compute_dist(scene.walls, q) for q in free.q]   # every pair per step
    touching: dict[str, list[float]] = {}
    for t, rows in zip(free.t, rows_free):
        for i in np.flatnonzero(rows.dist <= 0.0):
            key = (f"link {rows.link[i]} primitive {rows.primitive[i]} - "
                   f"{scene.walls[rows.obstacle[i]].name}")
            touching.setdefault(key, []).append(float(t))
    for key, ts in touching.items():
        print(f"  {key}: {ts[0]:.2f}-{ts[-1]:.2f} s ({len(ts)} steps)")

    # figures: both runs overlaid (thesis Figures 16 and 23, 15 and 22, 19, 20 and 27)
    ud.save_figures(analysis.comparison_figures(results, obstacles=scene.walls),
                    out / "comparison.html", title="With and without collision rows")
    # animations; the second draws the closest arm-wall segment of every step (Figure 24)
    for label, res in results.items():
        sim = ud.Simulation([scene.davinci, *scene.walls, ud.Frame(scene.target, name="target")],
                            title=f"Thesis experiment: {label}")
        witness = None
        if res is free:      # one segment per step: the closest arm-wall pair
            witness = [(r.point_robot[[np.argmin(r.dist)]], r.point_obstacle[[np.argmin(r.dist)]])
                       for r in rows_free]
        sim.record(res, witness=witness)
        fname = "animation_all_rows.html" if res is not free else "animation_no_collision_rows.html"
        sim.save(out / fname)
    (out / "table.md").write_text(table + "\n")
    rows = analysis.comparison_rows(results, obstacles=scene.walls)
    (out / "comparison.json").write_text(json.dumps(
        {"runs": rows, "collision_intervals_s": hits, "touching_s": touching}, indent=2))
    print(f"wrote {out}/table.md, comparison.html, animation_*.html and comparison.json")


if __name__ == "__main__":
    main()
