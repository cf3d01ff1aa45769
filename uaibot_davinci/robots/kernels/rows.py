"""The row kernel of one arm: broad phase, narrow phase and distance rows of one step
(:func:`distance_rows_step`), the same after the arm's kinematics (:func:`frames_rows_step`),
and the path check from its tables (:func:`engine_sweep`).

:func:`distance_rows_step`: broad phase, narrow phase and distance rows of one step; it
returns ``(k, rows, worst, short)``: the pairs measured, the constraint rows written, and
the check below. (The arrays named here are the slots of the engine's packed tables.) The
pair loop itself is ``pairs.pair_rows``, which the cart's kernel calls too.

Candidates c (P of them, stored family by family) pair the arm's primitive
``cand_a[c]`` with the pool primitive ``cand_b[c]`` (pool: ``kind``, ``half``, ``rot``,
``pos``, AABBs ``lo``/``hi``; the arm's own primitives first, placed here from F:
primitive p rides on link ``arm_link[p]`` at pose ``arm_local[p]``). They come in groups
g (candidates ``grp_start[g] .. grp_start[g + 1]``, one family) of one pair of bodies
``grp_a[g]``, ``grp_b[g]`` (pool row p belongs to body ``body[p]``: a link, or a static
primitive; ``body_lo``, ``body_hi`` receive the bodies' AABBs): a group whose bodies'
AABBs are ``grp_mu2`` = mu^2 apart is pruned whole, exactly as its pairs would be. For
every candidate whose AABBs are closer than its family's mu (``cand_mu2`` = mu^2):

1. alternating projections, warm-started from the pair's witness point of the last step
   predicted with its last change (``warm_*``, kept in the arm primitive's own frame);
2. its row n^T (J_xa - J_xb), n the unit vector from the other witness point to the
   arm's (3.4): J_xb is the arm's own for a self pair (``cand_self_link`` >= 0), zero for
   a static obstacle; for another arm (``cand_other`` >= 0) -n^T J_xb goes to that arm's
   block.

Row i is written to ``fout[i]`` = [dist, gap, point_a (3), point_b (3), normal (3),
jac (n), jac_other (n_other)] and ``iout[i]`` = [candidate, iterations, converged,
intersecting, its four labels ``cand_labels[:, c]``] (columns ``COL_*``,
``ICOL_*``); ``fam_count`` and ``fam_min`` receive rows and closest distance per family.

For a family f with ``fam_rows[f]`` the pair's collision row (3.8)-(3.9) is also written
straight into the QP's arrays: ``C[j] = -jac`` and ``bu[n + j]`` = :func:`collision_bound`
of the family's gain, d_safe and recovery speeds ``fam_vrec[f]`` = (v_min,
v_max), ``bl[n + j] = -1e30`` (no lower bound), ``sense[n + j] = 0`` (an inequality),
j = 0, 1, ... (the first n entries of ``bu``, ``bl`` are the simple bounds; the other arms
are held still: a cart's arms moving together are ``cart.cart_rows_step``'s).

``d_cand`` (P,) receives every candidate's distance (inf where pruned). The check of the
guarantee (``control.guarantee``): a candidate with a finite ``cand_dsafe`` has the target
:func:`check_target` (``d_ref``: its distance where the step starts); ``worst`` is the
smallest distance - target, ``short`` how many are below their target.
"""

from __future__ import annotations

import numpy as np

from ..._numba import njit
from .bounds import body_bounds
from .kinematics import dh_frames, place_primitives
from .pairs import pair_rows
from .sweep import cart_sweep_margin
from .tables import ENGINE_CONST, ENGINE_STATE, slot, v1, v2, v3, v4

#: slot numbers of the engine's packed tables (``tables.ENGINE_CONST``, ``ENGINE_STATE``)
EC_MU2 = slot(ENGINE_CONST, 'mu2')
EC_GRP_MU2 = slot(ENGINE_CONST, 'grp_mu2')
EC_BODY_LO = slot(ENGINE_CONST, 'body_lo')
EC_BODY_HI = slot(ENGINE_CONST, 'body_hi')
EC_ARM_LOCAL = slot(ENGINE_CONST, 'arm_local')
EC_F_OTHERS = slot(ENGINE_CONST, 'F_others')
EC_THETA = slot(ENGINE_CONST, 'theta')
EC_D = slot(ENGINE_CONST, 'd')
EC_COS_ALPHA = slot(ENGINE_CONST, 'cos_alpha')
EC_SIN_ALPHA = slot(ENGINE_CONST, 'sin_alpha')
EC_A = slot(ENGINE_CONST, 'a')
EC_BASE = slot(ENGINE_CONST, 'base')
EC_MINS = slot(ENGINE_CONST, 'mins')
EC_ARM_RADIUS = slot(ENGINE_CONST, 'arm_radius')
EC_NO_CHECK = slot(ENGINE_CONST, 'no_check')
EC_CAND_A = slot(ENGINE_CONST, 'cand_a')
EC_CAND_B = slot(ENGINE_CONST, 'cand_b')
EC_FAM = slot(ENGINE_CONST, 'fam')
EC_SELF_LINK = slot(ENGINE_CONST, 'self_link')
EC_OTHER = slot(ENGINE_CONST, 'other')
EC_OTHER_LINK = slot(ENGINE_CONST, 'other_link')
EC_LABELS = slot(ENGINE_CONST, 'labels')
EC_BODY = slot(ENGINE_CONST, 'body')
EC_GRP_START = slot(ENGINE_CONST, 'grp_start')
EC_GRP_A = slot(ENGINE_CONST, 'grp_a')
EC_GRP_B = slot(ENGINE_CONST, 'grp_b')
EC_ARM_LINK = slot(ENGINE_CONST, 'arm_link')
EC_COUNTS = slot(ENGINE_CONST, 'counts')
EC_ROW_OF = slot(ENGINE_CONST, 'row_of')
EC_REVOLUTE = slot(ENGINE_CONST, 'revolute')
EC_REV_OTHERS = slot(ENGINE_CONST, 'rev_others')
EC_ROWS_OFF = slot(ENGINE_CONST, 'rows_off')
ES_KIND = slot(ENGINE_STATE, 'kind')
ES_HALF = slot(ENGINE_STATE, 'half')
ES_ROT = slot(ENGINE_STATE, 'rot')
ES_POS = slot(ENGINE_STATE, 'pos')
ES_LO = slot(ENGINE_STATE, 'lo')
ES_HI = slot(ENGINE_STATE, 'hi')
ES_POOL_V = slot(ENGINE_STATE, 'pool_v')
ES_POOL_W = slot(ENGINE_STATE, 'pool_w')
ES_POOL_ACC = slot(ENGINE_STATE, 'pool_acc')
ES_POOL_REACH = slot(ENGINE_STATE, 'pool_reach')
ES_POOL_RADIUS = slot(ENGINE_STATE, 'pool_radius')
ES_WARM_LAST = slot(ENGINE_STATE, 'warm_last')
ES_WARM_NEXT = slot(ENGINE_STATE, 'warm_next')
ES_WARM_RAN = slot(ENGINE_STATE, 'warm_ran')
ES_FAM_ROWS = slot(ENGINE_STATE, 'fam_rows')
ES_FAM_GAIN = slot(ENGINE_STATE, 'fam_gain')
ES_FAM_DSAFE = slot(ENGINE_STATE, 'fam_dsafe')
ES_FAM_VREC = slot(ENGINE_STATE, 'fam_vrec')


@njit
def frames_rows_step(cf, ci, cb, clay, sf, si, sb, slay, q, F, fout, iout, rows_on, C, bu, bl,
                     sense, d_cand, d_ref, cand_dsafe, slack, tol, max_iter, sweep_dq,
                     pool_scale, path_slack):
    """The engine's one per-step entry: :func:`dh_frames` of q into F (when q has the arm's
    n joints; q of shape (0,): F already holds the frames), then broad phase, narrow phase
    and distance rows there (:func:`distance_rows_step`: the step's start, and the
    guarantee's check at its end: kinematics and distances in one call); returns
    ``(k, rows, worst, short)`` (as there) and then, when ``sweep_dq`` (n,) is given (else
    (0,)), the :func:`engine_sweep` ``(worst, short)`` of the path q + t sweep_dq from the
    pairs just measured (the step's path, walked backwards from its end), else ``(inf, 0)``.

    One entry for all of it, the pair loop called (``pairs.pair_rows``, the cart's too):
    numba compiles, and LLVM optimises, each callee's code again in every library that
    links it, so an entry between this one and the pair loop (``distance_rows_step`` as a
    callee, 1-2 s of a first step's CPU) cost a level of that; ``distance_rows_step`` and
    ``batch.distance_rows_batch`` call this one, compiled once."""
    if q.shape[0] > 0:
        dh_frames(v1(cf, clay, EC_THETA), v1(cf, clay, EC_D), v1(cf, clay, EC_COS_ALPHA),
                  v1(cf, clay, EC_SIN_ALPHA), v1(cf, clay, EC_A), v1(cb, clay, EC_REVOLUTE),
                  v2(cf, clay, EC_BASE), q, F)
    cand_a, cand_b = v1(ci, clay, EC_CAND_A), v1(ci, clay, EC_CAND_B)
    cand_mu2, cand_fam = v1(cf, clay, EC_MU2), v1(ci, clay, EC_FAM)
    cand_self_link, cand_other = v1(ci, clay, EC_SELF_LINK), v1(ci, clay, EC_OTHER)
    cand_other_link, cand_labels = v1(ci, clay, EC_OTHER_LINK), v2(ci, clay, EC_LABELS)
    body, body_lo, body_hi = v1(ci, clay, EC_BODY), v2(cf, clay, EC_BODY_LO), v2(cf, clay,
                                                                               EC_BODY_HI)
    grp_start, grp_a, grp_b = (v1(ci, clay, EC_GRP_START), v1(ci, clay, EC_GRP_A),
                               v1(ci, clay, EC_GRP_B))
    grp_mu2, arm_link, arm_local = (v1(cf, clay, EC_GRP_MU2), v1(ci, clay, EC_ARM_LINK),
                                    v3(cf, clay, EC_ARM_LOCAL))
    revolute, F_others, rev_others = (v1(cb, clay, EC_REVOLUTE), v4(cf, clay, EC_F_OTHERS),
                                      v2(cb, clay, EC_REV_OTHERS))
    fam_count, fam_min = v1(ci, clay, EC_COUNTS), v1(cf, clay, EC_MINS)
    kind, half, rot = v1(si, slay, ES_KIND), v2(sf, slay, ES_HALF), v3(sf, slay, ES_ROT)
    pos, lo, hi = v2(sf, slay, ES_POS), v2(sf, slay, ES_LO), v2(sf, slay, ES_HI)
    warm_last, warm_next = v2(sf, slay, ES_WARM_LAST), v2(sf, slay, ES_WARM_NEXT)
    warm_ran = v1(sb, slay, ES_WARM_RAN)
    fam_rows = v1(sb, slay, ES_FAM_ROWS) if rows_on else v1(cb, clay, EC_ROWS_OFF)
    fam_gain, fam_dsafe = v1(sf, slay, ES_FAM_GAIN), v1(sf, slay, ES_FAM_DSAFE)
    fam_vrec = v2(sf, slay, ES_FAM_VREC)
    n = revolute.shape[0]
    n_other = rev_others.shape[1]
    # the arm's own primitives at F (pool rows 0 .. m; kind and half are the pool's)
    place_primitives(F, arm_link, arm_local, kind, half, rot, pos, lo, hi, 0)
    body_bounds(lo, hi, body, 0, body.shape[0], body_lo, body_hi, 0, body_lo.shape[0])
    for f in range(fam_count.shape[0]):
        fam_count[f] = 0
        fam_min[f] = np.inf
    # every other arm's block is n_other columns wide (its joints padded with False); a
    # single arm writes no stacked rows (C stands in for their unused C_other). (Scratch
    # from np.empty of an int64 length only, filled by loops: each other allocation's
    # signature, np.full, np.zeros, np.ones, np.array, is one more compilation at first use.)
    n_others = np.empty(F_others.shape[0], dtype=np.int64)
    for o in range(n_others.shape[0]):
        n_others[o] = n_other
    no_rows = n_others[0:0]
    k, nr, worst, short = pair_rows(
        0, grp_a.shape[0], 0, 0, 0, n, n + n_other, F, revolute, arm_link, 0, F_others,
        rev_others, n_others, kind, half, rot, pos, lo, hi, body_lo, body_hi, grp_start, grp_a,
        grp_b, grp_mu2, cand_a, cand_b, cand_mu2, cand_fam, cand_self_link, cand_other,
        cand_other_link, cand_labels, warm_last, warm_next, warm_ran, fam_rows, fam_gain,
        fam_dsafe, fam_vrec, fam_count, fam_min, fout, iout, C, False, C, no_rows, no_rows,
        no_rows, 0, bu, bl, sense, d_cand, d_ref, cand_dsafe, slack, tol, max_iter)
    sw_worst, sw_short = np.inf, 0
    if sweep_dq.shape[0] > 0 and q.shape[0] > 0:
        sw_worst, sw_short = sweep_at(cf, ci, cb, clay, sf, si, sb, slay, q, sweep_dq, F,
                                      fout, iout, k, d_cand, d_ref, cand_dsafe, slack,
                                      path_slack, pool_scale)
    return k, nr, worst, short, sw_worst, sw_short


@njit
def distance_rows_step(cf, ci, cb, clay, sf, si, sb, slay, F, fout, iout, rows_on, C, bu, bl,
                       sense, d_cand, d_ref, cand_dsafe, slack, tol, max_iter):
    """Broad phase, narrow phase and distance rows of one step of an engine at its frames
    F (this module's docstring says what and how): :func:`frames_rows_step` without
    kinematics and path check; returns ``(k, rows, worst, short)``: the pairs measured,
    the constraint rows written, and the guarantee's check. The engine's tables come packed
    (``cf``, ``ci``, ``cb``: float64, int64 and bool buffers, layout ``clay``, slots
    ``tables.ENGINE_CONST``; its state ``sf``, ``si``, ``sb``, ``slay``: ``ENGINE_STATE``);
    ``rows_on``: write the collision rows of the families with rows (else none)."""
    none = np.empty(0)
    k, nr, worst, short, _, _ = frames_rows_step(
        cf, ci, cb, clay, sf, si, sb, slay, none, F, fout, iout, rows_on, C, bu, bl, sense,
        d_cand, d_ref, cand_dsafe, slack, tol, max_iter, none, 1.0, 0.0)
    return k, nr, worst, short


@njit
def engine_sweep(cf, ci, cb, clay, sf, si, sb, slay, q, dq, F, fout, iout, k, d_cand, d_ref,
                 cand_dsafe, slack, path_slack, pool_scale):
    """The path check (``sweep``'s docstring) of one engine's arm: the path q + t dq from
    its measurement at q (frames F (n + 1, 4, 4), its k rows of ``fout`` / ``iout``,
    ``d_cand``); returns ``(worst, short)``, the smallest margin of the pairs it had to bound
    closely (inf: every pair cleared at once) and how many pairs may come below their target
    somewhere on the path. It is :func:`~.sweep.cart_sweep_margin` of a cart of this one arm
    (its candidates in the groups of its engine; another arm's primitives are pool rows, held
    still): :func:`sweep_at`, the entry from Python (:func:`frames_rows_step` inlines the
    same)."""
    return sweep_at(cf, ci, cb, clay, sf, si, sb, slay, q, dq, F, fout, iout, k, d_cand, d_ref,
                    cand_dsafe, slack, path_slack, pool_scale)


@njit(inline="always")
def sweep_at(cf, ci, cb, clay, sf, si, sb, slay, q, dq, F, fout, iout, k, d_cand, d_ref,
             cand_dsafe, slack, path_slack, pool_scale):
    """:func:`engine_sweep`'s body (arguments and result as there), inlined into both its
    callers: called from :func:`frames_rows_step`, its library (the whole path check linked
    in) was optimised by LLVM once more, about 1 s of a first step's CPU."""
    n = q.shape[0]
    arm_link = v1(ci, clay, EC_ARM_LINK)
    m = arm_link.shape[0]
    cand_a = v1(ci, clay, EC_CAND_A)
    cand_mu2 = v1(cf, clay, EC_MU2)
    grp_start = v1(ci, clay, EC_GRP_START)
    P = cand_a.shape[0]
    # the cart's per-arm tables for one arm, in one int64 scratch (np.empty of a length
    # only, filled by loops: one allocation, and no other allocation's compilation):
    # n_joints, n_prims, pool_start, measured, cand_start (2), grp_range (2), short, and
    # P entries of -1 (no other arm)
    iw = np.empty(P + 9, dtype=np.int64)
    iw[0], iw[1], iw[2], iw[3] = n, m, 0, k
    iw[4], iw[5], iw[6], iw[7], iw[8] = 0, P, 0, grp_start.shape[0] - 1, 0
    for c in range(P):
        iw[9 + c] = -1
    none = iw[9:]
    fw = np.empty(4)               # worst, and the (unread: not fresh) bodies' AABB
    for r in range(4):
        fw[r] = 0.0
    worst = fw[0:1]
    no_bodies = fw[1:4].reshape((1, 3))
    cart_sweep_margin(
        q.reshape((1, n)), dq.reshape((1, n)), iw[0:1], v1(cf, clay, EC_D).reshape((1, n)),
        v1(cf, clay, EC_A).reshape((1, n)), v1(cb, clay, EC_REVOLUTE).reshape((1, n)),
        F.reshape((1, n + 1, 4, 4)), arm_link.reshape((1, m)),
        v3(cf, clay, EC_ARM_LOCAL).reshape((1, m, 4, 4)), iw[1:2],
        v1(cf, clay, EC_ARM_RADIUS).reshape((1, m)), iw[2:3], v1(si, slay, ES_KIND),
        v2(sf, slay, ES_HALF), v3(sf, slay, ES_ROT), v2(sf, slay, ES_POS),
        v2(sf, slay, ES_POOL_V), v2(sf, slay, ES_POOL_W), v1(sf, slay, ES_POOL_ACC),
        v1(sf, slay, ES_POOL_REACH), v1(sf, slay, ES_POOL_RADIUS), pool_scale,
        iw[4:6], cand_a, v1(ci, clay, EC_CAND_B),
        v1(ci, clay, EC_SELF_LINK), none, none, cand_mu2, cand_dsafe, d_ref, slack, path_slack,
        d_cand, fout, iout, iw[3:4], iw[6:8],
        grp_start, none, none, cand_mu2, no_bodies, no_bodies, False, v1(ci, clay, EC_ROW_OF),
        worst, iw[8:9])
    return worst[0], iw[8]
