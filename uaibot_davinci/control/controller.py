"""The QP velocity controller and its simulation loop (thesis 2.2, 3.2, 3.3).

Each step: frames -> task (r, J_r) -> distances of every enabled pair family in one batch ->
rows of every constraint family -> H, f -> qpsolvers -> qdot. The loop integrates with explicit
Euler, q <- q + qdot dt, and ends when the task converges (thesis test: position < 5e-4 m,
axis angles < 5 deg), when it stops making progress (``"local_minimum"``: still, or no
progress over a window), when a solve fails (``"solver_failed"``: that step commands zero
velocity and the history so far is kept) or after ``max_steps``. Every step's result is
checked against the true distances (``control.guarantee``); an infeasible step is solved
with its collision rows softened, and says which rows it violates.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL
from ..robots.distance_rows import (DistanceEngine, PairFamily, SelfPairs, StaticObstacles,
                                    other_arm_families)
from ..robots.manipulator import Manipulator, RigidBody
from ..validation import as_gain
from .constraints import (CollisionRows, Constraint, CouplingRows, JointLimitRows,
                          SetupLockRows, StepState, VelocityLimits, check_collision_families)
from .guarantee import SLACK as GUARANTEE_SLACK
from .guarantee import GuaranteeReport, certify_path, enforce
from .._lazy import LazyModule
from .qp import QPSolution, available_solvers, default_solver, solve_daqp, solve_qp
from .soften import solve_softened_daqp
from .tasks import PoseTask, Task

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.control.kernels")

__all__ = ["QPController", "QPProblem", "StepResult", "RunResult"]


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
        check_time: seconds spent checking the step against the true distances (the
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
        check_time: (T,) s spent checking each step against the true distances;
            step_fraction: (T,) fraction of the solved step kept (< 1: shortened).
        softened: (T,) the step's QP was infeasible and solved with slack on the collision
            rows; violations: (step, dict) for every collision row such a step violated.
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
        return "\n".join(lines)

    def figures(self, degrees: bool = False, label: str | None = None) -> dict[str, Any]:
        """Plotly figures of the run (task error, distances, joints, rows, timings); see
        :func:`render.result_figures` (``degrees``: revolute joints in degrees; ``label``:
        prefix of the titles)."""
        from ..render import result_figures  # imported lazily: plotting is optional at run time
        return result_figures(self, degrees=degrees, label=label)


class QPController:
    """Collision-avoiding QP velocity controller for one arm (every gain defaults to the thesis's).

    Args:
        arm: the arm to drive.
        target: (4, 4) target pose (a :class:`PoseTask`), or pass ``task=``.
        obstacles: static obstacles (walls): primitives, a RigidBody, or None.
        chest: the cart's chest (RigidBody), or None.
        other_arms: arms to avoid (held at ``q_others`` or their q0).
        solver: ``"daqp"`` (the default when installed: called directly) or any qpsolvers
            backend name (see ``qp.default_solver``).
        K: task gain K_r. eta, eta_auto: collision gains (external/chest, self/arm-to-arm).
        d_safe: distance kept, m. mu, mu_auto: AABB pruning distances, m, each larger
            than d_safe (a pair farther than mu gets no row and no check). The same holds
            for the families of ``constraints=[...]``, and a ``CollisionRows`` naming a
            family the controller does not measure is refused.
        xi: joint-limit gain. sigma: coupling gain. damping: the 0.001 I of H.
        external, chest_rows, self_collision, arm_rows, joint_limits, coupling: switch each
            family on or off (all off but limits and coupling is the thesis's comparison run).
        lock_setup: hold the setup joints still (the real robot's mode).
        extra_constraints: more :class:`Constraint` families to stack.
        tol, max_iter: the distances' stopping rule (``collision.options``).
        velocity_limits: True: the arm's joint speed limits (model data,
            ``arm.velocity_limits``) as bounds; False: none; or (n,) speeds.
        guarantee: check every step's result against the true distances and correct it
            (``control.guarantee``): with a clear start every controlled pair stays at
            >= d_safe whatever dt. ``guarantee_passes``: re-solves before the step is
            shortened instead.
        soft_weight: weight of the slack of the collision rows when a step's QP is
            infeasible (the step is then solved with the rows softened, and says which).
        arm_pairs_excluded: the pairs between this arm and the other arms left without
            rows. None (default): the cart's own (``DaVinci.arm_pairs_excluded``, the columns
            of neighbouring arms, which touch by design) for the other arms of this arm's
            cart, none otherwise; or a sequence of (link, primitive or None, other link,
            primitive or None) for every other arm and/or (arm, link, primitive, other arm,
            other link, primitive) with cart indices (``robots.exclusions``); ``()``: none.
    """

    def __init__(self, arm: Manipulator, target: Any = None, obstacles: Any = (),
                 chest: RigidBody | None = None, other_arms: Sequence[Manipulator] = (),
                 q_others: Sequence[Any] | None = None, solver: str | None = None,
                 task: Task | None = None, K: float = 2.0, eta: float = 0.5,
                 eta_auto: float = 0.5, d_safe: float = 0.01, mu: float = 0.5,
                 mu_auto: float = 0.25, xi: float = 1.0, sigma: float = 0.2,
                 damping: float = 1e-3, external: bool = True, chest_rows: bool = True,
                 self_collision: bool = True, arm_rows: bool = True, joint_limits: bool = True,
                 coupling: bool = True, lock_setup: bool = False,
                 extra_constraints: Sequence[Constraint] = (), tol: float = DEFAULT_TOL,
                 max_iter: int = DEFAULT_MAX_ITER, solver_options: dict | None = None,
                 velocity_limits: Any = True, guarantee: bool = True,
                 guarantee_passes: int = 3, soft_weight: float = 1e6,
                 arm_pairs_excluded: Sequence[tuple] | None = None,
                 tasks: Sequence[Task] | None = None,
                 constraints: Sequence[Constraint] | None = None) -> None:
        if not isinstance(arm, Manipulator):
            raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
        if tasks is not None:
            if task is not None or target is not None:
                raise TypeError("give either tasks=[...] or target / task, not both")
            tasks = list(tasks)
            if not tasks:
                raise ValueError("tasks must hold at least one Task")
        else:
            if task is None:
                if target is None:
                    raise ValueError("give a target (4, 4) pose, a task or tasks")
                task = PoseTask(target)
            tasks = [task]
        for i, tk in enumerate(tasks):
            if not isinstance(tk, Task):
                raise TypeError(f"tasks[{i}] must be a Task, got {type(tk).__name__}")
        _distinct([tk.name for tk in tasks], "tasks",
                  "(task.weighted(name=...)); results are kept per name")
        self.arm = arm
        #: the tasks, summed into the objective (``task``: the first)
        self.tasks = tasks
        self.task = tasks[0]
        self._task_dims = np.cumsum([0] + [tk.dim for tk in tasks])
        if solver is not None and not isinstance(solver, str):
            raise TypeError(f"solver must be a backend name (str), got {type(solver).__name__}")
        self.solver = default_solver() if solver is None else solver
        if self.solver != "daqp" or not _daqp_installed():
            names = available_solvers()
            if self.solver not in names:
                raise ValueError(f"solver {self.solver!r} is not installed; available: {names}")
        self.K = as_gain(K, "K")
        eta, eta_auto = as_gain(eta, "eta"), as_gain(eta_auto, "eta_auto")
        self.damping = as_gain(damping, "damping")
        self.d_safe = as_gain(d_safe, "d_safe", allow_zero=True)
        mu = as_gain(mu, "mu", allow_inf=True)
        mu_auto = as_gain(mu_auto, "mu_auto", allow_inf=True)
        self.solver_options = dict(solver_options or {})
        for flag, value in (("external", external), ("chest_rows", chest_rows),
                            ("self_collision", self_collision), ("arm_rows", arm_rows),
                            ("joint_limits", joint_limits), ("coupling", coupling),
                            ("lock_setup", lock_setup), ("guarantee", guarantee)):
            if not isinstance(value, (bool, np.bool_)):     # "no" would switch it on
                raise TypeError(f"{flag} must be True or False, got {value!r}")
        # the distance engine measures every family even when its rows are off, so that a run
        # without collision rows still reports how close it came (the thesis's comparison)
        fams: list[PairFamily] = []
        ext = StaticObstacles(obstacles, mu, name="external")
        if len(ext.primitives):
            fams.append(ext)
        chest_fam = None
        if chest is not None:
            if not isinstance(chest, RigidBody):
                raise TypeError(f"chest must be a RigidBody (e.g. davinci.chest), got "
                                f"{type(chest).__name__}")
            chest_fam = StaticObstacles(chest, mu, exclude=arm.chest_excluded, name="chest")
            fams.append(chest_fam)
        self_fam = SelfPairs(mu_auto)
        fams.append(self_fam)
        arm_fams = other_arm_families(arm, list(other_arms), mu_auto, arm_pairs_excluded)
        fams += arm_fams
        if constraints is not None:
            # the composed form: these rows and no others; the keyword families are still
            # measured (reported in results) unless a constraint's family takes their name
            constraints = list(constraints)
            for i, c in enumerate(constraints):
                if not isinstance(c, Constraint):
                    raise TypeError(f"constraints[{i}] must be a Constraint, got "
                                    f"{type(c).__name__}")
            own = []
            for c in constraints:
                if isinstance(c, CollisionRows) and isinstance(c.family, PairFamily) \
                        and all(c.family is not f for f in own):
                    own.append(c.family)
            taken = {f.name for f in own}
            fams = [f for f in fams if f.name not in taken] + own
        self.distances = DistanceEngine(arm, fams, tol, max_iter)
        rows: list[Constraint] = []
        if constraints is not None:
            rows = constraints
            external = chest_rows = self_collision = arm_rows = joint_limits = False
            coupling = lock_setup = False
            velocity_limits = False
        if external and len(ext.primitives):
            rows.append(CollisionRows(ext, eta, d_safe))
        if chest_rows and chest_fam is not None:
            rows.append(CollisionRows(chest_fam, eta, d_safe))
        if self_collision:
            rows.append(CollisionRows(self_fam, eta_auto, d_safe))
        if arm_rows:
            rows += [CollisionRows(f, eta_auto, d_safe) for f in arm_fams]
        if joint_limits:
            rows.append(JointLimitRows(xi))
        if velocity_limits is not False and velocity_limits is not None:
            rows.append(VelocityLimits(None if velocity_limits is True else velocity_limits))
            rows[-1].speeds(arm)                       # checks the shape now
        if coupling:
            rows.append(CouplingRows(sigma))
        if lock_setup:
            rows.append(SetupLockRows())
        for i, c in enumerate(extra_constraints):
            if not isinstance(c, Constraint):
                raise TypeError(f"extra_constraints[{i}] must be a Constraint, got "
                                f"{type(c).__name__}")
        rows.extend(extra_constraints)
        _distinct([c.name for c in rows], "constraint families", "(rows are counted per name)")
        # a family name that matches none, or a mu not above d_safe, would leave pairs
        # without rows and without checks, silently: refused (errors name mu / mu_auto)
        mu_names = {id(f): "mu_auto" for f in [self_fam] + arm_fams}
        mu_names.update({id(f): "mu" for f in (ext, chest_fam) if f is not None})
        check_collision_families(rows, self.distances.families, mu_names)
        self.constraints = rows
        self._collision_on = any(isinstance(c, CollisionRows) for c in rows)
        self._collision = [c for c in rows if isinstance(c, CollisionRows)]
        self.guarantee = bool(guarantee)
        if isinstance(guarantee_passes, bool) or not isinstance(guarantee_passes, (int, np.integer)) \
                or guarantee_passes < 0:
            raise ValueError(f"guarantee_passes must be an integer >= 0, got {guarantee_passes!r}")
        self.guarantee_passes = int(guarantee_passes)
        self.soft_weight = as_gain(soft_weight, "soft_weight")
        self.q_others = q_others
        self.q_ref: np.ndarray | None = None
        # a multi-arm QP moves the other arms too: their blocks of the arm-to-arm rows are
        # then written as well (see MultiArmController)
        self._dt: float | None = None              # the step being built (StepState.dt)
        self._allocate()

    def __repr__(self) -> str:
        """A few lines: arm, task, solver and gains, then each row family with its gains
        (and the families only measured, without rows)."""
        fams = {f.name: f for f in self.distances.families}
        lines = [f"QPController({self.arm.name!r}, task {type(self.task).__name__}, solver "
                 f"{self.solver!r}, K {self.K:g}, damping {self.damping:g}, guarantee "
                 f"{'on' if self.guarantee else 'off'})"]
        for c in self.constraints:
            gains = [f"{k} {getattr(c, k):g}" for k in ("eta", "xi", "sigma")
                     if isinstance(getattr(c, k, None), (int, float))]
            if isinstance(c, CollisionRows):
                gains.append(f"d_safe {c.d_safe:g} m")
                fam = fams.get(c.name)
                if fam is not None:
                    gains.append(f"mu {fam.mu:g} m")
            lines.append(f"  {c.name}" + (f": {', '.join(gains)}" if gains else ""))
        rowless = [n for n in fams if n not in {c.name for c in self._collision}]
        if rowless:
            lines.append(f"  measured, no rows: {', '.join(rowless)}")
        return "\n".join(lines)

    def reset(self, q_ref: Any) -> None:
        """Start afresh: the couplings' offsets are measured at ``q_ref`` (n,); the other
        arms are placed at ``q_others``."""
        q_ref = self.arm.check_q(q_ref, "q_ref")
        if q_ref.ndim != 1:
            raise ValueError(f"q_ref must have shape ({self.arm.n},), got shape {q_ref.shape}")
        self.q_ref = q_ref.copy()
        self.distances.reset_warm_start()
        self._ahead = None
        self.distances.place_others(self.q_others)

    def _check_one(self, q: Any, name: str = "q") -> np.ndarray:
        q = self.arm.check_q(q, name)
        if q.shape == (1, self.arm.n):              # a row vector, as UAIBot users pass
            q = q.reshape(self.arm.n)
        if q.ndim != 1:
            raise ValueError(f"{name} must have shape ({self.arm.n},), got shape {q.shape}")
        return q

    def step(self, q: Any, dt: float = 0.03, t: float = 0.0) -> StepResult:
        """One control step at configuration q (n,), for a step of ``dt`` s (what the
        guarantee checks the result over) at time ``t`` s (where a moving target is). The
        first call fixes the coupling offsets."""
        q = self._check_one(q)
        dt = as_gain(dt, "dt")
        t = as_gain(t, "t", allow_zero=True)
        if self.q_ref is None:
            self.reset(q)
        self._tasks_at(t, dt)
        return self._step(q, dt, t)

    # ------------------------------------------------------------------ the tasks
    def _tasks_at(self, t: float, dt: float) -> None:
        for task in self.tasks:
            task.at(t, dt)

    def _split_r(self, r: np.ndarray) -> list[np.ndarray]:
        """The stacked task value r (sum of dims,) per task."""
        d = self._task_dims
        return [r[d[i]:d[i + 1]] for i in range(len(self.tasks))]

    def _converged(self, r: np.ndarray) -> bool:
        """Every task's own test passes at r (stacked)."""
        return all(tk.converged(ri) for tk, ri in zip(self.tasks, self._split_r(r)))

    def _target_done(self) -> bool:
        return all(tk.target_done() for tk in self.tasks)

    def task_errors(self, r: np.ndarray) -> dict[str, float]:
        """Each task's errors (:meth:`Task.errors`) at the stacked value r, keyed
        ``"<task name>:<error>"`` (e.g. ``"pose:position_m"``)."""
        out: dict[str, float] = {}
        for tk, ri in zip(self.tasks, self._split_r(r)):
            for k, v in tk.errors(ri).items():
                out[f"{tk.name}:{k}"] = v
        return out

    def _record_errors(self, rs: list[np.ndarray]) -> dict[str, np.ndarray]:
        """(T,) per task error over a run's task values (keyed as :meth:`task_errors`)."""
        d = self._task_dims
        R = np.array(rs, dtype=float).reshape(len(rs), int(d[-1]))
        out: dict[str, np.ndarray] = {}
        for i, tk in enumerate(self.tasks):
            for k, v in tk.error_series(R[:, d[i]:d[i + 1]]).items():
                out[f"{tk.name}:{k}"] = v
        return out

    def build(self, q: Any, dt: float | None = None) -> "QPProblem":
        """The QP of one step at q (n,), without solving it (to inspect or to solve elsewhere);
        ``dt``: the step's length the families may read (``StepState.dt``; None: not given).

        ``G``, ``h`` end with the rows of the bound families (joint limits, velocity limits:
        their own :meth:`Constraint.rows`), ``A``, ``b`` with the setup lock's; ``lb``,
        ``ub`` are what the solver gets for them: their intersection, clipped to the speed
        limits, 0 on locked joints."""
        q = self._check_one(q)
        self._dt = None if dt is None else as_gain(dt, "dt")
        if self.q_ref is None:
            self.reset(q)
        m, r, _, dist = self._assemble(q)
        qp = self._problem(m, r)
        state = StepState(self.arm, q, self.arm.frames(q), self.q_ref, dist, self._dt)
        Gs = [] if qp.G is None else [qp.G]
        hs = [] if qp.h is None else [qp.h]
        As = [] if qp.A is None else [qp.A]
        bs = [] if qp.b is None else [qp.b]
        for c in (self._limits, self._speeds, self._lock):
            if c is not None:
                rw = c.rows(state)
                (As if rw.equality else Gs).append(rw.G)
                (bs if rw.equality else hs).append(rw.h)
        G = np.vstack(Gs) if Gs else None
        h = np.concatenate(hs) if hs else None
        A = np.vstack(As) if As else None
        b = np.concatenate(bs) if bs else None
        return QPProblem(qp.H, qp.f, G, h, A, b, qp.r, qp.lb, qp.ub)

    def _allocate(self) -> None:
        """The solver's arrays, once (see ``control.kernels`` for the layout), and which
        families the compiled path writes: collision rows (by the distance kernel), joint
        limits (bounds), coupling and setup lock (equalities). Any other family (a user's,
        or a subclass that redefines ``rows``) is stacked from its :meth:`Constraint.rows`."""
        arm = self.arm
        n = arm.n
        self._limits = None
        self._speeds = None
        self._coupling = None
        self._lock = None
        self._python: list[Constraint] = []
        n_eq = 0
        for c in self.constraints:
            if type(c) is CollisionRows and isinstance(c.family, PairFamily):
                self.distances.set_row_gains(c.family, c.eta, c.d_safe, c.recovery)
            elif type(c) is JointLimitRows:
                self._limits = c
            elif type(c) is VelocityLimits:
                self._speeds = c
            elif type(c) is CouplingRows:
                self._coupling = c
                n_eq += len(arm.couplings)
            elif type(c) is SetupLockRows:
                self._lock = c                  # a simple bound lb = ub = 0 per setup joint
            else:
                self._python.append(c)
        cp = arm.couplings
        self._coup_arrays = (np.array([c.follower for c in cp], dtype=np.int64),
                             np.array([c.leader for c in cp], dtype=np.int64),
                             np.array([c.ratio for c in cp], dtype=np.float64))
        self._lock_joints = np.ascontiguousarray(arm.setup_joints, dtype=np.int64)
        # the fixed rows' kernel (control.kernels.fixed_rows): which families, their gains
        self._fixed_families = (self._limits, self._speeds, self._lock, self._coupling)
        self._fixed_flags = np.array([c is not None for c in self._fixed_families],
                                     dtype=np.bool_)
        self._fixed_counts = np.zeros(4, dtype=np.int64)
        self._no_speeds = np.zeros(n)
        self._revolute = arm.kernel_arrays.revolute
        self._J6 = np.empty((6, n))
        self._Jr6 = np.empty((6, n))
        self._n_eq = n_eq
        # a second set for the guarantee's check at the next configuration (its own arrays:
        # a re-solve after the check still needs this step's rows): when the step is taken
        # as checked, the next step starts from those distances and rows (a swap)
        self._resize(n_eq + self.distances.n_candidates)
        self._spare = self._buffers()
        self._resize(n_eq + self.distances.n_candidates)
        self._ahead: tuple | None = None    # (q_next, StepDistances, rows written, frames)
        self._ahead_version = -1            # the engine's pose_version when it was measured
        self._H = np.empty((n, n))
        self._f = np.empty(n)

    def _buffers(self) -> tuple:
        """The current solver arrays, as one tuple (see :meth:`_swap`)."""
        return self._C, self._bu, self._bl, self._sense, self._qp_views

    def _swap(self) -> None:
        """Exchange the current solver arrays with the spare set."""
        current = self._buffers()
        self._C, self._bu, self._bl, self._sense, self._qp_views = self._spare
        self._spare = current

    def _resize(self, m: int) -> None:
        """Solver arrays for up to m rows."""
        n = self.arm.n
        m = max(m, 1)
        self._C = np.zeros((m, n))
        self._bu = np.zeros(n + m)
        self._bl = np.zeros(n + m)
        self._sense = np.zeros(n + m, dtype=np.int32)
        e = self._n_eq
        self._qp_views = (self._C[e:], self._bu[e:], self._bl[e:], self._sense[e:])

    def _assemble(self, q: np.ndarray, F: np.ndarray | None = None, measured: Any = None
                  ) -> tuple[int, np.ndarray, dict[str, int], Any]:
        """Write this step's QP into the solver's arrays; returns the number of rows m, the
        task value r, the rows per family and the step's distances. ``F``: the frames at q
        when the caller has them; ``measured``: the step's distances when the caller measured
        them and wrote their collision rows elsewhere (a cart's step: ``robots.cart_rows``),
        F then required."""
        arm = self.arm
        ahead, self._ahead = self._ahead, None
        if measured is not None or (ahead is not None and (
                not kernels.same_vector(ahead[0], q)
                or self._ahead_version != self.distances.pose_version)):
            ahead = None                   # another configuration, or an obstacle moved
        # the guarantee measured this configuration last step: its frames, and (below) its
        # distances and rows, are this step's
        if ahead is not None:
            F = ahead[3]
        elif F is None:
            F = arm.frames(q)
        self._frames = F                     # (n+1, 4, 4) at q: the step's kinematics, once
        task = self.task
        if len(self.tasks) == 1 and type(task) is PoseTask and not task.moving:
            # the thesis's case, in one compiled call
            r = np.empty(6)
            kernels.pose_objective(F, self._revolute, arm.htm_n_eef, task.target,
                                   self.K if task.gain is None else task.gain, task.weight,
                                   self.damping, task._T, self._J6, r, self._Jr6, self._H,
                                   self._f)
        else:
            rs = []
            for i, task in enumerate(self.tasks):      # sum_i w_i ||J_i qdot + K_i r_i||^2
                r, Jr = task.evaluate(arm, F)
                K = self.K if task.gain is None else task.gain
                # a moving target: ||J qdot + K r + r_t||^2, to follow it rather than lag it
                r_obj = r + task.feedforward() / K if task.moving else r
                kernels.objective(Jr, r_obj, K, task.weight, self.damping, self._H, self._f,
                                  i > 0)
                rs.append(r)
            r = rs[0] if len(rs) == 1 else np.concatenate(rs)
        counts: dict[str, int] = {}
        ranges: dict[str, tuple[int, int]] = {}
        dist, written = None, 0
        if ahead is not None:
            # it wrote into the spare arrays: take them (their collision rows are this
            # step's) and write the rest there
            self._swap()
            dist, written = ahead[1], ahead[2]
        bl, bu, C, sense = self._bl, self._bu, self._C, self._sense
        lim = arm.joint_limits
        if not (lim.dtype == np.float64 and lim.flags.c_contiguous):
            lim = np.ascontiguousarray(lim, dtype=np.float64)
        v = self._speeds.speeds(arm) if self._speeds is not None else self._no_speeds
        fo, le, ra = self._coup_arrays
        fixed = self._fixed_counts
        xi = self._limits.xi if self._limits is not None else 0.0
        sigma = self._coupling.sigma if self._coupling is not None else 0.0
        row = kernels.fixed_rows(q, self.q_ref, lim, xi, v, self._lock_joints, fo, le, ra,
                                 sigma, self._fixed_flags, bl, bu, C, sense, fixed)
        self._fixed_counts_into(counts, fixed)
        if self._coupling is not None:
            ranges[self._coupling.name] = (0, row)
        if measured is not None:
            dist = measured
        elif dist is None:
            dist = self.distances.compute_frames(F, self._qp_views)
            written = self.distances.n_rows_written
        self._rows_written = written
        if written and self._dt is not None and self.distances.has_moving:
            # rows against a moving obstacle: d' = n . (J qdot - v_obstacle)
            speeds = self.distances.obstacle_speeds(dist, self._dt)
            on = self.distances.has_rows(dist.candidates()[0])
            self._bu[self.arm.n + row:self.arm.n + row + written] -= speeds[on]
        ranges["collision rows"] = (row, row + written)
        row += written
        self._collision_counts_into(counts, dist)
        if self._python:
            row = self._stack_python(F, q, dist, row, counts, ranges)
        self._ranges = ranges
        return row, r, counts, dist

    def _fixed_counts_into(self, counts: dict[str, int], fixed: Any) -> None:
        """The rows the fixed families stand for (``fixed`` (4,): limits, speeds, lock,
        coupling, as ``kernels.fixed_rows`` counts them) into ``counts`` by name."""
        for c, k in zip(self._fixed_families, fixed.tolist()):
            if c is not None:
                counts[c.name] = k

    def _collision_counts_into(self, counts: dict[str, int], dist: Any) -> None:
        """The rows of each collision family at the step's distances into ``counts``."""
        for c in self._collision:
            counts[c.name] = dist.counts.get(c.name, 0)

    def _stack_python(self, F: np.ndarray, q: np.ndarray, dist: Any, row: int,
                      counts: dict[str, int], ranges: dict[str, tuple[int, int]]) -> int:
        """Rows of the families without a compiled path, after the others."""
        n = self.arm.n
        state = StepState(self.arm, q, F, self.q_ref, dist, self._dt)
        for c in self._python:
            rw = c.rows(state)
            k = len(rw)
            counts[c.name] = k
            if not k:
                continue
            if rw.G.shape != (k, n):
                raise ValueError(f"constraint {c.name!r}: G must have shape ({k}, {n}), got "
                                 f"{rw.G.shape}")
            ranges[c.name] = (row, row + k)
            row = self._append_rows(row, rw.G, rw.h, rw.equality)
        return row

    def _problem(self, m: int, r: np.ndarray) -> QPProblem:
        """The step's QP in qpsolvers' form (copies of the solver arrays)."""
        n = self.arm.n
        eq = self._sense[n:n + m] == kernels.EQUALITY
        ineq = ~eq
        C, bu = self._C[:m], self._bu[n:n + m]
        G = C[ineq].copy() if ineq.any() else None
        h = bu[ineq].copy() if ineq.any() else None
        A = C[eq].copy() if eq.any() else None
        b = bu[eq].copy() if eq.any() else None
        lb = np.where(self._bl[:n] <= -kernels.INF, -np.inf, self._bl[:n])
        ub = np.where(self._bu[:n] >= kernels.INF, np.inf, self._bu[:n])
        bounded = bool(np.isfinite(lb).any() or np.isfinite(ub).any())
        return QPProblem(self._H.copy(), self._f.copy(), G, h, A, b, r,
                         lb if bounded else None, ub if bounded else None)

    def _solve(self, m: int, r: np.ndarray) -> QPSolution:
        """Solve the QP held in the solver arrays (m rows)."""
        if self.solver == "daqp":
            n = self.arm.n
            return solve_daqp(self._H, self._f, self._C[:m], self._bu[:n + m], self._bl[:n + m],
                              self._sense[:n + m], self.solver_options)
        qp = self._problem(m, r)
        return solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, self.solver, qp.lb, qp.ub,
                        **self.solver_options)

    def _append_rows(self, m: int, G: np.ndarray, h: np.ndarray, equality: bool = False) -> int:
        """Add rows G qdot <= h (or = h) after row m, growing the solver arrays if needed
        (what is written is kept); returns the new row count."""
        n = self.arm.n
        k = len(h)
        if m + k > self._C.shape[0]:
            old = (self._C[:m].copy(), self._bu[:n + m].copy(), self._bl[:n + m].copy(),
                   self._sense[:n + m].copy())
            self._resize(2 * (m + k))
            self._C[:m], self._bu[:n + m], self._bl[:n + m], self._sense[:n + m] = old
        self._C[m:m + k] = G
        self._bu[n + m:n + m + k] = h
        self._bl[n + m:n + m + k] = h if equality else -kernels.INF
        self._sense[n + m:n + m + k] = kernels.EQUALITY if equality else 0
        return m + k

    def _softened(self, m: int, r: np.ndarray, dist: Any) -> tuple[QPSolution, tuple]:
        """The infeasible step's QP with a slack s_i >= 0 on collision rows (G_c qdot - s <=
        h_c, objective + soft_weight |s|^2 / 2): each row gives way only as much as the
        conflict needs, and every other row stays hard. First only the rows that demand
        motion (h < 0: violated pairs, recovering) get a slack, the others being met by
        standing still; if that is still infeasible, every collision row does. Returns the
        solution and the collision rows it violates."""
        n = self.arm.n
        n_c = self._rows_written
        c0 = self._n_eq
        demanding = self._bu[n + c0:n + c0 + n_c] < 0.0
        sol, bad = self._softened_on(m, r, c0 + np.flatnonzero(demanding), dist)
        if not sol.found and not demanding.all():
            sol, bad = self._softened_on(m, r, c0 + np.arange(n_c), dist)
        return sol, bad

    def _softened_on(self, m: int, r: np.ndarray, soft: np.ndarray, dist: Any
                     ) -> tuple[QPSolution, tuple]:
        """:meth:`_softened` with slack on rows ``soft`` (indices among the m rows)."""
        n = self.arm.n
        n_c = self._rows_written
        c0 = self._n_eq
        coll = np.zeros(m, dtype=bool)
        coll[soft] = True
        qp = self._problem(m, r)
        eq = self._sense[n:n + m] == kernels.EQUALITY
        ineq_coll = np.flatnonzero(coll[~eq])       # rows of qp.G that are collision rows
        sol = solve_softened(qp, ineq_coll, self.soft_weight, self.solver, self.solver_options)
        if not sol.found:
            return sol, ()
        excess = self._C[c0:c0 + n_c] @ sol.x - self._bu[n + c0:n + c0 + n_c]
        bad = np.flatnonzero(excess > VIOLATION_TOL)
        return sol, self._describe(dist, bad, excess)

    def _conflicts(self, m: int, r: np.ndarray) -> list[str]:
        """The families whose rows make an infeasible step's QP infeasible: those without
        which it can be solved ("bounds" for the joint and speed limits together)."""
        n = self.arm.n
        qp = self._problem(m, r)
        eq = self._sense[n:n + m] == kernels.EQUALITY
        blame = []
        for name, (a, b) in self._ranges.items():
            keep = np.ones(m, dtype=bool)
            keep[a:b] = False
            G = qp.G[keep[~eq]] if qp.G is not None else None
            h = qp.h[keep[~eq]] if qp.h is not None else None
            A = qp.A[keep[eq]] if qp.A is not None else None
            bb = qp.b[keep[eq]] if qp.b is not None else None
            if solve_qp(qp.H, qp.f, G, h, A, bb, self.solver, qp.lb, qp.ub).found:
                blame.append(name)
        if qp.lb is not None and solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, self.solver).found:
            blame.append("bounds")
        return blame

    def _describe(self, dist: Any, rows: np.ndarray, excess: np.ndarray) -> tuple:
        """The pairs behind collision rows ``rows`` (indices among the rows written)."""
        eng = self.distances
        cand, d = dist.candidates()
        on = eng.has_rows(cand)
        cand, d = cand[on], d[on]
        out = []
        for j in rows.tolist():
            out.append({**eng.describe(int(cand[j])), "distance": float(d[j]),
                        "excess": float(excess[j])})
        return tuple(out)

    def _step(self, q: np.ndarray, dt: float, t: float = 0.0) -> StepResult:
        self._dt = dt
        t0 = time.perf_counter()
        moving = self.distances.has_moving
        if moving:
            self.distances.set_motion(t, dt)        # at their poses at t, moving to t + dt
        m, r, counts, dist = self._assemble(q)
        t1 = time.perf_counter()
        sol = self._solve(m, r)
        softened, violations = False, ()
        if not sol.found and not sol.status.startswith("error") and self._collision_on:
            sol, violations = self._softened(m, r, dist)
            softened = sol.found
        if not sol.found and not sol.status.startswith("error"):
            blame = self._conflicts(m, r)
            if blame:
                sol = QPSolution(sol.x, False, f"{sol.status}; conflicting rows: "
                                               f"{', '.join(blame)}")
        t2 = time.perf_counter()
        report = None
        x = sol.x
        if self.guarantee and self._collision_on and sol.found:
            rows = [m]

            def add_rows(G: np.ndarray, h: np.ndarray) -> QPSolution:
                rows[0] = self._append_rows(rows[0], G, h)
                return self._solve(rows[0], r)

            # (a softened step is only shortened: its QP has no solution to add rows to)
            if moving:
                self.distances.place_moving(1.0)   # the step's end: where they will be
            x, report, self._ahead = enforce(self.distances, q, dt, x, dist,
                                             add_rows, 0 if softened else self.guarantee_passes,
                                             self._spare[4])
            # the whole straight path of the step, not only its end
            ahead = self._ahead
            frac, meas = certify_path(self.distances, q, dt, x, (dist, self._frames),
                                      (ahead[1], ahead[3]), dist.d_cand, self._spare[4])
            if moving and frac < 1.0:
                # among moving obstacles a shorter step is no safer (they keep coming while
                # the arm stays nearer): the step the check certified at its end is kept,
                # and the report says its path was not certified whole (the pieces'
                # measurements overwrote the check's arrays: measured again)
                q_next = q + x * dt
                end, F = self.distances.compute_q(q_next, self._spare[4],
                                                  (dist.d_cand, GUARANTEE_SLACK))
                self._ahead = (q_next, end, self.distances.n_rows_written, F)
                report = replace(report, path=False)
            elif frac < 1.0 or meas is not None:
                x = frac * x
                self._ahead = meas
                report = replace(report, alpha=report.alpha * frac)
            self._ahead_version = self.distances.pose_version
        t3 = time.perf_counter()
        return StepResult(
            qdot=x, r=r, converged=self._converged(r), found=sol.found,
            solver_status=sol.status, n_rows=sum(counts.values()), rows=counts,
            min_dist=dist.min_dist, build_time=t1 - t0, solve_time=t2 - t1,
            check_time=t3 - t2, guarantee=report, softened=softened, violations=violations,
            distances=dist)

    def run(self, q0: Any, dt: float = 0.03, max_steps: int = 790, stall_speed: float = 1e-4,
            stall_steps: int = 20, progress_window: float = 2.0, progress_tol: float = 1e-3,
            progress: bool | Callable[[int, StepResult], None] = False) -> RunResult:
        """Simulate from q0 (n,) with explicit Euler, q <- q + qdot dt, until the run ends.

        Statuses (``RunResult.status``, with ``end_reason`` saying why):

        - ``"converged"``: the task's test passed (thesis: position < 0.5 mm, axes < 5 deg);
        - ``"local_minimum"``: the task stopped making progress before that. Either the arm
          is still (||qdot|| < ``stall_speed`` for ``stall_steps`` steps: end_reason
          ``"still"``), or the best task error ||r|| reached so far improved by less than
          ``progress_tol`` (relative) over the last ``progress_window`` seconds while it
          moves (oscillating in place, creeping along a wall: ``"no progress"``);
        - ``"solver_failed"``: the backend returned nothing, even for the softened problem
          (that step commands zero velocity; the history so far is kept);
        - ``"max_steps"``: none of these within ``max_steps`` (thesis round(23.7 / dt) = 790).

        Args:
            dt: time step, s (thesis 0.03).
            progress: True prints a progress line to stderr; a callable gets (step, result).
        """
        q = self._check_one(q0, "q0").astype(np.float64).copy()
        dt = as_gain(dt, "dt")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) \
                or max_steps < 0:
            raise ValueError(f"max_steps must be an integer >= 0, got {max_steps!r}")
        stall_speed = as_gain(stall_speed, "stall_speed", allow_zero=True)
        if isinstance(stall_steps, bool) or not isinstance(stall_steps, (int, np.integer)) \
                or stall_steps < 1:
            raise ValueError(f"stall_steps must be an integer >= 1, got {stall_steps!r}")
        progress_window = as_gain(progress_window, "progress_window")
        progress_tol = as_gain(progress_tol, "progress_tol")
        window = max(int(stall_steps), int(round(progress_window / dt)))
        self.reset(q)
        rec: dict[str, list] = {k: [] for k in ("q", "qdot", "r", "rows", "build", "solve",
                                                 "check", "status", "alpha", "softened")}
        fam_names = self.distances.family_names
        by_dist: dict[str, list[float]] = {k: [] for k in fam_names}
        by_family: dict[str, list[int]] = {c.name: [] for c in self.constraints}
        violations: list[tuple[int, dict]] = []
        status, reason, slow = "max_steps", "", 0
        best: list[float] = []                        # best ||r|| so far, per step
        for k in range(int(max_steps)):
            self._tasks_at(k * dt, dt)
            res = self._step(q, dt, k * dt)
            rec["q"].append(q.copy())
            rec["qdot"].append(res.qdot)
            rec["r"].append(res.r)
            for name in fam_names:
                by_dist[name].append(res.min_dist.get(name, np.inf))
            rec["rows"].append(res.n_rows)
            rec["build"].append(res.build_time)
            rec["solve"].append(res.solve_time)
            rec["check"].append(res.check_time)
            rec["status"].append(res.solver_status)
            rec["alpha"].append(res.guarantee.alpha if res.guarantee is not None else 1.0)
            rec["softened"].append(res.softened)
            violations += [(k, v) for v in res.violations]
            for name in by_family:
                by_family[name].append(res.rows.get(name, 0))
            if progress:
                if callable(progress):
                    progress(k, res)
                elif k % 50 == 0:
                    errs = ", ".join(f"{name} {v:.4g}" for name, v in
                                     list(self.task_errors(res.r).items())[:2])
                    close = min(res.min_dist.values(), default=np.inf)
                    print(f"  step {k:4d}  {errs}  rows {res.n_rows:3d}  closest "
                          f"{close:.4f} m", file=sys.stderr, flush=True)
            # while an obstacle moves the run goes on: converged or stuck may not last
            holding = self.distances.obstacles_moving
            if res.converged and self._target_done() and not holding:
                status = "converged"
                break
            if not res.found:
                status, reason = "solver_failed", res.solver_status
                break
            q = q + res.qdot * dt
            err = float(np.sqrt(res.r @ res.r))
            best.append(min(err, best[-1]) if best else err)
            if not self._target_done() or holding:   # tracking: no goal to stall short of
                best.clear()
                slow = 0
                continue
            slow = slow + 1 if np.linalg.norm(res.qdot) < stall_speed else 0
            if slow >= stall_steps:
                status, reason = "local_minimum", "still"
                break
            if len(best) > window and best[-1 - window] - best[-1] < progress_tol * best[-1 - window]:
                status, reason = "local_minimum", "no progress"
                break
        T = len(rec["q"])
        qs = np.array(rec["q"]).reshape(T, self.arm.n)
        dists = {k: np.array(v, dtype=float) for k, v in by_dist.items()}
        return RunResult(
            status=status, arm=self.arm, dt=float(dt), d_safe=self.d_safe,
            t=np.arange(T) * dt, q=qs, qdot=np.array(rec["qdot"]).reshape(T, self.arm.n),
            r=np.array(rec["r"]).reshape(T, int(self._task_dims[-1])), q_final=q,
            task_errors=self._record_errors(rec["r"]),
            n_rows=np.array(rec["rows"], dtype=int),
            rows_by_family={k: np.array(v, dtype=int) for k, v in by_family.items()},
            build_time=np.array(rec["build"]), solve_time=np.array(rec["solve"]),
            solver_status=rec["status"],
            coupling_error=self.arm.coupling_error(qs, self.q_ref) if self.arm.couplings
            else np.zeros((T, 0)),
            solver=self.solver, end_reason=reason, min_dist_by_family=dists,
            check_time=np.array(rec["check"]), step_fraction=np.array(rec["alpha"]),
            softened=np.array(rec["softened"], dtype=bool), violations=violations)


def pose_errors(task_errors: dict) -> tuple[Any, Any]:
    """The first pose-like task's errors among ``task_errors`` (``"<task>:<error>"`` -> a
    value or a (T,) array): its ``position_m``, and its ``x/y/z_axis_deg`` stacked on the
    last axis ((3,) or (T, 3)); None for what no task reports."""
    pos = next((v for k, v in task_errors.items() if k.endswith(":position_m")), None)
    task = next((k.split(":")[0] for k in task_errors if k.endswith(":x_axis_deg")), None)
    axes = None if task is None else np.stack(
        [np.asarray(task_errors[f"{task}:{a}_axis_deg"], dtype=float) for a in "xyz"], axis=-1)
    return pos, axes


def pose_error_series(res: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(T,) position error (m) and largest axis angle (deg) of a run's first pose-like task:
    from its recorded ``task_errors`` (:func:`pose_errors`), or, for a result without them,
    from its r laid out as the thesis's pose task (3.1); None for what the run has not."""
    errs = getattr(res, "task_errors", None) or {}
    if errs:
        pos, axes = pose_errors(errs)
        return (None if pos is None else np.asarray(pos, dtype=float)), \
            (None if axes is None else axes.max(axis=-1))
    r = getattr(res, "r", None)
    r = None if r is None else np.asarray(r, dtype=float)
    if r is None or r.ndim != 2 or r.shape[1] < 3:
        return None, None
    ang = np.degrees(np.arccos(np.clip(1.0 - r[:, 3:6], -1.0, 1.0))).max(axis=1) \
        if r.shape[1] >= 6 else None
    return np.linalg.norm(r[:, :3], axis=1), ang


def solve_softened(qp: QPProblem, soft: np.ndarray, weight: float, solver: str,
                   options: dict, x_start: np.ndarray | None = None) -> QPSolution:
    """``qp`` with a slack s_i >= 0 on each of its inequality rows ``soft`` (indices into
    ``qp.G``): G_i x - s_i <= h_i, objective + weight |s|^2 / 2, so each of those rows gives
    way only as much as a conflict needs and every other row stays hard. Returns x (n,) and
    the solver's status prefixed with "softened: ".

    With daqp the problem is solved by growing a small one (``control.soften``: the rows the
    answer needs and slacks only where a row gives way), exactly this problem's optimum at the
    cost of a few ordinary solves, from the rows ``x_start`` (n,) (a guess such as the last
    step's answer; optional) nearly meets; any other backend gets it written out whole."""
    if solver == "daqp":
        sol = solve_softened_daqp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub, soft,
                                  weight, options, x_start)
        return QPSolution(sol.x, sol.found, f"softened: {sol.status}")
    n, k = qp.f.shape[0], len(soft)
    H = np.zeros((n + k, n + k))
    H[:n, :n] = qp.H
    H[n:, n:] = weight * np.eye(k)
    f = np.concatenate([qp.f, np.zeros(k)])
    G = np.hstack([qp.G, np.zeros((len(qp.h), k))])
    G[soft, n + np.arange(k)] = -1.0
    A = None if qp.A is None else np.hstack([qp.A, np.zeros((len(qp.b), k))])
    lb = np.concatenate([np.full(n, -np.inf) if qp.lb is None else qp.lb, np.zeros(k)])
    ub = np.concatenate([np.full(n, np.inf) if qp.ub is None else qp.ub, np.full(k, np.inf)])
    sol = solve_qp(H, f, G, qp.h, A, qp.b, solver, lb, ub, **options)
    if not sol.found:
        return QPSolution(np.zeros(n), False, f"softened: {sol.status}")
    return QPSolution(sol.x[:n], True, f"softened: {sol.status}")


#: A softened collision row counts as violated when the step exceeds it by more than this,
#: m/s (the slacks' finite weight lets other rows give way by about 1e-6 m/s).
VIOLATION_TOL = 1e-5


def _distinct(names: list[str], what: str, why: str) -> None:
    """ValueError when two of ``names`` are equal (they key the results)."""
    for nm in names:
        if names.count(nm) > 1:
            raise ValueError(f"two {what} are named {nm!r}: give each a distinct name {why}")


def _daqp_installed() -> bool:
    import importlib.util
    return importlib.util.find_spec("daqp") is not None
