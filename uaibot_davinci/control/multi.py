"""Several arms, one QP: the patient-side cart moving together.

Each step stacks, over the joints of all arms (qdot = [qdot_0; qdot_1; ...], N = sum n_i):

- per arm, what :class:`~.controller.QPController` builds for it alone: its tasks' objective
  block (written straight into the block-diagonal H), its joint and speed limits and setup
  lock (simple bounds), coupling rows, and its collision rows against the walls, the chest
  and itself;
- per pair of arms (i < j), measured once, by arm i's engine: the arm-to-arm rows (3.9)
  with both arms' Jacobian blocks, -(J_i qdot_i + J_j qdot_j) <= eta_auto (d - d_safe) (a
  violated pair: the recovery row of ``robots.kernels.collision_bound``), leaving out the
  pairs that overlap by design (``DaVinci.arm_pairs_excluded``: the first links on the
  shared column).

All engines run in one compiled call per step (``robots.cart_rows``); when every arm is the
common case, every arm's objective and fixed rows are written in one more
(``control.cart_objective``).

The stacked QP is solved with only the rows that can matter, exactly (``control.stacked``).
The step's result is checked against the true distances of every controlled pair at
q + dt qdot (all arms moved) as for one arm (``control.guarantee``): rows added for the
pairs that fall short, at most 3 re-solves, then the step shortened for all arms together;
the check's measurement is the next step's rows. Each arm's families that measure their own
distances (``checks_distance``: a port's) are checked at q_k + dt qdot_k the same way,
before and after it (``control.cart_check``). An infeasible QP is solved again with a
slack on each collision row and names the pairs that gave way. Targets may be fixed, given
per step or callables (moving targets, tracked with their velocity as feedforward), tasks or
lists of tasks; an arm without a target only avoids.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..compile_clock import step_clock

from .._lazy import LazyModule
from ..interop import accept_uaibot
from ..robots.cart_rows import CartRows, CartStep
from ..robots.distance_rows import OtherArm
from ..robots.exclusions import arm_pair_entries, pair_exclusions
from ..robots.manipulator import Manipulator, RigidBody
from ..validation import as_flag, as_gain
from .cart_check import CartMeasured, collision_rows
from .cart_objective import CartObjective, FusedParts
from .controller import QPController
from .guarantee import PATH_SLACK, SLACK, kept_fraction, march, missed_pairs
from .escape import cart_run
from .loop import run_limits, run_loop
from .qp import QPSolution, solve_qp
from .results import MultiRunResult, MultiStepResult, QPProblem
from .soften import VIOLATION_TOL, solve_softened
from .stacked import StackedQP
from .tasks import NoTask, PoseTask, Task

__all__ = ["MultiArmController", "MultiRunResult", "MultiStepResult"]

kernels = LazyModule("uaibot_davinci.control.kernels")


class MultiArmController:
    """One collision-avoiding QP over the joints of several arms.

    Args:
        arms: the arms to drive together (Manipulators, e.g. ``cart.arms``).
        targets: one per arm: a pose (4, 4), a pose per step (T, 4, 4), a callable t -> (4, 4),
            a :class:`Task`, a list of Tasks (summed with their gains and weights), or None
            (no task: the arm only avoids).
        obstacles, chest: as for :class:`QPController` (every arm avoids them).
        arm_rows: add the arm-to-arm rows (False: each arm ignores the others).
        arm_pairs_excluded: the arm-to-arm pairs without rows. None (default): each pair of
            arms of one cart leaves out the cart's own (``DaVinci.arm_pairs_excluded``: the
            columns of neighbouring arms, which touch by design; arms of no cart leave out
            nothing). Or a sequence of (link, primitive or None, other link, primitive or
            None), for every pair of arms (the first two on the arm earlier in ``arms``),
            and/or (arm, link, primitive, other arm, other link, primitive) with cart
            indices (see ``robots.exclusions``); ``()`` gives every pair its rows (then the
            by-design overlaps make every step infeasible and softened).
        guarantee: check each step against the true distances and correct it where needed
            (rows added and the QP solved again, then the step shortened), as for one arm:
            the collision families' pairs and each arm's ``checks_distance`` families.
        **kwargs: gains and switches of :class:`QPController` (K, eta, eta_auto, d_safe, mu,
            mu_auto, xi, sigma, damping, velocity_limits, self_collision, lock_setup, solver,
            tol, max_iter, ...), the same for every arm.
    """

    def __init__(self, arms: Sequence[Manipulator], targets: Sequence[Any],
                 obstacles: Any = (), chest: RigidBody | None = None, arm_rows: bool = True,
                 arm_pairs_excluded: Sequence[tuple] | None = None, guarantee: bool = True,
                 **kwargs: Any) -> None:
        arms = list(arms)
        if not arms:
            raise ValueError("arms must hold at least one Manipulator")
        for i, a in enumerate(arms):
            if not isinstance(a, Manipulator):
                raise TypeError(f"arms[{i}] must be a Manipulator, got {type(a).__name__}")
            if any(a is b for b in arms[:i]):
                raise ValueError(f"arms[{i}] appears twice")
        targets = list(targets)
        if len(targets) != len(arms):
            raise ValueError(f"targets must hold one entry per arm ({len(arms)}), got "
                             f"{len(targets)}")
        for bad in ("other_arms", "q_others", "task", "target", "tasks", "guarantee"):
            if bad in kwargs:
                raise TypeError(f"MultiArmController does not take {bad!r}")
        self.arms = arms
        # UAIBot's own primitives become ours here, once for every arm
        obstacles = accept_uaibot(obstacles, "obstacles")
        chest = accept_uaibot(chest, "chest")
        self.arm_rows = as_flag(arm_rows, "arm_rows")
        arm_pairs_excluded = _pair_exclusions(arms, arm_pairs_excluded)
        self.guarantee = bool(guarantee)
        # each arm's controller measures, in its one compiled call per step, its walls,
        # the chest, itself and the arms after it (so each pair of arms once), and writes
        # the arm-to-arm rows with both arms' blocks (the other's into its C_other)
        self.controllers = []
        for i, (arm, tg) in enumerate(zip(arms, targets)):
            if isinstance(tg, (list, tuple)) and tg and all(isinstance(t, Task) for t in tg):
                tasks = list(tg)                          # several tasks for this arm
            else:
                tasks = [tg if isinstance(tg, Task) else (NoTask() if tg is None
                                                           else PoseTask(tg))]
            c = QPController(arm, tasks=tasks, obstacles=obstacles, chest=chest,
                             other_arms=arms[i + 1:], arm_rows=self.arm_rows,
                             arm_pairs_excluded=arm_pairs_excluded, guarantee=False, **kwargs)
            self.controllers.append(c)
        c0 = self.controllers[0]
        self.solver = c0.solver
        self.d_safe = c0.d_safe
        self._off = np.cumsum([0] + [a.n for a in arms])
        #: every arm's engine measured in one compiled call per step; its collision rows go
        #: to one stacked block (two sets: the step's, and the check's of the next step)
        self.cart = CartRows([c.distances for c in self.controllers], self._off[:-1])
        # (K, n_max) which joints are revolute, padded as the cart's frames (the fused build)
        self._revolute = np.zeros((len(arms), max(self.cart.max_joints, 1)), dtype=np.bool_)
        for k, a in enumerate(arms):
            self._revolute[k, :a.n] = a.kernel_arrays.revolute
        M, n_max = max(self.cart.n_candidates, 1), max(a.n for a in arms)
        self._row_sets = [(np.zeros((M, n_max)), np.zeros((M, n_max)),
                           np.zeros(M, dtype=np.int64), np.full(M, -1, dtype=np.int64),
                           np.zeros(M, dtype=np.int64), np.zeros(M), np.zeros(M),
                           np.zeros(M, dtype=np.int32)) for _ in range(2)]
        cols = np.ascontiguousarray(self._off[:-1], dtype=np.int64)
        joints = np.array([a.n for a in arms], dtype=np.int64)
        self._ahead: CartStep | None = None       # the last check, at the next step's start
        self._ahead_versions: list[int] = []      # the engines' pose versions it saw
        #: whether any arm's obstacles move (MovingObstacle), and the step being taken
        self._moving = any(c.distances.has_moving for c in self.controllers)
        self._dt_now: float | None = None
        self._measured: CartStep | None = None    # the step's own measurement
        #: (i, j) -> the family of arm i's engine that measures arm j
        self.pair_families = {}
        for i, c in enumerate(self.controllers):
            fams = [f for f in c.distances.families if isinstance(f, OtherArm)]
            for j, f in zip(range(i + 1, len(arms)), fams):
                self.pair_families[(i, j)] = f.name
        self.qp = StackedQP(int(self._off[-1]), blocks=self._off)
        #: every arm's objective and fixed rows in one call (a ``CartObjective``), when every
        #: arm is the common case; None: each arm's controller writes its own (setting it to
        #: None switches the fused build off, e.g. to compare the two)
        self.fused = CartObjective.make(self.controllers, cols)
        if self.fused is not None:
            fu = self.fused
            self._eq_source = self.qp.source(fu.C_eq, fu.bu_eq, fu.bl_eq, fu.sense_eq, 0, 0,
                                             0, (None, None, cols, joints),
                                             row_arm=fu.row_arm)
        self._source_cache: dict[int, Any] = {}
        # (a collision row's key is its pair: the warm start's same constraint next step)
        keys = lambda row_key: (row_key, int(self._off[-1]), self.cart.n_candidates)
        self._cart_sources = [self.qp.source(C, bu, bl, sense, 0, 0, 0,
                                             (C2, row_other, cols, joints), True, row_arm,
                                             keys(row_key))
                              for C, C2, row_arm, row_other, row_key, bu, bl, sense
                              in self._row_sets]
        # each arm's objective block is written straight into the stacked H and f
        for k, c in enumerate(self.controllers):
            a, b = int(self._off[k]), int(self._off[k + 1])
            c.workspace.use_objective(self.qp.H[a:b, a:b], self.qp.f[a:b])
        self._x_prev = np.zeros(int(self._off[-1]))
        #: each arm's columns of the stacked x, and whether any arm has collision rows
        self._cols = [slice(int(a), int(b)) for a, b in zip(self._off[:-1], self._off[1:])]
        self._collision_on = any(c.collision_on for c in self.controllers)
        self._shapes = [(a.n,) for a in arms]
        #: the arms' families that measure their own distances, checked at each step's end
        #: as the collision families (``control.cart_check``; None: no arm has one)
        self.measured = CartMeasured.make(self.controllers, self._off)
        self._targets_done = True           # every task's target still (the last step's)

    @property
    def n(self) -> int:
        """Joints of all arms together."""
        return int(self._off[-1])

    def __repr__(self) -> str:
        return (f"MultiArmController(arms={[a.name for a in self.arms]}, solver={self.solver!r}, "
                f"arm_rows={self.arm_rows}, guarantee={self.guarantee})")

    # ------------------------------------------------------------------ one step
    def _reset(self, qs: list[np.ndarray]) -> None:
        for c, q in zip(self.controllers, qs):
            c.reset(q)
        self._x_prev = np.zeros(self.n)
        self._ahead = None

    def _measure(self, qs: list[np.ndarray], q_all: np.ndarray) -> CartStep:
        """Every arm's distances, frames and collision rows at qs (``q_all``: the same, one
        arm after the other): the last check's when every arm starts where it measured (its
        rows are then this step's), else measured."""
        ahead, self._ahead = self._ahead, None
        if ahead is not None and kernels.same_vector(ahead.q_all, q_all) \
                and self._ahead_versions == self._pose_versions():   # (no obstacle moved)
            self._row_sets.reverse()              # the check wrote into the spare set
            self._cart_sources.reverse()
            return ahead
        return self.cart.compute(qs, self._row_sets[0], q_all=q_all)

    def _sources(self, parts: list, meas: CartStep) -> list:
        """The row sources of the stacked QP: per arm, its equalities and any user family's
        rows (or, written in one call, every arm's equalities as one block); then every
        arm's collision rows (one block, both arms' columns on a row with another arm)."""
        st = self.qp
        if self.fused is not None:
            self._eq_source.m = self._eq_rows
            sources = [self._eq_source]
        else:
            sources = []
            for k, (c, part) in enumerate(zip(self.controllers, parts)):
                ws = c.workspace
                src = self._source_cache.get(k)
                if src is None or src.C is not ws.C:   # (its arrays grow with a user's rows)
                    src = self._source_cache[k] = st.source(ws.C, ws.bu, ws.bl, ws.sense,
                                                            self.arms[k].n, 0, self._off[k])
                src.m = part[0]
                sources.append(src)
        cart = self._cart_sources[0]
        cart.m = meas.n_rows
        sources.append(cart)
        return sources

    def _assemble(self, qs: list[np.ndarray]) -> tuple:
        """Write the step's QP: each arm's objective block and simple bounds into the stacked
        arrays, its equalities into its controller's arrays, every collision row into the
        cart's block; returns (row sources, per-arm parts (m, r, counts, distances))."""
        q_all = np.concatenate(qs)
        meas = self._measured = self._measure(qs, q_all)
        if self._moving and self._dt_now is not None:
            self._obstacle_speeds(meas)
        if self.fused is not None:
            return self._assemble_fused(qs, meas, q_all)
        st = self.qp
        bl_x, bu_x = st.bounds
        parts = []
        for c, q, F, dist, cols in zip(self.controllers, qs, meas.frames, meas.distances,
                                       self._cols):
            parts.append(c.assemble(q, F, dist))     # its ArmBlock; H, f written in place
            # (a locked joint: equal bounds, sense 5)
            bl_x[cols], bu_x[cols], st.sense[cols] = c.workspace.simple_bounds
        return self._sources(parts, meas), parts

    def _assemble_fused(self, qs: list[np.ndarray], meas: CartStep, q_all: np.ndarray
                        ) -> tuple:
        """:meth:`_assemble` in one compiled call for every arm (``control.cart_objective``):
        the same QP as each arm's controller would write."""
        st = self.qp
        # (the whole bound arrays: the kernel writes the simple bounds, their first N)
        self._eq_rows, r = self.fused.write(qs, meas.F, self._revolute, st.H, st.f, st.bl,
                                             st.bu, st.sense, q_all)
        parts = FusedParts(self.fused, r, meas)       # (each arm's ArmBlock when read)
        return self._sources(parts, meas), parts

    def _problem(self, sources: list, r: np.ndarray) -> tuple[QPProblem, np.ndarray]:
        """The stacked QP with every row, in qpsolvers' form (copies), and which rows of its
        G are collision rows (the ones a softened step gives a slack)."""
        st = self.qp
        rows, soft = st.gather_all(sources)
        N = self.n
        C, bu, bl, sense = st.C[:rows], st.bu[:N + rows], st.bl[:N + rows], st.sense[:N + rows]
        eq = sense[N:] == kernels.EQUALITY
        bound_eq = sense[:N] == kernels.EQUALITY          # locked joints: lb = ub = 0
        lb = np.where(bl[:N] <= -kernels.INF, -np.inf, bl[:N])
        ub = np.where(bu[:N] >= kernels.INF, np.inf, bu[:N])
        lb[bound_eq] = ub[bound_eq] = bu[:N][bound_eq]
        G = C[~eq].copy() if (~eq).any() else None
        h = bu[N:][~eq].copy() if (~eq).any() else None
        A = C[eq].copy() if eq.any() else None
        b = bu[N:][eq].copy() if eq.any() else None
        soft_g = (np.cumsum(~eq) - 1)[soft]            # stacked row -> row of G
        return QPProblem(st.H.copy(), st.f.copy(), G, h, A, b, r, lb, ub), soft_g

    def build(self, qs: Sequence[Any], dt: float | None = None) -> QPProblem:
        """The stacked QP of one step from configurations ``qs`` (one (n_i,) per arm), without
        solving it: H (N, N) block-diagonal, f (N,), G, h with every collision row (arm-to-arm
        rows on both arms' columns), A, b the equalities, lb, ub the simple bounds, r the
        tasks' values stacked arm by arm (N = :attr:`n`; columns arm by arm, ``arms[k]``'s
        from ``sum(n_i for i < k)``)."""
        qs = self._check_qs(qs)
        if any(c.q_ref is None for c in self.controllers):
            self._reset(qs)
        dt = None if dt is None else as_gain(dt, "dt")
        for c in self.controllers:
            c.set_step_length(dt)
        self._dt_now = dt
        self._ahead = None
        sources, parts = self._assemble(qs)
        return self._problem(sources, np.concatenate([p[1] for p in parts]))[0]

    def _solve(self, sources: list, x_pred: np.ndarray) -> QPSolution:
        if self.solver == "daqp":
            if self.fused is not None and sources[0] is self._eq_source:
                return self.qp.solve_cart(sources, x_pred)     # (one compiled call a round)
            return self.qp.solve(sources, x_pred)
        qp, _ = self._problem(sources, np.zeros(0))
        return solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, self.solver, qp.lb, qp.ub,
                        **self.controllers[0].solver_options)

    def _violations(self, excess: np.ndarray) -> list[list[dict]]:
        """Per arm, the pairs whose collision rows a softened step violates by ``excess``
        (one per collision row, G x - h) (as one arm's ``StepResult.violations``: family,
        both sides' link and index, distance, excess); a pair of arms is named in the record
        of the arm whose engine measures it."""
        out: list[list[dict]] = [[] for _ in self.arms]
        meas = self._measured
        start = 0
        for k, (c, d, rows) in enumerate(zip(self.controllers, meas.distances, meas.rows)):
            seg = excess[start:start + rows]
            out[k] += c.describe_rows(d, np.flatnonzero(seg > VIOLATION_TOL), seg)
            start += rows
        return out

    def _missed(self, check: CartStep, dt: float, violations: list) -> list[list[dict]]:
        """``violations`` with, per arm, the pairs the check ``check`` found below their
        targets (``guarantee.missed_pairs``, against the step's start)."""
        start = self._measured.distances
        return [list(v) + list(missed_pairs(c.distances, d, d0.d_cand, dt)) for v, c, d, d0
                in zip(violations, self.controllers, check.distances, start)]

    def _softened(self, sources: list) -> tuple[QPSolution, np.ndarray]:
        """The QP with a slack on each collision row (``controller.solve_softened``), and by
        how much its solution exceeds each collision row (G x - h, the rows in order)."""
        qp, soft = self._problem(sources, np.zeros(0))
        c0 = self.controllers[0]
        # (daqp: grown from the rows the last step's answer nearly meets, see control.soften)
        sol = solve_softened(qp, soft, c0.soft_weight, self.solver, c0.solver_options,
                             self._x_prev)
        return sol, (qp.G[soft] @ sol.x - qp.h[soft]) if sol.found else np.zeros(0)

    def _certify_path(self, qs: list[np.ndarray], dt: float, x: np.ndarray) -> float:
        """The fraction of the step x (N,) that the path check certifies for
        the whole cart (``guarantee.march`` with ``CartRows.sweep``: every arm along
        q_k + s dt x_k while the others move along theirs); the check kept (``_ahead``) is
        the one where it ends."""
        end = self._ahead
        if end.n_sweep_short == 0:
            return 1.0                       # walked back from its end by the check itself
        xs = self._split(x)
        d_ref = self._measured.d_cand
        dqs = np.zeros((len(self.arms), self.cart.max_joints))

        def at(s: float) -> list[np.ndarray]:
            return [q + dt * (s * v) for q, v in zip(qs, xs)]

        def measure(s: float) -> CartStep | None:
            if self._moving:
                self._place_moving(s)
            m = self._check(at(s))
            return None if m.short else m

        def certified(m: CartStep, s: float, h: float) -> bool:
            if self._moving:
                self._place_moving(s)
            _padded(xs, h * dt, dqs)
            return not self.cart.sweep(m, dqs, d_ref, SLACK, PATH_SLACK, h)[1].any()

        frac, _, measured = march(self._measured, end, measure, certified)
        if self._moving:
            self._place_moving(1.0)
            if frac < 1.0:
                # among moving obstacles a shorter step is no safer (they keep coming while
                # the arms stay nearer): the step its end check certified is kept, as for
                # one arm (QPController._step)
                frac = 1.0
        if measured:
            # the pieces' checks overwrote the spare rows: measure where the step ends
            self._ahead = self._check(at(frac) if frac > 0.0 else list(qs))
        return frac

    def _check(self, qs: list[np.ndarray], x: np.ndarray | None = None, dt: float = 0.0,
               q_all: np.ndarray | None = None) -> CartStep:
        """Measure every controlled pair at configurations qs into the spare rows, with the
        guarantee's targets (the step's distances where it starts); with the step x (N,)
        over dt that ends there, also check its path back from there (``sweep_short``:
        written in the same compiled call, ``CartRows.compute(step=)``); ``q_all``: qs one
        arm after the other, when at hand."""
        sweep, step = (None, None) if x is None else ((None, PATH_SLACK, -1.0), (x, dt))
        return self.cart.compute(qs, self._row_sets[1], (self._measured.d_cand, SLACK), sweep,
                                 q_all, step)

    def _check_end(self, x: np.ndarray, dt: float) -> CartStep:
        """:meth:`_check` where the step x (N,) over dt ends, every arm at q_k + dt x_k (from
        the stacked q where it starts: one operation, the same numbers as arm by arm)."""
        q_end = self._measured.q_all + dt * x
        return self._check(self._split(q_end), x, dt, q_end)

    def _added_rows(self, x: np.ndarray, dt: float, parts: list, check: CartStep
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The guarantee's rows for every pair a check found short, both arms' blocks for a
        pair of arms (``cart_check.collision_rows``)."""
        return collision_rows(self.controllers, self._off, x, dt, parts, check)

    def _check_qs(self, qs: Sequence[Any]) -> list[np.ndarray]:
        """One checked configuration (n_i,) per arm (a float64 vector of the right length
        with finite entries passes as it is: the per-step path)."""
        qs = list(qs)
        if len(qs) != len(self.arms):
            raise ValueError(f"qs must hold one configuration per arm ({len(self.arms)})")
        out = []
        for k, (q, shape) in enumerate(zip(qs, self._shapes)):
            if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == shape \
                    and math.isfinite(q @ q):           # (an overflow only takes the long way)
                out.append(q)
                continue
            out.append(self.controllers[k].check_configuration(q, f"qs[{k}]"))
        return out

    def step(self, qs: Sequence[Any], dt: float = 0.03, t: float = 0.0) -> MultiStepResult:
        """One step from configurations ``qs`` (one (n_i,) per arm), of ``dt`` s at time
        ``t`` s (where moving targets are); the first call fixes the coupling offsets."""
        qs = self._check_qs(qs)
        dt = as_gain(dt, "dt")
        t = as_gain(t, "t", allow_zero=True)
        if any(c.q_ref is None for c in self.controllers):
            self._reset(qs)
        return self._step(qs, dt, t)

    def _split(self, x: np.ndarray) -> list[np.ndarray]:
        return [x[cols] for cols in self._cols]

    def _pose_versions(self) -> list[int]:
        return [c.distances.pose_version for c in self.controllers]

    def _place_moving(self, s: float) -> None:
        """Every arm's moving obstacles at the fraction s of the step (0: start, 1: end)."""
        for c in self.controllers:
            c.distances.place_moving(s)

    def _obstacle_speeds(self, meas: CartStep) -> None:
        """Rows against a moving obstacle: d' = n . (J qdot - v_obstacle), so each such row's
        bound in the cart's block gives way to the obstacle's approach (n . v_b)."""
        bu = self._row_sets[0][5]
        start = 0
        for c, d, rows in zip(self.controllers, meas.distances, meas.rows):
            eng = c.distances
            if rows and eng.has_moving:
                speeds = eng.obstacle_speeds(d, self._dt_now)
                bu[start:start + rows] -= speeds[eng.has_rows(d.candidates()[0])]
            start += rows

    def _step(self, qs: list[np.ndarray], dt: float, t: float) -> MultiStepResult:
        for c in self.controllers:
            c.tasks_at(t, dt)
        self._dt_now = dt
        if self._moving:
            for c in self.controllers:
                c.distances.set_motion(t, dt)      # at their poses at t, moving to t + dt
        t0 = step_clock()
        sources, parts = self._assemble(qs)
        t1 = step_clock()
        sol = self._solve(sources, self._x_prev)
        softened, violations = False, [[] for _ in self.arms]
        if not sol.found and not sol.status.startswith("error") and \
                any(s.soft and s.m for s in sources):
            sol, excess = self._softened(sources)
            softened = sol.found
            if softened:
                violations = self._violations(excess)
        t2 = step_clock()
        x, alpha, added, extra = sol.x, 1.0, 0, None
        passes = 0 if softened else self.controllers[0].guarantee_passes
        user = None if self.measured is None or not (self.guarantee and sol.found) else \
            self.measured.at(qs, self._measured.frames, t, dt)
        if user is not None:      # the families' own distances: first (rows added), and last
            x, extra, added, alpha = user.check(x, lambda G, h: self._solve(
                sources + [self.qp.rows_source(G, h)], sol.x), passes)
        if self._moving:
            self._place_moving(1.0)                # the checks: where they will be
        if self.guarantee and sol.found and self._collision_on:
            for n_pass in range(passes + 1):
                check = self._check_end(x, dt)
                short = check.short
                if not short:
                    self._ahead = check
                    break
                if n_pass == passes:
                    break
                G, h = self._added_rows(x, dt, parts, check)
                extra = (G, h) if extra is None else (np.vstack([extra[0], G]),
                                                      np.concatenate([extra[1], h]))
                added += len(h)
                re = self._solve(sources + [self.qp.rows_source(*extra)], x)
                if not re.found:
                    break
                x = re.x
            if short:      # still short: keep the largest safe fraction of the step
                parts_x = self._split(x)
                lo = kept_fraction(lambda s: self._check(
                    [q + s * dt * v for q, v in zip(qs, parts_x)]), self._moving)
                x, alpha = lo * x, alpha * lo
                self._ahead = self._check_end(x, dt)
                if self._ahead.short:          # an obstacle the arms cannot outrun: named
                    softened, violations = True, self._missed(self._ahead, dt, violations)
            # the whole straight path of the step, every arm along its own
            frac = self._certify_path(qs, dt, x)
            if frac < 1.0:
                x, alpha = frac * x, alpha * frac
        if user is not None:
            x, _, more, frac = user.check(x, None, 0)
            added, alpha = added + more, alpha * frac
            if frac < 1.0:
                self._ahead = None               # (the check measured a longer step)
        if sol.found:
            self._x_prev = x
        self._ahead_versions = self._pose_versions()
        t3 = step_clock()
        xs = self._split(x)
        rs = [p[1] for p in parts]
        self._targets_done = done = all(c.target_done() for c in self.controllers)
        conv = done and all(c.converged(r) for c, r in zip(self.controllers, rs))
        n_rows = sum(sum(p[2].values()) for p in parts)
        pair_min = {key: parts[key[0]][3].min_dist[name]
                    for key, name in self.pair_families.items()}
        return MultiStepResult(xs, sol.found, sol.status, alpha, softened, violations, rs, conv,
                               n_rows, added, pair_min, t1 - t0, t2 - t1, t3 - t2,
                               [p[3] for p in parts], [p[2] for p in parts])

    # ------------------------------------------------------------------ the loop
    def run(self, q0: Sequence[Any], dt: float = 0.03, max_steps: int = 790,
            stall_speed: float = 1e-4, stall_steps: int = 20, progress_window: float = 2.0,
            progress_tol: float = 1e-3, progress: Any = False) -> MultiRunResult:
        """Simulate all arms from ``q0`` (one start configuration per arm) with explicit
        Euler, in the loop of :meth:`QPController.run` (``control.loop``), with the same
        statuses for the whole cart: converged when every arm with a task has reached it;
        local_minimum when every joint is still (||qdot|| < ``stall_speed`` for
        ``stall_steps`` steps) or the summed task error stopped improving; ``progress``:
        True prints a line to stderr every 50 steps, a callable gets (step,
        :class:`MultiStepResult`)."""
        q0 = list(q0)
        if len(q0) != len(self.arms):
            raise ValueError(f"q0 must hold one configuration per arm ({len(self.arms)})")
        qs = [c.check_start(q, f"q0[{k}]").astype(np.float64).copy()
              for k, (c, q) in enumerate(zip(self.controllers, q0))]
        limits = run_limits(dt, max_steps, stall_speed, stall_steps, progress_window,
                            progress_tol)
        self._reset(qs)
        sim = cart_run(self, qs)                       # with escapes (control.escape)
        status, reason = run_loop(sim, limits, progress)
        return sim.result(status, reason, limits.dt)

    def step_from(self, qs: list[np.ndarray], dt: float, t: float) -> MultiStepResult:
        """One step from checked configurations ``qs`` (one float (n_i,) per arm), of ``dt``
        s at time ``t`` s, without checking them (the run loop's path; :meth:`step` checks)."""
        return self._step(qs, dt, t)

    @property
    def obstacles_moving(self) -> bool:
        """Whether an obstacle of any arm still moves (a run then goes on)."""
        return self._moving and any(c.distances.obstacles_moving for c in self.controllers)

    @property
    def targets_done(self) -> bool:
        """Whether every arm's targets had stopped at the last step."""
        return self._targets_done


def _padded(xs: list[np.ndarray], scale: float, out: np.ndarray) -> None:
    """Each arm's scale * x_k into row k of ``out`` (K, n_max) (the padding is left alone:
    every arm writes the same columns each time)."""
    for k, v in enumerate(xs):
        out[k, :v.shape[0]] = scale * v


def _pair_exclusions(arms: list, value: Any) -> Any:
    """``arm_pairs_excluded`` checked against every pair of ``arms`` (errors name it): None
    stays None (each arm's controller then takes its cart's own), a sequence becomes its
    entries (``robots.exclusions.arm_pair_entries``)."""
    if value is None:
        return None
    entries = arm_pair_entries(value, "arm_pairs_excluded")
    for i, a in enumerate(arms):
        for b in arms[i + 1:]:
            pair_exclusions(entries, a, b, "arm_pairs_excluded")
    return entries
