"""Distance rows of an arm: pair distances turned into Jacobian rows (thesis 3.4-3.5, 3.8-3.9).

A *pair family* says which primitive pairs one kind of constraint needs, and its pruning
distance mu:

- :class:`StaticObstacles`: the arm against fixed primitives (the walls; the chest, leaving out
  the model's ``chest_excluded``);
- :class:`SelfPairs`: the arm against itself, links j >= i + ``min_link_gap``;
- :class:`OtherArm`: the arm against another arm, which moves with its own q.

One :class:`DistanceEngine` runs every family of one arm in one compiled call per step:

    frames -> world primitives and AABBs -> prune each candidate pair by its family's mu
      -> alternating projections, warm-started from the last step's witness points
      -> rows d, J = n^T (J_xa - J_xb)

n being the unit vector from the other witness point to the arm's (the gradient of the
distance, 3.4). J_xb is zero for a static obstacle, the arm's own for a self pair, and the
other arm's block (``jac_other``) for an arm-to-arm pair.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import accumulate
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from .._lazy import LazyModule

from ..collision._checks import check_arrays
from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL, check_options
from ..collision.moving import Motion, MovingObstacle
from ..collision.primitives import BOX, CYLINDER, Primitive, PrimitiveArrays, pack
from ..validation import as_mu
from .body import RigidBody
from .chain import DHChain
from .engine_tables import STATE_FIELDS, EngineState, EngineTables
from .exclusions import arm_pair_entries, check_static_ranges, pair_exclusions, static_exclusions

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.robots.kernels")
collision_kernels = LazyModule("uaibot_davinci.collision.kernels")

__all__ = ["DistanceRows", "PairFamily", "StaticObstacles", "SelfPairs", "OtherArm",
           "DistanceEngine", "ArmDistances", "StepDistances", "as_obstacle_arrays"]


@dataclass(slots=True)
class DistanceRows:
    """Distance rows of k primitive pairs that survived AABB pruning.

    Attributes:
        dist: (k,) signed distance, m (minus the penetration depth for intersecting pairs).
        jac: (k, n) d(dist)/dq of the arm (equation 3.4).
        point_robot: (k, 3) witness point on the arm's primitive, world.
        point_obstacle: (k, 3) witness point on the other primitive, world.
        normal: (k, 3) unit vector from point_obstacle to point_robot (usable when intersecting).
        link: (k,) link of the arm's primitive.
        primitive: (k,) index of the arm's primitive within its link (UAIBot's numbering).
        obstacle: (k,) which obstacle: index in the obstacle list (static families), or the
            other primitive's index within its link (self / other arm).
        obstacle_link: (k,) the other primitive's link (self / other arm), -1 for static ones.
        intersecting: (k,) the pair overlaps.
        converged: (k,) alternating projections met the tolerance.
        iterations: (k,) alternating-projection sweeps the pair took.
        gap: (k,) certified bound on the error of ``dist``, m.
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
    gap: np.ndarray
    jac_other: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.dist.shape[0])

    @property
    def min_dist(self) -> float:
        """Smallest distance of the rows (inf when there is none)."""
        return float(self.dist.min()) if len(self) else float("inf")

    def __repr__(self) -> str:
        """One line: the pair count, the closest pair (which link and primitive, against
        which obstacle) and how many pairs intersect; the arrays are the attributes."""
        if not len(self):
            return "DistanceRows(0 pairs)"
        k = int(np.argmin(self.dist))
        other = (f"obstacle {int(self.obstacle[k])}" if int(self.obstacle_link[k]) < 0 else
                 f"link {int(self.obstacle_link[k])} primitive {int(self.obstacle[k])}")
        return (f"DistanceRows({len(self)} pairs, min_dist={self.min_dist:.4g} m: link "
                f"{int(self.link[k])} primitive {int(self.primitive[k])} - {other}; "
                f"{int(np.count_nonzero(self.intersecting))} intersecting)")


def as_obstacle_arrays(obstacles: Any, name: str = "obstacles") -> PrimitiveArrays:
    """Pack obstacles (primitives, a RigidBody such as the chest, or packed arrays) into one set.

    ``None`` or an empty sequence gives an empty set. Our own types only: UAIBot's objects
    are converted at the public API's edge (``uaibot_davinci.interop.accept_uaibot``, which
    the controllers call), never in this layer.
    """
    if obstacles is None:
        return pack([])
    if isinstance(obstacles, PrimitiveArrays):
        return check_arrays(obstacles, name)
    if isinstance(obstacles, RigidBody):
        return obstacles.primitive_arrays()
    if isinstance(obstacles, Primitive):
        return pack([obstacles])
    if isinstance(obstacles, (str, bytes)) or not isinstance(obstacles, Iterable):
        raise TypeError(f"{name} must be a Box, Cylinder, Ball, RigidBody, PrimitiveArrays or a "
                        f"sequence of them, got {_foreign(obstacles)}")
    if isinstance(obstacles, MovingObstacle):
        return pack([obstacles.primitive_at(0.0, 1.0)])
    prims = []
    for i, o in enumerate(obstacles):
        if isinstance(o, RigidBody):
            prims.extend(o.primitives)
        elif isinstance(o, Primitive):
            prims.append(o)
        elif isinstance(o, MovingObstacle):
            prims.append(o.primitive_at(0.0, 1.0))       # placed each step (set_motion)
        else:
            raise TypeError(f"{name}[{i}] must be a Box, Cylinder, Ball, MovingObstacle or "
                            f"RigidBody, got {_foreign(o)}")
    return pack(prims)


def _foreign(obj: Any) -> str:
    """The type of ``obj`` for an error message: module-qualified when it is not ours (a
    uaibot Box and ours share a name), with where another library's objects are converted."""
    cls = type(obj)
    mod = getattr(cls, "__module__", "") or ""
    if mod.split(".")[0] in ("uaibot_davinci", "builtins", "numpy"):
        return cls.__name__
    return (f"{mod}.{cls.__qualname__} (objects of other libraries are converted where they "
            "enter: uaibot_davinci.interop.accept_uaibot)")


def moving_obstacles(obstacles: Any) -> list[tuple[int, MovingObstacle]]:
    """(index among the packed primitives, obstacle) of every MovingObstacle in
    ``obstacles`` (as :func:`as_obstacle_arrays` packs them)."""
    if isinstance(obstacles, MovingObstacle):
        return [(0, obstacles)]
    if obstacles is None or isinstance(obstacles, (PrimitiveArrays, RigidBody, Primitive, str,
                                                   bytes)) \
            or not isinstance(obstacles, Iterable):
        return []
    out, k = [], 0
    for o in obstacles:
        if isinstance(o, MovingObstacle):
            out.append((k, o))
        k += len(o.primitives) if isinstance(o, RigidBody) else 1
    return out


def _check_arm(arm: Any, name: str = "arm") -> Any:
    if not (isinstance(arm, DHChain) and hasattr(arm, "primitive_link")):
        raise TypeError(f"{name} must be a Manipulator, got {type(arm).__name__}")
    return arm


def _check_name(name: Any) -> str:
    """A family's label: a non-empty string (it keys the rows, results and CollisionRows)."""
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}: {name!r}")
    if not name:
        raise ValueError("name must be a non-empty string")
    return name


def _link_pairs(value: Any, name: str) -> tuple[tuple[int, int], ...]:
    """``value`` as (link, link) pairs of integers >= 0 (their range is checked against the
    arm by :func:`_link_pair`); TypeError / ValueError naming ``name`` otherwise."""
    if isinstance(value, (str, bytes, dict)) or not isinstance(value, Iterable):
        raise TypeError(f"{name} must be a sequence of (link, link) pairs, got "
                        f"{type(value).__name__}: {value!r}")
    out = []
    for i, pair in enumerate(value):
        ok = (not isinstance(pair, (str, bytes)) and isinstance(pair, (tuple, list, np.ndarray))
              and len(pair) == 2)
        ok = ok and all(not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, np.integer))
                        and v >= 0 for v in pair)
        if not ok:
            raise ValueError(f"{name} must hold (link, link) pairs of ints >= 0, got "
                             f"{name}[{i}] = {pair!r}")
        out.append((int(pair[0]), int(pair[1])))
    return tuple(out)


class PairFamily:
    """Which primitive pairs one constraint family needs, pruned at ``mu`` (m).

    A subclass gives its candidate pairs (:meth:`candidates`) and, for pairs whose other side
    is fixed or another arm, that side's primitives. ``name`` labels its rows.
    """

    name: str
    mu: float

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        """(ia, ib): the arm's primitive (packed index) and the other side's index of every
        candidate pair (the other side's primitives: this family's own set, or the arm's
        for self pairs)."""
        raise NotImplementedError  # pragma: no cover

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, mu={self.mu})"


def _grid(m: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = np.meshgrid(np.arange(m), np.arange(k), indexing="ij")
    return ia.ravel(), ib.ravel()


class StaticObstacles(PairFamily):
    """The arm against fixed primitives (walls, the chest).

    Args:
        obstacles: Box / Cylinder / Ball objects, a RigidBody, packed arrays, or a sequence.
        mu: AABB pruning distance, m (the thesis's 0.5).
        exclude: (link, primitive index within the link or None for the whole link,
            obstacle index or None for every obstacle) entries that get no row (the chest's
            ``arm.chest_excluded``: pairs whose distance cannot change; see
            ``robots.exclusions``; a pair (link, primitive) means every obstacle).
        name: the family's label (``"external"``; ``"chest"``).
    """

    def __init__(self, obstacles: Any, mu: float = 0.5,
                 exclude: Iterable[tuple[int, int | None]] = (), name: str = "external") -> None:
        self.primitives = as_obstacle_arrays(obstacles)
        #: (index, MovingObstacle) of the obstacles that move (placed each step)
        self.moving = moving_obstacles(obstacles)
        self.mu = as_mu(mu)
        self.exclude = static_exclusions(exclude, "exclude")
        self.name = _check_name(name)

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        ia, ib = _grid(arm.n_primitives, len(self.primitives))
        keep = np.ones(ia.shape, dtype=bool)
        check_static_ranges(self.exclude, arm, len(self.primitives), "exclude")
        for link, prim, obst in self.exclude:
            hit = arm.primitive_link[ia] == link
            if prim is not None:
                hit &= arm.primitive_index_in_link[ia] == prim
            if obst is not None:
                hit &= ib == obst
            keep &= ~hit
        return ia[keep], ib[keep]


class SelfPairs(PairFamily):
    """The arm against itself: links i and j >= i + ``min_link_gap`` (adjacent links are kept
    apart by the joint limits), leaving out the model's ``self_excluded_pairs`` and
    ``excluded`` (link, link) pairs. ``mu``: the thesis's mu_auto, 0.25 m."""

    def __init__(self, mu: float = 0.25, min_link_gap: int = 2,
                 excluded: Iterable[tuple[int, int]] = (), name: str = "self") -> None:
        self.mu = as_mu(mu)
        if isinstance(min_link_gap, bool) or not isinstance(min_link_gap, (int, np.integer)) \
                or min_link_gap < 1:
            raise ValueError(f"min_link_gap must be an integer >= 1, got {min_link_gap!r}")
        self.min_link_gap = int(min_link_gap)
        self.excluded = _link_pairs(excluded, "excluded")
        self.name = _check_name(name)

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        links = arm.primitive_link
        excluded = {_link_pair(p, arm.n, "excluded")
                    for p in list(arm.self_excluded_pairs) + list(self.excluded)}
        ia, ib = np.triu_indices(arm.n_primitives, 1)
        keep = (links[ib] - links[ia]) >= self.min_link_gap
        if excluded:
            codes = [a * arm.n + b for a, b in excluded]
            keep &= ~np.isin(links[ia] * arm.n + links[ib], codes)
        return ia[keep], ib[keep]


class OtherArm(PairFamily):
    """The arm against another arm (``other``), which moves with its own configuration.
    ``mu``: mu_auto, 0.25 m; ``name`` defaults to ``"arm:<other.name>"``; ``exclude``:
    (link, primitive or None, other_link, other_primitive or None) pairs that get no row, or
    (arm, link, primitive, other arm, other link, other primitive) entries with cart indices
    that apply only to that pair of arms of one cart (``DaVinci.arm_pairs_excluded``: the
    columns of neighbouring arms, which touch by design); see ``robots.exclusions``."""

    def __init__(self, other: Any, mu: float = 0.25, name: str | None = None,
                 exclude: Iterable[tuple] = ()) -> None:
        self.other = _check_arm(other, "other")
        self.mu = as_mu(mu)
        self.name = f"arm:{other.name}" if name is None else _check_name(name)
        self.exclude = arm_pair_entries(exclude, "exclude")

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        if self.other is arm:
            raise ValueError(f"OtherArm {self.name!r}: the other arm is the arm itself "
                             "(use SelfPairs)")
        ia, ib = _grid(arm.n_primitives, self.other.n_primitives)
        keep = np.ones(ia.shape, dtype=bool)
        o = self.other
        for la, pa, lb, pb in pair_exclusions(self.exclude, arm, o, "exclude"):
            hit = (arm.primitive_link[ia] == la) & (o.primitive_link[ib] == lb)
            if pa is not None:
                hit &= arm.primitive_index_in_link[ia] == pa
            if pb is not None:
                hit &= o.primitive_index_in_link[ib] == pb
            keep &= ~hit
        return ia[keep], ib[keep]


_NO_CANDIDATES = np.zeros(0)


class StepDistances(Mapping):
    """The distance rows of one step, per family: ``rows[name]`` (or ``rows[family]``) is a
    :class:`DistanceRows`, built when asked for. ``min_dist[name]``: closest distance of each
    family (inf when none of its pairs survived pruning)."""

    __slots__ = ("_engine", "_fout", "_iout", "_starts", "_names", "min_dist", "counts",
                 "_cache", "d_cand", "worst", "short", "sweep_short")

    def __init__(self, engine: "DistanceEngine", fout: np.ndarray, iout: np.ndarray,
                 counts: list[int], mins: list[float], d_cand: np.ndarray | None = None,
                 worst: float = np.inf, short: int = 0, sweep_short: int = -1) -> None:
        self._engine = engine
        self._fout, self._iout = fout, iout
        self._starts = list(accumulate(counts, initial=0))
        names = self._names = engine._names
        self.min_dist = dict(zip(names, mins))
        self.counts = dict(zip(names, counts))
        self._cache: dict[str, DistanceRows] = {}
        #: (P,) distance of every candidate pair (inf: pruned); and the guarantee's check
        #: when asked for (see DistanceEngine.compute_frames): worst margin, pairs short
        self.d_cand: np.ndarray = _NO_CANDIDATES if d_cand is None else d_cand
        self.worst = worst
        self.short = short
        #: pairs the path check asked of the measurement could not certify (-1: not asked;
        #: see DistanceEngine.compute_q)
        self.sweep_short = sweep_short

    def _index(self, key: Any) -> int:
        """Position of a family (object or name) in the engine, -1 if it has none."""
        return self._engine._index.get(id(key) if isinstance(key, PairFamily) else key, -1)

    def __getitem__(self, key: Any) -> DistanceRows:
        i = self._index(key)
        if i < 0:
            raise KeyError(key)
        name = self._names[i]
        rows = self._cache.get(name)
        if rows is None:
            rows = self._cache[name] = self._build(i)
        return rows

    def candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """(candidate index (k,), distance (k,)) of every row of the step, all families."""
        return self._iout[:, kernels.ICOL_CAND], self._fout[:, kernels.COL_DIST]

    def gaps(self) -> np.ndarray:
        """(k,) certified bound on the error of every row's distance (inf: an overlap's
        depth, an estimate)."""
        return self._fout[:, kernels.COL_GAP]

    def witness_points_other(self) -> np.ndarray:
        """(k, 3) witness point on the other side of every row of the step."""
        c = kernels.COL_POINT_B
        return self._fout[:, c:c + 3]

    def normals(self) -> np.ndarray:
        """(k, 3) unit normal of every row of the step (from the other side to the arm)."""
        c = kernels.COL_NORMAL
        return self._fout[:, c:c + 3]

    def jacobians(self) -> np.ndarray:
        """(k, n) the arm's Jacobian rows of every row of the step, all families."""
        c = kernels.COL_JAC
        return self._fout[:, c:c + self._engine.arm.n]

    def jacobians_other(self) -> np.ndarray:
        """(k, n_other) the other arm's block of every row of the step (zero for rows that
        are not with another arm; n_other: the largest other arm's joints)."""
        c = kernels.COL_JAC + self._engine.arm.n
        return self._fout[:, c:c + self._engine._n_other]

    def slice(self, key: Any) -> tuple[np.ndarray, np.ndarray]:
        """(dist (k,), jac (k, n)) of one family, without building its DistanceRows."""
        i = self._index(key)
        if i < 0:
            raise KeyError(key)
        s = slice(self._starts[i], self._starts[i + 1])
        n = self._engine.arm.n
        c = kernels.COL_JAC
        return self._fout[s, kernels.COL_DIST], self._fout[s, c:c + n]

    def _build(self, i: int) -> DistanceRows:
        # views of this step's own output arrays (a new pair every step: nothing to copy)
        s = slice(self._starts[i], self._starts[i + 1])
        return _family_rows(self._engine, self._fout[s], self._iout[s], i)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        parts = ", ".join(f"{k}: {self.counts[k]} rows, min {self.min_dist[k]:.4g} m"
                          for k in self._names)
        return f"StepDistances({parts})"


def _family_rows(eng: "DistanceEngine", f: np.ndarray, it: np.ndarray, i: int) -> DistanceRows:
    """The :class:`DistanceRows` of family i from its rows of the kernel's outputs (views)."""
    n = eng.arm.n
    K = kernels
    L = K.ICOL_LABELS
    lab = (it[:, L], it[:, L + 1], it[:, L + 2], it[:, L + 3])
    fam = eng.families[i]
    c = K.COL_JAC
    jac_other = f[:, c + n:c + n + fam.other.n] if isinstance(fam, OtherArm) else None
    flags = it[:, K.ICOL_CONV:K.ICOL_INTER + 1].astype(bool)
    a, b, nr = K.COL_POINT_A, K.COL_POINT_B, K.COL_NORMAL
    return DistanceRows(
        dist=f[:, K.COL_DIST], jac=f[:, c:c + n], point_robot=f[:, a:a + 3],
        point_obstacle=f[:, b:b + 3], normal=f[:, nr:nr + 3], link=lab[0], primitive=lab[1],
        obstacle=lab[3], obstacle_link=lab[2], intersecting=flags[:, 1],
        converged=flags[:, 0], iterations=it[:, K.ICOL_ITER], gap=f[:, K.COL_GAP],
        jac_other=jac_other)


class DistanceEngine:
    """Every distance row one control step of ``arm`` needs, in one compiled call.

    Args:
        arm: the arm (a Manipulator).
        families: :class:`PairFamily` objects (names must differ).
        tol, max_iter: alternating-projection stopping rule (see ``collision.distance``).
    """

    def __init__(self, arm: Any, families: Sequence[PairFamily] = (), tol: float = DEFAULT_TOL,
                 max_iter: int = DEFAULT_MAX_ITER) -> None:
        self.arm = _check_arm(arm)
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
        self._names = names
        self._index: dict[Any, int] = {**{id(f): i for i, f in enumerate(fams)},
                                       **{f.name: i for i, f in enumerate(fams)}}
        self._build()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.arm.name!r}: "
                + ", ".join(f"{f.name} (mu {f.mu:g} m)" for f in self.families) + ")")

    @property
    def family_names(self) -> list[str]:
        """Names of the pair families, in order."""
        return [f.name for f in self.families]

    def _build(self) -> None:
        """Fix, once, where every candidate pair's primitives sit in one pool and everything
        about the candidates that does not change from step to step.

        Pool rows: [arm primitives (this step) | each static family's primitives (fixed) |
        each other arm's primitives (their step)].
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
            collision_kernels.aabb_batch(self._kind[sl], self._half[sl], self._rot[sl], self._pos[sl],
                               self._lo[sl], self._hi[sl])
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
        # labels of both sides of every candidate: [link_a, index_a, link_b, index_b]
        self._labels = np.stack((link[self._ca], index[self._ca], link[self._cb], index[self._cb]))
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

    def share_state(self, state: EngineState) -> None:
        """Work from now on on ``state``'s arrays (same shapes and dtypes as
        ``tables().state``, whose values they must hold: views of a cart's arrays, so that
        what this engine resets or moves is what the cart measures)."""
        if not isinstance(state, EngineState):
            raise TypeError(f"state must be an EngineState, got {type(state).__name__}")
        state.check_like(self._state(), "state")
        for f in STATE_FIELDS:
            setattr(self, "_" + f, getattr(state, f))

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
            motion = Motion(mo.htm_at(t, dt), mo.htm_at(t + dt, dt))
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
        advancement, ``robots.kernels.sweep_margin``). A pair's target is its end-of-step
        target (``robots.kernels.check_target``: d_safe - ``slack``, or ``d_ref`` (P,), its
        distance where the step starts, when already closer) less ``path_slack`` m. ``F``
        (n+1, 4, 4) and ``dist``: the arm's frames and this engine's measurement at q (the
        other sides where that measurement put them). The moving obstacles make
        ``obstacle_share`` of their step (:meth:`set_motion`) along the path (negative: back
        in time)."""
        ka = self._ka
        theta, d, ca, sa, a, rev, base = ka.dh
        cand, _ = dist.candidates()
        return kernels.sweep_margin(
            q, dq, d, a, rev, F, ka.link, ka.local, self._arm_radius, self._kind, self._half,
            self._rot, self._pos, self._pool_v, self._pool_w, self._pool_acc, self._pool_reach,
            self._pool_radius, float(obstacle_share), self._ca, self._cb, self._self_link,
            self._mu2, self._cand_dsafe, d_ref, slack, path_slack, dist.d_cand, cand,
            dist.normals(), dist.gaps(), self._row_of)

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
            self.set_others(self._other_qs(q_others))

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
        ka = self._ka
        P = self._ca.shape[0]
        fout = np.empty((P, self._width))
        iout = np.empty((P, kernels.ICOL_LABELS + 4), dtype=np.int64)
        C, bu, bl, sense = self._no_qp if qp is None else qp
        d_cand = np.empty(P)
        d_ref, cand_dsafe, slack = check_arguments(check, d_cand, self._no_check,
                                                   self._cand_dsafe)
        args = (self._ca, self._cb, self._mu2, self._fam, self._self_link, self._other,
                self._other_link, self._labels, self._body, self._body_lo, self._body_hi,
                self._grp_start, self._grp_a, self._grp_b, self._grp_mu2, ka.link, ka.local,
                self._kind, self._half, self._rot, self._pos, self._lo, self._hi, F,
                ka.revolute, self._F_others,
                self._rev_others, self._warm_last, self._warm_next, self._warm_ran, self.tol,
                self.max_iter, fout, iout, self._counts, self._mins,
                self._fam_rows if qp is not None else self._rows_off, self._fam_gain,
                self._fam_dsafe, self._fam_vrec, C, bu, bl, sense, d_cand,
                d_ref, cand_dsafe, slack)
        sweep_short = -1
        if q is None:
            k, self.n_rows_written, worst, short = kernels.distance_rows_step(*args)
        else:
            theta, d, ca, sa, a, _, base = ka.dh
            dq, path_slack, share = (self._no_sweep, 0.0, 0.0) if sweep is None else sweep
            k, self.n_rows_written, worst, short, _, sweep_short = kernels.frames_rows_step(
                theta, d, ca, sa, a, base, q, *args, dq, self._arm_radius, self._pool_v,
                self._pool_w, self._pool_acc, self._pool_reach, self._pool_radius,
                float(share), path_slack, self._row_of)
            if sweep is None:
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
        F = np.empty((self.arm.n + 1, 4, 4))
        fout, iout, d_cand, k, worst, short, sweep_short = self._run(F, qp, check, q, sweep)
        return StepDistances(self, fout[:k], iout[:k], self._counts.tolist(),
                             self._mins.tolist(), d_cand, worst, short, sweep_short), F

    def family_rows(self, F: np.ndarray) -> DistanceRows:
        """The rows of this engine's first family at frames F (n+1, 4, 4), the other arms
        where :meth:`set_others` put them: a user's one-family call, without the per-step
        mapping."""
        fout, iout, _, k, _, _, _ = self._run(F, None, None)
        return _family_rows(self, fout[:k], iout[:k], 0)

    def _other_qs(self, q_others: Any) -> list[np.ndarray]:
        fams = [f for f, _ in self._other_slots]
        if q_others is None:
            return [f.other.q0 for f in fams]
        if isinstance(q_others, Mapping):
            out = []
            for f in fams:
                v = q_others.get(f.name, q_others.get(f.other.name, f.other.q0))
                out.append(_one_q(f.other, v, f"q_others[{f.name!r}]"))
            return out
        seq = list(q_others)
        if len(seq) != len(fams):
            raise ValueError(f"q_others must hold {len(fams)} configurations (one per other "
                             f"arm), got {len(seq)}")
        return [_one_q(f.other, v, f"q_others[{i}]") for i, (f, v) in enumerate(zip(fams, seq))]


def ball_radii(kind: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(k,) radius of a ball about each primitive's centre that holds it (packed form)."""
    box = np.sqrt((half * half).sum(axis=1))
    cyl = np.sqrt(half[:, 0] ** 2 + half[:, 2] ** 2)
    return np.where(kind == BOX, box, np.where(kind == CYLINDER, cyl, half[:, 0]))


def check_arguments(check: Any, d_cand: np.ndarray, no_check: np.ndarray,
                    cand_dsafe: np.ndarray) -> tuple:
    """The row kernels' check arguments (d_ref, candidates' d_safe, slack) for ``check`` =
    ``(d_ref, slack)``, or for none (no candidate has a target: ``no_check``, all inf)."""
    if check is None:
        return d_cand, no_check, 0.0
    d_ref, slack = check
    return d_ref, cand_dsafe, slack


def _one_q(arm: Any, q: Any, name: str) -> np.ndarray:
    q = arm.check_q(q, name)
    if q.ndim != 1:
        raise ValueError(f"{name} must have shape ({arm.n},), got shape {q.shape}")
    return q


class ArmDistances(DistanceEngine):
    """A :class:`DistanceEngine` with the controller's families, by keyword.

    Args:
        arm: the controlled arm.
        obstacles: static obstacles (walls): family ``"external"`` (omitted when empty).
        chest: the cart's chest (a RigidBody): family ``"chest"``, leaving out
            ``arm.chest_excluded``.
        self_collision: family ``"self"`` (links j >= i + ``min_link_gap``, leaving out
            ``arm.self_excluded_pairs`` and ``exclude_self_pairs``).
        other_arms: one family ``"arm:<name>"`` each.
        max_dist: mu of the obstacles and the chest, m. max_dist_self: mu_auto, m.
        tol, max_iter: the stopping rule of the alternating projections.
    """

    def __init__(self, arm: Any, obstacles: Any = (), chest: RigidBody | None = None,
                 self_collision: bool = False, other_arms: Sequence[Any] = (),
                 max_dist: float = 0.5, max_dist_self: float = 0.25, min_link_gap: int = 2,
                 exclude_self_pairs: Iterable[tuple[int, int]] = (), tol: float = DEFAULT_TOL,
                 max_iter: int = DEFAULT_MAX_ITER) -> None:
        _check_arm(arm)
        max_dist = as_mu(max_dist, "max_dist")
        max_dist_self = as_mu(max_dist_self, "max_dist_self")
        fams: list[PairFamily] = []
        obst = StaticObstacles(obstacles, max_dist, name="external")
        if len(obst.primitives):
            fams.append(obst)
        if chest is not None:
            if not isinstance(chest, RigidBody):
                raise TypeError(f"chest must be a RigidBody, got {type(chest).__name__}")
            fams.append(StaticObstacles(chest, max_dist, exclude=arm.chest_excluded, name="chest"))
        if self_collision:
            fams.append(SelfPairs(max_dist_self, min_link_gap, exclude_self_pairs))
        fams += other_arm_families(arm, other_arms, max_dist_self)
        super().__init__(arm, fams, tol, max_iter)


def other_arm_families(arm: Any, other_arms: Sequence[Any], mu: float,
                       exclude: Sequence[tuple] | None = None,
                       name: str = "arm_pairs_excluded") -> list[OtherArm]:
    """One :class:`OtherArm` family per arm, named ``"arm:<name>"`` (``"arm:<name>#k"`` where
    two arms share a name, so that no family loses its rows), each without the pairs
    ``exclude`` (entries of ``robots.exclusions.arm_pair_entries``; None: the cart's
    ``arm.cart.arm_pairs_excluded`` when the arm belongs to one, else none), checked here
    (errors name ``name``)."""
    if exclude is None:
        exclude = () if getattr(arm, "cart", None) is None else arm.cart.arm_pairs_excluded
    exclude = arm_pair_entries(exclude, name)
    out: list[OtherArm] = []
    names = [getattr(o, "name", "") for o in other_arms]
    for k, o in enumerate(other_arms):
        _check_arm(o, f"other_arms[{k}]")
        if o is arm:
            raise ValueError(f"other_arms[{k}] is the controlled arm itself")
        pair_exclusions(exclude, arm, o, name)        # links and primitives exist
        label = f"arm:{o.name}" if names.count(o.name) == 1 else f"arm:{o.name}#{k}"
        out.append(OtherArm(o, mu, name=label, exclude=exclude))
    return out


def _link_pair(pair: Any, n_links: int, name: str) -> tuple[int, int]:
    """A (link, link) pair as sorted ints, checked against the arm's n links."""
    try:
        a, b = (int(v) for v in pair)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must hold (link, link) pairs of ints, got {pair!r}") from exc
    if not (0 <= a < n_links and 0 <= b < n_links):
        raise ValueError(f"{name}: links must lie in 0..{n_links - 1}, got {pair!r}")
    return (a, b) if a <= b else (b, a)
