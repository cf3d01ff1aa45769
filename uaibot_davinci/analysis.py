"""Analysis tools: configuration-space distance maps (thesis Figure 28) and run comparisons.

Configuration-space maps. The thesis closes (section 5, Figure 28) by asking why the QP
controller can stall in a local minimum: it fixes all joints but two and draws, as a 2-D heat
map over those two joints, the minimum distance between the arm's collision primitives and the
obstacles. :func:`cspace_distance_map` computes such a map in batches over configurations:

    grid of configurations (N, n) -> batched frames (N, n+1, 4, 4) -> world primitives
      (N, m, 4, 4) -> AABBs -> per configuration, a lower bound (AABB distance) of every
      primitive-obstacle pair -> exact distances (alternating projections,
      ``collision.distance_pairs``) only for the pairs whose lower bound is below the best
      exact distance found so far for their configuration -> min over pairs -> (n_i, n_j).

Pairs are tried in order of their lower bound (the first round computes one pair per
configuration, the next ones the remaining candidates in growing blocks), so most pairs are
never computed exactly; the answer is still the exact minimum over *all* pairs (a pair that
is skipped has a lower bound, hence a distance, above the minimum already found). A primitive
on link l moves only with joints 0..l, so primitives that ride before both mapped joints are
measured once, and those between the two mapped joints once per value of the first one.

Run comparison (thesis section 4, Table 2 and Figures 15-27): :func:`comparison_rows`,
:func:`comparison_table` and :func:`comparison_figures` put two or more
:class:`~uaibot_davinci.control.controller.RunResult` side by side.

All distances are in metres, joint values in rad (revolute) or m (prismatic), world frame.
Figures show revolute joints in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations
from typing import Any, Mapping, Sequence

import numpy as np

from ._lazy import LazyModule
from .collision import PrimitiveArrays, aabb
from .collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL, check_options
from .robots.distance_rows import as_obstacle_arrays
from .control.controller import pose_error_series
from .robots.manipulator import Manipulator, RigidBody

__all__ = [
    "CSpaceMap",
    "cspace_distance_map",
    "cspace_distance_maps",
    "maps_figure",
    "min_distance",
    "default_joint_range",
    "comparison_rows",
    "comparison_table",
    "comparison_figures",
]

#: the compiled kernels, imported on first use (numba loads then)
robot_kernels = LazyModule("uaibot_davinci.robots.kernels")

_COLLISION_COLOR = "#d62728"
_PATH_COLOR = "#ff7f0e"
_DSAFE_COLOR = "#00d5ff"


# --------------------------------------------------------------------------- the maps
@dataclass(frozen=True)
class CSpaceMap:
    """Minimum arm-obstacle distance over a grid of two joints, the others fixed at ``q``.

    Attributes:
        joints: (i, j), 0-based joint indices: rows of ``dist`` follow joint i, columns joint j.
        values_i: (n_i,) values of joint i, rad (revolute) or m (prismatic).
        values_j: (n_j,) values of joint j.
        dist: (n_i, n_j) minimum distance, m, over every pair (arm primitive, obstacle);
            0 where they overlap (a collision); inf where no pair's AABBs come within
            ``max_dist``.
        q: (n,) the configuration of the other joints (and the marked point of the figure).
        revolute: (2,) whether joints i and j are revolute.
        max_dist: the pruning distance used, m (inf: every pair counts).
        arm_name: the arm's name.
        follow_couplings: coupled joints followed their leader (see
            :func:`cspace_distance_map`).
        exact_pairs: number of exact pair distances computed; candidate_pairs: pairs a
            brute-force map would compute (configurations x primitive-obstacle pairs).
        couplings: the arm's couplings that were followed (empty unless follow_couplings).
    """

    joints: tuple[int, int]
    values_i: np.ndarray
    values_j: np.ndarray
    dist: np.ndarray
    q: np.ndarray
    revolute: tuple[bool, bool]
    max_dist: float
    arm_name: str = ""
    follow_couplings: bool = False
    exact_pairs: int = 0
    candidate_pairs: int = 0
    couplings: tuple = field(default=(), repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        """(n_i, n_j)."""
        return self.dist.shape  # type: ignore[return-value]

    @property
    def collision_fraction(self) -> float:
        """Share of grid cells in collision (signed dist <= 0), in [0, 1]."""
        return float(np.mean(self.dist <= 0.0))

    def argmin(self) -> tuple[int, int]:
        """Grid index (a, b) of the smallest distance (the first one on ties)."""
        a, b = np.unravel_index(int(np.argmin(self.dist)), self.dist.shape)
        return int(a), int(b)

    def axis_values(self, which: int) -> np.ndarray:
        """Plot values of axis ``which`` (0: joint i, 1: joint j): degrees if revolute, else m."""
        v = self.values_i if which == 0 else self.values_j
        return np.degrees(v) if self.revolute[which] else v

    def axis_title(self, which: int) -> str:
        """Axis label, e.g. ``"q2 (deg)"`` (1-based joint number, as in the thesis)."""
        unit = "deg" if self.revolute[which] else "m"
        return f"q{self.joints[which] + 1} ({unit})"

    def to_plot(self, Q: Any) -> tuple[np.ndarray, np.ndarray]:
        """Plot coordinates (x = joint j, y = joint i) of configurations Q (T, n) or (n,).

        Revolute values in degrees; a revolute joint whose map spans a full turn is wrapped
        into it (q and q + 2 pi are the same pose). The map is a slice with the other joints
        fixed at ``q``: a trajectory that moves other joints leaves the slice (its points show
        where the two mapped joints went, not a distance).
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
        i, j = self.joints
        if Q.ndim != 2 or Q.shape[1] <= max(i, j):
            raise ValueError(f"Q must have shape (T, n) with n > {max(i, j)}, got {Q.shape}")
        out = []
        for which, col in ((1, j), (0, i)):
            v = Q[:, col]
            vals = self.values_i if which == 0 else self.values_j
            if self.revolute[which] and vals[-1] - vals[0] >= 2 * np.pi - 1e-9:
                v = vals[0] + np.mod(v - vals[0], 2 * np.pi)
            out.append(np.degrees(v) if self.revolute[which] else v)
        return out[0], out[1]

    def configurations(self) -> np.ndarray:
        """(n_i, n_j, n) the configuration of every cell (couplings applied if they were)."""
        return _grid_configurations(self.q, self.joints, self.values_i, self.values_j,
                                    self.couplings)

    def figure(self, trajectory: Any = None, d_safe: float | None = None, zmax: float | None = None,
               title: str | None = None, mark_q: bool = True) -> Any:
        """plotly heat map of the distance over the two joints.

        Args:
            trajectory: optional (T, n) configurations (e.g. ``res.q``) drawn as a line of the
                two mapped joints (see :meth:`to_plot` for what it means).
            d_safe: draw the contour dist = d_safe (m), e.g. the controller's 0.01.
            zmax: top of the colour scale, m (default: the largest finite distance).
            title: figure title (default: arm, joints and the fixed configuration's role).
            mark_q: mark the configuration ``q`` (a star).

        Returns:
            ``plotly.graph_objects.Figure``: x is joint j, y is joint i; collision cells
            (dist = 0) are drawn in solid red on top of the colour scale.
        """
        import plotly.graph_objects as go

        fig = go.Figure()
        zmax = _zmax([self]) if zmax is None else float(zmax)
        for tr in _map_traces(self, trajectory, d_safe, zmax, coloraxis=None, legend=True,
                              mark_q=mark_q):
            fig.add_trace(tr)
        fig.update_layout(
            title=dict(text=title or self._title(), x=0.01), template="plotly_white",
            height=520, width=640, margin=dict(l=70, r=20, t=60, b=60),
            legend=dict(orientation="h", yanchor="bottom", y=-0.28, x=0.0))
        fig.update_xaxes(title_text=self.axis_title(1), range=_axis_range(self, 1))
        fig.update_yaxes(title_text=self.axis_title(0), range=_axis_range(self, 0))
        return fig

    def _title(self) -> str:
        name = f"{self.arm_name}: " if self.arm_name else ""
        return (f"{name}min distance to the obstacles over (q{self.joints[0] + 1}, "
                f"q{self.joints[1] + 1}), other joints fixed "
                f"({100 * self.collision_fraction:.0f}% in collision)")


def default_joint_range(arm: Manipulator, joint: int) -> tuple[float, float]:
    """The default map range of ``joint``: its limits, clipped to [-pi, pi] for revolute joints.

    Args:
        arm: the arm. joint: 0-based joint index.

    Returns:
        (lo, hi), rad or m. Revolute joints with limits wider than one turn (the model's
        (-4 pi, 4 pi)) are clipped to [-pi, pi]; a prismatic joint needs finite limits.
    """
    joint = _check_joint(arm, joint, "joint")
    lo, hi = (float(x) for x in arm.joint_limits[joint])
    if arm.revolute[joint]:
        lo, hi = max(lo, -np.pi), min(hi, np.pi)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"joint {joint} has no finite range (limits {arm.joint_limits[joint]}); "
                         "pass ranges=...")
    return lo, hi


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
    q = _check_q(arm, q)
    ji, jj = _check_joint_pair(arm, joints)
    n_i, n_j = _check_grid(grid)
    (lo_i, hi_i), (lo_j, hi_j) = _check_ranges(arm, ranges, (ji, jj))
    max_dist = _check_max_dist(max_dist)
    tol, max_iter = check_options(tol, max_iter)
    couplings = tuple(arm.couplings) if follow_couplings else ()
    for c in couplings:
        if c.follower in (ji, jj):
            raise ValueError(f"joints: joint {c.follower} is coupled to joint {c.leader} and "
                             "cannot be mapped with follow_couplings=True")
    target = _Targets(arm, obstacles, chest)
    vi, vj = np.linspace(lo_i, hi_i, n_i), np.linspace(lo_j, hi_j, n_j)

    # which columns of q each mapped joint moves, hence the first link it moves
    first = [min(_moved_columns(arm.n, g, couplings)) for g in (ji, jj)]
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
        Qa = _grid_configurations(q, (ji, jj), *pair, couplings).reshape(-1, arm.n)
        d, e = target.min_distance(Qa, grp, max_dist, tol, max_iter)
        dist = np.minimum(dist, d[:, None] if a_ax == 0 else d[None, :])
        exact += e
    # primitives after both: every cell
    grp = np.flatnonzero(link >= b)
    if grp.size:
        Q = _grid_configurations(q, (ji, jj), vi, vj, couplings).reshape(-1, arm.n)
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
        pairs = [_check_joint_pair(arm, p) for p in items]
    ranges = dict(ranges or {})
    for k in ranges:
        _check_joint(arm, k, "ranges")
    return [cspace_distance_map(arm, obstacles, q, p, grid=grid,
                                ranges=(ranges.get(p[0]), ranges.get(p[1])),
                                max_dist=max_dist, **kwargs) for p in pairs]


def maps_figure(maps: Sequence[CSpaceMap], cols: int | None = None, trajectory: Any = None,
                d_safe: float | None = None, zmax: float | None = None,
                title: str = "Obstacle in configuration space: min distance over joint pairs") -> Any:
    """Several maps as subplots sharing one colour scale (the thesis's Figure 28).

    Args:
        maps: the :class:`CSpaceMap` list (e.g. from :func:`cspace_distance_maps`).
        cols: subplots per row (default: up to 3).
        trajectory: optional (T, n) configurations drawn on every map (see
            :meth:`CSpaceMap.to_plot`).
        d_safe: draw the contour dist = d_safe (m) on every map.
        zmax: top of the shared colour scale, m (default: the largest finite distance).
        title: figure title.

    Returns:
        ``plotly.graph_objects.Figure``.
    """
    from plotly.subplots import make_subplots

    maps = list(maps)
    if not maps or not all(isinstance(m, CSpaceMap) for m in maps):
        raise ValueError("maps must be a non-empty list of CSpaceMap")
    cols = min(3, len(maps)) if cols is None else int(cols)
    if cols < 1:
        raise ValueError(f"cols must be >= 1, got {cols}")
    rows = -(-len(maps) // cols)
    fig = make_subplots(rows=rows, cols=cols, horizontal_spacing=0.08, vertical_spacing=0.1,
                        subplot_titles=[f"q{m.joints[0] + 1} vs q{m.joints[1] + 1}" for m in maps])
    zmax = _zmax(maps) if zmax is None else float(zmax)
    for k, m in enumerate(maps):
        r, c = k // cols + 1, k % cols + 1
        for tr in _map_traces(m, trajectory, d_safe, zmax, coloraxis="coloraxis",
                              legend=(k == 0), mark_q=True):
            fig.add_trace(tr, row=r, col=c)
        fig.update_xaxes(title_text=m.axis_title(1), range=_axis_range(m, 1), row=r, col=c)
        fig.update_yaxes(title_text=m.axis_title(0), range=_axis_range(m, 0), row=r, col=c)
    fig.update_layout(
        title=dict(text=title, x=0.01), template="plotly_white", height=330 * rows + 120,
        coloraxis=dict(colorscale="Viridis", cmin=0.0, cmax=zmax,
                       colorbar=dict(title="distance (m)")),
        legend=dict(orientation="h", yanchor="bottom", y=-0.12 if rows > 1 else -0.3, x=0.0),
        margin=dict(l=60, r=20, t=80, b=60))
    return fig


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
    target = _Targets(arm, obstacles, chest)
    tol, max_iter = check_options(tol, max_iter)
    d, _ = target.min_distance(Qa, np.arange(arm.n_primitives), _check_max_dist(max_dist),
                               tol, max_iter)
    return float(d[0]) if single else d


class _Targets:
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


# ------------------------------------------------------------------- map helpers (private)
def _moved_columns(n: int, g: int, couplings: tuple) -> set[int]:
    """Columns of q that change when joint g changes (g and, transitively, its followers)."""
    moved, grew = {g}, True
    while grew:
        grew = False
        for c in couplings:
            if c.leader in moved and c.follower not in moved:
                moved.add(c.follower)
                grew = True
    return moved


def _grid_configurations(q: np.ndarray, joints: tuple[int, int], vi: np.ndarray, vj: np.ndarray,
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


def _check_q(arm: Manipulator, q: Any) -> np.ndarray:
    if q is None:
        return arm.q0.astype(np.float64).copy()
    q = arm.check_q(q, "q")
    if q.ndim != 1:
        raise ValueError(f"q must have shape ({arm.n},), got {q.shape}")
    return q.astype(np.float64)


def _check_joint(arm: Manipulator, j: Any, name: str) -> int:
    if isinstance(j, bool) or not isinstance(j, (int, np.integer)):
        raise ValueError(f"{name}: joint indices must be integers, got {j!r}")
    if not 0 <= int(j) < arm.n:
        raise ValueError(f"{name}: joint index {int(j)} out of range 0..{arm.n - 1} for {arm.name!r}")
    return int(j)


def _check_joint_pair(arm: Manipulator, joints: Any) -> tuple[int, int]:
    try:
        items = list(joints)
    except TypeError:
        raise ValueError(f"joints must be a pair (i, j) of joint indices, got {joints!r}") from None
    if len(items) != 2:
        raise ValueError(f"joints must be a pair (i, j) of joint indices, got {joints!r}")
    i, j = (_check_joint(arm, x, "joints") for x in items)
    if i == j:
        raise ValueError(f"joints must be two different joints, got ({i}, {j})")
    return i, j


def _check_grid(grid: Any) -> tuple[int, int]:
    items = [grid, grid] if np.ndim(grid) == 0 else list(np.asarray(grid, dtype=object).ravel())
    ok = len(items) == 2 and all(isinstance(x, (int, np.integer)) and not isinstance(x, bool)
                                 and x >= 2 for x in items)
    if not ok:
        raise ValueError(f"grid must be an int >= 2 or a pair (n_i, n_j) of ints >= 2, "
                         f"got {grid!r}")
    return int(items[0]), int(items[1])


def _check_ranges(arm: Manipulator, ranges: Any,
                  joints: tuple[int, int]) -> list[tuple[float, float]]:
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


def _check_max_dist(max_dist: Any) -> float:
    msg = f"max_dist must be a positive number of metres (inf allowed), got {max_dist!r}"
    try:
        v = float(max_dist)
    except (TypeError, ValueError):
        raise ValueError(msg) from None
    if not v > 0:
        raise ValueError(msg)
    return v


def _zmax(maps: Sequence[CSpaceMap]) -> float:
    finite = [m.dist[np.isfinite(m.dist)] for m in maps]
    vals = np.concatenate(finite) if finite else np.zeros(0)
    top = float(vals.max()) if vals.size else 1.0
    return top if top > 0 else 1.0


def _axis_range(m: CSpaceMap, which: int) -> list[float]:
    v = m.axis_values(which)
    h = 0.5 * (v[1] - v[0])
    return [float(v[0] - h), float(v[-1] + h)]


def _map_traces(m: CSpaceMap, trajectory: Any, d_safe: float | None, zmax: float,
                coloraxis: str | None, legend: bool, mark_q: bool) -> list[Any]:
    """Heat map, collision overlay, optional d_safe contour, q marker and trajectory."""
    import plotly.graph_objects as go

    x, y = m.axis_values(1), m.axis_values(0)
    ux, uy = ("deg" if m.revolute[1] else "m"), ("deg" if m.revolute[0] else "m")
    z = np.where(np.isfinite(m.dist), m.dist, zmax)        # beyond max_dist: top colour
    hover = (f"q{m.joints[1] + 1} = %{{x:.4g}} {ux}<br>q{m.joints[0] + 1} = %{{y:.4g}} {uy}"
             "<br>distance %{z:.4f} m<extra></extra>")
    heat = dict(x=x, y=y, z=z, hovertemplate=hover, name="distance")
    if coloraxis is None:
        heat.update(colorscale="Viridis", zmin=0.0, zmax=zmax, colorbar=dict(title="distance (m)"))
    else:
        heat.update(coloraxis=coloraxis)
    traces = [go.Heatmap(**heat)]
    hit = np.where(m.dist <= 0.0, 1.0, np.nan)
    if np.isfinite(hit).any():
        traces.append(go.Heatmap(x=x, y=y, z=hit, showscale=False, hoverinfo="skip",
                                 colorscale=[[0, _COLLISION_COLOR], [1, _COLLISION_COLOR]],
                                 zmin=0, zmax=1, name="collision"))
    # legend entry for the collision colour (heat maps have no legend symbol of their own)
    traces.append(go.Scatter(x=[None], y=[None], mode="markers", name="collision (d <= 0)",
                             marker=dict(symbol="square", size=12, color=_COLLISION_COLOR),
                             showlegend=legend, legendgroup="collision"))
    if d_safe is not None and np.nanmin(m.dist) < float(d_safe) < np.nanmax(z):
        traces.append(go.Contour(x=x, y=y, z=z, showscale=False, hoverinfo="skip",
                                 contours=dict(coloring="none", start=float(d_safe),
                                               end=float(d_safe), size=1.0),
                                 line=dict(color=_DSAFE_COLOR, width=2, dash="dot"),
                                 name=f"d = d_safe ({float(d_safe):g} m)", showlegend=legend,
                                 legendgroup="dsafe"))
    if trajectory is not None:
        tx, ty = m.to_plot(trajectory)
        # break the line where a wrapped revolute joint jumps across the map
        span = [abs(x[-1] - x[0]), abs(y[-1] - y[0])]
        jump = np.flatnonzero((np.abs(np.diff(tx)) > 0.5 * span[0]) |
                              (np.abs(np.diff(ty)) > 0.5 * span[1])) + 1
        lx, ly = np.insert(tx, jump, np.nan), np.insert(ty, jump, np.nan)
        traces.append(go.Scatter(x=lx, y=ly, mode="lines", line=dict(color=_PATH_COLOR, width=3),
                                 name="trajectory (other joints move too)", showlegend=legend,
                                 legendgroup="traj"))
        traces.append(go.Scatter(x=tx[-1:], y=ty[-1:], mode="markers", showlegend=legend,
                                 marker=dict(symbol="x", size=11, color=_PATH_COLOR,
                                             line=dict(color="black", width=1)),
                                 name="trajectory end", legendgroup="trajend"))
    if mark_q:
        qx, qy = m.to_plot(m.q)
        traces.append(go.Scatter(x=qx, y=qy, mode="markers", name="q (other joints fixed here)",
                                 marker=dict(symbol="star", size=15, color="white",
                                             line=dict(color="black", width=1.5)),
                                 showlegend=legend, legendgroup="q"))
    return traces


# ------------------------------------------------------------------------ run comparison
def _stat(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    return (float(x.mean()), float(x.std())) if x.size else (float("nan"), float("nan"))


def _final_position_error(res: Any) -> float | None:
    pos, _ = pose_error_series(res)
    return float(pos[-1]) if pos is not None and len(pos) else None


def comparison_rows(runs: Mapping[str, Any], obstacles: Any = None) -> list[dict[str, Any]]:
    """One dict per run (thesis Table 2 and the numbers of section 4).

    Args:
        runs: {label: RunResult}, e.g. ``{"all": res_all, "joint limits + passive only": res_free}``.
        obstacles: optional walls: ``min_wall_dist_true_m`` is then the unpruned minimum over
            every step and the final configuration (:func:`min_distance`), independent of the
            controller's recorded distances.

    Returns:
        dicts with label, status, steps, build/solve mean and std (s per step), min wall
        distance recorded by the controller (m, None if nothing was within mu), rows
        min/mean/max, final position error (m).
    """
    out = []
    for label, res in runs.items():
        bm, bs = _stat(res.build_time)
        sm, ss = _stat(res.solve_time)
        ext = np.asarray(res.min_dist_external, dtype=float)
        row = {
            "label": str(label), "status": res.status, "steps": int(res.steps),
            "build_mean_s": bm, "build_std_s": bs, "solve_mean_s": sm, "solve_std_s": ss,
            "min_wall_dist_m": float(ext.min()) if ext.size and np.isfinite(ext.min()) else None,
            "rows_min": int(res.n_rows.min()), "rows_mean": float(res.n_rows.mean()),
            "rows_max": int(res.n_rows.max()),
            "final_position_error_m": _final_position_error(res),
        }
        if obstacles is not None:
            Q = np.vstack([res.q, res.q_final[None, :]])
            row["min_wall_dist_true_m"] = float(np.min(min_distance(res.arm, obstacles, Q)))
        out.append(row)
    return out


def comparison_table(runs: Mapping[str, Any], obstacles: Any = None) -> str:
    """The comparison as a Markdown table (prints readably as plain text too).

    Columns: constraints, status, steps, build and solve time per step as mean (std) in s,
    build / solve ratio, min wall distance (m), rows min / mean / max. Args as
    :func:`comparison_rows`.
    """
    rows = comparison_rows(runs, obstacles)
    wall_key = "min_wall_dist_true_m" if obstacles is not None else "min_wall_dist_m"
    head = ["constraints", "status", "steps", "build (s/step)", "solve (s/step)",
            "build/solve", "min wall dist (m)", "rows min/mean/max"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(" --- " for _ in head) + "|"]
    for r in rows:
        wall = r.get(wall_key)
        cells = [r["label"], r["status"], str(r["steps"]),
                 f"{r['build_mean_s']:.5f} ({r['build_std_s']:.5f})",
                 f"{r['solve_mean_s']:.5f} ({r['solve_std_s']:.5f})",
                 f"{r['build_mean_s'] / r['solve_mean_s']:.2f}" if r["solve_mean_s"] > 0 else "-",
                 "-" if wall is None else f"{wall:.4f}",
                 f"{r['rows_min']} / {r['rows_mean']:.1f} / {r['rows_max']}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def comparison_figures(runs: Mapping[str, Any], obstacles: Any = None) -> dict[str, Any]:
    """plotly figures that overlay the runs (thesis Figures 15-16 and 22-23, 19, 20 and 27).

    Args:
        runs: {label: RunResult}.
        obstacles: optional walls; then ``distances`` draws the unpruned minimum distance
            (:func:`min_distance`) of every step, else the controller's recorded one (which
            is inf, a gap, while nothing is within mu).

    Returns:
        {"distances": wall (and self) distance over time, m; "task_error": position error
        norm and largest axis angle over time; "rows": constraint rows per step; "timing":
        build and solve time per step, s (log scale)}, each a plotly Figure.
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    colors = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e")
    figs: dict[str, Any] = {}
    layout = dict(template="plotly_white", height=420, margin=dict(l=60, r=20, t=50, b=50))

    fig = go.Figure()
    d_safe = None
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        d = min_distance(res.arm, obstacles, res.q) if obstacles is not None else \
            np.asarray(res.min_dist_external, dtype=float)
        fig.add_trace(go.Scatter(x=res.t, y=np.where(np.isfinite(d), d, np.nan), mode="lines",
                                 name=f"{label}: walls", line=dict(color=c)))
        ds = np.asarray(res.min_dist_self, dtype=float)
        fig.add_trace(go.Scatter(x=res.t, y=np.where(np.isfinite(ds), ds, np.nan), mode="lines",
                                 name=f"{label}: self", line=dict(color=c, dash="dot")))
        d_safe = getattr(res, "d_safe", d_safe)
    if d_safe is not None:
        fig.add_hline(y=float(d_safe), line=dict(color="#555", dash="dash"),
                      annotation_text=f"d_safe = {float(d_safe):g} m", annotation_position="top left")
    fig.update_layout(title="Closest distance over time (0 = collision)", **layout)
    fig.update_xaxes(title_text="t (s)")
    fig.update_yaxes(title_text="distance (m)")
    figs["distances"] = fig

    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        subplot_titles=("position error |p_e - p_tg| (m)",
                                        "largest axis misalignment (deg)"))
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        pos, ang = pose_error_series(res)
        if pos is None:
            continue
        fig.add_trace(go.Scatter(x=res.t, y=pos, mode="lines",
                                 name=label, line=dict(color=c), legendgroup=label), row=1, col=1)
        if ang is None:
            continue
        fig.add_trace(go.Scatter(x=res.t, y=ang, mode="lines", name=label, showlegend=False,
                                 line=dict(color=c), legendgroup=label), row=2, col=1)
    fig.update_layout(title="Task error over time", **{**layout, "height": 560})
    fig.update_xaxes(title_text="t (s)", row=2, col=1)
    figs["task_error"] = fig

    fig = go.Figure()
    for k, (label, res) in enumerate(runs.items()):
        fig.add_trace(go.Scatter(x=np.arange(1, res.steps + 1), y=res.n_rows, mode="lines",
                                 line=dict(color=colors[k % len(colors)], shape="hv"),
                                 name=f"{label} (min {res.n_rows.min()}, mean "
                                      f"{res.n_rows.mean():.0f}, max {res.n_rows.max()})"))
    fig.update_layout(title="Constraint rows per step", **layout)
    fig.update_xaxes(title_text="step")
    fig.update_yaxes(title_text="rows")
    figs["rows"] = fig

    fig = go.Figure()
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        fig.add_trace(go.Scatter(x=np.arange(1, res.steps + 1), y=res.build_time, mode="lines",
                                 line=dict(color=c), name=f"{label}: build"))
        fig.add_trace(go.Scatter(x=np.arange(1, res.steps + 1), y=res.solve_time, mode="lines",
                                 line=dict(color=c, dash="dot"), name=f"{label}: solve"))
    fig.update_layout(title="Time per step: building the QP vs solving it", **layout)
    fig.update_xaxes(title_text="step")
    fig.update_yaxes(title_text="time (s)", type="log")
    figs["timing"] = fig
    return figs
