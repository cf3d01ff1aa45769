"""The softened QP of an infeasible step, solved exactly with daqp at the cost of a few steps.

The softened problem (:func:`solve_softened`) gives each of its ``soft`` rows a slack
s_i >= 0:

    minimise 1/2 x'Hx + f'x + w/2 |s|^2   s.t.  G_i x - s_i <= h_i (i soft),
                                               G_j x <= h_j (j hard), A x = b, lb <= x <= ub.

Written out with a slack column per soft row it has n + k variables and every row: on the
four-arm cart (37 joints, about 700 collision rows) a dense solve of that is 20-50 ms. Most of
those rows and slacks play no part in the answer: a row the answer leaves slack could be
dropped, and a soft row with zero multiplier could be hard (its slack is zero), without
changing the optimum. So this solves a small problem and grows it until it is the answer of
the whole one:

- rows: start from the rows that standing still violates (h < 0) and add every row the
  answer violates, until it violates none;
- slacks: start with the soft rows among those and add one to every soft row that is hard in
  the small problem but has a positive multiplier (the whole problem would let it give way
  by lambda / w), until none has; a small problem that is infeasible gets a slack on each
  of its soft rows.

At the end the small problem's optimum satisfies the whole problem's optimality conditions
(every left-out row holds and has zero multiplier; every hard soft row has zero multiplier,
so its slack is zero), and the whole problem is strictly convex (H and w I positive
definite), so the answer is the whole problem's, to the solver's precision. Each round is one
daqp solve of a few dozen rows and slacks in daqp's own layout (simple bounds first, then the
rows, equalities with sense 5), as ``qp.solve_daqp`` takes them, warm-started from the last
round's active rows. Measured on the four-arm cart with every by-design overlap given a row:
a softened step 0.85-0.9 ms (the dense solve 50 ms), about 3.3 normal steps; one arm's
softened problem, with few soft rows, is solved whole in one call.
"""

from __future__ import annotations

import numpy as np

from typing import Any

from .qp import QPSolution, solve_daqp, solve_qp
from .results import QPProblem

__all__ = ["solve_softened_daqp", "solve_softened", "soften_collision_rows",
           "conflicting_families", "recover", "describe_collision_rows", "VIOLATION_TOL"]

#: A softened collision row counts as violated when the step exceeds it by more than this,
#: m/s (the slacks' finite weight lets other rows give way by about 1e-6 m/s).
VIOLATION_TOL = 1e-5

#: What daqp takes as "no bound".
_INF = 1e30
#: A left-out row counts as violated (and is added) above this, in its own units.
VIOLATED = 1e-9
#: Rounds before the whole problem is solved at once instead (never reached in practice:
#: every round adds at least one row or slack).
MAX_ROUNDS = 60
#: With at most this many soft rows per variable the whole problem is solved at once (one
#: solve with a few slack columns costs less than the rounds; one arm's first softening
#: pass, which gives a slack only to the rows that demand motion).
DIRECT = 2


def _bounds(v: np.ndarray | None, n: int, sign: float) -> np.ndarray:
    if v is None:
        return np.full(n, sign * _INF)
    return np.clip(v, -_INF, _INF)


def _solve(H: np.ndarray, f: np.ndarray, G: np.ndarray | None, h: np.ndarray | None,
           A: np.ndarray | None, b: np.ndarray | None, bl_x: np.ndarray, bu_x: np.ndarray,
           rows: np.ndarray, slack_rows: np.ndarray, weight: float, options: dict,
           active: np.ndarray) -> QPSolution:
    """One daqp solve: rows ``rows`` of G (those in ``slack_rows`` with a slack column each),
    every equality of A, and the simple bounds; x is (n + k,) with the k slacks last.
    ``active`` (m,): rows of G to start daqp's working set with (the last round's)."""
    n = f.shape[0]
    k, r = len(slack_rows), len(rows)
    me = 0 if A is None else A.shape[0]
    nv = n + k
    Hs = np.zeros((nv, nv))
    Hs[:n, :n] = H
    Hs[np.arange(n, nv), np.arange(n, nv)] = weight
    fs = np.zeros(nv)
    fs[:n] = f
    C = np.zeros((r + me, nv))
    bu = np.empty(nv + r + me)
    bl = np.empty(nv + r + me)
    sense = np.zeros(nv + r + me, dtype=np.int32)
    bu[:n], bl[:n] = bu_x, bl_x
    bu[n:nv], bl[n:nv] = _INF, 0.0                     # s >= 0
    if r:
        C[:r, :n] = G[rows]
        C[np.searchsorted(rows, slack_rows), n + np.arange(k)] = -1.0
        bu[nv:nv + r] = h[rows]
        bl[nv:nv + r] = -_INF
        sense[nv:nv + r][active[rows]] = 1             # warm start: daqp's "active"
    if me:
        C[r:, :n] = A
        bu[nv + r:] = b
        bl[nv + r:] = b
        sense[nv + r:] = 5
    return solve_daqp(Hs, fs, C, bu, bl, sense, options)


def solve_softened_daqp(H: np.ndarray, f: np.ndarray, G: np.ndarray | None,
                        h: np.ndarray | None, A: np.ndarray | None, b: np.ndarray | None,
                        lb: np.ndarray | None, ub: np.ndarray | None, soft: np.ndarray,
                        weight: float, options: dict, x_start: np.ndarray | None = None
                        ) -> QPSolution:
    """The softened QP (see the module docstring) solved by growing a small problem with daqp:
    H (n, n), f (n,), G (m, n) and h (m,) or None, A (p, n) and b (p,) or None, lb, ub (n,)
    or None (infinite entries: no bound), ``soft`` the indices of the rows of G that get a
    slack, ``weight`` the slacks' w. ``x_start`` (n,): a guess (the last step's answer) whose
    nearly active rows (G x_start >= 0.6 h) start in the small problem, and the soft rows it
    violates or meets with a slack: fewer rounds, the same answer. With few soft rows (at most
    ``DIRECT`` per variable) the whole problem is solved at once. Returns x (n,) (without the
    slacks) and daqp's status; ``found`` False when even the whole softened problem has no
    solution (its hard part is infeasible)."""
    n = f.shape[0]
    m = 0 if G is None else G.shape[0]
    bl_x, bu_x = _bounds(lb, n, -1.0), _bounds(ub, n, 1.0)
    is_soft = np.zeros(m, dtype=bool)
    is_soft[np.asarray(soft, dtype=np.int64)] = True
    if np.count_nonzero(is_soft) <= DIRECT * n:
        return _whole(H, f, G, h, A, b, bl_x, bu_x, is_soft, weight, options)
    in_rows = h < 0.0 if m else np.zeros(0, dtype=bool)   # what standing still violates
    slack = is_soft & in_rows
    if m and x_start is not None:
        g = G @ x_start
        in_rows |= g >= 0.6 * h
        slack |= is_soft & (g > h - VIOLATED)       # the rows it gives way on or meets
    active = np.zeros(m, dtype=bool)
    for _ in range(MAX_ROUNDS):
        rows, slack_rows = np.flatnonzero(in_rows), np.flatnonzero(slack)
        sol = _solve(H, f, G, h, A, b, bl_x, bu_x, rows, slack_rows, weight, options, active)
        if not sol.found:
            grow = is_soft & in_rows & ~slack
            if not grow.any():
                return QPSolution(np.zeros(n), False, sol.status)
            slack |= grow                   # the small problem's soft rows all give way
            continue
        x = sol.x[:n]
        if not m:
            return QPSolution(x.copy(), True, sol.status)
        grew = False
        out = ~in_rows & (G @ x - h > VIOLATED)
        if out.any():
            in_rows |= out
            grew = True
        if sol.duals is None:                 # (no multipliers to read: solve it whole)
            break
        lam = sol.duals[n + len(slack_rows):n + len(slack_rows) + len(rows)]
        active[:] = False
        active[rows[lam > 0.0]] = True
        want = rows[(lam > 0.0) & is_soft[rows] & ~slack[rows]]
        if want.size:
            slack[want] = True
            grew = True
        if not grew:
            return QPSolution(x.copy(), True, sol.status)
    return _whole(H, f, G, h, A, b, bl_x, bu_x, is_soft, weight, options)


def _whole(H: np.ndarray, f: np.ndarray, G: np.ndarray | None, h: np.ndarray | None,
           A: np.ndarray | None, b: np.ndarray | None, bl_x: np.ndarray, bu_x: np.ndarray,
           is_soft: np.ndarray, weight: float, options: dict) -> QPSolution:
    """The softened problem written out whole (every row, a slack column per soft row) in one
    daqp solve: the cheapest way when there are few soft rows."""
    n, m = f.shape[0], is_soft.shape[0]
    sol = _solve(H, f, G, h, A, b, bl_x, bu_x, np.arange(m), np.flatnonzero(is_soft), weight,
                 options, np.zeros(m, dtype=bool))
    return QPSolution(sol.x[:n].copy(), True, sol.status) if sol.found else \
        QPSolution(np.zeros(n), False, sol.status)


def solve_softened(qp: QPProblem, soft: np.ndarray, weight: float, solver: str,
                   options: dict, x_start: np.ndarray | None = None) -> QPSolution:
    """``qp`` with a slack s_i >= 0 on each of its inequality rows ``soft`` (indices into
    ``qp.G``): G_i x - s_i <= h_i, objective + weight |s|^2 / 2, so each of those rows gives
    way only as much as a conflict needs and every other row stays hard. Returns x (n,) and
    the solver's status prefixed with "softened: ".

    With daqp the problem is solved by growing a small one (``control.soften``: the rows the
    answer needs and slacks only where a row gives way), exactly this problem's optimum at the
    cost of a few ordinary solves, from the rows ``x_start`` (n,) (a guess such as the last
    step's answer; optional) nearly meets; any other backend gets it written out whole."""
    if solver == "daqp":
        sol = solve_softened_daqp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub, soft,
                                  weight, options, x_start)
        return QPSolution(sol.x, sol.found, f"softened: {sol.status}")
    n, k = qp.f.shape[0], len(soft)
    H = np.zeros((n + k, n + k))
    H[:n, :n] = qp.H
    H[n:, n:] = weight * np.eye(k)
    f = np.concatenate([qp.f, np.zeros(k)])
    G = np.hstack([qp.G, np.zeros((len(qp.h), k))])
    G[soft, n + np.arange(k)] = -1.0
    A = None if qp.A is None else np.hstack([qp.A, np.zeros((len(qp.b), k))])
    lb = np.concatenate([np.full(n, -np.inf) if qp.lb is None else qp.lb, np.zeros(k)])
    ub = np.concatenate([np.full(n, np.inf) if qp.ub is None else qp.ub, np.full(k, np.inf)])
    sol = solve_qp(H, f, G, qp.h, A, qp.b, solver, lb, ub, **options)
    if not sol.found:
        return QPSolution(np.zeros(n), False, f"softened: {sol.status}")
    return QPSolution(sol.x[:n], True, f"softened: {sol.status}")


def soften_collision_rows(ws: Any, m: int, r: np.ndarray, c0: int, n_c: int, weight: float,
                          solver: str, options: dict) -> tuple[QPSolution, np.ndarray,
                                                               np.ndarray]:
    """An infeasible step's QP (m rows in workspace ``ws``, a :class:`~.workspace.QPWorkspace`)
    solved with a slack s_i >= 0 on its collision rows (rows c0 .. c0 + n_c): G_c qdot - s <=
    h_c, objective + weight |s|^2 / 2; each row gives way only as much as the conflict needs,
    every other row stays hard. First only the rows that demand motion (h < 0: violated pairs,
    recovering) get a slack, the others being met by standing still; if that is still
    infeasible, every collision row does. Returns the solution, the collision rows it violates
    (indices among the n_c, by more than ``VIOLATION_TOL``) and its excess over every
    collision row (n_c,), m/s (empty when not found)."""
    n = ws.n
    demanding = ws.bu[n + c0:n + c0 + n_c] < 0.0
    out = _softened_on(ws, m, r, c0 + np.flatnonzero(demanding), c0, n_c, weight, solver,
                       options)
    if not out[0].found and not demanding.all():
        out = _softened_on(ws, m, r, c0 + np.arange(n_c), c0, n_c, weight, solver, options)
    return out


def _softened_on(ws: Any, m: int, r: np.ndarray, soft: np.ndarray, c0: int, n_c: int,
                 weight: float, solver: str, options: dict) -> tuple:
    """:func:`soften_collision_rows` with slack on rows ``soft`` (indices among the m rows)."""
    n = ws.n
    coll = np.zeros(m, dtype=bool)
    coll[soft] = True
    qp = ws.problem(m, r)
    eq = ws.equalities(m)
    ineq_coll = np.flatnonzero(coll[~eq])       # rows of qp.G that are collision rows
    sol = solve_softened(qp, ineq_coll, weight, solver, options)
    if not sol.found:
        return sol, np.zeros(0, dtype=np.int64), np.zeros(0)
    excess = ws.C[c0:c0 + n_c] @ sol.x - ws.bu[n + c0:n + c0 + n_c]
    return sol, np.flatnonzero(excess > VIOLATION_TOL), excess


def conflicting_families(ws: Any, m: int, r: np.ndarray, ranges: dict, solver: str
                         ) -> list[str]:
    """The families whose rows make an infeasible step's QP (m rows in workspace ``ws``)
    infeasible: those without which it can be solved (``ranges``: name -> (first row, end)),
    and "bounds" for the joint and speed limits together."""
    qp = ws.problem(m, r)
    eq = ws.equalities(m)
    blame = []
    for name, (a, b) in ranges.items():
        keep = np.ones(m, dtype=bool)
        keep[a:b] = False
        G = qp.G[keep[~eq]] if qp.G is not None else None
        h = qp.h[keep[~eq]] if qp.h is not None else None
        A = qp.A[keep[eq]] if qp.A is not None else None
        bb = qp.b[keep[eq]] if qp.b is not None else None
        if solve_qp(qp.H, qp.f, G, h, A, bb, solver, qp.lb, qp.ub).found:
            blame.append(name)
    if qp.lb is not None and solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, solver).found:
        blame.append("bounds")
    return blame


def recover(ctrl: Any, sol: QPSolution, m: int, r: np.ndarray, dist: Any) -> tuple:
    """A failed solve of one arm's step (``ctrl``: its QPController, the QP of m rows and
    task value r in its workspace, ``dist`` its distances): solved with the collision rows
    softened when it was infeasible, else (or if that fails too) the families in conflict
    named in its status. Returns (solution, softened, violated rows: ``describe_rows``)."""
    softened, violations = False, ()
    if not sol.status.startswith("error") and ctrl.collision_on:
        sol, bad, excess = soften_collision_rows(
            ctrl.workspace, m, r, ctrl.fast.n_eq, ctrl.rows_written, ctrl.soft_weight,
            ctrl.solver, ctrl.solver_options)
        softened = sol.found
        if softened:
            violations = ctrl.describe_rows(dist, bad, excess)
    if not sol.found and not sol.status.startswith("error"):
        blame = conflicting_families(ctrl.workspace, m, r, ctrl.row_ranges(), ctrl.solver)
        if blame:
            sol = QPSolution(sol.x, False, f"{sol.status}; conflicting rows: "
                                           f"{', '.join(blame)}")
    return sol, softened, violations


def describe_collision_rows(engine: Any, dist: Any, rows: np.ndarray,
                            excess: np.ndarray) -> tuple:
    """The pairs behind collision rows ``rows`` (indices among the rows the distance
    kernel wrote at ``dist``, a StepDistances of ``engine``), each a dict (family, link,
    primitive, obstacle, obstacle_link, distance (m), excess (m/s): ``excess`` (rows,)
    indexed by row)."""
    cand, d = dist.candidates()
    on = engine.has_rows(cand)
    cand, d = cand[on], d[on]
    return tuple({**engine.describe(int(cand[j])), "distance": float(d[j]),
                  "excess": float(excess[j])} for j in rows.tolist())
