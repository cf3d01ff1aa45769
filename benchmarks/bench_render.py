"""Save time and file size of the HTML animation for the thesis-sized case.

790 frames (23.7 s at dt = 0.03 s), all four arms and the chest drawn, arm 1 moving, five
walls and the target frame, collision primitives only. Target: save < 1 s, file < 5 MB.
With ``--meshes FOLDER`` it also times the page with embedded meshes (full, and quantised +
decimated).

    python benchmarks/bench_render.py [--meshes ../shared/meshes/davinci]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uaibot_davinci as ud  # noqa: E402
from uaibot_davinci.render import Frame, Simulation  # noqa: E402


def scene() -> tuple[list, SimpleNamespace]:
    davinci = ud.create_davinci()
    arm = davinci.arms[1]
    r = ud.roty(-np.pi / 2)
    walls = [ud.Box(ud.trn([-0.3, 0.5, 0.8]) @ r, 0.05, 0.2, 1.4),
             ud.Box(ud.trn([-0.3, 1.1, 0.8]) @ r, 0.05, 0.2, 1.4),
             ud.Box(ud.trn([-0.9, 0.75, 0.8]) @ r, 0.05, 0.6, 0.2),
             ud.Box(ud.trn([-0.2, 0.75, 0.8]) @ r, 0.05, 0.6, 0.5),
             ud.Box(ud.trn([0.5, 0.8, 0.8]) @ r, 0.05, 0.8, 0.2)]
    target = (ud.trn([-0.5, 0.7, 0.7]) @ ud.rotx(np.deg2rad(130)) @ ud.rotz(np.deg2rad(-100))
              @ ud.rotz(np.deg2rad(-12)))
    n_steps = 790
    q = np.tile(arm.q0, (n_steps, 1))
    act = arm.active_joints
    s = np.linspace(0, 1, n_steps)[:, None]
    q[:, act] = arm.q0[act] + s * 0.6 * np.sin(np.arange(act.shape[0]) + 1.0)
    res = SimpleNamespace(arm=arm, t=np.arange(n_steps) * 0.03, q=q)
    return [davinci, *walls, Frame(target, name="target")], res


def bench(label: str, objects: list, res: SimpleNamespace, repeat: int = 5, **kw) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "reach.html"
        t0 = time.perf_counter()
        sim = Simulation(objects, **kw)
        sim.record(res)
        sim.save(path)
        cold = time.perf_counter() - t0
        warm = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            sim = Simulation(objects, **kw)
            sim.record(res)
            sim.save(path)
            warm.append(time.perf_counter() - t0)
        size = path.stat().st_size
    print(f"{label:<34} frames {sim.n_frames:4d}  save first {cold:6.3f} s  "
          f"then median {statistics.median(warm):6.3f} s  size {size / 1e6:6.2f} MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=Path, default=None, help="folder of the da Vinci OBJ files")
    args = ap.parse_args()
    objects, res = scene()
    bench("primitives (target < 1 s, < 5 MB)", objects, res)
    if args.meshes is not None:
        bench("embedded meshes", objects, res, meshes=args.meshes)
        bench("embedded meshes, quantised+5mm", objects, res, meshes=args.meshes,
              mesh_quantize=True, mesh_decimate=0.005)


if __name__ == "__main__":
    main()
