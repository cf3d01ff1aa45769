"""The planning space of one arm: its independent joints, with the couplings exact.

A coupled joint f copies its leader l: q_f = delta_f + r q_l, delta_f measured at a reference
configuration (the run's start, as the controller's ``reset`` measures it). Setup joints may
be locked (the real robot's mode, ``lock_setup``): held at the reference. The planner then
works on x = q[joints] (k,), the joints that are neither coupled nor locked; every other
joint is an affine function of x, so a straight segment in x is a straight segment in q (the
path the controller and the path check follow), and a segment between two configurations
inside the joint limits stays inside them (a box is convex).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["JointSpace"]

#: Metres of a prismatic joint that weigh as one radian in the planner's metric (about the
#: lever of the da Vinci's arms: one radian swings the instrument by some 25 cm).
PRISMATIC_SCALE = 0.25
#: Half-width, rad, of the sampling box about the start and goals of a revolute joint whose
#: limits are wider (the model's +-4 pi joints: a turn more reaches no new pose).
REVOLUTE_SPAN = np.pi


class JointSpace:
    """The independent joints of ``arm`` at the reference configuration ``q_ref`` (n,).

    Args:
        arm: a Manipulator (``couplings``, ``setup_joints``, ``joint_limits``).
        q_ref: (n,) the configuration the couplings' offsets and the locked joints are
            taken from.
        lock_setup: hold the setup joints at ``q_ref``.

    Attributes:
        joints: (k,) the planned joints' indices in q.
        lo, hi: (k,) their limits, narrowed so that every follower stays within its own.
        weights: (k,) the metric's weight per planned joint (1 per radian,
            1 / PRISMATIC_SCALE per metre).
    """

    def __init__(self, arm: Any, q_ref: Any, lock_setup: bool = False) -> None:
        if not isinstance(lock_setup, (bool, np.bool_)):
            raise TypeError(f"lock_setup must be True or False, got {lock_setup!r}")
        q_ref = arm.check_q(q_ref, "q_ref")
        if q_ref.ndim != 1:
            raise ValueError(f"q_ref must have shape ({arm.n},), got shape {q_ref.shape}")
        self.arm = arm
        self.n = arm.n
        self.q_ref = q_ref.astype(np.float64).copy()
        followers = {int(c.follower) for c in arm.couplings}
        locked = {int(j) for j in arm.setup_joints} if lock_setup else set()
        self.lock_setup = bool(lock_setup)
        self.joints = np.array([j for j in range(arm.n) if j not in followers | locked],
                               dtype=np.int64)
        k = len(self.joints)
        if k == 0:
            raise ValueError("the arm has no joint left to plan (all coupled or locked)")
        # q = base + M x: fixed part and the map of the planned joints
        col = {int(j): i for i, j in enumerate(self.joints)}
        self.base = self.q_ref.copy()
        self.M = np.zeros((arm.n, k))
        for j, i in col.items():
            self.base[j] = 0.0
            self.M[j, i] = 1.0
        for c in arm.couplings:
            f, l, r = int(c.follower), int(c.leader), float(c.ratio)
            delta = self.q_ref[f] - r * self.q_ref[l]
            if l in col:
                self.base[f] = delta
                self.M[f, col[l]] = r
            else:                       # a locked leader: the follower is locked too
                self.base[f] = self.q_ref[f]
        lim = np.asarray(arm.joint_limits, dtype=np.float64)
        lo, hi = lim[self.joints, 0].copy(), lim[self.joints, 1].copy()
        for f in range(arm.n):          # followers: base_f + r x_i within [lo_f, hi_f]
            nz = np.flatnonzero(self.M[f])
            if f in col or len(nz) != 1:
                continue
            i, r = int(nz[0]), self.M[f, nz[0]]
            a, b = (lim[f, 0] - self.base[f]) / r, (lim[f, 1] - self.base[f]) / r
            lo[i], hi[i] = max(lo[i], min(a, b)), min(hi[i], max(a, b))
        self.lo, self.hi = lo, hi
        self.limits = lim
        rev = np.asarray(arm.kernel_arrays.revolute, dtype=bool)[self.joints]
        self.revolute = rev
        self.weights = np.where(rev, 1.0, 1.0 / PRISMATIC_SCALE)

    @property
    def k(self) -> int:
        """How many joints are planned."""
        return int(len(self.joints))

    def full(self, x: np.ndarray) -> np.ndarray:
        """(n,) the configuration of planned joints x (k,) (couplings exact, locked joints
        at the reference); (B, n) for x (B, k)."""
        return self.base + x @ self.M.T

    def reduce(self, q: Any) -> np.ndarray:
        """(k,) the planned joints of q (n,) (or (B, k) of (B, n))."""
        return np.asarray(q, dtype=np.float64)[..., self.joints]

    def follows(self, q: Any, tol: float = 1e-9) -> bool:
        """Whether q (n,) honours the couplings and the locked joints (within ``tol``)."""
        q = np.asarray(q, dtype=np.float64)
        return bool(np.max(np.abs(self.full(self.reduce(q)) - q)) <= tol)

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether q (n,) lies inside every joint's limits (inclusive)."""
        return bool(np.all(q >= self.limits[:, 0]) and np.all(q <= self.limits[:, 1]))

    def distance(self, xa: np.ndarray, xb: np.ndarray) -> float:
        """The planner's metric: the weighted Euclidean norm of xb - xa."""
        d = (np.asarray(xb) - np.asarray(xa)) * self.weights
        return float(np.sqrt(d @ d))

    def sampling_box(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo (k,), hi (k,)) of the box the planner samples: the joint limits, with the
        revolute joints narrowed to within REVOLUTE_SPAN of the configurations ``xs``
        (m, k) (the start and the goals)."""
        xs = np.atleast_2d(np.asarray(xs, dtype=np.float64))
        lo = np.where(self.revolute, np.maximum(self.lo, xs.min(axis=0) - REVOLUTE_SPAN),
                      self.lo)
        hi = np.where(self.revolute, np.minimum(self.hi, xs.max(axis=0) + REVOLUTE_SPAN),
                      self.hi)
        return lo, np.maximum(hi, lo)
