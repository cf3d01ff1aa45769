"""The results of the controllers: one step's QP, one step, a whole run (of one arm, of a cart).

:class:`QPProblem` is one step's QP in qpsolvers' form, :class:`StepResult` what one step did,
:class:`RunResult` a whole run's arrays with their summary, repr and (imported lazily, so that
a run needs no plotting) figures. Nothing here imports a controller or the renderer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..pose_errors import pose_error_series, pose_errors
from ..robots.manipulator import Manipulator
from .guarantee import GuaranteeReport

__all__ = ["QPProblem", "StepResult", "RunResult", "MultiStepResult", "MultiRunResult",
           "EscapeRecord", "pose_errors", "pose_error_series"]


@dataclass(frozen=True)
class QPProblem:
    """The QP of one step: minimise 1/2 x^T H x + f^T x s.t. G x <= h, A x = b, lb <= x <= ub.

    H: (n, n); f: (n,); G: (m, n) and h: (m,) or None; A: (p, n) and b: (p,) or None;
    r: the task value (dim,) the objective was built from; lb, ub: (n,) bounds (the joint
    limits, 3.11; infinite entries: no bound) or None.
    """

    H: np.ndarray
    f: np.ndarray
    G: np.ndarray | None
    h: np.ndarray | None
    A: np.ndarray | None
    b: np.ndarray | None
    r: np.ndarray
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    #: the :class:`~.constraints.StepState` it was built at (``QPController.build``: q, frames,
    #: distances; valid until the controller's next step), or None
    state: Any = field(default=None, repr=False, compare=False)

    def objective(self, x: np.ndarray) -> float:
        """1/2 x^T H x + f^T x."""
        return float(0.5 * x @ self.H @ x + self.f @ x)


@dataclass(frozen=True)
class StepResult:
    """One control step.

    Attributes:
        qdot: (n,) commanded joint velocity (zeros when the solve failed).
        r: (dim,) task value; converged: the task test passed at this q.
        found: the solver returned a solution; solver_status: what it reported.
        n_rows: total constraint rows; rows: rows per family name.
        min_dist: smallest distance per pair family (inf when no pair is within its mu).
        build_time, solve_time: seconds spent building the QP (task, distances, rows) and solving.
        check_time: seconds spent measuring the distances at the step's end (which the next
            step's build reuses) and, with collision rows, checking the step against them (the
            guarantee, see ``control.guarantee``) and correcting it.
        guarantee: what that check did (:class:`GuaranteeReport`), None when it is off.
        softened: the QP was infeasible and was solved with slack on the collision rows.
        violations: for a softened step, the collision rows it violates (dicts: family, link,
            primitive, obstacle, obstacle_link, distance (m), excess (m/s)).
        distances: the distance rows of each family (a mapping: name -> DistanceRows).
    """

    qdot: np.ndarray
    r: np.ndarray
    converged: bool
    found: bool
    solver_status: str
    n_rows: int
    rows: dict[str, int]
    min_dist: dict[str, float]
    build_time: float
    solve_time: float
    check_time: float = 0.0
    guarantee: GuaranteeReport | None = None
    softened: bool = False
    violations: tuple = ()
    distances: Any = field(repr=False, default_factory=dict)

    @classmethod
    def of(cls, qdot: np.ndarray, r: np.ndarray, converged: bool, found: bool,
           solver_status: str, n_rows: int, rows: dict, min_dist: dict, build_time: float,
           solve_time: float, check_time: float, guarantee: GuaranteeReport | None,
           softened: bool, violations: tuple, distances: Any) -> "StepResult":
        """A result from every field, in order, unchecked, without the generated
        ``__init__`` (a frozen dataclass's assigns field by field: 2.5 us of a 60 us step;
        this builds the same object in 0.6): the controller's per-step constructor."""
        obj = _new_object(cls)
        _set_attribute(obj, "__dict__", {
            "qdot": qdot, "r": r, "converged": converged, "found": found,
            "solver_status": solver_status, "n_rows": n_rows, "rows": rows,
            "min_dist": min_dist, "build_time": build_time, "solve_time": solve_time,
            "check_time": check_time, "guarantee": guarantee, "softened": softened,
            "violations": violations, "distances": distances})
        return obj


_new_object = object.__new__
_set_attribute = object.__setattr__


@dataclass
class EscapeRecord:
    """One escape from a local minimum (``control.escape``).

    Attributes:
        step, t: the step after which the run stalled (its index) and when the escape
            started, s. why: the stall ("still", "no progress"; "lagging": re-planned
            because the arm fell behind the reference).
        success: a certified path was found; reason: the planner's reason when not.
        plan_time: seconds planning; nodes: the planner's tree nodes; length: the path's
            length in the planner's metric (nan when none); path: (m, n) the path.
        best_clearance: for a blocked target, the best attempt's clearance over d_safe, m.
        end_step: the step the escape handed back to the task (-1: it did not end).
        followed: the arm reached the path's end; reached: the run converged after it.
    """

    step: int
    t: float
    why: str
    success: bool
    reason: str
    plan_time: float
    nodes: int
    length: float
    path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    best_clearance: float | None = None
    end_step: int = -1
    followed: bool = False
    reached: bool = False

    def summary(self) -> dict[str, Any]:
        """Plain numbers (JSON-ready; the path left out)."""
        length = float(self.length) if np.isfinite(self.length) else None
        return {"step": int(self.step), "t_s": float(self.t), "why": self.why,
                "success": bool(self.success), "reason": self.reason,
                "plan_time_s": float(self.plan_time), "nodes": int(self.nodes),
                "path_length": length, "waypoints": int(len(self.path)),
                "best_clearance_m": self.best_clearance, "end_step": int(self.end_step),
                "followed": bool(self.followed), "reached": bool(self.reached)}

    def line(self) -> str:
        """One line of text."""
        head = f"escape at step {self.step} (t {self.t:.3g} s, {self.why}): "
        if not self.success:
            return (head + f"failed, {self.reason}; {self.nodes} nodes, "
                    f"{1e3 * self.plan_time:.1f} ms")
        return (head + f"{len(self.path)} waypoints, length {self.length:.3g}, {self.nodes} "
                f"nodes, {1e3 * self.plan_time:.1f} ms; "
                + ("goal reached" if self.reached else
                   "path followed" if self.followed else "goal not reached"))


class NamedSeries(dict):
    """A dict of named (T,) series whose missing key's KeyError lists the names it has (a
    run's ``task_errors``: ``"<task>:<error>"``, e.g. ``"pose:position_m"``)."""

    def __missing__(self, key: Any) -> Any:
        raise KeyError(f"{key!r}: not a recorded series; this run has {sorted(self)}")


@dataclass
class RunResult:
    """A whole run; arrays over the T steps taken (step k starts at q[k], at time t[k]).

    Attributes:
        status: ``"converged"``, ``"local_minimum"``, ``"max_steps"`` or ``"solver_failed"``
            (see :meth:`QPController.run`); end_reason: why, for the last two.
        t: (T,) s; q: (T, n); qdot: (T, n); q_final: (n,) after the last step.
        r: (T, dim) the tasks' values, stacked in the controller's task order;
        task_errors: ``"<task>:<error>"`` -> (T,) each task's own errors
            (:meth:`~.tasks.Task.errors`: ``"pose:position_m"``, ``"pose:axis_deg"``, ...).
        min_dist_by_family: name -> (T,) smallest signed distance of every pair family
            (walls, chest, self, other arms; inf when nothing is within mu);
            ``min_dist_external``, ``min_dist_chest``, ``min_dist_self``: the thesis's three.
        n_rows: (T,) constraint rows; rows_by_family: name -> (T,).
        build_time, solve_time: (T,) s.
        solver_status: per step, as the solver reported it.
        coupling_error: (T, c) drift of each parallelogram coupling, rad.
        check_time: (T,) s spent measuring each step's end (the next build reuses it) and
            checking the step against those distances;
            step_fraction: (T,) fraction of the solved step kept (< 1: shortened).
        softened: (T,) the step's QP was infeasible and solved with slack on the collision
            rows; violations: (step, dict) for every collision row such a step violated.
        escapes: the escapes from local minima the run made (:class:`EscapeRecord`, in
            order; empty when it never stalled or ran with ``escape=False``).
    """

    status: str
    arm: Manipulator
    dt: float
    d_safe: float
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    r: np.ndarray
    q_final: np.ndarray
    n_rows: np.ndarray
    rows_by_family: dict[str, np.ndarray]
    build_time: np.ndarray
    solve_time: np.ndarray
    solver_status: list[str]
    coupling_error: np.ndarray
    solver: str = ""
    end_reason: str = ""
    min_dist_by_family: dict[str, np.ndarray] = field(default_factory=dict)
    check_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_fraction: np.ndarray = field(default_factory=lambda: np.zeros(0))
    softened: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    violations: list = field(default_factory=list)
    task_errors: dict[str, np.ndarray] = field(default_factory=dict)
    escapes: list = field(default_factory=list)

    def __post_init__(self) -> None:
        if not isinstance(self.task_errors, NamedSeries):
            self.task_errors = NamedSeries(self.task_errors)

    @property
    def steps(self) -> int:
        """Number of steps taken."""
        return int(self.t.shape[0])

    def _family(self, name: str) -> np.ndarray:
        v = self.min_dist_by_family.get(name)
        return np.full(self.steps, np.inf) if v is None else v

    @property
    def min_dist_external(self) -> np.ndarray:
        """(T,) closest signed distance to the static obstacles (family ``"external"``)."""
        return self._family("external")

    @property
    def min_dist_chest(self) -> np.ndarray:
        """(T,) closest signed distance to the chest."""
        return self._family("chest")

    @property
    def min_dist_self(self) -> np.ndarray:
        """(T,) closest signed distance between the arm's own links."""
        return self._family("self")

    def summary(self) -> dict[str, Any]:
        """Plain-number summary (JSON-ready): status, steps, final errors, distances, rows, times."""
        def stats(x: np.ndarray) -> dict[str, float]:
            x = np.asarray(x, dtype=float)
            if x.size == 0:
                return {}
            return {"mean": float(x.mean()), "std": float(x.std()), "median": float(np.median(x)),
                    "min": float(x.min()), "max": float(x.max())}

        final = {k: float(v[-1]) for k, v in self.task_errors.items() if len(v)}
        # the thesis's two numbers, from the first task that has them (a pose task)
        pos, axes = pose_errors(final)
        ang = [] if axes is None else [float(a) for a in axes]
        def mn(x: np.ndarray) -> float | None:
            v = float(np.min(x)) if x.size else float("inf")
            return v if np.isfinite(v) else None
        return {
            "status": self.status,
            "solver": self.solver,
            "steps": self.steps,
            "time_s": float(self.steps * self.dt),
            "end_reason": self.end_reason,
            "final_task_errors": final,
            "final_position_error_m": pos,
            "final_axis_error_deg": ang,
            "min_dist_m": {k: mn(v) for k, v in self.min_dist_by_family.items()},
            "min_dist_external_m": mn(self.min_dist_external),
            "min_dist_chest_m": mn(self.min_dist_chest),
            "min_dist_self_m": mn(self.min_dist_self),
            "max_coupling_error_rad": float(np.abs(self.coupling_error).max()) if self.coupling_error.size else 0.0,
            "rows": {k: v for k, v in stats(self.n_rows).items() if k in ("min", "mean", "max")},
            "build_time_s": stats(self.build_time),
            "solve_time_s": stats(self.solve_time),
            "check_time_s": stats(self.check_time),
            "shortened_steps": int(np.sum(self.step_fraction < 1.0)),
            "softened_steps": int(np.sum(self.softened)),
            "escapes": [e.summary() for e in self.escapes],
        }

    def _repr_html_(self) -> str:
        """A summary table for Jupyter (the figures: ``res.figures()``)."""
        import html
        s = self.summary()
        def fmt(v: Any) -> str:
            if isinstance(v, float):
                return f"{v:.4g}"
            if isinstance(v, list):
                return ", ".join(fmt(x) for x in v)
            if isinstance(v, dict):
                return ", ".join(f"{k} {fmt(x)}" for k, x in v.items())
            return "-" if v is None else str(v)
        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th>"
                       f"<td style='text-align:left'>{html.escape(fmt(v))}</td></tr>"
                       for k, v in s.items())
        return f"<table><caption>RunResult of {html.escape(self.arm.name)}</caption>{rows}</table>"

    def __repr__(self) -> str:
        """A few lines (the dataclass's own repr printed every array: 40 KB); the rich
        table is :meth:`_repr_html_`, the numbers :meth:`summary`."""
        s = self.summary()
        head = f"RunResult({self.arm.name!r}: {s['status']} after {s['steps']} steps"
        head += f", {s['time_s']:.3g} s" + (f", {s['end_reason']}" if s["end_reason"] else "")
        head += f", solver {s['solver']})" if s["solver"] else ")"
        err = s["final_position_error_m"]
        axes = "/".join(f"{a:.3g}" for a in s["final_axis_error_deg"])
        final = ("  final error: -" if err is None else f"  final error: position {err:.3g} m"
                 + (f", axes {axes} deg" if axes else ""))
        fams = self.min_dist_by_family or {"external": self.min_dist_external,
                                           "chest": self.min_dist_chest, "self": self.min_dist_self}
        closest = []
        for name, d in fams.items():
            v = float(np.min(d)) if np.size(d) else float("inf")
            closest.append(f"{name} {v:.4g} m" if np.isfinite(v) else f"{name} none within mu")
        rows, b, sv = s["rows"], s["build_time_s"], s["solve_time_s"]
        lines = [head, final, f"  closest: {', '.join(closest)} (d_safe {self.d_safe:g} m)"]
        if rows:
            lines.append(f"  rows min/mean/max {rows['min']:.0f}/{rows['mean']:.0f}/{rows['max']:.0f}"
                         f"; median per step: build {1e3 * b['median']:.3g} ms, solve "
                         f"{1e3 * sv['median']:.3g} ms")
        if s["shortened_steps"] or s["softened_steps"]:
            lines.append(f"  shortened steps {s['shortened_steps']}, softened steps "
                         f"{s['softened_steps']}")
        lines += [f"  {e.line()}" for e in self.escapes]
        return "\n".join(lines)

    def figures(self, degrees: bool = False, label: str | None = None) -> dict[str, Any]:
        """Plotly figures of the run (task error, distances, joints, rows, timings); see
        :func:`render.result_figures` (``degrees``: revolute joints in degrees; ``label``:
        prefix of the titles)."""
        from ..render import result_figures  # imported lazily: plotting is optional at run time
        return result_figures(self, degrees=degrees, label=label)


@dataclass
class MultiStepResult:
    """One step of several arms: ``qdot`` (per arm, (n_i,)), whether the QP was solved
    (``found``, the solver's ``status``; ``softened`` with ``violations`` per arm when its
    collision rows had to give way), ``alpha`` (fraction of the step kept by the check;
    ``added``: rows the check added), each arm's task value ``r`` and whether every task has
    converged, the rows, the closest distance of every pair of arms (``pair_min[(i, j)]``),
    the times (s), each arm's :class:`~.distance_rows.StepDistances` (``distances``) and
    its rows per family (``rows``, one dict per arm).
    Also readable by key (``res["qdot"]``)."""

    qdot: list
    found: bool
    status: str
    alpha: float
    softened: bool
    violations: list
    r: list
    converged: bool
    n_rows: int
    added: int
    pair_min: dict
    build: float
    solve: float
    check: float
    distances: list
    rows: list = field(default_factory=list)

    def __getitem__(self, key: str) -> Any:
        return getattr(self, key)

    def __repr__(self) -> str:
        close = {f"{i}-{j}": round(v, 4) for (i, j), v in self.pair_min.items()
                 if np.isfinite(v)}
        return (f"MultiStepResult({self.status}, {len(self.qdot)} arms, {self.n_rows} rows, "
                f"alpha {self.alpha:g}{', softened' if self.softened else ''}; closest pairs "
                f"of arms {close}; {1e6 * (self.build + self.solve + self.check):.0f} us)")


@dataclass
class MultiRunResult:
    """A run of several arms: ``status`` and ``end_reason`` for the whole cart (as for one
    arm), ``runs[i]`` a :class:`RunResult` per arm (figures and summaries work on it), the
    closest distance of every pair of arms per step (``min_dist_arms[(i, j)]``, (T,)), and
    the step's rows and times (shared by the arms)."""

    status: str
    end_reason: str
    runs: list[RunResult]
    t: np.ndarray
    min_dist_arms: dict[tuple[int, int], np.ndarray]
    n_rows: np.ndarray
    build_time: np.ndarray
    solve_time: np.ndarray
    check_time: np.ndarray
    step_fraction: np.ndarray
    softened: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def steps(self) -> int:
        """Number of steps taken."""
        return int(self.t.shape[0])

    def summary(self) -> dict[str, Any]:
        """Plain numbers: status, steps, per arm its summary, closest distance per arm pair."""
        def mn(x: np.ndarray) -> float | None:
            v = float(np.min(x)) if x.size else float("inf")
            return v if np.isfinite(v) else None
        return {"status": self.status, "end_reason": self.end_reason, "steps": self.steps,
                "arms": [r.summary() for r in self.runs],
                "min_dist_arms_m": {f"{i}-{j}": mn(v) for (i, j), v in self.min_dist_arms.items()},
                "shortened_steps": int(np.sum(self.step_fraction < 1.0)),
                "softened_steps": int(np.sum(self.softened))}

    def __repr__(self) -> str:
        """A few lines: status and steps, the closest pair of arms, then one line per arm
        (final position error, closest distance per family)."""
        s = self.summary()
        pairs = {k: v for k, v in s["min_dist_arms_m"].items() if v is not None}
        near = min(pairs, key=pairs.get) if pairs else None
        lines = [f"MultiRunResult({s['status']} after {s['steps']} steps"
                 + (f", {s['end_reason']}" if s["end_reason"] else "") + f"; {len(self.runs)} arms)",
                 "  closest pair of arms: " + (f"{near} at {pairs[near]:.4g} m" if near
                                               else "none within mu")]
        for k, (run, a) in enumerate(zip(self.runs, s["arms"])):
            err = a["final_position_error_m"]
            fams = ", ".join(f"{n} {float(np.min(d)):.4g} m" for n, d in run.min_dist_by_family.items()
                             if np.size(d) and np.isfinite(np.min(d)))
            lines.append(f"  runs[{k}] {run.arm.name}: "
                         + ("no task" if err is None else f"final position error {err:.3g} m")
                         + (f"; closest {fams}" if fams else ""))
            lines += [f"    {e.line()}" for e in run.escapes]
        return "\n".join(lines)
