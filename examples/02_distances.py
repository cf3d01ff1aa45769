"""Distances and witness points: between primitives, the arm and the walls, the arm and itself,
the arm and the chest; and an animation that draws the closest-point segments.

Run:  python examples/02_distances.py [--out DIR]       (default DIR: out/examples/02_distances/)
Writes: DIR/distances.html (arm index 1 swings its joint q5 towards the walls; one witness
segment per wall, from the wall's closest point to the arm's) and DIR/distances.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import uaibot_davinci as ud

NAME = "02_distances"


def parse_out() -> Path:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=f"out/examples/{NAME}", help="output folder")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def closest_per_wall(rows: ud.DistanceRows, n_walls: int) -> tuple[np.ndarray, np.ndarray]:
    """Witness points (k, 3), (k, 3) of the closest row for each wall that has rows."""
    pa, pb = [], []
    for w in range(n_walls):
        sel = np.flatnonzero(rows.obstacle == w)
        if sel.size:
            best = sel[np.argmin(rows.dist[sel])]
            pa.append(rows.point_robot[best])
            pb.append(rows.point_obstacle[best])
    return np.array(pa).reshape(-1, 3), np.array(pb).reshape(-1, 3)


def main() -> None:
    out = parse_out()
    report: dict = {}

    # --- 1. two primitives: alternating projections give the distance and witness points --
    box = ud.Box(ud.trn([0, 0, 0]) @ ud.rotz(0.3), width=0.2, depth=0.1, height=0.4)
    cyl = ud.Cylinder(ud.trn([0.5, 0.1, 0.1]) @ ud.rotx(np.pi / 2), radius=0.05, height=0.3)
    r = ud.distance(box, cyl)          # DistanceResult: distance (m), point_a, point_b, normal
    print(f"box-cylinder: {r.distance:.4f} m, witness on the box {np.round(r.point_a, 4)}, "
          f"on the cylinder {np.round(r.point_b, 4)} ({r.iterations} iterations)")
    # two balls have a closed form: |c1 - c2| - r1 - r2
    b1, b2 = ud.Ball(ud.trn([0, 0, 0]), 0.1), ud.Ball(ud.trn([0.3, 0.4, 0]), 0.2)
    rb = ud.distance(b1, b2)
    print(f"ball-ball: {rb.distance:.6f} m (closed form {0.5 - 0.1 - 0.2:.6f} m)")
    report["box_cylinder_m"], report["ball_ball_m"] = r.distance, rb.distance

    # --- 2. the arm against the walls of the thesis scene ---------------------------------
    scene = ud.scenes.thesis()
    arm, q, walls = scene.arm, scene.q_start, scene.walls
    rows = arm.compute_dist(walls, q)          # every (primitive, wall) pair: max_dist = inf
    k = int(np.argmin(rows.dist))
    print(f"\narm-walls: {len(rows)} pairs ({arm.n_primitives} primitives x {len(walls)} walls); "
          f"closest {rows.dist[k]:.4f} m: link {rows.link[k]} primitive {rows.primitive[k]} "
          f"to {walls[rows.obstacle[k]].name}")
    near = arm.compute_dist(walls, q, max_dist=0.5)   # the controller's AABB pruning, mu = 0.5 m
    print(f"with AABB pruning at 0.5 m only {len(near)} pairs remain (same minimum: "
          f"{near.min_dist:.4f} m)")
    # each row's jac is the gradient of that distance (thesis eq. 3.4): check one row
    eps, dq = 1e-6, np.zeros(arm.n)
    j = int(np.argmax(np.abs(rows.jac[k])))
    dq[j] = eps
    pair = (rows.link == rows.link[k]) & (rows.primitive == rows.primitive[k]) & \
        (rows.obstacle == rows.obstacle[k])
    d_plus = arm.compute_dist(walls, q + dq).dist[pair][0]
    d_minus = arm.compute_dist(walls, q - dq).dist[pair][0]
    print(f"d(dist)/dq{j + 1}: row {rows.jac[k, j]:.5f}, finite difference "
          f"{(d_plus - d_minus) / (2 * eps):.5f} m/rad")
    report["arm_walls_min_m"] = float(rows.min_dist)

    # --- 3. self-collision and the chest --------------------------------------------------
    auto = arm.compute_dist_auto(q)            # links i, j >= i + 2; rows carry both links
    k = int(np.argmin(auto.dist))
    print(f"\nself: {len(auto)} pairs, closest {auto.min_dist:.4f} m (links {auto.link[k]} and "
          f"{auto.obstacle_link[k]})")
    chest = arm.compute_dist_chest(scene.chest, q)
    print(f"chest: {len(chest)} pairs (the model leaves out {arm.chest_excluded}), "
          f"closest {chest.min_dist:.4f} m")
    report["self_min_m"], report["chest_min_m"] = auto.min_dist, chest.min_dist

    # --- 4. animation: swing q5 towards the walls, draw one witness segment per wall ------
    sim = ud.Simulation([scene.davinci, *walls], title="Witness points: arm 1 and the walls")
    angles = np.deg2rad(np.concatenate([np.linspace(-90, -175, 40), np.linspace(-175, -90, 40)]))
    mins = []
    for t, a in enumerate(angles):
        qa = q.copy()
        qa[4] = a                                   # thesis q5 (0-based index 4)
        rows_t = arm.compute_dist(walls, qa)
        mins.append(rows_t.min_dist)
        sim.add_frame(0.05 * t, arm, qa, witness=closest_per_wall(rows_t, len(walls)))
    sim.save(out / "distances.html")
    print(f"\nswing of q5 from -90 to -175 deg: closest wall distance {min(mins):.4f} .. "
          f"{max(mins):.4f} m (0 = collision)")
    report["swing_min_m"] = [float(min(mins)), float(max(mins))]
    (out / "distances.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out / 'distances.html'} and distances.json")


if __name__ == "__main__":
    main()
