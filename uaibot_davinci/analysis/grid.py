"""The grid of a configuration-space map: the joints, their ranges and sizes (checked, with
errors that name the argument), and the configurations of its cells."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robots.manipulator import Manipulator

__all__ = ["default_joint_range", "check_q", "check_joint", "check_joint_pair", "check_grid",
           "check_ranges", "check_max_dist", "moved_columns", "grid_configurations"]


def default_joint_range(arm: Manipulator, joint: int) -> tuple[float, float]:
    """The default map range of ``joint``: its limits, clipped to [-pi, pi] for revolute joints.

    Args:
        arm: the arm. joint: 0-based joint index.

    Returns:
        (lo, hi), rad or m. Revolute joints with limits wider than one turn (the model's
        (-4 pi, 4 pi)) are clipped to [-pi, pi]; a prismatic joint needs finite limits.
    """
    joint = check_joint(arm, joint, "joint")
    lo, hi = (float(x) for x in arm.joint_limits[joint])
    if arm.revolute[joint]:
        lo, hi = max(lo, -np.pi), min(hi, np.pi)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"joint {joint} has no finite range (limits {arm.joint_limits[joint]}); "
                         "pass ranges=...")
    return lo, hi


def check_q(arm: Manipulator, q: Any) -> np.ndarray:
    """(n,) float64 copy of q (None: the arm's q0); ValueError naming q otherwise."""
    if q is None:
        return arm.q0.astype(np.float64).copy()
    q = arm.check_q(q, "q")
    if q.ndim != 1:
        raise ValueError(f"q must have shape ({arm.n},), got {q.shape}")
    return q.astype(np.float64)


def check_joint(arm: Manipulator, j: Any, name: str) -> int:
    """A 0-based joint index of ``arm``; ValueError naming ``name`` otherwise."""
    if isinstance(j, bool) or not isinstance(j, (int, np.integer)):
        raise ValueError(f"{name}: joint indices must be integers, got {j!r}")
    if not 0 <= int(j) < arm.n:
        raise ValueError(f"{name}: joint index {int(j)} out of range 0..{arm.n - 1} for {arm.name!r}")
    return int(j)


def check_joint_pair(arm: Manipulator, joints: Any) -> tuple[int, int]:
    """(i, j), two different joints of ``arm``; ValueError naming joints otherwise."""
    try:
        items = list(joints)
    except TypeError:
        raise ValueError(f"joints must be a pair (i, j) of joint indices, got {joints!r}") from None
    if len(items) != 2:
        raise ValueError(f"joints must be a pair (i, j) of joint indices, got {joints!r}")
    i, j = (check_joint(arm, x, "joints") for x in items)
    if i == j:
        raise ValueError(f"joints must be two different joints, got ({i}, {j})")
    return i, j


def check_grid(grid: Any) -> tuple[int, int]:
    """(n_i, n_j) from one int or a pair, each >= 2; ValueError naming grid otherwise."""
    items = [grid, grid] if np.ndim(grid) == 0 else list(np.asarray(grid, dtype=object).ravel())
    ok = len(items) == 2 and all(isinstance(x, (int, np.integer)) and not isinstance(x, bool)
                                 and x >= 2 for x in items)
    if not ok:
        raise ValueError(f"grid must be an int >= 2 or a pair (n_i, n_j) of ints >= 2, "
                         f"got {grid!r}")
    return int(items[0]), int(items[1])


def check_ranges(arm: Manipulator, ranges: Any,
                  joints: tuple[int, int]) -> list[tuple[float, float]]:
    """[(lo_i, hi_i), (lo_j, hi_j)] of the mapped ``joints``: given, or (None entries)
    :func:`default_joint_range`; ValueError naming ranges otherwise."""
    if ranges is None:
        ranges = (None, None)
    msg = f"ranges must be None or ((lo_i, hi_i), (lo_j, hi_j)), got {ranges!r}"
    try:
        items = list(ranges)
    except TypeError:
        raise ValueError(msg) from None
    if len(items) != 2:
        raise ValueError(msg)
    out = []
    for k, (r, jt) in enumerate(zip(items, joints)):
        if r is None:
            out.append(default_joint_range(arm, jt))
            continue
        try:
            lo, hi = (float(x) for x in r)
        except (TypeError, ValueError):
            raise ValueError(f"ranges[{k}] must be (lo, hi) numbers, got {r!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"ranges[{k}] must be finite with lo < hi, got {r!r}")
        out.append((lo, hi))
    return out


def check_max_dist(max_dist: Any) -> float:
    """A positive pruning distance, m (inf allowed); ValueError naming max_dist otherwise."""
    msg = f"max_dist must be a positive number of metres (inf allowed), got {max_dist!r}"
    try:
        v = float(max_dist)
    except (TypeError, ValueError):
        raise ValueError(msg) from None
    if not v > 0:
        raise ValueError(msg)
    return v


def moved_columns(n: int, g: int, couplings: tuple) -> set[int]:
    """Columns of q that change when joint g changes (g and, transitively, its followers)."""
    moved, grew = {g}, True
    while grew:
        grew = False
        for c in couplings:
            if c.leader in moved and c.follower not in moved:
                moved.add(c.follower)
                grew = True
    return moved


def grid_configurations(q: np.ndarray, joints: tuple[int, int], vi: np.ndarray, vj: np.ndarray,
                         couplings: tuple) -> np.ndarray:
    """(len(vi), len(vj), n): q with joint i = vi[a], joint j = vj[b], couplings applied."""
    i, j = joints
    Q = np.tile(q, (vi.shape[0], vj.shape[0], 1))
    Q[:, :, i] = vi[:, None]
    Q[:, :, j] = vj[None, :]
    # followers move by ratio * (the leader's change); leaders before followers, repeatedly
    for _ in range(len(couplings)):
        for c in couplings:
            Q[..., c.follower] = q[c.follower] + c.ratio * (Q[..., c.leader] - q[c.leader])
    return Q
