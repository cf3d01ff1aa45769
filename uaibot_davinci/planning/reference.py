"""A planned path as a moving reference for the controller: q_ref(t), qdot_ref(t).

The path (m, n) is followed at constant speed along each edge: edge i takes
T_i = max_j |q_{i+1,j} - q_{i,j}| / (``speed`` v_j), v_j the joint's speed limit, so no joint
is asked to move faster than ``speed`` of its limit. Between waypoints the reference moves on
the straight joint path the planner certified, so a controller that tracks it closely stays
where the path was proved clear; the QP's collision rows and its step check stay the safety
layer wherever it lags.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..validation import as_gain

__all__ = ["PathReference"]


class PathReference:
    """The path (m, n) as a function of time from ``t0`` (s).

    Args:
        path: (m, n) configurations, m >= 1 (a planned path's ``path``).
        velocity_limits: (n,) joint speed limits (``arm.velocity_limits``), > 0.
        speed: the fraction of each limit the reference may use, in (0, 1].
        t0: the time the reference starts at the first waypoint.

    Attributes:
        times: (m,) when the reference is at each waypoint; ``duration``: times[-1] - t0.
    """

    def __init__(self, path: Any, velocity_limits: Any, speed: float = 0.5,
                 t0: float = 0.0) -> None:
        P = np.asarray(path, dtype=np.float64)
        if P.ndim != 2 or len(P) < 1 or not np.all(np.isfinite(P)):
            raise ValueError(f"path must be a finite (m, n) array with m >= 1, got shape "
                             f"{P.shape}")
        v = np.asarray(velocity_limits, dtype=np.float64)
        if v.shape != (P.shape[1],) or not np.all(v > 0) or not np.all(np.isfinite(v)):
            raise ValueError(f"velocity_limits must be ({P.shape[1]},) finite speeds > 0")
        speed = as_gain(speed, "speed")
        if speed > 1.0:
            raise ValueError(f"speed must be in (0, 1], got {speed!r}")
        if isinstance(t0, bool) or not isinstance(t0, (int, float, np.integer, np.floating)) \
                or not np.isfinite(t0):
            raise TypeError(f"t0 must be a finite number of seconds, got {t0!r}")
        self.path = P
        self.speed = speed
        dur = (np.max(np.abs(np.diff(P, axis=0)) / (speed * v), axis=1) if len(P) > 1
               else np.zeros(0))
        self.times = float(t0) + np.concatenate([[0.0], np.cumsum(dur)])

    @property
    def duration(self) -> float:
        """Seconds from the first waypoint to the last."""
        return float(self.times[-1] - self.times[0])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref (n,), qdot_ref (n,)) at time t: the first waypoint before t0, the last
        (at rest) after the end."""
        P, T = self.path, self.times
        if t <= T[0] or len(P) == 1:
            return P[0].copy(), np.zeros(P.shape[1])
        if t >= T[-1]:
            return P[-1].copy(), np.zeros(P.shape[1])
        i = int(np.searchsorted(T, t, side="right")) - 1
        i = min(i, len(P) - 2)
        h = T[i + 1] - T[i]
        if h <= 0.0:
            return P[i + 1].copy(), np.zeros(P.shape[1])
        s = (t - T[i]) / h
        dq = P[i + 1] - P[i]
        return P[i] + s * dq, dq / h
