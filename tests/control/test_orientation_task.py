"""AxisAnglePoseTask: its rotation vector against an independent exponential map (Rodrigues,
written here), its Jacobian against central differences of its own value, its feedforward
against the change of r with the target, its arguments, and its convergence through the
public composition form ``QPController(arm, tasks=[...])`` on the dVRK PSM with the setup
joints locked (6-D, with the wrist), measured with the angle of R_e^T R_tg computed here."""

import math

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import QPController
from uaibot_davinci.control.tasks import AxisAnglePoseTask, PoseTask, rotation_vector

H = 1e-6


def rodrigues(phi):
    th = np.linalg.norm(phi)
    if th == 0.0:
        return np.eye(3)
    a = phi / th
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def angle(Ra, Rb):
    return float(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))


@pytest.fixture(scope="module")
def psm():
    return ud.create_davinci(model="dvrk").arms[1]


def test_the_rotation_vector_inverts_the_exponential_map():
    rng = np.random.default_rng(3)
    for th in [0.0, 1e-9, 1e-5, 0.3, 1.0, 2.5, math.pi - 1e-3, math.pi - 1e-6]:
        for _ in range(5):
            a = rng.standard_normal(3)
            phi = th * a / np.linalg.norm(a)
            got = rotation_vector(rodrigues(phi))
            np.testing.assert_allclose(got, phi, atol=1e-7 if th > 3.0 else 1e-10)


def test_the_rotation_vectors_argument_is_checked():
    for bad in (np.eye(4), np.full((3, 3), np.nan), [1.0, 2.0]):
        with pytest.raises(ValueError, match="R must be"):
            rotation_vector(bad)


def test_the_jacobian_matches_central_differences(psm):
    rng = np.random.default_rng(5)
    for trial in range(4):
        q = psm.q0 + 0.2 * rng.standard_normal(psm.n) * (np.arange(psm.n) >= 4)
        T = psm.fkm(q)
        G = T.copy()
        G[:3, :3] = rodrigues(rng.uniform(0.1, 2.0) * rng.standard_normal(3) / 2) @ T[:3, :3]
        G[:3, 3] += 0.02 * rng.standard_normal(3)
        task = AxisAnglePoseTask(G)
        J = task.jacobian(psm, q)
        fd = np.empty_like(J)
        for i in range(psm.n):
            e = np.zeros(psm.n)
            e[i] = H
            fd[:, i] = (task.value(psm, q + e) - task.value(psm, q - e)) / (2 * H)
        np.testing.assert_allclose(J, fd, atol=1e-6)
        r = task.value(psm, q)
        assert np.linalg.norm(r[3:]) == pytest.approx(angle(T[:3, :3], G[:3, :3]), abs=1e-12)
        np.testing.assert_allclose(r[:3], T[:3, 3] - G[:3, 3], atol=1e-15)


def test_the_feedforward_is_the_rate_of_r_with_the_target(psm):
    q = psm.q0.copy()
    T0 = psm.fkm(q)

    def target(t):
        G = T0.copy()
        G[:3, :3] = rodrigues(np.array([0.2, -0.1, 0.3]) * (0.5 + t)) @ T0[:3, :3]
        G[:3, 3] += [0.01 * t, 0.0, -0.02 * t]
        return G
    task = AxisAnglePoseTask(target)
    dt = 1e-3
    task.at(0.4, dt)
    r0 = task.value(psm, q)
    ff = task.feedforward()
    later = AxisAnglePoseTask(target(0.4 + dt))
    np.testing.assert_allclose(ff, (later.value(psm, q) - r0) / dt, atol=1e-9)
    assert np.abs(ff).max() > 0.01


def test_the_errors_and_convergence_read_the_angle():
    task = AxisAnglePoseTask(np.eye(4), pos_tol=1e-3, ang_tol=np.deg2rad(1.0))
    r = np.array([3e-4, 0.0, 0.0, 0.0, np.deg2rad(0.6), np.deg2rad(0.6)])
    e = task.errors(r)
    assert e["position_m"] == pytest.approx(3e-4)
    assert e["angle_deg"] == pytest.approx(0.6 * math.sqrt(2))
    assert task.converged(r)
    assert not task.converged(r * [1, 1, 1, 1, 1.5, 1.5])
    s = task.error_series(np.stack([r, 2 * r]))
    np.testing.assert_allclose(s["angle_deg"], [0.6 * math.sqrt(2), 1.2 * math.sqrt(2)])


@pytest.mark.parametrize("kw, err", [(dict(pos_tol=0.0), ValueError),
                                     (dict(ang_tol=4.0), ValueError),
                                     (dict(weight=-1.0), ValueError),
                                     (dict(target=np.eye(3)), ValueError)])
def test_its_arguments_are_checked(kw, err):
    args = {"target": np.eye(4), **kw}
    with pytest.raises(err):
        AxisAnglePoseTask(args.pop("target"), **args)


def test_it_converges_with_the_wrist_through_the_controller(psm):
    """A 6-D target rotated 20 degrees (and moved 1 cm) from a configuration the arm
    reaches with its setup joints locked: the angle is gone (below 0.01 degrees) and the
    position within 0.1 mm; it decays about exponentially at first (the task's K)."""
    q0 = psm.q0.copy()
    q_goal = q0.copy()
    act = psm.active_joints
    q_goal[act] += [0.15, -0.1, 0.02, 0.3, -0.25, 0.2][:len(act)]
    G = psm.fkm(q_goal)
    task = AxisAnglePoseTask(G, pos_tol=1e-4, ang_tol=np.deg2rad(0.01))
    res = QPController(psm, tasks=[task], lock_setup=True).run(q0, max_steps=600)
    assert res.status == "converged"
    Tf = psm.fkm(res.q[-1])
    assert angle(Tf[:3, :3], G[:3, :3]) < np.deg2rad(0.01)
    assert np.linalg.norm(Tf[:3, 3] - G[:3, 3]) < 1e-4
    ang = [angle(psm.fkm(q)[:3, :3], G[:3, :3]) for q in res.q]
    assert ang[0] > np.deg2rad(5.0) and ang[20] < 0.8 * ang[0]
    # a PoseTask to what reads one (an escape's target), but not the thesis's exact class:
    # the controllers' fused thesis path (``type(task) is PoseTask``) does not take it
    assert isinstance(task, PoseTask) and type(task) is not PoseTask


def test_a_runs_figures_read_the_rotation_angle():
    """The figures' and the viewer's pose error series (pose_error_series) read a rotation-
    vector task's whole angle where a task reports no axis angles; axis angles, where a
    task has them, stay what they read."""
    from types import SimpleNamespace

    from uaibot_davinci.pose_errors import pose_error_series

    pos, ang = np.array([3e-3, 1e-3]), np.array([2.0, 0.5])
    res = SimpleNamespace(task_errors={"tip:position_m": pos, "tip:angle_deg": ang})
    p, a = pose_error_series(res)
    np.testing.assert_array_equal(p, pos)
    np.testing.assert_array_equal(a, ang)
    axes = {f"pose:{c}_axis_deg": np.array([0.1, v]) for c, v in zip("xyz", (0.3, 0.2, 0.4))}
    p, a = pose_error_series(SimpleNamespace(task_errors={"pose:position_m": pos, **axes}))
    np.testing.assert_array_equal(a, [0.1, 0.4])
