"""Configuration-space maps: the walls seen from the joints (thesis section 5, Figure 28).

Fix every joint of arm index 1 but two, sweep those two over a grid and colour each cell by
the minimum distance between the arm's primitives and the walls (red: collision). The
thesis did this for pairs of revolute joints to explain why the QP controller can stall in a
local minimum: the obstacle in configuration space has corners and a complex shape.

Run:  python examples/05_cspace_maps.py [--out DIR] [--grid N]
      (default DIR: out/examples/05_cspace_maps/, N = 80 values per joint)
Writes: DIR/map_q5_q6.html (one map at the start pose, the run's path on top),
DIR/maps.html (every pair of the revolute joints q2..q6, the Figure 28 grid),
DIR/map_chest_q2_q3.html (walls and chest together) and DIR/maps.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci import analysis

NAME = "05_cspace_maps"


def parse_args() -> tuple[Path, int]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=f"out/examples/{NAME}", help="output folder")
    parser.add_argument("--grid", type=int, default=80, help="values per joint (default 80)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return out, args.grid


def main() -> None:
    out, n = parse_args()
    scene = ud.scenes.thesis()
    arm, q, walls = scene.arm, scene.q_start, scene.walls
    # the run of example 03, to draw its path over the maps
    res = ud.QPController(arm, target=scene.target, obstacles=walls, chest=scene.chest).run(q)
    report: dict = {"grid": n, "maps": []}

    # --- one map: joints 4 and 5 (0-based) = thesis q5, q6; the others fixed at the start --
    t0 = time.perf_counter()
    m = analysis.cspace_distance_map(arm, walls, q, joints=(4, 5), grid=(n, n))
    dt = time.perf_counter() - t0
    print(f"distance at the start pose: {analysis.min_distance(arm, walls, q):.4f} m")
    print(f"map q5 x q6 ({n} x {n}) in {dt:.2f} s: {m.exact_pairs} exact pair distances of "
          f"{m.candidate_pairs} pairs; {100 * m.collision_fraction:.1f}% of cells in collision")
    # the run moves every joint, so its path leaves this slice: read it as "where q5, q6 went"
    m.figure(trajectory=res.q, d_safe=res.d_safe).write_html(out / "map_q5_q6.html",
                                                              include_plotlyjs=True)

    # --- Figure 28: every pair of the revolute joints q2..q6 (0-based 1..5) --------------
    t0 = time.perf_counter()
    maps = analysis.cspace_distance_maps(arm, walls, q, joints=[1, 2, 3, 4, 5], grid=(n, n))
    dt = time.perf_counter() - t0
    print(f"{len(maps)} maps of {n} x {n} in {dt:.2f} s")
    for mk in maps:
        a, b = mk.argmin()
        print(f"  q{mk.joints[0] + 1} x q{mk.joints[1] + 1}: collision in "
              f"{100 * mk.collision_fraction:5.1f}% of cells, largest distance "
              f"{np.max(mk.dist):.3f} m")
        report["maps"].append({"joints": list(mk.joints), "collision_fraction": mk.collision_fraction,
                               "min_m": float(mk.dist[a, b]), "max_m": float(np.max(mk.dist))})
    fig = analysis.maps_figure(maps, cols=4, trajectory=res.q)
    fig.write_html(out / "maps.html", include_plotlyjs=True)

    # --- walls and chest together (the chest leaves out the model's excluded pairs) -------
    mc = analysis.cspace_distance_map(arm, walls, q, joints=(1, 2), grid=(n, n), chest=scene.chest)
    print(f"walls + chest over q2 x q3: {100 * mc.collision_fraction:.1f}% in collision")
    mc.figure(title="walls and chest: min distance over (q2, q3)").write_html(
        out / "map_chest_q2_q3.html", include_plotlyjs=True)
    report["chest_collision_fraction"] = mc.collision_fraction
    (out / "maps.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out}/map_q5_q6.html, maps.html, map_chest_q2_q3.html and maps.json")


if __name__ == "__main__":
    main()
