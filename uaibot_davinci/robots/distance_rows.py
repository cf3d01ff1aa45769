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

from ..collision.aabb import aabb, extent_consts, extent_soa
from ..collision.distance import pair_consts, pairs_soa
from ..collision.primitives import Ball, Box, Cylinder, PrimitiveArrays, pack
from .chain import _C1, _C2
from .manipulator import Manipulator, RigidBody

__all__ = ["DistanceRows", "ArmDistances", "as_obstacle_arrays"]

STATIC, SELF, ARM = 0, 1, 2
_ONES6 = np.ones(6)


@dataclass(slots=True)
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
        iterations: (k,) alternating-projection sweeps the pair took.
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
    iterations: np.ndarray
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
            excluded = {_link_pair(p, arm.n, "exclude_self_pairs")
                        for p in list(arm.self_excluded_pairs) + list(exclude_self_pairs)}
            ia, ib = np.triu_indices(m, 1)
            keep = (links[ib] - links[ia]) >= min_link_gap
            if excluded:                               # link pairs as codes lo * n + hi
                codes = [a * arm.n + b for a, b in excluded]
                keep &= ~np.isin(links[ia] * arm.n + links[ib], codes)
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
        # warm-start cache per candidate pair, one gather and one scatter per step: rows 0:3
        # the last witness on a (a's frame), 3:6 the predicted next one, 6 is 1.0 where the
        # pair ran in the last step
        self._warm = np.zeros((7, offset))
        self._expect_open = True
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
        self._warm[6] = 0.0
        self._expect_open = True

    def _build_pool(self) -> None:
        """Fix, once, where every candidate pair's primitives sit in one pool of primitives,
        and everything about the candidates that does not change from step to step.

        Pool layout (columns): [arm primitives (this step) | static primitives of every static
        family (constant) | each other arm's primitives (their step)]. Pair i of the
        concatenated candidates is (arm primitive ``_ca[i]``, pool primitive ``_cb[i]``).
        Structure of arrays: ``_pool`` (15, N) rows [rot (9, row-major) | pos (3) | half (3)],
        so that a pair batch is one gather per side and the kernel reads rows, not strides.
        """
        arm = self.arm
        m = arm.n_primitives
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
        self._cmu2 = cat(mu, np.float64) ** 2
        cfam = cat(fam, np.int64)
        total = sum(sizes)
        kind = np.zeros(total, dtype=np.int64)
        self._pool = np.zeros((15, total))
        # world AABBs as [lo; -hi] and [-hi; lo] (6, N): the per-axis gaps of a pair are the
        # positive parts of one sum, _box_s[:, a] + _box_t[:, b]
        self._box_s = np.zeros((6, total))
        self._box_t = np.zeros((6, total))
        # what each pool primitive is, for the rows' labels: its link (-1 for a static
        # obstacle) and its index (within its link, or within its obstacle list)
        link = np.full(total, -1, dtype=np.int64)
        index = np.zeros(total, dtype=np.int64)

        def put(sl, packed_kind, half):
            kind[sl] = packed_kind
            self._pool[12:15, sl] = half.T

        put(slice(0, m), arm._packed.kind, arm._packed.half)
        link[:m], index[:m] = arm._packed.link, arm._packed.index_in_link
        off = m
        for f in self.families:
            if f.kind == STATIC:
                sl = slice(off, off + len(f.statics))
                put(sl, f.statics.kind, f.statics.half)
                self._pool[0:9, sl] = f.statics.rot.reshape(-1, 9).T
                self._pool[9:12, sl] = f.statics.pos.T
                self._set_boxes(sl, f.static_lo.T, f.static_hi.T)
                index[sl] = np.arange(len(f.statics))
                off += len(f.statics)
        for _, f, o in self._other_slots:
            sl = slice(o, o + f.other.n_primitives)
            put(sl, f.other._packed.kind, f.other._packed.half)
            link[sl], index[sl] = f.other._packed.link, f.other._packed.index_in_link
        self._extent_consts = {id(c): extent_consts(c._packed.kind, c._packed.half)
                               for c in [arm] + [f.other for _, f, _o in self._other_slots]}
        # per candidate: the kernel's constants, the labels [link, index] of both sides and
        # which row of arm.link_masks each side's Jacobian rows take (the zero row n for a
        # side that is not this arm's)
        ca, cb = self._ca, self._cb
        self._cand_ct = pair_consts(kind[ca], self._pool[12:15, ca].T, kind[cb],
                                    self._pool[12:15, cb].T)
        self._cand_labels = np.stack((link[ca], index[ca], link[cb], index[cb]))
        fam_kind = np.array([f.kind for f in self.families] + [STATIC], dtype=np.int64)
        is_self = fam_kind[cfam] == SELF
        self._cand_mask = np.stack((link[ca], np.where(is_self, link[cb], arm.n)))
        self._masks_t = np.ascontiguousarray(arm.link_masks.T)
        self._fam_bounds = np.array([f.offset for f in self.families] + [len(ca)])

    def _set_boxes(self, sl: slice, lo: np.ndarray, hi: np.ndarray) -> None:
        """Write world AABBs (3, s) of pool columns ``sl``."""
        self._box_s[:3, sl] = lo
        np.negative(hi, out=self._box_s[3:, sl])
        self._box_t[:3, sl] = self._box_s[3:, sl]
        self._box_t[3:, sl] = lo

    def _place(self, chain: Manipulator, F: np.ndarray, sl: slice) -> None:
        """World poses and AABBs of ``chain``'s primitives (frames F) into pool columns sl."""
        H = chain.primitive_htm_from_frames(F)
        rot = self._pool[0:9, sl]
        rot[...] = H[:, :3, :3].reshape(-1, 9).T
        pos = self._pool[9:12, sl]
        pos[...] = H[:, :3, 3].T
        ext = extent_soa(rot, self._extent_consts[id(chain)])
        self._set_boxes(sl, pos - ext, pos + ext)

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
        # world primitives of the arm (and of other arms) written into the pool in place
        self._place(arm, F, slice(0, arm.n_primitives))
        other_frames = {}
        for fi, f, o in self._other_slots:
            Fo = f.other.frames(self._other_q(f.other, fi, q_others))
            other_frames[fi] = Fo
            self._place(f.other, Fo, slice(o, o + f.other.n_primitives))

        # broad phase: every family's candidates in one vectorised AABB test
        gap = self._box_s.take(self._ca, axis=1)
        gap += self._box_t.take(self._cb, axis=1)
        np.maximum(gap, 0.0, out=gap)
        gap *= gap
        rows = np.flatnonzero(np.dot(_ONES6, gap) < self._cmu2)
        # candidates are stored family by family, so each family's rows are one slice
        cut = np.searchsorted(rows, self._fam_bounds)
        k = len(rows)
        if k == 0:
            return self._empty(other_frames)
        pa = self._pool.take(self._ca.take(rows), axis=1)
        pb = self._pool.take(self._cb.take(rows), axis=1)
        # narrow phase: one warm-started alternating-projection call for all pairs.
        # Warm start: the witness point on a predicted from the last two steps (the last one
        # plus its change: along an edge the witness slides faster than the link moves),
        # kept in a's own frame so that it moves with its link; the centre of a for pairs
        # that were not computed in the previous step. Only the start point changes; the
        # certified stopping rule decides when a pair is done.
        warm = self._warm.take(rows, axis=1)
        ok = warm[6]
        u0 = warm[3:6] * ok
        res = pairs_soa(pa[0:9].reshape(3, 3, k), pa[9:12], pb[0:9].reshape(3, 3, k), pb[9:12],
                        self._cand_ct.take(rows, axis=1), u0, self.tol, self.max_iter,
                        jac_first=self._expect_open)
        # open pairs come in runs (a witness sliding along an edge for many steps): expect
        # them next step when this one had some
        self._expect_open = bool(res.iterations.max() > 1)
        new = res.local_a
        nxt = warm[3:6]
        np.subtract(new, warm[0:3], out=nxt)
        nxt *= ok
        nxt += new
        warm[0:3] = new
        warm[6] = 1.0
        self._warm[6] = 0.0
        self._warm[:, rows] = warm

        # rows n^T (J_xa - J_xb), J_xb = 0 unless the b side is this arm's too (self pairs):
        # both sides' [x x n, n] in one product with the arm's weights, masked per link
        world = res.world                                   # [point_a, point_b, normal]
        pts, nrm = world[:2], world[2]
        cross = pts.take(_C1, axis=1)
        cross *= nrm.take(_C2, axis=0)
        rest = pts.take(_C2, axis=1)
        rest *= nrm.take(_C1, axis=0)
        cross -= rest
        X = np.empty((6, 2, k))                             # [x x n; n] of both sides
        X[:3] = cross.transpose(1, 0, 2)
        X[3:] = nrm[:, None, :]
        both = arm.normal_row_weights(F).T @ X.reshape(6, 2 * k)    # (n, 2k)
        both *= self._masks_t.take(self._cand_mask.take(rows, axis=1).ravel(), axis=1)
        jac = np.subtract(both[:, :k], both[:, k:]).T       # (k, n)

        wt = np.ascontiguousarray(world.transpose(0, 2, 1))  # (3, k, 3)
        lab = self._cand_labels.take(rows, axis=1)
        out: dict[str, DistanceRows] = {}
        cut = cut.tolist()
        for fi, f in enumerate(self.families):
            sl = slice(cut[fi], cut[fi + 1])
            jac_other = None
            if f.kind == ARM:
                jac_other = -f.other.normal_jacobian_rows(other_frames[fi], lab[2, sl],
                                                          wt[1, sl], wt[2, sl])
            out[f.name] = DistanceRows(
                dist=res.dist[sl], jac=jac[sl], point_robot=wt[0, sl], point_obstacle=wt[1, sl],
                normal=wt[2, sl], link=lab[0, sl], primitive=lab[1, sl], obstacle=lab[3, sl],
                obstacle_link=lab[2, sl], intersecting=res.intersecting[sl],
                converged=res.converged[sl], iterations=res.iterations[sl], jac_other=jac_other)
        return out

    def _empty(self, other_frames: dict) -> dict[str, DistanceRows]:
        """Rows of a step where no candidate pair survived the broad phase."""
        self._warm[6] = 0.0
        self._expect_open = True
        z3, zi = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        out = {}
        for fi, f in enumerate(self.families):
            out[f.name] = DistanceRows(
                dist=np.zeros(0), jac=np.zeros((0, self.arm.n)), point_robot=z3,
                point_obstacle=z3, normal=z3, link=zi, primitive=zi, obstacle=zi,
                obstacle_link=zi, intersecting=np.zeros(0, bool), converged=np.zeros(0, bool), iterations=zi,
                jac_other=np.zeros((0, f.other.n)) if f.kind == ARM else None)
        return out

    def _other_q(self, other: Manipulator, fi: int, q_others: Any) -> np.ndarray:
        if q_others is None:
            return other.q0
        if isinstance(q_others, Mapping):
            return other.check_q(q_others.get(other.name, other.q0), f"q_others[{other.name!r}]")
        arm_fams = [f for f in self.families if f.kind == ARM]
        pos = arm_fams.index(self.families[fi])
        return other.check_q(q_others[pos], f"q_others[{pos}]")


def _link_pair(pair: Any, n_links: int, name: str) -> tuple[int, int]:
    """A (link, link) pair as sorted ints, checked against the arm's n links."""
    try:
        a, b = (int(v) for v in pair)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must hold (link, link) pairs of ints, got {pair!r}") from exc
    if not (0 <= a < n_links and 0 <= b < n_links):
        raise ValueError(f"{name}: links must lie in 0..{n_links - 1}, got {pair!r}")
    return (a, b) if a <= b else (b, a)
