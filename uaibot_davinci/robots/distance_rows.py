"""Distance rows of an arm: pair distances turned into Jacobian rows (thesis 3.4-3.5, 3.8-3.9).

One :class:`ArmDistances` object holds, for one arm, every *family* of primitive pairs whose
distance the controller needs: static obstacles (walls), the chest, the arm itself, and other
arms. Each control step then runs one data path with no Python loop over pairs:

    frames -> world primitives -> AABBs -> prune every family's candidate pairs by its mu
      -> ONE batched alternating-projection call for all surviving pairs (warm-started from the
         previous step's witness points) -> point Jacobians -> rows d, J = n^T (J_xa - J_xb)

where n is the unit vector from the obstacle's witness point to the robot's (the gradient of
the distance, equation 3.4). For a static obstacle J_xb = 0; for self-collision both terms are
the arm's; for another arm J_xb belongs to that arm and its rows are kept in ``jac_other``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..collision.aabb import aabb, aabb_distance
from ..collision.distance import distance_pairs
from ..collision.primitives import Ball, Box, Cylinder, PrimitiveArrays, pack
from .manipulator import Manipulator, RigidBody

__all__ = ["DistanceRows", "ArmDistances", "as_obstacle_arrays"]

STATIC, SELF, ARM = 0, 1, 2


@dataclass(frozen=True)
class DistanceRows:
    """Distance rows of k primitive pairs that survived AABB pruning.

    Attributes:
        dist: (k,) distance, m (0 for intersecting pairs).
        jac: (k, n) d(dist)/dq of the arm (equation 3.4).
        point_robot: (k, 3) witness point on the arm's primitive, world.
        point_obstacle: (k, 3) witness point on the other primitive, world.
        normal: (k, 3) unit vector from point_obstacle to point_robot (usable when intersecting).
        link: (k,) link of the arm's primitive.
        primitive: (k,) index of the arm's primitive within its link (UAIBot's numbering).
        obstacle: (k,) which obstacle: index in the obstacle list (static / chest: primitive
            index), or the other primitive's index within its link (self / other arm).
        obstacle_link: (k,) the other primitive's link (self / other arm), -1 for static ones.
        intersecting: (k,) the pair overlaps.
        converged: (k,) alternating projections met the tolerance.
        jac_other: (k, n_other) d(dist)/dq_other for rows against another arm, else None.
    """

    dist: np.ndarray
    jac: np.ndarray
    point_robot: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    link: np.ndarray
    primitive: np.ndarray
    obstacle: np.ndarray
    obstacle_link: np.ndarray
    intersecting: np.ndarray
    converged: np.ndarray
    jac_other: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.dist.shape[0])

    @property
    def min_dist(self) -> float:
        """Smallest distance of the rows (inf when there is none)."""
        return float(self.dist.min()) if len(self) else float("inf")


def as_obstacle_arrays(obstacles: Any, name: str = "obstacles") -> PrimitiveArrays:
    """Pack obstacles (primitives, a RigidBody such as the chest, or packed arrays) into one set."""
    if isinstance(obstacles, PrimitiveArrays):
        return obstacles
    if isinstance(obstacles, RigidBody):
        return obstacles.primitive_arrays()
    if isinstance(obstacles, (Box, Cylinder, Ball)):
        return pack([obstacles])
    prims = []
    for i, o in enumerate(obstacles):
        if isinstance(o, RigidBody):
            prims.extend(o.primitives)
        elif isinstance(o, (Box, Cylinder, Ball)):
            prims.append(o)
        else:
            raise TypeError(f"{name}[{i}] must be a Box, Cylinder, Ball or RigidBody, "
                            f"got {type(o).__name__}")
    return pack(prims)


@dataclass
class _Family:
    name: str
    kind: int
    max_dist: float
    ia: np.ndarray            # (P,) arm primitive (packed index) of each candidate pair
    ib: np.ndarray            # (P,) other primitive: index into its own set
    other: Manipulator | None = None
    statics: PrimitiveArrays | None = None
    static_lo: np.ndarray | None = None
    static_hi: np.ndarray | None = None
    offset: int = 0           # first row of this family in the warm-start cache


class ArmDistances:
    """All distance rows one control step of ``arm`` needs, computed in one batch.

    Args:
        arm: the controlled arm.
        obstacles: static obstacles (walls): primitives, a RigidBody, or packed arrays.
        chest: the cart's chest (a RigidBody); its rows leave out ``arm.chest_excluded``.
        self_collision: add the arm's own pairs with links j >= i + ``min_link_gap``,
            leaving out ``arm.self_excluded_pairs`` and ``exclude_self_pairs`` (link pairs).
        other_arms: arms whose primitives are obstacles that move with their own q.
        max_dist: AABB pruning distance (mu) for the obstacles and the chest, m.
        max_dist_self: mu_auto, for self and arm-to-arm pairs, m.
        tol, max_iter: alternating-projection stopping rule (see collision.distance).
    """

    def __init__(self, arm: Manipulator, obstacles: Any = (), chest: RigidBody | None = None,
                 self_collision: bool = False, other_arms: Sequence[Manipulator] = (),
                 max_dist: float = 0.5, max_dist_self: float = 0.25, min_link_gap: int = 2,
                 exclude_self_pairs: Iterable[tuple[int, int]] = (), tol: float = 1e-7,
                 max_iter: int = 200) -> None:
        if not isinstance(arm, Manipulator):
            raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
        for nm, v in (("max_dist", max_dist), ("max_dist_self", max_dist_self)):
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"{nm} must be a positive number of metres (inf allowed), got {v!r}")
        self.arm = arm
        self.tol, self.max_iter = float(tol), int(max_iter)
        m = arm.n_primitives
        links, in_link = arm.primitive_link, arm.primitive_index_in_link
        fams: list[_Family] = []

        obst = as_obstacle_arrays(obstacles)
        if len(obst):
            ia, ib = [a.ravel() for a in np.meshgrid(np.arange(m), np.arange(len(obst)), indexing="ij")]
            fams.append(self._static_family("external", obst, ia, ib, max_dist))
        if chest is not None:
            if not isinstance(chest, RigidBody):
                raise TypeError(f"chest must be a RigidBody, got {type(chest).__name__}")
            carr = chest.primitive_arrays()
            ia, ib = [a.ravel() for a in np.meshgrid(np.arange(m), np.arange(len(carr)), indexing="ij")]
            keep = np.ones(ia.shape, dtype=bool)
            for link, prim in arm.chest_excluded:
                hit = links[ia] == link
                if prim is not None:
                    hit &= in_link[ia] == prim
                keep &= ~hit
            fams.append(self._static_family("chest", carr, ia[keep], ib[keep], max_dist))
        if self_collision:
            excluded = {tuple(sorted(p)) for p in list(arm.self_excluded_pairs) + list(exclude_self_pairs)}
            ia, ib = np.triu_indices(m, 1)
            keep = (links[ib] - links[ia]) >= min_link_gap
            keep &= np.array([(int(links[a]), int(links[b])) not in excluded for a, b in zip(ia, ib)],
                             dtype=bool) if len(ia) else keep
            fams.append(_Family("self", SELF, float(max_dist_self), ia[keep], ib[keep]))
        for k, other in enumerate(other_arms):
            if not isinstance(other, Manipulator) or other is arm:
                raise ValueError(f"other_arms[{k}] must be another Manipulator")
            ia, ib = [a.ravel() for a in np.meshgrid(np.arange(m), np.arange(other.n_primitives),
                                                      indexing="ij")]
            fams.append(_Family(f"arm:{other.name}", ARM, float(max_dist_self), ia, ib, other=other))
        offset = 0
        for f in fams:
            f.offset = offset
            offset += len(f.ia)
        self.families = fams
        self._warm_a = np.zeros((offset, 3))
        self._warm_b = np.zeros((offset, 3))
        self._warm_ok = np.zeros(offset, dtype=bool)

    @staticmethod
    def _static_family(name: str, arr: PrimitiveArrays, ia: np.ndarray, ib: np.ndarray,
                       max_dist: float) -> _Family:
        lo, hi = aabb(arr)
        return _Family(name, STATIC, float(max_dist), ia, ib, statics=arr, static_lo=lo, static_hi=hi)

    @property
    def family_names(self) -> list[str]:
        """Names of the pair families, in the order :meth:`compute` returns them."""
        return [f.name for f in self.families]

    def reset_warm_start(self) -> None:
        """Forget the previous step's witness points."""
        self._warm_ok[:] = False

    def compute(self, q: Any, q_others: Mapping[str, Any] | Sequence[Any] | None = None,
                F: np.ndarray | None = None, check: bool = True) -> dict[str, DistanceRows]:
        """Rows of every family at configuration ``q`` (n,).

        Args:
            q: the arm's configuration (n,).
            q_others: configurations of ``other_arms`` (a sequence in their order, or a mapping
                by arm name); default: their ``q0``.
            F: frames of the arm at q (from ``arm.frames(q)``) when the caller has them.
            check: validate q (the controller passes False in its loop).

        Returns:
            ``{family name: DistanceRows}`` ("external", "chest", "self", "arm:<name>").
        """
        arm = self.arm
        if check:
            q = arm.check_q(q)
            if q.ndim != 1:
                raise ValueError(f"q must have shape ({arm.n},), got {q.shape}")
        if F is None:
            F = arm.frames(q)
        prims = arm.primitive_arrays_from_frames(F)
        lo, hi = aabb(prims)

        others: dict[str, tuple[np.ndarray, PrimitiveArrays, np.ndarray, np.ndarray]] = {}
        pools = [prims]
        pool_start = [0] * len(self.families)  # where each family's "b" primitives sit in the pool
        start = len(prims)
        for fi, f in enumerate(self.families):
            if f.kind == SELF:
                continue
            if f.kind == ARM:
                qo = self._other_q(f.other, fi, q_others)
                Fo = f.other.frames(qo)
                po = f.other.primitive_arrays_from_frames(Fo)
                olo, ohi = aabb(po)
                others[f.name] = (Fo, po, olo, ohi)
                pools.append(po)
            else:
                pools.append(f.statics)
            pool_start[fi] = start
            start += len(pools[-1])
        # candidate pruning per family (a few vectorised calls per family)
        sel_rows, sel_a, sel_b, sel_fam = [], [], [], []
        for fi, f in enumerate(self.families):
            if len(f.ia) == 0:
                continue
            if f.kind == STATIC:
                blo, bhi = f.static_lo[f.ib], f.static_hi[f.ib]
            elif f.kind == SELF:
                blo, bhi = lo[f.ib], hi[f.ib]
            else:
                blo, bhi = others[f.name][2][f.ib], others[f.name][3][f.ib]
            d_aabb = aabb_distance(lo[f.ia], hi[f.ia], blo, bhi)
            idx = np.flatnonzero(d_aabb < f.max_dist)
            sel_rows.append(idx + f.offset)
            sel_a.append(f.ia[idx])
            sel_b.append(f.ib[idx] + pool_start[fi])
            sel_fam.append(np.full(idx.shape[0], fi))
        if sel_rows:
            rows = np.concatenate(sel_rows)
            ia = np.concatenate(sel_a)
            ib = np.concatenate(sel_b)
            fam = np.concatenate(sel_fam)
        else:
            rows = ia = ib = fam = np.zeros(0, dtype=np.int64)
        pool = _concat(pools)
        A, B = prims.take(ia), pool.take(ib)
        ok = self._warm_ok[rows]
        warm_a = np.where(ok[:, None], self._warm_a[rows], A.pos)
        warm_b = np.where(ok[:, None], self._warm_b[rows], B.pos)
        res = distance_pairs(A, B, warm_a=warm_a, warm_b=warm_b, tol=self.tol, max_iter=self.max_iter)
        self._warm_a[rows] = res.point_a
        self._warm_b[rows] = res.point_b
        self._warm_ok[:] = False
        self._warm_ok[rows] = True

        # Jacobians: every witness point that rides on the arm, in one call
        links = arm.primitive_link
        is_self = np.zeros(len(rows), dtype=bool)
        for fi, f in enumerate(self.families):
            if f.kind == SELF:
                is_self |= fam == fi
        pts = np.concatenate([res.point_a, res.point_b[is_self]])
        plinks = np.concatenate([links[ia], links[ib[is_self]]])
        Jp = arm.jac_points_from_frames(F, plinks, pts)  # (k + s, 3, n)
        k = len(rows)
        jac = np.einsum("ki,kin->kn", res.normal, Jp[:k])
        if is_self.any():
            jac[is_self] -= np.einsum("ki,kin->kn", res.normal[is_self], Jp[k:])

        out: dict[str, DistanceRows] = {}
        for fi, f in enumerate(self.families):
            sl = np.flatnonzero(fam == fi)
            jac_other = None
            if f.kind == STATIC:
                ob, ob_link = f.ib[rows[sl] - f.offset], np.full(len(sl), -1)
            elif f.kind == SELF:
                jb = ib[sl]
                ob, ob_link = arm.primitive_index_in_link[jb], links[jb]
            else:
                Fo, po, _, _ = others[f.name]
                jb = ib[sl] - pool_start[fi]
                ob, ob_link = f.other.primitive_index_in_link[jb], f.other.primitive_link[jb]
                Jo = f.other.jac_points_from_frames(Fo, ob_link, res.point_b[sl])
                jac_other = -np.einsum("ki,kin->kn", res.normal[sl], Jo)
            out[f.name] = DistanceRows(
                dist=res.dist[sl], jac=jac[sl], point_robot=res.point_a[sl],
                point_obstacle=res.point_b[sl], normal=res.normal[sl], link=links[ia[sl]],
                primitive=arm.primitive_index_in_link[ia[sl]], obstacle=ob, obstacle_link=ob_link,
                intersecting=res.intersecting[sl], converged=res.converged[sl], jac_other=jac_other)
        return out

    def _other_q(self, other: Manipulator, fi: int, q_others: Any) -> np.ndarray:
        if q_others is None:
            return other.q0
        if isinstance(q_others, Mapping):
            return other.check_q(q_others.get(other.name, other.q0), f"q_others[{other.name!r}]")
        arm_fams = [f for f in self.families if f.kind == ARM]
        pos = arm_fams.index(self.families[fi])
        return other.check_q(q_others[pos], f"q_others[{pos}]")


def _concat(sets: list[PrimitiveArrays]) -> PrimitiveArrays:
    if len(sets) == 1:
        return sets[0]
    return PrimitiveArrays(np.concatenate([s.kind for s in sets]), np.concatenate([s.rot for s in sets]),
                           np.concatenate([s.pos for s in sets]), np.concatenate([s.half for s in sets]))
