"""The keyframes of one arm in a :class:`~.scene.Simulation`, and the witness pairs' check."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robots.manipulator import Manipulator

__all__ = ["Track", "as_witness"]


class Track:
    """The keyframes of one arm: chunks of times (k,), configurations (k, n), witness pairs."""

    def __init__(self, arm: Manipulator, label: str) -> None:
        self.arm = arm
        self.label = label
        self.t: list[np.ndarray] = []
        self.q: list[np.ndarray] = []
        self.witness: list[list[Any] | None] = []
        self.err: list[np.ndarray] = []   # per chunk (k, 2): position error m, axis error deg
        self.last = -np.inf  # time of the latest keyframe, s
        self.d_safe: float | None = None  # from the recorded result, when it has one
        self.err_pose = False              # the recorded task error is a pose task's (m, deg)

    def events(self) -> tuple[np.ndarray, np.ndarray, list[Any]]:
        """All keyframes sorted by time (stable: a later call wins at equal times)."""
        if not self.t:
            return np.zeros(0), np.zeros((0, self.arm.n)), []
        t = np.concatenate(self.t)
        q = np.concatenate(self.q)
        w: list[Any] = []
        for chunk_t, chunk_w in zip(self.t, self.witness):
            w.extend(chunk_w if chunk_w is not None else [None] * len(chunk_t))
        order = np.argsort(t, kind="stable")
        return t[order], q[order], [w[i] for i in order]

    def errors(self) -> np.ndarray:
        """(K, 2) task error per keyframe, sorted like :meth:`events` (NaN where unknown)."""
        if not self.t:
            return np.zeros((0, 2))
        t = np.concatenate(self.t)
        e = np.concatenate(self.err)
        return e[np.argsort(t, kind="stable")]

    def check_after_last(self, t: float, name: str) -> None:
        """ValueError when time ``t`` comes before this arm's last keyframe."""
        if t < self.last:
            raise ValueError(f"{name} = {t:g} s goes back in time: arm {self.label!r} already "
                             f"has a keyframe at {self.last:g} s (add keyframes in time order, "
                             "or use record(..., t_offset=...) for a later run)")


def as_witness(w: Any, name: str) -> np.ndarray | None:
    """(k, 2, 3) float64 from a pair (pa (k, 3), pb (k, 3)); None stays None."""
    if w is None:
        return None
    if not isinstance(w, (tuple, list)) or len(w) != 2:
        raise ValueError(f"{name} must be a pair (pa (k, 3), pb (k, 3)), got {type(w).__name__}")
    pa = np.asarray(w[0], dtype=np.float64).reshape(-1, 3) if np.size(w[0]) else np.zeros((0, 3))
    pb = np.asarray(w[1], dtype=np.float64).reshape(-1, 3) if np.size(w[1]) else np.zeros((0, 3))
    if pa.shape != pb.shape or not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        raise ValueError(f"{name}: pa and pb must be finite arrays of the same shape (k, 3), "
                         f"got {pa.shape} and {pb.shape}")
    return np.stack([pa, pb], axis=1)
