"""The row kernel of a cart: every arm's rows in one call (:func:`cart_rows_step`), and with
the path check after it (:func:`cart_rows_sweep_step`).

:func:`cart_rows_step` is :func:`~.rows.distance_rows_step` of K arms at once (a cart),
each with its own engine, in one call: every arm's frames and primitives once, each engine's candidates, and the
collision rows of all arms in one stacked block with both arms' columns.

Per arm k (arrays padded to the largest arm): DH tables ``theta`` ... ``revolute``
(K, n_max), ``base`` (K, 4, 4), configuration ``q`` (K, n_max) of ``n_joints[k]``
joints, its primitives ``arm_link``, ``arm_local`` (K, m_max, ...) of ``n_prims[k]``.
``F`` (K, n_max + 1, 4, 4) receives the frames. The pool holds each engine's own pool
from ``pool_start[k]`` (its arm's primitives first, as for one engine); the other arms'
primitives in it are copied from their own engines' rows (``copy_src`` -> ``copy_dst``,
``copy_len`` rows each), so every arm is placed once. Bodies and groups as for one
engine, numbered over the cart (engine k's groups: ``grp_range[k] .. grp_range[k + 1]``).

Candidates ``cand_start[k] .. cand_start[k + 1]`` are engine k's, with pool rows and
families numbered over the cart; ``cand_other_arm`` is the other arm (-1 none). Row i of
``fout`` / ``iout`` (P, ...) is engine k's row i - cand_start[k] (``iout``'s candidate
index is the engine's own), the other arm's block from column ``COL_JAC + n_k``.
Collision rows go, engine after engine, to ``C`` (rows, n_max): -J of the row's arm
(``row_arm``, its first n_k columns), ``C_other`` (rows, n_max): the other arm's block
(arm ``row_other``, -1 none), ``row_key``: its candidate (the same pair from step to
step), and ``bu``, ``bl``, ``sense`` (rows,) (a source of rows of
several arms: ``control.stacked``). Per arm: ``measured`` pairs, ``rows`` written, the
check's ``worst`` and ``short`` (see :func:`~.rows.distance_rows_step`).
"""

from __future__ import annotations

import numpy as np

from ..._numba import njit
from ...collision.kernels import pair_distance_at
from .bounds import (COL_DIST, COL_GAP, COL_JAC, COL_NORMAL, COL_POINT_A, COL_POINT_B, ICOL_CAND,
                     ICOL_CONV, ICOL_INTER, ICOL_ITER, ICOL_LABELS, aabb_gap2, body_bounds,
                     check_margin, collision_bound, prune_group)
from .kinematics import add_normal_row, dh_frames, place_primitives
from .sweep import cart_sweep_margin

@njit
def place_cart(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints, arm_link,
               arm_local, n_prims, pool_start, kind, half, rot, pos, lo, hi, copy_dst,
               copy_src, copy_len, F):
    """Every arm's frames (into F) and primitives (into its engine's pool rows) once, then
    the copies of them that other engines' pools hold (``copy_src`` -> ``copy_dst``,
    ``copy_len`` rows each): see :func:`cart_rows_step`."""
    for k in range(n_joints.shape[0]):
        nk = n_joints[k]
        p0 = pool_start[k]
        dh_frames(theta[k, :nk], d[k, :nk], cos_alpha[k, :nk], sin_alpha[k, :nk], a[k, :nk],
                  revolute[k, :nk], base[k], q[k, :nk], F[k])
        place_primitives(F[k], arm_link[k, :n_prims[k]], arm_local[k], kind[p0:], half[p0:],
                         rot, pos, lo, hi, p0)
    for s in range(copy_dst.shape[0]):
        for i in range(copy_len[s]):
            dst = copy_dst[s] + i
            src = copy_src[s] + i
            for r in range(3):
                pos[dst, r] = pos[src, r]
                lo[dst, r] = lo[src, r]
                hi[dst, r] = hi[src, r]
                for c in range(3):
                    rot[dst, r, c] = rot[src, r, c]


@njit
def cart_rows_step(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints, arm_link,
                   arm_local, n_prims, pool_start, kind, half, rot, pos, lo, hi, copy_dst,
                   copy_src, copy_len, body, body_lo, body_hi, grp_range, grp_start, grp_a,
                   grp_b, grp_mu2, cand_start, cand_a, cand_b, cand_mu2, cand_fam,
                   cand_self_link, cand_other_arm, cand_other_link, cand_labels, warm_last,
                   warm_next, warm_ran, tol, max_iter, F, fout, iout, fam_count, fam_min,
                   fam_rows, fam_gain, fam_dsafe, fam_vrec, C, C_other, row_arm, row_other,
                   row_key, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, measured, rows,
                   worst, short):
    """:func:`~.rows.distance_rows_step` of K arms at once (a cart), each with its own
    engine: the arguments and outputs are described in this module's docstring."""
    K = n_joints.shape[0]
    place_cart(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints, arm_link,
               arm_local, n_prims, pool_start, kind, half, rot, pos, lo, hi, copy_dst,
               copy_src, copy_len, F)
    body_bounds(lo, hi, body, 0, body.shape[0], body_lo, body_hi, 0, body_lo.shape[0])
    fam_count[:] = 0
    fam_min[:] = np.inf
    nr = 0
    for k in range(K):
        nk = n_joints[k]
        p0 = pool_start[k]
        c0 = cand_start[k]
        Fk = F[k]
        rev = revolute[k, :nk]
        row = c0
        rows_before = nr
        wk = np.inf
        sk = 0
        # the other arm of the group's family, and its views (made when it changes, never
        # per pair: each view costs reference counting)
        o_cur = -1
        Fo = F[0]
        rev_o = revolute[0, :n_joints[0]]
        for g in range(grp_range[k], grp_range[k + 1]):
            if aabb_gap2(body_lo, body_hi, grp_a[g], grp_b[g]) >= grp_mu2[g]:
                prune_group(g, grp_start, warm_ran, d_cand)
                continue
            for c in range(grp_start[g], grp_start[g + 1]):
                pa_ = cand_a[c]
                pb_ = cand_b[c]
                if aabb_gap2(lo, hi, pa_, pb_) >= cand_mu2[c]:
                    warm_ran[c] = False
                    d_cand[c] = np.inf
                    continue
                # as in distance_rows_step (written out: see there)
                f = cand_fam[c]
                dist, gap, it, conv, inter, pa, pb, nrm, ua = pair_distance_at(
                    kind, half, rot, pos, pa_, pb_, warm_next, c, warm_ran[c], tol, max_iter)
                for r in range(3):
                    step = ua[r] - warm_last[c, r] if warm_ran[c] else 0.0
                    warm_last[c, r] = ua[r]
                    warm_next[c, r] = ua[r] + step
                warm_ran[c] = True
                d_cand[c] = dist
                margin = np.inf
                if cand_dsafe[c] < np.inf:
                    margin = check_margin(dist, gap, cand_dsafe[c], d_ref[c], slack)
                fout[row, COL_DIST] = dist
                fout[row, COL_GAP] = gap
                for r in range(3):
                    fout[row, COL_POINT_A + r] = pa[r]
                    fout[row, COL_POINT_B + r] = pb[r]
                    fout[row, COL_NORMAL + r] = nrm[r]
                for j in range(fout.shape[1] - COL_JAC):
                    fout[row, COL_JAC + j] = 0.0
                add_normal_row(Fk, rev, arm_link[k, pa_ - p0], pa, nrm, 1.0, fout, row, COL_JAC)
                if cand_self_link[c] >= 0:
                    add_normal_row(Fk, rev, cand_self_link[c], pb, nrm, -1.0, fout, row, COL_JAC)
                iout[row, ICOL_CAND] = c - c0
                iout[row, ICOL_ITER] = it
                iout[row, ICOL_CONV] = 1 if conv else 0
                iout[row, ICOL_INTER] = 1 if inter else 0
                for r in range(4):
                    iout[row, ICOL_LABELS + r] = cand_labels[r, c]
                fam_count[f] += 1
                if dist < fam_min[f]:
                    fam_min[f] = dist
                if margin < wk:
                    wk = margin
                if margin < 0.0:
                    sk += 1
                o = cand_other_arm[c]
                if o >= 0:       # the other arm's block
                    if o != o_cur:
                        o_cur = o
                        Fo = F[o]
                        rev_o = revolute[o, :n_joints[o]]
                    add_normal_row(Fo, rev_o, cand_other_link[c], pb, nrm, -1.0, fout, row,
                                   COL_JAC + nk)
                if fam_rows[f]:
                    for j in range(nk):
                        C[nr, j] = -fout[row, COL_JAC + j]
                    row_arm[nr] = k
                    row_other[nr] = o
                    row_key[nr] = c
                    if o >= 0:
                        for j in range(n_joints[o]):
                            C_other[nr, j] = -fout[row, COL_JAC + nk + j]
                    bu[nr] = collision_bound(fam_gain[f], fam_dsafe[f], dist, fam_vrec[f, 0],
                                             fam_vrec[f, 1])
                    bl[nr] = -1e30
                    sense[nr] = 0
                    nr += 1
                row += 1
        measured[k] = row - c0
        rows[k] = nr - rows_before
        worst[k] = wk
        short[k] = sk


@njit
def cart_rows_sweep_step(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints,
                         arm_link, arm_local, n_prims, pool_start, kind, half, rot, pos, lo,
                         hi, copy_dst, copy_src, copy_len, body, body_lo, body_hi, grp_range,
                         grp_start, grp_a, grp_b, grp_mu2, cand_start, cand_a, cand_b,
                         cand_mu2, cand_fam, cand_self_link, cand_other_arm, cand_other_link,
                         cand_labels, warm_last, warm_next, warm_ran, tol, max_iter, F, fout,
                         iout, fam_count, fam_min, fam_rows, fam_gain, fam_dsafe, fam_vrec, C,
                         C_other, row_arm, row_other, row_key, bu, bl, sense, d_cand, d_ref,
                         cand_dsafe, slack, measured, rows, worst, short, sweep_dq,
                         arm_radius, pool_v, pool_w, pool_acc, pool_reach, pool_radius,
                         pool_scale, cand_other_prim, path_slack, row_of, sweep_worst,
                         sweep_short):
    """:func:`cart_rows_step` (the guarantee's check of a cart's step at its end), then
    :func:`cart_sweep_margin` of the arms' paths q[k] + t sweep_dq[k] from the pairs just
    measured (the step walked back from its end), in one call."""
    cart_rows_step(theta, d, cos_alpha, sin_alpha, a, revolute, base, q, n_joints, arm_link,
                   arm_local, n_prims, pool_start, kind, half, rot, pos, lo, hi, copy_dst,
                   copy_src, copy_len, body, body_lo, body_hi, grp_range, grp_start, grp_a,
                   grp_b, grp_mu2, cand_start, cand_a, cand_b, cand_mu2, cand_fam,
                   cand_self_link, cand_other_arm, cand_other_link, cand_labels, warm_last,
                   warm_next, warm_ran, tol, max_iter, F, fout, iout, fam_count, fam_min,
                   fam_rows, fam_gain, fam_dsafe, fam_vrec, C, C_other, row_arm, row_other,
                   row_key, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, measured, rows,
                   worst, short)
    cart_sweep_margin(q, sweep_dq, n_joints, d, a, revolute, F, arm_link, arm_local, n_prims,
                      arm_radius, pool_start, kind, half, rot, pos, pool_v, pool_w, pool_acc,
                      pool_reach, pool_radius, pool_scale, cand_start, cand_a, cand_b,
                      cand_self_link, cand_other_arm, cand_other_prim, cand_mu2, cand_dsafe,
                      d_ref, slack, path_slack, d_cand, fout, iout, measured, grp_range,
                      grp_start, grp_a, grp_b, grp_mu2, body_lo, body_hi, True, row_of,
                      sweep_worst, sweep_short)
