"""The path check: a certified lower bound of every checked pair's distance along a straight
joint path (:func:`cart_sweep_margin`), for a cart of K arms and for one arm (a cart of one:
``rows.engine_sweep`` calls it with an engine's tables, so that both checks are one code
and one compilation).

:func:`cart_sweep_margin`: the check below of K arms moving together (a cart, as
``cart.cart_rows_step`` measured them): arm k along q[k] + t dq[k] (padded (K, n_max)
tables, frames F (K, n_max + 1, 4, 4)), every engine's candidates against the pairs just
measured (engine k's rows ``cand_start[k] ..`` of ``fout`` / ``iout``, ``measured[k]`` of
them). A pair with another arm (``cand_other_arm``) has that arm's primitive
``cand_other_prim`` move along that arm's own path. With ``fresh`` (the measurement is the
cart's last: its bodies' AABBs ``body_lo``, ``body_hi`` are still there) a group of
candidates pruned whole (``grp_*``, as ``cart_rows_step`` has them) is certified in one
test. Per arm: ``worst`` margin and ``short`` pairs not certified.

The check of one arm (K = 1: ``rows.engine_sweep``), a certified lower bound of every
checked pair's distance along a straight joint path, minus its target: returns ``(worst,
short)``, the smallest margin of the pairs it had to bound closely (inf: every pair
cleared at once) and how many pairs may come below their target somewhere on the path
(conservative advancement, docs/method.md).

The path starts at q (n,), where the arm's frames are F (n + 1, 4, 4) and the pairs were
measured (``d_cand`` (P,) per candidate, inf where pruned; the k rows of ``fout`` / ``iout``
as :func:`~.rows.distance_rows_step` wrote them: candidate, unit normal from the other
side to the arm, certified gap), and moves the joints
by ``dq`` (n,) (q + t dq, t in [0, 1]). The other side of a pair that is not the arm's
own is pool row ``cand_b``: it moves by ``pool_scale`` times ``pool_v`` (N, 3) and turns
by ``pool_scale`` times ``pool_w`` (N, 3) (rad) over the path, its points accelerating
by at most ``pool_scale^2 pool_acc`` (N,) and moving at most ``|pool_scale| pool_reach``
(N,) (all zero for a still obstacle; the scale: the path's share of the obstacle's
step, negative when the path runs back in time); ``pool_radius`` (N,): a ball about
each pool row's centre that holds it. A pair with a finite
``cand_dsafe`` (P,) must keep its step's target :func:`~.bounds.check_target` (``d_ref`` (P,): its
distance where the step starts; a pair already closer than that keeps at least its own
bound here, and one more than RECOVERY_BAND closer, recovering from an overlap, is held
to "no worse" at the step's ends only) less ``path_slack``; the others are not checked.

For a point a of an arm primitive on link L the path's velocity is
a' = sum_j dq_j z_j x (a - o_j) (revolute; z_j for prismatic) and, with
W_j = sum_{revolute k < j} |dq_k| and rho_j >= |a - o_j| along the path,
|a''| <= A = sum_{revolute j} |dq_j| (2 W_j rho_j + V_j) + sum_{prismatic j} |dq_j| W_j,
V_j = sum_{k >= j} |dq_k| (rho_k or 1) (so |a'| <= V_0). A measured pair with normal n
then keeps, for every t, d(t) >= sep_n(t) >= min(sep_n^lin(0), sep_n^lin(1)) - (A_a +
A_b) / 2: sep_n is the support-function gap of both primitives along n, which bounds
the signed distance from below for any unit n, and sep_n^lin, the gap of the primitives
moved to first order (concave in t: a minimum of affine functions), lies above its chord.
A pruned pair's AABBs were at least mu apart, and the balls that hold its primitives as
far as they are: d(t) >= max(mu, ball gap) - V_a - V_b.

For one arm, another arm's primitives are pool rows, held still.
"""

from __future__ import annotations

import numpy as np

from ..._numba import njit
from .bounds import COL_GAP, COL_NORMAL, ICOL_CAND, RECOVERY_BAND
from .motion import apart_bound, chain_motion, enough_bound, max_of, pair_bound, path_target


@njit(internal=True)
def arm_motions(q, dq, n_joints, dh_d, dh_a, revolute, F, arm_link, arm_local, n_prims,
                arm_radius, pool_start, kind, half, pool_reach, pool_scale):
    """:func:`~.motion.chain_motion` of every arm k of a cart (padded tables, as
    :func:`cart_sweep_margin` takes them): (c_arm, r_arm, v_arm, w_arm, acc, reach, rad),
    each with a leading arm axis, and ``far``: how far any point of either side of any pair
    can move along the paths (entries past an arm's joints and primitives are never read)."""
    K = n_joints.shape[0]
    m_max = arm_link.shape[1]
    n_max = q.shape[1]
    # (np.empty of a length, reshaped: one allocation signature for all of them, each shape
    # of its own would be one more compilation at first use)
    c_arm = np.empty(K * m_max * 3).reshape((K, m_max, 3))
    r_arm = np.empty(K * m_max * 9).reshape((K, m_max, 3, 3))
    v_arm = np.empty(K * m_max * (n_max + 1) * 3).reshape((K, m_max, n_max + 1, 3))
    w_arm = np.empty(K * m_max * (n_max + 1) * 3).reshape((K, m_max, n_max + 1, 3))
    acc = np.empty(K * m_max * (n_max + 1)).reshape((K, m_max, n_max + 1))
    reach = np.empty(K * m_max * (n_max + 1)).reshape((K, m_max, n_max + 1))
    rad = np.empty(K * m_max).reshape((K, m_max))
    far = 0.0
    for k in range(K):
        nk = n_joints[k]
        mk = n_prims[k]
        p0 = pool_start[k]
        chain_motion(q[k, :nk], dq[k, :nk], dh_d[k, :nk], dh_a[k, :nk], revolute[k, :nk], F[k],
                     arm_link[k, :mk], arm_local[k, :mk], arm_radius[k, :mk],
                     kind[p0:p0 + mk], half[p0:p0 + mk], c_arm[k], r_arm[k], v_arm[k],
                     w_arm[k], acc[k], reach[k], rad[k])
        for p in range(mk):
            far = max(far, reach[k, p, 0])
    far = 2.0 * far + abs(pool_scale) * max_of(pool_reach)
    return c_arm, r_arm, v_arm, w_arm, acc, reach, rad, far


@njit
def cart_sweep_margin(q, dq, n_joints, dh_d, dh_a, revolute, F, arm_link, arm_local, n_prims,
                      arm_radius, pool_start, kind, half, rot, pos, pool_v, pool_w, pool_acc,
                      pool_reach, pool_radius, pool_scale, cand_start, cand_a, cand_b,
                      cand_self_link, cand_other_arm, cand_other_prim, cand_mu2, cand_dsafe,
                      d_ref, slack, path_slack, d_cand, fout, iout, measured, grp_range,
                      grp_start, grp_a, grp_b, grp_mu2, body_lo, body_hi, fresh, row_of,
                      worst, short):
    """The path check of K arms moving together (this module's docstring)."""
    c_arm, r_arm, v_arm, w_arm, acc, reach, rad, far = arm_motions(
        q, dq, n_joints, dh_d, dh_a, revolute, F, arm_link, arm_local, n_prims, arm_radius,
        pool_start, kind, half, pool_reach, pool_scale)
    for k in range(n_joints.shape[0]):
        nk = n_joints[k]
        c0 = cand_start[k]
        p0 = pool_start[k]
        for i in range(c0, c0 + measured[k]):      # (read only for measured candidates)
            row_of[c0 + iout[i, ICOL_CAND]] = i
        wk = np.inf
        sk = 0
        # (no array is passed to a helper in this loop: tuples and numbers only)
        for g in range(grp_range[k], grp_range[k + 1]):
            ds = cand_dsafe[grp_start[g]]           # (one family per group)
            if ds == np.inf:
                continue
            # every pair of the group is at least its bodies' AABB gap apart, and no point
            # moves farther than far: a group that far clear needs no more
            if fresh:        # (written out: a helper taking the arrays costs twice the time)
                need = ds - slack - path_slack + far
                if need <= 0.0:
                    continue
                ga, gb = grp_a[g], grp_b[g]
                need2 = need * need
                gap2 = 0.0
                for r in range(3):
                    gr = max(body_lo[ga, r] - body_hi[gb, r], body_lo[gb, r] - body_hi[ga, r],
                             0.0)
                    gap2 += gr * gr
                    if need2 <= gap2:
                        break
                if need2 <= gap2:
                    continue
            for c in range(grp_start[g], grp_start[g + 1]):
                if cand_dsafe[c] == np.inf or d_ref[c] < cand_dsafe[c] - slack - RECOVERY_BAND:
                    continue      # not checked; or recovering from deep, held at the ends only
                if d_cand[c] == np.inf:
                    need = path_target(cand_dsafe[c], d_ref[c], slack, path_slack, np.inf) + far
                    if need <= 0.0 or need * need <= cand_mu2[c]:
                        continue
                a = cand_a[c] - p0                  # arm k's primitive
                b = cand_b[c]                       # pool row of the other side
                o = cand_other_arm[c]
                # the other side: arm k's own primitive, another arm's, or a pool row; which
                # motion each side makes (index i of chain_motion's tables; n_k: still): a
                # self pair is seen from its lower link (the joints up to it move both sides
                # alike, and a distance does not change with a rigid motion of both)
                ia, ib = 0, 0
                if cand_self_link[c] >= 0:
                    ob, jb, sc = k, b - p0, 1.0
                    if arm_link[k, a] <= cand_self_link[c]:
                        ia, ib = nk, arm_link[k, a] + 1
                    else:
                        ia, ib = cand_self_link[c] + 1, nk
                elif o >= 0:
                    ob, jb, sc = o, cand_other_prim[c], 1.0
                else:
                    ob, jb, sc = -1, b, pool_scale
                ca = (c_arm[k, a, 0], c_arm[k, a, 1], c_arm[k, a, 2])
                if ob >= 0:
                    cb = (c_arm[ob, jb, 0], c_arm[ob, jb, 1], c_arm[ob, jb, 2])
                    rb, hb_, ab = rad[ob, jb], reach[ob, jb, ib], acc[ob, jb, ib]
                else:
                    cb = (pos[b, 0], pos[b, 1], pos[b, 2])
                    rb, hb_, ab = pool_radius[b], abs(sc) * pool_reach[b], sc * sc * pool_acc[b]
                now = np.inf
                moves = reach[k, a, ia] + hb_
                if d_cand[c] == np.inf:
                    need = path_target(cand_dsafe[c], d_ref[c], slack, path_slack, now) + moves
                    if need <= 0.0 or need * need <= cand_mu2[c]:
                        continue                  # mu apart, and neither side moves that far
                    lb = apart_bound(cand_mu2[c], ca, rad[k, a], cb, rb) - moves
                else:
                    i = row_of[c]
                    # no point moves farther than the two sides' reach: a pair that far clear
                    # of its target needs no more (a gap of inf: an overlap's estimate)
                    if d_cand[c] - fout[i, COL_GAP] - moves >= enough_bound(
                            cand_dsafe[c], d_ref[c], slack, path_slack):
                        continue
                    nrm = (fout[i, COL_NORMAL], fout[i, COL_NORMAL + 1], fout[i, COL_NORMAL + 2])
                    Ra = (r_arm[k, a, 0, 0], r_arm[k, a, 0, 1], r_arm[k, a, 0, 2],
                          r_arm[k, a, 1, 0], r_arm[k, a, 1, 1], r_arm[k, a, 1, 2],
                          r_arm[k, a, 2, 0], r_arm[k, a, 2, 1], r_arm[k, a, 2, 2])
                    va = (v_arm[k, a, ia, 0], v_arm[k, a, ia, 1], v_arm[k, a, ia, 2])
                    wa = (w_arm[k, a, ia, 0], w_arm[k, a, ia, 1], w_arm[k, a, ia, 2])
                    pa = a + p0
                    ha = (half[pa, 0], half[pa, 1], half[pa, 2])
                    hb = (half[b, 0], half[b, 1], half[b, 2])
                    if ob >= 0:
                        Rb = (r_arm[ob, jb, 0, 0], r_arm[ob, jb, 0, 1], r_arm[ob, jb, 0, 2],
                              r_arm[ob, jb, 1, 0], r_arm[ob, jb, 1, 1], r_arm[ob, jb, 1, 2],
                              r_arm[ob, jb, 2, 0], r_arm[ob, jb, 2, 1], r_arm[ob, jb, 2, 2])
                        vb = (v_arm[ob, jb, ib, 0], v_arm[ob, jb, ib, 1], v_arm[ob, jb, ib, 2])
                        wb = (w_arm[ob, jb, ib, 0], w_arm[ob, jb, ib, 1], w_arm[ob, jb, ib, 2])
                    else:
                        Rb = (rot[b, 0, 0], rot[b, 0, 1], rot[b, 0, 2], rot[b, 1, 0],
                              rot[b, 1, 1], rot[b, 1, 2], rot[b, 2, 0], rot[b, 2, 1],
                              rot[b, 2, 2])
                        vb = (sc * pool_v[b, 0], sc * pool_v[b, 1], sc * pool_v[b, 2])
                        wb = (sc * pool_w[b, 0], sc * pool_w[b, 1], sc * pool_w[b, 2])
                    now, lb = pair_bound(nrm, ca, Ra, va, wa, kind[pa], ha, cb, Rb, vb, wb,
                                         kind[b], hb, acc[k, a, ia] + ab,
                                         enough_bound(cand_dsafe[c], d_ref[c], slack, path_slack))
                margin = lb - path_target(cand_dsafe[c], d_ref[c], slack, path_slack, now)
                if margin < wk:
                    wk = margin
                if margin < 0.0:
                    sk += 1
        worst[k] = wk
        short[k] = sk
