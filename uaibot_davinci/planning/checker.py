"""State and edge checks of one arm among its obstacles, for a planner: certified, not sampled.

A :class:`PathChecker` owns a :class:`~uaibot_davinci.robots.distance_rows.DistanceEngine`
with the families the controller keeps apart (walls, chest, the arm against itself, other
arms held where they are) and asks it what the controller's step check asks it
(``control.guarantee``):

- a *state* q is valid when q lies within the joint limits and every controlled pair keeps
  its target: the certified lower bound of its distance (``dist - gap``) at least
  d_safe - SLACK, or, for a pair already closer than that where the plan starts (a run
  stalled against a wall), no less than it was there (the step check's rule,
  ``robots.kernels.check_target``; less twice the distances' tolerance); and, a preference
  that keeps the path followable, every pair at least ``margin`` above d_safe unless it
  started closer (then it may lose ``margin``, down to d_safe or to where it started);
- an *edge* q_a -> q_b (the straight joint path q_a + s (q_b - q_a), s in [0, 1], which is
  what the controller follows) is valid when both ends are and the path is *certified*:
  conservative advancement (``DistanceEngine.sweep_margin``: the support-function gap along
  each measured pair's normal, moved to first order, less a bound on how far any point of
  the arm can move off its first-order path) proves every pair keeps its target -
  PATH_SLACK at every point. A piece that cannot be certified from its two ends is halved
  (its middle measured) until it is, or until a piece is shorter than ``min_piece``
  (then the edge is refused). So a 2 mm plate between two clear ends is never skipped.

Before a state is measured, a compiled pre-check (``planning.kernels.closer_than``) looks
for a ball inside one of the arm's primitives whose gap to a static obstacle is smaller than
that pair's requirement (its target for the points of an edge, its target with the margin
for a new state), less PRECHECK_TOL: the pair is then surely closer than it may be (the
primitive holds the ball), and the state is refused without measuring (a random state deep
in a wall would cost the engine its penetration depths). The pre-check only ever refuses
states whose true distances miss what the engine asks; pairs that overlap already at the
start are left to the engine. An edge check may be given a budget of middles to measure
(``edge_valid(..., budget)``): past it the edge is refused, which is always safe.

The checks run in compiled kernels; this module only orders them.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from typing import Any, Sequence

import numpy as np

from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL
from ..robots.distance_rows import (DistanceEngine, OtherArm, PairFamily, SelfPairs,
                                    StaticObstacles, other_arm_families)
from .._lazy import LazyModule
from ..validation import as_gain
from .space import JointSpace

#: the compiled overlap pre-check, imported on first use
kernels = LazyModule("uaibot_davinci.planning.kernels")

__all__ = ["PathChecker", "SLACK", "PATH_SLACK"]

#: How far below d_safe a state's pair may be (the step check's SLACK, m).
SLACK = 1e-5
#: How far below its state target a pair may come along an edge (the step check's
#: PATH_SLACK, m): the promise d_safe - 0.1 mm holds along every certified edge.
PATH_SLACK = 5e-5
#: How far below a pair's target or requirement the pre-check's bound must be before it
#: refuses a state, m (well above the distances' tolerance: the engine would refuse it too).
PRECHECK_TOL = 1e-6
#: Measurements kept for reuse (a planner extends mostly from its newest nodes).
CACHE = 512


class PathChecker:
    """Certified state and edge checks of ``arm`` among its obstacles.

    Args:
        arm: the arm (a Manipulator).
        obstacles: static obstacles (walls): primitives, a RigidBody, packed arrays.
        chest: the cart's chest (RigidBody) or None; ``arm.chest_excluded`` left out.
        other_arms: arms held still at ``q_others`` (default their q0).
        self_collision: check the arm against itself (links j >= i + 2, as the controller).
        d_safe: the distance kept, m.
        margin: the extra clearance asked of states (not of the points between them), m.
        mu, mu_auto: pruning distances of the obstacles / of the self and arm pairs, m
            (> d_safe + margin; smaller is faster per check, larger certifies longer pieces).
        arm_pairs_excluded: as :class:`~uaibot_davinci.QPController`'s.
        min_piece: the shortest piece of an edge (largest joint change, rad or m) that is
            measured: below it the edge is refused.
        tol, max_iter: the distances' stopping rule.
        families: instead of the keywords, the :class:`PairFamily` objects to check, with
            ``d_safes`` (one per family, m; default ``d_safe``).
    """

    def __init__(self, arm: Any, obstacles: Any = (), chest: Any = None,
                 other_arms: Sequence[Any] = (), q_others: Any = None,
                 self_collision: bool = True, d_safe: float = 0.01, margin: float = 0.002,
                 mu: float = 0.25, mu_auto: float = 0.25,
                 arm_pairs_excluded: Sequence[tuple] | None = None, min_piece: float = 1e-4,
                 tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER,
                 families: Sequence[PairFamily] | None = None,
                 d_safes: Sequence[float] | None = None) -> None:
        self.d_safe = as_gain(d_safe, "d_safe", allow_zero=True)
        self.margin = as_gain(margin, "margin", allow_zero=True)
        self.min_piece = as_gain(min_piece, "min_piece")
        if not isinstance(self_collision, (bool, np.bool_)):
            raise TypeError(f"self_collision must be True or False, got {self_collision!r}")
        if families is None:
            mu = as_gain(mu, "mu", allow_inf=True)
            mu_auto = as_gain(mu_auto, "mu_auto", allow_inf=True)
            for name, v in (("mu", mu), ("mu_auto", mu_auto)):
                if v <= self.d_safe + self.margin:
                    raise ValueError(f"{name} must exceed d_safe + margin = "
                                     f"{self.d_safe + self.margin:g} m, got {v!r}")
            families = []
            ext = StaticObstacles(obstacles, mu, name="external")
            if len(ext.primitives):
                families.append(ext)
            if chest is not None:
                families.append(StaticObstacles(chest, mu, exclude=arm.chest_excluded,
                                                name="chest"))
            if self_collision:
                families.append(SelfPairs(mu_auto))
            families += other_arm_families(arm, list(other_arms), mu_auto, arm_pairs_excluded)
        families = list(families)
        if d_safes is None:
            d_safes = [self.d_safe] * len(families)
        d_safes = [as_gain(v, f"d_safes[{i}]", allow_zero=True) for i, v in enumerate(d_safes)]
        if len(d_safes) != len(families):
            raise ValueError(f"d_safes must hold one distance per family ({len(families)}), "
                             f"got {len(d_safes)}")
        self.arm = arm
        #: the other arms it checks against, in the order :meth:`place_others` takes them
        self.other_arms = tuple(f.other for f in families if isinstance(f, OtherArm))
        self.engine = DistanceEngine(arm, families, tol, max_iter)
        for f, ds in zip(families, d_safes):
            self.engine.set_row_gains(f, 1.0, ds)
        self._dsafe = self.engine.candidate_d_safe()
        self._overlap = _overlap_tables(arm, families)
        self._pair_of = _static_pairs(self.engine, arm, families)
        self.n_rejected = 0
        self.q_others = q_others
        self.engine.place_others(q_others)
        self.space: JointSpace | None = None
        self._cache: OrderedDict = OrderedDict()
        self._exempt: set = set()
        self.n_measured = 0
        self.n_swept = 0

    @classmethod
    def from_controller(cls, ctrl: Any, margin: float = 0.002, mu: float = 0.25,
                        mu_auto: float = 0.25, min_piece: float = 1e-4,
                        more_arms: Sequence[Any] = ()) -> "PathChecker":
        """The checker of what ``ctrl`` (a QPController) keeps apart: every family it writes
        collision rows for, at that row's d_safe, pruned at the planner's ``mu`` /
        ``mu_auto`` (walls and chest / self and other arms), the other arms at its
        ``q_others``; and ``more_arms``, arms the controller leaves to others' rows (a cart's
        arms before it), at the d_safe of its arm rows, without the pairs its cart leaves out
        (``place_others`` then takes its other arms first, these after)."""
        # a collision family declares it (Constraint.compiled): read so, the planner needs no
        # import of the control package (which imports the planner)
        rows = {c.name: c for c in ctrl.constraints if getattr(c, "compiled", None) == "collision"}
        fams, dsafes = [], []
        for f in ctrl.distances.families:
            if f.name not in rows:
                continue
            if type(f) is StaticObstacles:
                f = StaticObstacles(f.primitives, mu, exclude=f.exclude, name=f.name)
            elif type(f) is SelfPairs:
                f = SelfPairs(mu_auto, f.min_link_gap, f.excluded, name=f.name)
            elif type(f) is OtherArm:
                f = OtherArm(f.other, mu_auto, name=f.name, exclude=f.exclude)
            fams.append(f)
            dsafes.append(rows[f.name].d_safe)
        arm_rows = [rows[f.name].d_safe for f in fams if type(f) is OtherArm]
        for f in other_arm_families(ctrl.arm, list(more_arms), mu_auto):
            fams.append(f)
            dsafes.append(min(arm_rows, default=ctrl.d_safe))
        d_safe = min(dsafes, default=ctrl.d_safe)
        return cls(ctrl.arm, q_others=ctrl.q_others, d_safe=d_safe, margin=margin,
                   min_piece=min_piece, families=fams, d_safes=dsafes, tol=ctrl.distances.tol,
                   max_iter=ctrl.distances.max_iter)

    def place_others(self, q_others: Any) -> None:
        """Hold the other arms at ``q_others`` (as ``DistanceEngine.place_others`` takes
        them: a sequence in the OtherArm families' order or a mapping by name), e.g. where
        a cart's arms stand when one of them plans; call :meth:`reset` afterwards."""
        self.engine.place_others(q_others)
        self.q_others = q_others
        self.space = None

    # ------------------------------------------------------------------ reference
    def reset(self, q_start: Any, lock_setup: bool = False) -> JointSpace:
        """Start a plan from ``q_start`` (n,): the couplings' offsets and the locked setup
        joints are taken there (see :class:`JointSpace`), the pairs' targets measured there
        (a pair closer than d_safe - SLACK must not get closer); returns the space."""
        self.space = JointSpace(self.arm, q_start, lock_setup)
        self._qlo = np.ascontiguousarray(self.space.limits[:, 0])
        self._qhi = np.ascontiguousarray(self.space.limits[:, 1])
        self.engine.reset_warm_start()
        self._cache.clear()
        self._exempt: set = set()
        P = self.engine.n_candidates
        inf = np.full(P, np.inf)
        dist, _ = self.engine.compute_q(self.space.q_ref, None, (inf, SLACK))
        # the start's distances, less twice the tolerance (a pair the controller left just
        # above its floor may be measured a little lower here: another warm start)
        d0 = dist.d_cand - 2.0 * self.engine.tol
        self._d_ref = d0
        self._check = (d0, SLACK)
        ds = self._dsafe
        req = np.minimum(np.clip(d0 - self.margin, ds, ds + self.margin), d0)
        self._req = np.where(np.isfinite(ds), req, -np.inf)
        self.start_worst = float(dist.worst)
        kind, rot, pos, half, allowed = self._overlap
        self._allowed = allowed.copy()
        if len(kind):                      # pairs that overlap already: left to the engine
            hits = np.zeros_like(allowed)
            ka = self.arm.kernel_arrays
            kernels.overlap_pairs(self.arm.frames(self.space.q_ref), ka.link, ka.local,
                                  ka.kind, ka.half, kind, rot, pos, half, allowed, hits, True)
            self._allowed &= ~hits
        self._below_target, self._below_req = self._thresholds(d0, ds)
        return self.space

    def _thresholds(self, d0: np.ndarray, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m, n_o) per arm primitive and static obstacle, what the pre-check
        (``planning.kernels.closer_than``) compares: the pair's target (d_safe - SLACK, or
        its start distance ``d0`` when closer) and its state requirement (with the
        margin), each less PRECHECK_TOL; -inf where the pair is not tested (not in a
        family with rows, excluded, or overlapping at the start: left to the engine)."""
        cand, prim, obst = self._pair_of
        allowed = self._allowed
        out = []
        tgt = np.where(d0[cand] >= ds[cand] - SLACK, ds[cand] - SLACK, d0[cand])
        for v in (tgt, self._req[cand]):
            v = np.where(np.isfinite(ds[cand]) & (tgt >= 0.0), v - PRECHECK_TOL, -np.inf)
            below = np.full(allowed.shape, np.inf)
            np.minimum.at(below, (prim, obst), v)
            below[~allowed | ~np.isfinite(below)] = -np.inf
            out.append(below)
        return out[0], out[1]

    def _space(self) -> JointSpace:
        if self.space is None:
            raise RuntimeError("call reset(q_start) before checking states")
        return self.space

    # ------------------------------------------------------------------ measurements
    def _measure(self, x: np.ndarray, back: np.ndarray | None = None,
                 inner: bool = False, margin: bool = True) -> tuple | None:
        """(q, StepDistances, frames, back certified) at planned joints x, or None when the
        state misses a target or a limit; ``back`` (n,): also certify q + t back.
        ``inner``: x is a point of an edge between two states found valid, so it lies
        within the limits (a box is convex) and their test is skipped; it must keep the
        pairs' targets, not the margin, as must every state when ``margin`` is False (a
        state without the margin is then not refused by the pre-check)."""
        sp = self._space()
        q = sp.full(x)
        if not inner and not (np.all(q >= self._qlo) and np.all(q <= self._qhi)):
            return None
        kind, rot, pos, half, _ = self._overlap
        if len(kind):
            ka = self.arm.kernel_arrays
            below = self._below_req if margin and not inner else self._below_target
            if kernels.closer_than(self.arm.frames(q), ka.link, ka.local, ka.kind, ka.half,
                                   kind, rot, pos, half, below):
                self.n_rejected += 1          # surely below its target: no need to measure
                return None
        sweep = None if back is None else (back, PATH_SLACK, 0.0)
        dist, F = self.engine.compute_q(q, None, self._check, sweep)
        self.n_measured += 1
        if dist.short:
            return None
        ok = back is None or dist.sweep_short == 0
        if back is not None:
            self.n_swept += 1
        return q, dist, F, ok

    def _keep(self, x: np.ndarray, m: tuple) -> None:
        key = x.tobytes()
        self._cache[key] = m
        self._cache.move_to_end(key)
        if len(self._cache) > CACHE:
            self._cache.popitem(last=False)

    def _node(self, x: np.ndarray) -> tuple | None:
        """The measurement at x (cached, else measured), None when x is not valid."""
        key = x.tobytes()
        m = self._cache.get(key)
        if m is not None:
            return m
        exempt = key in self._exempt
        m = self._measure(x, margin=not exempt)
        if m is not None and (exempt or self._clear(m)):
            self._keep(x, m)
            return m
        return None

    def _clear(self, m: tuple) -> bool:
        """Whether a measurement keeps the states' margin (see the module)."""
        return bool(np.all(m[1].d_cand >= self._req))

    def _swept(self, m: tuple, dq: np.ndarray) -> bool:
        """Whether the path from measurement m over dq (n,) is certified."""
        self.n_swept += 1
        return self.engine.sweep_margin(m[0], m[2], m[1], dq, self._d_ref, SLACK, PATH_SLACK,
                                        0.0)[1] == 0

    # ------------------------------------------------------------------ public checks
    def state_valid(self, x: Any) -> bool:
        """Whether the planned joints x (k,) give a valid state (limits, targets, margin)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        return self._node(x) is not None

    def accept(self, x: Any) -> bool:
        """Accept the planned joints x (k,) as a state without the margin when every pair
        keeps its target (a goal configuration with no clearance to spare: the target pose
        allows no more); returns whether it does."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        m = self._measure(x, margin=False)
        if m is None:
            return False
        self._exempt.add(x.tobytes())
        self._keep(x, m)
        return True

    def q_valid(self, q: Any) -> bool:
        """:meth:`state_valid` of a whole configuration q (n,), which must honour the
        couplings and locked joints of the space."""
        sp = self._space()
        q = np.asarray(q, dtype=np.float64)
        if not sp.follows(q, 1e-7):
            return False
        return self.state_valid(sp.reduce(q))

    def edge_valid(self, xa: Any, xb: Any, budget: int | None = None) -> bool:
        """Whether the straight path from planned joints xa to xb (k,) is certified: both
        ends valid states and every point of the path keeps every pair at its target -
        PATH_SLACK (see the module). ``budget``: at most this many points between the ends
        are measured; an edge that would need more is reported not certified (refusing an
        edge is always safe: a planner keeps what it has, e.g. a path's stretch that a
        shortcut would have replaced)."""
        if budget is not None and (isinstance(budget, bool) or
                                   not isinstance(budget, (int, np.integer)) or budget < 0):
            raise ValueError(f"budget must be None or an integer >= 0, got {budget!r}")
        xa = np.ascontiguousarray(xa, dtype=np.float64)
        xb = np.ascontiguousarray(xb, dtype=np.float64)
        ma = self._node(xa)
        if ma is None:
            return False
        sp = self._space()
        half = 0.5 * (sp.full(xb) - ma[0])
        key = xb.tobytes()
        mb = self._cache.get(key)
        if mb is None:
            exempt = key in self._exempt
            mb = self._measure(xb, -half, margin=not exempt)
            if mb is None or not (exempt or self._clear(mb)):
                return False
            self._keep(xb, mb[:3] + (True,))
            back_ok = mb[3]
        else:
            back_ok = self._swept(mb, -half)
        return self._certify(xa, ma, xb, mb, back_ok, -1 if budget is None else int(budget))

    def _certify(self, xa: np.ndarray, ma: tuple, xb: np.ndarray, mb: tuple,
                 back_ok: bool, budget: int = -1) -> bool:
        """Certify the piece xa -> xb from both measured ends (``back_ok``: the half at xb is
        certified already), halving where needed (each middle measured; at most ``budget``
        middles, -1: no limit). Breadth first: every piece of one length before any
        shorter one, so that a point in collision is found at the coarsest level that has
        one (a refused edge costs little)."""
        pieces = deque([(xa, ma, xb, mb, None, back_ok)])
        min_piece = self.min_piece
        while pieces:
            xa, ma, xb, mb, fwd, back = pieces.popleft()
            dq = mb[0] - ma[0]
            if back is None:
                back = self._swept(mb, -0.5 * dq)
            if back and (fwd if fwd is not None else self._swept(ma, 0.5 * dq)):
                continue
            if budget == 0 or float(np.abs(dq).max()) < min_piece:
                return False
            budget -= 1
            xm = 0.5 * (xa + xb)
            # the middle (inside the limits: between two valid states), with the first half
            # of the right piece from there
            mm = self._measure(xm, 0.25 * dq, inner=True)
            if mm is None:
                return False
            pieces.append((xa, ma, xm, mm, None, None))
            pieces.append((xm, mm, xb, mb, mm[3], None))
        return True

    def path_valid(self, X: Any) -> bool:
        """Whether every edge of the path X (m, k) of planned joints is certified."""
        X = np.asarray(X, dtype=np.float64)
        return all(self.edge_valid(X[i], X[i + 1]) for i in range(len(X) - 1))

    def clearance(self, x: Any) -> float:
        """Smallest (distance - d_safe) over the checked pairs at planned joints x (k,), m
        (negative: closer than d_safe, or inside; inf when no pair is within mu)."""
        q = self._space().full(np.asarray(x, dtype=np.float64))
        dist, _ = self.engine.compute_q(q, None, self._check)
        self.n_measured += 1
        cand, d = dist.candidates()
        ds = self._dsafe[cand]
        keep = np.isfinite(ds)
        return float(np.min(d[keep] - ds[keep])) if np.any(keep) else float("inf")

    def stats(self) -> dict[str, int]:
        """How many measurements and path bounds the checks made so far."""
        return {"measured": self.n_measured, "swept": self.n_swept,
                "rejected": self.n_rejected}


def _overlap_tables(arm: Any, families: Sequence[PairFamily]) -> tuple:
    """The static obstacles of ``families`` packed for ``planning.kernels.overlap_pairs``:
    (kind, rot, pos, half) and the (m, n_o) pairs it may test (each family's exclusions,
    e.g. the chest's by-design overlaps, left out)."""
    kinds, rots, poss, halves, masks = [], [], [], [], []
    link, index = arm.primitive_link, arm.primitive_index_in_link
    for f in families:
        if type(f) is not StaticObstacles or not len(f.primitives):
            continue
        p = f.primitives
        ok = np.ones((arm.n_primitives, len(p)), dtype=np.bool_)
        for lk, pr, ob in f.exclude:
            rows = (link == lk) if pr is None else ((link == lk) & (index == pr))
            if ob is None:
                ok[rows, :] = False
            else:
                ok[rows, ob] = False
        kinds.append(p.kind)
        rots.append(p.rot)
        poss.append(p.pos)
        halves.append(p.half)
        masks.append(ok)
    if not kinds:
        return (np.zeros(0, np.int64), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                np.zeros((arm.n_primitives, 0), dtype=np.bool_))
    return (np.ascontiguousarray(np.concatenate(kinds), dtype=np.int64),
            np.ascontiguousarray(np.concatenate(rots)), np.ascontiguousarray(np.concatenate(poss)),
            np.ascontiguousarray(np.concatenate(halves)), np.ascontiguousarray(np.hstack(masks)))


def _static_pairs(engine: DistanceEngine, arm: Any, families: Sequence[PairFamily]) -> tuple:
    """(candidate, arm primitive, packed obstacle) (each (c,)) of every candidate pair of the
    engine in a static family that ``_overlap_tables`` packs (its obstacles' offsets)."""
    offset, at = {}, 0
    for f in families:
        if type(f) is StaticObstacles and len(f.primitives):
            offset[f.name] = at
            at += len(f.primitives)
    prim = {(int(lk), int(ix)): p for p, (lk, ix) in
            enumerate(zip(arm.primitive_link, arm.primitive_index_in_link))}
    cand, ps, os_ = [], [], []
    for c in range(engine.n_candidates):
        d = engine.describe(c)
        if d["family"] in offset:
            cand.append(c)
            ps.append(prim[(int(d["link"]), int(d["primitive"]))])
            os_.append(offset[d["family"]] + int(d["obstacle"]))
    return (np.array(cand, dtype=np.int64), np.array(ps, dtype=np.int64),
            np.array(os_, dtype=np.int64))
