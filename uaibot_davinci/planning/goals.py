"""Goal configurations: inverse kinematics of a target pose from several seeds, each validated.

Damped least squares on the planned joints x of a :class:`~.space.JointSpace` (the couplings
exact, locked joints held): with the tool's pose error e (6,) = (p_target - p, the rotation
vector of R_target R^T) and the geometric Jacobian J (6, n) mapped to x (J M, M = dq/dx),

    dx = (J M)^T ((J M) (J M)^T + lambda^2 I)^-1 e,

clipped to a step and to the joint limits, until the tool is within ``pos_tol`` and
``ang_tol`` of the target. Each converged configuration is then checked by the
:class:`~.checker.PathChecker` (limits, every controlled pair at its target, the margin; when
no configuration keeps the margin, those that keep d_safe are accepted without it). The
answer says which seeds converged, which were valid, and, when none is valid, that the target
pose is blocked and how close the best attempt came (its smallest clearance over d_safe).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._lazy import LazyModule
from ..validation import as_gain, as_htm

__all__ = ["GoalSet", "goal_configurations", "pose_error"]

#: The longest step of the solver, in the planner's metric.
STEP_MAX = 0.5
#: Weight of the orientation error against the position's, m per rad.
W_ANG = 0.1

#: the compiled solver, imported on first use
kernels = LazyModule("uaibot_davinci.planning.kernels")


@dataclass
class GoalSet:
    """What :func:`goal_configurations` found.

    Attributes:
        configs: (g, n) valid goal configurations (whole q), the first the closest to the
            start in the planner's metric.
        reason: "" when any is valid; "target pose is blocked" when some converged but every
            one collides; "target pose is unreachable" when none converged.
        converged: how many seeds reached the pose.
        tried: how many seeds were tried.
        best_error: (position m, angle rad) of the attempt closest to the pose.
        best_clearance: smallest (distance - d_safe) over the pairs of the best converged
            attempt that collides, m (None when none collided).
        time: seconds spent.
    """

    configs: np.ndarray
    reason: str
    converged: int
    tried: int
    best_error: tuple[float, float]
    best_clearance: float | None
    time: float = 0.0
    x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def found(self) -> bool:
        """Whether any valid goal configuration was found."""
        return len(self.configs) > 0

    def __repr__(self) -> str:
        what = f"{len(self.configs)} valid" if self.found else self.reason
        extra = "" if self.best_clearance is None else \
            f", best blocked attempt {1e3 * self.best_clearance:+.2f} mm from d_safe"
        return (f"GoalSet({what}; {self.converged} of {self.tried} seeds reached the pose, "
                f"best {1e3 * self.best_error[0]:.3g} mm / {np.degrees(self.best_error[1]):.3g}"
                f" deg{extra}; {1e3 * self.time:.1f} ms)")


def pose_error(T: np.ndarray, target: np.ndarray, position_only: bool = False) -> np.ndarray:
    """(6,) or (3,) the error that takes the pose T (4, 4) to ``target``: the position
    difference and the rotation vector of target R^T."""
    e = target[:3, 3] - T[:3, 3]
    if position_only:
        return e
    R = target[:3, :3] @ T[:3, :3].T
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.linalg.norm(v)
    ang = np.arccos(c)
    if s < 1e-12:
        if c > 0.0:
            w = 0.5 * v
        else:                          # a half turn: the axis from R + I
            k = int(np.argmax(np.diag(R)))
            axis = (R[:, k] + np.eye(3)[:, k])
            w = np.pi * axis / np.linalg.norm(axis)
    else:
        w = ang * v / s
    return np.concatenate([e, w])


def _solve(arm: Any, space: Any, x: np.ndarray, target: np.ndarray, position_only: bool,
           iters: int, damping: float, pos_tol: float, ang_tol: float
           ) -> tuple[np.ndarray, float, float]:
    """The position first, then (unless ``position_only``) the whole pose, from x
    (``planning.kernels.lm_solve``; orientation weighted by W_ANG m/rad, so that it does not
    settle the orientation far from the position); returns (x, position error, angle
    error)."""
    theta, d, ca, sa, a, rev, base = arm.kernel_arrays.dh
    x = np.array(x, dtype=np.float64)
    args = (theta, d, ca, sa, a, rev, base, np.ascontiguousarray(arm.htm_n_eef), space.base,
            np.ascontiguousarray(space.M), x, target, space.lo, space.hi, space.weights)
    pe, ae = kernels.lm_solve(*args, True, iters, damping, STEP_MAX, max(pos_tol, 1e-3),
                              ang_tol, 1.0)
    if not position_only:
        pe, ae = kernels.lm_solve(*args, False, iters, damping, STEP_MAX, pos_tol, ang_tol,
                                  W_ANG)
    return x, pe, ae


def goal_configurations(checker: Any, target: Any, seeds: int = 16, n_goals: int = 3,
                        rng: Any = None, position_only: bool = False, iters: int = 60,
                        damping: float = 0.01, pos_tol: float = 1e-4,
                        ang_tol: float = 1e-3) -> GoalSet:
    """Valid configurations of the checker's arm (in its current space: ``reset`` first)
    that put the tool at ``target`` (4, 4).

    Seeds: the start (the space's reference), then uniform draws in the planner's sampling
    box (``rng``: a numpy Generator or a seed; default seed 0), until ``n_goals`` valid goals
    or ``seeds`` seeds. ``position_only``: reach the position, any orientation.
    """
    import time

    t0 = time.perf_counter()
    target = as_htm(target, "target")
    for name, v in (("seeds", seeds), ("n_goals", n_goals), ("iters", iters)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    damping = as_gain(damping, "damping")
    pos_tol, ang_tol = as_gain(pos_tol, "pos_tol"), as_gain(ang_tol, "ang_tol")
    rng = np.random.default_rng(0 if rng is None else rng)
    space = checker.space
    if space is None:
        raise RuntimeError("call checker.reset(q_start) first")
    arm = checker.arm
    x0 = space.reduce(space.q_ref)
    lo, hi = space.sampling_box(x0[None])
    found: list[np.ndarray] = []
    tight: list[np.ndarray] = []           # valid but for the margin
    best_err = (np.inf, np.inf)
    best_clear = None
    converged = tried = 0
    for s in range(int(seeds)):
        seed = x0.copy() if s == 0 else rng.uniform(lo, hi)
        x, pe, ae = _solve(arm, space, seed, target, position_only, int(iters), damping,
                           pos_tol, ang_tol)
        tried += 1
        if pe + ae < best_err[0] + best_err[1]:
            best_err = (pe, ae)
        if not (pe < pos_tol and ae < ang_tol):
            continue
        converged += 1
        if any(space.distance(x, g) < 1e-3 for g in found):
            continue
        if checker.state_valid(x):
            found.append(x)
            if len(found) >= n_goals:
                break
        else:
            c = checker.clearance(x)
            best_clear = c if best_clear is None else max(best_clear, c)
            if c >= 0.0:
                tight.append(x)
    if not found:          # none with the margin: those that keep d_safe, without it
        found = [x for x in tight if checker.accept(x)][:n_goals]
        best_clear = None if found else best_clear
    found.sort(key=lambda g: space.distance(x0, g))
    X = np.array(found).reshape(len(found), space.k)
    reason = "" if found else ("target pose is blocked" if converged else
                               "target pose is unreachable")
    return GoalSet(space.full(X) if len(X) else np.zeros((0, space.n)), reason, converged,
                   tried, best_err, best_clear, time.perf_counter() - t0, X)
