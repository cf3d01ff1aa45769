"""PortConstraint: its gradient against central differences, its moving port's rate, its
arguments checked, and its promise on runs (the shaft within eps + 0.1 mm of the port at
every recorded step), measured with a point-to-line distance computed here from the arm's
frames (the line through the shaft link's frame origin and the tool tip), not with the
family's own code. With the thesis model (no remote centre of motion) the family is what
keeps the shaft at the port while the tip moves: without it the shaft leaves."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import QPController, StepState
from uaibot_davinci.control.port import PortConstraint, PortTipTask, point_jacobian

H = 1e-6


def line_distance(arm, q, port):
    """Distance from ``port`` to the line through the shaft link's origin and the tip (the
    thesis instrument slides along its link's z axis; the tip lies on it)."""
    a = arm.frames(q)[arm.instrument.shaft_link + 1][:3, 3]
    b = arm.fkm(q)[:3, 3]
    u = b - a
    return float(np.linalg.norm(np.cross(np.asarray(port) - a, u)) / np.linalg.norm(u))


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def _port_near(arm, q, off=0.003, along=0.05):
    """A port on the shaft line at q, ``along`` past the tip's retracted point, ``off``
    across it."""
    p, u = arm.shaft_line(q)
    side = np.cross(u, [0.0, 0.0, 1.0])
    return arm.rcm(q)[:3, 3] + along * u + off * side / np.linalg.norm(side)


def _state(arm, q, t=0.0, dt=None):
    return StepState(arm, q, arm.frames(q), q, {}, dt, t)


def test_the_distance_and_its_gradient_match_central_differences(scene):
    arm = scene.arm
    rng = np.random.default_rng(7)
    for trial in range(5):
        q = scene.q_start + 0.05 * rng.standard_normal(arm.n)
        port = _port_near(arm, q, off=0.002 + 0.002 * trial)
        fam = PortConstraint(port, eps=0.01)
        d, grad = fam.distance(_state(arm, q))
        assert d.shape == (1,) and grad.shape == (1, arm.n)
        assert d[0] == pytest.approx(0.01 - line_distance(arm, q, port), abs=1e-12)
        fd = np.zeros(arm.n)
        for i in range(arm.n):
            e = np.zeros(arm.n)
            e[i] = H
            fd[i] = -(line_distance(arm, q + e, port) - line_distance(arm, q - e, port)) / (2 * H)
        np.testing.assert_allclose(grad[0], fd, atol=1e-7)
        assert np.abs(fd).max() > 1e-3                 # (the shaft's joints move it)


def test_the_point_jacobian_is_the_chains(scene):
    rng = np.random.default_rng(2)
    for arm in scene.davinci.arms:
        q = arm.q0 + 0.3 * rng.standard_normal(arm.n)
        F = arm.frames(q)
        for link in (arm.n - 1, arm.n // 2):
            p = rng.standard_normal(3)
            np.testing.assert_allclose(point_jacobian(F, arm.revolute, link, p),
                                       arm.jac_point(q, link, p), atol=1e-14)


def test_a_moving_ports_row_subtracts_its_rate(scene):
    """A port moving at a constant velocity v: the bound is eta (eps - d - margin) minus
    dd/dt at fixed q (measured here by differences of the independent distance in time)."""
    arm, q = scene.arm, scene.q_start
    o, v = _port_near(arm, q), np.array([0.004, -0.003, 0.006])
    fam = PortConstraint(lambda t: o + v * t, eps=0.01, eta=0.7, margin=0.001)
    assert fam.moving
    t, dt = 0.4, 0.03
    rows = fam.rows(_state(arm, q, t, dt))
    d = line_distance(arm, q, o + v * t)
    rate = (line_distance(arm, q, o + v * (t + H)) - line_distance(arm, q, o + v * (t - H))) / (2 * H)
    assert rows.h[0] == pytest.approx(0.7 * (0.01 - d - 0.001) - rate, abs=1e-8)
    fixed = PortConstraint(o + v * t, eps=0.01, eta=0.7, margin=0.001).rows(_state(arm, q))
    np.testing.assert_allclose(rows.G, fixed.G, atol=1e-15)


def test_a_port_pose_gives_its_origin_and_other_arms_get_no_rows(scene):
    arm, q = scene.arm, scene.q_start
    o = _port_near(arm, q)
    T = np.eye(4)
    T[:3, 3] = o
    assert PortConstraint(T).distance(_state(arm, q))[0][0] == pytest.approx(
        PortConstraint(o).distance(_state(arm, q))[0][0], abs=1e-15)
    other = scene.davinci.arms[3]
    fam = PortConstraint(o, arm=other)
    d, g = fam.distance(_state(arm, q))
    assert d.shape == (0,) and g.shape == (0, arm.n) and len(fam.rows(_state(arm, q))) == 0


@pytest.mark.parametrize("kw, err, word", [
    (dict(eps=0.0), ValueError, "eps"), (dict(eps=-1.0), ValueError, "eps"),
    (dict(eps="1"), TypeError, "eps"), (dict(eta=0.0), ValueError, "eta"),
    (dict(margin=0.005), ValueError, "margin"), (dict(margin=-0.001), ValueError, "margin"),
    (dict(port=np.zeros(2)), ValueError, "port"), (dict(port=[0.0, np.nan, 0.0]), ValueError, "port"),
    (dict(port="here"), TypeError, "port"), (dict(port=lambda t: np.zeros(5)), ValueError, "port"),
    (dict(arm="arm1"), TypeError, "arm"), (dict(name=""), TypeError, "name"),
    (dict(recovery=(0.1, 0.01)), ValueError, "recovery"),
])
def test_every_argument_is_checked(kw, err, word):
    args = {"port": np.zeros(3), **kw}
    with pytest.raises(err, match=word):
        PortConstraint(args.pop("port"), **args)


def _run(scene, port, eps, dt, steps, with_port=True, target_shift=0.03):
    arm, q = scene.arm, scene.q_start
    p, u = arm.shaft_line(q)
    side = np.cross(u, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    tip = arm.fkm(q)[:3, 3]
    target = tip + target_shift * side + 0.02 * u
    fams = [PortConstraint(port, eps=eps, arm=arm)] if with_port else []
    ctrl = QPController(arm, tasks=[PortTipTask(target)], extra_constraints=fams,
                        obstacles=scene.walls, chest=scene.chest)
    return ctrl.run(q, dt=dt, max_steps=steps), target


@pytest.mark.parametrize("dt", [0.03, 0.1])
def test_the_shaft_stays_at_the_port_while_the_tip_moves(scene, dt):
    """The thesis arm without an RCM pivots about the port: the tip goes 3.6 cm across while
    the shaft never passes farther than eps (+ 0.1 mm) from the port, at any recorded step
    and at a long step (0.1 s) too; the same run without the family leaves the port."""
    arm = scene.arm
    port = _port_near(arm, scene.q_start, off=0.0)
    eps = 0.003
    res, target = _run(scene, port, eps, dt, 300)
    assert res.status == "converged"
    d = np.array([line_distance(arm, q, port) for q in res.q])
    assert d.max() <= eps + 1e-4
    assert d.max() <= eps + 2e-5                        # (the step-end check's own floor)
    tips = np.array([arm.fkm(q)[:3, 3] for q in res.q])
    assert np.linalg.norm(tips[-1] - tips[0]) > 0.03
    assert np.linalg.norm(tips[-1] - target) < 1e-3
    free, _ = _run(scene, port, eps, dt, 300, with_port=False)
    assert max(line_distance(arm, q, port) for q in free.q) > 3 * eps


def test_a_breathing_port_is_followed(scene):
    """The port rises and falls 4 mm (a patient breathing, 0.25 Hz) while the tip drifts
    slowly: the shaft follows the port within eps + 0.1 mm at every step."""
    arm, q = scene.arm, scene.q_start
    o = _port_near(arm, q, off=0.0)
    port = lambda t: o + np.array([0.0, 0.0, 0.004 * np.sin(2 * np.pi * 0.25 * t)])
    eps = 0.002
    fam = PortConstraint(port, eps=eps, arm=arm)
    tip = arm.fkm(q)[:3, 3]
    ctrl = QPController(arm, tasks=[PortTipTask(lambda t: tip + [0.01 * np.sin(0.3 * t), 0.0,
                                                               -0.01])],
                        extra_constraints=[fam], obstacles=scene.walls, chest=scene.chest)
    res = ctrl.run(q, dt=0.03, max_steps=250)
    d = [line_distance(arm, qk, port(t)) for qk, t in zip(res.q, res.t)]
    assert len(d) == 250 and max(d) <= eps + 1e-4


@pytest.mark.parametrize("kw, err, word", [
    (dict(target=np.zeros(2)), ValueError, "target"), (dict(target="x"), TypeError, "target"),
    (dict(target=lambda t: np.zeros(4)), ValueError, "target"),
    (dict(port_htm=np.ones((4, 4))), ValueError, "port_htm"),
    (dict(pos_tol=0.0), ValueError, "pos_tol"), (dict(weight=-1.0), ValueError, "weight"),
])
def test_the_tip_tasks_arguments_are_checked(kw, err, word):
    args = {"target": np.zeros(3), **kw}
    with pytest.raises(err, match=word):
        PortTipTask(args.pop("target"), **args)


def test_the_tip_task_in_a_port_frame_feeds_its_targets_velocity_forward(scene):
    """The target in the world is port_T p(t); the feedforward is minus its velocity."""
    P = scene.target
    task = PortTipTask(lambda t: [0.01 * t, 0.0, 0.1], port_htm=P)
    task.at(2.0, 0.03)
    np.testing.assert_allclose(task.target, P[:3, :3] @ [0.02, 0.0, 0.1] + P[:3, 3], atol=1e-15)
    np.testing.assert_allclose(task.feedforward(), -P[:3, :3] @ [0.01, 0.0, 0.0], atol=1e-12)
    assert task.moving and not task.target_done()
