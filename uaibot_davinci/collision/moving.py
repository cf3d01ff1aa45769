"""An obstacle that moves: a primitive and its pose over time.

``MovingObstacle(primitive, pose)`` goes wherever an obstacle does (``QPController``,
``MultiArmController``, ``Simulation``). ``pose`` is a callable t (s) -> (4, 4), or a (T, 4, 4)
array of poses at the run's steps (pose k at t = k dt; the last one holds after the end), or
one (4, 4) pose that the user moves between steps (``set_pose``: an obstacle seen by a
tracker, whose future nobody knows: over each step it is taken to go on with the twist it
had between the last two poses the steps saw, so its rows still carry its velocity).
The controller places it at its pose at the step's start for the step's distances and rows
(fresh, never the previous step's), gives each row its velocity at the witness point, and
checks the step's end against its pose at t + dt. Within a step it is taken to move with a
constant twist between those two poses (its centre on a straight line, turning at a constant
rate): that is what the path check certifies the step against.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from .uaibot_objects import accept_uaibot
from ..spatial import inv_htm
from ..validation import as_htm
from .primitives import KINDS_TEXT, Primitive

__all__ = ["MovingObstacle", "Motion", "rotation_vector", "rotation_about"]


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """(3,) axis * angle of the rotation R (3, 3), angle in [0, pi] (the log map)."""
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0)))
    angle = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sin(angle)
    if angle < 1e-9:
        return 0.5 * w                                     # R ~ I + [w]x
    if s > 1e-6:
        return angle / (2.0 * s) * w
    # angle ~ pi: the axis from the symmetric part R + I = 2 a a^T
    B = 0.5 * (R + np.eye(3))
    a = np.sqrt(np.clip(np.diag(B), 0.0, None))
    k = int(np.argmax(a))
    a = B[k] / a[k]
    a /= np.linalg.norm(a)
    return angle * a


def rotation_about(w: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation by |w| rad about w (3,) (the exponential map, Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


class Motion:
    """A primitive's motion over one step, from pose ``start`` to pose ``end`` (4, 4): its
    centre moves by ``dc`` (3,) on a straight line and it turns by ``w`` (3,) (axis * angle,
    world) at a constant rate. ``at(s)``: the pose at the fraction s in [0, 1]."""

    __slots__ = ("start", "end", "dc", "w")

    def __init__(self, start: np.ndarray, end: np.ndarray) -> None:
        self.start, self.end = start, end
        self.dc = end[:3, 3] - start[:3, 3]
        self.w = rotation_vector(end[:3, :3] @ start[:3, :3].T)

    def at(self, s: float) -> np.ndarray:
        if s == 0.0:
            return self.start
        if s == 1.0:
            return self.end
        H = np.eye(4)
        H[:3, :3] = rotation_about(s * self.w) @ self.start[:3, :3]
        H[:3, 3] = self.start[:3, 3] + s * self.dc
        return H


class MovingObstacle:
    """A primitive (any :class:`~uaibot_davinci.collision.primitives.Primitive`) that moves.

    Args:
        primitive: the obstacle's shape (its own ``htm`` is replaced by ``pose``).
        pose: a callable t (s) -> (4, 4) pose, or a (T, 4, 4) array of poses at the run's
            steps (pose k at t = k dt; the last pose holds after the end), or a (4, 4) pose
            to start from that :meth:`set_pose` moves between steps.
        name: a label (default: the primitive's name).
    """

    _set: list | None = None          # a pose set by the user: [(t, pose)] the steps saw

    def __init__(self, primitive: Any, pose: Callable[[float], Any] | Any,
                 name: str | None = None) -> None:
        primitive = accept_uaibot(primitive, "primitive")
        if not isinstance(primitive, Primitive):
            raise TypeError(f"primitive must be a Primitive ({KINDS_TEXT}), got "
                            f"{type(primitive).__name__}")
        self._pose = None
        if callable(pose):
            self._table = None
            self._fn = pose
        elif np.ndim(pose) == 2:
            self._table, self._fn = None, None
            self._set = []
            self.set_pose(pose)
        else:
            try:
                table = np.asarray(pose, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise TypeError("pose must be a callable t -> (4, 4) or a (T, 4, 4) array "
                                f"of poses, got {type(pose).__name__}") from exc
            if table.ndim != 3 or table.shape[1:] != (4, 4) or table.shape[0] < 1:
                raise ValueError(f"pose must be a (T, 4, 4) array of poses (T >= 1), got "
                                 f"shape {table.shape}")
            for k in range(table.shape[0]):
                as_htm(table[k], f"pose[{k}]")
            self._table = table.copy()
            self._table.setflags(write=False)
            self._fn = None
        # the shape centred on the world frame: pose(t) is where its centre and axes are
        self.primitive = primitive.moved(inv_htm(primitive.htm))
        self.name = str(name) if name is not None else getattr(primitive, "name", "") or ""
        self.htm_at(0.0, 1.0)                              # a bad callable fails here

    def set_pose(self, pose: Any) -> None:
        """Move an obstacle made with one (4, 4) pose to ``pose`` (4, 4), between steps: the
        next step measures it there."""
        if self._set is None:
            raise TypeError("set_pose needs a MovingObstacle made with one (4, 4) pose; this "
                            "one follows its pose(t) or pose table")
        H = np.array(as_htm(pose, "pose"), dtype=np.float64)
        H.setflags(write=False)
        self._pose = H
        self._fresh = True

    def motion(self, t: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(pose at t, pose at t + dt), each (4, 4): the step's motion. A pose set by the
        user goes on with the twist between the last two poses the steps saw (its times
        the steps' t, or one dt apart when the steps give no time)."""
        if self._set is None:
            return self.htm_at(t, dt), self.htm_at(t + dt, dt)
        hist = self._set
        if self._fresh or not hist:
            t_seen = t if not hist or t > hist[-1][0] else hist[-1][0] + dt
            hist.append((float(t_seen), self._pose))
            self._fresh = False
        H = hist[-1][1]
        if len(hist) < 2 or hist[-1][0] <= hist[-2][0]:
            return H, H
        (t1, H1), (t2, H2) = hist[-2], hist[-1]
        k = dt / (t2 - t1)
        end = np.eye(4)
        end[:3, :3] = rotation_about(k * rotation_vector(H2[:3, :3] @ H1[:3, :3].T)) @ H2[:3, :3]
        end[:3, 3] = H2[:3, 3] + k * (H2[:3, 3] - H1[:3, 3])
        return H, end

    def htm_at(self, t: float, dt: float) -> np.ndarray:
        """(4, 4) the pose at time t (s); ``dt``: the run's step (indexes a pose table). A
        pose set by the user: the one the step at or before t saw (the latest set after the
        last step)."""
        if self._set is not None:
            hist = self._set
            if not hist or (self._fresh and t > hist[-1][0]):
                return self._pose                  # (set since the last step: the next's)
            seen = [H for ts, H in hist if ts <= t + 1e-12]
            return seen[-1] if seen else hist[0][1]
        if self._table is not None:
            k = int(round(t / dt)) if dt > 0 else 0
            return self._table[min(max(k, 0), self._table.shape[0] - 1)]
        try:
            H = self._fn(float(t))
        except Exception as exc:  # a user's function: say whose
            raise ValueError(f"MovingObstacle {self.name!r}: pose({t:g}) raised "
                             f"{type(exc).__name__}: {exc}") from exc
        return as_htm(H, f"MovingObstacle {self.name!r} pose({t:g})")

    def primitive_at(self, t: float, dt: float) -> Any:
        """The primitive at its pose at time t (its htm is ``htm_at(t, dt)``)."""
        return self.primitive.moved(self.htm_at(t, dt))

    def __repr__(self) -> str:
        how = (f"{self._table.shape[0]} poses" if self._table is not None else
               "pose set by the user" if self._set is not None else "pose(t)")
        return f"MovingObstacle({type(self.primitive).__name__} {self.name!r}, {how})"
