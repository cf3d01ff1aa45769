"""The softened QP of an infeasible step (``controller.solve_softened``; with daqp grown from
a small problem, ``control.soften``) is the softened problem's own optimum: the same answer
as the problem written out whole (a slack column per soft row) and solved by another solver
(quadprog through qpsolvers), on random problems and on the steps that need it (four arms
with every by-design overlap given a row; one arm against another likewise)."""

import numpy as np
import pytest
import qpsolvers

import uaibot_davinci as ud
from uaibot_davinci.control.controller import QPProblem, solve_softened

W = 1e6          # the controllers' soft_weight


def reference(qp, soft, weight=W):
    """min 1/2 x'Hx + f'x + w/2 |s|^2 s.t. G_i x - s_i <= h_i (i in soft), the other rows,
    A x = b, lb <= x <= ub, s >= 0: written out here and solved by quadprog."""
    n, k = len(qp.f), len(soft)
    H = np.zeros((n + k, n + k))
    H[:n, :n] = qp.H
    H[n:, n:] = weight * np.eye(k)
    f = np.concatenate([qp.f, np.zeros(k)])
    G = np.hstack([qp.G, np.zeros((len(qp.h), k))])
    for c, i in enumerate(soft):
        G[i, n + c] = -1.0
    G = np.vstack([G, np.hstack([np.zeros((k, n)), -np.eye(k)])])       # s >= 0
    h = np.concatenate([qp.h, np.zeros(k)])
    lb = ub = None
    if qp.lb is not None:
        lb = np.concatenate([qp.lb, np.full(k, -np.inf)])
        ub = np.concatenate([qp.ub, np.full(k, np.inf)])
        fin = np.isfinite(lb) | np.isfinite(ub)          # bounds as rows (quadprog: none)
        E = np.eye(n + k)
        up, lo = np.isfinite(ub), np.isfinite(lb)
        G = np.vstack([G, E[up], -E[lo]])
        h = np.concatenate([h, ub[up], -lb[lo]])
        assert fin.any()
    A = None if qp.A is None else np.hstack([qp.A, np.zeros((len(qp.b), k))])
    x = qpsolvers.solve_qp(H, f, G, h, A, qp.b, solver="quadprog")
    assert x is not None
    return x[:n]


def random_problem(rng, n, m, p):
    """A strictly convex QP whose rows cannot all hold: rows 0 and 1 demand motion both ways
    along one direction, rows 2 and 3 demand some, the others hold near x = 0."""
    M = rng.normal(size=(n, n))
    H = M @ M.T / n + 1e-3 * np.eye(n)
    f = rng.normal(size=n)
    G = rng.normal(size=(m, n))
    h = rng.uniform(0.02, 1.0, m)
    G[1] = -G[0]                               # G_0 x <= -0.1 and -G_0 x <= -0.1: infeasible
    h[:4] = [-0.1, -0.1, -0.05, -0.3]
    A = rng.normal(size=(p, n)) if p else None
    b = rng.normal(size=p) * 0.1 if p else None
    lb, ub = -np.full(n, 2.0), np.full(n, 2.0)
    return QPProblem(H, f, G, h, A, b, np.zeros(0), lb, ub)


@pytest.mark.parametrize("seed", range(6))
def test_the_softened_solve_equals_the_whole_softened_problem_solved_by_quadprog(seed):
    """Random problems with many soft rows (the grown path) and with few (solved whole), with
    and without a start guess: daqp's answer is quadprog's to 1e-6; the hard problem alone is
    infeasible."""
    rng = np.random.default_rng(seed)
    n, m, p = 6 + seed, 60 + 10 * seed, seed % 3
    qp = random_problem(rng, n, m, p)
    hard = ud.control.qp.solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, "daqp", qp.lb, qp.ub)
    assert not hard.found
    many = np.arange(m)                                   # > 2 per variable: grown
    few = np.array([0, 1, 2, 3])                          # solved whole
    for soft in (many, few):
        ref = reference(qp, soft)
        for start in (None, rng.normal(size=n)):
            sol = solve_softened(qp, soft, W, "daqp", {}, start)
            assert sol.found and sol.status.startswith("softened")
            np.testing.assert_allclose(sol.x, ref, atol=1e-6)
        via = solve_softened(qp, soft, W, "quadprog", {})     # the written-out path
        np.testing.assert_allclose(via.x, ref, atol=1e-6)


def test_a_softened_problem_whose_hard_part_is_infeasible_is_reported_not_found():
    rng = np.random.default_rng(3)
    qp = random_problem(rng, 6, 40, 0)
    soft = np.arange(2, 40)                      # rows 0 and 1 (contradictory) stay hard
    sol = solve_softened(qp, soft, W, "daqp", {})
    assert not sol.found and np.all(sol.x == 0.0)


def _watch(monkeypatch, module):
    """Record each (problem, soft rows) ``module`` hands to ``solve_softened``."""
    seen = []

    def watched(qp, soft, *args):
        seen.append((qp, np.asarray(soft)))
        return solve_softened(qp, soft, *args)

    monkeypatch.setattr(module, "solve_softened", watched)
    return seen


def test_the_four_arm_softened_step_is_the_softened_problems_optimum(monkeypatch):
    """Every by-design overlap given a row (``arm_pairs_excluded=()``): each step's QP is
    infeasible and softened with a slack on every collision row (the stacked problem's rows
    are all collision rows: its G has as many rows as the step's collision families); its
    qdot equals quadprog's solve of that softened problem to 1e-6, and the rows that give
    way are the columns that overlap by design."""
    from uaibot_davinci.control import multi
    seen = _watch(monkeypatch, multi)
    sc = ud.scenes.four_arms()
    ctrl = ud.MultiArmController(sc.davinci.arms, sc.targets, obstacles=sc.obstacles,
                                 chest=sc.chest, arm_pairs_excluded=(), guarantee=False)
    qs = [q.copy() for q in sc.q_start]
    for k in range(4):                                   # from the second on x_start is set
        out = ctrl.step(qs, dt=0.03, t=0.03 * k)
        assert out.softened and out.found and len(seen) == k + 1
        qp, soft = seen[-1]
        n_coll = sum(sum(d.counts.values()) for d in out.distances)     # every family's rows
        np.testing.assert_array_equal(soft, np.arange(len(qp.h)))
        assert n_coll == len(qp.h)
        np.testing.assert_allclose(np.concatenate(out.qdot), reference(qp, soft), atol=1e-6)
        named = {(v["family"], v["link"], v["primitive"], v["obstacle_link"], v["obstacle"])
                 for arm in out.violations for v in arm}
        assert ("arm:arm3", 0, 0, 0, 0) in named and ("arm:arm1", 0, 0, 0, 0) in named
        qs = [q + 0.03 * v for q, v in zip(qs, out.qdot)]


def test_one_arms_softened_step_is_its_softened_problems_optimum(monkeypatch):
    """Arm 0 against arm 1 with the column overlap given a row: softened with a slack on
    exactly the collision rows that demand motion (h < 0; the first pass), and its qdot is
    quadprog's solve of that softened problem to 1e-6."""
    from uaibot_davinci.control import soften       # (one arm's softening lives there)
    seen = _watch(monkeypatch, soften)
    sc = ud.scenes.four_arms()
    a0, a1 = sc.davinci.arms[0], sc.davinci.arms[1]
    ctrl = ud.QPController(a0, target=sc.targets[0], chest=sc.chest, other_arms=[a1],
                           arm_pairs_excluded=(), guarantee=False)
    fams = {f.name for f in ctrl.distances.families}
    q = sc.q_start[0].copy()
    for k in range(3):
        out = ctrl.step(q, dt=0.03)
        assert out.softened and out.found and len(seen) == k + 1
        qp, soft = seen[-1]
        n_c = sum(v for name, v in out.rows.items() if name in fams)   # G: collision rows first
        np.testing.assert_array_equal(soft, np.flatnonzero(qp.h[:n_c] < 0))
        assert 0 < len(soft) < n_c
        np.testing.assert_allclose(out.qdot, reference(qp, soft), atol=1e-6)
        q = q + 0.03 * out.qdot
