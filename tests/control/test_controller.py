"""The QP controller: task Jacobians, constraint rows on hand-made cases, failure handling."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import (CollisionRows, CouplingRows, JointLimitRows, PoseTask,
                                    PositionTask, QPController, Rows, SetupLockRows, StepState)
from uaibot_davinci.robots import Coupling, LinkGeometry, Manipulator


@pytest.fixture(scope="module")
def davinci():
    return ud.create_davinci()


def fd(fun, q, h=1e-6):
    return np.stack([(fun(q + h * e) - fun(q - h * e)) / (2 * h) for e in np.eye(len(q))], -1)


@pytest.mark.parametrize("arm_index", [0, 1, 3])
def test_pose_task_jacobian_equals_finite_difference(davinci, rng, arm_index):
    arm = davinci.arms[arm_index]
    for _ in range(3):
        q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1])
        target = ud.trn(rng.normal(size=3)) @ ud.rotz(rng.uniform(-3, 3)) @ ud.rotx(rng.uniform(-3, 3))
        for task in (PoseTask(target), PositionTask(target)):
            np.testing.assert_allclose(task.jacobian(arm, q), fd(lambda x: task.value(arm, x), q),
                                       atol=1e-6)


def test_pose_task_value_is_the_thesis_function(davinci):
    arm = davinci.arms[1]
    q = arm.q0
    T = arm.fkm(q)
    target = T @ ud.rotx(0.3) @ ud.trn([0.01, -0.02, 0.03])
    r = PoseTask(target).value(arm, q)
    np.testing.assert_allclose(r[:3], T[:3, 3] - target[:3, 3], atol=1e-15)
    # the x axes agree (rotation about x), y and z differ by 0.3 rad
    np.testing.assert_allclose(r[3:], [0, 1 - np.cos(0.3), 1 - np.cos(0.3)], atol=1e-12)
    assert not PoseTask(target).converged(r)
    assert PoseTask(T).converged(PoseTask(T).value(arm, q))


def slider(limits=(-1.0, 1.0)):
    """A one-joint prismatic arm along world x carrying a ball of radius 0.1 at its tip."""
    return Manipulator([0.0], [0.0], [np.pi / 2], [0.0], "P", htm=ud.roty(np.pi / 2),
                       joint_limits=[limits], links=[LinkGeometry([ud.Ball(radius=0.1)], [])])


def state(arm, q, q_ref=None, distances=None):
    q = np.asarray(q, dtype=float)
    return StepState(arm, q, arm.frames(q), q if q_ref is None else np.asarray(q_ref, float),
                     distances or {})


def test_joint_limit_rows():
    arm = slider((-0.5, 0.8))
    rows = JointLimitRows(xi=2.0).rows(state(arm, [0.3]))
    np.testing.assert_allclose(rows.G, [[1.0], [-1.0]])
    np.testing.assert_allclose(rows.h, [2.0 * (0.8 - 0.3), -2.0 * (-0.5 - 0.3)])
    assert not rows.equality


def test_joint_limit_rows_follow_a_change_of_limits():
    arm = slider((-0.5, 0.8))
    fam = JointLimitRows(xi=1.0)
    fam.rows(state(arm, [0.3]))
    arm.joint_limits[0, 1] = 0.4                   # edited in place between two steps
    np.testing.assert_allclose(fam.rows(state(arm, [0.3])).h, [0.4 - 0.3, 0.3 + 0.5])
    arm.joint_limits = np.array([[-np.inf, 0.6]])  # replaced: the lower row disappears
    rows = fam.rows(state(arm, [0.3]))
    np.testing.assert_allclose(rows.G, [[1.0]])
    np.testing.assert_allclose(rows.h, [0.6 - 0.3])


def test_collision_rows_slow_the_approach():
    arm = slider()
    wall = ud.Box(ud.trn([1.0, 0, 0]), 0.1, 1.0, 1.0)          # its face at x = 0.95
    q = np.array([0.2])
    d = arm.compute_dist([wall], q)
    np.testing.assert_allclose(d.dist, [0.95 - 0.2 - 0.1], atol=1e-9)
    np.testing.assert_allclose(d.jac, [[-1.0]], atol=1e-9)   # moving +x closes the gap
    rows = CollisionRows("external", eta=0.5, d_safe=0.01).rows(state(arm, q, distances={"external": d}))
    # -J qdot <= eta (d - d_safe)  ->  qdot <= 0.5 (0.65 - 0.01)
    np.testing.assert_allclose(rows.G, [[1.0]], atol=1e-9)
    np.testing.assert_allclose(rows.h, [0.5 * (0.65 - 0.01)], atol=1e-9)
    # the controller obeys it: a target beyond the wall is approached no faster than the row allows
    # (mu = 1 m: at the thesis's 0.5 m this pair, 0.65 m apart, would be pruned: no row yet)
    ctrl = QPController(arm, task=PositionTask([2.0, 0, 0]), obstacles=[wall], self_collision=False,
                        K=10.0, mu=1.0)
    res = ctrl.step(q)
    assert res.found and res.qdot[0] == pytest.approx(0.32, abs=1e-6)
    run = ctrl.run(q, dt=0.03, max_steps=1000)
    assert run.min_dist_external.min() >= 0.01 - 1e-4       # d_safe kept
    # blocked by the wall: the gap to d_safe closes like exp(-eta t), the velocity vanishes
    # with the task undone -> a local minimum, well before the step cap
    assert run.status == "local_minimum" and run.steps < 1000
    # it stops when the last 2 s (progress_window) improved the task error by less than
    # 0.1 % (progress_tol): the gap g to d_safe closes like exp(-eta t), so over the window
    # the error drops by g (1 - exp(-2 eta)); the run ends once that is below 1e-3 |r|
    assert run.end_reason == "no progress"
    err = np.linalg.norm(run.r[-1])
    bound = 1e-3 * err / (1.0 - np.exp(-0.5 * 2.0))
    gap = run.min_dist_external[-1] - 0.01
    assert 0.0 <= gap <= bound and gap > 0.2 * bound


def three_joint_coupled():
    return Manipulator([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.3, 0.3, 0.3], "RRR",
                       joint_roles=["setup", "active", "coupled"], couplings=[Coupling(2, 1, 1.0)])


def test_coupling_rows_are_equalities():
    arm = three_joint_coupled()
    q_ref = np.array([0.0, 0.1, 0.4])
    q = np.array([0.2, 0.5, 0.6])                            # drifted: e = 0.1 - 0.3 = -0.2
    rows = CouplingRows(sigma=0.2).rows(state(arm, q, q_ref))
    assert rows.equality
    np.testing.assert_allclose(rows.G, [[0.0, -1.0, 1.0]])
    np.testing.assert_allclose(rows.h, [-0.2 * ((0.6 - 0.5) - (0.4 - 0.1))])
    lock = SetupLockRows().rows(state(arm, q))
    np.testing.assert_allclose(lock.G, [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(lock.h, [0.0])


def test_coupled_and_locked_joints_are_obeyed_by_the_controller():
    arm = three_joint_coupled()
    q0 = np.array([0.1, 0.2, -0.3])
    target = arm.fkm(np.array([0.1, 0.9, 0.4]))
    ctrl = QPController(arm, task=PositionTask(target), self_collision=False, lock_setup=True)
    run = ctrl.run(q0, max_steps=300)
    np.testing.assert_allclose(run.q[:, 0], 0.1)              # the setup joint never moved
    assert np.abs(run.coupling_error).max() < 1e-9


def test_infeasible_problem_ends_in_solver_failed(davinci):
    arm = davinci.arms[1]

    class Impossible(JointLimitRows):
        name = "impossible"

        def rows(self, st):
            G = np.zeros((2, arm.n))
            G[0, 0], G[1, 0] = 1.0, -1.0
            return Rows(G, np.array([-1.0, -1.0]))          # qdot_0 <= -1 and qdot_0 >= 1

    for solver in ("cvxopt", "daqp"):
        ctrl = QPController(arm, target=arm.fkm(arm.q0) @ ud.trn([0, 0, 0.1]), solver=solver,
                            extra_constraints=[Impossible()])
        res = ctrl.run(arm.q0, max_steps=50)
        assert res.status == "solver_failed" and res.steps == 1
        np.testing.assert_array_equal(res.qdot[-1], np.zeros(arm.n))
        np.testing.assert_array_equal(res.q_final, arm.q0)


def test_bad_arguments_are_named(davinci):
    arm = davinci.arms[1]
    with pytest.raises(ValueError, match="target"):
        QPController(arm)
    with pytest.raises(ValueError, match="solver"):
        QPController(arm, target=np.eye(4), solver="no-such-solver")
    with pytest.raises(ValueError, match=r"q must have shape \(9,\)"):
        QPController(arm, target=np.eye(4)).step(np.zeros(3))
    with pytest.raises(ValueError, match="target"):
        PoseTask(np.ones((4, 4)))


def test_run_result_shows_a_summary_in_jupyter(davinci):
    arm = davinci.arms[1]
    res = QPController(arm, target=arm.fkm(arm.q0) @ ud.trn([0, 0, 0.05])).run(arm.q0, max_steps=300)
    html = res._repr_html_()
    assert res.status in html and f"<td style='text-align:left'>{res.steps}</td>" in html


def test_arm_to_arm_rows_keep_two_arms_apart(davinci):
    """Arm 1 reaching for arm 2's tool tip: with arm-to-arm rows it stops d_safe away; without
    them it gets there, through arm 2 (the thesis could not compute this distance)."""
    a1, a2 = davinci.arms[1], davinci.arms[2]
    target = a2.fkm(a2.q0)
    for rows in (True, False):
        ctrl = QPController(a1, task=PositionTask(target), other_arms=[a2], arm_rows=rows)
        run = ctrl.run(a1.q0, max_steps=400)
        d = np.array([a1.compute_dist_arm(a2, q, a2.q0).min_dist for q in run.q])
        if rows:
            assert "arm:arm2" in run.rows_by_family and run.rows_by_family["arm:arm2"].max() > 0
            assert run.status != "converged" and d.min() >= 0.01 - 1e-3
        else:
            assert run.status == "converged" and d.min() < -0.01          # into arm 2


def test_solver_status_is_what_the_backend_reported(davinci):
    arm = davinci.arms[1]
    target = arm.fkm(arm.q0) @ ud.trn([0, 0, 0.05])
    cvx = QPController(arm, target=target, solver="cvxopt").run(arm.q0, max_steps=3)
    assert cvx.solver_status == ["optimal"] * 3          # cvxopt's own word
    dq = QPController(arm, target=target, solver="daqp").run(arm.q0, max_steps=3)
    assert dq.solver_status == ["optimal"] * 3           # daqp's exit flag 1, called directly


def _circle(T0, radius, period):
    w = 2.0 * np.pi / period
    return lambda t: ud.trn([radius * np.cos(w * t) - radius, radius * np.sin(w * t), 0.0]) @ T0


def test_a_moving_target_is_tracked_with_its_velocity_as_feedforward(davinci):
    """A circle of 3 cm radius in 6 s (3.1 cm/s): with the target's velocity as feedforward
    the tool follows it to well under a millimetre once the transient is over; without it,
    a first-order loop lags by speed / K (1.6 cm here)."""
    arm = davinci.arms[1]
    radius, period, K = 0.03, 6.0, 2.0
    target = _circle(arm.fkm(arm.q0), radius, period)

    class Lagging(PoseTask):                 # the same task with the feedforward left out
        def feedforward(self):
            return np.zeros(6)

    lag = radius * 2 * np.pi / period / K
    errs = {}
    for task in (PoseTask(target), Lagging(target)):
        run = QPController(arm, task=task, chest=davinci.chest, K=K).run(arm.q0, dt=0.03,
                                                                         max_steps=300)
        assert run.status == "max_steps"        # a target that keeps moving: no end
        # the error is measured against the target at each step's own time
        p = np.array([arm.fkm(q)[:3, 3] for q in run.q])
        goal = np.array([target(t)[:3, 3] for t in run.t])
        np.testing.assert_allclose(p - goal, run.r[:, :3], atol=1e-12)
        errs[type(task).__name__] = np.linalg.norm(run.r[run.t > 2.0, :3], axis=1)
    assert errs["PoseTask"].max() < 1e-3
    assert 0.75 * lag < errs["Lagging"].mean() < 1.1 * lag


def test_a_target_given_per_step_is_followed_then_reached(davinci):
    arm = davinci.arms[1]
    T0 = arm.fkm(arm.q0)
    poses = np.stack([ud.trn([0.0, 0.0, -0.0005 * k]) @ T0 for k in range(60)])   # 1 cm/s
    run = QPController(arm, target=poses, chest=davinci.chest).run(arm.q0, dt=0.03,
                                                                   max_steps=400)
    assert run.status == "converged" and run.steps >= 60     # not before the last pose
    np.testing.assert_allclose(arm.fkm(run.q_final)[:3, 3], poses[-1][:3, 3], atol=6e-4)
    with pytest.raises(ValueError, match="target"):
        PoseTask(np.zeros((3, 4, 3)))
    with pytest.raises(ValueError, match="target"):
        PoseTask(lambda t: np.eye(3))
