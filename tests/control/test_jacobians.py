"""Finite differences over every Task and Constraint class of the package (enumerated, so a
new class is checked or this fails naming it): a task's Jacobian is dr/dq; a constraint
family's rows G qdot <= h (or = h) are dampers, h = -gain * (something whose rate is G qdot),
so dh/dq = -gain G (0 for the families whose bounds do not depend on q). And a user's
DistanceConstraint: its gradient, its rows, and the step's end checked against it."""

import inspect

import numpy as np
import pytest

import uaibot_davinci as ud
import uaibot_davinci.control  # noqa: F401  (every module of the package imported)
from uaibot_davinci.control import (CollisionRows, Constraint, CouplingRows, DistanceConstraint,
                                    JointLimitRows, NoTask, PoseTask, PositionTask, PostureTask,
                                    QPController, SetupLockRows, Task, VelocityLimits)
from uaibot_davinci.robots.distance_rows import SelfPairs, StaticObstacles
from uaibot_davinci.control.escape import TrackingTask
from uaibot_davinci.control.port import PortConstraint, PortTipTask
from uaibot_davinci.control.tasks import AxisAnglePoseTask
from uaibot_davinci.planning import PathReference

H = 1e-6                     # the central difference's step (rad, m)


def _concrete(base):
    out, todo = [], [base]
    while todo:
        for sub in todo.pop().__subclasses__():
            todo.append(sub)
            if sub.__module__.startswith("uaibot_davinci") and not inspect.isabstract(sub):
                out.append(sub)
    return sorted(set(out), key=lambda k: k.__name__)


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def _tasks(scene):
    arm = scene.arm
    return {PoseTask: PoseTask(scene.target), PositionTask: PositionTask(scene.target[:3, 3]),
            PostureTask: PostureTask(arm.q0 + 0.1, joints=[0, 3, 5]), NoTask: NoTask(),
            TrackingTask: _tracking(scene), PortTipTask: _port_tip(scene),
            AxisAnglePoseTask: AxisAnglePoseTask(scene.target)}


def _port_tip(scene):
    """The tip to a moving target in a port's frame, at a time along its path."""
    task = PortTipTask(lambda t: [0.01 * t, 0.02, 0.1 + 0.01 * t], port_htm=scene.target)
    task.at(0.3, 0.03)
    return task


def _port(scene):
    """A port 4 mm off the shaft line at the start, the shaft kept within 1 cm of it."""
    arm, q = scene.arm, scene.q_start
    p, u = arm.shaft_line(q)
    off = np.cross(u, [0.0, 0.0, 1.0])
    return PortConstraint(p + 0.1 * u + 0.004 * off / np.linalg.norm(off), eps=0.01, eta=0.6,
                          margin=0.001)


def _tracking(scene):
    """The escape's path tracking, at a time inside its path's first edge."""
    q = scene.q_start
    ref = PathReference(np.array([q, q + 0.2]), scene.arm.velocity_limits, speed=0.5)
    task = TrackingTask(ref, scene.arm.n)
    task.at(0.1, 0.03)
    return task


def _q(scene):
    return scene.q_start + 0.03 * np.random.default_rng(3).standard_normal(scene.arm.n)


def _central_difference(f, q, shape):
    """(m, n) central differences (step H) of f: (n,) -> (m,) at q (n,), each column from
    f(q + H e_i) and f(q - H e_i), both checked to have ``shape`` (the same rows either side)."""
    cols = []
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = H
        fp, fm = f(q + e), f(q - e)
        assert fp.shape == fm.shape == shape
        cols.append((fp - fm) / (2 * H))
    return np.column_stack(cols)


@pytest.mark.parametrize("cls", _concrete(Task), ids=lambda k: k.__name__)
def test_every_tasks_jacobian_is_its_values_derivative(scene, cls):
    tasks = _tasks(scene)
    assert cls in tasks, f"{cls.__name__}: add it to this test's table of tasks"
    task, arm, q = tasks[cls], scene.arm, _q(scene)
    J = task.jacobian(arm, q)
    assert J.shape == (task.dim, arm.n)
    fd = _central_difference(lambda x: task.value(arm, x), q, (task.dim,))
    np.testing.assert_allclose(J, fd, atol=1e-7)
    # and the state-based call the controller makes is the same
    ctrl = QPController(arm, tasks=[task], constraints=[])
    r, Jr = task.evaluate_state(ctrl.build(q).state)
    np.testing.assert_allclose(r, task.value(arm, q), atol=1e-15)
    np.testing.assert_allclose(Jr, J, atol=1e-15)


class _TipBall(DistanceConstraint):
    """The tool tip's signed distance to a ball's surface, ``side`` (+1: kept outside, -1:
    kept inside) times d = |p - c| - R, grad = (p - c)^T / |p - c| J_v."""

    side = 1.0

    def __init__(self, centre, radius, **kw):
        super().__init__(**kw)
        self.centre, self.radius = np.asarray(centre, float), float(radius)

    def distance(self, state):
        T, J = state.arm.eef_jacobian_from_frames(state.F)
        v = T[:3, 3] - self.centre
        n = np.linalg.norm(v)
        return self.side * np.array([n - self.radius]), self.side * (v / n @ J[:3])[None, :]


class _TipAboveBall(_TipBall):
    """The tool tip kept outside a ball (a port-like user family): d = |p - c| - R."""


def _families(scene):
    arm = scene.arm
    ball = _TipAboveBall(arm.fkm(scene.q_start)[:3, 3] + [0.0, 0.0, -0.2], 0.1, eta=0.7,
                         d_safe=0.01)
    return {
        CollisionRows: [CollisionRows(StaticObstacles(scene.walls, 0.5, name="external"), 0.4,
                                      0.01), CollisionRows(SelfPairs(0.25), 0.5, 0.01)],
        JointLimitRows: [JointLimitRows(0.8)], VelocityLimits: [VelocityLimits()],
        CouplingRows: [CouplingRows(0.3)], SetupLockRows: [SetupLockRows()],
        _TipAboveBall: [ball], PortConstraint: [_port(scene)],
    }


#: the gain each family's h carries (dh/dq = -gain G); None: h does not depend on q
GAIN = {CollisionRows: "eta", JointLimitRows: "xi", CouplingRows: "sigma",
        VelocityLimits: None, SetupLockRows: None, _TipAboveBall: "eta", PortConstraint: "eta"}


@pytest.mark.parametrize("cls", _concrete(Constraint) + [_TipAboveBall], ids=lambda k: k.__name__)
def test_every_constraint_familys_rows_are_the_derivative_of_its_bounds(scene, cls):
    fams = _families(scene)
    assert cls in fams and cls in GAIN, f"{cls.__name__}: add it to this test's tables"
    arm, q = scene.arm, _q(scene)
    for fam in fams[cls]:
        # (distances to 1e-12 m: a difference over 2e-6 rad resolves their rate to 1e-6)
        ctrl = QPController(arm, tasks=[PoseTask(scene.target)], constraints=[fam], tol=1e-12,
                            max_iter=5000)
        ctrl.reset(scene.q_start)

        def h_at(x):
            return fam.rows(ctrl.build(x).state).h
        rows = fam.rows(ctrl.build(q).state)
        assert len(rows) > 0, f"{fam.name}: no rows to check at this q"
        fd = _central_difference(h_at, q, rows.h.shape)      # the same pairs either side
        gain = 0.0 if GAIN[cls] is None else getattr(fam, GAIN[cls])
        np.testing.assert_allclose(fd, -gain * rows.G, atol=1e-7)


class _TipInsideBall(_TipBall):
    """The tool tip kept inside a ball (a workspace bound: concave, so its linearised row
    lets a long step cross it at second order): d = R - |p - c|."""

    side = -1.0


@pytest.mark.parametrize("dt", [0.3, 0.5])
def test_a_user_distance_family_is_checked_at_the_steps_end(scene, dt):
    """A target outside the ball: the arm presses against its boundary. With the check every
    configuration of the run keeps d >= d_safe - 1e-5 m (the built-in families' floor);
    without it (guarantee=False: first order only) the long steps cross the boundary."""
    arm = scene.arm
    p0 = arm.fkm(scene.q_start)[:3, 3]
    centre, R = p0 + [0.01, 0.0, 0.0], 0.06
    mins = {}
    for guarantee in (True, False):
        fam = _TipInsideBall(centre, R, eta=2.0, d_safe=0.01)
        ctrl = QPController(arm, tasks=[PositionTask(p0 + [0.2, 0.0, 0.05])],
                            constraints=[fam, JointLimitRows(), CouplingRows()],
                            guarantee=guarantee)
        res = ctrl.run(scene.q_start, dt=dt, max_steps=40)
        qs = np.vstack([res.q, res.q_final])
        mins[guarantee] = min(R - np.linalg.norm(arm.fkm(q)[:3, 3] - centre) for q in qs)
        assert res.rows_by_family["distance"].max() == 1
        if guarantee:
            assert res.step_fraction.min() < 1.0          # it had to shorten steps
    assert mins[True] >= 0.01 - 1e-5
    assert mins[False] < 0.0                              # (what the check prevents)
