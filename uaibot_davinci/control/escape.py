"""The way out of a local minimum (issue 21): plan a certified path, follow it, go on.

When a run stalls (the loop's ``local_minimum`` test: the arm still, or no progress), an
:class:`EscapeRun` plans a collision-free path in the configuration space of the independent
joints (``planning.plan``: goal configurations from inverse kinematics of the target, then
RRT-Connect with shortcutting, every edge certified by the controller's own motion check)
from where the arm stands to a configuration that reaches the target, and hands it to the QP
as a moving reference: while it escapes, the objective's tasks are replaced by a
:class:`TrackingTask`, r = q - q_ref(t) with the reference's velocity as feedforward, so the
QP asks qdot = qdot_ref - K (q - q_ref). Every collision row, the limits, the couplings and
the step check stay as they are: the path guides, the QP stays the safety layer.

The pose task comes back when the reference has reached the path's end and the arm is near
it (or when the arm lags the reference too far: the escape is re-planned from where it is,
within the escape budget); the loop's stall test starts afresh. When planning fails, the run
ends ``local_minimum`` with the planner's reason: the target pose is blocked (and how close
the best attempt came) or no path was found within the budget. Each escape is recorded
(:class:`~.results.EscapeRecord`) in the run's ``escapes``.

A run that never stalls (the thesis's) never gets here: a step costs what it did.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..planning import PathChecker, PathReference, plan
from .constraints import (CollisionRows, CouplingRows, JointLimitRows, SetupLockRows,
                          VelocityLimits)
from .loop import ArmRun, CartRun, RunLimits, StepOutcome
from .results import EscapeRecord, MultiRunResult, RunResult
from .tasks import PoseTask, PositionTask, Task, TaskStack

__all__ = ["TrackingTask", "EscapeRun", "CartEscapeRun", "EscapeSettings", "escape_target",
           "can_escape", "cart_run", "MAX_ESCAPES"]

#: The row families a planned path honours (a run with any other family does not escape).
PLANNED_ROWS = (CollisionRows, JointLimitRows, VelocityLimits, CouplingRows, SetupLockRows)
#: How many escapes (plans) a run may start.
MAX_ESCAPES = 3
#: Inverse-kinematics seeds of a second try when every goal configuration collided (the
#: first try's 32 seeds start near where the arm stalled; a clear one may lie farther).
GOAL_SEEDS_BLOCKED = 128


class EscapeSettings:
    """How an escape plans and follows (defaults: what the hard scenes of
    ``benchmarks/bench_escape.py`` were measured with).

    Attributes:
        time_budget: seconds per plan. max_nodes: the trees' node budget per plan.
        speed: the fraction of each joint's speed limit the reference uses.
        lag: the largest joint error |q - q_ref(t)| (rad or m) before re-planning.
        arrive: the largest joint error at the path's end that hands back to the pose task.
        max_escapes: plans per run.
        early: the stall predicted: the best task error improved by less than this fraction
            over the last ``window`` seconds (the loop's own test asks 1e-3 of the same
            window, so an arm creeping along a wall would use up the run first).
        seed: the planner's seed (the n-th escape of a run uses seed + n).
    """

    def __init__(self, time_budget: float = 1.0, max_nodes: int = 4000, speed: float = 1.0,
                 lag: float = 0.4, arrive: float = 0.02, max_escapes: int = MAX_ESCAPES,
                 early: float = 0.03, window: float = 1.0, seed: int = 0) -> None:
        self.time_budget = time_budget
        self.max_nodes = max_nodes
        self.speed = speed
        self.lag = lag
        self.arrive = arrive
        self.max_escapes = max_escapes
        self.early = early
        self.window = window
        self.seed = seed


class TrackingTask(Task):
    """Follow a moving joint reference: r = q - q_ref(t), J_r = I, feedforward -qdot_ref(t)
    (the objective ||qdot + K r - qdot_ref||^2 then asks qdot = qdot_ref - K r).

    Args:
        reference: a :class:`~uaibot_davinci.planning.PathReference` (q_ref(t), qdot_ref(t)).
        n: the arm's joint count.
    """

    moving = True
    name = "escape"

    def __init__(self, reference: PathReference, n: int) -> None:
        self.reference = reference
        self.dim = int(n)
        self._eye = np.eye(n)
        self.q_ref, self.qdot_ref = reference.at(reference.times[0])

    def at(self, t: float, dt: float) -> None:
        self.q_ref, self.qdot_ref = self.reference.at(t)

    def evaluate_state(self, state: Any) -> tuple[np.ndarray, np.ndarray]:
        return state.q - self.q_ref, self._eye.copy()

    def feedforward(self) -> np.ndarray:
        return -self.qdot_ref

    def target_done(self) -> bool:
        return False

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """``max_abs``: the largest joint error to the reference (rad or m)."""
        return {"max_abs": float(np.max(np.abs(r))) if r.size else 0.0}

    def converged(self, r: np.ndarray) -> bool:
        return False


def escape_target(tasks: list[Task]) -> tuple[np.ndarray, bool] | None:
    """(target pose (4, 4), position_only) of the first task when it is a fixed pose or
    position task (what an escape can plan for), else None."""
    task = tasks[0] if tasks else None
    if isinstance(task, PoseTask) and not task.moving:
        return task.target.copy(), False
    if isinstance(task, PositionTask):
        T = np.eye(4)
        T[:3, 3] = task.target
        return T, True
    return None


def can_escape(ctrl: Any) -> bool:
    """Whether a run of ``ctrl`` (a QPController) can escape: its first task is a fixed pose
    or position (:func:`escape_target`), no obstacle moves (the planner plans among the
    obstacles where they stand), and every row family is one the planner honours (collision
    rows, joint and speed limits, couplings, the setup lock: a user's family might forbid
    the motion a path needs, so a run with one stays reactive)."""
    return (escape_target(list(ctrl.tasks)) is not None and not ctrl.distances.has_moving
            and all(type(c) in PLANNED_ROWS for c in ctrl.constraints))


class EscapeRun:
    """One arm's run with escapes (a :class:`~.loop.Simulation`): an :class:`~.loop.ArmRun`
    of ``ctrl`` (a QPController) from q (n,), which on a stall plans and follows a path (see
    the module). ``settings``: an :class:`EscapeSettings`."""

    def __init__(self, ctrl: Any, q: np.ndarray, settings: EscapeSettings | None = None) -> None:
        self.ctrl = ctrl
        self.base = ArmRun(ctrl, q)
        self.settings = settings or EscapeSettings()
        self.goal = escape_target(list(ctrl.tasks))
        self.lock = any(isinstance(c, SetupLockRows) for c in ctrl.constraints)
        self.checker: PathChecker | None = None
        self.escapes: list[EscapeRecord] = []
        self.own_tasks = list(ctrl.tasks)
        self.own_stack = TaskStack(self.own_tasks)
        self.tracking: TrackingTask | None = None
        self.last_dt = 0.0
        self._best: list[float] = []              # best task error so far (early test)
        self.failed: str | None = None            # the last plan's failure in words
        self.blocked = False                      # ... and it was a blocked target pose
        self._k = 0
        self._w = 1 << 30                         # the early test's window, steps (step 0)
        self._early = self.settings.early
        self.speed = self.base.speed              # ||qdot|| of a step (ArmRun's)

    @property
    def q(self) -> np.ndarray:
        """The current configuration (n,)."""
        return self.base.q

    # -------------------------------------------------------------- the Simulation
    def loop_step(self, k: int, t: float, dt: float) -> tuple[Any, StepOutcome]:
        if self.tracking is None:                 # (the common step: kept lean)
            res, out = self.base.loop_step(k, t, dt)
            b = self._best
            if out.target_done and not out.holding:
                err = out.error
                b.append(err if not b or err < b[-1] else b[-1])
            elif b:
                b.clear()
            self._k = k
            if k == 0:
                self.last_dt = dt
                self._w = max(1, int(round(self.settings.window / dt)))
            return res, out
        self.last_dt = dt
        self._k = k
        c, q = self.ctrl, self.base.q
        res = c.step_from(q, dt, t)
        r = self.own_value(q)
        self.base.record.add(k, q, res.qdot, r, res.min_dist, res.rows, res.violations)
        self.base.steps.add(res.n_rows, res.build_time, res.solve_time, res.check_time,
                            res.guarantee.alpha if res.guarantee is not None else 1.0,
                            res.softened, res.solver_status)
        done = self.own_stack.converged(r)
        if done:
            self.finish(k, followed=False)
        else:
            self.follow(k, t, dt)
        # while escaping the run is tracking (no stall test): it ends only converged
        out = StepOutcome(res.found, res.solver_status, done, done,
                          c.distances.obstacles_moving, math.sqrt(float(r @ r)))
        return res, out

    def advance(self, res: Any, dt: float) -> None:
        self.base.advance(res, dt)
        b, w = self._best, self._w
        # the stall predicted (EscapeSettings.early), when an escape may still start
        if len(b) > w and b[-1 - w] - b[-1] < self._early * b[-1 - w] \
                and len(self.escapes) < self.settings.max_escapes and not self.blocked:
            b.clear()
            self._plan(self._k, (self._k + 1) * dt, "slow progress")

    def progress_line(self, k: int, res: Any) -> str:
        line = self.base.progress_line(k, res) if self.tracking is None else \
            f"  step {k:4d}  escaping: joint error {self.tracking.errors(res.r)['max_abs']:.3g}"
        return line

    def stalled(self, k: int, t: float, why: str) -> str | None:
        """The loop found the run stalled after step k (``why``: "still" / "no progress");
        the next step is at time t. Plan and start following (returns None), or say why the
        run ends (the end reason)."""
        if self.goal is None:
            return why
        if self.failed is not None and (self.blocked or
                                        len(self.escapes) >= self.settings.max_escapes):
            return _ending(why, self.failed)
        if len(self.escapes) >= self.settings.max_escapes:
            return why          # paths were found, none helped: the stall is the reason
        return self._plan(k, t, why)

    # -------------------------------------------------------------- the escape
    def _plan(self, k: int, t: float, why: str) -> str | None:
        s, c = self.settings, self.ctrl
        if self.checker is None:                 # built once, on the first stall
            self.checker = PathChecker.from_controller(c)
        target, position_only = self.goal
        q = self.base.q.copy()
        kw = dict(target=target, lock_setup=self.lock, seed=s.seed + len(self.escapes),
                  time_budget=s.time_budget, max_nodes=s.max_nodes, position_only=position_only)
        res = plan(self.checker, q, **kw)
        if res.reason == "target pose is blocked":   # seeds near a stalled q: try far more
            res = plan(self.checker, q, goal_seeds=GOAL_SEEDS_BLOCKED, **kw)
        rec = EscapeRecord(step=k, t=float(t), why=why, success=res.success,
                           reason=res.reason, plan_time=res.time, nodes=res.nodes,
                           length=res.length if res.success else float("nan"),
                           path=res.path, best_clearance=None if res.goals is None
                           else res.goals.best_clearance)
        self.escapes.append(rec)
        if not res.success:
            self.restore()
            # a blocked (or unreachable) pose stays so wherever the arm stands: no more plans
            self.failed = _reason_text(res)
            self.blocked = res.reason in ("target pose is blocked", "target pose is unreachable")
            return _ending(why, self.failed)
        self.failed = None
        ref = PathReference(res.path, c.arm.velocity_limits, speed=s.speed, t0=float(t))
        if self.tracking is None:
            c.swap_tasks([TrackingTask(ref, c.arm.n)])
        self.tracking = c.tasks[0]
        self.tracking.reference = ref
        self.tracking.at(t, self.last_dt)
        return None

    def own_value(self, q: np.ndarray) -> np.ndarray:
        """The arm's own tasks' stacked value at q (n,) (what the run records)."""
        arm = self.ctrl.arm
        if len(self.own_tasks) == 1:
            return self.own_tasks[0].value(arm, q)
        return np.concatenate([tk.value(arm, q) for tk in self.own_tasks])

    def follow(self, k: int, t: float, dt: float) -> None:
        """After step k (at time t, dt long): hand back at the path's end, re-plan when
        lagging."""
        s, tr = self.settings, self.tracking
        self.last_dt = dt
        err = float(np.max(np.abs(self.base.q - tr.q_ref)))
        t_next = t + dt
        if t_next >= tr.reference.times[-1]:
            end = float(np.max(np.abs(self.base.q - tr.reference.path[-1])))
            if end <= s.arrive or t_next >= tr.reference.times[-1] + 2.0:
                self.finish(k, followed=end <= s.arrive)
        elif err > s.lag:
            self.finish(k, followed=False)
            if len(self.escapes) < s.max_escapes:
                self._plan(k, t_next, "lagging")

    def finish(self, k: int, followed: bool) -> None:
        rec = self.escapes[-1]
        rec.end_step = k
        rec.followed = followed
        self.restore()

    def restore(self) -> None:
        if self.tracking is not None:
            self.ctrl.swap_tasks(self.own_tasks)
            self.tracking = None

    def result(self, status: str, reason: str, limits: RunLimits) -> RunResult:
        """The run's :class:`RunResult`, with its escapes (each says whether the goal was
        reached after it)."""
        self.restore()
        res = self.base.record.result(status, reason, self.base.steps, limits.dt, self.base.q)
        ok = [e for e in self.escapes if e.success]
        if ok and status == "converged":
            ok[-1].reached = True
        res.escapes = list(self.escapes)
        return res


def _ending(why: str, failed: str) -> str:
    """The run's end reason: the stall, then why no escape was found (a target out of reach
    is no local minimum an escape could leave: the stall alone, as without the escape)."""
    return why if failed == "target pose is unreachable" else f"{why}; {failed}"


def _reason_text(res: Any) -> str:
    """The planner's failure in words."""
    if res.reason == "target pose is blocked":
        best = None if res.goals is None else res.goals.best_clearance
        return "the target pose is blocked" + ("" if best is None else
                                               f" (best attempt {1e3 * best:+.2f} mm from "
                                               "d_safe)")
    if res.reason == "no path within budget":
        return f"no path found within the budget ({res.nodes} nodes, {res.time:.2f} s)"
    return res.reason


class CartEscapeRun:
    """A cart's run with escapes (a :class:`~.loop.Simulation`): a :class:`~.loop.CartRun`
    of ``ctrl`` (a MultiArmController) from ``qs``; on a stall the arm farthest from its
    target among those that can escape plans among the walls, the chest and the other arms
    where they stand (``PathChecker.from_controller`` with the arms before it added) and
    follows its path; every arm goes on under the stacked QP with its arm-to-arm rows."""

    def __init__(self, ctrl: Any, qs: list[np.ndarray],
                 settings: EscapeSettings | None = None) -> None:
        self.ctrl = ctrl
        self.base = CartRun(ctrl, qs)
        self.settings = settings or EscapeSettings()
        cs = ctrl.controllers
        self.arms = [EscapeRun(c, qs[i], self.settings) if can_escape(c) else None
                     for i, c in enumerate(cs)]
        self.active: int | None = None              # the arm escaping
        self.fused: Any = None                      # the cart's fused build while off
        self.last_r: list[np.ndarray] = []
        self.last_dt = 0.0

    def loop_step(self, k: int, t: float, dt: float) -> tuple[Any, StepOutcome]:
        self.last_dt = dt
        res, out = self.base.loop_step(k, t, dt)
        self.last_r = list(res.r)
        i = self.active
        if i is None:
            return res, out
        run, q = self.arms[i], self.base.qs[i]
        r = run.own_value(q)
        self.base.arms[i].r[-1] = r                  # the arm's own task, not the tracking
        self.last_r[i] = r
        cs = self.ctrl.controllers
        done = all(run.own_stack.converged(r) if j == i else c.converged(res.r[j])
                   for j, c in enumerate(cs))
        run.base.q = q
        if done:
            run.finish(k, followed=False)
        else:
            self._place_others(i)                    # (a re-plan sees them where they are)
            run.follow(k, t, dt)
        if run.tracking is None:
            self._escaping(None)
        err = sum(math.sqrt(float(v @ v)) for v in self.last_r)
        return res, StepOutcome(out.found, out.status, done, done, out.holding, err)

    def advance(self, res: Any, dt: float) -> None:
        self.base.advance(res, dt)

    def speed(self, res: Any) -> float:
        return self.base.speed(res)

    def progress_line(self, k: int, res: Any) -> str:
        return self.base.progress_line(k, res)

    def stalled(self, k: int, t: float, why: str) -> str | None:
        """As :meth:`EscapeRun.stalled`, for the arm farthest from its target of those that
        can escape and have not converged."""
        cs = self.ctrl.controllers
        errs = [(math.sqrt(float(r @ r)), i) for i, r in enumerate(self.last_r)
                if self.arms[i] is not None and not cs[i].converged(r)]
        if not errs:
            return why
        i = max(errs)[1]
        run = self.arms[i]
        if run.checker is None:
            arms = self.ctrl.arms
            run.checker = PathChecker.from_controller(cs[i], more_arms=arms[:i])
        self._place_others(i)
        run.base.q = self.base.qs[i]
        end = run.stalled(k, t, why)
        if end is None:
            self._escaping(i)
        return end

    def _place_others(self, i: int) -> None:
        """Arm i's checker holds the other arms it checks against where they are (which and
        in what order: its ``other_arms``; without arm rows its controller has none of its
        later arms, ``PathChecker.from_controller(more_arms=...)`` adds the earlier ones)."""
        qs, arms = self.base.qs, self.ctrl.arms
        where = {id(a): j for j, a in enumerate(arms)}
        checker = self.arms[i].checker
        checker.place_others([qs[where[id(a)]] for a in checker.other_arms])

    def _escaping(self, i: int | None) -> None:
        """Arm i escapes (None: none does). While one does, the cart's fused build (which
        knows only pose tasks) is off: each arm's controller writes its own objective."""
        c = self.ctrl
        if i is not None and self.active is None:
            self.fused = c.fused
            c.fused = None
        elif i is None and self.active is not None:
            c.fused = self.fused
        self.active = i

    def result(self, status: str, reason: str, dt: float) -> MultiRunResult:
        """The cart's :class:`MultiRunResult` (``dt``: the step, s), each arm's escapes in
        its run."""
        for a in self.arms:
            if a is not None:
                a.restore()
        self._escaping(None)
        res = self.base.result(status, reason, dt)
        for i, a in enumerate(self.arms):
            if a is not None:
                ok = [e for e in a.escapes if e.success]
                if ok and status == "converged":
                    ok[-1].reached = True
                res.runs[i].escapes = list(a.escapes)
        return res


def cart_run(ctrl: Any, qs: list[np.ndarray]) -> Any:
    """The simulation of a cart's run: with escapes when its controllers have them on
    (``escape=True``, the default), else the plain :class:`~.loop.CartRun`."""
    if ctrl.controllers[0].escape and any(can_escape(c) for c in ctrl.controllers):
        return CartEscapeRun(ctrl, qs)
    return CartRun(ctrl, qs)
