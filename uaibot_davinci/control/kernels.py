"""Compiled per-step kernels of the controller: the objective and the fixed constraint rows,
written straight into the solver's preallocated arrays (see ``_numba``).

Layout of one step's QP (daqp's, which the other backends get split up): ``C`` (m, n) holds
the constraint rows, ``bl <= (x, C x) <= bu`` with ``bl``, ``bu`` (n + m,): their first n
entries are the simple bounds on x (the joint limits), the next m those of the rows;
``sense`` (n + m,) marks equalities (5). Rows: collision rows first (written by the distance
kernel), then other inequalities, then equalities.
"""

from __future__ import annotations

import numpy as np

from .._numba import njit
from ..robots.kernels import pose_task

#: What daqp reads as "no bound".
INF = 1e30
#: daqp's sense code of an equality row.
EQUALITY = 5


@njit
def objective(Jr, r, K, weight, damping, H, f, accumulate):
    """One task's term of the objective, w ||Jr qdot + K r||^2: H = 2 w Jr^T Jr + damping I
    (n, n) and f = 2 w K Jr^T r (n,), thesis (2.2); with ``accumulate`` added to H and f
    instead (a further task; the damping counted once)."""
    dim, n = Jr.shape
    for i in range(n):
        s = 0.0
        for k in range(dim):
            s += Jr[k, i] * r[k]
        fi = 2.0 * weight * K * s
        f[i] = f[i] + fi if accumulate else fi
        for j in range(i, n):
            s = 0.0
            for k in range(dim):
                s += Jr[k, i] * Jr[k, j]
            h = 2.0 * weight * s
            if accumulate:
                H[i, j] += h
                if j != i:
                    H[j, i] += h
            else:
                H[i, j] = h
                H[j, i] = h
        if not accumulate:
            H[i, i] += damping


@njit
def same_vector(a, b):
    """Whether vectors a and b (n,) hold the same values (a step starts where the last check
    measured)."""
    if a.shape[0] != b.shape[0]:
        return False
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True


@njit
def joint_limit_bounds(q, lim, xi, bl, bu):
    """xi (q_min - q) <= qdot <= xi (q_max - q) (3.11) as the simple bounds bl[:n], bu[:n]
    (an infinite limit gives no bound); returns the number of finite limits (the rows they
    stand for)."""
    count = 0
    for i in range(q.shape[0]):
        lo = xi * (lim[i, 0] - q[i])
        hi = xi * (lim[i, 1] - q[i])
        bl[i] = max(lo, -INF)
        bu[i] = min(hi, INF)
        if lim[i, 0] > -np.inf:
            count += 1
        if lim[i, 1] < np.inf:
            count += 1
    return count


@njit(internal=True)
def velocity_bounds(v, bl, bu):
    """Clip the simple bounds to the speed limits [-v, v] (n,): a bound that asks for more
    than v (a joint outside its limits, pulled back) becomes v, so bl <= bu always; returns
    the rows the finite limits stand for (two each)."""
    count = 0
    for i in range(v.shape[0]):
        bl[i] = min(max(bl[i], -v[i]), v[i])
        bu[i] = max(min(bu[i], v[i]), -v[i])
        if v[i] < np.inf:
            count += 2
    return count


@njit(internal=True)
def no_bounds(n, bl, bu):
    """No simple bound on any of the n joints."""
    for i in range(n):
        bl[i] = -INF
        bu[i] = INF


@njit(internal=True)
def coupling_rows(q, q_ref, follower, leader, ratio, sigma, C, bu, bl, sense, row):
    """Parallelogram equalities (3.12)-(3.16) from row ``row`` on:
    qdot_f - r qdot_l = -sigma ((q_f - r q_l) - (q_ref_f - r q_ref_l)); returns the next row."""
    n = q.shape[0]
    for c in range(follower.shape[0]):
        fo, le, ra = follower[c], leader[c], ratio[c]
        for j in range(n):
            C[row, j] = 0.0
        C[row, fo] = 1.0
        C[row, le] -= ra
        err = (q[fo] - ra * q[le]) - (q_ref[fo] - ra * q_ref[le])
        bu[n + row] = -sigma * err
        bl[n + row] = -sigma * err
        sense[n + row] = EQUALITY
        row += 1
    return row


@njit(internal=True)
def lock_bounds(joints, bl, bu, sense):
    """qdot_j = 0 for each of ``joints`` as simple bounds bl[j] = bu[j] = 0 (an equality to
    daqp: sense 5); returns the number of rows they stand for."""
    for c in range(joints.shape[0]):
        j = joints[c]
        bl[j] = 0.0
        bu[j] = 0.0
        sense[j] = EQUALITY
    return joints.shape[0]


@njit
def gather_rows(C, C2, row_other, row_arm, other_col, other_n, bu, bl, sense, off, m, col, x,
                scale, margin, force, taken, Cs, bus, bls, ses, row, keys, key_base, origin):
    """Copy rows i < m of one source that are not ``taken`` yet into the stacked arrays
    (``Cs`` (M, N): zeros outside the row's blocks; ``bus``, ``bls``, ``ses`` at N + row)
    from row ``row`` on, when ``force``, or an equality, or a row whose value v at x (N,)
    passes ``v >= scale bu - margin`` (or ``v <= scale bl + margin``); returns the next row.

    Row i lies on columns ``col:col + C.shape[1]``, or, where ``row_arm`` has entries
    (rows of several arms), on arm ``row_arm[i]``'s: ``other_col[a]:other_col[a] +
    other_n[a]``; where ``C2`` has columns and ``row_other[i] = o >= 0`` also on
    ``other_col[o]:other_col[o] + other_n[o]`` (from ``C2[i]``): a row between two arms (see
    ``control.stacked``). ``origin[row]`` receives the row's key, ``key_base + keys[i]`` (-1
    when ``keys`` is empty): what stays the same constraint from one step to the next."""
    N = Cs.shape[1]
    blocks = C2.shape[1] > 0
    per_row = row_arm.shape[0] > 0
    c1 = col
    na = C.shape[1]
    for i in range(m):
        if taken[i]:
            continue
        if per_row:
            c1 = other_col[row_arm[i]]
            na = other_n[row_arm[i]]
        o = row_other[i] if blocks else -1
        c2 = other_col[o] if o >= 0 else 0
        n2 = other_n[o] if o >= 0 else 0
        take = force or sense[off + i] == EQUALITY
        if not take:
            v = 0.0
            for j in range(na):
                v += C[i, j] * x[c1 + j]
            for j in range(n2):
                v += C2[i, j] * x[c2 + j]
            u = bu[off + i]
            lo = bl[off + i]
            take = (u < INF and v >= scale * u - margin) or \
                (lo > -INF and v <= scale * lo + margin)
        if not take:
            continue
        for j in range(N):
            Cs[row, j] = 0.0
        for j in range(na):
            Cs[row, c1 + j] = C[i, j]
        for j in range(n2):
            Cs[row, c2 + j] = C2[i, j]
        bus[N + row] = bu[off + i]
        bls[N + row] = bl[off + i]
        ses[N + row] = sense[off + i]
        origin[row] = key_base + keys[i] if keys.shape[0] > 0 else -1
        taken[i] = True
        row += 1
    return row


@njit
def warm_start(origin, rows, side, st):
    """daqp's working set to start from (its sense bits: 1 active, 2 at the lower bound):
    each inequality row r < rows whose key ``origin[r]`` was active in the last solve
    (``side[key]``: 1 at its upper bound, 2 at its lower) starts active on that side."""
    for r in range(rows):
        k = origin[r]
        if k >= 0 and st[r] == 0:
            s = side[k]
            if s == 1:
                st[r] = 1
            elif s == 2:
                st[r] = 3


@njit
def remember_active(origin, rows, lam, st, side, last, n_last):
    """Record the active inequality rows of a solve (daqp's multipliers ``lam``: < 0 at the
    lower bound) by key in ``side``, after clearing the ``n_last`` keys recorded last time
    (``last``, which receives this solve's); returns how many were recorded."""
    for i in range(n_last):
        side[last[i]] = 0
    n = 0
    for r in range(rows):
        k = origin[r]
        if k >= 0 and (st[r] & 4) == 0 and lam[r] != 0.0:
            side[k] = 2 if lam[r] < 0.0 else 1
            last[n] = k
            n += 1
    return n


@njit
def pose_objective(F, revolute, eef, target, K, weight, damping, T, J, r, Jr, H, f):
    """One pose task (3.1)-(3.2) and its objective term (2.2) in one call: r (6,), Jr (6, n),
    T (4, 4), J (6, n) as :func:`~uaibot_davinci.robots.kernels.pose_task`, then H and f as
    :func:`objective` (the thesis's single task, fixed target: the hot path)."""
    pose_task(F, revolute, eef, target, T, J, r, Jr)
    objective(Jr, r, K, weight, damping, H, f, False)


@njit
def fixed_rows(q, q_ref, lim, xi, v, lock, follower, leader, ratio, sigma, flags, bl, bu, C,
               sense, counts):
    """Every bound and row that does not come from distances, in one call: the joint-limit
    bounds (``flags[0]``; else none), the speed limits (``flags[1]``), the setup lock
    (``flags[2]``) and the coupling equalities from row 0 (``flags[3]``), as
    :func:`joint_limit_bounds`, :func:`velocity_bounds`, :func:`lock_bounds` and
    :func:`coupling_rows`; ``counts`` (4,) receives the rows each stands for. Returns the
    next row."""
    n = q.shape[0]
    if flags[0]:
        counts[0] = joint_limit_bounds(q, lim, xi, bl, bu)
    else:
        no_bounds(n, bl, bu)
        counts[0] = 0
    counts[1] = velocity_bounds(v, bl, bu) if flags[1] else 0
    counts[2] = lock_bounds(lock, bl, bu, sense) if flags[2] else 0
    row = 0
    if flags[3]:
        row = coupling_rows(q, q_ref, follower, leader, ratio, sigma, C, bu, bl, sense, 0)
    counts[3] = row
    return row



@njit
def unit_hessian(H, off, T):
    """T (N, N) with T^T H T = I for a block-diagonal H (blocks off[k]:off[k+1]): per block
    H_k = L L^T (Cholesky) and T_k = L^-T. Returns False when a block is not positive
    definite. Zeros of T outside the blocks are left as they are (the caller's)."""
    for k in range(off.shape[0] - 1):
        a, b = off[k], off[k + 1]
        n = b - a
        L = np.zeros((n, n))
        for i in range(n):
            for j in range(i + 1):
                s = H[a + i, a + j]
                for p in range(j):
                    s -= L[i, p] * L[j, p]
                if i == j:
                    if s <= 0.0:
                        return False
                    L[i, i] = np.sqrt(s)
                else:
                    L[i, j] = s / L[j, j]
        # W = L^-1 (lower), column by column; T_k = W^T
        for c in range(n):
            for i in range(n):
                s = 1.0 if i == c else 0.0
                for p in range(c, i):
                    s -= L[i, p] * T[a + c, a + p]
                T[a + c, a + i] = s / L[i, i] if i >= c else 0.0
    return True


@njit
def unit_problem(T, off, f, Cs, rows, bu, bl, sense, Ct, ft, bt, blt, st):
    """The stacked QP in u = T^-1 x (``unit_hessian``): 1/2 u^T u + (T^T f)^T u and its
    rows Cs T (a simple bound of x gathered as a row e_i^T becomes row i of T), written to
    ``Ct`` (rows, N), ``ft``, ``bt``, ``blt``, ``st`` (daqp's form, without simple
    bounds)."""
    N = f.shape[0]
    K = off.shape[0] - 1
    for k in range(K):
        a, b = off[k], off[k + 1]
        for i in range(a, b):
            s = 0.0
            for j in range(a, b):
                s += T[j, i] * f[j]
            ft[i] = s
    for r in range(rows):
        for k in range(K):
            a, b = off[k], off[k + 1]
            used = False
            for j in range(a, b):
                if Cs[r, j] != 0.0:
                    used = True
                    break
            for i in range(a, b):
                s = 0.0
                if used:
                    for j in range(a, i + 1):
                        s += Cs[r, j] * T[j, i]
                Ct[r, i] = s
        bt[r] = bu[N + r]
        blt[r] = bl[N + r]
        st[r] = sense[N + r]


@njit
def from_unit(T, off, u, x):
    """x = T u (block upper triangular T)."""
    for k in range(off.shape[0] - 1):
        a, b = off[k], off[k + 1]
        for i in range(a, b):
            s = 0.0
            for j in range(i, b):
                s += T[i, j] * u[j]
            x[i] = s


@njit
def cart_objective_rows(F, revolute, r, q_all, H, f, bl_x, bu_x, sense_x, n_joints, cols, pose,
                        eef, target, gain, weight, damping, T, J6, Jr6, q_index, q, q_ref, lim,
                        xi, v, lock, n_lock, follower, leader, ratio, n_coup, sigma, flags,
                        bl_k, bu_k, sense_k, C_k, C_eq, row_arm, bu_eq, bl_eq, sense_eq,
                        counts):
    """Each arm's objective and fixed rows of a cart's step in one call, as each arm's
    controller writes them (:func:`pose_objective` or, for an arm without a task, the
    damping alone through :func:`objective`; :func:`fixed_rows`), straight into the stacked
    QP: arm k's block of ``H`` (N, N) and ``f``, its simple bounds ``bl_x``, ``bu_x``,
    ``sense_x`` at its columns ``cols[k]``, its coupling equalities into one block of rows of
    several arms (``C_eq`` (rows, n_max) on arm ``row_arm``'s columns, ``bu_eq``, ``bl_eq``,
    ``sense_eq``); ``counts`` (K, 4) the rows each family stands for, ``r`` (K, 6) the pose
    tasks' values. Per arm (padded to the largest): frames ``F`` (K, n_max + 1, 4, 4),
    ``revolute``, ``pose[k]`` (whether it has a pose task), ``eef``, ``target``, ``gain``,
    ``weight``, work arrays ``T``, ``J6``, ``Jr6``, ``bl_k``, ``bu_k``, ``sense_k``, ``C_k``;
    q (receives ``q_all`` (N,), the arms one after the other, entry i at flat position
    ``q_index[i]``), q_ref, limits, xi, speeds, setup joints (``n_lock[k]`` of them), couplings
    (``n_coup[k]``), sigma and which fixed families are on (``flags``). Returns the rows of
    the equality block."""
    K = n_joints.shape[0]
    n_max = n_joints.max()
    # C-contiguous views and scratch (the layout a single arm's controller hands these
    # kernels: with strided blocks numba compiled pose_objective, fixed_rows and their
    # callees a second time, 2-3 s of a first four-arm step)
    no_task = np.zeros(0)
    no_r = np.zeros(0)
    Hs = np.empty(n_max * n_max)
    qf = q.reshape(-1)
    for i in range(q_all.shape[0]):
        qf[q_index[i]] = q_all[i]
    row = 0
    for k in range(K):
        nk = n_joints[k]
        a = cols[k]
        Hk = Hs[:nk * nk].reshape((nk, nk))
        fk = f[a:a + nk]
        if pose[k]:
            Jk = J6[k].reshape(-1)[:6 * nk].reshape((6, nk))
            Jrk = Jr6[k].reshape(-1)[:6 * nk].reshape((6, nk))
            pose_objective(F[k, :nk + 1], revolute[k, :nk], eef[k], target[k], gain[k],
                           weight[k], damping, T[k], Jk, r[k], Jrk, Hk, fk)
        else:
            objective(no_task.reshape((0, nk)), no_r, gain[k], weight[k], damping, Hk, fk, False)
        for i in range(nk):
            for j in range(nk):
                H[a + i, a + j] = Hk[i, j]
        nc = n_coup[k]
        m = fixed_rows(q[k, :nk], q_ref[k, :nk], lim[k, :nk], xi[k], v[k, :nk],
                       lock[k, :n_lock[k]], follower[k, :nc], leader[k, :nc], ratio[k, :nc],
                       sigma[k], flags[k], bl_k[k, :nk + nc], bu_k[k, :nk + nc],
                       C_k[k].reshape(-1)[:nc * nk].reshape((nc, nk)), sense_k[k, :nk + nc],
                       counts[k])
        for j in range(nk):
            bl_x[a + j] = bl_k[k, j]
            bu_x[a + j] = bu_k[k, j]
            sense_x[a + j] = sense_k[k, j]
        Ck = C_k[k].reshape(-1)
        for i in range(m):
            for j in range(nk):
                C_eq[row, j] = Ck[i * nk + j]
            row_arm[row] = k
            bu_eq[row] = bu_k[k, nk + i]
            bl_eq[row] = bl_k[k, nk + i]
            sense_eq[row] = sense_k[k, nk + i]
            row += 1
    return row


@njit(internal=True)
def _gather_cart(eye, bound_keys, Cs, bus, bls, ses, origin, taken, C1, row_arm1, cols, joints,
                 bu1, bl1, sense1, m1, C2, C2o, row_other2, row_arm2, bu2, bl2, sense2, m2,
                 keys2, key_base2, G3, h3, bl3, sense3, m3, x, scale, margin, row):
    """``StackedQP._gather`` over a cart's sources in their order: the simple bounds of x
    (identity rows, keys 0 .. N - 1), the equalities (rows of several arms, no keys), the
    collision rows (rows of several arms, some with another arm's block, keyed from
    ``key_base2``) and ``m3`` dense rows G3 x <= h3 (a check's; none when 0): the same calls
    of :func:`gather_rows` as there (a source with no row left to gather is a no-op here,
    skipped there). ``taken`` (N + m1 + m2 + m3,): the sources' flags one after the other.
    Returns the next row."""
    N = Cs.shape[1]
    no_block = np.zeros((1, 0))
    no_row = np.full(1, -1, dtype=np.int64)
    no_arm = np.zeros(0, dtype=np.int64)
    no_col = np.zeros(1, dtype=np.int64)
    row = gather_rows(eye, no_block, no_row, no_arm, no_col, no_col, bus, bls, ses, 0, N, 0, x,
                      scale, margin, False, taken[:N], Cs, bus, bls, ses, row, bound_keys, 0,
                      origin)
    a = N + m1
    row = gather_rows(C1, no_block, no_row, row_arm1, cols, joints, bu1, bl1, sense1, 0, m1, 0,
                      x, scale, margin, False, taken[N:a], Cs, bus, bls, ses, row, no_arm, 0,
                      origin)
    row = gather_rows(C2, C2o, row_other2, row_arm2, cols, joints, bu2, bl2, sense2, 0, m2, 0, x,
                      scale, margin, False, taken[a:a + m2], Cs, bus, bls, ses, row, keys2,
                      key_base2, origin)
    if m3 > 0:
        row = gather_rows(G3, no_block, no_row, no_arm, no_col, no_col, h3, bl3, sense3, 0, m3,
                          0, x, scale, margin, False, taken[a + m2:a + m2 + m3], Cs, bus, bls,
                          ses, row, no_arm, 0, origin)
    return row


@njit
def cart_round(first, lam, has_lam, u, x, taken, n_last, row, scale, margin, m1, m2, m3, G3,
               h3, bl3, sense3, H, blocks, T, f, eye, bound_keys, Cs, bus, bls, ses, origin, Ct,
               ft, bt, blt, st, side, last, C1, row_arm1, cols, joints, bu1, bl1, sense1, C2,
               C2o, row_other2, row_arm2, bu2, bl2, sense2, keys2, key_base2):
    """One round of a cart's lazy solve in the H = I form (``StackedQP.solve_cart``), the
    calls :meth:`StackedQP.solve` makes between two daqp solves, in the same order, in one
    call. ``first``: T with T^T H T = I (:func:`unit_hessian`; -1 returned, nothing else
    done, when H is not positive definite) and the rows x (N,) (the predicted step) brings
    to ``scale`` of their bounds less ``margin``; else, after a solve that found u (N,)
    (multipliers ``lam`` when ``has_lam``): its active rows recorded
    (:func:`remember_active`), x = T u (:func:`from_unit`), the rows x violates gathered.
    Then, when rows were gathered (always on the first round), the problem in u
    (:func:`unit_problem`) and its warm start (:func:`warm_start`). Sources: see
    :func:`_gather_cart`. Returns (the rows now, the keys recorded)."""
    if first:
        if not unit_hessian(H, blocks, T):
            return -1, n_last
    else:
        if has_lam:
            n_last = remember_active(origin, row, lam, st, side, last, n_last)
        from_unit(T, blocks, u, x)
    new = _gather_cart(eye, bound_keys, Cs, bus, bls, ses, origin, taken, C1, row_arm1, cols,
                       joints, bu1, bl1, sense1, m1, C2, C2o, row_other2, row_arm2, bu2, bl2,
                       sense2, m2, keys2, key_base2, G3, h3, bl3, sense3, m3, x, scale, margin,
                       row)
    if first or new != row:
        unit_problem(T, blocks, f, Cs, new, bus, bls, ses, Ct, ft, bt, blt, st)
        warm_start(origin, new, side, st)
    return new, n_last
