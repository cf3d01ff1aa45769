"""The pair loop of one arm's engine (:func:`pair_rows`): broad phase, narrow phase, the
rows' outputs and the collision rows, for the one-arm row kernel (``rows.distance_rows_step``)
and the cart's (``cart.cart_rows_step``, arm after arm) alike.

One compiled callee for both entries: written out in each, the loop (the narrow phase
inlined, the rows, the Jacobians) was compiled twice, once per table layout, and a first
four-arm step paid for the second copy again (several seconds of CPU). Both callers hand it
the same argument types (the same dtypes, C-contiguous views), so the second entry compiles
nothing new here. The arrays are those of ``rows``' module docstring, numbered over the
engine (one arm) or the cart (every arm's engine, pool rows, families and candidates
numbered over the cart).
"""

from __future__ import annotations

import numpy as np

from ..._numba import njit
from ...collision.kernels import pair_distance_at
from .bounds import (COL_DIST, COL_GAP, COL_JAC, COL_NORMAL, COL_POINT_A, COL_POINT_B, ICOL_CAND,
                     ICOL_CONV, ICOL_INTER, ICOL_ITER, ICOL_LABELS, aabb_gap2, check_margin,
                     collision_bound, prune_group)
from .kinematics import add_normal_row

__all__ = ["pair_rows"]


@njit(internal=True)
def pair_rows(g0, g1, c0, row, nr, b0, n_zero, Fk, rev, link, p0, F_all, rev_all, n_all,
              kind, half, rot, pos, lo, hi, body_lo, body_hi, grp_start, grp_a, grp_b,
              grp_mu2, cand_a, cand_b, cand_mu2, cand_fam, cand_self_link, cand_other,
              cand_other_link, cand_labels, warm_last, warm_next, warm_ran, fam_rows, fam_gain,
              fam_dsafe, fam_vrec, fam_count, fam_min, fout, iout, C, stacked, C_other,
              row_arm, row_other, row_key, arm, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack,
              tol, max_iter):
    """Groups ``g0 .. g1`` of one arm (frames ``Fk`` (n + 1, 4, 4), joints ``rev`` (n,), its
    primitive at pool row p on link ``link[p - p0]``): every candidate's distance into
    ``d_cand`` and its warm start, the measured pairs' outputs into ``fout`` / ``iout`` from
    row ``row`` (``iout``'s candidate index c - ``c0``, the first ``n_zero`` Jacobian columns
    cleared; the other arm o's block from column ``COL_JAC + n``: frames ``F_all[o]``,
    joints ``rev_all[o, :n_all[o]]``), and the collision rows of the families with
    ``fam_rows`` into ``C`` from row ``nr`` and ``bu``, ``bl``, ``sense`` from entry
    ``b0 + nr``; with ``stacked`` also ``C_other`` (the other arm's block), ``row_arm``
    (= ``arm``), ``row_other``, ``row_key`` (the candidate). Returns ``(row, nr, worst,
    short)``: the next output row and collision row, and the check of the guarantee
    (``rows``' docstring) over these candidates."""
    n = rev.shape[0]
    worst = np.inf
    short = 0
    # the other arm and its views (made when it changes: a view costs reference counts)
    o_cur = -1
    Fo = F_all[0]
    rev_o = rev_all[0, :n_all[0]]
    for g in range(g0, g1):
        if aabb_gap2(body_lo, body_hi, grp_a[g], grp_b[g]) >= grp_mu2[g]:
            prune_group(g, grp_start, warm_ran, d_cand)
            continue
        for c in range(grp_start[g], grp_start[g + 1]):
            a = cand_a[c]
            b = cand_b[c]
            if aabb_gap2(lo, hi, a, b) >= cand_mu2[c]:
                warm_ran[c] = False
                d_cand[c] = np.inf
                continue
            # the pair's distance, its outputs and its row n^T (J_xa - J_xb) (3.4), written
            # out here: an inlined helper taking these arrays costs reference counting per
            # pair (measured: 20 % of the row kernel)
            f = cand_fam[c]
            dist, gap, it, conv, inter, pa, pb, nrm, ua = pair_distance_at(
                kind, half, rot, pos, a, b, warm_next, c, warm_ran[c], tol, max_iter)
            for r in range(3):
                step = ua[r] - warm_last[c, r] if warm_ran[c] else 0.0
                warm_last[c, r] = ua[r]
                warm_next[c, r] = ua[r] + step
            warm_ran[c] = True
            d_cand[c] = dist
            if cand_dsafe[c] < np.inf:
                margin = check_margin(dist, gap, cand_dsafe[c], d_ref[c], slack)
                if margin < worst:
                    worst = margin
                if margin < 0.0:
                    short += 1
            fout[row, COL_DIST] = dist
            fout[row, COL_GAP] = gap
            for r in range(3):
                fout[row, COL_POINT_A + r] = pa[r]
                fout[row, COL_POINT_B + r] = pb[r]
                fout[row, COL_NORMAL + r] = nrm[r]
            for j in range(n_zero):
                fout[row, COL_JAC + j] = 0.0
            add_normal_row(Fk, rev, link[a - p0], pa, nrm, 1.0, fout, row, COL_JAC)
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
            o = cand_other[c]
            if o >= 0:       # the other arm's block
                if o != o_cur:
                    o_cur = o
                    Fo = F_all[o]
                    rev_o = rev_all[o, :n_all[o]]
                add_normal_row(Fo, rev_o, cand_other_link[c], pb, nrm, -1.0, fout, row,
                               COL_JAC + n)
            if fam_rows[f]:
                for j in range(n):
                    C[nr, j] = -fout[row, COL_JAC + j]
                if stacked:
                    row_arm[nr] = arm
                    row_other[nr] = o
                    row_key[nr] = c
                    if o >= 0:
                        for j in range(n_all[o]):
                            C_other[nr, j] = -fout[row, COL_JAC + n + j]
                bu[b0 + nr] = collision_bound(fam_gain[f], fam_dsafe[f], dist, fam_vrec[f, 0],
                                              fam_vrec[f, 1])
                bl[b0 + nr] = -1e30
                sense[b0 + nr] = 0
                nr += 1
            row += 1
    return row, nr, worst, short
