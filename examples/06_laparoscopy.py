"""A laparoscopy: the arms through their ports, their tips following a surgeon's hands.

``ud.scenes.laparoscopy()`` lays a patient on a table under the cart (the abdominal wall
with a hole at each port), places each arm so that its instrument enters its port, and gives
each tip a target inside the body that moves as a surgeon's hand at the console. The thesis
model (the default; arms 0, 1 and 3 have ports) has no remote centre of motion: a
``PortConstraint`` per arm keeps its shaft within eps of its port, which makes it pivot there
as a laparoscopic arm must. With ``--model dvrk`` the three PSMs and the endoscope each have
an exact remote centre, solved onto its port and locked there with the setup joints; the
PSMs' wrists take the tip's pose (as a rotation vector, ``AxisAnglePoseTask``: the
orientation keeps within hundredths of a degree while the shaft pivots), the endoscope is
held. The run is made twice, with the
port constraints and without, to show what they do.

Run:  python examples/06_laparoscopy.py [--model thesis|dvrk] [--out DIR] [--steps N]
      (default DIR: out/examples/06_laparoscopy/, N = 400 steps of 0.03 s)
Writes: DIR/animation.html (the run with the ports), DIR/plots.html and DIR/summary.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import uaibot_davinci as ud

NAME = "06_laparoscopy"


def parse_args() -> tuple[Path, int, str]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", choices=("thesis", "dvrk"), default="thesis",
                        help="the cart's model (default thesis)")
    parser.add_argument("--out", default=f"out/examples/{NAME}", help="output folder")
    parser.add_argument("--steps", type=int, default=400, help="steps of 0.03 s (default 400)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return out, args.steps, args.model


def measure(sc, res) -> dict:
    """Per ported arm: the farthest its shaft line passed from its port, and how far its tip
    was from its moving target after the first 5 s (and, for a pose target, by how much its
    orientation was off, degrees)."""
    out = {}
    for k in sc.port_arms:
        run, arm = res.runs[k], sc.cart.arms[k]
        d = max(sc.shaft_distance(k, q) for q in run.q)
        err, ang = [], []
        for q, t in zip(run.q, run.t):
            if t < 5.0:
                continue
            T, G = arm.fkm(q), np.asarray(sc.targets[k](t))
            p = G[:3, 3] if G.shape == (4, 4) else G
            err.append(np.linalg.norm(T[:3, 3] - p))
            if G.shape == (4, 4):
                c = 0.5 * (np.trace(G[:3, :3].T @ T[:3, :3]) - 1.0)
                ang.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
        out[arm.name] = {"max_shaft_to_port_mm": 1e3 * d,
                         "max_tip_error_mm": 1e3 * max(err) if err else None,
                         "median_tip_error_mm": 1e3 * float(np.median(err)) if err else None,
                         "max_tip_angle_error_deg": float(max(ang)) if ang else None}
    return out


def main() -> None:
    out, steps, model = parse_args()
    t0 = time.perf_counter()
    sc = ud.scenes.laparoscopy(model=model)     # thesis: arms 0, 1 and 3; dvrk: all four
    print(f"{model} model, scene in {time.perf_counter() - t0:.1f} s: ports for arms "
          f"{list(sc.port_arms)}, {len(sc.obstacles)} body parts, eps {sc.eps * 1e3:g} mm, "
          f"setup joints {'locked' if sc.lock_setup else 'free'}")
    for k, (rp, ru, clear) in sc.setup.items():
        print(f"  arm {k}: remote centre placed to {rp:.1e} m, shaft aimed to {ru:.1e}, "
              f"start clearance {clear * 1e3:.1f} mm")
    summary = {}
    for name, extra in (("ports", {}), ("no_ports", {"extra_constraints": []})):
        ctrl = sc.multi_controller(**extra)
        t0 = time.perf_counter()
        res = ctrl.run(sc.q0, max_steps=steps)
        wall = time.perf_counter() - t0
        m = measure(sc, res)
        summary[name] = {"model": model, "status": res.status, "steps": res.steps, "wall_s": wall,
                         "arms": m, "min_dist_arms_m": res.summary()["min_dist_arms_m"]}
        print(f"[{name}] {res.status} after {res.steps} steps, {wall:.2f} s wall "
              f"({1e3 * wall / res.steps:.2f} ms a step)")
        for arm, v in m.items():
            angle = "" if v["max_tip_angle_error_deg"] is None else \
                f", orientation max {v['max_tip_angle_error_deg']:.3f} deg"
            tip = "no step after 5 s" if v["max_tip_error_mm"] is None else \
                (f"tip error after 5 s max {v['max_tip_error_mm']:.2f} mm, median "
                 f"{v['median_tip_error_mm']:.2f} mm{angle}")
            print(f"  {arm}: shaft at most {v['max_shaft_to_port_mm']:.3f} mm from its port; "
                  + tip)
        if name == "ports":
            sim = ud.Simulation([sc.cart, *sc.obstacles,
                                 *(ud.Frame(P, name=f"port {sc.cart.arms[k].name}")
                                   for k, P in sc.ports.items())],
                                title=f"Laparoscopy ({model} model): "
                                      f"{len(sc.port_arms)} arms through their ports",
                                show_rcm=True)        # each arm's remote centre and shaft
            sim.add_points(np.array([P[:3, 3] for P in sc.ports.values()]), "#ffb000",
                           name="ports")
            sim.record(res)
            sim.save(out / "animation.html")
            figs = {f"{res.runs[k].arm.name}: {n}": f for k in sc.port_arms
                    for n, f in ud.result_figures(res.runs[k]).items()}
            ud.save_figures(figs, out / "plots.html", title="Laparoscopy with port constraints")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out / 'animation.html'}, plots.html and summary.json")


if __name__ == "__main__":
    main()
