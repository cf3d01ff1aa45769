"""Command line: ``uaibot-davinci thesis --out out/`` runs the thesis experiment both ways.

For each run (``all_rows``: every constraint family; ``no_collision_rows``: joint limits and
coupling only, the thesis's comparison) it writes ``out/<run>/summary.json`` (status, steps,
final errors, minimum distances, rows min/mean/max, build and solve time statistics) and, when
the rendering extras are available, ``animation.html`` and ``plots.html``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Sequence

__all__ = ["main"]


def _prepare_kernels() -> None:
    """Load the compiled kernels, saying so when this machine compiles them the first time."""
    from .compiled import compile_kernels, kernels_cached

    if not kernels_cached():
        print("compiling the per-step kernels (first run on this machine only; cached "
              "afterwards)...", file=sys.stderr, flush=True)
        took = compile_kernels()
        print(f"compiled in {took:.1f} s", file=sys.stderr, flush=True)
    else:
        compile_kernels()


def _thesis(args: argparse.Namespace) -> int:
    from .control import QPController
    from .scenes import thesis

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _prepare_kernels()
    runs = {"all_rows": {}, "no_collision_rows": dict(external=False, chest_rows=False,
                                                      self_collision=False)}
    for name, switches in runs.items():
        scene = thesis()
        ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                            chest=scene.chest, solver=args.solver, **switches)
        print(f"[{name}] solver {ctrl.solver}, dt {args.dt} s, at most {args.max_steps} steps",
              file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        res = ctrl.run(scene.q_start, dt=args.dt, max_steps=args.max_steps, progress=not args.quiet)
        wall = time.perf_counter() - t0
        summary = res.summary()
        summary["wall_clock_s"] = wall
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        written = ["summary.json"]
        if not args.no_html:
            written += _render(scene, res, folder)
        print(f"[{name}] {summary['status']} after {summary['steps']} steps "
              f"({wall:.2f} s); closest wall {summary['min_dist_external_m']} m; "
              f"rows {summary['rows']}; wrote {', '.join(str(folder / w) for w in written)}",
              file=sys.stderr, flush=True)
    return 0


def _render(scene, res, folder: Path) -> list[str]:
    try:
        from .render import Frame, Simulation, result_figures, save_figures
    except ImportError as exc:  # rendering is optional for the command
        print(f"  (no HTML: {exc})", file=sys.stderr)
        return []
    sim = Simulation([scene.davinci, *scene.walls, Frame(scene.target)])
    sim.record(res)
    sim.save(folder / "animation.html")
    save_figures(result_figures(res), folder / "plots.html")
    return ["animation.html", "plots.html"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uaibot-davinci`` command."""
    from . import __version__

    parser = argparse.ArgumentParser(prog="uaibot-davinci", description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("thesis", help="run the thesis experiment with and without collision rows")
    p.add_argument("--out", default="out", help="output folder (default: out/)")
    p.add_argument("--solver", default=None, help="qpsolvers backend (default: fastest installed)")
    p.add_argument("--dt", type=float, default=0.03, help="time step, s (default 0.03)")
    p.add_argument("--max-steps", type=int, default=790, help="step cap (default 790)")
    p.add_argument("--no-html", action="store_true", help="write only summary.json")
    p.add_argument("--quiet", action="store_true", help="no per-step progress lines")
    args = parser.parse_args(argv)
    if args.command == "thesis":
        return _thesis(args)
    return 2  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
