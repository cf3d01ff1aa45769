"""Tasks: what the controller drives to zero. Each task gives its value r and Jacobian J_r.

The controller's objective is sum_i w_i ||J_i qdot + K_i r_i||^2 (thesis 2.2 for one task), so
a task only has to say how its error depends on the joints; each task may carry its own gain
K_i (``gain``, default the controller's K) and weight w_i (``weight``), as in mink, and says
what its error means in plain numbers (:meth:`Task.errors`, recorded per step in a run). Tasks read precomputed frames (the arm's ``frames(q)``)
so that several tasks and constraint families share one forward-kinematics call per step.

- :class:`PoseTask`: thesis (3.1)-(3.2), target position and the three target axes.
- :class:`AxisAnglePoseTask`: a target pose with the orientation error as a rotation vector
  (axis x angle), linear in the angle: it converges with a wrist where (3.1)'s 1 - cos
  residual, flat at zero, lets the orientation lag.
- :class:`PositionTask`: the end-effector position only.
- :class:`PostureTask`: keep joints near a reference configuration (reads q from the step's
  state, :meth:`Task.evaluate_state`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
import math
from typing import Any

import numpy as np

from .._lazy import LazyModule

from ..robots.manipulator import Manipulator
from .constraints import StepState
from ..validation import as_finite_array, as_gain, as_htm, as_vector

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.robots.kernels")

__all__ = ["Task", "TaskStack", "NoTask", "PoseTask", "AxisAnglePoseTask", "PositionTask",
           "PostureTask", "rotation_vector"]


class Task(ABC):
    """A task function r(q) with Jacobian dr/dq, evaluated from the arm's frames.

    A task whose target moves also gives ``feedforward()``: the rate (dim,) at which r
    changes because the target moves, so that the objective ||J qdot + K r + r_t||^2 asks the
    arm to follow it rather than lag behind it by r_t / K. The controller calls
    ``at(t, dt)`` before each step.
    """

    #: Number of rows of r.
    dim: int
    #: Whether the target moves (the controller then asks for ``feedforward()``).
    moving: bool = False
    #: The task's own gain K_i (1/s), or None for the controller's K.
    gain: float | None = None
    #: Its weight w_i in the summed objective.
    weight: float = 1.0
    #: Its name in results (``RunResult.task_errors``).
    name: str = "task"

    def weighted(self, gain: float | None = None, weight: float = 1.0,
                 name: str | None = None) -> "Task":
        """Set the task's gain (None: the controller's K), weight and name; returns the task."""
        self.gain = None if gain is None else as_gain(gain, "gain")
        self.weight = as_gain(weight, "weight")
        if name is not None:
            if not isinstance(name, str) or not name:
                raise TypeError(f"name must be a non-empty str, got {name!r}")
            self.name = name
        return self

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """The task's error at value r (dim,) in plain numbers, with units in the keys (a run
        records each per step): by default ``{"norm": ||r||}``."""
        return {"norm": float(np.sqrt(r @ r))}

    def error_series(self, R: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`errors` of every row of R (T, dim), as (T,) arrays (what a run records; a
        task may compute them for all rows at once)."""
        rows = [self.errors(r) for r in R]
        keys = list(rows[0]) if rows else list(self.errors(np.zeros(self.dim)))
        return {k: np.array([e[k] for e in rows], dtype=float) for k in keys}

    def at(self, t: float, dt: float) -> None:
        """Set the target for time t (s), the step being dt long (nothing for a fixed one)."""

    def feedforward(self) -> np.ndarray:
        """r_t (dim,): how fast r changes through the target's motion over the step, at the
        last :meth:`evaluate` (zeros for a fixed target)."""
        return np.zeros(self.dim)

    def target_done(self) -> bool:
        """Whether the target has stopped moving (the run may then end converged)."""
        return True

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value (dim,) and Jacobian (dim, n) at the configuration whose frames are F (n+1, 4, 4).
        A task overrides this or :meth:`evaluate_state` (one that reads q)."""
        raise NotImplementedError(f"{type(self).__name__} must override evaluate(arm, F) or "
                                  "evaluate_state(state)")

    def evaluate_state(self, state: Any) -> tuple[np.ndarray, np.ndarray]:
        """Value (dim,) and Jacobian (dim, n) at the step's state (a
        :class:`~.constraints.StepState`: the arm, q, its frames, t, dt, ...), what the
        controller calls. By default :meth:`evaluate` of the arm and frames; a task that
        reads q itself (a posture task) or the step's length overrides this instead."""
        return self.evaluate(state.arm, state.F)

    @abstractmethod
    def converged(self, r: np.ndarray) -> bool:
        """Whether the task is done for value r."""

    def value(self, arm: Manipulator, q: Any) -> np.ndarray:
        """r (dim,) at configuration q (n,)."""
        return self.evaluate_state(_state(arm, q))[0]

    def jacobian(self, arm: Manipulator, q: Any) -> np.ndarray:
        """J_r (dim, n) at configuration q (n,)."""
        return self.evaluate_state(_state(arm, q))[1]


def _state(arm: Manipulator, q: Any) -> StepState:
    """The step state at q (n,) alone (q_ref = q, no distances): what a task reads."""
    q = np.asarray(arm.check_q(q), dtype=np.float64)
    return StepState(arm, q, arm.frames(q), q)


class TaskStack:
    """Tasks summed into one objective: their values stacked in order (r, sum of their dims),
    and what the controller asks of them all (targets at a time, convergence, errors).

    Args:
        tasks: the tasks, with distinct names (results are kept per name).
    """

    def __init__(self, tasks: Any) -> None:
        tasks = list(tasks)
        if not tasks:
            raise ValueError("tasks must hold at least one Task")
        for i, tk in enumerate(tasks):
            if not isinstance(tk, Task):
                raise TypeError(f"tasks[{i}] must be a Task, got {type(tk).__name__}")
        names = [tk.name for tk in tasks]
        for nm in names:
            if names.count(nm) > 1:
                raise ValueError(f"two tasks are named {nm!r}: give each a distinct name "
                                 "(task.weighted(name=...)); results are kept per name")
        self.tasks = tasks
        #: where each task's rows start in the stacked value (and, last, its length)
        self.offsets = np.cumsum([0] + [tk.dim for tk in tasks])
        self.dim = int(self.offsets[-1])

    def at(self, t: float, dt: float) -> None:
        """Every task's target at time t (s), the step being dt long."""
        for task in self.tasks:
            task.at(t, dt)

    def split(self, r: np.ndarray) -> list[np.ndarray]:
        """The stacked value r (dim,) per task."""
        d = self.offsets
        return [r[d[i]:d[i + 1]] for i in range(len(self.tasks))]

    def converged(self, r: np.ndarray) -> bool:
        """Every task's own test passes at r (stacked)."""
        if len(self.tasks) == 1:
            return self.tasks[0].converged(r)
        return all(tk.converged(ri) for tk, ri in zip(self.tasks, self.split(r)))

    def target_done(self) -> bool:
        """Every task's target has stopped moving."""
        return all(tk.target_done() for tk in self.tasks)

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """Each task's errors (:meth:`Task.errors`) at the stacked value r, keyed
        ``"<task name>:<error>"``."""
        out: dict[str, float] = {}
        for tk, ri in zip(self.tasks, self.split(r)):
            for k, v in tk.errors(ri).items():
                out[f"{tk.name}:{k}"] = v
        return out

    def error_series(self, rs: Any) -> dict[str, np.ndarray]:
        """(T,) per task error over T stacked values rs, keyed as :meth:`errors`."""
        d = self.offsets
        R = np.array(rs, dtype=float).reshape(len(rs), self.dim)
        out: dict[str, np.ndarray] = {}
        for i, tk in enumerate(self.tasks):
            for k, v in tk.error_series(R[:, d[i]:d[i + 1]]).items():
                out[f"{tk.name}:{k}"] = v
        return out


class TargetPath:
    """Where a target is at time t: a fixed pose (4, 4), one pose per step (T, 4, 4: pose k
    at t = k dt, the last one held), or a callable t -> (4, 4)."""

    def __init__(self, target: Any, name: str = "target") -> None:
        self.name = name
        self.fn = None
        self.poses = None
        if callable(target):
            self.fn = target
            self.fixed = as_htm(target(0.0), f"{name}(0)")
        else:
            arr = as_finite_array(target, name)
            if arr.ndim == 3:
                if arr.shape[1:] != (4, 4) or arr.shape[0] < 1:
                    raise ValueError(f"{name} must be a (4, 4) pose, a (T, 4, 4) array of "
                                     f"poses or a callable t -> (4, 4); got shape {arr.shape}")
                self.poses = np.stack([as_htm(p, f"{name}[{k}]") for k, p in enumerate(arr)])
                self.fixed = self.poses[0]
            else:
                self.fixed = as_htm(target, name)
        self.moving = self.fn is not None or (self.poses is not None and len(self.poses) > 1)

    def pose(self, t: float, dt: float) -> np.ndarray:
        """(4, 4) the target at time t."""
        if self.fn is not None:
            return as_htm(self.fn(t), f"{self.name}({t:g})")
        if self.poses is not None:
            k = min(int(round(t / dt)), len(self.poses) - 1)
            return self.poses[max(k, 0)]
        return self.fixed

    def done(self, t: float, dt: float) -> bool:
        """The target does not move after t."""
        if self.fn is not None:
            return False
        if self.poses is not None:
            return int(round(t / dt)) >= len(self.poses) - 1
        return True


class NoTask(Task):
    """No task: the arm stays where it is unless its rows move it (it still avoids)."""

    dim = 0

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0), np.zeros((0, arm.n))

    def converged(self, r: np.ndarray) -> bool:
        return True

    def errors(self, r: np.ndarray) -> dict[str, float]:
        return {}


class PoseTask(Task):
    """Reach a target pose: r = [p_e - p_tg; 1 - x_tg.x_e; 1 - y_tg.y_e; 1 - z_tg.z_e] (3.1).

    Jacobian (3.2): [J_v; x_tg^T S(x_e) J_w; y_tg^T S(y_e) J_w; z_tg^T S(z_e) J_w].

    Args:
        target: the target pose in the world: (4, 4); or a moving target, as a surgeon's hands
            move it: (T, 4, 4), one pose per control step (the last one held), or a callable
            t -> (4, 4). A moving target is tracked with its velocity as feedforward
            (:meth:`feedforward`); the run can only end converged once it has stopped.
        pos_tol: converged when every |position error| is below this (m; thesis 5e-4).
        ang_tol: and every axis misalignment arccos(1 - r_i) is below this (rad; thesis 5 deg).
    """

    dim = 6

    name = "pose"

    def __init__(self, target: Any, pos_tol: float = 5e-4, ang_tol: float = np.deg2rad(5.0),
                 gain: float | None = None, weight: float = 1.0, name: str = "pose") -> None:
        self.weighted(gain, weight, name)
        self.path = TargetPath(target)
        self.target = self.path.fixed.copy()
        self.moving = self.path.moving
        self._next = self.target
        self._dt = 1.0
        self._t = 0.0
        #: (4, 4) the end effector's pose at the last evaluation (the feedforward reads it)
        self.eef_pose = np.eye(4)
        self.pos_tol = as_gain(pos_tol, "pos_tol")
        self.ang_tol = as_gain(ang_tol, "ang_tol")
        if self.ang_tol > np.pi:
            raise ValueError(f"ang_tol must be an angle in (0, pi] rad, got {ang_tol!r}")

    def at(self, t: float, dt: float) -> None:
        if self.moving:
            self._t, self._dt = float(t), float(dt)
            self.target = self.path.pose(t, dt)
            self._next = self.path.pose(t + dt, dt)

    def target_done(self) -> bool:
        return self.path.done(self._t, self._dt)

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = arm.n
        T, J = self.eef_pose, np.empty((6, n))
        r, Jr = np.empty(6), np.empty((6, n))
        kernels.pose_task(F, arm.kernel_arrays.revolute, arm.htm_n_eef, self.target, T, J, r, Jr)
        return r, Jr

    def feedforward(self) -> np.ndarray:
        """r_t = (r at the next step's target - r) / dt at the last evaluated pose: minus the
        target's velocity for the position rows, -(a_tg' - a_tg) . a_e / dt for the axes."""
        if not self.moving:
            return np.zeros(6)
        T, a, b = self.eef_pose, self.target, self._next
        out = np.empty(6)
        out[:3] = -(b[:3, 3] - a[:3, 3])
        out[3:] = -np.einsum("ij,ij->j", b[:3, :3] - a[:3, :3], T[:3, :3])
        out /= self._dt
        return out

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """``position_m``: the tool tip's distance to the target, m; ``x_axis_deg``,
        ``y_axis_deg``, ``z_axis_deg``: each axis's misalignment arccos(1 - r_i), degrees."""
        p = r[:3]
        out = {"position_m": float(np.sqrt(p @ p))}
        for axis, v in zip("xyz", r[3:].tolist()):
            out[f"{axis}_axis_deg"] = math.degrees(math.acos(min(1.0, max(-1.0, 1.0 - v))))
        return out

    def error_series(self, R: np.ndarray) -> dict[str, np.ndarray]:
        R = np.asarray(R, dtype=float).reshape(-1, 6)
        out = {"position_m": np.sqrt(np.einsum("ij,ij->i", R[:, :3], R[:, :3]))}
        ang = np.degrees(np.arccos(np.clip(1.0 - R[:, 3:], -1.0, 1.0)))
        for i, axis in enumerate("xyz"):
            out[f"{axis}_axis_deg"] = ang[:, i].copy()
        return out

    def converged(self, r: np.ndarray) -> bool:
        # arccos(1 - r_i) < ang_tol  <=>  r_i < 1 - cos(ang_tol)   (angles in [0, pi])
        x, y, z, a, b, c = r.tolist()
        lim = 1.0 - math.cos(self.ang_tol)
        return max(abs(x), abs(y), abs(z)) < self.pos_tol and max(a, b, c) < lim


def rotation_vector(R: Any) -> np.ndarray:
    """The rotation vector (3,) of the rotation R (3, 3): its axis times its angle in
    [0, pi] rad (the logarithm of SO(3)); stable near 0 and near pi. Raises ValueError
    for anything but a finite (3, 3) array."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise ValueError(f"R must be a finite (3, 3) rotation matrix, got shape {R.shape}")
    return _log(R)


def _log(R: np.ndarray) -> np.ndarray:
    """:func:`rotation_vector` of a (3, 3) float array, unchecked (the per-step path)."""
    c = min(1.0, max(-1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    th = math.acos(c)
    if th < 1e-6:
        return 0.5 * (1.0 + th * th / 6.0) * w
    if th < math.pi - 1e-4:
        return (0.5 * th / math.sin(th)) * w
    # near pi: the axis from the symmetric part, (R + R^T) / 2 = cos I + (1 - cos) a a^T,
    # its sign from w = 2 sin(angle) a
    B = (0.5 * (R + R.T) - c * np.eye(3)) / (1.0 - c)
    i = int(np.argmax(np.diag(B)))
    a = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
    if a @ w < 0.0:
        a = -a
    return th * a / np.linalg.norm(a)


def _left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """(3, 3) the inverse of SO(3)'s left Jacobian at the rotation vector phi (3,): the map
    from a world angular velocity to d(phi)/dt of the rotation exp(phi)."""
    th = float(np.linalg.norm(phi))
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th < 1e-4:
        b = 1.0 / 12.0 + th * th / 720.0
    else:
        b = (1.0 - 0.5 * th / math.tan(0.5 * th)) / (th * th)
    return np.eye(3) - 0.5 * K + b * (K @ K)


class AxisAnglePoseTask(PoseTask):
    """Reach a target pose with the orientation error as a rotation vector:
    r = [p_e - p_tg; phi], phi = log(R_e R_tg^T) (world frame, |phi| the angle between the
    two orientations), J_r = [J_v; Jl^-1(phi) J_w] (Jl: SO(3)'s left Jacobian, J_w the
    end effector's world angular Jacobian), as mink's frame task (there in the body frame).

    Why: (3.1)'s axis rows 1 - cos(angle) have zero slope at zero error, so once the
    position rows take the arm's few joints (a wrist moving while the shaft pivots at its
    port) the orientation is barely pulled back and lags; phi is linear in the angle, and
    ``J qdot = -K r`` makes the angle decay as exp(-K t) about a fixed axis.

    Args: as :class:`PoseTask`'s. ``ang_tol``: converged when the angle |phi| is below it
    (rad; it bounds every axis's misalignment). A moving target's feedforward is
    (r at the next step's target - r) / dt at the last evaluated pose, as PoseTask's.
    Its errors are ``position_m`` and ``angle_deg`` (the whole rotation, degrees).
    """

    name = "pose"

    def _residual(self, T: np.ndarray, target: np.ndarray) -> np.ndarray:
        r = np.empty(6)
        r[:3] = T[:3, 3] - target[:3, 3]
        r[3:] = _log(T[:3, :3] @ target[:3, :3].T)
        return r

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T, J = arm.eef_jacobian_from_frames(F)
        self.eef_pose = T
        r = self._residual(T, self.target)
        Jr = np.empty_like(J)
        Jr[:3] = J[:3]
        Jr[3:] = _left_jacobian_inverse(r[3:]) @ J[3:]
        return r, Jr

    def feedforward(self) -> np.ndarray:
        """r_t = (r at the next step's target - r) / dt at the last evaluated pose."""
        if not self.moving:
            return np.zeros(6)
        T = self.eef_pose
        return (self._residual(T, self._next) - self._residual(T, self.target)) / self._dt

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """``position_m``: the tool tip's distance to the target, m; ``angle_deg``: the angle
        of the rotation between the tip's and the target's orientations, degrees."""
        return {"position_m": float(np.sqrt(r[:3] @ r[:3])),
                "angle_deg": math.degrees(float(np.sqrt(r[3:] @ r[3:])))}

    def error_series(self, R: np.ndarray) -> dict[str, np.ndarray]:
        R = np.asarray(R, dtype=float).reshape(-1, 6)
        return {"position_m": np.sqrt(np.einsum("ij,ij->i", R[:, :3], R[:, :3])),
                "angle_deg": np.degrees(np.sqrt(np.einsum("ij,ij->i", R[:, 3:], R[:, 3:])))}

    def converged(self, r: np.ndarray) -> bool:
        return float(np.max(np.abs(r[:3]))) < self.pos_tol \
            and float(np.sqrt(r[3:] @ r[3:])) < self.ang_tol


class PositionTask(Task):
    """Reach a target position (3,) with the end effector: r = p_e - p_tg."""

    dim = 3
    name = "position"

    def __init__(self, target: Any, pos_tol: float = 5e-4, gain: float | None = None,
                 weight: float = 1.0, name: str = "position") -> None:
        self.weighted(gain, weight, name)
        target = np.asarray(target, dtype=np.float64)
        self.target = as_htm(target, "target")[:3, 3] if target.shape == (4, 4) \
            else as_vector(target, "target", 3)
        self.pos_tol = as_gain(pos_tol, "pos_tol")

    def evaluate(self, arm: Manipulator, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T, J = arm.eef_jacobian_from_frames(F)
        return T[:3, 3] - self.target, J[:3]

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """``position_m``: the tool tip's distance to the target, m."""
        return {"position_m": float(np.sqrt(r @ r))}

    def error_series(self, R: np.ndarray) -> dict[str, np.ndarray]:
        R = np.asarray(R, dtype=float).reshape(-1, 3)
        return {"position_m": np.sqrt(np.einsum("ij,ij->i", R, R))}

    def converged(self, r: np.ndarray) -> bool:
        return max(abs(v) for v in r.tolist()) < self.pos_tol


class PostureTask(Task):
    """Keep joints near a reference configuration: r = q[joints] - q_ref[joints], J_r the
    rows ``joints`` of the identity (a regulariser in joint space, as mink's posture task;
    with a small weight it picks, among the motions the other tasks allow, the one nearest
    the reference).

    Args:
        q_ref: (n,) the reference configuration (rad or m per joint).
        weight, gain: as every task's (gain None: the controller's K).
        joints: the joint indices held (None: every joint of q_ref).
        tol: converged when every |q_i - q_ref_i| is below this (rad or m).
        name: its name in results.
    """

    name = "posture"

    def __init__(self, q_ref: Any, weight: float = 1.0, gain: float | None = None,
                 joints: Any = None, tol: float = 1e-3, name: str = "posture") -> None:
        self.weighted(gain, weight, name)
        q_ref = np.array(q_ref, dtype=np.float64)
        if q_ref.ndim != 1 or q_ref.size == 0 or not np.isfinite(q_ref).all():
            raise ValueError(f"q_ref must be a finite (n,) configuration, got {q_ref!r}")
        self.q_ref = q_ref
        n = q_ref.shape[0]
        if joints is None:
            joints = np.arange(n)
        joints = np.asarray(joints)
        if joints.ndim != 1 or joints.size == 0 or joints.dtype.kind not in "iu" \
                or joints.min() < 0 or joints.max() >= n or len(set(joints.tolist())) != joints.size:
            raise ValueError(f"joints must be distinct joint indices in [0, {n}), got {joints!r}")
        self.joints = joints.astype(np.int64)
        self.dim = int(self.joints.size)
        self.tol = as_gain(tol, "tol")
        self._J: tuple | None = None               # (n, rows of the identity)

    def evaluate_state(self, state: Any) -> tuple[np.ndarray, np.ndarray]:
        n = state.arm.n
        if n != self.q_ref.shape[0]:
            raise ValueError(f"PostureTask q_ref has {self.q_ref.shape[0]} joints, the arm {n}")
        if self._J is None or self._J[0] != n:
            self._J = (n, np.eye(n)[self.joints])
        return state.q[self.joints] - self.q_ref[self.joints], self._J[1].copy()

    def errors(self, r: np.ndarray) -> dict[str, float]:
        """``max_abs``: the largest |q_i - q_ref_i| of the held joints (rad or m)."""
        return {"max_abs": float(np.max(np.abs(r))) if r.size else 0.0}

    def converged(self, r: np.ndarray) -> bool:
        return bool(np.max(np.abs(r)) < self.tol) if r.size else True
