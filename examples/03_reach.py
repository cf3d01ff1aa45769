"""Reach the thesis target among the five walls with every constraint family (thesis 3.3, 4).

Run:  python examples/03_reach.py [--out DIR]             (default DIR: out/examples/03_reach/)
Writes: DIR/animation.html (the run), DIR/plots.html (task error, distances, joints, rows
and timing per step: thesis Figures 15-20) and DIR/summary.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import uaibot_davinci as ud

NAME = "03_reach"


def parse_out() -> Path:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=f"out/examples/{NAME}", help="output folder")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def main() -> None:
    out = parse_out()
    scene = ud.scenes.thesis()          # arm index 1, five walls, the chest, target, start q

    # every gain defaults to the thesis's Table 1 (K_r = 2, mu = 0.5 m, d_safe = 0.01 m, ...);
    # all constraint families are on: walls, chest, self-collision, joint limits, coupling
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    print(f"solver {ctrl.solver}; families {[c.name for c in ctrl.constraints]}")
    t0 = time.perf_counter()
    res = ctrl.run(scene.q_start, dt=0.03, max_steps=790)   # explicit Euler, thesis's dt
    wall = time.perf_counter() - t0     # the run's wall-clock time: a first run in a process
    #                                     also loads the compiled kernels from numba's cache

    s = res.summary()
    print(f"{res.status} after {res.steps} steps: {wall:.2f} s wall for {s['time_s']:.2f} s "
          "simulated")
    print(f"final position error {s['final_position_error_m'] * 1e3:.3f} mm, axis errors "
          f"{np.round(s['final_axis_error_deg'], 2)} deg")
    print(f"closest wall {s['min_dist_external_m']:.4f} m, chest {s['min_dist_chest_m']:.4f} m, "
          f"self {s['min_dist_self_m']:.4f} m (d_safe {res.d_safe} m)")
    print(f"rows per step min/mean/max {s['rows']['min']:.0f} / {s['rows']['mean']:.1f} / "
          f"{s['rows']['max']:.0f} (thesis: 22 / 121 / 144)")
    # medians: what a step costs (the first step loads caches and would dominate a mean)
    print(f"per step (medians): build {s['build_time_s']['median'] * 1e3:.4f} ms, solve "
          f"{s['solve_time_s']['median'] * 1e3:.4f} ms")

    # the animation: the whole cart, the walls and the target frame; one frame per step
    sim = ud.Simulation([scene.davinci, *scene.walls, ud.Frame(scene.target, name="target")],
                        title="Thesis experiment: all constraints")
    sim.record(res)
    sim.save(out / "animation.html")
    ud.save_figures(res.figures(), out / "plots.html", title="Thesis experiment: all constraints")
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    print(f"wrote {out / 'animation.html'}, plots.html and summary.json")


if __name__ == "__main__":
    main()
