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

from ..collision.aabb import _extent, aabb
from ..collision.distance import _distance_pairs, distance_pairs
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
    pool_offset: int = 0      # where its b primitives start in the per-step pool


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
        self._warm_a = np.zeros((offset, 3))       # last witness on a, in a's frame
        self._warm_next = np.zeros((offset, 3))    # predicted next witness, a's frame
        self._warm_ok = np.zeros(offset, dtype=bool)
        self._build_pool()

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

    def _build_pool(self) -> None:
        """Fix, once, where every candidate pair's primitives sit in one pool of primitives.

        Pool layout: [arm primitives (this step) | static primitives of every static family
        (constant) | each other arm's primitives (their step)]. Pair i of the concatenated
        candidates is (arm primitive ``_ca[i]``, pool primitive ``_cb[i]``).
        """
        m = self.arm.n_primitives
        statics = [f.statics for f in self.families if f.kind == STATIC]
        start = m + sum(len(s) for s in statics)
        sizes = [m] + [len(s) for s in statics]
        s_off = m
        ca, cb, mu, fam = [], [], [], []
        self._other_slots: list[tuple[int, _Family, int]] = []
        for fi, f in enumerate(self.families):
            if f.kind == STATIC:
                off, s_off = s_off, s_off + len(f.statics)
            elif f.kind == SELF:
                off = 0
            else:
                off = start
                self._other_slots.append((fi, f, start))
                start += f.other.n_primitives
                sizes.append(f.other.n_primitives)
            f.pool_offset = off
            ca.append(f.ia)
            cb.append(f.ib + off)
            mu.append(np.full(len(f.ia), f.max_dist))
            fam.append(np.full(len(f.ia), fi))
        cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))
        self._ca, self._cb = cat(ca, np.int64), cat(cb, np.int64)
        self._cmu, self._cfam = cat(mu, np.float64), cat(fam, np.int64)
        self._cmu2 = self._cmu * self._cmu
        total = sum(sizes)
        self._pool_kind = np.zeros(total, dtype=np.int64)
        # one row per primitive [rot (9) | pos (3) | half (3)], so a pair batch is one gather;
        # rot, pos and half are views into it
        self._pool_f = np.zeros((total, 15))
        self._pool_rot = self._pool_f[:, :9].reshape(total, 3, 3)
        self._pool_pos = self._pool_f[:, 9:12]
        self._pool_half = self._pool_f[:, 12:15]
        # what each pool primitive is, for the rows' labels: its link (-1 for a static
        # obstacle) and its index (within its link, or within its obstacle list)
        self._pool_link = np.full(total, -1, dtype=np.int64)
        self._pool_index = np.zeros(total, dtype=np.int64)
        self._pool_link[:m] = self.arm._packed.link
        self._pool_index[:m] = self.arm._packed.index_in_link
        # AABBs as one (N, 2, 3) array [lo; hi] so the broad phase gathers once per side
        self._pool_box = np.zeros((total, 2, 3))
        self._pool_kind[:m] = self.arm._packed.kind
        self._pool_half[:m] = self.arm._packed.half
        off = m
        for f in self.families:
            if f.kind == STATIC:
                sl = slice(off, off + len(f.statics))
                self._pool_kind[sl], self._pool_rot[sl] = f.statics.kind, f.statics.rot
                self._pool_pos[sl], self._pool_half[sl] = f.statics.pos, f.statics.half
                self._pool_box[sl, 0], self._pool_box[sl, 1] = f.static_lo, f.static_hi
                self._pool_index[sl] = np.arange(len(f.statics))
                off += len(f.statics)
        for _, f, o in self._other_slots:
            sl = slice(o, o + f.other.n_primitives)
            self._pool_kind[sl], self._pool_half[sl] = f.other._packed.kind, f.other._packed.half
            self._pool_link[sl] = f.other._packed.link
            self._pool_index[sl] = f.other._packed.index_in_link
        self._fam_kind = np.array([f.kind for f in self.families], dtype=np.int64)
        self._cself = self._fam_kind[self._cfam] == SELF if len(self._cfam) else np.zeros(0, bool)
        self._fam_bounds = np.array([f.offset for f in self.families] + [len(self._ca)])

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
        m = arm.n_primitives
        # world primitives of the arm (and of other arms) written into the pool in place
        H = arm.primitive_htm_from_frames(F)
        self._pool_rot[:m] = H[:, :3, :3]
        self._pool_pos[:m] = H[:, :3, 3]
        ext = _extent_of(self._pool_kind[:m], self._pool_rot[:m], self._pool_half[:m])
        box = self._pool_box
        box[:m, 0] = self._pool_pos[:m] - ext
        box[:m, 1] = self._pool_pos[:m] + ext
        other_frames = {}
        for fi, f, o in self._other_slots:
            Fo = f.other.frames(self._other_q(f.other, fi, q_others))
            other_frames[fi] = Fo
            Ho = f.other.primitive_htm_from_frames(Fo)
            sl = slice(o, o + f.other.n_primitives)
            self._pool_rot[sl], self._pool_pos[sl] = Ho[:, :3, :3], Ho[:, :3, 3]
            ext = _extent_of(self._pool_kind[sl], self._pool_rot[sl], self._pool_half[sl])
            box[sl, 0], box[sl, 1] = self._pool_pos[sl] - ext, self._pool_pos[sl] + ext

        # broad phase: every family's candidates in one vectorised AABB test
        ca, cb = self._ca, self._cb
        ba, bb = box[ca], box[cb]
        gap = np.maximum(np.maximum(ba[:, 0] - bb[:, 1], bb[:, 0] - ba[:, 1]), 0.0)
        rows = np.flatnonzero(np.einsum("ij,ij->i", gap, gap) < self._cmu2)
        ia, ib = ca[rows], cb[rows]
        # candidates are stored family by family, so each family's rows are one slice
        cut = np.searchsorted(rows, self._fam_bounds)
        k = len(rows)
        fa, fb = self._pool_f[ia], self._pool_f[ib]
        A = PrimitiveArrays(self._pool_kind[ia], fa[:, :9].reshape(k, 3, 3), fa[:, 9:12], fa[:, 12:15])
        B = PrimitiveArrays(self._pool_kind[ib], fb[:, :9].reshape(k, 3, 3), fb[:, 9:12], fb[:, 12:15])
        # narrow phase: one warm-started alternating-projection call for all pairs.
        # Warm start: the witness point on a predicted from the last two steps (the last one
        # plus its change: along an edge the witness slides faster than the link moves),
        # kept in a's own frame so that it moves with its link. Only the start point
        # changes; the certified stopping rule decides when a pair is done.
        ok = self._warm_ok[rows]
        start = A.pos + np.einsum("kij,kj->ki", A.rot, self._warm_next[rows])
        if not ok.all():
            start[~ok] = A.pos[~ok]
        if k:
            res = _distance_pairs(A, B, start, self.tol, self.max_iter)
        else:
            res = distance_pairs(A, B)
        new_local = np.einsum("kji,kj->ki", A.rot, res.point_a - A.pos)
        self._warm_next[rows] = new_local + ok[:, None] * (new_local - self._warm_a[rows])
        self._warm_a[rows] = new_local
        self._warm_ok[:] = False
        self._warm_ok[rows] = True

        # rows n^T (J_xa - J_xb): the arm's witness points, and for self pairs the other one too
        la, pa = self._pool_link[ia], self._pool_index[ia]
        lb, pb = self._pool_link[ib], self._pool_index[ib]
        is_self = self._cself[rows]
        if is_self.any():
            sb = np.flatnonzero(is_self)
            both = arm.normal_jacobian_rows(
                F, np.concatenate((la, lb[sb])), np.concatenate((res.point_a, res.point_b[sb])),
                np.concatenate((res.normal, res.normal[sb])))
            jac = both[:k]
            jac[sb] -= both[k:]
        else:
            jac = arm.normal_jacobian_rows(F, la, res.point_a, res.normal)

        out: dict[str, DistanceRows] = {}
        for fi, f in enumerate(self.families):
            sl = slice(int(cut[fi]), int(cut[fi + 1]))
            jac_other = None
            if f.kind == ARM:
                jac_other = -f.other.normal_jacobian_rows(other_frames[fi], lb[sl],
                                                          res.point_b[sl], res.normal[sl])
            out[f.name] = DistanceRows(
                dist=res.dist[sl], jac=jac[sl], point_robot=res.point_a[sl],
                point_obstacle=res.point_b[sl], normal=res.normal[sl], link=la[sl],
                primitive=pa[sl], obstacle=pb[sl], obstacle_link=lb[sl],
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


def _extent_of(kind: np.ndarray, rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(k, 3) world AABB half extents (no checks)."""
    return _extent(PrimitiveArrays(kind, rot, None, half))  # type: ignore[arg-type]

