import numpy as np
import pytest

import uaibot_davinci as ud


@pytest.mark.parametrize("rot, axis", [(ud.rotx, 0), (ud.roty, 1), (ud.rotz, 2)])
def test_rotations_are_rigid_and_compose(rot, axis, rng):
    a, b = rng.uniform(-4, 4, 2)
    R = rot(a)
    assert R.shape == (4, 4) and type(R) is np.ndarray
    assert ud.is_htm(R)
    np.testing.assert_allclose(rot(a) @ rot(b), rot(a + b), atol=1e-12)
    e = np.zeros(3)
    e[axis] = 1.0
    np.testing.assert_allclose(R[:3, :3] @ e, e, atol=1e-12)  # the axis is fixed
    # right-handed: rotating the next axis by +90 deg gives the one after it
    nxt, after = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
    np.testing.assert_allclose(rot(np.pi / 2)[:3, :3] @ nxt, after, atol=1e-12)


def test_trn_and_inverse(rng):
    p = rng.normal(size=3)
    T = ud.trn(p) @ ud.rotz(0.3) @ ud.rotx(-1.2) @ ud.roty(2.0)
    np.testing.assert_allclose(T[:3, 3], p)
    np.testing.assert_array_equal(ud.trn(*p), ud.trn(p))
    np.testing.assert_allclose(ud.inv_htm(T), np.linalg.inv(T), atol=1e-12)
    stack = np.stack([T, ud.rotx(0.5) @ ud.trn([1, 2, 3])])
    np.testing.assert_allclose(ud.inv_htm(stack) @ stack, np.broadcast_to(np.eye(4), (2, 4, 4)), atol=1e-12)


def test_skew_matches_cross(rng):
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(ud.S(a) @ b, np.cross(a, b), atol=1e-14)
    A = rng.normal(size=(5, 3))
    np.testing.assert_allclose(ud.S(A) @ b, np.cross(A, b), atol=1e-14)
    np.testing.assert_allclose(ud.S(a).T, -ud.S(a))


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="p must have shape"):
        ud.trn([1, 2])
    with pytest.raises(ValueError, match="finite"):
        ud.rotx(np.nan)
    with pytest.raises(ValueError, match="htm"):
        ud.inv_htm(np.eye(3))
    with pytest.raises(ValueError, match="not a rigid transform"):
        ud.as_htm(np.diag([2.0, 1, 1, 1]), "htm")
    with pytest.raises(ValueError, match="v must have shape"):
        ud.S([1, 2])


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_np_matrix_input_gives_ndarray():
    T = ud.inv_htm(np.matrix(np.eye(4)))
    assert type(T) is np.ndarray
