"""The general DH chain against closed forms and finite differences (not da Vinci specific)."""

import numpy as np
import pytest

import uaibot_davinci as ud


def planar_2r(l1=0.7, l2=0.4):
    return ud.DHChain(theta=[0, 0], d=[0, 0], alpha=[0, 0], a=[l1, l2], joint_types="RR")


def random_chain(rng, n=6):
    types = "".join(rng.choice(["R", "P"], n))
    base = ud.trn(rng.normal(size=3)) @ ud.rotz(rng.uniform(-3, 3)) @ ud.rotx(rng.uniform(-3, 3))
    eef = ud.trn(rng.normal(size=3) * 0.1) @ ud.roty(rng.uniform(-3, 3))
    return ud.DHChain(rng.normal(size=n), rng.normal(size=n) * 0.2, rng.uniform(-3, 3, n),
                      rng.normal(size=n) * 0.3, types, htm=base, htm_base_0=ud.trn([0, 0, 0.1]),
                      htm_n_eef=eef)


def fd_jacobian(chain, q, h=1e-6):
    """Central differences of the end-effector pose: linear part and angular velocity."""
    J = np.zeros((6, chain.n))
    for j in range(chain.n):
        dq = np.zeros(chain.n)
        dq[j] = h
        Tp, Tm = chain.fkm(q + dq), chain.fkm(q - dq)
        J[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h)
        W = dR @ chain.fkm(q)[:3, :3].T
        J[3:, j] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


def test_planar_2r_closed_form():
    arm = planar_2r()
    q = np.array([0.3, -1.1])
    T = arm.fkm(q)
    x = 0.7 * np.cos(0.3) + 0.4 * np.cos(0.3 - 1.1)
    y = 0.7 * np.sin(0.3) + 0.4 * np.sin(0.3 - 1.1)
    np.testing.assert_allclose(T[:3, 3], [x, y, 0], atol=1e-14)
    np.testing.assert_allclose(T[:3, :3], ud.rotz(-0.8)[:3, :3], atol=1e-14)
    J = arm.jac_geo(q)
    np.testing.assert_allclose(J[:2], [[-y, -0.4 * np.sin(-0.8)], [x, 0.4 * np.cos(-0.8)]], atol=1e-14)
    np.testing.assert_allclose(J[5], [1, 1])


def test_prismatic_joint_moves_along_its_axis():
    chain = ud.DHChain([0.0], [0.2], [0.0], [0.0], "P", htm=ud.rotx(np.pi / 2))
    T = chain.fkm([0.5])
    np.testing.assert_allclose(T[:3, 3], ud.rotx(np.pi / 2)[:3, :3] @ [0, 0, 0.7], atol=1e-14)
    np.testing.assert_allclose(chain.jac_geo([0.5])[:, 0], [0, -1, 0, 0, 0, 0], atol=1e-14)


def test_jacobian_equals_finite_difference(rng):
    for _ in range(5):
        chain = random_chain(rng)
        q = rng.uniform(-2, 2, chain.n)
        np.testing.assert_allclose(chain.jac_geo(q), fd_jacobian(chain, q), atol=1e-7)


def test_point_jacobian_equals_finite_difference(rng):
    chain = random_chain(rng)
    q = rng.uniform(-2, 2, chain.n)
    h = 1e-6
    for link in range(chain.n):
        local = np.append(rng.normal(size=3), 1.0)
        point = lambda qq: (chain.fkm(qq, axis="dh")[link] @ local)[:3]
        fd = np.stack([(point(q + h * e) - point(q - h * e)) / (2 * h) for e in np.eye(chain.n)], 1)
        np.testing.assert_allclose(chain.jac_point(q, link, point(q)), fd, atol=1e-7)
        # columns of joints beyond the link are exactly zero
        assert np.all(chain.jac_point(q, link, point(q))[:, link + 1:] == 0)


def test_batch_equals_single(rng):
    chain = random_chain(rng)
    Q = rng.uniform(-2, 2, (7, chain.n))
    Ts, Fs, Js = chain.fkm(Q), chain.fkm(Q, axis="dh"), chain.jac_geo(Q)
    assert Ts.shape == (7, 4, 4) and Fs.shape == (7, chain.n, 4, 4) and Js.shape == (7, 6, chain.n)
    for i, q in enumerate(Q):
        np.testing.assert_allclose(Ts[i], chain.fkm(q), atol=1e-14)
        np.testing.assert_allclose(Fs[i], chain.fkm(q, axis="dh"), atol=1e-14)
        np.testing.assert_allclose(Js[i], chain.jac_geo(q), atol=1e-14)
    pts = rng.normal(size=(7, 3))
    Jp = chain.jac_point(Q, 2, pts)
    for i, q in enumerate(Q):
        np.testing.assert_allclose(Jp[i], chain.jac_point(q, 2, pts[i]), atol=1e-14)


def test_limits_check():
    arm = ud.DHChain([0, 0], [0, 0], [0, 0], [1, 1], "RR", joint_limits=[[-1, 1], [-0.5, 0.5]])
    assert arm.within_limits([0.5, 0.5]) and not arm.within_limits([0.5, 0.6])
    np.testing.assert_allclose(arm.limit_violation([1.5, -0.7]), [0.5, 0.2])
    np.testing.assert_array_equal(arm.within_limits([[0, 0], [2, 0]]), [True, False])
    arm.fkm([5.0, 5.0])  # outside the limits is fine for kinematics


def test_bad_input_is_named():
    arm = planar_2r()
    with pytest.raises(ValueError, match=r"q must have shape \(2,\) or \(B, 2\)"):
        arm.fkm([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="finite"):
        arm.fkm([np.nan, 0])
    with pytest.raises(ValueError, match="finite"):
        arm.jac_geo([np.inf, 0])
    with pytest.raises(ValueError, match="axis"):
        arm.fkm([0, 0], axis="com")
    with pytest.raises(ValueError, match="link must be in"):
        arm.jac_point([0, 0], 2, [0, 0, 0])
    with pytest.raises(ValueError, match="htm is not a rigid transform"):
        ud.DHChain([0], [0], [0], [1], "R", htm=np.diag([1, 1, 2.0, 1]))
    with pytest.raises(ValueError, match="joint_types"):
        ud.DHChain([0], [0], [0], [1], "X")
    with pytest.raises(ValueError, match="joint_limits"):
        ud.DHChain([0], [0], [0], [1], "R", joint_limits=[[1, -1]])


def test_per_step_eef_jacobian_equals_jac_geo(rng):
    chain = random_chain(rng)
    q = rng.uniform(-2, 2, chain.n)
    T, J = chain.eef_jacobian_from_frames(chain.frames(q))
    np.testing.assert_allclose(T, chain.fkm(q), atol=1e-14)
    np.testing.assert_allclose(J, chain.jac_geo(q), atol=1e-14)


def test_moving_the_mount_moves_every_frame(rng):
    chain = random_chain(rng)
    q = rng.uniform(-2, 2, chain.n)
    F = chain.frames(q)
    M = ud.trn([0.3, -0.1, 0.2]) @ ud.rotz(0.7) @ ud.rotx(-0.4)
    chain.htm = M @ chain.htm
    np.testing.assert_allclose(chain.frames(q), M @ F, atol=1e-14)
    np.testing.assert_allclose(chain.frames(q[None])[0], M @ F, atol=1e-14)
    np.testing.assert_allclose(chain.htm_base, chain.htm @ chain.htm_base_0, atol=1e-15)
    with pytest.raises(ValueError, match="htm"):
        chain.htm = np.eye(3)


def test_dh_data_change_through_set_dh_only(rng):
    chain = random_chain(rng)
    q = rng.uniform(-2, 2, chain.n)
    with pytest.raises(ValueError, match="read-only"):
        chain.d[1] = 0.5                      # the per-step kinematics caches tables of it
    d = chain.d.copy()
    d[1] += 0.25
    moved = ud.DHChain(chain.theta, d, chain.alpha, chain.a, chain.joint_types, htm=chain.htm,
                       htm_base_0=chain.htm_base_0, htm_n_eef=chain.htm_n_eef)
    chain.set_dh(d=d)
    np.testing.assert_allclose(chain.fkm(q), moved.fkm(q), atol=1e-14)
    np.testing.assert_allclose(chain.fkm(q[None])[0], moved.fkm(q), atol=1e-14)
    with pytest.raises(ValueError, match="set_dh takes"):
        chain.set_dh(offset=d)
    own = np.zeros(chain.n)
    ud.DHChain(own, own, own, own, "R" * chain.n)
    own[0] = 1.0                              # the caller's arrays stay writable


def test_frames_of_a_wrong_length_q_raise_instead_of_writing_out_of_bounds():
    import uaibot_davinci as ud
    cart = ud.create_davinci()
    a0, a1 = cart.arms[0], cart.arms[1]
    assert a0.n != a1.n
    with pytest.raises(ValueError, match="shape"):
        a1.frames(a0.q0)
    with pytest.raises(ValueError, match="shape"):
        a1.frames(np.zeros((3, a0.n)))
    with pytest.raises(ValueError):
        a1.frames_into(a0.q0, np.empty((a1.n + 1, 4, 4)))
