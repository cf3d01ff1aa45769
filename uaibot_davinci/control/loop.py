"""The simulation loop, one for one arm and for several (``QPController.run``,
``MultiArmController.run``).

Each step: the controller's step at the current configuration, recorded; the run ends when
every task converges (and no target or obstacle still moves, and no collision family's
closest pair is inside its d_safe: an arm an obstacle pushed in is recovering, not done),
when a solve fails
(``"solver_failed"``), when the task stops making progress (``"local_minimum"``: the arm is
still, ||qdot|| < stall_speed for stall_steps steps, or the best task error so far improved
by less than progress_tol (relative) over the last progress window while it moves), or after
max_steps. Otherwise q <- q + qdot dt (explicit Euler). A simulation with a ``stalled(k, t,
why)`` method (``control.escape``) is asked first when the run stalls: it may escape (the
run goes on, its stall test afresh) or give the end reason.

A simulation (:class:`Simulation`) gives the loop its steps; :class:`ArmRecord` collects one
arm's arrays of a run and makes its :class:`~.results.RunResult`.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Callable, NamedTuple, Protocol

import numpy as np

from ..validation import as_gain
from .constraints import CollisionRows
from .results import MultiRunResult, RunResult

__all__ = ["RunLimits", "StepOutcome", "Simulation", "ArmRecord", "StepRecord", "ArmRun", "CartRun",
           "run_limits", "run_loop"]


class RunLimits(NamedTuple):
    """When a run ends (see the module): dt (s), max_steps, stall_speed, stall_steps, window
    (steps of the progress test), progress_tol."""

    dt: float
    max_steps: int
    stall_speed: float
    stall_steps: int
    window: int
    progress_tol: float


class StepOutcome(NamedTuple):
    """What the loop reads of one step: the solve was ``found`` (else ``status`` says why),
    every task's test passed (``converged``), every target has stopped (``target_done``), an
    obstacle still moves (``holding``), and the task error ||r|| (summed over arms)."""

    found: bool
    status: str
    converged: bool
    target_done: bool
    holding: bool
    error: float


class Simulation(Protocol):
    """What :func:`run_loop` drives."""

    def loop_step(self, k: int, t: float, dt: float) -> tuple[Any, StepOutcome]:
        """Step k (at time t, of dt s) from the current configuration, recorded; returns the
        step's result and what the loop reads of it."""

    def advance(self, result: Any, dt: float) -> None:
        """Move the current configuration by the step: q <- q + qdot dt."""

    def speed(self, result: Any) -> float:
        """||qdot|| of the step (every arm's joints)."""

    def progress_line(self, k: int, result: Any) -> str:
        """A line for the progress print of step k."""


def _count(value: Any, name: str, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    return int(value)


def run_limits(dt: Any, max_steps: Any, stall_speed: Any, stall_steps: Any,
               progress_window: Any, progress_tol: Any) -> RunLimits:
    """The run's arguments checked (errors name them); the progress window in steps."""
    dt = as_gain(dt, "dt")
    max_steps = _count(max_steps, "max_steps", 0)
    stall_speed = as_gain(stall_speed, "stall_speed", allow_zero=True)
    stall_steps = _count(stall_steps, "stall_steps", 1)
    progress_window = as_gain(progress_window, "progress_window")
    progress_tol = as_gain(progress_tol, "progress_tol")
    window = max(1, int(round(progress_window / dt)))
    return RunLimits(dt, max_steps, stall_speed, stall_steps, window, progress_tol)


def run_loop(sim: Simulation, limits: RunLimits,
             progress: bool | Callable[[int, Any], None] = False) -> tuple[str, str]:
    """Run ``sim`` until the run ends (see the module); returns (status, end_reason).
    ``progress``: True prints a line to stderr every 50 steps; a callable gets (step,
    result) after every step."""
    if not callable(progress) and not isinstance(progress, (bool, np.bool_)):
        raise TypeError("progress must be True, False or a callable (step, result), got "
                        f"{type(progress).__name__}")
    dt = limits.dt
    status, reason, slow = "max_steps", "", 0
    best: list[float] = []                        # best task error so far, per step
    window, tol = limits.window, limits.progress_tol
    stalled = getattr(sim, "stalled", None)       # (k, t, why) -> None (escaping) or reason
    for k in range(limits.max_steps):
        res, out = sim.loop_step(k, k * dt, dt)
        if progress:
            if callable(progress):
                progress(k, res)
            elif k % 50 == 0:
                print(sim.progress_line(k, res), file=sys.stderr, flush=True)
        # while an obstacle moves the run goes on: converged or stuck may not last
        if out.converged and out.target_done and not out.holding:
            status = "converged"
            break
        if not out.found:
            status, reason = "solver_failed", out.status
            break
        sim.advance(res, dt)
        err = out.error
        best.append(min(err, best[-1]) if best else err)
        if not out.target_done or out.holding:    # tracking: no goal to stall short of
            best.clear()
            slow = 0
            continue
        slow = slow + 1 if sim.speed(res) < limits.stall_speed else 0
        if slow >= limits.stall_steps:
            why = "still"
        elif len(best) > window and best[-1 - window] - best[-1] < tol * best[-1 - window]:
            why = "no progress"
        else:
            continue
        # a simulation that can escape (control.escape) goes on, or says why it cannot
        end = why if stalled is None else stalled(k, (k + 1) * dt, why)
        if end is None:
            best.clear()
            slow = 0
            continue
        status, reason = "local_minimum", end
        break
    return status, reason


class StepRecord:
    """What a run records per step for every arm together: rows, times, the check's step
    fraction, softened or not, the solver's status."""

    def __init__(self) -> None:
        self.rows: list[int] = []
        self.build: list[float] = []
        self.solve: list[float] = []
        self.check: list[float] = []
        self.alpha: list[float] = []
        self.softened: list[bool] = []
        self.status: list[str] = []

    def add(self, rows: int, build: float, solve: float, check: float, alpha: float,
            softened: bool, status: str) -> None:
        """One step's numbers."""
        self.rows.append(rows)
        self.build.append(build)
        self.solve.append(solve)
        self.check.append(check)
        self.alpha.append(alpha)
        self.softened.append(softened)
        self.status.append(status)


class ArmRecord:
    """One arm's arrays over a run (see :meth:`result`).

    Args:
        controller: the arm's :class:`~.controller.QPController` (its families name the
            records).
    """

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.q: list[np.ndarray] = []
        self.qdot: list[np.ndarray] = []
        self.r: list[np.ndarray] = []
        self.families = controller.distances.family_names
        self.row_families = [c.name for c in controller.constraints]
        self.min_dists: list[dict] = []          # per step: family -> closest distance, m
        self.counts: list[dict] = []             # per step: family -> rows
        self.violations: list[tuple[int, dict]] = []

    def add(self, k: int, q: np.ndarray, qdot: np.ndarray, r: np.ndarray, min_dist: dict,
            counts: dict, violations: Any) -> None:
        """Step k: from q (n,) at qdot (n,), task value r, the closest distance per family,
        the rows per family, the rows it violated (softened); the mappings are kept as
        given (the series are made once, by :meth:`result`)."""
        self.q.append(q)
        self.qdot.append(qdot)
        self.r.append(r)
        self.min_dists.append(min_dist)
        self.counts.append(counts)
        if violations:
            self.violations += [(k, v) for v in violations]

    @property
    def dist(self) -> dict[str, list[float]]:
        """Family name -> its closest distance at every step so far, m (inf: no pair)."""
        inf = np.inf
        return {k: [d.get(k, inf) for d in self.min_dists] for k in self.families}

    @property
    def rows(self) -> dict[str, list[int]]:
        """Constraint family name -> its rows at every step so far."""
        return {k: [c.get(k, 0) for c in self.counts] for k in self.row_families}

    def result(self, status: str, reason: str, steps: StepRecord, dt: float,
               q_final: np.ndarray, more_dist: dict | None = None) -> RunResult:
        """The arm's :class:`RunResult` (``more_dist``: more closest-distance series by name,
        e.g. to other arms measured elsewhere)."""
        c = self.controller
        arm = c.arm
        T = len(self.q)
        q = np.array(self.q).reshape(T, arm.n)
        dists = {k: np.array(v, dtype=float) for k, v in self.dist.items()}
        dists.update(more_dist or {})
        return RunResult(
            status=status, arm=arm, dt=float(dt), d_safe=c.d_safe, t=np.arange(T) * dt, q=q,
            qdot=np.array(self.qdot).reshape(T, arm.n),
            r=np.array(self.r).reshape(T, c.task_dim), q_final=q_final,
            task_errors=c.task_error_series(self.r),
            n_rows=np.array(steps.rows, dtype=int),
            rows_by_family={k: np.array(v, dtype=int) for k, v in self.rows.items()},
            build_time=np.array(steps.build), solve_time=np.array(steps.solve),
            solver_status=list(steps.status),
            coupling_error=arm.coupling_error(q, c.q_ref) if arm.couplings
            else np.zeros((T, 0)),
            solver=c.solver, end_reason=reason, min_dist_by_family=dists,
            check_time=np.array(steps.check), step_fraction=np.array(steps.alpha),
            softened=np.array(steps.softened, dtype=bool), violations=self.violations)


#: How far inside d_safe a family's closest pair may be for a run to count as converged, m
#: (the check's floor and the distances' tolerance are well within it).
INSIDE_TOL = 1e-4


def guarded_families(ctrl: Any) -> list[tuple[str, float]]:
    """(family name, d_safe) of each collision family ``ctrl`` (a QPController) writes
    rows for: a run is not converged while one of them is inside its d_safe."""
    return [(c.name, c.d_safe) for c in ctrl.constraints if isinstance(c, CollisionRows)]


def inside(min_dist: dict, guarded: list[tuple[str, float]]) -> bool:
    """Whether a step's closest pair of a guarded family (``min_dist``: name -> m) is
    inside its d_safe by more than :data:`INSIDE_TOL`."""
    return any(min_dist.get(name, np.inf) < d_safe - INSIDE_TOL for name, d_safe in guarded)


class ArmRun:
    """One arm's run as the loop drives it (a :class:`Simulation`): ``ctrl``, a
    :class:`~.controller.QPController`, from configuration q (n,)."""

    def __init__(self, ctrl: Any, q: np.ndarray) -> None:
        self.ctrl = ctrl
        self.q = q
        self.guarded = guarded_families(ctrl)
        self.record = ArmRecord(ctrl)
        self.steps = StepRecord()

    def loop_step(self, k: int, t: float, dt: float) -> tuple[Any, StepOutcome]:
        c = self.ctrl
        res = c.step_from(self.q, dt, t)
        self.record.add(k, self.q, res.qdot, res.r, res.min_dist, res.rows, res.violations)
        self.steps.add(res.n_rows, res.build_time, res.solve_time, res.check_time,
                       res.guarantee.alpha if res.guarantee is not None else 1.0,
                       res.softened, res.solver_status)
        r = res.r
        done = res.converged and not inside(res.min_dist, self.guarded)
        out = StepOutcome(res.found, res.solver_status, done, c.target_done(),
                          c.distances.obstacles_moving, math.sqrt(float(r @ r)))
        return res, out

    def advance(self, res: Any, dt: float) -> None:
        self.q = self.ctrl.next_configuration(self.q, res.qdot, dt)     # q + qdot dt

    def speed(self, res: Any) -> float:
        return math.sqrt(float(res.qdot @ res.qdot))

    def progress_line(self, k: int, res: Any) -> str:
        errs = ", ".join(f"{name} {v:.4g}" for name, v in
                         list(self.ctrl.task_errors(res.r).items())[:2])
        close = min(res.min_dist.values(), default=np.inf)
        return f"  step {k:4d}  {errs}  rows {res.n_rows:3d}  closest {close:.4f} m"


class CartRun:
    """A cart's run as the loop drives it (a :class:`Simulation`): ``ctrl``, a
    :class:`~.multi.MultiArmController`, from configurations ``qs`` (one (n_i,) per arm)."""

    def __init__(self, ctrl: Any, qs: list[np.ndarray]) -> None:
        self.ctrl = ctrl
        self.qs = qs
        self.arms = [ArmRecord(c) for c in ctrl.controllers]
        self.guarded = [guarded_families(c) for c in ctrl.controllers]
        self.steps = StepRecord()
        self.pair_min: dict[tuple[int, int], list] = {key: [] for key in ctrl.pair_families}

    def loop_step(self, k: int, t: float, dt: float) -> tuple[Any, StepOutcome]:
        c = self.ctrl
        res = c.step_from(self.qs, dt, t)
        for i, rec in enumerate(self.arms):   # (each step's qs and qdot are new arrays)
            rec.add(k, self.qs[i], res.qdot[i], res.r[i], res.distances[i].min_dist,
                    res.rows[i], res.violations[i])
        for key, v in res.pair_min.items():
            self.pair_min[key].append(v)
        self.steps.add(res.n_rows, res.build, res.solve, res.check, res.alpha, res.softened,
                       res.status)
        # while an obstacle moves the run goes on: converged or stuck may not last
        holding = c.obstacles_moving
        err = sum(math.sqrt(float(r @ r)) for r in res.r)
        done = res.converged and not any(inside(d.min_dist, g) for d, g in
                                         zip(res.distances, self.guarded))
        return res, StepOutcome(res.found, res.status, done, c.targets_done, holding, err)

    def advance(self, res: Any, dt: float) -> None:
        self.qs = [q + v * dt for q, v in zip(self.qs, res.qdot)]

    def speed(self, res: Any) -> float:
        return math.sqrt(sum(float(v @ v) for v in res.qdot))

    def progress_line(self, k: int, res: Any) -> str:
        close = min(res.pair_min.values(), default=np.inf)
        return (f"  step {k:4d}  rows {res.n_rows:3d}  closest pair of arms {close:.4f} m, "
                f"{res.status}")

    def result(self, status: str, reason: str, dt: float) -> MultiRunResult:
        c = self.ctrl
        steps = self.steps
        T = len(steps.rows)
        runs = []
        for k, rec in enumerate(self.arms):
            more = {}
            for (i, j), v in self.pair_min.items():
                if k in (i, j):
                    other = c.arms[j if k == i else i].name
                    more[f"arm:{other}"] = np.array(v, dtype=float)
            runs.append(rec.result(status, reason, steps, dt, self.qs[k], more))
        return MultiRunResult(status=status, end_reason=reason, runs=runs, t=np.arange(T) * dt,
                              min_dist_arms={k: np.array(v, dtype=float)
                                             for k, v in self.pair_min.items()},
                              n_rows=np.array(steps.rows, dtype=int),
                              build_time=np.array(steps.build),
                              solve_time=np.array(steps.solve),
                              check_time=np.array(steps.check),
                              step_fraction=np.array(steps.alpha),
                              softened=np.array(steps.softened, dtype=bool))
