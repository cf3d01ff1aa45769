"""Tasks: what the controller drives to zero. Each task gives its value r and Jacobian J_r.

The controller's objective is ||J_r qdot + K_r r||^2 (thesis 2.2), so a task only has to say
how its error depends on the joints. Tasks read precomputed frames (the arm's ``frames(q)``)
so that several tasks and constraint families share one forward-kinematics call per step.

- :class:`PoseTask`: thesis (3.1)-(3.2), target position and the three target axes.
- :class:`PositionTask`: the end-effector position only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..robots.chain import cross_rows
from ..robots.manipulator import Manipulator
from ..validation import as_htm, as_vector

__all__ = ["Task", "PoseTask", "PositionTask"]


class Task(ABC):
    """A task function r(q) with Jacobian dr/dq, evaluated from the arm's frames."""

    #: Number of rows of r.
    dim: int

    @abstractmethod
    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value (dim,) and Jacobian (dim, n) at the configuration whose frames are F (n+1, 4, 4)."""

    @abstractmethod
    def converged(self, r: np.ndarray) -> bool:
        """Whether the task is done for value r."""

    def value(self, arm: Manipulator, q: Any) -> np.ndarray:
        """r (dim,) at configuration q (n,)."""
        return self.evaluate(arm, arm.frames(arm.check_q(q)))[0]

    def jacobian(self, arm: Manipulator, q: Any) -> np.ndarray:
        """J_r (dim, n) at configuration q (n,)."""
        return self.evaluate(arm, arm.frames(arm.check_q(q)))[1]


class PoseTask(Task):
    """Reach a target pose: r = [p_e - p_tg; 1 - x_tg.x_e; 1 - y_tg.y_e; 1 - z_tg.z_e] (3.1).

    Jacobian (3.2): [J_v; x_tg^T S(x_e) J_w; y_tg^T S(y_e) J_w; z_tg^T S(z_e) J_w].

    Args:
        target: (4, 4) target pose in the world.
        pos_tol: converged when every |position error| is below this (m; thesis 5e-4).
        ang_tol: and every axis misalignment arccos(1 - r_i) is below this (rad; thesis 5 deg).
    """

    dim = 6

    def __init__(self, target: Any, pos_tol: float = 5e-4, ang_tol: float = np.deg2rad(5.0)) -> None:
        self.target = as_htm(target, "target")
        self.pos_tol = float(pos_tol)
        self.ang_tol = float(ang_tol)

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T, J = arm.eef_jacobian_from_frames(F)
        Rt, Re = self.target[:3, :3], T[:3, :3]
        r = np.empty(6)
        r[:3] = T[:3, 3] - self.target[:3, 3]
        r[3:] = 1.0 - np.einsum("ij,ij->j", Rt, Re)
        # row i: a_tg^T S(a_e) J_w = (a_tg x a_e)^T J_w  (scalar triple product)
        rows = cross_rows(Rt.T, Re.T)  # (3, 3): row i = a_tg,i x a_e,i
        Jr = np.empty((6, arm.n))
        Jr[:3] = J[:3]
        Jr[3:] = rows @ J[3:]
        return r, Jr

    def converged(self, r: np.ndarray) -> bool:
        ang = np.arccos(np.clip(1.0 - r[3:], -1.0, 1.0))
        return bool(np.max(np.abs(r[:3])) < self.pos_tol and np.max(ang) < self.ang_tol)


class PositionTask(Task):
    """Reach a target position (3,) with the end effector: r = p_e - p_tg."""

    dim = 3

    def __init__(self, target: Any, pos_tol: float = 5e-4) -> None:
        target = np.asarray(target, dtype=np.float64)
        self.target = as_htm(target, "target")[:3, 3] if target.shape == (4, 4) \
            else as_vector(target, "target", 3)
        self.pos_tol = float(pos_tol)

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T, J = arm.eef_jacobian_from_frames(F)
        return T[:3, 3] - self.target, J[:3]

    def converged(self, r: np.ndarray) -> bool:
        return bool(np.max(np.abs(r)) < self.pos_tol)
