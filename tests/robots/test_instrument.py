"""The instrument's shaft line and remote centre (robots/instrument.py) against independent truth."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.robots.instrument import closest_point_to_lines


def _random_q(arm, rng):
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    q = lo + rng.random(arm.n) * (hi - lo)
    for c in arm.couplings:
        q[c.follower] = c.ratio * q[c.leader]
    return np.clip(q, lo, hi)


def test_shaft_line_is_the_insertion_direction_through_the_tip():
    rng = np.random.default_rng(0)
    cart = ud.create_davinci()
    for arm in cart.arms:
        k = int(np.flatnonzero(np.asarray(arm.joint_types) == 1)[-1])
        for _ in range(20):
            q = _random_q(arm, rng)
            p, u = arm.shaft_line(q)
            assert abs(np.linalg.norm(u) - 1) < 1e-12
            tip = arm.fkm(q)[:3, 3]
            e = tip - p
            assert np.linalg.norm(e - (e @ u) * u) < 1e-12          # the tip is on the line
            h = 1e-6
            dq = np.zeros(arm.n)
            dq[k] = h
            v = (arm.fkm(q + dq)[:3, 3] - arm.fkm(q - dq)[:3, 3]) / (2 * h)
            assert np.allclose(v / np.linalg.norm(v), u, atol=1e-8)  # insertion slides along it


def test_nominal_rcm_is_on_the_shaft_and_still_under_insertion():
    rng = np.random.default_rng(1)
    cart = ud.create_davinci()
    for arm in cart.arms:
        assert not arm.has_rcm
        k = int(np.flatnonzero(np.asarray(arm.joint_types) == 1)[-1])
        q = _random_q(arm, rng)
        c = arm.rcm(q)[:3, 3]
        p, u = arm.shaft_line(q)
        e = c - p
        assert np.linalg.norm(e - (e @ u) * u) < 1e-12
        q2 = q.copy()
        q2[k] = arm.joint_limits[k, 1]
        assert np.allclose(arm.rcm(q2)[:3, 3], c, atol=1e-12)


def test_closest_point_to_lines_against_brute_force():
    rng = np.random.default_rng(2)
    P = rng.normal(size=(6, 3))
    U = rng.normal(size=(6, 3))
    c, worst = closest_point_to_lines(P, U)
    Un = U / np.linalg.norm(U, axis=1, keepdims=True)

    def cost(x):
        return sum(np.sum(((np.eye(3) - np.outer(u, u)) @ (x - p)) ** 2) for p, u in zip(P, Un))
    for _ in range(200):                      # no nearby point does better
        assert cost(c) <= cost(c + rng.normal(scale=1e-2, size=3)) + 1e-15
    d = [np.linalg.norm((np.eye(3) - np.outer(u, u)) @ (c - p)) for p, u in zip(P, Un)]
    assert worst == pytest.approx(max(d))
    # lines through one point meet there
    X = np.array([0.3, -0.2, 1.0])
    c2, w2 = closest_point_to_lines(X + 0.5 * Un, Un)
    assert np.allclose(c2, X, atol=1e-12) and w2 < 1e-12


def test_instrument_validation():
    with pytest.raises(ValueError, match="shaft_axis"):
        ud.Instrument(1, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="rcm_link and rcm_htm"):
        ud.Instrument(1, np.zeros(3), np.ones(3), rcm_link=0)
    with pytest.raises(TypeError, match="shaft_link"):
        ud.Instrument(1.5, np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="instrument links"):
        ud.Manipulator(np.zeros(2), np.zeros(2),
                       np.zeros(2), np.zeros(2), "RR", instrument=ud.Instrument(5, np.zeros(3), np.ones(3)))
    bare = ud.Manipulator(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), "RR")
    with pytest.raises(ValueError, match="no instrument"):
        bare.shaft_line(np.zeros(2))
