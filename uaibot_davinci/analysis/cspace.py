"""Configuration-space distance maps and batched minimum distances, computed.

    grid of configurations (N, n) -> batched frames (N, n+1, 4, 4) -> world primitives
      (N, m, 4, 4) -> AABBs -> per configuration, a lower bound (AABB distance) of every
      primitive-obstacle pair -> exact distances only for the pairs whose lower bound is
      below the best exact distance found so far for their configuration -> min over pairs.

One compiled branch-and-bound pass per group of primitives (``robots.kernels``, imported on
first use through :class:`~uaibot_davinci._lazy.LazyModule`): a primitive on link l moves only
with joints 0..l, so primitives that ride before both mapped joints are measured once, and
those between the two mapped joints once per value of the first one.
"""

from __future__ import annotations

from itertools import combinations
from typing import Any, Mapping, Sequence

import numpy as np

from .._lazy import LazyModule
from ..collision import PrimitiveArrays, aabb
from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL, check_options
from ..robots.distance_rows import as_obstacle_arrays
from ..robots.manipulator import Manipulator, RigidBody
from .grid import check_grid, check_joint, check_joint_pair, check_max_dist, check_q, \
    check_ranges, grid_configurations, moved_columns
from .maps import CSpaceMap

__all__ = ["cspace_distance_map", "cspace_distance_maps", "min_distance", "PairTargets",
           "robot_kernels"]

#: the compiled kernels, imported on first use (numba loads then)
robot_kernels = LazyModule("uaibot_davinci.robots.kernels")


def cspace_distance_map(arm: Manipulator, obstacles: Any, q: Any, joints: Sequence[int],
                        grid: Any = (100, 100), ranges: Any = None, max_dist: float = np.inf,
                        *, chest: RigidBody | None = None, follow_couplings: bool = False,
                        tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER) -> CSpaceMap:
    """Minimum distance between the arm's primitives and the obstacles over two joints.

    Args:
        arm: the arm (a :class:`Manipulator`).
        obstacles: static obstacles in the world: a Box / Cylinder / Ball, a RigidBody, packed
            :class:`PrimitiveArrays`, or a list of primitives and RigidBodies (every primitive
            against every arm primitive); ``()`` when only ``chest`` is given.
        q: (n,) configuration of the joints that are not mapped (None: ``arm.q0``).
        joints: (i, j) two different 0-based joint indices.
        grid: (n_i, n_j) number of values of each joint (or one int for both), each >= 2.
        ranges: None or ((lo_i, hi_i), (lo_j, hi_j)) in rad / m; None (or a None entry) uses
            :func:`default_joint_range`.
        max_dist: pruning distance, m: only pairs whose AABBs come closer than this count, as
            in ``arm.compute_dist(obstacles, q, max_dist)``; cells with no such pair are inf.
        chest: the cart's chest (a RigidBody) as a further obstacle, leaving out the model's
            ``arm.chest_excluded`` pairs exactly as ``arm.compute_dist_chest`` does.
        follow_couplings: move each coupled joint with its leader (the parallelogram:
            q_f = q_f(q) + ratio (q_l - q_l(q))), as on the real robot; a coupled joint can
            then not be mapped. Default False: every other joint stays at q.
        tol, max_iter: alternating-projection accuracy (m) and iteration cap (see
            ``collision.distance_pairs``).

    Returns:
        :class:`CSpaceMap` with ``dist`` (n_i, n_j), m.

    Raises:
        ValueError naming ``joints``, ``grid``, ``ranges``, ``max_dist``, ``q`` or
        ``obstacles`` when an argument is wrong.
    """
    if not isinstance(arm, Manipulator):
        raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
    q = check_q(arm, q)
    ji, jj = check_joint_pair(arm, joints)
    n_i, n_j = check_grid(grid)
    (lo_i, hi_i), (lo_j, hi_j) = check_ranges(arm, ranges, (ji, jj))
    max_dist = check_max_dist(max_dist)
    tol, max_iter = check_options(tol, max_iter)
    couplings = tuple(arm.couplings) if follow_couplings else ()
    for c in couplings:
        if c.follower in (ji, jj):
            raise ValueError(f"joints: joint {c.follower} is coupled to joint {c.leader} and "
                             "cannot be mapped with follow_couplings=True")
    target = PairTargets(arm, obstacles, chest)
    vi, vj = np.linspace(lo_i, hi_i, n_i), np.linspace(lo_j, hi_j, n_j)

    # which columns of q each mapped joint moves, hence the first link it moves
    first = [min(moved_columns(arm.n, g, couplings)) for g in (ji, jj)]
    a_ax = 0 if first[0] <= first[1] else 1
    a, b = min(first), max(first)
    link = arm.primitive_link
    ng = (n_i, n_j)
    dist = np.full(ng, np.inf)
    exact = 0
    # primitives before both mapped joints: one configuration
    grp = np.flatnonzero(link < a)
    if grp.size:
        d, e = target.min_distance(q[None, :], grp, max_dist, tol, max_iter)
        dist = np.minimum(dist, d[0])
        exact += e
    # primitives between them: one configuration per value of the first mapped joint
    grp = np.flatnonzero((link >= a) & (link < b))
    if grp.size:
        vals = (vi, vj)[a_ax]
        other = (vj, vi)[a_ax][:1]
        pair = (vals, other) if a_ax == 0 else (other, vals)
        Qa = grid_configurations(q, (ji, jj), *pair, couplings).reshape(-1, arm.n)
        d, e = target.min_distance(Qa, grp, max_dist, tol, max_iter)
        dist = np.minimum(dist, d[:, None] if a_ax == 0 else d[None, :])
        exact += e
    # primitives after both: every cell
    grp = np.flatnonzero(link >= b)
    if grp.size:
        Q = grid_configurations(q, (ji, jj), vi, vj, couplings).reshape(-1, arm.n)
        d, e = target.min_distance(Q, grp, max_dist, tol, max_iter)
        dist = np.minimum(dist, d.reshape(ng))
        exact += e
    out = CSpaceMap(joints=(ji, jj), values_i=vi, values_j=vj, dist=dist, q=q.copy(),
                    revolute=(bool(arm.revolute[ji]), bool(arm.revolute[jj])),
                    max_dist=max_dist, arm_name=arm.name, follow_couplings=bool(follow_couplings),
                    exact_pairs=int(exact), candidate_pairs=int(n_i * n_j * target.n_pairs),
                    couplings=couplings)
    return out


def cspace_distance_maps(arm: Manipulator, obstacles: Any, q: Any, joints: Sequence[Any],
                         grid: Any = (60, 60), ranges: Mapping[int, Any] | None = None,
                         max_dist: float = np.inf, **kwargs: Any) -> list[CSpaceMap]:
    """Maps for several joint pairs at once (the thesis's Figure 28 is a grid of them).

    Args:
        arm, obstacles, q, grid, max_dist, kwargs: as :func:`cspace_distance_map`.
        joints: a list of joint indices (every pair of them is mapped, in order), or a list
            of (i, j) pairs.
        ranges: optional {joint index: (lo, hi)} overriding :func:`default_joint_range`.

    Returns:
        One :class:`CSpaceMap` per pair.
    """
    items = list(joints)
    if not items:
        raise ValueError("joints must name at least two joints or one pair")
    if all(np.ndim(x) == 0 for x in items):
        pairs = list(combinations([int(x) for x in items], 2))
        if not pairs:
            raise ValueError(f"joints must name at least two joints, got {items}")
    else:
        pairs = [check_joint_pair(arm, p) for p in items]
    ranges = dict(ranges or {})
    for k in ranges:
        check_joint(arm, k, "ranges")
    return [cspace_distance_map(arm, obstacles, q, p, grid=grid,
                                ranges=(ranges.get(p[0]), ranges.get(p[1])),
                                max_dist=max_dist, **kwargs) for p in pairs]


def min_distance(arm: Manipulator, obstacles: Any, Q: Any, max_dist: float = np.inf, *,
                 chest: RigidBody | None = None, tol: float = DEFAULT_TOL,
                 max_iter: int = DEFAULT_MAX_ITER) -> np.ndarray:
    """Minimum arm-obstacle distance of every configuration of a batch, with no Python loop
    over configurations (the engine of the maps; e.g. the true distance along ``res.q``).

    Args:
        arm: the arm. obstacles, chest, max_dist, tol, max_iter: as
            :func:`cspace_distance_map`.
        Q: (B, n) configurations (or one (n,)).

    Returns:
        (B,) distances, m (a float for one (n,) configuration): for each configuration the
        minimum over every pair whose AABBs come within ``max_dist``, inf if none does;
        equal to ``arm.compute_dist(obstacles, q, max_dist).min_dist`` (and the chest's).
    """
    if not isinstance(arm, Manipulator):
        raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
    Qa = arm.check_q(Q, "Q")
    single = Qa.ndim == 1
    Qa = np.atleast_2d(Qa)
    target = PairTargets(arm, obstacles, chest)
    tol, max_iter = check_options(tol, max_iter)
    d, _ = target.min_distance(Qa, np.arange(arm.n_primitives), check_max_dist(max_dist),
                               tol, max_iter)
    return float(d[0]) if single else d


class PairTargets:
    """Obstacle primitives (packed) and which arm primitive may meet which obstacle."""

    def __init__(self, arm: Manipulator, obstacles: Any, chest: RigidBody | None) -> None:
        try:
            obst = as_obstacle_arrays(obstacles)
        except TypeError as exc:
            raise ValueError(f"obstacles: {exc}") from exc
        parts = [obst] if len(obst) else []
        m = arm.n_primitives
        allowed = [np.ones((m, len(obst)), dtype=bool)] if len(obst) else []
        if chest is not None:
            if not isinstance(chest, RigidBody):
                raise ValueError(f"chest must be a RigidBody (e.g. davinci.chest), got "
                                 f"{type(chest).__name__}")
            carr = chest.primitive_arrays()
            ok = np.ones((m, len(carr)), dtype=bool)
            for lk, prim, obst in arm.chest_excluded:
                hit = arm.primitive_link == lk
                if prim is not None:
                    hit &= arm.primitive_index_in_link == prim
                if obst is None:
                    ok[hit] = False
                elif obst < len(carr):
                    ok[hit, obst] = False
            parts.append(carr)
            allowed.append(ok)
        if not parts:
            raise ValueError("obstacles: give at least one obstacle primitive or a chest")
        self.obst = PrimitiveArrays(*(np.concatenate([getattr(p, f) for p in parts])
                                      for f in ("kind", "rot", "pos", "half")))
        self.lo, self.hi = aabb(self.obst)
        self.allowed = np.concatenate(allowed, axis=1)            # (m, K)
        self.arm = arm
        ref = arm.primitive_arrays(arm.q0)
        self.kind, self.half = ref.kind, ref.half                 # (m,), (m, 3)

    @property
    def n_pairs(self) -> int:
        """Allowed (arm primitive, obstacle) pairs."""
        return int(self.allowed.sum())

    def min_distance(self, Q: np.ndarray, prims: np.ndarray, max_dist: float, tol: float,
                     max_iter: int) -> tuple[np.ndarray, int]:
        """(B,) minimum over the pairs of arm primitives ``prims`` (p,) and every allowed
        obstacle, for configurations Q (B, n); and the number of exact distances computed
        (one compiled branch-and-bound pass, ``robots.kernels.min_distance_batch``)."""
        arm, o = self.arm, self.obst
        B = Q.shape[0]
        best = np.full(B, np.inf)
        exact = np.zeros(1, dtype=np.int64)
        prims = np.ascontiguousarray(prims, dtype=np.int64)
        allowed = np.ascontiguousarray(self.allowed[prims])
        if B == 0 or not allowed.any():
            return best, 0
        ka = arm.kernel_arrays
        robot_kernels.min_distance_batch(
            np.ascontiguousarray(Q, dtype=np.float64), *ka.dh, ka.link, ka.local, ka.kind, ka.half, prims, o.kind, o.half, o.rot,
            o.pos, self.lo, self.hi, allowed, float(max_dist), float(tol), int(max_iter), best,
            exact)
        return best, int(exact[0])
