"""The row kernel of a cart: every arm's rows in one call (:func:`cart_rows_step`), and,
in the same call when asked, the path check of the step that ends there
(``sweep.cart_sweep_margin`` on the packed tables' views: one entry into compiled code per
check instead of two, and the check reads what the rows just wrote while it is in cache).

:func:`cart_rows_step` is :func:`~.rows.distance_rows_step` of K arms at once (a cart),
each with its own engine, in one call: every arm's frames and primitives once, each
engine's candidates, and the collision rows of all arms in one stacked block with both
arms' columns.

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
from .bounds import COL_JAC, body_bounds
from .kinematics import dh_frames, place_primitives
from .pairs import pair_rows
from .sweep import cart_sweep_margin
from .tables import CART, slot, v1, v2, v3, v4

#: slot numbers of a cart's packed tables (``tables.CART``)
C_THETA = slot(CART, 'theta')
C_D = slot(CART, 'd')
C_COS_ALPHA = slot(CART, 'cos_alpha')
C_SIN_ALPHA = slot(CART, 'sin_alpha')
C_A = slot(CART, 'a')
C_BASE = slot(CART, 'base')
C_LOCAL = slot(CART, 'local')
C_Q = slot(CART, 'q')
C_HALF = slot(CART, 'half')
C_ROT = slot(CART, 'rot')
C_POS = slot(CART, 'pos')
C_LO = slot(CART, 'lo')
C_HI = slot(CART, 'hi')
C_BODY_LO = slot(CART, 'body_lo')
C_BODY_HI = slot(CART, 'body_hi')
C_GRP_MU2 = slot(CART, 'grp_mu2')
C_MU2 = slot(CART, 'mu2')
C_WARM_LAST = slot(CART, 'warm_last')
C_WARM_NEXT = slot(CART, 'warm_next')
C_FAM_GAIN = slot(CART, 'fam_gain')
C_FAM_DSAFE = slot(CART, 'fam_dsafe')
C_FAM_VREC = slot(CART, 'fam_vrec')
C_MINS = slot(CART, 'mins')
C_WORST = slot(CART, 'worst')
C_RADIUS = slot(CART, 'radius')
C_POOL_V = slot(CART, 'pool_v')
C_POOL_W = slot(CART, 'pool_w')
C_POOL_ACC = slot(CART, 'pool_acc')
C_POOL_REACH = slot(CART, 'pool_reach')
C_POOL_RADIUS = slot(CART, 'pool_radius')
C_SWEEP_WORST = slot(CART, 'sweep_worst')
C_N = slot(CART, 'n')
C_LINK = slot(CART, 'link')
C_M = slot(CART, 'm')
C_POOL_START = slot(CART, 'pool_start')
C_COPY_DST = slot(CART, 'copy_dst')
C_COPY_SRC = slot(CART, 'copy_src')
C_COPY_LEN = slot(CART, 'copy_len')
C_GRP_RANGE = slot(CART, 'grp_range')
C_CAND_START = slot(CART, 'cand_start')
C_KIND = slot(CART, 'kind')
C_COUNTS = slot(CART, 'counts')
C_MEASURED = slot(CART, 'measured')
C_ROWS = slot(CART, 'rows')
C_SHORT = slot(CART, 'short')
C_SWEEP_SHORT = slot(CART, 'sweep_short')
C_ROW_OF = slot(CART, 'row_of')
C_BODY = slot(CART, 'body')
C_GRP_START = slot(CART, 'grp_start')
C_GRP_A = slot(CART, 'grp_a')
C_GRP_B = slot(CART, 'grp_b')
C_CAND_A = slot(CART, 'cand_a')
C_CAND_B = slot(CART, 'cand_b')
C_FAM = slot(CART, 'fam')
C_SELF_LINK = slot(CART, 'self_link')
C_OTHER_ARM = slot(CART, 'other_arm')
C_OTHER_LINK = slot(CART, 'other_link')
C_LABELS = slot(CART, 'labels')
C_OTHER_PRIM = slot(CART, 'other_prim')
C_REV = slot(CART, 'rev')
C_WARM_RAN = slot(CART, 'warm_ran')
C_FAM_ROWS = slot(CART, 'fam_rows')

@njit(inline="always")
def place_cart(tf, i8, i4, tb, lay, F):
    """Every arm's frames (into F) and primitives (into its engine's pool rows) once, then
    the copies of them that other engines' pools hold (``copy_src`` -> ``copy_dst``,
    ``copy_len`` rows each): see :func:`cart_rows_step`, which inlines it (its one caller:
    a library of its own was one more for LLVM to optimise)."""
    theta, d, a = v2(tf, lay, C_THETA), v2(tf, lay, C_D), v2(tf, lay, C_A)
    cos_alpha, sin_alpha = v2(tf, lay, C_COS_ALPHA), v2(tf, lay, C_SIN_ALPHA)
    revolute, base, q = v2(tb, lay, C_REV), v3(tf, lay, C_BASE), v2(tf, lay, C_Q)
    n_joints, arm_link, n_prims = v1(i8, lay, C_N), v2(i8, lay, C_LINK), v1(i8, lay, C_M)
    arm_local, pool_start = v4(tf, lay, C_LOCAL), v1(i8, lay, C_POOL_START)
    kind, half, rot = v1(i8, lay, C_KIND), v2(tf, lay, C_HALF), v3(tf, lay, C_ROT)
    pos, lo, hi = v2(tf, lay, C_POS), v2(tf, lay, C_LO), v2(tf, lay, C_HI)
    copy_dst, copy_src = v1(i8, lay, C_COPY_DST), v1(i8, lay, C_COPY_SRC)
    copy_len = v1(i8, lay, C_COPY_LEN)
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


@njit(inline="always")
def set_configurations(tf, lay, q_all, q_index, x, dt, dqs):
    """The arms' configurations into the packed ``q`` (K, n_max): ``q_all`` (N,), one arm
    after the other, entry i at flat position ``q_index[i]``; with a step x (N,) over dt
    that ended there (empty: none), ``dqs`` (K, n_max) at the same places -dt x, the path
    back (the padding is left alone; the same numbers as ``-dt * x``)."""
    q = v2(tf, lay, C_Q)
    n_max = q.shape[1]
    step = x.shape[0] > 0
    back = -dt
    for i in range(q_all.shape[0]):
        f = q_index[i]
        k = f // n_max
        j = f - k * n_max
        q[k, j] = q_all[i]
        if step:
            dqs[k, j] = back * x[i]


@njit
def cart_rows_step(tf, i8, i4, tb, lay, q_all, q_index, x, dt, F, fout, iout, C, C_other,
                   row_arm, row_other, row_key, bu, bl, sense, d_cand, d_ref, cand_dsafe,
                   slack, tol, max_iter, dqs, path_slack, share):
    """:func:`~.rows.distance_rows_step` of K arms at once (the module's docstring; tables
    packed) at the configurations :func:`set_configurations` writes (``q_all``; with the
    step ``x`` over ``dt`` that ends there, its path back into ``dqs``), then, if ``dqs``
    has rows, the path check :func:`sweep_packed` from there."""
    set_configurations(tf, lay, q_all, q_index, x, dt, dqs)
    n_joints, pool_start = v1(i8, lay, C_N), v1(i8, lay, C_POOL_START)
    cand_start, grp_range = v1(i8, lay, C_CAND_START), v1(i8, lay, C_GRP_RANGE)
    revolute, arm_link = v2(tb, lay, C_REV), v2(i8, lay, C_LINK)
    kind, half, rot = v1(i8, lay, C_KIND), v2(tf, lay, C_HALF), v3(tf, lay, C_ROT)
    pos, lo, hi = v2(tf, lay, C_POS), v2(tf, lay, C_LO), v2(tf, lay, C_HI)
    body, body_lo, body_hi = v1(i8, lay, C_BODY), v2(tf, lay, C_BODY_LO), v2(tf, lay, C_BODY_HI)
    grp_a, grp_b, grp_mu2 = v1(i8, lay, C_GRP_A), v1(i8, lay, C_GRP_B), v1(tf, lay, C_GRP_MU2)
    grp_start, cand_mu2 = v1(i8, lay, C_GRP_START), v1(tf, lay, C_MU2)
    cand_a, cand_b, cand_fam = v1(i8, lay, C_CAND_A), v1(i8, lay, C_CAND_B), v1(i8, lay, C_FAM)
    cand_self_link, cand_other_arm = v1(i8, lay, C_SELF_LINK), v1(i8, lay, C_OTHER_ARM)
    cand_other_link, cand_labels = v1(i8, lay, C_OTHER_LINK), v2(i8, lay, C_LABELS)
    warm_last, warm_next = v2(tf, lay, C_WARM_LAST), v2(tf, lay, C_WARM_NEXT)
    warm_ran, fam_rows = v1(tb, lay, C_WARM_RAN), v1(tb, lay, C_FAM_ROWS)
    fam_count, fam_min = v1(i8, lay, C_COUNTS), v1(tf, lay, C_MINS)
    fam_gain, fam_dsafe, fam_vrec = (v1(tf, lay, C_FAM_GAIN), v1(tf, lay, C_FAM_DSAFE),
                                     v2(tf, lay, C_FAM_VREC))
    measured, rows, worst, short = (v1(i8, lay, C_MEASURED), v1(i8, lay, C_ROWS),
                                    v1(tf, lay, C_WORST), v1(i8, lay, C_SHORT))
    place_cart(tf, i8, i4, tb, lay, F)
    body_bounds(lo, hi, body, 0, body.shape[0], body_lo, body_hi, 0, body_lo.shape[0])
    fam_count[:] = 0
    fam_min[:] = np.inf
    nr = 0
    for k in range(n_joints.shape[0]):
        nk = n_joints[k]
        c0 = cand_start[k]
        rows_before = nr
        row, nr, worst[k], short[k] = pair_rows(
            grp_range[k], grp_range[k + 1], c0, c0, nr, 0, fout.shape[1] - COL_JAC, F[k],
            revolute[k, :nk], arm_link[k], pool_start[k], F, revolute, n_joints, kind, half,
            rot, pos, lo, hi, body_lo, body_hi, grp_start, grp_a, grp_b, grp_mu2, cand_a,
            cand_b, cand_mu2, cand_fam, cand_self_link, cand_other_arm, cand_other_link,
            cand_labels, warm_last, warm_next, warm_ran, fam_rows, fam_gain, fam_dsafe,
            fam_vrec, fam_count, fam_min, fout, iout, C, True, C_other, row_arm, row_other,
            row_key, k, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, tol, max_iter)
        measured[k] = row - c0
        rows[k] = nr - rows_before
    if dqs.shape[0] > 0:     # (in this entry: a called row kernel is optimised twice)
        sweep_packed(tf, i8, i4, tb, lay, F, fout, iout, d_cand, d_ref, cand_dsafe, slack,
                     path_slack, dqs, share)


@njit(inline="always")
def sweep_packed(tf, i8, i4, tb, lay, F, fout, iout, d_cand, d_ref, cand_dsafe, slack,
                 path_slack, dqs, share):
    """``sweep.cart_sweep_margin`` of the measurement :func:`cart_rows_step` has just
    written (its frames F, outputs ``fout``, ``iout``, ``d_cand``, the bodies' AABBs: fresh),
    on the packed tables' views: every arm k along q[k] + t dqs[k] (``dqs`` (K, n_max)), the
    targets (``d_ref``, ``cand_dsafe``, ``slack``) less ``path_slack``, the moving obstacles
    making ``share`` of their step; per arm into the ``sweep_worst``, ``sweep_short`` slots.
    Inlined into :func:`cart_rows_step` (its one caller): called, its library (the whole
    path check linked in) was optimised by LLVM once more, 0.6 s of a first four-arm step."""
    cart_sweep_margin(
        v2(tf, lay, C_Q), dqs, v1(i8, lay, C_N), v2(tf, lay, C_D), v2(tf, lay, C_A),
        v2(tb, lay, C_REV), F, v2(i8, lay, C_LINK), v4(tf, lay, C_LOCAL), v1(i8, lay, C_M),
        v2(tf, lay, C_RADIUS), v1(i8, lay, C_POOL_START), v1(i8, lay, C_KIND),
        v2(tf, lay, C_HALF), v3(tf, lay, C_ROT), v2(tf, lay, C_POS), v2(tf, lay, C_POOL_V),
        v2(tf, lay, C_POOL_W), v1(tf, lay, C_POOL_ACC), v1(tf, lay, C_POOL_REACH),
        v1(tf, lay, C_POOL_RADIUS), share, v1(i8, lay, C_CAND_START), v1(i8, lay, C_CAND_A),
        v1(i8, lay, C_CAND_B), v1(i8, lay, C_SELF_LINK), v1(i8, lay, C_OTHER_ARM),
        v1(i8, lay, C_OTHER_PRIM), v1(tf, lay, C_MU2), cand_dsafe, d_ref, slack, path_slack,
        d_cand, fout, iout, v1(i8, lay, C_MEASURED), v1(i8, lay, C_GRP_RANGE),
        v1(i8, lay, C_GRP_START), v1(i8, lay, C_GRP_A), v1(i8, lay, C_GRP_B),
        v1(tf, lay, C_GRP_MU2), v2(tf, lay, C_BODY_LO), v2(tf, lay, C_BODY_HI), True,
        v1(i8, lay, C_ROW_OF), v1(tf, lay, C_SWEEP_WORST), v1(i8, lay, C_SWEEP_SHORT))
