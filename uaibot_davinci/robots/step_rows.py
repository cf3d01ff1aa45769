"""What one measurement gives: the distance rows of a family (:class:`DistanceRows`) and of
every family of one step (:class:`StepDistances`, built lazily from the kernel's outputs).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from itertools import accumulate
from typing import Any, Iterator

import numpy as np

from .._lazy import LazyModule
from .families import OtherArm

#: the compiled kernels' column layout (``robots.kernels.bounds``), imported on first use
kernels = LazyModule("uaibot_davinci.robots.kernels")

__all__ = ["DistanceRows", "DistanceRowsBatch", "StepDistances", "family_rows_of"]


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


_ROW_FIELDS = tuple(f.name for f in fields(DistanceRows))


class DistanceRowsBatch(Sequence):
    """The rows of B configurations, measured in one call (``compute_dist`` of a batch).

    A sequence of B :class:`DistanceRows` (``batch[b]``: configuration b's rows, views of
    the flat arrays, built when asked for), and the same rows flat: ``rows`` is one
    :class:`DistanceRows` of all R rows, configuration after configuration, ``config`` (R,)
    the configuration of each row and ``offsets`` (B + 1,) where each configuration's rows
    start (configuration b: rows ``offsets[b] .. offsets[b + 1]``). ``min_dist`` (B,): each
    configuration's closest distance (inf when none of its pairs survived pruning).
    """

    __slots__ = ("rows", "offsets", "_bounds", "_columns")

    def __init__(self, rows: DistanceRows, offsets: np.ndarray) -> None:
        self.rows = rows
        self.offsets = offsets
        self._bounds = offsets.tolist()
        self._columns = [getattr(rows, f) for f in _ROW_FIELDS]

    def __len__(self) -> int:
        return len(self._bounds) - 1

    def __getitem__(self, b: Any) -> Any:
        if isinstance(b, slice):
            return [self[i] for i in range(*b.indices(len(self)))]
        B = len(self)
        if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer)):
            raise TypeError(f"a batch is indexed by configuration (an int), got "
                            f"{type(b).__name__}")
        if not -B <= b < B:
            raise IndexError(f"configuration {b} of a batch of {B}")
        b = int(b) % B
        s = slice(self._bounds[b], self._bounds[b + 1])
        return DistanceRows(*[None if v is None else v[s] for v in self._columns])

    @property
    def config(self) -> np.ndarray:
        """(R,) which configuration each row of :attr:`rows` belongs to."""
        return np.repeat(np.arange(len(self)), np.diff(self.offsets))

    @property
    def min_dist(self) -> np.ndarray:
        """(B,) each configuration's smallest distance (inf when it has no row)."""
        out = np.full(len(self), np.inf)
        has = np.diff(self.offsets) > 0
        if has.any():
            out[has] = np.minimum.reduceat(self.rows.dist, self.offsets[:-1][has])
        return out

    def __repr__(self) -> str:
        return f"DistanceRowsBatch({len(self)} configurations, {len(self.rows)} rows)"


_NO_CANDIDATES = np.zeros(0)


class StepDistances(Mapping):
    """The distance rows of one step, per family: ``rows[name]`` (or ``rows[family]``) is a
    :class:`DistanceRows`, built when asked for. ``min_dist[name]``: closest distance of each
    family (inf when none of its pairs survived pruning)."""

    __slots__ = ("_engine", "_fout", "_iout", "_counts", "_mins", "_starts", "_names",
                 "_min_dist", "_count_map", "_cache", "d_cand", "worst", "short",
                 "sweep_short")

    def __init__(self, engine: Any, fout: np.ndarray, iout: np.ndarray,
                 counts: list[int], mins: list[float], d_cand: np.ndarray | None = None,
                 worst: float = np.inf, short: int = 0, sweep_short: int = -1) -> None:
        self._engine = engine
        self._fout, self._iout = fout, iout
        # (the per-family mappings are built when first read: a step's check reads few)
        self._counts, self._mins = counts, mins
        self._starts: list[int] | None = None
        self._min_dist: dict[str, float] | None = None
        self._count_map: dict[str, int] | None = None
        self._names = engine.names
        self._cache: dict[str, DistanceRows] = {}
        #: (P,) distance of every candidate pair (inf: pruned); and the guarantee's check
        #: when asked for (see DistanceEngine.compute_frames): worst margin, pairs short
        self.d_cand: np.ndarray = _NO_CANDIDATES if d_cand is None else d_cand
        self.worst = worst
        self.short = short
        #: pairs the path check asked of the measurement could not certify (-1: not asked;
        #: see DistanceEngine.compute_q)
        self.sweep_short = sweep_short

    @property
    def min_dist(self) -> dict[str, float]:
        """Family name -> its closest distance, m (inf when none of its pairs survived
        pruning)."""
        if self._min_dist is None:
            self._min_dist = dict(zip(self._names, self._mins))
        return self._min_dist

    @property
    def family_names(self) -> tuple[str, ...]:
        """The families' names, in the engine's order (its own tuple)."""
        return self._names

    @property
    def family_counts(self) -> list[int]:
        """Rows of each family, in :attr:`family_names`' order (read-only by contract)."""
        return self._counts

    @property
    def counts(self) -> dict[str, int]:
        """Family name -> how many rows it has."""
        if self._count_map is None:
            self._count_map = dict(zip(self._names, self._counts))
        return self._count_map

    def _family_slice(self, i: int) -> slice:
        """The rows of family i."""
        if self._starts is None:
            self._starts = list(accumulate(self._counts, initial=0))
        return slice(self._starts[i], self._starts[i + 1])

    def _index(self, key: Any) -> int:
        """Position of a family (object or name) in the engine, -1 if it has none."""
        return self._engine.family_index(key)

    def __getitem__(self, key: Any) -> DistanceRows:
        i = self._index(key)
        if i < 0:
            raise KeyError(key)
        name = self._names[i]
        rows = self._cache.get(name)
        if rows is None:
            rows = self._cache[name] = self._build(i)
        return rows

    @property
    def kernel_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """The measurement's rows as the kernel wrote them: ``(fout (k, width), iout (k,
        ICOL_LABELS + 4))``, columns ``robots.kernels.COL_*`` / ``ICOL_*`` (read-only by
        contract: the path check reads them)."""
        return self._fout, self._iout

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
        return self._fout[:, c:c + self._engine.n_other]

    def slice(self, key: Any) -> tuple[np.ndarray, np.ndarray]:
        """(dist (k,), jac (k, n)) of one family, without building its DistanceRows."""
        i = self._index(key)
        if i < 0:
            raise KeyError(key)
        s = self._family_slice(i)
        n = self._engine.arm.n
        c = kernels.COL_JAC
        return self._fout[s, kernels.COL_DIST], self._fout[s, c:c + n]

    def _build(self, i: int) -> DistanceRows:
        # views of this step's own output arrays (a new pair every step: nothing to copy)
        s = self._family_slice(i)
        return family_rows_of(self._engine, self._fout[s], self._iout[s], i)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        parts = ", ".join(f"{k}: {self.counts[k]} rows, min {self.min_dist[k]:.4g} m"
                          for k in self._names)
        return f"StepDistances({parts})"


def family_rows_of(eng: Any, f: np.ndarray, it: np.ndarray, i: int) -> DistanceRows:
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
