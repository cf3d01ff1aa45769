"""Tasks: what the controller drives to zero. Each task gives its value r and Jacobian J_r.

The controller's objective is ||J_r qdot + K_r r||^2 (thesis 2.2), so a task only has to say
how its error depends on the joints. Tasks read precomputed frames (the arm's ``frames(q)``)
so that several tasks and constraint families share one forward-kinematics call per step.

- :class:`PoseTask`: thesis (3.1)-(3.2), target position and the three target axes.
- :class:`PositionTask`: the end-effector position only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
import math
from typing import Any

import numpy as np

from .._lazy import LazyModule

from ..robots.manipulator import Manipulator
from ..validation import as_gain, as_htm, as_vector

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.robots.kernels")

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
        self.pos_tol = as_gain(pos_tol, "pos_tol")
        self.ang_tol = as_gain(ang_tol, "ang_tol")
        if self.ang_tol > np.pi:
            raise ValueError(f"ang_tol must be an angle in (0, pi] rad, got {ang_tol!r}")

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = arm.n
        T, J = np.empty((4, 4)), np.empty((6, n))
        r, Jr = np.empty(6), np.empty((6, n))
        kernels.pose_task(F, arm.kernel_arrays.revolute, arm.htm_n_eef, self.target, T, J, r, Jr)
        return r, Jr

    def converged(self, r: np.ndarray) -> bool:
        # arccos(1 - r_i) < ang_tol  <=>  r_i < 1 - cos(ang_tol)   (angles in [0, pi])
        x, y, z, a, b, c = r.tolist()
        lim = 1.0 - math.cos(self.ang_tol)
        return max(abs(x), abs(y), abs(z)) < self.pos_tol and max(a, b, c) < lim


class PositionTask(Task):
    """Reach a target position (3,) with the end effector: r = p_e - p_tg."""

    dim = 3

    def __init__(self, target: Any, pos_tol: float = 5e-4) -> None:
        target = np.asarray(target, dtype=np.float64)
        self.target = as_htm(target, "target")[:3, 3] if target.shape == (4, 4) \
            else as_vector(target, "target", 3)
        self.pos_tol = as_gain(pos_tol, "pos_tol")

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T, J = arm.eef_jacobian_from_frames(F)
        return T[:3, 3] - self.target, J[:3]

    def converged(self, r: np.ndarray) -> bool:
        return max(abs(v) for v in r.tolist()) < self.pos_tol
