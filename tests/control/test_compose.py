"""The controller composed from lists (issue 12): tasks=[...] summed into the objective with
their own gains and weights, constraints=[...] as the only rows, StepState.dt, the setup lock
as bounds, and results that say each task's error and every family's distance."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import (CollisionRows, CouplingRows, JointLimitRows, PoseTask,
                                    PositionTask, QPController, Rows, StepState)
from uaibot_davinci.control.constraints import Constraint, VelocityLimits
from uaibot_davinci.control.tasks import Task
from uaibot_davinci.robots.distance_rows import SelfPairs, StaticObstacles


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def test_the_thesis_composed_from_lists_takes_the_keyword_controllers_steps(scene):
    """The keyword form is a factory: the same tasks and rows given as lists (walls, chest,
    self, joint limits, speed limits, coupling) give the same run, step for step."""
    arm = scene.arm
    kw = QPController(arm, target=scene.target, obstacles=scene.walls, chest=scene.chest)
    rows = [CollisionRows(StaticObstacles(scene.walls, 0.5, name="external"), 0.5, 0.01),
            CollisionRows(StaticObstacles(scene.chest, 0.5, exclude=arm.chest_excluded,
                                          name="chest"), 0.5, 0.01),
            CollisionRows(SelfPairs(0.25), 0.5, 0.01), JointLimitRows(1.0), VelocityLimits(),
            CouplingRows(0.2)]
    composed = QPController(arm, tasks=[PoseTask(scene.target)], constraints=rows)
    a = kw.run(scene.q_start, max_steps=120)
    b = composed.run(scene.q_start, max_steps=120)
    assert b.steps == a.steps == 120
    np.testing.assert_allclose(b.q, a.q, atol=1e-12)
    for fam in ("external", "chest", "self"):
        np.testing.assert_allclose(b.min_dist_by_family[fam], a.min_dist_by_family[fam],
                                   atol=1e-12)
    assert [c.name for c in composed.constraints] == [c.name for c in kw.constraints]


def _fd_jacobian(task, arm, q, h=1e-6):
    cols = []
    for i in range(arm.n):
        e = np.zeros(arm.n)
        e[i] = h
        cols.append((task.value(arm, q + e) - task.value(arm, q - e)) / (2 * h))
    return np.array(cols).T


def test_several_tasks_are_summed_with_their_gains_and_weights(scene):
    """H = 2 sum_i w_i J_i^T J_i + damping I and f = 2 sum_i w_i K_i J_i^T r_i, with each
    J_i by finite differences of the task's value."""
    arm, q = scene.arm, scene.q_start
    T2 = arm.fkm(q)
    T2[:3, 3] += [0.03, -0.02, 0.01]
    tasks = [PoseTask(scene.target, gain=3.0, weight=2.0),
             PositionTask(T2, weight=0.5, name="tip")]
    ctrl = QPController(arm, tasks=tasks, K=1.5, self_collision=False)
    qp = ctrl.build(q)
    H = ctrl.damping * np.eye(arm.n)
    f = np.zeros(arm.n)
    for tk, K in zip(tasks, (3.0, 1.5)):               # PositionTask: the controller's K
        J = _fd_jacobian(tk, arm, q)
        r = tk.value(arm, q)
        H += 2 * tk.weight * J.T @ J
        f += 2 * tk.weight * K * J.T @ r
    np.testing.assert_allclose(qp.H, H, atol=1e-6)
    np.testing.assert_allclose(qp.f, f, atol=1e-6)
    np.testing.assert_allclose(qp.r, np.concatenate([tk.value(arm, q) for tk in tasks]),
                               atol=1e-12)


def test_two_weighted_position_tasks_meet_at_their_weighted_mean(scene):
    """Two position tasks pulling the tip to A and B with weights 3 and 1 (same gain): the
    run comes to rest where sum_i w_i (p - t_i) = 0, the weighted mean (3A + B) / 4."""
    arm, q0 = scene.arm, scene.q_start
    p0 = arm.fkm(q0)[:3, 3]
    A, B = p0 + [0.02, 0.01, -0.01], p0 + [-0.02, 0.03, 0.01]
    ctrl = QPController(arm, tasks=[PositionTask(A, weight=3.0, name="a"),
                                    PositionTask(B, weight=1.0, name="b")],
                        self_collision=False)
    res = ctrl.run(q0, max_steps=600)
    assert res.status == "local_minimum"           # neither task can be met: they rest
    p = arm.fkm(res.q_final)[:3, 3]
    np.testing.assert_allclose(p, (3 * A + B) / 4, atol=2e-4)
    # each task reports its own error, from the forward kinematics
    np.testing.assert_allclose(res.task_errors["a:position_m"][-1],
                               np.linalg.norm(arm.fkm(res.q[-1])[:3, 3] - A), atol=1e-12)
    np.testing.assert_allclose(res.task_errors["b:position_m"][-1],
                               np.linalg.norm(arm.fkm(res.q[-1])[:3, 3] - B), atol=1e-12)


def test_a_run_records_each_tasks_errors_and_every_familys_distance(scene):
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                        chest=scene.chest)
    res = ctrl.run(scene.q_start, max_steps=40)
    tip = np.array([scene.arm.fkm(q)[:3, 3] for q in res.q])
    np.testing.assert_allclose(res.task_errors["pose:position_m"],
                               np.linalg.norm(tip - scene.target[:3, 3], axis=1), atol=1e-12)
    z = np.array([scene.arm.fkm(q)[:3, 2] for q in res.q])
    ang = np.degrees(np.arccos(np.clip(z @ scene.target[:3, 2], -1, 1)))
    np.testing.assert_allclose(res.task_errors["pose:z_axis_deg"], ang, atol=1e-6)
    assert set(res.min_dist_by_family) == {"external", "chest", "self"}
    np.testing.assert_array_equal(res.min_dist_external, res.min_dist_by_family["external"])
    s = res.summary()
    assert s["final_task_errors"]["pose:position_m"] == res.task_errors["pose:position_m"][-1]
    assert s["min_dist_m"]["chest"] == pytest.approx(res.min_dist_chest.min())


class EndInsideLimits(Constraint):
    """q + dt qdot stays inside the joint limits: a row that needs the step's length."""

    name = "end inside limits"

    def __init__(self):
        self.seen = []

    def rows(self, state: StepState) -> Rows:
        self.seen.append(state.dt)
        n = state.arm.n
        lim = state.arm.joint_limits
        G = np.vstack([np.eye(n), -np.eye(n)])
        h = np.concatenate([(lim[:, 1] - state.q), (state.q - lim[:, 0])]) / state.dt
        return Rows(G, h)


def test_a_constraint_reads_the_steps_length(scene):
    arm = scene.arm
    c = EndInsideLimits()
    ctrl = QPController(arm, target=scene.target, self_collision=False, joint_limits=False,
                        extra_constraints=[c])
    res = ctrl.run(scene.q_start, dt=0.05, max_steps=30)
    assert c.seen == [0.05] * res.steps
    lim = arm.joint_limits
    Q = np.vstack([res.q, res.q_final])
    assert (Q >= lim[:, 0] - 1e-9).all() and (Q <= lim[:, 1] + 1e-9).all()
    assert ctrl.build(scene.q_start, dt=0.02).G is not None and c.seen[-1] == 0.02


def test_the_setup_lock_is_a_bound(scene):
    """lock_setup: lb = ub = 0 on the setup joints (no equality rows), and the run keeps them."""
    arm = scene.arm
    ctrl = QPController(arm, target=scene.target, obstacles=scene.walls, lock_setup=True)
    qp = ctrl.build(scene.q_start)
    setup = arm.setup_joints
    assert np.all(qp.lb[setup] == 0.0) and np.all(qp.ub[setup] == 0.0)
    assert len(qp.b) == len(arm.couplings) + len(setup)   # build() also lists them as rows
    res = ctrl.run(scene.q_start, max_steps=60)
    np.testing.assert_allclose(res.q[:, setup], np.broadcast_to(scene.q_start[setup],
                                                                 (res.steps, len(setup))),
                               atol=1e-12)


def test_bad_compositions_are_named(scene):
    arm = scene.arm
    with pytest.raises(TypeError, match="not both"):
        QPController(arm, target=scene.target, tasks=[PoseTask(scene.target)])
    with pytest.raises(ValueError, match="tasks"):
        QPController(arm, tasks=[])
    with pytest.raises(TypeError, match=r"tasks\[1\]"):
        QPController(arm, tasks=[PoseTask(scene.target), "pose"])
    with pytest.raises(ValueError, match="named 'pose'"):
        QPController(arm, tasks=[PoseTask(scene.target), PoseTask(scene.target)])
    with pytest.raises(TypeError, match=r"constraints\[0\]"):
        QPController(arm, target=scene.target, constraints=[object()])
    with pytest.raises(ValueError, match="weight"):
        PoseTask(scene.target, weight=-1.0)
    with pytest.raises(ValueError, match="gain"):
        PositionTask(scene.target, gain=float("nan"))


@pytest.mark.parametrize("blocks", [False, True])
def test_the_lazy_stacked_solve_is_the_full_problems_optimum(blocks):
    """control.stacked solves with only the rows that can matter, gathered from a predicted
    step; whatever the prediction, its answer must be the optimum of the QP with every row:
    random block-diagonal problems (three 'arms', rows on one arm or on two, equalities,
    bounds, hundreds of rows, many active) against quadprog on the dense full problem."""
    from uaibot_davinci.control.qp import solve_qp
    from uaibot_davinci.control.stacked import StackedQP
    rng = np.random.default_rng(7)
    ns = [4, 5, 3]
    off = np.cumsum([0] + ns)
    N = int(off[-1])
    for trial in range(20):
        st = StackedQP(N, capacity=8, blocks=off if blocks else None)   # (in u = T^-1 x)
        H = np.zeros((N, N))
        for k, n in enumerate(ns):
            M = rng.normal(size=(n, n))
            H[off[k]:off[k + 1], off[k]:off[k + 1]] = M @ M.T + 0.1 * np.eye(n)
        st.H[:] = H
        st.f[:] = 5 * rng.normal(size=N)
        bl, bu = st.bounds
        bl[:], bu[:] = -1.0, 1.0
        lock = int(rng.integers(N))                   # one joint held: lb = ub = 0
        bl[lock] = bu[lock] = 0.0
        st.sense[lock] = 5
        sources, G, h, A, b = [], [], [], [], []
        x0 = rng.uniform(-0.5, 0.5, N)                  # a feasible point: rows hold at x0
        x0[lock] = 0.0
        for k, n in enumerate(ns):
            m, m_eq = 60 + 10 * k, 1
            C = rng.normal(size=(m, n))
            others = list(range(k + 1, len(ns)))
            C2 = np.zeros((m, max([ns[j] for j in others], default=0)))
            row_other = np.full(m, -1, dtype=np.int64)
            hb = np.zeros(n + m)
            lb = np.concatenate([np.zeros(n), np.full(m, -1e30)])
            sense = np.zeros(n + m, dtype=np.int32)
            sense[n:n + m_eq] = 5
            for i in range(m):
                if others and i % 2:
                    o = int(rng.integers(len(others)))
                    row_other[i] = o
                    C2[i, :ns[others[o]]] = rng.normal(size=ns[others[o]])
                row = np.zeros(N)
                row[off[k]:off[k + 1]] = C[i]
                if row_other[i] >= 0:
                    j = others[row_other[i]]
                    row[off[j]:off[j + 1]] = C2[i, :ns[j]]
                hb[n + i] = row @ x0 + (0.0 if i < m_eq else rng.uniform(0.0, 1.0))
                (A if i < m_eq else G).append(row)
                (b if i < m_eq else h).append(hb[n + i])
            lb[n:n + m_eq] = hb[n:n + m_eq]
            blocks = (C2, row_other, np.array(off[k + 1:-1], dtype=np.int64),
                      np.array(ns[k + 1:], dtype=np.int64)) if others else None
            sources.append(st.source(C, hb, lb, sense, n, m, int(off[k]), blocks))
        lo, hi = np.full(N, -1.0), np.full(N, 1.0)
        lo[lock] = hi[lock] = 0.0
        full = solve_qp(H, st.f.copy(), np.array(G), np.array(h), np.array(A), np.array(b),
                        "quadprog", lo, hi)
        assert full.found
        x_pred = rng.normal(size=N) * (trial % 3)           # zero, rough and wild guesses
        sol = st.solve(sources, x_pred)
        assert sol.found
        np.testing.assert_allclose(sol.x, full.x, atol=1e-7)
        assert st.rows < sum(s.m for s in sources)         # it did leave rows out
        # the same rows as one source of rows of several arms (each row on its own arm's
        # columns, as a cart's collision rows come), in a shuffled order
        merged = [(k, i) for k, s in enumerate(sources) for i in range(s.m)]
        merged = [merged[i] for i in rng.permutation(len(merged))]
        M_all, n_max = len(merged), max(ns)
        C_all, C2_all = np.zeros((M_all, n_max)), np.zeros((M_all, n_max))
        arm_of, other_of = np.zeros(M_all, dtype=np.int64), np.full(M_all, -1, dtype=np.int64)
        bu_all, bl_all = np.zeros(M_all), np.zeros(M_all)
        se_all = np.zeros(M_all, dtype=np.int32)
        for r, (k, i) in enumerate(merged):
            s = sources[k]
            C_all[r, :ns[k]], arm_of[r] = s.C[i], k
            if s.C2.shape[1] and s.row_other[i] >= 0:
                j = k + 1 + int(s.row_other[i])
                C2_all[r, :ns[j]], other_of[r] = s.C2[i, :ns[j]], j
            bu_all[r], bl_all[r], se_all[r] = s.bu[s.off + i], s.bl[s.off + i], s.sense[s.off + i]
        one = st.source(C_all, bu_all, bl_all, se_all, 0, M_all, 0,
                        (C2_all, other_of, np.array(off[:-1], dtype=np.int64),
                         np.array(ns, dtype=np.int64)), row_arm=arm_of,
                        keys=(rng.permutation(M_all), N, M_all))
        np.testing.assert_allclose(st.solve([one], x_pred).x, full.x, atol=1e-7)
        # warm-started from the last solve's active rows (by key), and from a wrong guess
        np.testing.assert_allclose(st.solve([one], x_pred).x, full.x, atol=1e-7)
        if blocks:
            assert st._n_last >= 1                        # (it did record a working set)
            st._side[:] = rng.integers(0, 3, size=st._side.shape[0])
            np.testing.assert_allclose(st.solve([one], x_pred).x, full.x, atol=1e-7)
        assert np.sum(np.array(G) @ sol.x >= np.array(h) - 1e-8) >= 1


def test_the_multi_arm_build_holds_every_row_and_its_optimum_is_the_step():
    """MultiArmController.build(qs) gives the stacked QP with every row (hundreds, arm-to-arm
    rows on both arms' columns); solved by another backend (quadprog) it gives the step a
    controller with that backend takes (the lazy daqp solve is checked above)."""
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    kw = dict(obstacles=sc.obstacles, chest=sc.chest, arm_pairs_excluded=cart.arm_pairs_excluded,
              guarantee=False)
    ctrl = ud.MultiArmController(cart.arms, sc.targets, **kw)
    res = ctrl.run(sc.q_start, max_steps=60)
    qs = [r.q[-1] for r in res.runs]
    qp = ctrl.build(qs)
    assert qp.G.shape[1] == ctrl.n == sum(a.n for a in cart.arms) and qp.G.shape[0] > 300
    off = np.cumsum([0] + [a.n for a in cart.arms])
    two = [i for i in range(qp.G.shape[0])
           if sum(np.abs(qp.G[i, off[k]:off[k + 1]]).max() > 0 for k in range(4)) == 2]
    assert len(two) > 20                                 # arm-to-arm rows span two arms
    # both from a fresh start at qs (witness points of parallel faces are not unique: the
    # rows depend on where the projections start)
    qp = ud.MultiArmController(cart.arms, sc.targets, **kw).build(qs)
    other = ud.MultiArmController(cart.arms, sc.targets, solver="quadprog", **kw)
    x = np.concatenate(other.step(qs)["qdot"])
    assert (qp.G @ x <= qp.h + 1e-6).all() and np.abs(qp.A @ x - qp.b).max() < 1e-8


def test_the_fused_cart_build_writes_each_arms_own_qp():
    """When every arm is the common case, one compiled call writes all arms' objectives,
    bounds and equalities (control.cart_objective); its stacked QP must be, number for
    number, the one the arms' own controllers write, along a run (pose tasks, an arm without
    a task, limits, speeds, couplings), and its runs the same; several tasks on an arm or a
    moving target keep each arm's own path."""
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    kw = dict(obstacles=sc.obstacles, chest=sc.chest, arm_pairs_excluded=cart.arm_pairs_excluded)
    fused = ud.MultiArmController(cart.arms, sc.targets, **kw)
    own = ud.MultiArmController(cart.arms, sc.targets, **kw)
    assert fused.fused is not None
    own.fused = None                                  # each arm's controller writes its own
    res = fused.run(sc.q_start, max_steps=40)
    for t in (0, 17, 39):
        qs = [r.q[t] for r in res.runs]
        a, b = fused.build(qs), own.build(qs)
        # (G, h: the collision rows, measured by the cart in both, each from its own warm
        # start, are not what differs)
        for name in ("H", "f", "A", "b", "lb", "ub", "r"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert a.G.shape == b.G.shape
    stepped = [ud.MultiArmController(cart.arms, sc.targets, **kw) for _ in range(2)]
    stepped[1].fused = None
    outs = [c.run(sc.q_start, max_steps=25) for c in stepped]
    for ra, rb in zip(outs[0].runs, outs[1].runs):
        np.testing.assert_allclose(ra.q, rb.q, atol=1e-9)
    # a target and a joint limit edited in place between steps are seen by both paths
    targets = [c.controllers[0].tasks[0].target for c in (fused, own)]
    saved = [t.copy() for t in targets] + [cart.arms[1].joint_limits.copy()]
    try:
        for t, t0 in zip(targets, saved):
            t[2, 3] = t0[2, 3] - 0.02
        cart.arms[1].joint_limits[6, 1] = float(res.runs[1].q[-1][6]) + 0.01
        qs = [r.q[-1] for r in res.runs]
        a, b = fused.build(qs), own.build(qs)
        for name in ("H", "f", "lb", "ub", "r"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    finally:
        for t, t0 in zip(targets, saved):
            t[...] = t0
        cart.arms[1].joint_limits[...] = saved[-1]
    # several tasks on an arm, or a moving target: each arm's controller writes its own
    two = [PoseTask(sc.targets[1]), PositionTask(sc.targets[1][:3, 3], name="tip")]
    assert ud.MultiArmController(cart.arms, [sc.targets[0], two] + list(sc.targets[2:]),
                                 **kw).fused is None
    path = np.stack([sc.targets[0]] * 3)
    assert ud.MultiArmController(cart.arms, [path] + list(sc.targets[1:]), **kw).fused is None


def test_figures_and_comparisons_read_each_tasks_errors(scene):
    """With two tasks r is their values stacked: the task figure plots each task's recorded
    errors (lengths and angles on their own axes), not r as if it were one pose."""
    arm = scene.arm
    tip = arm.fkm(scene.q_start)
    tip[:3, 3] += [0.01, 0.0, -0.01]
    ctrl = QPController(arm, tasks=[PoseTask(scene.target), PositionTask(tip, weight=0.2,
                                                                         name="tip")])
    res = ctrl.run(scene.q_start, max_steps=30)
    fig = res.figures()["task_error"]
    names = [tr.name for tr in fig.data]
    assert names == ["pose:position_m (m)", "tip:position_m (m)", "pose:x_axis_deg (deg)",
                     "pose:y_axis_deg (deg)", "pose:z_axis_deg (deg)"]
    np.testing.assert_allclose(fig.data[1].y, np.linalg.norm(
        np.array([arm.fkm(q)[:3, 3] for q in res.q]) - tip[:3, 3], axis=1), atol=1e-12)
    row = ud.analysis.comparison_rows({"two tasks": res})[0]
    assert row["final_position_error_m"] == pytest.approx(res.task_errors["pose:position_m"][-1])
    cmp = ud.analysis.comparison_figures({"two tasks": res})["task_error"]
    np.testing.assert_allclose(cmp.data[0].y, res.task_errors["pose:position_m"])


def test_a_tasks_error_series_is_its_errors_row_by_row(scene, rng):
    """A run records each task's errors for all its steps at once (``Task.error_series``);
    they must be the per-step ``errors`` (and the default's), with exact angles at the
    arccos's edges (r_i = 0 and 2)."""
    class Norm(PositionTask):          # the base class's generic series over its errors
        error_series = Task.error_series
    R6 = rng.normal(scale=0.5, size=(40, 6))
    R6[0, 3:] = [0.0, 2.0, 1.0]
    R3 = rng.normal(size=(40, 3))
    for task, R in ((PoseTask(scene.target), R6), (PositionTask(scene.target), R3),
                    (Norm(scene.target), R3)):
        series = task.error_series(R)
        for t, r in enumerate(R):
            for k, v in task.errors(r).items():
                assert series[k][t] == pytest.approx(v, rel=1e-12, abs=1e-12), (k, t)
        assert set(series) == set(task.errors(R[0]))
        assert all(v.shape == (0,) for v in task.error_series(R[:0]).values())


def test_an_arm_of_the_multi_arm_controller_takes_a_list_of_tasks(scene):
    """targets[i] may be a list of tasks: with one arm the multi-arm controller then takes the
    steps of QPController(tasks=...) (guarantee on in both)."""
    arm = scene.arm
    tip = arm.fkm(scene.q_start)
    tip[:3, 3] += [0.01, 0.01, 0.0]
    make = lambda: [PoseTask(scene.target), PositionTask(tip, weight=0.3, name="tip")]
    a = QPController(arm, tasks=make(), obstacles=scene.walls, chest=scene.chest).run(
        scene.q_start, max_steps=80)
    b = ud.MultiArmController([arm], [make()], obstacles=scene.walls, chest=scene.chest).run(
        [scene.q_start], max_steps=80)
    assert b.steps == a.steps
    np.testing.assert_allclose(b.runs[0].q, a.q, atol=1e-9)
    assert set(b.runs[0].task_errors) == set(a.task_errors)
    with pytest.raises(TypeError, match="tasks"):
        ud.MultiArmController([arm], [None], tasks=make())


def test_a_multi_arm_step_is_a_result_object_with_short_repr():
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    ctrl = ud.MultiArmController(cart.arms, sc.targets, obstacles=sc.obstacles, chest=sc.chest,
                                 arm_pairs_excluded=cart.arm_pairs_excluded)
    out = ctrl.step(sc.q_start, dt=0.03)
    assert isinstance(out, ud.MultiStepResult) and out.found and out["found"]
    assert [v.shape for v in out.qdot] == [(a.n,) for a in cart.arms]
    assert set(out.pair_min) == {(i, j) for i in range(4) for j in range(i + 1, 4)}
    # each pair of arms' closest distance, from an independent engine call
    d01 = cart.arms[0].compute_dist_arm(cart.arms[1], sc.q_start[0], sc.q_start[1],
                                        max_dist=0.25, tol=1e-10)
    keep = ~((d01.link == 0) & (d01.obstacle_link == 0))
    assert out.pair_min[(0, 1)] == pytest.approx(d01.dist[keep].min(), abs=1e-6)
    assert len(repr(out)) < 300 and "rows" in repr(out)
    with pytest.raises(ValueError, match="one configuration per arm"):
        ctrl.step(sc.q_start[:3])
    with pytest.raises(ValueError, match="t"):
        ctrl.step(sc.q_start, t=float("nan"))


def test_a_multi_arm_step_measures_each_arm_and_each_pair_of_arms_once(monkeypatch):
    """One compiled distance call per step for the whole cart (each arm's engine: its walls,
    chest, itself and the arms after it, so each pair of arms once), no engine called on its
    own, and each arm's kinematics once: the check's measurement at the step's end is the
    next step's rows and frames."""
    from uaibot_davinci.robots.cart_rows import CartRows
    from uaibot_davinci.robots.distance_rows import DistanceEngine
    from uaibot_davinci.robots.chain import DHChain
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    ctrl = ud.MultiArmController(cart.arms, sc.targets, obstacles=sc.obstacles, chest=sc.chest,
                                 arm_pairs_excluded=cart.arm_pairs_excluded)
    res = ctrl.run(sc.q_start, max_steps=3)                  # warm: the first step measures
    calls = {"run": [], "cart": 0, "fk": 0}
    real_run, real_cart, real_frames = DistanceEngine._run, CartRows.compute, DHChain.frames

    def run(self, *a, **k):
        calls["run"].append(self.arm.name)
        return real_run(self, *a, **k)

    def cart_compute(self, *a, **k):
        calls["cart"] += 1
        return real_cart(self, *a, **k)

    def frames(self, q):
        calls["fk"] += 1
        return real_frames(self, q)

    monkeypatch.setattr(DistanceEngine, "_run", run)
    monkeypatch.setattr(CartRows, "compute", cart_compute)
    monkeypatch.setattr(DHChain, "frames", frames)
    qs = [r.q_final for r in res.runs]
    n_steps = 20
    for k in range(n_steps):
        out = ctrl.step(qs, dt=0.03, t=(3 + k) * 0.03)
        assert out.alpha == 1.0 and out.added == 0           # (no correction in these steps)
        qs = [q + 0.03 * v for q, v in zip(qs, out.qdot)]
    assert calls["cart"] == n_steps and calls["run"] == []
    assert calls["fk"] == 0                  # every frame computed inside the distance calls
    fams = {f.name for f in ctrl.controllers[0].distances.families}
    assert {"arm:arm1", "arm:arm2", "arm:arm3"} <= fams      # arm 0 measures the arms after it
    assert not any(f.startswith("arm:") for f in
                   (g.name for g in ctrl.controllers[3].distances.families))


def test_the_multi_arm_guarantee_adds_rows_for_pairs_of_arms_and_keeps_them_apart():
    """With arm-to-arm rows only within 2 cm (mu_auto = 0.02) and long steps (dt = 0.2 s) the
    step's own rows miss approaches the check then finds: rows are added (with both arms'
    blocks) and solved again, or the step shortened. Every configuration keeps the pair of
    arms at >= d_safe (certified lower bounds, an engine of its own at a tight tolerance)."""
    cart = ud.create_davinci()
    a1, a2 = cart.arms[1], cart.arms[2]
    ctrl = ud.MultiArmController([a1, a2], [a2.fkm(a2.q0), None], chest=cart.chest,
                                 arm_pairs_excluded=cart.arm_pairs_excluded, mu_auto=0.02)
    qs, added, by_rows, Q = [a1.q0, a2.q0], 0, 0, []
    for k in range(80):
        Q.append(qs)
        out = ctrl.step(qs, dt=0.2, t=0.2 * k)
        added += out.added
        by_rows += out.added > 0 and out.alpha == 1.0     # the added rows alone sufficed
        qs = [q + 0.2 * v for q, v in zip(qs, out.qdot)]
    Q.append(qs)
    assert added > 0 and by_rows > 0
    # the added rows of a pair of arms are -[J_1, J_2] of that pair at the step's end
    seen = []
    real_check, real_added = ctrl._check, ctrl._added_rows

    def check(q_next, *step):
        seen.append([q.copy() for q in q_next])
        return real_check(q_next, *step)

    def added_rows(x, dt, parts, check):
        G, h = real_added(x, dt, parts, check)
        q1, q2 = seen[-1]
        ref = a1.compute_dist_arm(a2, q1, q2, exclude=cart.arm_pairs_excluded)
        both = np.flatnonzero((np.abs(G[:, :a1.n]).sum(1) > 0) & (np.abs(G[:, a1.n:]).sum(1) > 0))
        ref_rows = -np.hstack([ref.jac, ref.jac_other[:, :a2.n]])
        for i in both:
            j = int(np.argmin(np.abs(ref_rows - G[i]).sum(1)))
            # (to 1e-4: near parallel faces the witness points are not unique, and a fresh
            # engine may settle on another valid pair of them than the warm-started one)
            np.testing.assert_allclose(G[i, :a1.n], ref_rows[j, :a1.n], atol=1e-4)
            np.testing.assert_allclose(G[i, a1.n:], ref_rows[j, a1.n:], atol=1e-4)
        two_block.append(len(both))
        return G, h

    two_block: list = []
    ctrl._check, ctrl._added_rows = check, added_rows       # the same run again, watched
    qs = [a1.q0, a2.q0]
    for k in range(80):
        out = ctrl.step(qs, dt=0.2, t=0.2 * k)
        qs = [q + 0.2 * v for q, v in zip(qs, out.qdot)]
    assert sum(two_block) > 0
    low = [np.min(np.where(r.intersecting, r.dist, r.dist - r.gap))
           for r in (a1.compute_dist_arm(a2, q1, q2, tol=1e-10,
                                         exclude=cart.arm_pairs_excluded) for q1, q2 in Q)]
    assert min(low) >= 0.01 - 1e-4
