"""The QP velocity controller of one arm (thesis 2.2, 3.2, 3.3).

Each step: frames -> tasks (r, J_r) -> distances of every enabled pair family in one batch ->
rows of every constraint family -> H, f -> the solver -> qdot. The run loop
(``control.loop``) integrates with explicit Euler, q <- q + qdot dt, and ends when the tasks
converge (thesis test: position < 5e-4 m, axis angles < 5 deg), when they stop making
progress (``"local_minimum"``), when a solve fails (``"solver_failed"``) or after
``max_steps``. Every step's result is checked against the true distances
(``control.guarantee``); an infeasible step is solved with its collision rows softened
(``control.soften``), and says which rows it violates.

Composed, as in mink: ``QPController(arm, tasks=[...], constraints=[...])``; the thesis's
keywords (``target=``, ``obstacles=``, ``chest=``, ``d_safe=``, ...) build that list
(``control.thesis``). Its pieces, each in its own module: results (``control.results``),
solver arrays (``control.workspace``), the compiled path's families (``control.dispatch``),
softening and blame (``control.soften``), the loop (``control.loop``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np

from ..compile_clock import step_clock
from ..robots.distance_rows import DistanceEngine
from ..robots.manipulator import Manipulator
from ..validation import as_flag, as_gain, as_start
from .._lazy import LazyModule
from .constraints import Constraint, StepState, check_collision_families, check_mu_band
from .dispatch import CompiledFamilies, check_distinct
from .escape import EscapeRun, can_escape
from .guarantee import SLACK as GUARANTEE_SLACK
from .guarantee import (GuaranteeReport, certify_path, enforce, enforce_measured,
                        measured_targets)
from .loop import ArmRun, run_limits, run_loop
from .qp import QPSolution, available_solvers, daqp_installed, default_solver
from .results import QPProblem, RunResult, StepResult, pose_error_series, pose_errors
from .soften import VIOLATION_TOL, describe_collision_rows, recover, solve_softened
from .tasks import PoseTask, Task, TaskStack
from .thesis import ControllerSetup, thesis_setup
from .workspace import ArmBlock, QPWorkspace

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.control.kernels")
#: builds a named tuple from its fields without the generated __new__ (a hot path's 0.3 us)
_new_tuple = tuple.__new__

__all__ = ["QPController", "QPProblem", "StepResult", "RunResult", "ArmBlock", "QPWorkspace",
           "pose_errors", "pose_error_series", "solve_softened", "VIOLATION_TOL"]


class QPController:
    """Collision-avoiding QP velocity controller for one arm (every gain defaults to the thesis's).

    The primary form is composed: ``QPController(arm, tasks=[...], constraints=[...])``, the
    tasks summed into the objective and the constraint families stacked as rows. The
    thesis's keyword form builds that list (:func:`~.thesis.thesis_setup`; every keyword
    below but arm, tasks, constraints, solver, K, damping, guarantee, guarantee_passes,
    soft_weight, solver_options and escape goes there, and an unknown one is a TypeError
    naming it).

    Args:
        arm: the arm to drive.
        tasks: the tasks (:class:`Task`, e.g. PoseTask, PositionTask, PostureTask), or ``target=``.
        constraints: the row families (:class:`Constraint`), these rows and no others.
        target: the target pose (a :class:`PoseTask`): (4, 4); (T, 4, 4), a pose per step, or
            a callable t -> (4, 4): a moving target, tracked with feedforward. Or ``task=``.
        obstacles: primitives, a RigidBody, :class:`MovingObstacle` (a pose over time), a list.
        chest: the cart's chest (RigidBody), or None.
        other_arms: arms to avoid (held at ``q_others`` or their q0).
        solver_options: options handed to the solver on every solve.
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
            cart, none otherwise; or (link, primitive or None, other link, primitive or None)
            for every other arm and/or (arm, link, primitive, other arm, other link,
            primitive) with cart indices (``robots.exclusions``); ``()``: none.
        escape: on a stall, plan a certified path and follow it (``control.escape``);
            False: the thesis's purely reactive controller.
    """

    def __init__(self, arm: Manipulator, tasks: Sequence[Task] | None = None,
                 constraints: Sequence[Constraint] | None = None, *, solver: str | None = None,
                 K: float = 2.0, damping: float = 1e-3, guarantee: bool = True,
                 guarantee_passes: int = 3, soft_weight: float = 1e6,
                 solver_options: dict | None = None, **options: Any) -> None:
        if not isinstance(arm, Manipulator):
            raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
        self.escape = as_flag(options.pop("escape", True), "escape")
        setup = thesis_setup(arm, tasks, constraints, **options)
        self.arm = arm
        self._set_tasks(setup.tasks)
        if solver is not None and not isinstance(solver, str):
            raise TypeError(f"solver must be a backend name (str), got {type(solver).__name__}")
        self.solver = default_solver() if solver is None else solver
        if self.solver != "daqp" or not daqp_installed():
            names = available_solvers()
            if self.solver not in names:
                raise ValueError(f"solver {self.solver!r} is not installed; available: {names}")
        self.K = as_gain(K, "K")
        self.damping = as_gain(damping, "damping")
        self.solver_options = dict(solver_options or {})
        self.guarantee = as_flag(guarantee, "guarantee")
        if isinstance(guarantee_passes, bool) or not isinstance(guarantee_passes, (int, np.integer)) \
                or guarantee_passes < 0:
            raise ValueError(f"guarantee_passes must be an integer >= 0, got {guarantee_passes!r}")
        self.guarantee_passes = int(guarantee_passes)
        self.soft_weight = as_gain(soft_weight, "soft_weight")
        self._set_constraints(setup)
        self.q_others = setup.q_others
        self.q_ref: np.ndarray | None = None
        self._dt: float | None = None              # the step being built (StepState.dt)
        self._t = 0.0                              # and when it starts (StepState.t)
        self._ahead: tuple | None = None    # (q_next, StepDistances, rows written, frames)
        self._ahead_version = -1            # the engine's pose_version when it was measured
        self._taken: tuple = (None, None, 0.0)     # the last step's (q, qdot, dt)
        self._check_rows: tuple = (0, None)        # the check's QP: (rows, task value)

    def _set_tasks(self, tasks: list[Task]) -> None:
        #: the tasks summed into the objective, with their stacked value's layout
        self.task_stack = TaskStack(tasks)
        #: the tasks (``task``: the first)
        self.tasks = self.task_stack.tasks
        self.task = self.tasks[0]
        #: the tasks' stacked value's length (sum of their dims)
        self.task_dim = self.task_stack.dim
        #: one fixed PoseTask: the objective in one compiled call (while its target stays)
        self._pose_only = len(self.tasks) == 1 and type(self.task) is PoseTask

    def swap_tasks(self, tasks: Sequence[Task]) -> None:
        """Replace the objective's tasks (an escape's path tracking, then the task back)."""
        self._set_tasks(list(tasks))

    def _set_constraints(self, setup: ControllerSetup) -> None:
        """The distance engine over the setup's families, the constraint families (checked:
        distinct names, known collision families, mu > d_safe), tables and solver arrays."""
        self.d_safe = setup.d_safe
        self.distances = DistanceEngine(self.arm, setup.families, setup.tol, setup.max_iter)
        rows = setup.constraints
        check_distinct([c.name for c in rows], "constraint families", "(rows are counted per name)")
        # a family name that matches none, or mu <= d_safe: pairs unguarded, silently: refused
        check_collision_families(rows, self.distances.families, setup.mu_names)
        self.constraints = rows
        self._mu_names, self._band_dt = setup.mu_names, None   # (dt: the band's check)
        #: which families the compiled path writes (and its tables); the others: ``rows``
        self.fast = fast = CompiledFamilies(self.arm, rows)
        self._collision_on = bool(fast.collision)
        for c in fast.kernel_collision:
            self.distances.set_row_gains(c.family, c.eta, c.d_safe, c.recovery)
        self._fixed_counts = np.zeros(4, dtype=np.int64)
        self._lim_ok: np.ndarray | None = None     # arm.joint_limits, when float64 contiguous
        self._no_speeds = np.zeros(self.arm.n)
        self._revolute = self.arm.kernel_arrays.revolute
        self._J6 = np.empty((6, self.arm.n))
        self._Jr6 = np.empty((6, self.arm.n))
        #: the solver arrays, two sets (the step's, and the check's at the next configuration)
        self.workspace = QPWorkspace(self.arm.n, fast.n_eq, fast.n_eq + self.distances.n_candidates)
        self._n = self.arm.n
        self._layout: tuple = (0, 0, {})          # the rows last written (row_ranges)
        self._py_counts: dict[str, int] | None = None
        self.rows_written = 0                      #: collision rows the last build wrote
        #: the families whose own distances each step's end is checked against
        self._measured_families = [c for c in fast.python if c.checks_distance]

    @property
    def collision_on(self) -> bool:
        """Whether any collision family writes rows (the guarantee and softening apply)."""
        return self._collision_on

    def __repr__(self) -> str:
        """A few lines: arm, task, solver, gains, each row family and its gains."""
        head = (f"QPController({self.arm.name!r}, task {type(self.task).__name__}, solver "
                f"{self.solver!r}, K {self.K:g}, damping {self.damping:g}, guarantee "
                f"{'on' if self.guarantee else 'off'})")
        return "\n".join([head] + self.fast.describe(self.constraints, self.distances.families))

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

    def check_configuration(self, q: Any, name: str = "q") -> np.ndarray:
        """q as a checked (n,) float array (a (1, n) row, as UAIBot users pass, is
        flattened); errors name ``name``."""
        q = self.arm.check_q(q, name)
        if q.shape == (1, self.arm.n):              # a row vector, as UAIBot users pass
            q = q.reshape(self.arm.n)
        if q.ndim != 1:
            raise ValueError(f"{name} must have shape ({self.arm.n},), got shape {q.shape}")
        return q

    def check_start(self, q: Any, name: str = "q0") -> np.ndarray:
        """:meth:`check_configuration` for a run's start (refused as ``as_start`` says)."""
        arm = self.arm
        return as_start(self.check_configuration(q, name), arm.joint_limits, arm.revolute, name)

    def step(self, q: Any, dt: float = 0.03, t: float = 0.0) -> StepResult:
        """One control step at configuration q (n,), for a step of ``dt`` s (what the
        guarantee checks the result over) at time ``t`` s (where a moving target is). The
        first call fixes the coupling offsets."""
        if self._ahead is not None and q is self._ahead[0]:
            self._ahead = None       # (next_configuration's array: it may have been modified)
        q = self.check_configuration(q)
        dt = as_gain(dt, "dt")
        t = as_gain(t, "t", allow_zero=True)
        if self.q_ref is None:
            self.reset(q)
        self.tasks_at(t, dt)
        return self._step(q, dt, t)

    # ------------------------------------------------------------------ the tasks
    def tasks_at(self, t: float, dt: float) -> None:
        """Every task's target at time t (s), the step being dt long; and dt is the step
        length the families read (``StepState.dt``)."""
        self._dt = dt
        self._t = t
        if dt != self._band_dt:                    # (a mu too thin for this dt: refused)
            check_mu_band(self.constraints, self.distances.families, dt, self._mu_names)
            self._band_dt = dt
        self.task_stack.at(t, dt)

    def set_step_length(self, dt: float | None) -> None:
        """The length (s) of the step being built, as the families read it (``StepState.dt``;
        None: not given)."""
        self._dt = dt

    def converged(self, r: np.ndarray) -> bool:
        """Every task's own test passes at r (stacked)."""
        return self.task_stack.converged(r)

    def target_done(self) -> bool:
        """Every task's target has stopped moving."""
        return self.task_stack.target_done()

    def task_errors(self, r: np.ndarray) -> dict[str, float]:
        """Each task's errors (:meth:`Task.errors`) at the stacked value r, keyed
        ``"<task name>:<error>"`` (e.g. ``"pose:position_m"``)."""
        return self.task_stack.errors(r)

    def task_error_series(self, rs: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
        """(T,) per task error over a run's task values rs (T of (task_dim,)), keyed as
        :meth:`task_errors`."""
        return self.task_stack.error_series(rs)

    # ------------------------------------------------------------------ the QP
    def build(self, q: Any, dt: float | None = None) -> QPProblem:
        """The QP of one step at q (n,), without solving it (to inspect or to solve elsewhere);
        ``dt``: the step's length the families may read (``StepState.dt``; None: not given).

        ``G``, ``h`` end with the rows of the bound families (joint limits, velocity limits:
        their own :meth:`Constraint.rows`), ``A``, ``b`` with the setup lock's; ``lb``,
        ``ub`` are what the solver gets for them: their intersection, clipped to the speed
        limits, 0 on locked joints."""
        q = self.check_configuration(q)
        self._dt = None if dt is None else as_gain(dt, "dt")
        if self.q_ref is None:
            self.reset(q)
        block = self.assemble(q)
        state = StepState(self.arm, q, self._frames, self.q_ref, block.distances, self._dt,
                          self._t)
        bounds = (self.fast.limits, self.fast.speeds, self.fast.lock)
        return self.workspace.problem(block.m, block.r, state, [c for c in bounds if c is not None])

    def assemble(self, q: np.ndarray, F: np.ndarray | None = None, measured: Any = None
                 ) -> ArmBlock:
        """Write this step's QP into the workspace (its objective, simple bounds and rows);
        returns the arm's :class:`ArmBlock`. ``F``: the frames (n+1, 4, 4) at q when the
        caller has them; ``measured``: the step's distances when the caller measured them and
        wrote their collision rows elsewhere (a cart's step: ``robots.cart_rows``), F then
        required."""
        m, r, dist = self._write(q, F, measured)
        return _new_tuple(ArmBlock, (m, r, self.row_counts(dist), dist))

    def row_counts(self, dist: Any) -> dict[str, int]:
        """Rows per family name of the QP last written (:meth:`assemble`), ``dist`` its
        distances: the fixed families', the collision families' and the Python families'."""
        counts = self.fast.counts_of(self._fixed_counts, dist)
        if self._py_counts:
            counts.update(self._py_counts)
        return counts

    def row_ranges(self) -> dict[str, tuple[int, int]]:
        """Where each family's rows lie among the rows of the QP last written (the coupling's,
        "collision rows", then each Python family's that has rows): name -> (first, end)."""
        fixed, written, python = self._layout
        ranges = {} if self.fast.coupling is None else {self.fast.coupling.name: (0, fixed)}
        ranges["collision rows"] = (fixed, fixed + written)
        ranges.update(python)
        return ranges

    def _write(self, q: np.ndarray, F: np.ndarray | None = None, measured: Any = None
               ) -> tuple[int, np.ndarray, Any]:
        """:meth:`assemble` without the counts: (rows, task value r, distances)."""
        arm = self.arm
        ws = self.workspace
        ahead, self._ahead = self._ahead, None
        if ahead is not None and (measured is not None or (
                ahead[0] is not q and ahead[0].tolist() != q.tolist())   # (same_vector's test)
                or self._ahead_version != self.distances.pose_version):
            ahead = None                   # another configuration, or an obstacle moved
        dist, written = None, 0
        if ahead is not None:
            # the guarantee measured this configuration last step: its frames, distances
            # and rows (written into the spare arrays: taken, and the rest written there)
            F, dist, written = ahead[3], ahead[1], ahead[2]
            ws.swap()
        elif F is None:
            F = arm.frames(q)
        self._frames = F                     # (n+1, 4, 4) at q: the step's kinematics, once
        task = self.task
        r = None
        if self._pose_only and not task.moving:
            # the thesis's case, in one compiled call
            r = np.empty(6)
            kernels.pose_objective(F, self._revolute, arm.htm_n_eef, task.target,
                                   self.K if task.gain is None else task.gain, task.weight,
                                   self.damping, task.eef_pose, self._J6, r, self._Jr6,
                                   ws.H, ws.f)
        fast = self.fast
        lim = arm.joint_limits
        if lim is not self._lim_ok:                 # (the dtype test costs 1 us: once per array)
            if lim.dtype == np.float64 and lim.flags.c_contiguous:
                self._lim_ok = lim
            else:
                lim = np.ascontiguousarray(lim, dtype=np.float64)
        # (the gains and speeds read each step, as a user may change them; inline: hot path)
        limits, coupling, speeds = fast.limits, fast.coupling, fast.speeds
        row = kernels.fixed_rows(q, self.q_ref, lim, limits.xi if limits is not None else 0.0,
                                 speeds.speeds(arm) if speeds is not None else self._no_speeds,
                                 fast.lock_joints, *fast.coupling_arrays,
                                 coupling.sigma if coupling is not None else 0.0, fast.flags,
                                 ws.bl, ws.bu, ws.C, ws.sense, self._fixed_counts)
        if measured is not None:
            dist = measured
        elif dist is None:
            dist = self.distances.compute_frames(F, ws.views)
            written = self.distances.n_rows_written
        self.rows_written = written
        if written and self._dt is not None and self.distances.has_moving:
            # rows against a moving obstacle: d' = n . (J qdot - v_obstacle)
            speeds = self.distances.obstacle_speeds(dist, self._dt)
            on = self.distances.has_rows(dist.candidates()[0])
            ws.bu[self._n + row:self._n + row + written] -= speeds[on]
        fixed, row = row, row + written
        state = None
        if r is None or fast.python:
            state = StepState(arm, q, F, self.q_ref, dist, self._dt, self._t)
        if r is None:
            r = self._objective(state)
        python: dict[str, tuple[int, int]] = {}
        self._py_counts = None
        if fast.python:
            self._py_counts = {}
            row = self._stack_python(state, row, self._py_counts, python)
        self._layout = (fixed, written, python)
        return row, r, dist

    def _objective(self, state: StepState) -> np.ndarray:
        """sum_i w_i ||J_i qdot + K_i r_i||^2 + damping ||qdot||^2 into the workspace's H, f;
        returns the tasks' stacked value."""
        ws = self.workspace
        rs = []
        for i, task in enumerate(self.tasks):
            r, Jr = task.evaluate_state(state)
            K = self.K if task.gain is None else task.gain
            # a moving target: ||J qdot + K r + r_t||^2, to follow it rather than lag it
            r_obj = r + task.feedforward() / K if task.moving else r
            kernels.objective(Jr, r_obj, K, task.weight, self.damping, ws.H, ws.f, i > 0)
            rs.append(r)
        return rs[0] if len(rs) == 1 else np.concatenate(rs)

    def collision_counts_into(self, counts: dict[str, int], dist: Any) -> None:
        """The rows of each collision family at the step's distances ``dist`` into
        ``counts``."""
        self.fast.collision_counts_into(counts, dist)

    def _stack_python(self, state: StepState, row: int, counts: dict[str, int],
                      ranges: dict[str, tuple[int, int]]) -> int:
        """Rows of the families without a compiled path, after the others."""
        n = self.arm.n
        for c in self.fast.python:
            rw = c.rows(state)
            k = len(rw)
            counts[c.name] = k
            if not k:
                continue
            if rw.G.shape != (k, n):
                raise ValueError(f"constraint {c.name!r}: G must have shape ({k}, {n}), got "
                                 f"{rw.G.shape}")
            ranges[c.name] = (row, row + k)
            row = self.workspace.append_rows(row, rw.G, rw.h, rw.equality)
        return row

    def describe_rows(self, dist: Any, rows: np.ndarray, excess: np.ndarray) -> tuple:
        """The pairs behind collision rows ``rows`` (indices among the rows the distance
        kernel wrote at ``dist``), each a dict (family, link, primitive, obstacle,
        obstacle_link, distance (m), excess (m/s): ``excess`` (rows,) indexed by row)."""
        return describe_collision_rows(self.distances, dist, rows, excess)

    # ------------------------------------------------------------------ one step
    def _step(self, q: np.ndarray, dt: float, t: float = 0.0) -> StepResult:
        self._dt = dt
        t0 = step_clock()
        moving = self.distances.has_moving
        if moving:
            self.distances.set_motion(t, dt)        # at their poses at t, moving to t + dt
        m, r, dist = self._write(q)
        t1 = step_clock()
        sol = self.workspace.solve(m, r, self.solver, self.solver_options)
        softened, violations = False, ()
        if not sol.found:
            sol, softened, violations = recover(self, sol, m, r, dist)
        t2 = step_clock()
        report = None
        x = sol.x
        if sol.found:
            if self.guarantee and self._measured_families:
                x, report = self._checked(q, dt, x, m, r, dist, softened, moving)
            elif self.guarantee and self._collision_on:
                x, report = self._guarantee(q, dt, x, m, r, dist, softened, moving)
            if report is not None and report.missed:  # (an obstacle the arm cannot outrun)
                softened, violations = True, tuple(violations) + report.missed
            if not self._collision_on and not moving:
                # no check measured the step's end: measured here (reported; the next build
                # takes it, as it takes the check's, so a build is its rows' alone: Table 2)
                q_next = q + x * dt
                end, F = self.distances.compute_q(q_next, self.workspace.spare[4])
                self._ahead = (q_next, end, self.distances.n_rows_written, F)
                self._ahead_version = self.distances.pose_version
        t3 = step_clock()
        self._taken = (q, x, dt)
        counts = self.row_counts(dist)
        return StepResult.of(x, r, self.converged(r), sol.found, sol.status,
                             sum(counts.values()), counts, dist.min_dist, t1 - t0, t2 - t1,
                             t3 - t2, report, softened, violations, dist)

    def next_configuration(self, q: np.ndarray, qdot: np.ndarray, dt: float) -> np.ndarray:
        """q + qdot dt (n,): the configuration after the step qdot (n,) from q (n,) over dt s;
        the check's own array when that step is the one it measured (the same values: the
        next :meth:`step_from` knows its distances by identity; read it, never write it)."""
        ahead, taken = self._ahead, self._taken
        if ahead is not None and taken[0] is q and taken[1] is qdot and taken[2] == dt:
            return ahead[0]              # (every check measures q + x dt of the x it returns)
        return q + qdot * dt

    def _checked(self, q: np.ndarray, dt: float, x: np.ndarray, m: int, r: np.ndarray,
                 dist: Any, softened: bool, moving: bool) -> tuple:
        """The guarantee on the solved step x: the families' own distances first (rows
        added), then the collision families', then the former again. Returns (x, report)."""
        report = None
        if self._measured_families:
            # a family's own distances: checked first (rows added), and again at the end
            x, m, added, alpha = self._check_measured(q, dt, x, m, r, softened)
        if self._collision_on:
            x, report = self._guarantee(q, dt, x, m, r, dist, softened, moving)
        if self._measured_families:
            x, _, more, frac = self._check_measured(q, dt, x, m, r, True)
            if frac < 1.0:
                self._ahead = None               # (the check measured a longer step)
            report = GuaranteeReport(0, added + more, alpha * frac, np.inf) if report is None \
                else replace(report, added=report.added + added + more,
                             alpha=report.alpha * alpha * frac)
        return x, report

    def _check_measured(self, q: np.ndarray, dt: float, x: np.ndarray, m: int, r: np.ndarray,
                        shorten_only: bool) -> tuple:
        """The step x checked against the distances the families measure themselves
        (``DistanceConstraint``; ``guarantee.enforce_measured``): rows added and re-solved
        (unless ``shorten_only``), then shortened. Returns (x, rows, rows added, fraction)."""
        arm, fams, ws = self.arm, self._measured_families, self.workspace
        start = StepState(arm, q, self._frames, self.q_ref, {}, dt, self._t)
        targets = np.concatenate([measured_targets(np.asarray(c.distance(start)[0], float),
                                                   c.d_safe) for c in fams])

        def measure(qn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            state = StepState(arm, qn, arm.frames(qn), self.q_ref, {}, dt, self._t + dt)
            out = [c.distance(state) for c in fams]
            return (np.concatenate([np.asarray(d, float).reshape(-1) for d, _ in out]),
                    np.vstack([np.asarray(g, float).reshape(-1, arm.n) for _, g in out]))

        rows = [m]

        def add_rows(G: np.ndarray, h: np.ndarray) -> QPSolution:
            rows[0] = ws.append_rows(rows[0], G, h)
            return self.workspace.solve(rows[0], r, self.solver, self.solver_options)

        passes = 0 if shorten_only else self.guarantee_passes
        x, added, frac = enforce_measured(measure, q, dt, x, targets, add_rows, passes)
        return x, rows[0], added, frac

    def _guarantee(self, q: np.ndarray, dt: float, x: np.ndarray, m: int, r: np.ndarray,
                   dist: Any, softened: bool, moving: bool) -> tuple:
        """The step x checked against the true distances at its end and along its path, and
        corrected (rows added and re-solved, or shortened): ``control.guarantee``."""
        ws = self.workspace
        self._check_rows = (m, r)
        # (a softened step is only shortened: its QP has no solution to add rows to)
        if moving:
            self.distances.place_moving(1.0)   # the step's end: where they will be
        x, report, ahead = enforce(self.distances, q, dt, x, dist, self._add_rows,
                                   0 if softened else self.guarantee_passes, ws.spare[4])
        self._ahead = ahead
        self._ahead_version = self.distances.pose_version
        if ahead[1].sweep_short == 0:
            return x, report          # its path certified by the check's own sweep
        # the whole straight path of the step, not only its end
        frac, meas = certify_path(self.distances, q, dt, x, (dist, self._frames),
                                  (ahead[1], ahead[3]), dist.d_cand, ws.spare[4])
        if moving and frac < 1.0:
            # among moving obstacles a shorter step is no safer (they keep coming while
            # the arm stays nearer): the step the check certified at its end is kept,
            # and the report says its path was not certified whole (the pieces'
            # measurements overwrote the check's arrays: measured again)
            q_next = q + x * dt
            end, F = self.distances.compute_q(q_next, ws.spare[4],
                                              (dist.d_cand, GUARANTEE_SLACK))
            self._ahead = (q_next, end, self.distances.n_rows_written, F)
            report = replace(report, path=False)
        elif frac < 1.0 or meas is not None:
            x = frac * x
            self._ahead = meas
            report = replace(report, alpha=report.alpha * frac)
        self._ahead_version = self.distances.pose_version
        return x, report

    def _add_rows(self, G: np.ndarray, h: np.ndarray) -> QPSolution:
        """The check's rows G qdot <= h appended to the step's QP, solved again."""
        m, r = self._check_rows
        m = self.workspace.append_rows(m, G, h)
        self._check_rows = (m, r)
        return self.workspace.solve(m, r, self.solver, self.solver_options)

    def step_from(self, q: np.ndarray, dt: float, t: float) -> StepResult:
        """One step from a checked configuration q (float (n,)), of ``dt`` s at time ``t`` s,
        without checking them (the run loop's path; :meth:`step` checks)."""
        self.tasks_at(t, dt)
        return self._step(q, dt, t)

    # ------------------------------------------------------------------ the loop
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
        q = self.check_start(q0, "q0").astype(np.float64).copy()
        limits = run_limits(dt, max_steps, stall_speed, stall_steps, progress_window,
                            progress_tol)
        self.reset(q)
        if self.escape and can_escape(self):
            esc = EscapeRun(self, q)
            return esc.result(*run_loop(esc, limits, progress), limits)
        sim = ArmRun(self, q)
        status, reason = run_loop(sim, limits, progress)
        return sim.record.result(status, reason, sim.steps, limits.dt, sim.q)

