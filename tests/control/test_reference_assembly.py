"""The step's QP written plainly (``control.reference.build_qp``) against the compiled path,
family by family: the objective of a pose task (one compiled call), of several tasks and
of a posture task, the joint and speed limits and the setup lock (simple bounds), the
couplings (equality rows), each collision family (the distance kernel's rows), a user's
family; the thesis's comparison run without collision rows, step by step; and the cart's
fused build, arm by arm. Families reach the compiled path by what they declare
(``Constraint.compiled_family``), so a subclass keeps it."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import (CollisionRows, CouplingRows, JointLimitRows, PoseTask,
                                    PositionTask, PostureTask, QPController, Rows,
                                    SetupLockRows, VelocityLimits, build_qp)
from uaibot_davinci.analysis import min_distance
from uaibot_davinci.control.constraints import StepState
from uaibot_davinci.control.qp import solve_qp
from uaibot_davinci.robots.distance_rows import SelfPairs, StaticObstacles


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def _q(scene, k=0):
    """The thesis start, moved a little (k: which move), so no row is trivially zero."""
    rng = np.random.default_rng(7 + k)
    return scene.q_start + 0.02 * rng.standard_normal(scene.arm.n)


def _bounds(rows: Rows, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of +-unit vectors (G qdot <= h, or = h) as the bounds lb <= qdot <= ub they say."""
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    for g, h in zip(rows.G, rows.h):
        (i,) = np.flatnonzero(g)
        if g[i] > 0 or rows.equality:
            ub[i] = min(ub[i], h / g[i])
        if g[i] < 0 or rows.equality:
            lb[i] = max(lb[i], h / g[i])
    return lb, ub


def _compiled_and_reference(ctrl, q):
    qp = ctrl.build(q, dt=0.03)
    ref = build_qp(qp.state, ctrl.tasks, ctrl.constraints, ctrl.K, ctrl.damping)
    return qp, ref


def test_the_pose_tasks_compiled_objective_is_the_plain_one(scene):
    ctrl = QPController(scene.arm, tasks=[PoseTask(scene.target)], constraints=[])
    assert ctrl.fast.python == []
    qp, ref = _compiled_and_reference(ctrl, _q(scene))
    np.testing.assert_allclose(qp.H, ref.H, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qp.f, ref.f, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qp.r, ref.r, atol=1e-14)
    assert qp.G is None and ref.G is None


def test_several_tasks_and_a_posture_task_sum_as_written(scene):
    arm = scene.arm
    tasks = [PoseTask(scene.target, gain=1.5, weight=2.0),
             PositionTask(scene.target[:3, 3] + 0.01, weight=0.5, name="tip"),
             PostureTask(arm.q0, weight=0.1, joints=[0, 2, 4])]
    ctrl = QPController(arm, tasks=tasks, constraints=[], K=3.0, damping=2e-3)
    qp, ref = _compiled_and_reference(ctrl, _q(scene, 1))
    np.testing.assert_allclose(qp.H, ref.H, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qp.f, ref.f, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qp.r, ref.r, atol=1e-14)


@pytest.mark.parametrize("family", [JointLimitRows(0.7), VelocityLimits(), SetupLockRows()],
                         ids=lambda c: c.name)
def test_a_bound_familys_compiled_bounds_are_its_rows(scene, family):
    """The compiled path writes these as simple bounds (no rows); they are the bounds the
    family's own rows state."""
    arm = scene.arm
    ctrl = QPController(arm, tasks=[PoseTask(scene.target)], constraints=[family])
    assert ctrl.fast.python == [] and family.compiled_family() == family.compiled
    q = _q(scene, 2)
    q[0] = arm.joint_limits[0, 1] + 0.01                 # one joint beyond its limit
    qp, ref = _compiled_and_reference(ctrl, q)
    rows = family.rows(qp.state)
    lb, ub = _bounds(rows, arm.n)
    np.testing.assert_allclose(qp.lb, lb, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(qp.ub, ub, rtol=1e-13, atol=1e-15)
    # and the reference stacks exactly those rows
    M, m = (ref.A, ref.b) if rows.equality else (ref.G, ref.h)
    np.testing.assert_array_equal(M, rows.G)
    np.testing.assert_array_equal(m, rows.h)


def test_the_couplings_compiled_equalities_are_its_rows(scene):
    arm = scene.arm
    ctrl = QPController(arm, tasks=[PoseTask(scene.target)], constraints=[CouplingRows(0.3)])
    ctrl.reset(scene.q_start)
    qp, ref = _compiled_and_reference(ctrl, _q(scene, 3))
    assert len(arm.couplings) and ref.A.shape[0] == len(arm.couplings)
    np.testing.assert_allclose(qp.A, ref.A, atol=1e-15)
    np.testing.assert_allclose(qp.b, ref.b, rtol=1e-12, atol=1e-15)
    assert np.abs(ref.b).max() > 0                        # the drift is not zero here


@pytest.mark.parametrize("which", ["external", "chest", "self"])
def test_each_collision_familys_kernel_rows_are_its_rows(scene, which):
    arm = scene.arm
    fam = {"external": lambda: StaticObstacles(scene.walls, 0.5, name="external"),
           "chest": lambda: StaticObstacles(scene.chest, 0.5, exclude=arm.chest_excluded,
                                            name="chest"),
           "self": lambda: SelfPairs(0.25)}[which]()
    rows = CollisionRows(fam, 0.4, 0.012)
    ctrl = QPController(arm, tasks=[PoseTask(scene.target)], constraints=[rows])
    assert ctrl.fast.kernel_collision == [rows] and ctrl.fast.python == []
    qp, ref = _compiled_and_reference(ctrl, _q(scene, 4))
    assert ref.G is not None and len(ref.h) > 0
    np.testing.assert_allclose(qp.G, ref.G, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(qp.h, ref.h, rtol=1e-12, atol=1e-14)


def test_the_thesis_qp_is_the_plain_one_with_bounds_as_rows(scene):
    """All of the thesis's families at once: the reference's rows are the compiled rows plus
    the bound families' rows (``build`` appends those after the compiled ones)."""
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                        chest=scene.chest, lock_setup=True)
    ctrl.reset(scene.q_start)
    qp, ref = _compiled_and_reference(ctrl, _q(scene, 5))
    np.testing.assert_allclose(qp.H, ref.H, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qp.f, ref.f, rtol=1e-12, atol=1e-12)

    def key(G, h):
        M = np.column_stack([G, h])
        return M[np.lexsort(M.T[::-1])]
    np.testing.assert_allclose(key(qp.G, qp.h), key(ref.G, ref.h), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(key(qp.A, qp.b), key(ref.A, ref.b), rtol=1e-12, atol=1e-14)


class _SameLimits(JointLimitRows):
    """A subclass that keeps the rows: the compiled path still writes it."""


class _OwnLimits(JointLimitRows):
    """A subclass with its own rows: stacked from them."""

    def rows(self, state):
        out = super().rows(state)
        return Rows(out.G, 0.5 * out.h)


def test_a_subclass_keeps_the_fast_path_unless_it_redefines_rows(scene):
    same = QPController(scene.arm, tasks=[PoseTask(scene.target)], constraints=[_SameLimits()])
    assert same.fast.limits is same.constraints[0] and same.fast.python == []
    own = QPController(scene.arm, tasks=[PoseTask(scene.target)], constraints=[_OwnLimits()])
    assert own.fast.limits is None and own.fast.python == own.constraints
    q = _q(scene, 6)
    qp, ref = _compiled_and_reference(own, q)              # stacked as its rows say
    np.testing.assert_allclose(qp.G, ref.G, atol=0)
    np.testing.assert_allclose(qp.h, ref.h, atol=0)
    assert qp.lb is None

    class _NotCompiled(JointLimitRows):
        compiled = None
    off = QPController(scene.arm, tasks=[PoseTask(scene.target)], constraints=[_NotCompiled()])
    assert off.fast.python == off.constraints


def test_a_collision_family_given_by_name_is_stacked_from_its_rows(scene):
    rows = CollisionRows("self", 0.5, 0.01)
    ctrl = QPController(scene.arm, tasks=[PoseTask(scene.target)], constraints=[rows])
    assert rows.compiled_family() is None and ctrl.fast.python == [rows]
    qp, ref = _compiled_and_reference(ctrl, _q(scene, 7))
    np.testing.assert_allclose(qp.G, ref.G, atol=0)
    np.testing.assert_allclose(qp.h, ref.h, atol=0)


def test_the_carts_fused_build_is_each_arms_plain_qp():
    """The cart's one-call build (``control.cart_objective``): each arm's block of H and f,
    and its simple bounds, are that arm's plain QP."""
    sc = ud.scenes.four_arms()
    multi = ud.MultiArmController(sc.davinci.arms, sc.targets, obstacles=sc.obstacles,
                                  chest=sc.chest)
    assert multi.fused is not None                      # (the cart's fused path is on)
    qs = [q + 0.01 for q in sc.q_start]
    qp = multi.build(qs, dt=0.03)
    col = 0
    for c, q in zip(multi.controllers, qs):
        n = c.arm.n
        one = c.build(q, dt=0.03)
        ref = build_qp(one.state, c.tasks, c.constraints, c.K, c.damping)
        np.testing.assert_allclose(qp.H[col:col + n, col:col + n], ref.H, rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(qp.f[col:col + n], ref.f, rtol=1e-12, atol=1e-12)
        for fam in (c.fast.limits, c.fast.speeds):
            lb, ub = _bounds(fam.rows(one.state), n)
            assert np.all(qp.lb[col:col + n] >= lb - 1e-13)
            assert np.all(qp.ub[col:col + n] <= ub + 1e-13)
        np.testing.assert_allclose(qp.lb[col:col + n], one.lb, atol=1e-15)
        np.testing.assert_allclose(qp.ub[col:col + n], one.ub, atol=1e-15)
        col += n


def _comparison_run(scene):
    """The thesis's comparison run: joint limits, speed limits and couplings, no collision
    rows (the walls, the chest and the arm itself still measured, and reported)."""
    return QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                        chest=scene.chest, external=False, chest_rows=False,
                        self_collision=False)


def test_the_run_without_collision_rows_takes_the_compiled_path(scene):
    ctrl = _comparison_run(scene)
    assert not ctrl.collision_on and ctrl.fast.kernel_collision == []
    assert ctrl.fast.python == []                         # nothing stacked from rows()
    assert ctrl.fast.limits is not None and ctrl.fast.coupling is not None
    assert ctrl.fast.speeds is not None


def test_the_run_without_collision_rows_steps_as_the_plain_qp_says(scene):
    """Every step of the comparison run (its build taking the distances measured at the
    previous step's end) is the plain QP's solution at that step's q, and the distances it
    reports are the true ones (every wall pair, unpruned)."""
    arm, dt = scene.arm, 0.03
    ctrl = _comparison_run(scene)
    res = ctrl.run(scene.q_start, dt=dt, max_steps=40)
    assert res.steps == 40 and set(res.rows_by_family) == {"joint_limits",
                                                           "velocity_limits", "coupling"}
    for k in range(res.steps):
        q = res.q[k]
        state = StepState(arm, q, arm.frames(q), scene.q_start, {}, dt, k * dt)
        ref = build_qp(state, ctrl.tasks, ctrl.constraints, ctrl.K, ctrl.damping)
        sol = solve_qp(ref.H, ref.f, ref.G, ref.h, ref.A, ref.b, "daqp")
        assert sol.found
        np.testing.assert_allclose(res.qdot[k], sol.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.r[k], ref.r, rtol=0, atol=1e-14)
        if k + 1 < res.steps:
            np.testing.assert_array_equal(res.q[k + 1], q + res.qdot[k] * dt)
    near = np.isfinite(res.min_dist_by_family["external"])
    assert near.any()
    d_true = min_distance(arm, scene.walls, res.q[near])
    np.testing.assert_allclose(res.min_dist_by_family["external"][near], d_true, atol=1e-6)
