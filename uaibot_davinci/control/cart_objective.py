"""Every arm's objective and fixed rows of a cart's step in one compiled call.

Each arm's :class:`~.controller.QPController` writes its objective block and its bounds and
equalities in two compiled calls of its own plus their Python around them; for four arms
that is most of a step's build. When every arm is the common case (one fixed pose task, or
none, and only the compiled constraint families) :class:`CartObjective` writes the same
numbers (``control.kernels.cart_objective_rows``: the same kernels, arm after arm) straight
into the stacked QP, and the arms' coupling equalities into one block of rows. Anything
else (several tasks, a moving target, a user's constraint family) keeps each arm's own
path.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import Any, Iterator, Sequence

import numpy as np

from .._lazy import LazyModule
from .tasks import NoTask, PoseTask
from .workspace import ArmBlock

kernels = LazyModule("uaibot_davinci.control.kernels")

__all__ = ["CartObjective", "FusedParts"]

_NO_TASK = np.zeros(0)            # the value of an arm without a task
_new_tuple = tuple.__new__


def _fast(c: Any) -> bool:
    """Whether controller c is the common case the fused call covers."""
    if len(c.tasks) != 1 or c.fast.python:
        return False
    t = c.tasks[0]
    return type(t) is NoTask or (type(t) is PoseTask and not t.moving)


class CartObjective:
    """The fused build of a cart's arms (see the module), or None from :meth:`make` when some
    arm is not the common case.

    Args:
        controllers: one QPController per arm (their ``fast`` tables: ``control.dispatch``).
        cols: (K,) each arm's first column in the stacked x.
    """

    @classmethod
    def make(cls, controllers: Sequence[Any], cols: np.ndarray) -> "CartObjective | None":
        return cls(controllers, cols) if all(_fast(c) for c in controllers) else None

    def __init__(self, controllers: Sequence[Any], cols: np.ndarray) -> None:
        self.controllers = list(controllers)
        arms = [c.arm for c in self.controllers]
        K = len(arms)
        n = np.array([a.n for a in arms], dtype=np.int64)
        nm = int(n.max())
        self.cols = np.ascontiguousarray(cols, dtype=np.int64)
        self.n = n
        self.pose = np.array([type(c.tasks[0]) is PoseTask for c in self.controllers])
        #: the same, a list (read per arm from Python)
        self.pose_list = self.pose.tolist()
        self.eef = np.zeros((K, 4, 4))
        self.target = np.zeros((K, 4, 4))
        self.gain = np.zeros(K)
        self.weight = np.zeros(K)
        self.damping = float(self.controllers[0].damping)
        if any(c.damping != self.damping for c in self.controllers):
            raise ValueError("the arms must share damping")
        self.T = np.zeros((K, 4, 4))
        self.J6 = np.zeros((K, 6, nm))
        self.Jr6 = np.zeros((K, 6, nm))
        self.q = np.zeros((K, nm))
        #: where each arm's joints, one arm after the other, lie in ``q`` (flat)
        self._q_index = np.concatenate([k * nm + np.arange(nk) for k, nk in enumerate(n.tolist())])
        self.q_ref = np.zeros((K, nm))
        self.lim = np.zeros((K, nm, 2))
        self.v = np.zeros((K, nm))
        self.xi = np.array([c.fast.xi for c in self.controllers])
        self.sigma = np.array([c.fast.sigma for c in self.controllers])
        self.flags = np.array([c.fast.flags for c in self.controllers], dtype=np.bool_)
        locks = [c.fast.lock_joints for c in self.controllers]
        coup = [c.fast.coupling_arrays for c in self.controllers]
        ml, mc = max(max(len(x) for x in locks), 1), max(max(len(x[0]) for x in coup), 1)
        self.lock = np.zeros((K, ml), dtype=np.int64)
        self.n_lock = np.array([len(x) for x in locks], dtype=np.int64)
        self.follower = np.zeros((K, mc), dtype=np.int64)
        self.leader = np.zeros((K, mc), dtype=np.int64)
        self.ratio = np.zeros((K, mc))
        self.n_coup = np.array([len(x[0]) for x in coup], dtype=np.int64)
        for k, (lk, (fo, le, ra)) in enumerate(zip(locks, coup)):
            self.lock[k, :len(lk)] = lk
            self.follower[k, :len(fo)], self.leader[k, :len(le)] = fo, le
            self.ratio[k, :len(ra)] = ra
        # work arrays of each arm's fixed rows (simple bounds, then its equalities)
        self.bl_k = np.zeros((K, nm + mc))
        self.bu_k = np.zeros((K, nm + mc))
        self.sense_k = np.zeros((K, nm + mc), dtype=np.int32)
        self.C_k = np.zeros((K, mc, nm))
        self.counts = np.zeros((K, 4), dtype=np.int64)
        #: the arms' equalities, one block of rows (each on its arm's columns)
        E = K * mc
        self.C_eq = np.zeros((E, nm))
        self.row_arm = np.zeros(E, dtype=np.int64)
        self.bu_eq = np.zeros(E)
        self.bl_eq = np.zeros(E)
        self.sense_eq = np.zeros(E, dtype=np.int32)
        # per arm: which rows each family stands for (:meth:`row_counts`): (name, index
        # into the arm's fixed counts (4,), then its engine's family counts, then a 0)
        self._count_plan = []
        for c in self.controllers:
            names = c.distances.names
            plan = [(f.name, j) for j, f in enumerate(c.fast.fixed) if f is not None]
            plan += [(f.name, 4 + names.index(f.name) if f.name in names else 4 + len(names))
                     for f in c.fast.collision]
            self._count_plan.append(plan)
        #: the kernel's arguments that stay the same objects from step to step
        self._fixed = (self.n, self.cols, self.pose, self.eef, self.target, self.gain,
                       self.weight, self.damping, self.T, self.J6, self.Jr6, self._q_index,
                       self.q, self.q_ref, self.lim, self.xi, self.v, self.lock, self.n_lock,
                       self.follower, self.leader, self.ratio, self.n_coup, self.sigma,
                       self.flags, self.bl_k, self.bu_k, self.sense_k, self.C_k, self.C_eq,
                       self.row_arm, self.bu_eq, self.bl_eq, self.sense_eq, self.counts)
        # per arm: (controller, pose task?, the views _refresh copies into), made once
        self._refresh_views = [
            (c, bool(self.pose[k]), self.target[k], self.eef[k], self.lim[k, :a.n],
             self.v[k, :a.n], self.q_ref[k, :a.n]) for k, (c, a) in
            enumerate(zip(self.controllers, arms))]

    def _refresh(self) -> None:
        """Copy what an arm, its task or its controller may have changed since the last step,
        as each arm's own path reads it every step (a user may edit a target or a limit in
        place): the target, the end-effector pose, q_ref, the joint and speed limits and the
        gains."""
        gains, weights = [], []
        for c, pose, target, eef, lim, v, q_ref in self._refresh_views:
            arm, task = c.arm, c.tasks[0]
            if pose:
                target[...] = task.target
            eef[...] = arm.htm_n_eef
            lim[...] = arm.joint_limits
            speeds = c.fast.speeds
            if speeds is not None:                       # (else zeros, unread)
                v[...] = speeds.speeds(arm)
            q_ref[...] = c.q_ref
            gains.append(c.K if task.gain is None else task.gain)
            weights.append(task.weight)
        self.gain[:] = gains
        self.weight[:] = weights

    def row_counts(self, family_counts: Sequence[list], fixed: list | None = None
                   ) -> list[dict[str, int]]:
        """Per arm, its families' rows by name, as each arm's controller counts them
        (``CompiledFamilies.counts_into`` then ``collision_counts_into``), from the last
        :meth:`write` (or ``fixed``: its counts (K, 4) as a list, taken then) and
        ``family_counts``: per arm its engine's rows per family (the step's measurement, in
        the engine's family order)."""
        fixed = self.counts.tolist() if fixed is None else fixed
        return [{name: vals[i] for name, i in plan} for plan, vals in
                zip(self._count_plan, [f + c + [0] for f, c in zip(fixed, family_counts)])]

    def write(self, qs: Sequence[np.ndarray], F: np.ndarray, revolute: np.ndarray, H: np.ndarray,
              f: np.ndarray, bl_x: np.ndarray, bu_x: np.ndarray, sense_x: np.ndarray,
              q_all: np.ndarray | None = None) -> tuple[int, np.ndarray]:
        """Write the step at configurations ``qs`` (the frames ``F`` (K, n_max + 1, 4, 4),
        ``revolute`` (K, n_max) padded as the cart's) into the stacked H, f and simple
        bounds (``bl_x``, ``bu_x``, ``sense_x``: their first N entries), and the arms'
        equalities into the block; returns (its rows, the pose tasks' values (K, 6)). ``q_all``: the same configurations one arm after the other, when the
        caller has them already."""
        self._refresh()
        r = np.zeros((len(qs), 6))
        rows = kernels.cart_objective_rows(
            F, revolute, r, np.concatenate(qs) if q_all is None else q_all, H, f, bl_x, bu_x,
            sense_x, *self._fixed)
        return rows, r


class FusedParts(SequenceABC):
    """Per arm the step's :class:`~.workspace.ArmBlock` ``(0, r, counts, distances)`` of a
    fused build (:meth:`CartObjective.write`), made when first read: the step itself reads
    them only where a check falls short; its result reads them all.

    Args:
        objective: the :class:`CartObjective` that wrote the step (its counts are taken
            now: the next write overwrites them).
        r: (K, 6) the pose tasks' values it returned.
        measured: the step's ``robots.cart_rows.CartStep`` (its ``family_counts`` and
            ``distances``).
    """

    __slots__ = ("_objective", "_r", "_measured", "_fixed", "_blocks")

    def __init__(self, objective: CartObjective, r: np.ndarray, measured: Any) -> None:
        self._objective, self._r, self._measured = objective, r, measured
        self._fixed = objective.counts.tolist()
        self._blocks: list | None = None

    def _built(self) -> list:
        blocks = self._blocks
        if blocks is None:
            fu, r, meas = self._objective, self._r, self._measured
            # (an ArmBlock built without its generated __new__: 0.3 us sooner per arm)
            blocks = self._blocks = [
                _new_tuple(ArmBlock, (0, r[k] if pose else _NO_TASK, counts, dist))
                for k, (pose, counts, dist) in enumerate(zip(
                    fu.pose_list, fu.row_counts(meas.family_counts, self._fixed),
                    meas.distances))]
        return blocks

    def __getitem__(self, k: Any) -> Any:
        return self._built()[k]

    def __len__(self) -> int:
        return len(self._objective.pose_list)

    def __iter__(self) -> Iterator:
        return iter(self._built())
