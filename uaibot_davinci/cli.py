"""Command line: ``uaibot-davinci thesis --out out/`` runs the thesis experiment both ways.

(``four-arms`` runs the cart's four-arm scene, ``laparoscopy`` the laparoscopy scene, each
with and without the rows that make the difference, writing the same files.)

For each run (``all_rows``: every constraint family; ``no_collision_rows``: joint limits and
coupling only, the thesis's comparison) it writes ``out/<run>/summary.json`` (status, steps,
final errors, minimum distances, rows min/mean/max, build and solve time statistics) and, when
the rendering extras are available, ``animation.html`` and ``plots.html``.

Progress (kernel compilation, per-step lines) goes to stderr; the one-line result of each run
goes to stdout. Bad arguments end, as with any argparse command, in a usage line and a
one-line error with exit status 2. ``summary.json`` is always strict JSON: numbers rounded to
:data:`SIGNIFICANT_DIGITS` significant digits, and ``null`` where a value does not exist
(nothing within the pruning distance, no steps).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["main", "json_ready", "SIGNIFICANT_DIGITS"]

#: Significant digits kept in ``summary.json`` (timings are not repeatable beyond that).
SIGNIFICANT_DIGITS = 6

_DESCRIPTION = "The da Vinci Si for UAIBot users: runs the thesis experiment of the package."
_THESIS_HELP = "run the thesis experiment with and without collision rows"
_THESIS_DESCRIPTION = (
    "Run the thesis experiment twice: with every constraint family (all_rows), then with "
    "joint limits and coupling only (no_collision_rows). Each run writes OUT/RUN/summary.json "
    "and, unless --no-html, animation.html and plots.html.")


def json_ready(value: Any, digits: int = SIGNIFICANT_DIGITS) -> Any:
    """``value`` with every float rounded to ``digits`` significant digits and NaN / inf as
    ``None``, so that ``json.dumps(..., allow_nan=False)`` always succeeds (dicts, lists and
    tuples are walked; numpy scalars become Python numbers)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v, digits) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:  # numpy scalar
        value = value.item()
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        return float(f"{value:.{digits}g}")
    return value


# --------------------------------------------------------------- argument types
def _time_step(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite time step > 0 s, got {text!r}")
    return v


def _step_count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of steps, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 step, got {text!r}")
    return v


def _solver(text: str) -> str:
    from .control.qp import available_solvers

    names = available_solvers()
    if text not in names:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an installed QP solver; installed: {', '.join(names) or 'none'}")
    return text


def _arm_index(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an arm index, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an arm index >= 0, got {text!r}")
    return v


def _mesh_folder(text: str) -> Path:
    path = Path(text).expanduser()
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"must be an existing folder of OBJ files, got {text!r}")
    return path


def _add_run_options(p: argparse.ArgumentParser, max_steps: int, steps_help: str) -> None:
    """The options every run command takes."""
    p.add_argument("--out", default="out", metavar="OUT",
                   help="output folder, created if needed (default: out)")
    p.add_argument("--solver", type=_solver, default=None,
                   help="QP backend, one of the installed ones (default: the fastest, daqp)")
    p.add_argument("--dt", type=_time_step, default=0.03, help="time step in s, > 0 (default 0.03)")
    p.add_argument("--max-steps", type=_step_count, default=max_steps, help=steps_help)
    p.add_argument("--no-html", action="store_true", help="write only summary.json")
    p.add_argument("--meshes", type=_mesh_folder, default=None, metavar="DIR",
                   help="embed the da Vinci's OBJ meshes from this folder in animation.html "
                   "(e.g. RobotModels/DaVinci of a uaibot_data clone); default: primitives")


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The top-level parser and each command's own (for its usage in error messages)."""
    from . import __version__

    parser = argparse.ArgumentParser(prog="uaibot-davinci", description=_DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("thesis", help=_THESIS_HELP, description=_THESIS_DESCRIPTION)
    _add_run_options(p, 790, "step cap, >= 1 (default 790, the thesis's 23.7 s at dt = 0.03 s)")
    p.add_argument("--quiet", action="store_true", help="no per-step progress lines")
    f = sub.add_parser("four-arms", help="run the four-arm scene with and without arm-to-arm rows",
                       description="Run scenes.four_arms() (three arms sent towards one point, "
                       "the fourth only avoiding) twice: with arm-to-arm rows and without; "
                       "write summary.json, animation.html and plots.html per run.")
    _add_run_options(f, 500, "step cap, >= 1 (default 500)")
    lap = sub.add_parser("laparoscopy", help="run scenes.laparoscopy() with and without port "
                         "constraints", description="Run scenes.laparoscopy() (a patient body, "
                         "a port per arm, targets moving inside the body as a surgeon's hands) "
                         "twice: with a port constraint per arm (ports) and without "
                         "(no_ports); write summary.json (with each shaft's largest distance "
                         "to its port and each tip's tracking error), animation.html and "
                         "plots.html per run.")
    _add_run_options(lap, 500, "step cap, >= 1 (default 500, 15 s at dt = 0.03 s)")
    lap.add_argument("--model", choices=("thesis", "dvrk"), default="thesis",
                     help="the cart's model (default thesis; dvrk when this build has it)")
    lap.add_argument("--arm", type=_arm_index, default=None, metavar="K",
                     help="drive only arm K (the others held at their starts); default: "
                     "every arm together")
    lap.add_argument("--fixed", action="store_true",
                     help="fixed targets at the work sites instead of moving ones")
    return parser, {"thesis": p, "four-arms": f, "laparoscopy": lap}


# -------------------------------------------------------------------- the run
def _report_compiling() -> None:
    """One line on stderr when this process compiled kernels (a first run of an installation:
    a new virtual environment, or another kind of CPU, compiles again)."""
    from .compiled import compile_seconds

    took = compile_seconds()
    if took > 0:
        print(f"compiled the kernels this run needs in {took:.1f} s wall clock (once per "
              "installation: numba caches them)", file=sys.stderr, flush=True)


def _timed(run: Any) -> tuple[Any, float, float]:
    """``run()``'s result, its wall-clock time without the kernels' first compilation, and
    the seconds it spent compiling them (0.0 with the kernels cached), s."""
    from .compiled import compile_seconds

    c0, t0 = compile_seconds(), time.perf_counter()
    res = run()
    compiling = compile_seconds() - c0
    return res, time.perf_counter() - t0 - compiling, compiling


def _check_out(out: Path) -> str | None:
    """None when ``out`` can be created and written to, else the reason."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".uaibot-davinci-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def _metres(v: Any) -> str:
    return "none within mu" if v is None else f"{v:.4f} m"


def _error(v: Any) -> str:
    return "-" if v is None else f"{v:.2e} m"


def _result_line(name: str, s: dict[str, Any], wall: float, written: list[Path]) -> str:
    rows = s.get("rows") or {}
    rows_txt = (f"{rows['min']:.0f}/{rows['mean']:.0f}/{rows['max']:.0f}" if rows else "-")
    return (f"[{name}] {s['status']} after {s['steps']} steps ({_times(wall, s)}); "
            f"final position error {_error(s.get('final_position_error_m'))} (norm); "
            f"closest wall {_metres(s['min_dist_external_m'])}; "
            f"closest self {_metres(s['min_dist_self_m'])}; "
            f"rows min/mean/max {rows_txt}; {_escapes(s.get('escapes') or [])}"
            f"wrote {', '.join(str(w) for w in written)}")


def _times(wall: float, s: dict[str, Any]) -> str:
    """The run's wall-clock time against the time it simulates (steps x dt), and the
    kernels' compilation apart (``s["compile_s"]``: a first run of an installation only)."""
    sim = s.get("time_s")
    comp = s.get("compile_s") or 0.0
    return (f"{wall:.2f} s wall" + (f" for {sim:.2f} s simulated" if sim is not None else "")
            + (f", plus {comp:.1f} s compiling kernels (once)" if comp >= 0.05 else ""))


def _arm_errors(summary: dict[str, Any]) -> str:
    """Each arm's final position error (norm), 'no task' for an arm that only avoids."""
    parts = []
    for k, a in enumerate(summary.get("arms") or []):
        e = a.get("final_position_error_m")
        parts.append(f"arm {k} " + ("no task" if e is None else _error(e)))
    return "final position errors " + ", ".join(parts) + "; " if parts else ""


def _escapes(escapes: list[dict[str, Any]]) -> str:
    """The run's escapes in a few words (nothing when it made none)."""
    if not escapes:
        return ""
    ok = sum(e["success"] for e in escapes)
    ms = sum(e["plan_time_s"] for e in escapes) * 1e3
    reached = any(e["reached"] for e in escapes)
    return (f"escapes {len(escapes)} ({ok} planned, {ms:.0f} ms, goal "
            f"{'reached' if reached else 'not reached'}); ")


def _write(folder: Path, summary: dict[str, Any], html: bool, objects: Any, res: Any,
           figures: Any, title: str = "uaibot_davinci results",
           meshes: Path | None = None, show_rcm: bool = False,
           markers: Sequence[tuple[Any, str, str]] = ()) -> list[Path]:
    """summary.json, and unless ``html`` is off the animation of ``res`` among
    ``objects(render)`` and the page of ``figures(render)`` (callables given the render
    module: rendering is imported only then, and a missing part only skips the pages),
    titled ``title`` (each run its own) with the run's status under it. The animation opens
    paused at step 0, framed on the moving arms and the targets, with the pairs closer than
    d_safe and in penetration highlighted; ``meshes``: a folder of the da Vinci's OBJ files
    to embed (decimated and quantized: the thesis pages grow by about 0.75 MB);
    ``show_rcm``: draw each arm's remote centre and shaft; ``markers``: (points (k, 3),
    colour, name) drawn as static balls."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    written = [folder / "summary.json"]
    if not html:
        return written
    try:
        from . import render
    except ImportError as exc:  # rendering is optional for the command
        print(f"  (no HTML: {exc})", file=sys.stderr)
        return written
    sim = render.Simulation(objects(render), title=title, meshes=meshes,
                            mesh_decimate=None if meshes is None else 0.004, mesh_quantize=True,
                            show_rcm=show_rcm)
    for points, color, name in markers:
        sim.add_points(points, color, name=name)
    sim.record(res)
    return written + [sim.save(folder / "animation.html"),
                      render.save_figures(figures(render), folder / "plots.html", title=title,
                                          description=f"{summary['status']} after "
                                          f"{summary['steps']} steps")]


def _thesis(args: argparse.Namespace) -> int:
    from .control import QPController
    from .scenes import thesis

    out = Path(args.out)
    runs = {"all_rows": {}, "no_collision_rows": dict(external=False, chest_rows=False,
                                                      self_collision=False)}
    titles = {"all_rows": "every constraint family",
              "no_collision_rows": "joint limits and coupling only, no collision rows"}
    for name, switches in runs.items():
        scene = thesis()
        ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                            chest=scene.chest, solver=args.solver, **switches)
        print(f"[{name}] solver {ctrl.solver}, dt {args.dt:g} s, at most {args.max_steps} steps",
              file=sys.stderr, flush=True)
        res, wall, comp = _timed(lambda: ctrl.run(scene.q_start, dt=args.dt,
                                                  max_steps=args.max_steps,
                                                  progress=not args.quiet))
        summary = json_ready({**res.summary(), "wall_clock_s": wall, "compile_s": comp})
        written = _write(out / name, summary, not args.no_html,
                         lambda r: [scene.davinci, *scene.walls,
                                    r.Frame(scene.target, name="target")], res,
                         lambda r: r.result_figures(res, label=name),
                         title=f"uaibot_davinci thesis, {name}: {titles[name]}",
                         meshes=args.meshes)
        print(_result_line(name, summary, wall, written), flush=True)
    _report_compiling()
    return 0


def _four_arms(args: argparse.Namespace) -> int:
    from .control import MultiArmController
    from .scenes import four_arms

    out = Path(args.out)
    for name, rows in (("arm_rows", True), ("no_arm_rows", False)):
        scene = four_arms()
        cart = scene.davinci
        ctrl = MultiArmController(cart.arms, scene.targets, obstacles=scene.obstacles,
                                  chest=scene.chest, arm_rows=rows, solver=args.solver,
                                  arm_pairs_excluded=cart.arm_pairs_excluded)
        print(f"[{name}] four arms, solver {ctrl.solver}, dt {args.dt:g} s, at most "
              f"{args.max_steps} steps", file=sys.stderr, flush=True)
        res, wall, comp = _timed(lambda: ctrl.run(scene.q_start, dt=args.dt,
                                                  max_steps=args.max_steps))
        summary = json_ready({**res.summary(), "wall_clock_s": wall, "compile_s": comp})

        def objects(r: Any) -> list:
            return [cart, *scene.obstacles, *(r.Frame(T, name=f"target {cart.arms[k].name}")
                                              for k, T in enumerate(scene.targets) if T is not None)]

        def figures(r: Any) -> dict[str, Any]:
            return {f"arm {k}: {fig_name}": fig for k, run in enumerate(res.runs)
                    if run.r.shape[1] for fig_name, fig in
                    r.result_figures(run, label=f"{name}, {run.arm.name}").items()}

        written = _write(out / name, summary, not args.no_html, objects, res, figures,
                         title=f"uaibot_davinci four arms, {name}: "
                         + ("with" if rows else "without") + " arm-to-arm rows",
                         meshes=args.meshes)
        pairs = summary["min_dist_arms_m"]
        closest = min((v for v in pairs.values() if v is not None), default=None)
        sim = (summary.get("arms") or [{}])[0].get("time_s")
        print(f"[{name}] {summary['status']} after {summary['steps']} steps "
              f"({_times(wall, {'time_s': sim, 'compile_s': comp})}); {_arm_errors(summary)}"
              f"closest pair of arms {_metres(closest)}; wrote "
              f"{', '.join(str(w) for w in written)}", flush=True)
    _report_compiling()
    return 0


def _port_report(scene: Any, runs: dict) -> dict[str, Any]:
    """Per ported arm (keyed by its index): the largest distance (m) from its port to its
    shaft line over the run's recorded steps, the tip's largest and median distance to its
    (moving) target after the first 5 s, m; for a pose target (an arm with a wrist) also
    the tip orientation's largest and median angle to the target's, rad."""
    out: dict[str, Any] = {}
    for k, run in runs.items():
        arm = scene.cart.arms[k]
        d = max(scene.shaft_distance(k, q) for q in run.q)
        err, ang = [], []
        for q, t in zip(run.q, run.t):
            if t < 5.0:
                continue
            T, G = arm.fkm(q), scene.targets[k](t)
            err.append(float(((T[:3, 3] - _point(G)) ** 2).sum() ** 0.5))
            if getattr(G, "shape", None) == (4, 4):
                c = 0.5 * (float((G[:3, :3] * T[:3, :3]).sum()) - 1.0)    # trace(G^T T)
                ang.append(math.acos(min(1.0, max(-1.0, c))))
        err.sort()
        ang.sort()
        out[str(k)] = {"max_shaft_to_port_m": d, "eps_m": scene.eps,
                       "max_tip_error_after_5s_m": err[-1] if err else None,
                       "median_tip_error_after_5s_m": err[len(err) // 2] if err else None}
        if ang:
            out[str(k)].update(max_tip_angle_error_after_5s_rad=ang[-1],
                               median_tip_angle_error_after_5s_rad=ang[len(ang) // 2])
    return out


def _point(target: Any) -> Any:
    """A target's position: the point itself (3,) or a pose's (4, 4) origin."""
    return target[:3, 3] if getattr(target, "shape", None) == (4, 4) else target


def _laparoscopy(args: argparse.Namespace) -> int:
    from .scene_laparoscopy import laparoscopy

    out = Path(args.out)
    scene = laparoscopy(model=args.model, moving=not args.fixed)
    for name, ported in (("ports", True), ("no_ports", False)):
        extra = {} if ported else {"extra_constraints": []}
        if args.arm is None:
            ctrl = scene.multi_controller(solver=args.solver, **extra)
        else:
            ctrl = scene.controller(args.arm, solver=args.solver, **extra)
        what = "every arm" if args.arm is None else f"arm {args.arm}"
        print(f"[{name}] {args.model} model, {what}, solver {ctrl.solver}, dt {args.dt:g} s, "
              f"at most {args.max_steps} steps", file=sys.stderr, flush=True)
        q0 = scene.q0 if args.arm is None else scene.q0[args.arm]
        res, wall, comp = _timed(lambda: ctrl.run(q0, dt=args.dt, max_steps=args.max_steps))
        runs = ({k: res.runs[k] for k in scene.port_arms} if args.arm is None
                else {args.arm: res})
        summary = json_ready({**res.summary(), "wall_clock_s": wall, "compile_s": comp,
                              "model": args.model,
                              "ports": _port_report(scene, runs)})
        cart = scene.cart

        def objects(r: Any) -> list:
            return [cart, *scene.obstacles,
                    *(r.Frame(P, name=f"port {cart.arms[k].name}") for k, P in scene.ports.items())]

        def figures(r: Any) -> dict[str, Any]:
            return {f"arm {k}: {fig_name}": fig for k, run in runs.items() for fig_name, fig in
                    r.result_figures(run, label=f"{name}, {run.arm.name}").items()}

        written = _write(out / name, summary, not args.no_html, objects,
                         res, figures,
                         title=f"uaibot_davinci laparoscopy, {name}: "
                         + ("with" if ported else "without") + " port constraints",
                         meshes=args.meshes, show_rcm=True,
                         markers=[(np.array([P[:3, 3] for P in scene.ports.values()]),
                                   "#ffb000", "ports")])
        worst = max(v["max_shaft_to_port_m"] for v in summary["ports"].values())
        print(f"[{name}] {summary['status']} after {summary['steps']} steps "
              f"({_times(wall, {'compile_s': comp})}); farthest shaft from its port "
              + (f"{worst * 1e3:.3f} mm " if worst >= 1e-6 else f"{worst:.1e} m ")
              + f"(eps {scene.eps * 1e3:g} mm); wrote {', '.join(str(w) for w in written)}",
              flush=True)
    _report_compiling()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uaibot-davinci`` command; returns the exit status."""
    parser, commands = _parser()
    words = list(sys.argv[1:] if argv is None else argv)
    first = next((i for i, w in enumerate(words) if w in commands), None)
    early = [w for w in words[:first] if w.startswith("--") and w not in ("--help", "--version")]
    if early:   # "uaibot-davinci --out out thesis": the options belong after the command
        parser.error(f"{early[0]} is an option of a command: put it after the command, e.g. "
                     f"uaibot-davinci {words[first] if first is not None else 'thesis'} "
                     f"{' '.join(words[:first])}")
    args, extra = parser.parse_known_args(words)
    sub = commands.get(args.command, parser)
    if extra:  # the command's own usage, not the top level's
        sub.error(f"unrecognized arguments: {' '.join(extra)}")
    problem = _check_out(Path(args.out))
    if problem is not None:
        sub.error(f"argument --out: cannot write to {args.out!r}: {problem}")
    if args.command == "laparoscopy":
        problem = _laparoscopy_problem(args)
        if problem is not None:
            sub.error(problem)
    return {"thesis": _thesis, "four-arms": _four_arms,
            "laparoscopy": _laparoscopy}[args.command](args)


def _laparoscopy_problem(args: argparse.Namespace) -> str | None:
    """None when the laparoscopy command's model and arm can run, else the reason (the
    model missing from this build, an arm without a port)."""
    from .scene_laparoscopy import THESIS_PORT_ARMS, make_cart

    try:
        cart = make_cart(args.model)
    except ValueError as exc:
        return f"argument --model: {exc}"
    ported = THESIS_PORT_ARMS if args.model == "thesis" else tuple(range(len(cart.arms)))
    if args.arm is not None and args.arm not in ported:
        return f"argument --arm: arm {args.arm} has no port; the ported arms are {list(ported)}"
    return None


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
