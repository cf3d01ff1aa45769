"""The distance engine: every distance row one control step of an arm needs, in one compiled
call (thesis 3.4-3.5, 3.8-3.9); see ``robots.distance_rows`` for the pipeline.

:class:`DistanceEngine` fixes its candidate pairs and their pool of primitives once, then per
step runs broad phase, narrow phase and rows in one kernel (``robots.kernels.rows``) and
hands back a :class:`~.step_rows.StepDistances`. A cart's one-call measurement reads its
tables and shares its state through ``robots.engine_tables``.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .._lazy import LazyModule
from ..collision.moving import Motion, MovingObstacle
from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL, check_options
from .engine_tables import STATE_FIELDS, EngineState, EngineTables, ball_radii
from .packing import DTYPES, Packed, views_of
from .families import (OtherArm, PairFamily, SelfPairs, StaticObstacles, as_obstacle_arrays,
                       check_arm, moving_obstacles, other_configurations)
from .step_rows import DistanceRows, DistanceRowsBatch, StepDistances, family_rows_of

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.robots.kernels")
collision_kernels = LazyModule("uaibot_davinci.collision.kernels")

__all__ = ["DistanceEngine"]


class DistanceEngine:
    """Every distance row one control step of ``arm`` needs, in one compiled call.

    Args:
        arm: the arm (a Manipulator).
        families: :class:`PairFamily` objects (names must differ).
        tol, max_iter: alternating-projection stopping rule (see ``collision.distance``).
    """

    def __init__(self, arm: Any, families: Sequence[PairFamily] = (), tol: float = DEFAULT_TOL,
                 max_iter: int = DEFAULT_MAX_ITER) -> None:
        self.arm = check_arm(arm)
        self.tol, self.max_iter = check_options(tol, max_iter)
        fams = list(families)
        for i, f in enumerate(fams):
            if not isinstance(f, PairFamily):
                raise TypeError(f"families[{i}] must be a PairFamily, got {type(f).__name__}")
        names = [f.name for f in fams]
        for f in fams:
            if names.count(f.name) > 1:
                raise ValueError(f"families: two families are named {f.name!r}; give each a "
                                 "distinct name")
        self.families = fams
        self._names = tuple(names)
        self._index: dict[Any, int] = {**{id(f): i for i, f in enumerate(fams)},
                                       **{f.name: i for i, f in enumerate(fams)}}
        self._build()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.arm.name!r}: "
                + ", ".join(f"{f.name} (mu {f.mu:g} m)" for f in self.families) + ")")

    @property
    def family_names(self) -> list[str]:
        """Names of the pair families, in order (a new list)."""
        return list(self._names)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the pair families, in order (the engine's own tuple: no copy, for the
        per-step results)."""
        return self._names

    def family_index(self, key: Any) -> int:
        """Position of a family (the object or its name) among :attr:`families`, -1 if it
        is not one of them."""
        return self._index.get(id(key) if isinstance(key, PairFamily) else key, -1)

    def _build(self) -> None:
        """Fix, once, where every candidate pair's primitives sit in one pool and everything
        about the candidates that does not change from step to step.

        Pool rows: [arm primitives (this step) | each static family's primitives (fixed) |
        each other arm's primitives (their step)]; labels of both sides of every candidate:
        [link_a, index_a, link_b, index_b].
        """
        arm = self.arm
        m = arm.n_primitives
        others = [f for f in self.families if isinstance(f, OtherArm)]
        statics = [f for f in self.families if isinstance(f, StaticObstacles)]
        total = m + sum(len(f.primitives) for f in statics) + sum(f.other.n_primitives
                                                                  for f in others)
        self._kind = np.zeros(total, dtype=np.int64)
        self._half = np.ones((total, 3))
        self._rot = np.zeros((total, 3, 3))
        self._pos = np.zeros((total, 3))
        self._lo = np.zeros((total, 3))
        self._hi = np.zeros((total, 3))
        link = np.full(total, -1, dtype=np.int64)
        index = np.zeros(total, dtype=np.int64)
        self._kind[:m], self._half[:m] = arm.primitive_kind, arm.primitive_half
        link[:m], index[:m] = arm.primitive_link, arm.primitive_index_in_link
        off = m
        offsets: dict[int, int] = {}
        for f in statics:
            p = f.primitives
            sl = slice(off, off + len(p))
            self._kind[sl], self._half[sl] = p.kind, p.half
            self._rot[sl], self._pos[sl] = p.rot, p.pos
            index[sl] = np.arange(len(p))
            offsets[id(f)] = off
            off += len(p)
        self._static_offsets = dict(offsets)
        static_end = off
        self._other_slots: list[tuple[OtherArm, int]] = []
        for f in others:
            o = f.other
            sl = slice(off, off + o.n_primitives)
            self._kind[sl], self._half[sl] = o.primitive_kind, o.primitive_half
            link[sl], index[sl] = o.primitive_link, o.primitive_index_in_link
            offsets[id(f)] = off
            self._other_slots.append((f, off))
            off += o.n_primitives
        if statics:      # their AABBs never change
            sl = slice(m, static_end)
            collision_kernels.aabb_batch(self._kind[sl], self._half[sl], self._rot[sl],
                                         self._pos[sl], self._lo[sl], self._hi[sl])
        self._build_candidates(others, offsets, static_end)
        self._labels = np.stack((link[self._ca], index[self._ca], link[self._cb], index[self._cb]))
        self._build_buffers(others, total)

    def _build_candidates(self, others: list, offsets: dict, static_end: int) -> None:
        """Every family's candidate pairs in pool rows, sorted family by family and within a
        family by pair of bodies, and the groups of one pair of bodies (see :meth:`_build`)."""
        arm = self.arm
        m = arm.n_primitives
        total = len(self._kind)
        ca, cb, mu2, fam, self_link, other, other_link = [], [], [], [], [], [], []
        for fi, f in enumerate(self.families):
            ia, ib = f.candidates(arm)
            ia, ib = ia.astype(np.int64), ib.astype(np.int64)
            ca.append(ia)
            mu2.append(np.full(len(ia), f.mu * f.mu))
            fam.append(np.full(len(ia), fi, dtype=np.int64))
            none = np.full(len(ia), -1, dtype=np.int64)
            if isinstance(f, SelfPairs):
                cb.append(ib)
                self_link.append(arm.primitive_link[ib])
            else:
                cb.append(ib + offsets[id(f)])
                self_link.append(none)
            if isinstance(f, OtherArm):
                other.append(np.full(len(ia), others.index(f), dtype=np.int64))
                other_link.append(f.other.primitive_link[ib])
            else:
                other.append(none)
                other_link.append(none)

        def cat(xs: list, dtype: Any) -> np.ndarray:
            return np.concatenate(xs).astype(dtype) if xs else np.zeros(0, dtype)

        # bodies for the broad phase: each link of the arm and of every other arm (its
        # primitives' AABBs united per step), each static primitive on its own
        body = np.empty(total, dtype=np.int64)
        body[:m] = arm.primitive_link + 1
        nb = arm.n + 1
        body[m:static_end] = nb + np.arange(static_end - m)
        nb += static_end - m
        for f, off in self._other_slots:
            body[off:off + f.other.n_primitives] = nb + f.other.primitive_link + 1
            nb += f.other.n + 1
        self._body = body
        self._body_lo = np.zeros((max(nb, 1), 3))
        self._body_hi = np.zeros((max(nb, 1), 3))
        # candidates family by family, and within a family by pair of bodies: a group whose
        # bodies' AABBs are mu apart is pruned in one test (its pairs' AABBs lie inside)
        ca_, cb_, fam_ = cat(ca, np.int64), cat(cb, np.int64), cat(fam, np.int64)
        ba, bb = body[ca_], body[cb_]
        order = np.lexsort((cb_, ca_, bb, ba, fam_))
        self._ca, self._cb, self._fam = ca_[order], cb_[order], fam_[order]
        self._mu2 = cat(mu2, np.float64)[order]
        self._self_link = cat(self_link, np.int64)[order]
        self._other = cat(other, np.int64)[order]
        self._other_link = cat(other_link, np.int64)[order]
        P = len(self._ca)
        ba, bb = ba[order], bb[order]
        new_group = np.ones(P, dtype=bool)
        new_group[1:] = ((self._fam[1:] != self._fam[:-1]) | (ba[1:] != ba[:-1])
                         | (bb[1:] != bb[:-1]))
        first = np.flatnonzero(new_group)
        self._grp_start = np.append(first, P).astype(np.int64)
        self._grp_a, self._grp_b = ba[first], bb[first]
        self._grp_mu2 = self._mu2[first]

    def _build_buffers(self, others: list, total: int) -> None:
        """The kernels' other tables and scratch arrays (see :meth:`_build`): the other arms'
        frames, warm starts, the families' row gains, the path check's reaches and motions."""
        arm = self.arm
        m = arm.n_primitives
        P = len(self._ca)
        n_other = max([f.other.n for f in others], default=0)
        self._n_other = n_other
        self._F_others = np.zeros((max(1, len(others)), n_other + 1, 4, 4))
        self._rev_others = np.zeros((max(1, len(others)), max(1, n_other)), dtype=np.bool_)
        for i, f in enumerate(others):
            self._rev_others[i, :f.other.n] = f.other.revolute
        self._width = 11 + arm.n + max(1, n_other)     # kernels.COL_JAC + n + n_other
        ka = arm.kernel_arrays
        self._warm_last = np.zeros((P, 3))
        self._warm_next = np.zeros((P, 3))
        self._warm_ran = np.zeros(P, dtype=np.bool_)
        self._ka = arm.kernel_arrays
        nf = len(self.families)
        self._fam_rows = np.zeros(nf, dtype=np.bool_)
        self._rows_off = np.zeros(nf, dtype=np.bool_)
        self._fam_gain = np.zeros(nf)
        self._fam_dsafe = np.zeros(nf)
        self._fam_vrec = np.zeros((nf, 2))
        self._no_qp = (np.zeros((1, arm.n)), np.zeros(arm.n + 1), np.zeros(arm.n + 1),
                       np.zeros(arm.n + 1, dtype=np.int32))
        self.n_rows_written = 0
        self._no_check = np.full(len(self._ca), np.inf)
        self._cand_dsafe = self._no_check
        self._counts = np.zeros(len(self.families), dtype=np.int64)
        self._mins = np.zeros(len(self.families))
        # the path check (sweep_margin): each arm primitive's reach from its link frame (its
        # offset plus the half diagonal of its local AABB), and how every pool row moves over
        # a step (zero: still; see set_pool_motion)
        ext = np.empty(3)
        self._arm_radius = np.empty(m)
        for p in range(m):
            collision_kernels.aabb_extent(self._kind[p], self._half[p], np.eye(3), ext)
            self._arm_radius[p] = np.linalg.norm(ka.local[p, :3, 3]) + np.linalg.norm(ext)
        self._pool_v = np.zeros((total, 3))
        self._pool_w = np.zeros((total, 3))
        self._pool_acc = np.zeros(total)
        self._pool_reach = np.zeros(total)
        self._pool_radius = ball_radii(self._kind, self._half)
        self._row_of = np.empty(P, dtype=np.int64)
        self._no_sweep = np.zeros(0)
        self._moving = self._moving_rows()
        self._motions: list = []
        #: changes whenever an obstacle moves (a measurement from before is stale)
        self.pose_version = 0
        self._pack()

    def _pack(self) -> None:
        """Lay the kernels' tables in a few buffers (``robots.packing``: a call hands numba
        eight arrays and a layout, not fifty), and make the engine's arrays views of them."""
        ka = self._ka
        theta, d, ca, sa, a, rev, base = ka.dh
        own = {"arm_local": ka.local, "theta": theta, "d": d, "cos_alpha": ca,
               "sin_alpha": sa, "a": a, "base": base, "arm_link": ka.link, "revolute": rev,
               "cand_a": self._ca, "cand_b": self._cb}
        const = Packed(kernels.ENGINE_CONST, {
            name: own[name] if name in own else getattr(self, "_" + name)
            for name in kernels.ENGINE_CONST})
        self._const = const
        (self._mu2, self._grp_mu2, self._body_lo, self._body_hi, self._F_others, self._mins,
         self._arm_radius, self._no_check, self._ca, self._cb, self._fam, self._self_link,
         self._other, self._other_link, self._labels, self._body, self._grp_start,
         self._grp_a, self._grp_b, self._counts, self._row_of, self._rev_others,
         self._rows_off) = (const.view(name) for name in (
             "mu2", "grp_mu2", "body_lo", "body_hi", "F_others", "mins", "arm_radius",
             "no_check", "cand_a", "cand_b", "fam", "self_link", "other", "other_link",
             "labels", "body", "grp_start", "grp_a", "grp_b", "counts", "row_of",
             "rev_others", "rows_off"))
        self._cand_dsafe = self._no_check
        self._dh_seen = self.arm.kernel_dh
        # (the kernels' output shapes: the candidates and the arm are fixed once built)
        P = self._ca.shape[0]
        self._out_shapes = ((P, self._width), (P, kernels.ICOL_LABELS + 4), P)
        self._F_shape = (self.arm.n + 1, 4, 4)
        cf, ci, _, cb = const.buffers
        self._cargs = (cf, ci, cb, const.layout)
        state = Packed(kernels.ENGINE_STATE, {f: getattr(self, "_" + f) for f in STATE_FIELDS})
        self._adopt(state.buffers, state.layout)

    def _adopt(self, buffers: tuple, layout: np.ndarray) -> None:
        """Read and write the state (``robots.kernels.tables.ENGINE_STATE``) in ``buffers``
        (float64, int64, int32, bool) at ``layout`` (one row per state field)."""
        own = [getattr(self, "_" + f) for f in STATE_FIELDS]
        for name, view in zip(STATE_FIELDS, views_of(buffers, layout, own)):
            setattr(self, "_" + name, view)
        sf, si, _, sb = buffers
        #: the tables and the state: the first eight arguments of every engine kernel
        self._tables = self._cargs + (sf, si, sb, np.ascontiguousarray(layout, dtype=np.int64))

    def _refresh_dh(self) -> None:
        """Copy the arm's DH tables and base again when they changed (``set_dh``, a new
        ``htm``: compared by identity)."""
        dh = self.arm.kernel_dh
        if dh is self._dh_seen:
            return
        for name, v in zip(("theta", "d", "cos_alpha", "sin_alpha", "a", "revolute", "base"),
                           dh):
            self._const.view(name)[...] = v
        self._dh_seen = dh

    def _state(self) -> EngineState:
        return EngineState(*(getattr(self, "_" + f) for f in STATE_FIELDS))

    def tables(self) -> EngineTables:
        """This engine's pool and candidate tables (:class:`~.engine_tables.EngineTables`),
        as a cart copies them; the arrays are the engine's own: never to be modified."""
        return EngineTables(
            self._state(), self._ca, self._cb, self._mu2, self._fam, self._self_link,
            self._other, self._other_link, self._labels, self._body, len(self._body_lo),
            self._grp_start, self._grp_a, self._grp_b, self._grp_mu2,
            tuple(self._other_slots), self._arm_radius, self._width)

    def share_state(self, buffers: tuple, layout: np.ndarray) -> None:
        """Work from now on on the state in another's packed ``buffers`` (float64, int64,
        int32, bool, as ``robots.packing.Packed.buffers``) at ``layout`` (one row per field
        of :class:`~.engine_tables.EngineState`, as ``Packed.sub_layout`` gives it: each of
        this engine's shape, holding its values): a cart's, so that what this engine resets
        or moves is what the cart measures, and the cart's call is what it reads."""
        if not (isinstance(buffers, tuple) and len(buffers) == len(DTYPES)):
            raise TypeError("buffers must be a tuple of 4 arrays (float64, int64, int32, bool)")
        self._adopt(buffers, layout)

    def update_static(self, family: "StaticObstacles", obstacles: Any) -> None:
        """Move or resize a static family's obstacles (same number of primitives, in the same
        order) without rebuilding the engine: a moving obstacle in a user's loop."""
        i = self._index.get(id(family), -1)
        if i < 0 or not isinstance(family, StaticObstacles):
            raise ValueError("family must be one of this engine's StaticObstacles")
        new = as_obstacle_arrays(obstacles)
        if len(new) != len(family.primitives):
            raise ValueError(f"obstacles must hold {len(family.primitives)} primitives like "
                             f"{family.name!r}, got {len(new)}")
        family.primitives = new
        off = self._static_offsets[id(family)]
        sl = slice(off, off + len(new))
        self._kind[sl], self._half[sl], self._rot[sl], self._pos[sl] = (new.kind, new.half,
                                                                        new.rot, new.pos)
        collision_kernels.aabb_batch(self._kind[sl], self._half[sl], self._rot[sl],
                                     self._pos[sl], self._lo[sl], self._hi[sl])
        self._pool_radius[sl] = ball_radii(new.kind, new.half)
        family.moving = moving_obstacles(obstacles)
        self._moving = self._moving_rows()
        self.pose_version += 1

    def _moving_rows(self) -> list[tuple[int, MovingObstacle]]:
        """(pool row, obstacle) of every MovingObstacle of the static families."""
        return [(self._static_offsets[id(f)] + i, mo) for f in self.families
                if isinstance(f, StaticObstacles) for i, mo in f.moving]

    @property
    def has_moving(self) -> bool:
        """Whether any static family holds a :class:`~uaibot_davinci.MovingObstacle`."""
        return bool(self._moving)

    def set_motion(self, t: float, dt: float) -> None:
        """The moving obstacles' step from time t to t + dt (s): each is placed at its pose at
        t, and its motion over the step (centre shift, turn, and the bounds the path check
        reads) recorded; see :meth:`place_moving`."""
        self._motions = []
        for row, mo in self._moving:
            motion = Motion(*mo.motion(t, dt))
            radius = float(np.linalg.norm(self._half[row]))
            turn = float(np.linalg.norm(motion.w))
            self._pool_v[row] = motion.dc
            self._pool_w[row] = motion.w
            self._pool_acc[row] = turn * turn * radius
            self._pool_reach[row] = float(np.linalg.norm(motion.dc)) + turn * radius
            self._motions.append((row, motion))
        self.place_moving(0.0)

    @property
    def obstacles_moving(self) -> bool:
        """Whether a moving obstacle moves during the step :meth:`set_motion` set."""
        return any(np.any(m.dc) or np.any(m.w) for _, m in self._motions)

    def place_moving(self, s: float) -> None:
        """Place the moving obstacles at the fraction s in [0, 1] of the step
        :meth:`set_motion` set (0: its start, 1: its end); :attr:`pose_version` changes when
        anything moved."""
        for row, motion in self._motions:
            H = motion.at(s)
            if np.array_equal(H[:3, 3], self._pos[row]) and np.array_equal(H[:3, :3],
                                                                           self._rot[row]):
                continue
            self._rot[row], self._pos[row] = H[:3, :3], H[:3, 3]
            sl = slice(row, row + 1)
            collision_kernels.aabb_batch(self._kind[sl], self._half[sl], self._rot[sl],
                                         self._pos[sl], self._lo[sl], self._hi[sl])
            self.pose_version += 1

    def obstacle_speeds(self, dist: "StepDistances", dt: float) -> np.ndarray | None:
        """(k,) per row of ``dist``: n . v_b, the speed (m/s) at which its obstacle's witness
        point moves along the row's normal during the step :meth:`set_motion` set (n from the
        obstacle to the arm: a positive speed approaches); None when nothing moves."""
        if not self._motions:
            return None
        cand, _ = dist.candidates()
        b = self._cb[cand]
        out = np.zeros(len(cand))
        nrm = dist.normals()
        pb = dist.witness_points_other()
        for row, motion in self._motions:
            hit = np.flatnonzero((b == row) & (self._self_link[cand] < 0)
                                 & (self._other[cand] < 0))
            if not len(hit):
                continue
            r = pb[hit] - self._pos[row]
            v = (motion.dc + np.cross(motion.w, r)) / dt
            out[hit] = np.einsum("ij,ij->i", nrm[hit], v)
        return out

    def has_rows(self, cand: np.ndarray) -> np.ndarray:
        """(k,) bool: candidates ``cand`` whose family writes collision rows."""
        return self._fam_rows[self._fam[cand]]

    def describe(self, c: int) -> dict[str, Any]:
        """Which pair candidate c is: its family's name and both sides' link and index."""
        link_a, index_a, link_b, index_b = self._labels[:, c].tolist()
        return {"family": self.families[int(self._fam[c])].name, "link": link_a,
                "primitive": index_a, "obstacle": index_b, "obstacle_link": link_b}

    def candidate_d_safe(self) -> np.ndarray:
        """(P,) per candidate pair: the d_safe of its family's collision rows (see
        :meth:`set_row_gains`), inf for families without rows."""
        d = np.where(self._fam_rows, self._fam_dsafe, np.inf)
        return d[self._fam]

    def sweep_margin(self, q: np.ndarray, F: np.ndarray, dist: "StepDistances",
                     dq: np.ndarray, d_ref: np.ndarray, slack: float, path_slack: float,
                     obstacle_share: float = 1.0) -> tuple[float, int]:
        """Certified margin of the straight joint path q + t dq, t in [0, 1], over every pair
        of the families with rows: ``(worst, short)``, the smallest (lower bound of the
        distance along the path - target) and how many pairs are not certified (conservative
        advancement, ``robots.kernels.engine_sweep``). A pair's target is its end-of-step
        target (``robots.kernels.check_target``: d_safe - ``slack``, or ``d_ref`` (P,), its
        distance where the step starts, when already closer) less ``path_slack`` m. ``F``
        (n+1, 4, 4) and ``dist``: the arm's frames and this engine's measurement at q (the
        other sides where that measurement put them). The moving obstacles make
        ``obstacle_share`` of their step (:meth:`set_motion`) along the path (negative: back
        in time)."""
        fout, iout = dist.kernel_outputs
        return kernels.engine_sweep(*self._tables, q, dq, F, fout, iout,
                                    len(fout), dist.d_cand, d_ref, self._cand_dsafe, slack,
                                    path_slack, float(obstacle_share))

    def reset_warm_start(self) -> None:
        """Forget the previous step's witness points."""
        self._warm_ran[:] = False

    @property
    def n_candidates(self) -> int:
        """Candidate pairs before pruning, over all families."""
        return int(self._ca.shape[0])

    def compute(self, q: Any, q_others: Any = None, F: np.ndarray | None = None,
                check: bool = True) -> StepDistances:
        """Rows of every family at configuration ``q`` (n,).

        Args:
            q: the arm's configuration (n,).
            q_others: configurations of the :class:`OtherArm` families' arms: a sequence in
                their order, or a mapping by family name or arm name; default their ``q0``.
            F: frames of the arm at q (``arm.frames(q)``) when the caller has them.
            check: validate q (the controller passes False in its loop).

        Returns:
            :class:`StepDistances` (a mapping: family name -> :class:`DistanceRows`).
        """
        arm = self.arm
        if check:
            q = arm.check_q(q)
            if q.ndim != 1:
                raise ValueError(f"q must have shape ({arm.n},), got shape {q.shape}")
        if F is None:
            F = arm.frames(q)
        self.place_others(q_others)
        return self.compute_frames(F)

    @property
    def has_other_arms(self) -> bool:
        """Whether any family is an :class:`OtherArm`."""
        return bool(self._other_slots)

    def place_others(self, q_others: Any = None) -> None:
        """Place the other arms at ``q_others`` (as :meth:`compute` takes them)."""
        if self._other_slots:
            self.set_others(other_configurations([f for f, _ in self._other_slots], q_others))

    def set_others(self, qs: Sequence[np.ndarray]) -> None:
        """Place the other arms at configurations ``qs`` (one checked (n_i,) per OtherArm)."""
        for i, ((f, off), qo) in enumerate(zip(self._other_slots, qs)):
            o = f.other
            Fo = self._F_others[i, :o.n + 1]
            o.frames_into(qo, Fo)
            ka = o.kernel_arrays
            kernels.place_primitives(Fo, ka.link, ka.local, ka.kind, ka.half, self._rot,
                                     self._pos, self._lo, self._hi, off)

    @property
    def other_arms(self) -> list:
        """The arms of the :class:`OtherArm` families, in the order the rows index them."""
        return [f.other for f, _ in self._other_slots]

    def other_slot(self, cand: np.ndarray) -> np.ndarray:
        """(k,) which of :attr:`other_arms` candidates ``cand`` pair with (-1: none)."""
        return self._other[cand]

    @property
    def n_other(self) -> int:
        """Columns of the other arms' blocks (the largest other arm's joints)."""
        return self._n_other

    def set_row_gains(self, family: PairFamily, gain: float, d_safe: float,
                      recovery: tuple[float, float] = (0.01, 0.05)) -> None:
        """Have :meth:`compute_frames` write the collision rows of ``family`` into the QP
        arrays it is given (the controller's fast path): -J qdot <= gain (d - d_safe), and
        recovery at ``recovery`` = (v_min, v_max) m/s for violated pairs
        (``robots.kernels.collision_bound``)."""
        i = self._index[id(family)]
        self._fam_rows[i] = True
        self._fam_gain[i] = gain
        self._fam_dsafe[i] = d_safe
        self._fam_vrec[i] = recovery
        self._cand_dsafe = self.candidate_d_safe()

    def compute_frames(self, F: np.ndarray, qp: Any = None, check: Any = None) -> StepDistances:
        """Rows at the arm's frames F (n+1, 4, 4), the other arms where :meth:`set_others`
        last put them (the controller's per-step entry). ``qp``: ``(C, bu, bl, sense)``
        arrays that receive the collision rows of the families given :meth:`set_row_gains`,
        from row 0 (their count: :attr:`n_rows_written`; the other arms are held still: a
        cart moving together is ``robots.cart_rows``). ``check``: ``(d_ref, slack)`` for
        the guarantee's check (see ``robots.kernels.distance_rows_step``; the result's
        ``worst`` and ``short``)."""
        fout, iout, d_cand, k, worst, short, _ = self._run(F, qp, check)
        return StepDistances(self, fout[:k], iout[:k], self._counts.tolist(),
                             self._mins.tolist(), d_cand, worst, short)

    def _run(self, F: np.ndarray, qp: Any, check: Any, q: np.ndarray | None = None,
             sweep: Any = None) -> tuple:
        """One compiled call (see :meth:`compute_frames`): (fout, iout, d_cand, rows
        measured, worst, short, sweep_short); with ``q`` the kernel first writes the frames at
        q into F, and with ``sweep`` (see :meth:`compute_q`) checks that path too."""
        if self.arm.kernel_dh is not self._dh_seen:
            self._refresh_dh()
        fout_shape, iout_shape, P = self._out_shapes
        fout = np.empty(fout_shape)
        iout = np.empty(iout_shape, dtype=np.int64)
        C, bu, bl, sense = self._no_qp if qp is None else qp
        d_cand = np.empty(P)
        # (check_arguments, inline: the step's hot path)
        d_ref, cand_dsafe, slack = (d_cand, self._no_check, 0.0) if check is None else \
            (check[0], self._cand_dsafe, check[1])
        dq, path_slack, share = (self._no_sweep, 0.0, 0.0) if sweep is None else sweep
        k, self.n_rows_written, worst, short, _, sweep_short = kernels.frames_rows_step(
            *self._tables, self._no_sweep if q is None else q, F, fout, iout,
            qp is not None, C, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, self.tol,
            self.max_iter, dq, float(share), path_slack)
        if sweep is None or q is None:
            sweep_short = -1
        return fout, iout, d_cand, k, worst, short, sweep_short

    def compute_q(self, q: np.ndarray, qp: Any = None, check: Any = None,
                  sweep: tuple[np.ndarray, float, float] | None = None
                  ) -> tuple[StepDistances, np.ndarray]:
        """:meth:`compute_frames` at configuration q (n,), already checked, with the arm's
        forward kinematics in the same compiled call; returns the distances and the frames
        (n+1, 4, 4) at q. ``sweep``: ``(dq (n,), path_slack, obstacle_share)`` with a
        ``check``: also check the straight path q + t dq, t in [0, 1], from the pairs just
        measured, as :meth:`sweep_margin` does (the result's ``sweep_short``)."""
        F = np.empty(self._F_shape)
        fout, iout, d_cand, k, worst, short, sweep_short = self._run(F, qp, check, q, sweep)
        return StepDistances(self, fout[:k], iout[:k], self._counts.tolist(),
                             self._mins.tolist(), d_cand, worst, short, sweep_short), F

    def family_rows(self, F: np.ndarray) -> DistanceRows:
        """The rows of this engine's first family at frames F (n+1, 4, 4), the other arms
        where :meth:`set_others` put them: a user's one-family call, without the per-step
        mapping."""
        fout, iout, _, k, _, _, _ = self._run(F, None, None)
        return family_rows_of(self, fout[:k], iout[:k], 0)

    def batch_rows(self, Q: np.ndarray, warm_start: bool = False) -> DistanceRowsBatch:
        """This engine's first family's rows at every configuration Q (B, n), checked, in one
        compiled call: each as :meth:`family_rows` gives it, bit for bit, or (``warm_start``)
        from Q[b - 1]'s witness points, certified to tol (``kernels.distance_rows_batch``)."""
        self._refresh_dh()
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        B, P = Q.shape[0], self._ca.shape[0]
        fout = np.empty((B * P, self._width))
        iout = np.empty((B * P, kernels.ICOL_LABELS + 4), dtype=np.int64)
        nf = len(self.families)
        counts = np.empty(B, dtype=np.int64)
        C, bu, bl, sense = self._no_qp
        R = kernels.distance_rows_batch(
            *self._tables, Q, fout, iout, np.empty((B, nf), dtype=np.int64),
            np.empty((B, nf)), counts, C, bu, bl, sense, np.empty(P), self.tol, self.max_iter,
            bool(warm_start))
        offsets = np.zeros(B + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        return DistanceRowsBatch(family_rows_of(self, fout[:R], iout[:R], 0), offsets)
