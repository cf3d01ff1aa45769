"""The QP velocity controller and its simulation loop (thesis 2.2, 3.2, 3.3).

Each step: frames -> task (r, J_r) -> distances of every enabled pair family in one batch ->
rows of every constraint family -> H, f -> qpsolvers -> qdot. The loop integrates with explicit
Euler, q <- q + qdot dt, and ends when the task converges (thesis test: position < 5e-4 m,
axis angles < 5 deg), when the velocity has vanished before that (``"stalled"``, a local
minimum), when a solve fails (``"solver_failed"``: that step commands zero velocity and the
history so far is kept) or after ``max_steps``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..robots.distance_rows import ArmDistances, DistanceRows
from ..robots.manipulator import Manipulator, RigidBody
from .constraints import (CollisionRows, Constraint, CouplingRows, JointLimitRows, Rows,
                          SetupLockRows, StepState, stack)
from .qp import default_solver, objective, solve_qp
from .tasks import PoseTask, Task

__all__ = ["QPController", "QPProblem", "StepResult", "RunResult"]


@dataclass(frozen=True)
class QPProblem:
    """The QP of one step: minimise 1/2 x^T H x + f^T x s.t. G x <= h, A x = b.

    H: (n, n); f: (n,); G: (m, n) and h: (m,) or None; A: (p, n) and b: (p,) or None;
    r: the task value (dim,) the objective was built from.
    """

    H: np.ndarray
    f: np.ndarray
    G: np.ndarray | None
    h: np.ndarray | None
    A: np.ndarray | None
    b: np.ndarray | None
    r: np.ndarray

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
        distances: the distance rows of each family.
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
    distances: dict[str, DistanceRows] = field(repr=False, default_factory=dict)


@dataclass
class RunResult:
    """A whole run; arrays over the T steps taken (step k starts at q[k], at time t[k]).

    Attributes:
        status: ``"converged"``, ``"max_steps"``, ``"stalled"`` or ``"solver_failed"``.
        t: (T,) s; q: (T, n); qdot: (T, n); r: (T, dim); q_final: (n,) after the last step.
        min_dist_external, min_dist_chest, min_dist_self: (T,) smallest distance to the
            obstacles, chest and the arm itself (inf when nothing is within mu).
        n_rows: (T,) constraint rows; rows_by_family: name -> (T,).
        build_time, solve_time: (T,) s.
        solver_status: per step, as the solver reported it.
        coupling_error: (T, c) drift of each parallelogram coupling, rad.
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
    min_dist_external: np.ndarray
    min_dist_chest: np.ndarray
    min_dist_self: np.ndarray
    n_rows: np.ndarray
    rows_by_family: dict[str, np.ndarray]
    build_time: np.ndarray
    solve_time: np.ndarray
    solver_status: list[str]
    coupling_error: np.ndarray
    solver: str = ""

    @property
    def steps(self) -> int:
        """Number of steps taken."""
        return int(self.t.shape[0])

    def summary(self) -> dict[str, Any]:
        """Plain-number summary (JSON-ready): status, steps, final errors, distances, rows, times."""
        def stats(x: np.ndarray) -> dict[str, float]:
            x = np.asarray(x, dtype=float)
            if x.size == 0:
                return {}
            return {"mean": float(x.mean()), "std": float(x.std()), "median": float(np.median(x)),
                    "min": float(x.min()), "max": float(x.max())}

        r = self.r[-1] if self.steps else np.full(6, np.nan)
        ang = np.degrees(np.arccos(np.clip(1.0 - r[3:], -1, 1))) if r.shape[0] == 6 else []
        def mn(x: np.ndarray) -> float | None:
            v = float(np.min(x)) if x.size else float("inf")
            return v if np.isfinite(v) else None
        return {
            "status": self.status,
            "solver": self.solver,
            "steps": self.steps,
            "time_s": float(self.steps * self.dt),
            "final_position_error_m": float(np.max(np.abs(r[:3]))),
            "final_axis_error_deg": [float(a) for a in ang],
            "min_dist_external_m": mn(self.min_dist_external),
            "min_dist_chest_m": mn(self.min_dist_chest),
            "min_dist_self_m": mn(self.min_dist_self),
            "max_coupling_error_rad": float(np.abs(self.coupling_error).max()) if self.coupling_error.size else 0.0,
            "rows": {k: v for k, v in stats(self.n_rows).items() if k in ("min", "mean", "max")},
            "build_time_s": stats(self.build_time),
            "solve_time_s": stats(self.solve_time),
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

    def figures(self) -> dict[str, Any]:
        """Plotly figures of the run (task error, distances, joints, rows, timings)."""
        from ..render import result_figures  # imported lazily: plotting is optional at run time
        return result_figures(self)


class QPController:
    """Collision-avoiding QP velocity controller for one arm (every gain defaults to the thesis's).

    Args:
        arm: the arm to drive.
        target: (4, 4) target pose (a :class:`PoseTask`), or pass ``task=``.
        obstacles: static obstacles (walls): primitives or a RigidBody.
        chest: the cart's chest (RigidBody), or None.
        other_arms: arms to avoid (held at ``q_others`` or their q0).
        solver: a qpsolvers backend name; default the fastest installed (see ``qp.default_solver``).
        K: task gain K_r. eta, eta_auto: collision gains (external/chest, self/arm-to-arm).
        d_safe: distance kept, m. mu, mu_auto: AABB pruning distances, m.
        xi: joint-limit gain. sigma: coupling gain. damping: the 0.001 I of H.
        external, chest_rows, self_collision, arm_rows, joint_limits, coupling: switch each
            family on or off (all off but limits and coupling is the thesis's comparison run).
        lock_setup: hold the setup joints still (the real robot's mode).
        extra_constraints: more :class:`Constraint` families to stack.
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
                 extra_constraints: Sequence[Constraint] = (), tol: float = 1e-6,
                 max_iter: int = 100, solver_options: dict | None = None) -> None:
        if not isinstance(arm, Manipulator):
            raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
        if task is None:
            if target is None:
                raise ValueError("give a target (4, 4) pose or a task")
            task = PoseTask(target)
        self.arm, self.task = arm, task
        self.solver = solver or default_solver()
        import qpsolvers
        if self.solver not in qpsolvers.available_solvers:
            raise ValueError(f"solver {self.solver!r} is not installed; available: "
                             f"{qpsolvers.available_solvers}")
        for nm, v in (("K", K), ("damping", damping)):
            if not v > 0:
                raise ValueError(f"{nm} must be positive, got {v}")
        self.K, self.damping, self.d_safe = float(K), float(damping), float(d_safe)
        self.solver_options = dict(solver_options or {})
        self.q_others = q_others
        # the distance engine measures every family even when its rows are off, so that a run
        # without collision rows still reports how close it came (the thesis's comparison)
        self.distances = ArmDistances(arm, obstacles=obstacles, chest=chest,
                                      self_collision=True, other_arms=other_arms, max_dist=mu,
                                      max_dist_self=mu_auto, tol=tol, max_iter=max_iter)
        fams: list[Constraint] = []
        if external:
            fams.append(CollisionRows("external", eta, d_safe))
        if chest_rows and chest is not None:
            fams.append(CollisionRows("chest", eta, d_safe))
        if self_collision:
            fams.append(CollisionRows("self", eta_auto, d_safe))
        if arm_rows:
            fams += [CollisionRows(f"arm:{o.name}", eta_auto, d_safe) for o in other_arms]
        if joint_limits:
            fams.append(JointLimitRows(xi))
        if coupling:
            fams.append(CouplingRows(sigma))
        if lock_setup:
            fams.append(SetupLockRows())
        fams.extend(extra_constraints)
        self.constraints = fams
        self._collision_on = any(isinstance(c, CollisionRows) for c in fams)
        self.q_ref: np.ndarray | None = None

    def reset(self, q_ref: Any) -> None:
        """Start afresh: the couplings' offsets are measured at ``q_ref`` (n,)."""
        self.q_ref = self.arm.check_q(q_ref, "q_ref").copy()
        self.distances.reset_warm_start()

    def step(self, q: Any) -> StepResult:
        """One control step at configuration q (n,). The first call fixes the coupling offsets."""
        q = self.arm.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({self.arm.n},), got {q.shape}")
        if self.q_ref is None:
            self.reset(q)
        return self._step(q)

    def build(self, q: Any) -> "QPProblem":
        """The QP of one step at q (n,), without solving it (to inspect or to solve elsewhere)."""
        q = self.arm.check_q(q)
        if self.q_ref is None:
            self.reset(q)
        return self._build(q)[0]

    def _build(self, q: np.ndarray) -> tuple["QPProblem", list[Rows], dict[str, DistanceRows]]:
        arm = self.arm
        F = arm.frames(q)
        r, Jr = self.task.evaluate(arm, F)
        dist: dict[str, DistanceRows] = {}
        if self._collision_on:
            dist = self.distances.compute(q, q_others=self.q_others, F=F, check=False)
        state = StepState(arm, q, F, self.q_ref, dist)
        fam_rows: list[Rows] = [c.rows(state) for c in self.constraints]
        G, h, A, b = stack(fam_rows)
        H, f = objective(Jr, r, self.K, self.damping)
        return QPProblem(H, f, G, h, A, b, r), fam_rows, dist

    def _step(self, q: np.ndarray) -> StepResult:
        t0 = time.perf_counter()
        qp, fam_rows, dist = self._build(q)
        t1 = time.perf_counter()
        sol = solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, self.solver, **self.solver_options)
        t2 = time.perf_counter()
        if not self._collision_on:  # measure, outside the timed build, for the report
            dist = self.distances.compute(q, q_others=self.q_others, check=False)
        rows = {c.name: len(rw) for c, rw in zip(self.constraints, fam_rows)}
        return StepResult(
            qdot=sol.x, r=qp.r, converged=self.task.converged(qp.r), found=sol.found,
            solver_status=sol.status, n_rows=int(sum(rows.values())), rows=rows,
            min_dist={k: v.min_dist for k, v in dist.items()},
            build_time=t1 - t0, solve_time=t2 - t1, distances=dist)

    def run(self, q0: Any, dt: float = 0.03, max_steps: int = 790, stall_speed: float = 1e-4,
            stall_steps: int = 20, progress: bool | Callable[[int, StepResult], None] = False
            ) -> RunResult:
        """Simulate from q0 (n,) with explicit Euler until converged / stalled / failed / max_steps.

        Args:
            dt: time step, s (thesis 0.03). max_steps: thesis round(23.7 / dt) = 790.
            stall_speed: ``"stalled"`` when ||qdot|| stays below this (rad/s) for
                ``stall_steps`` steps while the task is not done.
            progress: True prints a progress line to stderr; a callable gets (step, result).
        """
        q = self.arm.check_q(q0, "q0").astype(np.float64).copy()
        if q.ndim != 1:
            raise ValueError(f"q0 must have shape ({self.arm.n},), got {q.shape}")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        self.reset(q)
        rec: dict[str, list] = {k: [] for k in ("q", "qdot", "r", "ext", "chest", "self", "rows",
                                                 "build", "solve", "status")}
        by_family: dict[str, list[int]] = {c.name: [] for c in self.constraints}
        status, slow = "max_steps", 0
        for k in range(int(max_steps)):
            res = self._step(q)
            rec["q"].append(q.copy())
            rec["qdot"].append(res.qdot)
            rec["r"].append(res.r)
            rec["ext"].append(res.min_dist.get("external", np.inf))
            rec["chest"].append(res.min_dist.get("chest", np.inf))
            rec["self"].append(res.min_dist.get("self", np.inf))
            rec["rows"].append(res.n_rows)
            rec["build"].append(res.build_time)
            rec["solve"].append(res.solve_time)
            rec["status"].append(res.solver_status)
            for name in by_family:
                by_family[name].append(res.rows.get(name, 0))
            if progress:
                if callable(progress):
                    progress(k, res)
                elif k % 50 == 0:
                    print(f"  step {k:4d}  |p err| {np.max(np.abs(res.r[:3])):.4f} m  rows {res.n_rows:3d}"
                          f"  min wall dist {res.min_dist.get('external', np.inf):.4f} m",
                          file=sys.stderr, flush=True)
            if res.converged:
                status = "converged"
                break
            if not res.found:
                status = "solver_failed"
                break
            q = q + res.qdot * dt
            slow = slow + 1 if np.linalg.norm(res.qdot) < stall_speed else 0
            if slow >= stall_steps:
                status = "stalled"
                break
        T = len(rec["q"])
        qs = np.array(rec["q"]).reshape(T, self.arm.n)
        return RunResult(
            status=status, arm=self.arm, dt=float(dt), d_safe=self.d_safe,
            t=np.arange(T) * dt, q=qs, qdot=np.array(rec["qdot"]).reshape(T, self.arm.n),
            r=np.array(rec["r"]).reshape(T, self.task.dim), q_final=q,
            min_dist_external=np.array(rec["ext"], dtype=float),
            min_dist_chest=np.array(rec["chest"], dtype=float),
            min_dist_self=np.array(rec["self"], dtype=float),
            n_rows=np.array(rec["rows"], dtype=int),
            rows_by_family={k: np.array(v, dtype=int) for k, v in by_family.items()},
            build_time=np.array(rec["build"]), solve_time=np.array(rec["solve"]),
            solver_status=rec["status"],
            coupling_error=self.arm.coupling_error(qs, self.q_ref) if self.arm.couplings
            else np.zeros((T, 0)),
            solver=self.solver)
