"""Minimum distance between pairs of convex primitives by alternating projections.

Method (METHOD.md "Distances"): from a point on A project onto B, back onto A, and so on
(von Neumann / Cheney-Goldstein). For disjoint convex sets the pair converges to witness
points whose distance is the minimum distance. Every pair (x_a in A, x_b in B) the iteration
produces is feasible, so ``||x_a - x_b||`` is an *upper* bound of the distance that only
decreases.

Two additions make it exact and fast:

* **Certified stopping rule.** With ``n = (x_a - x_b) / ||x_a - x_b||`` the support functions
  give the *lower* bound ``sep(n) = min_{a in A} n.a - max_{b in B} n.b`` (weak duality). A
  pair stops when ``upper - lower <= tol``; its returned distance is then within ``tol`` of
  the exact one, however slowly the plain iteration would have crept (near-parallel faces,
  near-touching curved surfaces). "The points stopped moving" is *not* used: linear
  convergence at a shallow angle moves the points by less than ``tol`` per step while still
  far from the answer.
* **Safeguarded Newton acceleration.** Alternating projections are a fixed-point iteration
  ``u <- G(u) = P_A(P_B(u))``; when the sets meet at a shallow angle (near-parallel faces,
  near-touching curved surfaces) G is close to a map with an eigenvalue near 1 and the points
  creep. After a few plain sweeps (all a warm start usually needs), each iteration evaluates
  G at two candidates at once (one stacked numpy pass): the plain step ``G(u_n)`` and a
  damped (Levenberg-Marquardt) Newton step on ``G(u) - u = 0``, using the closed-form
  Jacobians of the projections, projected back onto A. The candidate whose resulting pair
  is closer is kept, so the upper bound never increases and the answer is still a fixed
  point of alternating projections (checked by the certificate above); the damping grows
  when the Newton candidate loses and shrinks when it wins. Only the unconverged pairs take
  part in these iterations.

Everything is vectorised over pairs: one iteration is a fixed number of numpy calls
whatever the number of pairs, computed in the local frame of A (the relative pose of B is
computed once per call), in the structure-of-arrays layout of ``_kernels``.

Intersecting pairs (alternating projections reach a common point, upper bound <= tol) get
``dist = 0``, ``intersecting = True`` and a penetration-direction estimate as ``normal``: the
direction, among the face axes of both primitives, their pairwise cross products and the
centre-to-centre direction, along which A must move least to stop overlapping B (the
separating-axis test; exact for two boxes, an estimate otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from ._checks import check_arrays, check_points
from ._kernels import (Consts, consts, project_local, project_local_jac, soa_rot,
                       soa_rot_t, support_local)
from .primitives import Ball, Box, Cylinder, PrimitiveArrays, pack

__all__ = ["PairDistances", "DistanceResult", "distance_pairs", "distance"]

_TINY = 1e-300


@dataclass(frozen=True)
class PairDistances:
    """Distances of k pairs (row i is pair i). All world coordinates, metres.

    Attributes:
        dist: (k,) minimum distance, >= 0; 0 for intersecting pairs.
        point_a: (k, 3) witness point on primitive a.
        point_b: (k, 3) witness point on primitive b (``dist = ||point_a - point_b||``).
        normal: (k, 3) unit vector from point_b to point_a: moving a along it increases the
            distance (the gradient of ``dist`` w.r.t. point_a). For intersecting pairs an
            estimate of the direction that separates a from b fastest.
        iterations: (k,) alternating-projection iterations (B-then-A sweeps) used.
        converged: (k,) True when the certified error bound reached ``tol``.
        intersecting: (k,) True when the primitives overlap (or are closer than ``tol``).
        gap: (k,) certified bound on the error of ``dist`` (upper minus lower bound), m.
    """

    dist: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    intersecting: np.ndarray
    gap: np.ndarray

    def __len__(self) -> int:
        return int(self.dist.shape[0])


@dataclass(frozen=True)
class DistanceResult:
    """Distance between two primitives (see :class:`PairDistances` for the fields)."""

    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    iterations: int
    converged: bool
    intersecting: bool
    gap: float


def _check_tol(tol: Any, max_iter: Any) -> tuple[float, int]:
    try:
        tol_f = float(tol)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"tol must be a positive number, got {tol!r}") from exc
    if not np.isfinite(tol_f) or tol_f <= 0.0:
        raise ValueError(f"tol must be a positive finite number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    return tol_f, int(max_iter)


def distance_pairs(a: PrimitiveArrays, b: PrimitiveArrays, warm_a: Any = None,
                   warm_b: Any = None, tol: float = 1e-7, max_iter: int = 200) -> PairDistances:
    """Minimum distances of k pairs of primitives: row i of ``a`` against row i of ``b``.

    Args:
        a, b: k primitives each (:class:`PrimitiveArrays`); build pair batches from two
            packed sets and index arrays with ``set_a.take(ia)``, ``set_b.take(ib)``.
        warm_a: optional (k, 3) start points, typically ``point_a`` of the previous call
            (the last witness on a). Default: the centre of a.
        warm_b: optional (k, 3), used only when ``warm_a`` is None: the iteration then
            starts from this point (typically the previous ``point_b``).
        tol: certified accuracy, m: a pair stops when the gap between its upper bound (the
            distance of the current feasible pair) and its dual lower bound is <= tol, so
            ``|dist - exact| <= tol`` for converged pairs. Pairs closer than tol count as
            intersecting.
        max_iter: maximum number of iterations; pairs not certified by then have
            ``converged = False`` and their best (upper-bound) answer.

    Returns:
        :class:`PairDistances`.
    """
    a = check_arrays(a, "a")
    k = len(a)
    b = check_arrays(b, "b", k)
    tol, max_iter = _check_tol(tol, max_iter)
    start = None
    if warm_a is not None:
        start = check_points(warm_a, "warm_a", k)
    elif warm_b is not None:
        start = check_points(warm_b, "warm_b", k)
    if warm_a is not None and warm_b is not None:
        check_points(warm_b, "warm_b", k)
    if k == 0:
        z3 = np.zeros((0, 3))
        z = np.zeros(0)
        return PairDistances(z, z3, z3.copy(), z3.copy(), np.zeros(0, dtype=np.int64),
                             np.zeros(0, dtype=bool), np.zeros(0, dtype=bool), z.copy())
    return _distance_pairs(a, b, start, tol, max_iter)


_R1 = [1, 2, 0]
_R2 = [2, 0, 1]
#: Levenberg-Marquardt damping of the Newton system (I - J + mu I) delta = F: start, floor
#: (J has eigenvalue 1 along exactly parallel faces, where any step is as good as none) and
#: ceiling (mu = 1e3 is practically the plain step).
_MU0 = 1e-3
#: Plain sweeps before the Newton-accelerated ones (warm starts rarely need more).
_PLAIN_SWEEPS = 3
_MU_MIN = 1e-9
_MU_MAX = 1e3


def _sweep(u, rs, rst, t, ta, cst_a, cst_b):
    """One alternating-projection sweep from points ``u`` (A-local): onto B, back onto A.

    Returns ``g`` (on A), ``q`` (on B, A-local coordinates) and the Jacobian factors of
    both projections.
    """
    v, db, ovb, qwb = project_local_jac((rs * u).sum(1) + t, cst_b)
    q = (rst * v).sum(1) + ta
    g, da, ova, qwa = project_local_jac(q, cst_a)
    return g, q, (db, ovb, qwb, da, ova, qwa)


def _jacobian(jf, rs, rst):
    """d g / d u = J_A(q) R^T J_B(p) R, (3, 3, k) with ``[i, j]`` = d g_i / d u_j."""
    db, ovb, qwb, da, ova, qwa = jf
    qr = (qwb[:, None, :] * rs).sum(0)
    m = db[:, None, :] * rs - ovb[:, None, :] * qr[None, :, :]          # J_B R
    n = (rst[:, :, None, :] * m[None, :, :, :]).sum(1)                   # R^T J_B R
    qn = (qwa[:, None, :] * n).sum(0)
    return da[:, None, :] * n - ova[:, None, :] * qn[None, :, :]


def _newton_step(jac, f, mu, max_len):
    """Solve ((1 + mu) I - J) delta = f row-wise (Cramer's rule), ``mu`` (k,) the damping;
    rescale to length <= max_len (k,)."""
    a = -jac
    a[0, 0] += mu
    a[1, 1] += mu
    a[2, 2] += mu
    u = a[:, _R1]
    v = a[:, _R2]
    c = u[_R1] * v[_R2] - u[_R2] * v[_R1]          # c[:, j] = a_{j+1} x a_{j+2}
    det = (a[:, 0] * c[:, 0]).sum(0)
    det = np.where(np.abs(det) > 1e-200, det, 1e-200)
    delta = (c * f[:, None, :]).sum(0) / det
    return delta * (max_len / np.maximum(np.sqrt((delta * delta).sum(0)), max_len))


def _newton_phase(u, g, q, jf, rs, rst, t, ta, cst_a2, cst_b2, max_len, tol, n_iter, m):
    """Safeguarded Newton-accelerated sweeps on m pairs (all arrays already restricted).

    Each iteration sweeps two candidates per pair in one stacked pass: the plain step ``g``
    and the damped Newton step ``P_A(u + delta)`` on the fixed-point equation
    ``G(u) - u = 0``; the candidate whose new pair is closer is kept (so the upper bound
    never increases), the damping adapts per pair (Levenberg-Marquardt).
    Returns g, q, e, ub, lb, done and the iterations spent per pair.
    """
    rs2 = np.concatenate((rs, rs), axis=2)
    rst2 = np.concatenate((rst, rst), axis=2)
    t2 = np.concatenate((t, t), axis=1)
    ta2 = np.concatenate((ta, ta), axis=1)
    cst_a = Consts(*(x[..., :m] for x in cst_a2))
    rows = np.arange(m)
    mu = np.full(m, _MU0)
    done = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.int64)
    jac = _jacobian(jf, rs, rst)
    for i in range(n_iter):
        step = _newton_step(jac, g - u, 1.0 + mu, max_len) * ~done
        cand = np.concatenate((g, project_local(u + step, cst_a)), axis=1)
        g2, q2, jf2 = _sweep(cand, rs2, rst2, t2, ta2, cst_a2, cst_b2)
        e2 = g2 - q2
        ub2 = (e2 * e2).sum(0)
        better = ub2[m:] < ub2[:m]
        mu = np.where(better, np.maximum(0.25 * mu, _MU_MIN), np.minimum(4.0 * mu, _MU_MAX))
        pick = rows + m * better
        u = cand[:, pick]
        g = g2[:, pick]
        q = q2[:, pick]
        e = e2[:, pick]
        ub = np.sqrt(ub2[pick])
        count += ~done
        lb = _lower_bound2(u, q, e, ub, rs2, ta2, cst_a2, cst_b2)
        done |= (ub - lb <= tol) | (ub <= tol)
        if done.all() or i == n_iter - 1:
            break
        jac = _jacobian(jf2, rs2, rst2)[:, :, pick]
    return g, q, e, ub, lb, done, count


def _distance_pairs(a: PrimitiveArrays, b: PrimitiveArrays, start: Optional[np.ndarray],
                    tol: float, max_iter: int) -> PairDistances:
    """:func:`distance_pairs` without input checks (k >= 1)."""
    k = len(a)
    ra, ca = a.rot, a.pos
    rb = b.rot
    d = ca - b.pos
    rel = np.matmul(rb.transpose(0, 2, 1), ra)            # A-local -> B-local rotation
    rs = soa_rot(rel)                                     # (3, 3, k)
    rst = soa_rot_t(rel)
    t = np.einsum("kji,kj->ik", rb, d)                    # A's centre in B-local, (3, k)
    ta = -np.einsum("kji,kj->ik", ra, d)                  # B's centre in A-local, (3, k)
    # per-row constants computed once for the rows repeated twice (stacked passes); the
    # first k columns are views used by the single passes
    cst_a2 = consts(np.concatenate((a.kind, a.kind)), np.concatenate((a.half, a.half)))
    cst_b2 = consts(np.concatenate((b.kind, b.kind)), np.concatenate((b.half, b.half)))
    cst_a = Consts(*(x[..., :k] for x in cst_a2))
    cst_b = Consts(*(x[..., :k] for x in cst_b2))

    if start is None:
        u = np.zeros((3, k))
    else:
        u = np.einsum("kji,kj->ik", ra, start - ca)

    # --- plain sweeps (cheap; enough for most warm-started pairs) ---------------------------
    q = (rst * project_local((rs * u).sum(1) + t, cst_b)).sum(1) + ta  # point on B, A-local
    g = project_local(q, cst_a)                                         # point on A
    e = g - q
    ub = np.sqrt((e * e).sum(0))
    rs2 = np.concatenate((rs, rs), axis=2)
    ta2 = np.concatenate((ta, ta), axis=1)
    lb = _lower_bound2(u, q, e, ub, rs2, ta2, cst_a2, cst_b2)
    done = (ub - lb <= tol) | (ub <= tol)
    count = np.ones(k, dtype=np.int64)
    it = 1
    jf = None
    while not done.all() and it < max_iter and it < _PLAIN_SWEEPS:
        u = g
        if it == _PLAIN_SWEEPS - 1:
            g, q, jf = _sweep(u, rs, rst, t, ta, cst_a, cst_b)
        else:
            q = (rst * project_local((rs * u).sum(1) + t, cst_b)).sum(1) + ta
            g = project_local(q, cst_a)
        e = g - q
        ub = np.sqrt((e * e).sum(0))
        lb = _lower_bound2(u, q, e, ub, rs2, ta2, cst_a2, cst_b2)
        count += ~done
        it += 1
        done |= (ub - lb <= tol) | (ub <= tol)
    if not done.all() and it < max_iter:
        # --- later sweeps, on the unconverged pairs only: plain and Newton candidates ------
        act = np.flatnonzero(~done)
        rows_a, rows_b = a.take(act), b.take(act)
        m = act.shape[0]
        sub = np.concatenate((act, act + k))
        res = _newton_phase(
            u[:, act], g[:, act], q[:, act], tuple(x[..., act] for x in jf),
            rs[:, :, act], rst[:, :, act], t[:, act], ta[:, act],
            Consts(*(x[..., sub] for x in cst_a2)), Consts(*(x[..., sub] for x in cst_b2)),
            2.0 * np.sqrt((rows_a.half ** 2).sum(1) + (rows_b.half ** 2).sum(1)),
            tol, max_iter - it, m)
        g[:, act], q[:, act], e[:, act], ub[act], lb[act], done[act], extra = res
        count[act] += extra

    # --- results in world coordinates -------------------------------------------------------
    gap = np.maximum(ub - lb, 0.0)
    inter = ub <= tol
    world = np.einsum("kij,jmk->mki", ra, np.stack((g, q, e / np.maximum(ub, _TINY)), axis=1))
    point_a = world[0] + ca
    point_b = world[1] + ca
    normal = world[2]
    dist = np.where(inter, 0.0, ub)
    if inter.any():
        idx = np.flatnonzero(inter)
        n_loc = _penetration_normal(rst[:, :, idx], ta[:, idx], _cst_take(cst_a, idx),
                                    _cst_take(cst_b, idx))
        normal[idx] = np.einsum("kij,jk->ki", ra[idx], n_loc)
        gap[idx] = np.minimum(ub[idx], gap[idx])
    return PairDistances(dist, point_a, point_b, normal, count, done, inter, gap)


def _lower_bound2(u: np.ndarray, q: np.ndarray, e: np.ndarray, ub: np.ndarray, rs2: np.ndarray,
                  ta2: np.ndarray, cst_a2: Consts, cst_b2: Consts) -> np.ndarray:
    """Best dual lower bound (k,) over two normals, evaluated in one stacked pass.

    ``e = g - q`` (A's outward normal at g = P_A(q), reversed) and ``u - q`` (B's outward
    normal at q = P_B(u)). When either witness lies inside a face its normal cone is that one
    direction, so the bound is exact as soon as that face is identified. Inputs A-local,
    the ``*2`` arrays are the per-pair data repeated twice.
    """
    w = u - q
    nrm = np.concatenate((e / np.maximum(ub, _TINY),
                          w / np.maximum(np.sqrt((w * w).sum(0)), _TINY)), axis=1)
    lb2 = -(support_local(nrm, cst_a2) + support_local((rs2 * nrm).sum(1), cst_b2)
            + (nrm * ta2).sum(0))
    k = ub.shape[0]
    return np.maximum(lb2[:k], lb2[k:])


def _cst_take(c: Consts, idx: np.ndarray) -> Consts:
    """Rows ``idx`` of per-row constants."""
    return Consts(*(x[..., idx] for x in c))


def _penetration_normal(rst: np.ndarray, ta: np.ndarray, cst_a: Consts,
                        cst_b: Consts) -> np.ndarray:
    """Separating-axis estimate of the direction (A-local, (3, m)) that separates A from B.

    ``rst`` (3, 3, m) holds B's axes in A-local coordinates as columns ``rst[:, j]``.
    Candidates: A's axes, B's axes, their 9 cross products and the direction from B's
    centre to A's centre, both signs; the one with the smallest penetration depth
    ``h_A(n) + h_B(n) + n . c_B`` wins. Always finite and unit (axes never degenerate).
    """
    m = rst.shape[2]
    bx, by, bz = rst[0], rst[1], rst[2]                                       # (3, m) each
    z = np.zeros_like(bx)
    # columns: A's axes e_x, e_y, e_z; B's axes; e_x x b_j, e_y x b_j, e_z x b_j; centre
    cand = np.concatenate((
        np.broadcast_to(np.eye(3)[:, :, None], (3, 3, m)), rst,
        np.stack((z, -bz, by)), np.stack((bz, z, -bx)), np.stack((-by, bx, z)),
        -ta[:, None, :]), axis=1)                                               # (3, 16, m)
    norm = np.sqrt((cand * cand).sum(0))
    valid = norm > 1e-9
    cand = cand / np.maximum(norm, 1e-300)
    ca = Consts(*(x[:, None, :] if x.ndim == 2 else x[None, :] for x in cst_a))
    cb = Consts(*(x[:, None, :] if x.ndim == 2 else x[None, :] for x in cst_b))
    n_b = (rst[:, :, None, :] * cand[:, None, :, :]).sum(0)      # B-local: rel @ n
    # the primitives are centrally symmetric: h(-n) = h(n), so both signs share the supports
    supp = support_local(cand, ca) + support_local(n_b, cb)
    proj = (cand * ta[:, None, :]).sum(0)
    valid = np.concatenate((valid, valid))
    depth = np.where(valid, np.concatenate((supp + proj, supp - proj)), np.inf)  # (32, m)
    best = np.argmin(depth, axis=0)
    nc = cand.shape[1]
    sign = np.where(best < nc, 1.0, -1.0)
    return cand[:, best % nc, np.arange(m)] * sign


def _as_primitive(p: Any, name: str) -> None:
    if not isinstance(p, (Box, Cylinder, Ball)):
        raise TypeError(f"{name} must be a Box, Cylinder or Ball, got {type(p).__name__}")


def distance(prim_a: Any, prim_b: Any, tol: float = 1e-7, max_iter: int = 200,
             warm_start: Any = None) -> DistanceResult:
    """Minimum distance between two primitives (Box, Cylinder or Ball).

    Args:
        prim_a, prim_b: the primitives.
        tol, max_iter: see :func:`distance_pairs`.
        warm_start: optional start point on ``prim_a`` (3,), or a previous
            :class:`DistanceResult` (its ``point_a`` is used).

    Returns:
        :class:`DistanceResult`; ``normal`` points from ``point_b`` to ``point_a``.
    """
    _as_primitive(prim_a, "prim_a")
    _as_primitive(prim_b, "prim_b")
    if isinstance(warm_start, DistanceResult):
        warm_start = warm_start.point_a
    if warm_start is not None:
        warm_start = check_points(warm_start, "warm_start", 1)
    res = distance_pairs(pack([prim_a]), pack([prim_b]), warm_a=warm_start, tol=tol,
                         max_iter=max_iter)
    return DistanceResult(float(res.dist[0]), res.point_a[0], res.point_b[0], res.normal[0],
                          int(res.iterations[0]), bool(res.converged[0]),
                          bool(res.intersecting[0]), float(res.gap[0]))
