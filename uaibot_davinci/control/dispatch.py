"""Which constraint families of a controller the compiled path writes, and its tables.

A family reaches the compiled path by what it declares (:meth:`Constraint.compiled_family`):
collision rows of one of the engine's pair families are written by the distance kernel;
joint limits and speed limits become simple bounds, the setup lock equal bounds, the
couplings equality rows, all in one call (``control.kernels.fixed_rows``). Every other family
(a user's, or a subclass that redefines ``rows``) is stacked from its ``rows``, after them.
Both controllers read these tables (``QPController.fast``; ``control.cart_objective`` packs
the arms' into one call).
"""

from __future__ import annotations

from operator import itemgetter
from typing import Callable, Sequence

import numpy as np

from ..robots.manipulator import Manipulator
from .constraints import CollisionRows, Constraint, CouplingRows, JointLimitRows, VelocityLimits

__all__ = ["CompiledFamilies", "check_distinct"]


def _picker(idx: list[int]) -> Callable[[list], tuple]:
    """A function of a list that returns its items at ``idx``, as a tuple."""
    if len(idx) == 1:
        i = idx[0]
        return lambda v: (v[i],)
    return itemgetter(*idx) if idx else (lambda v: ())


def check_distinct(names: list[str], what: str, why: str) -> None:
    """ValueError when two of ``names`` are equal (they key the results)."""
    for nm in names:
        if names.count(nm) > 1:
            raise ValueError(f"two {what} are named {nm!r}: give each a distinct name {why}")


class CompiledFamilies:
    """The compiled path's families of one controller (see the module).

    Args:
        arm: the controller's arm. constraints: its families, in order.

    Attributes:
        collision: every collision family (their rows are the ones a softened step gives
            way on); kernel_collision: those the distance kernel writes.
        limits, speeds, lock, coupling: the fixed families (None when absent).
        python: every other family, stacked from its ``rows``.
        flags: (4,) which of limits, speeds, lock, coupling are present (the kernel's order).
        lock_joints: (s,) the setup joints; coupling_arrays: (follower, leader, ratio) of the
            arm's couplings; n_eq: the equality rows they write.
    """

    def __init__(self, arm: Manipulator, constraints: Sequence[Constraint]) -> None:
        self.arm = arm
        self.collision = [c for c in constraints if isinstance(c, CollisionRows)]
        self.kernel_collision: list[CollisionRows] = []
        self.limits: JointLimitRows | None = None
        self.speeds: VelocityLimits | None = None
        self.lock: Constraint | None = None
        self.coupling: CouplingRows | None = None
        self.python: list[Constraint] = []
        for c in constraints:
            kind = c.compiled_family()
            if kind == "collision":
                self.kernel_collision.append(c)  # type: ignore[arg-type]
            elif kind == "joint_limits":
                self.limits = c                # type: ignore[assignment]
            elif kind == "velocity_limits":
                self.speeds = c                # type: ignore[assignment]
            elif kind == "coupling":
                self.coupling = c              # type: ignore[assignment]
            elif kind == "setup_lock":
                self.lock = c                  # a simple bound lb = ub = 0 per setup joint
            else:
                self.python.append(c)
        cp = arm.couplings
        self.coupling_arrays = (np.array([c.follower for c in cp], dtype=np.int64),
                                np.array([c.leader for c in cp], dtype=np.int64),
                                np.array([c.ratio for c in cp], dtype=np.float64))
        self.n_eq = len(cp) if self.coupling is not None else 0
        self.lock_joints = np.ascontiguousarray(arm.setup_joints, dtype=np.int64)
        #: the fixed rows' kernel's families, in its order
        self.fixed = (self.limits, self.speeds, self.lock, self.coupling)
        self.flags = np.array([c is not None for c in self.fixed], dtype=np.bool_)
        self._no_speeds = np.zeros(arm.n)
        # (the names the per-step counts are keyed by, looked up once)
        self._fixed_named = [(i, c.name) for i, c in enumerate(self.fixed) if c is not None]
        self._collision_names = [c.name for c in self.collision]
        self._count_names = tuple([nm for _, nm in self._fixed_named] + self._collision_names)
        self._pick: Callable[[list], tuple] | None = None
        self._pick_for: tuple = ()

    def describe(self, constraints: Sequence[Constraint], families: Sequence) -> list[str]:
        """A line per constraint family (its gains; a collision family's d_safe and mu, from
        the engine's pair ``families``), and one naming the pair families without rows."""
        fams = {f.name: f for f in families}
        lines = []
        for c in constraints:
            gains = [f"{k} {getattr(c, k):g}" for k in ("eta", "xi", "sigma")
                     if isinstance(getattr(c, k, None), (int, float))]
            if c in self.collision:
                gains.append(f"d_safe {c.d_safe:g} m")        # type: ignore[attr-defined]
                fam = fams.get(c.name)
                if fam is not None:
                    gains.append(f"mu {fam.mu:g} m")
            lines.append(f"  {c.name}" + (f": {', '.join(gains)}" if gains else ""))
        rowless = [n for n in fams if n not in {c.name for c in self.collision}]
        if rowless:
            lines.append(f"  measured, no rows: {', '.join(rowless)}")
        return lines

    @property
    def xi(self) -> float:
        """The joint limits' gain (0 without them)."""
        return self.limits.xi if self.limits is not None else 0.0

    @property
    def sigma(self) -> float:
        """The couplings' gain (0 without them)."""
        return self.coupling.sigma if self.coupling is not None else 0.0

    def speed_limits(self) -> np.ndarray:
        """(n,) the speed limits the fixed rows apply (zeros, unread, without them)."""
        return self.speeds.speeds(self.arm) if self.speeds is not None else self._no_speeds

    def counts_into(self, counts: dict[str, int], fixed: np.ndarray) -> None:
        """The rows the fixed families stand for (``fixed`` (4,): limits, speeds, lock,
        coupling, as ``kernels.fixed_rows`` counts them) into ``counts`` by name."""
        k = fixed.tolist()
        for i, name in self._fixed_named:
            counts[name] = k[i]

    def counts_of(self, fixed: np.ndarray, dist: object) -> dict[str, int]:
        """Rows per family name: the fixed families' (``fixed`` (4,), as in
        :meth:`counts_into`), then the collision families' at the step's distances ``dist``
        (a StepDistances; as :meth:`collision_counts_into` writes them, in the same order)."""
        names = dist.family_names                         # type: ignore[attr-defined]
        if names is not self._pick_for:
            # where each count sits in [fixed (4) | the distances' families | 0]
            at = {nm: 4 + i for i, nm in enumerate(names)}
            idx = [i for i, _ in self._fixed_named] + [at.get(nm, 4 + len(names))
                                                       for nm in self._collision_names]
            self._pick = _picker(idx)
            self._pick_for = names
        vals = fixed.tolist()
        vals += dist.family_counts                        # type: ignore[attr-defined]
        vals.append(0)
        return dict(zip(self._count_names, self._pick(vals)))  # type: ignore[misc]

    def collision_counts_into(self, counts: dict[str, int], dist: object) -> None:
        """The rows of each collision family at the step's distances into ``counts``."""
        by_family = dist.counts                           # type: ignore[attr-defined]
        for name in self._collision_names:
            counts[name] = by_family.get(name, 0)
