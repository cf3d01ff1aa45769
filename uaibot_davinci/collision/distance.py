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
  near-touching curved surfaces). The lower bound is reduced by what rounding can do to it:
  a normal that is itself rounding noise (a start point on the other primitive) would
  otherwise certify any distance. "The points stopped moving" is *not* used: linear
  convergence at a shallow angle moves the points by less than ``tol`` per step while still
  far from the answer.
* **Safeguarded Newton acceleration.** Alternating projections are a fixed-point iteration
  ``u <- G(u) = P_A(P_B(u))``; when the sets meet at a shallow angle (near-parallel faces,
  near-touching curved surfaces) or the witness slides along an edge, G is close to a map
  with an eigenvalue near 1 and the points creep. The first sweep (all a good warm start
  usually needs) also yields the closed-form Jacobians of its two projections; each pair it
  leaves open takes one Newton step on ``G(u) - u = 0`` from there (exact where G is affine:
  a witness on an edge or a face), projected onto A and kept only if its pair is closer. The
  few pairs that step does not settle take two plain sweeps and one sweep from the Aitken
  extrapolation of their last three iterates, and the ones still open go on with
  iterations that evaluate G at two candidates at once (one stacked numpy pass): the plain
  step ``G(u_n)`` and a damped (Levenberg-Marquardt) Newton step, projected back onto A.
  Every accepted candidate has a closer pair, so the upper bound never increases and the
  answer is still a fixed point of alternating projections (checked by the certificate
  above); the damping grows when the Newton candidate loses and shrinks when it wins. Only
  the unconverged pairs take part in the later stages. A pair settled by an extrapolation
  or a Newton step stops only when its gap is below ``tol / 100``: a certified distance
  does not certify the witness direction (for a gap g at distance d the normal is only
  known to within about ``sqrt(2 g / d)``).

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
from typing import Any, NamedTuple, Optional

import numpy as np

from ._checks import check_arrays, check_points
from ._kernels import RADIAL_MASK, Consts, support_local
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
            intersecting. The lower bound carries a rounding margin of about
            ``4 eps S^2 / dist`` (S: the pair's size plus the distance of its centres), so a
            tol much below 1e-12 m may not be certifiable for metre-sized pairs: those run
            to ``max_iter`` and return ``converged = False`` with their best answer.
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


#: Levenberg-Marquardt damping of the Newton system (I - J + mu I) delta = F: start, floor
#: (J has eigenvalue 1 along exactly parallel faces, where any step is as good as none) and
#: ceiling (mu = 1e3 is practically the plain step).
_MU0 = 1e-3
#: Plain sweeps after a Newton start that did not settle a pair, before the extrapolation.
_PLAIN_SWEEPS = 2
#: Rounding margin of a lower bound, in units of S^2 (see pairs_soa): 4 eps.
_ROUNDING = 4.0 * np.finfo(np.float64).eps
#: Damping of the Newton step that follows the first sweep (the Jacobian is exact there).
_MU_START = 1e-6
_MU_MIN = 1e-9
_MU_MAX = 1e3
#: Largest convergence ratio the extrapolation takes: its step is at most 999 times the
#: last sweep's (r ~ 1: a witness sliding at a steady rate towards the end of an edge).
_R_MAX = 0.999
#: The extrapolation is tried where the last two steps make an angle with cos^2 >= this.
_COS2_MIN = 0.99
#: An extrapolated pair stops at once only when its gap is <= _EXTRAP_TOL * tol.
_EXTRAP_TOL = 1e-2

# --- implementation notes ---------------------------------------------------------------------
# Small batches (50-150 pairs) are dominated by the ~0.3-1 us fixed cost of each numpy call
# (more for broadcasting, strided operands and reductions along a short axis), so the kernel
# below is organised to minimise the number of calls, not the arithmetic:
#
# * Per-pair data in three arrays (see _views): the homogeneous rotations [R | t] and
#   [R^T | c_B] (with the start point appended) from a few einsums on the world poses, and
#   all constants of the projections and support functions of A and B as rows of one
#   (_NR + 1, n) array (pair_consts: one ``take`` on a per-type-pair table; a caller whose
#   pairs keep their shapes computes it once). Restricting to the unconverged pairs is three
#   ``take``, doubling for the two-candidate Newton sweep three ``concatenate``.
# * Structure of arrays, every operand (3, n) or (2, 3, n) and contiguous along n: a
#   rotation is one einsum, the radial norm of a projection one ``ones((3, 3)) @ x`` (already
#   repeated on the three rows, so that no (n,) operand has to be broadcast), the sums of the
#   lower bound one ``ones3 @ t``.
# * Lower bound without extra rotations and with one support evaluation per normal: with
#   g = P_A(q) (q outside A), g is A's support point in the direction q - g, so
#   h_A(g - q) = -(g - q).g exactly; likewise for v = P_B(p) in B's frame. The bound of
#   normal 1, e = g - q (A-local), is therefore (m.p' - h_B(m)) / |m| with p' = R g + t (the
#   next sweep's point in B's frame, computed anyway) and m = p' - v = R e; that of normal 2,
#   w = q - u, is (w.q - h_A(w)) / |w|. Both are one expression on stacked (2, 3, n) arrays
#   D = X - Y with X = [p', q], Y = [v, u]; the same value as
#   -(h_A(n) + h_B(R n) + n.c_B) up to rounding.
# * All pairs take the first sweep (with the Jacobian factors of its projections when open
#   pairs are expected, ``jac_first``); only the few unconverged ones (1-5 of ~100 on the
#   thesis trajectory) take the Newton step: one sweep of a small batch plus a 3x3 solve by
#   Cramer's rule. Everything a step costs beyond one sweep is that stage's ~100 calls.

_ONES3 = np.ones(3)
_ONES33 = np.ones((3, 3))
_EYE3 = np.eye(3)[:, :, None]


def _const_tables():
    """Row tables of the per-pair constant array (see :func:`_views`)."""
    w = RADIAL_MASK                                   # [type, c]
    one = np.ones((3, 3))
    # rows: w_b, w_a, wc_b, wc_a, h_b, h_a, nh_b, nh_a, rr_b, rr_a, wr_b, wr_a, wch_b, wch_a
    # (3 rows each)
    fac = []                                          # (type factor, normal, half index)
    for f in (w, 1.0 - w, one, -one, one):
        for nrm in (0, 1):
            fac += [(f, nrm, c) for c in range(3)]
    for f in (w, 1.0 - w):
        fac += [(f, nrm, c) for nrm in (0, 1) for c in range(3)]
    tab = np.zeros((len(fac), 9))
    for r, (f, nrm, c) in enumerate(fac):
        for ka in range(3):
            for kb in range(3):
                tab[r, kb + 3 * ka] = f[kb if nrm == 0 else ka, c]
    # half sizes multiplying rows 12: (index into [half_b, half_a] (6,)); rr uses half[0]
    hidx = [3 * nrm + (0 if 24 <= r < 30 else c) for r, (f, nrm, c) in enumerate(fac)][12:]
    return tab, np.array(hidx)


#: _TYPE9[row, kind_b + 3 * kind_a]: the type factor of each constant row; _HIDX: the half
#: size multiplying rows 12: (rows 24:30 get half[0] and are squared afterwards)
_TYPE9, _HIDX = _const_tables()
_NR = _TYPE9.shape[0]
#: Cramer's rule: rows of a (3, 3) matrix flattened as 3 * i + j, for the four factors of
#: the cofactors c[i, j] = a[i+1, j+1] a[i+2, j+2] - a[i+2, j+1] a[i+1, j+2]
_I1 = (np.arange(3)[:, None] + 1) % 3
_I2 = (np.arange(3)[:, None] + 2) % 3
_J1 = (np.arange(3)[None, :] + 1) % 3
_J2 = (np.arange(3)[None, :] + 2) % 3
_CRAMER = np.stack((3 * _I1 + _J1, 3 * _I2 + _J2, 3 * _I2 + _J1, 3 * _I1 + _J2)).reshape(4, 9)


def _views(pairs):
    """Named views of the per-pair data ``(fb, ct)``: fb (2, 3, 5, n) holds f5 = fb[0] =
    [R | t | p0] (B-local from A-local) and b5 = fb[1] = [R^T | c_B | u0] (A-local from
    B-local), ct (_NR + 2, n) the constants of the projections and support functions, the
    bound on a Newton step and this call's rounding margin of the lower bounds."""
    fb, ct = pairs
    return (fb[0, :, :4], fb[1, :, :4], ct[0:3], ct[3:6], ct[6:9], ct[9:12], ct[12:15],
            ct[15:18], ct[18:21], ct[21:24], ct[24:27], ct[27:30],
            ct[30:36].reshape(2, 3, -1), ct[36:42].reshape(2, 3, -1), ct[_NR + 1])


def _take_pairs(pairs, idx):
    fb, ct = pairs
    return fb.take(idx, axis=3), ct.take(idx, axis=1)


def _double_pairs(pairs):
    fb, ct = pairs
    return np.concatenate((fb, fb), axis=3), np.concatenate((ct, ct), axis=1)


def _project(x, w, wc, h, nh, rr, out):
    """Projection of local points x (3, n) onto their primitives, written to ``out``.

    Same formula as ``_kernels.project_local`` with ``wc + w * s`` written ``max(wc, s)``
    (w is a 0/1 mask and 0 < s <= 1); every array is (3, n) (``rr`` = r^2 repeated on the
    three rows, the radial norm summed into all three rows by one matrix product) since
    broadcasting a (n,) operand costs more than the arithmetic.
    """
    xw = x * w
    xw *= xw
    rho2 = np.dot(_ONES33, xw)
    np.maximum(rho2, rr, out=rho2)
    np.divide(rr, rho2, out=rho2)
    np.sqrt(rho2, out=rho2)
    np.maximum(rho2, wc, out=rho2)
    rho2 *= x
    np.minimum(rho2, h, out=rho2)
    np.maximum(rho2, nh, out=out)


def _project_jac(x, w, wc, h, nh, rr, out, jd, jov, jqw):
    """:func:`_project` plus the Jacobian factors ``dy/dx = diag(jd) - jov (x) jqw``."""
    np.multiply(x, w, out=jqw)
    np.multiply(jqw, jqw, out=jov)
    rho2 = np.dot(_ONES33, jov)
    mx = np.maximum(rho2, rr)
    s = np.divide(rr, mx)
    np.sqrt(s, out=s)
    np.maximum(wc, s, out=jd)                     # the scale of each component
    np.multiply(x, jd, out=jov)                   # before clipping
    np.minimum(jov, h, out=out)
    np.maximum(out, nh, out=out)
    msk = out == jov                              # not clipped
    jd *= msk
    s /= mx                                       # d(scale)/d(rho2) factor, 0 inside
    s *= rho2 > rr
    s *= msk
    np.multiply(s, jqw, out=jov)


def _rotate(mh, xh, out):
    """``out (3, n) = M x + t`` for homogeneous ``mh`` (3, 4, n) = [M | t] and ``xh`` (4, n)."""
    np.einsum("ijn,jn->in", mh, xh, out=out)


def _bounds(x, y, wr2, wch2, margin, t):
    """Upper bound (n,) and dual lower bound (n,) of the sweep held in ``x``, ``y``.

    ``x`` (2, 3, n) = [p', q], ``y`` (2, 4, n) = [v, u] homogeneous, ``t`` a (3, 2, 3, n)
    work array. See the implementation notes above. ``margin`` (n,) is what rounding can
    add to ``n . x - h(n)`` for a normal n whose own rounding error is that of a coordinate
    (see pairs_soa): subtracted before the division by |n|, it invalidates the bound of a
    normal that is rounding noise (a start point on B: q - u ~ 1e-17) and costs nothing for
    a normal of useful length.
    """
    d = x - y[:, :3]
    np.multiply(d, d, out=t[0])
    np.multiply(d, wr2, out=t[1])
    np.multiply(t[1], t[1], out=t[1])
    np.multiply(d, x, out=t[2])
    np.abs(d, out=d)
    d *= wch2
    t[2] -= d
    s = _ONES3 @ t                                  # (3, 2, n): |d|^2, (r |w d|)^2, d.x - ...
    sq = np.sqrt(s[:2])
    lbs = s[2] - sq[1]
    lbs -= margin
    lbs /= np.maximum(sq[0], _TINY)
    return sq[0, 0], np.maximum(lbs[0], lbs[1])


def _sweep(v, p, x, y, yn, t):
    """One alternating-projection sweep: from ``p`` (B-local) and ``u = y[1]`` (A-local,
    homogeneous) writes ``v = y[0]``, ``q = x[1]``, ``g = yn[1]``, ``p' = x[0]``;
    returns the upper and lower bounds."""
    fh, bh, w_b, w_a, wc_b, wc_a, h_b, h_a, nh_b, nh_a, rr_b, rr_a, wr2, wch2, margin = v
    _project(p, w_b, wc_b, h_b, nh_b, rr_b, y[0, :3])
    _rotate(bh, y[0], x[1])
    _project(x[1], w_a, wc_a, h_a, nh_a, rr_a, yn[1, :3])
    _rotate(fh, yn[1], x[0])
    return _bounds(x, y, wr2, wch2, margin, t)


def _sweep_jac(v, p, x, y, yn, t, jf):
    """:func:`_sweep` plus the Jacobian factors of both projections in ``jf`` (6, 3, n)."""
    fh, bh, w_b, w_a, wc_b, wc_a, h_b, h_a, nh_b, nh_a, rr_b, rr_a, wr2, wch2, margin = v
    _project_jac(p, w_b, wc_b, h_b, nh_b, rr_b, y[0, :3], jf[0], jf[1], jf[2])
    _rotate(bh, y[0], x[1])
    _project_jac(x[1], w_a, wc_a, h_a, nh_a, rr_a, yn[1, :3], jf[3], jf[4], jf[5])
    _rotate(fh, yn[1], x[0])
    return _bounds(x, y, wr2, wch2, margin, t)


def _jacobian(jf, fh, bh):
    """d g / d u = J_A(q) R^T J_B(p) R, (3, 3, n) with ``[i, j]`` = d g_i / d u_j."""
    db, ovb, qwb, da, ova, qwa = jf
    rs = fh[:, :3]                                 # [i, j] = R[i, j]
    rst = bh[:, :3]                                # [i, j] = R^T[i, j]
    qr = _ONES3 @ (rst * qwb)                      # qr_j = sum_i qwb_i R_ij
    m = db[:, None, :] * rs
    m -= ovb[:, None, :] * qr                      # J_B R
    n = _ONES3 @ (rst[:, None, :, :] * m.transpose(1, 0, 2))   # R^T J_B R, [i, j]
    qn = _ONES3 @ (n.transpose(1, 0, 2) * qwa)     # qn_j = sum_i qwa_i n_ij
    n *= da[:, None, :]
    n -= ova[:, None, :] * qn
    return n


def _newton_step(jac, f, mu1, max_len):
    """Solve (mu1 I - J) delta = f row-wise (Cramer's rule), ``mu1`` (n,) = 1 + damping;
    rescale to length <= max_len (n,)."""
    a = _EYE3 * mu1 - jac
    c4 = a.reshape(9, -1).take(_CRAMER, axis=0)   # (4, 9, n)
    c = c4[0] * c4[1]
    c -= c4[2] * c4[3]                             # c[3 i + j] = cofactor (i, j)
    c = c.reshape(3, 3, -1)
    det = _ONES3 @ (a[:, 0] * c[:, 0])
    det = np.where(np.abs(det) > 1e-200, det, 1e-200)
    delta = _ONES3 @ (c.transpose(1, 0, 2) * f)   # delta_j = sum_i c[i, j] f_i
    delta /= det
    nrm = np.sqrt(np.dot(_ONES3, delta * delta))
    delta *= max_len / np.maximum(nrm, max_len)
    return delta


def _buffers(n):
    """Work arrays of one batch of n columns: x (2, 3, n), y and yn (2, 4, n) with their
    homogeneous row set to 1, t (3, 2, 3, n)."""
    yy = np.empty((2, 2, 4, n))
    yy[:, :, 3] = 1.0
    return np.empty((2, 3, n)), yy[0], yy[1], np.empty((3, 2, 3, n))


def _distance_pairs(a: PrimitiveArrays, b: PrimitiveArrays, start: Optional[np.ndarray],
                    tol: float, max_iter: int) -> PairDistances:
    """:func:`distance_pairs` without input checks (k >= 1); ``start`` (k, 3) world or None."""
    ra = np.ascontiguousarray(a.rot.transpose(1, 2, 0))
    ca = np.ascontiguousarray(a.pos.T)
    u0 = None
    if start is not None:
        u0 = np.einsum("jin,jn->in", ra, start.T - ca)     # A-local: ra^T (s - c_A)
    raw = pairs_soa(ra, ca, np.ascontiguousarray(b.rot.transpose(1, 2, 0)),
                    np.ascontiguousarray(b.pos.T), pair_consts(a.kind, a.half, b.kind, b.half),
                    u0, tol, max_iter, jac_first=start is None)
    w = raw.world.transpose(0, 2, 1)
    return PairDistances(raw.dist, w[0].copy(), w[1].copy(), w[2].copy(), raw.iterations,
                         raw.converged, raw.intersecting, raw.gap)


def pair_consts(kind_a: np.ndarray, half_a: np.ndarray, kind_b: np.ndarray,
                half_b: np.ndarray) -> np.ndarray:
    """Constant rows (_NR + 2, k) of the projections and support functions of k pairs, from the
    type codes (k,) and half sizes (k, 3) of both sides: pairs whose primitives keep their
    shape (an arm's links against the walls) can compute them once and reuse them."""
    ct = np.empty((_NR + 2, kind_a.shape[0]))
    _TYPE9.take(kind_b + 3 * kind_a, axis=1, out=ct[:_NR])
    ct[12:_NR] *= np.concatenate((half_b.T, half_a.T)).take(_HIDX, axis=0)
    np.multiply(ct[24:30], ct[24:30], out=ct[24:30])
    # last row: the longest Newton step, twice the diagonal of the pair's boxes
    np.sqrt(np.dot(_ONES3, ct[12:15] * ct[12:15] + ct[15:18] * ct[15:18]), out=ct[_NR])
    ct[_NR] *= 2.0
    ct[_NR + 1] = 0.0                  # the kernel's rounding margin, set per call
    return ct


class RawPairs(NamedTuple):
    """Result of :func:`pairs_soa` in the structure-of-arrays layout (k pairs).

    ``world`` (3, 3, k) holds [point_a, point_b, normal] as world columns ``world[v][:, i]``;
    ``local_a`` (3, k) is point_a in A's own frame (what a warm start of the next call needs).
    The other fields are those of :class:`PairDistances`.
    """

    dist: np.ndarray
    world: np.ndarray
    local_a: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    intersecting: np.ndarray
    gap: np.ndarray


def pairs_soa(ra: np.ndarray, ca: np.ndarray, rb: np.ndarray, cb: np.ndarray, ct: np.ndarray,
              u0: Optional[np.ndarray], tol: float, max_iter: int,
              jac_first: bool = True) -> RawPairs:
    """The distance kernel on k >= 1 pairs in the structure-of-arrays layout (no checks).

    Args:
        ra, rb: (3, 3, k) world rotations, ``ra[i, j, p]`` = R_A[i, j] of pair p.
        ca, cb: (3, k) world centres.
        ct: (_NR + 2, k) from :func:`pair_consts`; its last row is overwritten (this
            call's rounding margin).
        u0: (3, k) start points in A's frame (a previous ``local_a``), or None (centres).
        tol, max_iter: see :func:`distance_pairs`.
        jac_first: compute the Jacobian factors of the projections in the first sweep, for
            all pairs (a few calls more), rather than again for the pairs it leaves open
            (a few calls more, only when there are such pairs): True when open pairs are
            expected (cold starts, large motions between calls).
    """
    k = ca.shape[1]
    # --- per-pair frames: f5 = [R | t | p0] (B-local from A-local, R = rb^T ra, t = c_A in
    # B-local, p0 the start in B-local), b5 = [R^T | c_B in A-local | u0] ---------------------
    d = ca - cb
    fb = np.empty((2, 3, 5, k))
    f5, b5 = fb[0], fb[1]
    np.einsum("lin,ljn->ijn", rb, ra, out=f5[:, :3])
    np.einsum("lin,ln->in", rb, d, out=f5[:, 3])
    b5[:, :3] = f5[:, :3].transpose(1, 0, 2)
    np.einsum("lin,ln->in", ra, d, out=b5[:, 3])
    np.negative(b5[:, 3], out=b5[:, 3])
    if u0 is None:
        b5[:, 4] = 0.0
        f5[:, 4] = f5[:, 3]
    else:
        b5[:, 4] = u0
        np.einsum("ijn,jn->in", f5[:, :3], u0, out=f5[:, 4])
        f5[:, 4] += f5[:, 3]
    # rounding margin of the lower bounds: coordinates of this pair are at most about
    # S = |c_B| + 2 sqrt(|h_A|^2 + |h_B|^2) (row _NR) in A's frame, so a normal built from
    # two of them carries an error of a few eps S, which moves n . x - h(n) by a few eps S^2
    cs = np.sqrt(np.dot(_ONES3, b5[:, 3] * b5[:, 3]))
    cs += ct[_NR]
    np.multiply(cs, cs, out=ct[_NR + 1])
    ct[_NR + 1] *= _ROUNDING
    pairs = (fb, ct)
    v = _views(pairs)

    # --- first sweep on all pairs (enough for most warm-started pairs); the Newton step of
    # the few pairs it leaves open needs the Jacobian factors of its two projections ------
    x, y, yn, t = _buffers(k)
    y[1, :3] = b5[:, 4]
    if jac_first:
        jf_all = np.empty((6, 3, k))
        ub, lb = _sweep_jac(v, f5[:, 4], x, y, yn, t, jf_all)
    else:
        jf_all = None
        ub, lb = _sweep(v, f5[:, 4], x, y, yn, t)
    y, yn = yn, y                            # y[1]: g, the next start; yn[1]: its start u
    g, q = y[1, :3], x[1]
    # open: neither certified nor intersecting (an intersecting pair has ub <= tol)
    act = np.flatnonzero((ub - lb > tol) & (ub > tol))
    if act.size == 0:
        return _finish(ra, ca, g, q, ub, lb, None, None, tol, pairs)
    done = np.ones(k, dtype=bool)
    done[act] = False
    cnt = np.ones(k, dtype=np.int64)
    if max_iter > 1:
        res = _newton_start(_take_pairs(pairs, act), yn[1].take(act, axis=1),
                            y[1].take(act, axis=1), q.take(act, axis=1), ub.take(act),
                            lb.take(act), tol, max_iter - 1,
                            None if jf_all is None else jf_all.take(act, axis=2))
        g[:, act], q[:, act], ub[act], lb[act], done[act], extra = res
        cnt[act] += extra
    return _finish(ra, ca, g, q, ub, lb, cnt, done, tol, pairs)


def _keep_closer(ub_new, new, ub_old, old):
    """Per pair, the candidate state ``new`` where its upper bound ``ub_new`` (m,) is <=
    ``ub_old``, else ``old`` (tuples of arrays whose last axis is the pair), so that the
    upper bound never increases; also returns that mask."""
    better = ub_new <= ub_old
    if better.all():                               # the usual case: no selection needed
        return new, better
    return tuple(np.where(better, a, b) for a, b in zip(new, old)), better


def _newton_start(pairs, u, g, q, ub, lb, tol, n_iter, jf=None):
    """The pairs the first sweep left open (arrays restricted to them): one Newton step.

    From the first sweep ``u -> g = G(u)`` (homogeneous (4, m), A-local; q its point on B)
    and the Jacobians of its two projections, the step solves (I - J) delta = G(u) - u
    (barely damped: _MU_START); the sweep from u + delta is kept where its pair is closer
    than (q, g) (bounds ``ub``, ``lb``), so the upper bound never increases. For a witness sliding along an edge
    or a face (G affine there) it lands on the answer. Pairs whose gap is still above
    _EXTRAP_TOL * tol (a certified distance does not certify the witness direction) go on
    with :func:`_continue`. Returns g, q, ub, lb, done and the iterations spent per pair.
    """
    v = _views(pairs)
    m = ub.shape[0]
    # Jacobian factors of the first sweep's two projections, at their inputs: the start in
    # B's frame (f5[:, 4]) and q (the point projected onto A)
    if jf is None:
        jf = np.empty((6, 3, m))
        tmp = np.empty((3, m))
        _project_jac(pairs[0][0, :, 4].copy(), v[2], v[4], v[6], v[8], v[10], tmp, jf[0], jf[1],
                     jf[2])
        _project_jac(q, v[3], v[5], v[7], v[9], v[11], tmp, jf[3], jf[4], jf[5])
    step = _newton_step(_jacobian(jf, v[0], v[1]), g[:3] - u[:3], 1.0 + _MU_START,
                        pairs[1][_NR])
    x, y, yn, t = _buffers(m)
    np.add(u[:3], step, out=y[1, :3])       # the sweep starts from the step itself: its pair
    _rotate(v[0], y[1], x[0])               # (P_A(P_B(s)), P_B(s)) and bounds need no P_A(s)
    ub2, lb2 = _sweep(v, x[0], x, y, yn, t)
    (g, q, ub, lb), _ = _keep_closer(ub2, (yn[1], x[1], ub2, lb2), ub, (g, q, ub, lb))
    gap = ub - np.maximum(lb, 0.0)
    done = gap <= tol
    count = np.ones(m, dtype=np.int64)
    if n_iter > 1:
        act = np.flatnonzero(gap > _EXTRAP_TOL * tol)
        if act.size:
            res = _continue(_take_pairs(pairs, act), g[:3].take(act, axis=1), tol, n_iter - 1)
            g[:3, act], q[:, act], ub[act], lb[act], done[act], extra = res
            count[act] += extra
    return g[:3], q, ub, lb, done, count


def _continue(pairs, g, tol, n_iter):
    """Pairs a Newton step did not settle: _PLAIN_SWEEPS plain sweeps from ``g`` (on A,
    (3, m) A-local), then :func:`_accelerate` on the ones still open. Returns g, q, ub, lb,
    done and the iterations spent per pair."""
    v = _views(pairs)
    m = g.shape[1]
    x, y, yn, t = _buffers(m)
    y[1, :3] = g
    _rotate(v[0], y[1], x[0])
    done = np.zeros(m, dtype=bool)
    cnt = np.zeros(m, dtype=np.int64)
    it = 0
    while it < n_iter and it < _PLAIN_SWEEPS and not done.all():
        ub, lb = _sweep(v, x[0], x, y, yn, t)
        y, yn = yn, y
        cnt += ~done
        it += 1
        done |= ub - np.maximum(lb, 0.0) <= tol
    g_new, q = y[1, :3], x[1]
    if it == _PLAIN_SWEEPS and it < n_iter and not done.all():
        # three iterates g -> yn[1] -> y[1] on A: the history of the extrapolation
        act = np.flatnonzero(~done)
        res = _accelerate(_take_pairs(pairs, act), g.take(act, axis=1), yn[1].take(act, axis=1),
                          y[1].take(act, axis=1), q.take(act, axis=1), ub.take(act),
                          lb.take(act), tol, n_iter - it)
        g_new[:, act], q[:, act], ub[act], lb[act], done[act], extra = res
        cnt[act] += extra
    return g_new, q, ub, lb, done, cnt


def _accelerate(pairs, g0, u, g, q, ub, lb, tol, n_iter):
    """Later iterations on the m unconverged pairs (arrays already restricted).

    First one sweep from the Aitken extrapolation of the last three iterates
    ``g0 -> u -> g`` (see :func:`_extrapolate`), projected onto A, kept where its pair is
    closer than the current one (so the upper bound never increases): one sweep of a small
    batch (with the Jacobian factors, for a Newton follow-up), pairs whose last two steps
    are not parallel taking the plain step. Pairs still uncertified, and extrapolated pairs
    with gap > _EXTRAP_TOL * tol, go on with :func:`_newton_phase` from the kept state. ``g0`` (3, m), ``u``, ``g`` homogeneous (4, m) with ``g = G(u)``, ``q``
    (3, m) and ``ub``, ``lb`` (m,) the current pair and bounds. Returns g, q, ub, lb, done
    and the iterations spent per pair.
    """
    v = _views(pairs)
    m = ub.shape[0]
    e, lin = _extrapolate(g0, u[:3], g[:3])
    if not lin.any():                              # nothing to extrapolate: Newton at once
        return _newton_phase(pairs, u, g, _jac_factors(pairs, u), tol, n_iter)
    x, y, yn, t = _buffers(m)
    _project(e, v[3], v[5], v[7], v[9], v[11], y[1, :3])
    _rotate(v[0], y[1], x[0])
    jf = np.empty((6, 3, m))
    ub2, lb2 = _sweep_jac(v, x[0], x, y, yn, t, jf)
    (u, g, q, ub, lb), better = _keep_closer(ub2, (y[1], yn[1], x[1], ub2, lb2), ub,
                                             (u, g, q, ub, lb))
    gap = ub - np.maximum(lb, 0.0)
    done = gap <= tol
    # a certified distance does not certify the witness direction (error up to
    # sqrt(2 gap / dist)): an extrapolated pair that only just met tol takes one more
    # (Newton) iteration, which lands it as close as the Newton iterations always did; the
    # plain steps (not lin) stop by the usual rule
    sure = gap <= np.where(lin, _EXTRAP_TOL * tol, tol)
    count = np.ones(m, dtype=np.int64)
    if n_iter > 1 and not sure.all():
        act = np.flatnonzero(~sure)
        sub = _take_pairs(pairs, act)
        u = u.take(act, axis=1)
        jf = jf.take(act, axis=2)
        lost = np.flatnonzero(~better.take(act))
        if lost.size:                              # kept u = the old start: its factors
            jf[:, :, lost] = _jac_factors(_take_pairs(sub, lost), u.take(lost, axis=1))
        res = _newton_phase(sub, u, g.take(act, axis=1), jf, tol, n_iter - 1)
        g[:3, act], q[:, act], ub[act], lb[act], done[act], extra = res
        count[act] += extra
    return g[:3], q, ub, lb, done, count


def _extrapolate(g0, u, g):
    """Aitken extrapolation of the last three iterates g0 -> u -> g (A-local, (3, m)) of a
    linearly converging iteration: ``g + r / (1 - r) (g - u)`` with the ratio
    ``r = (g - u).(u - g0) / |u - g0|^2`` clipped to [0, _R_MAX] (so the step is at most
    ``_R_MAX / (1 - _R_MAX)`` times the last one). Exact for an affine map with one slow
    direction (a witness sliding along an edge or a face); for r ~ 1 (a witness sliding at
    a steady rate) the step overshoots and the projection onto A stops it at the end of
    the edge."""
    d = np.empty((2, 3, g.shape[1]))
    np.subtract(u, g0, out=d[0])
    np.subtract(g, u, out=d[1])
    s = _ONES3 @ (d[0] * d)                        # (2, m): |u - g0|^2, (g - u).(u - g0)
    r = s[1] / np.maximum(s[0], _TINY)
    # one slow direction: the last two steps (nearly) parallel; the others take the plain
    # step (r = 0: the candidate is g itself, its sweep G(g))
    lin = s[1] * s[1] >= _COS2_MIN * s[0] * (_ONES3 @ (d[1] * d[1]))
    r *= lin
    np.maximum(r, 0.0, out=r)
    np.minimum(r, _R_MAX, out=r)
    r /= 1.0 - r
    step = d[1]
    step *= r
    step += g
    return step, lin


def _jac_factors(pairs, u):
    """Jacobian factors (6, 3, m) of the sweep from ``u`` (homogeneous (4, m), A-local)."""
    v = _views(pairs)
    x, y, yn, t = _buffers(u.shape[1])
    y[1] = u
    _rotate(v[0], u, x[0])
    jf = np.empty((6, 3, u.shape[1]))
    _sweep_jac(v, x[0], x, y, yn, t, jf)
    return jf


def _newton_phase(pairs, u, g, jf, tol, n_iter):
    """Safeguarded Newton-accelerated sweeps on m pairs (all arrays already restricted).

    Each iteration sweeps two candidates per pair in one stacked pass (columns [:m] and
    [m:] of a doubled batch): the plain step ``g = G(u)`` and the damped Newton step
    ``P_A(u + delta)`` on the fixed-point equation ``G(u) - u = 0``; the candidate whose new
    pair is closer is kept (so the upper bound never increases), the damping adapts per
    pair (Levenberg-Marquardt). ``u``, ``g`` homogeneous (4, m) with ``g = G(u)``; ``jf``
    the Jacobian factors at ``u``. Returns g, q, ub, lb, done and the iterations spent per
    pair.
    """
    v = _views(pairs)
    m = u.shape[1]
    max_len = pairs[1][_NR]
    mu = np.full(m, _MU0)
    v2 = _views(_double_pairs(pairs))
    x, y, yn, t = _buffers(2 * m)
    p = np.empty((3, 2 * m))
    jf2 = np.empty((6, 3, 2 * m))
    rows = np.arange(m)
    done = np.zeros(m, dtype=bool)
    live = np.ones(m)                                  # 1.0 while not done
    count = np.zeros(m, dtype=np.int64)
    jac = _jacobian(jf, v[0], v[1])
    for i in range(n_iter):
        step = _newton_step(jac, g[:3] - u[:3], 1.0 + mu, max_len)
        step *= live
        step += u[:3]
        y[1, :3, :m] = g[:3]
        _project(step, v[3], v[5], v[7], v[9], v[11], y[1, :3, m:])
        _rotate(v2[0], y[1], p)
        ub2, lb2 = _sweep_jac(v2, p, x, y, yn, t, jf2)
        better = ub2[m:] < ub2[:m]
        mu = np.where(better, np.maximum(0.25 * mu, _MU_MIN), np.minimum(4.0 * mu, _MU_MAX))
        pick = rows + m * better
        u = y[1].take(pick, axis=1)
        g = yn[1].take(pick, axis=1)
        q = x[1].take(pick, axis=1)
        ub = ub2.take(pick)
        lb = lb2.take(pick)
        count += ~done
        done |= ub - np.maximum(lb, 0.0) <= tol
        if i == n_iter - 1 or done.all():
            break
        np.logical_not(done, out=live, casting="unsafe")
        jac = _jacobian(jf2.take(pick, axis=2), v[0], v[1])
    return g[:3], q, ub, lb, done, count


def _finish(ra, ca, g, q, ub, lb, cnt, conv, tol, pairs) -> RawPairs:
    """World results from the A-local answers g (on A), q (on B), (3, k)."""
    k = ub.shape[0]
    vec = np.empty((3, 3, k))                      # [vector, coord, pair]: g, q, normal
    vec[0] = g
    vec[1] = q
    np.subtract(g, q, out=vec[2])
    vec[2] /= np.maximum(ub, _TINY)
    world = np.einsum("ijn,vjn->vin", ra, vec)
    world[:2] += ca
    gap = ub - lb
    np.maximum(gap, 0.0, out=gap)
    inter = ub <= tol
    if cnt is None:
        cnt = np.ones(k, dtype=np.int64)
    if conv is None:
        conv = np.ones(k, dtype=bool)
    if not inter.any():
        return RawPairs(ub, world, vec[0], cnt, conv, inter, gap)
    dist = np.where(inter, 0.0, ub)
    idx = np.flatnonzero(inter)
    sub = _take_pairs(pairs, idx)
    b5, ct = sub[0][1], sub[1]
    w_b, w_a, wc_b, wc_a, h_b, h_a, nh_b, nh_a, rr_b, rr_a = _views(sub)[2:12]
    wch = ct[36:42].reshape(2, 3, -1)
    cst_a = Consts(w_a, wc_a, h_a, nh_a, np.sqrt(rr_a[0]), rr_a[0], wch[1])
    cst_b = Consts(w_b, wc_b, h_b, nh_b, np.sqrt(rr_b[0]), rr_b[0], wch[0])
    # rst[:, j] = B's axis j in A-local coordinates: rst[i, j] = R^T[i, j]
    n_loc = _penetration_normal(np.ascontiguousarray(b5[:, :3]), np.ascontiguousarray(b5[:, 3]),
                                cst_a, cst_b)
    world[2][:, idx] = np.einsum("ijm,jm->im", ra[:, :, idx], n_loc)
    gap[idx] = np.minimum(ub[idx], gap[idx])
    return RawPairs(dist, world, vec[0], cnt, conv, inter, gap)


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
