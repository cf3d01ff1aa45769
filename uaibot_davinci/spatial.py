"""Spatial maths: 4x4 homogeneous transforms and the skew matrix.

Names follow UAIBot (``trn``, ``rotx``, ``roty``, ``rotz``, ``inv_htm``, ``S``) so that its
users feel at home, but every function returns a plain float64 ``numpy.ndarray``. Angles are
in radians, lengths in metres. ``S`` is the skew matrix of the thesis's equation (3.3):
``S(a) @ b == np.cross(a, b)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .validation import as_finite_array, as_htm, as_vector, is_htm

__all__ = ["trn", "rotx", "roty", "rotz", "inv_htm", "S", "axis_angle_error"]


def trn(p: Any, *yz: float) -> np.ndarray:
    """Pure translation by ``p`` (3,), in metres: ``trn([x, y, z])`` or ``trn(x, y, z)``. (4, 4)."""
    if yz:
        p = (p, *yz)
    p = as_vector(p, "p", 3)
    out = np.eye(4)
    out[:3, 3] = p
    return out


def _angle(theta: Any) -> float:
    """One finite angle in radians (a number or a one-element array; not a bool or text)."""
    arr = as_finite_array(theta, "theta")
    if arr.size != 1:
        raise ValueError(f"theta must be a single angle in radians, got shape {arr.shape}")
    return float(arr.reshape(()))


def rotx(theta: Any) -> np.ndarray:
    """Rotation by ``theta`` radians about the x axis. Returns (4, 4)."""
    c, s = np.cos(_angle(theta)), np.sin(_angle(theta))
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=np.float64)


def roty(theta: Any) -> np.ndarray:
    """Rotation by ``theta`` radians about the y axis. Returns (4, 4)."""
    c, s = np.cos(_angle(theta)), np.sin(_angle(theta))
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]], dtype=np.float64)


def rotz(theta: Any) -> np.ndarray:
    """Rotation by ``theta`` radians about the z axis. Returns (4, 4)."""
    c, s = np.cos(_angle(theta)), np.sin(_angle(theta))
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float64)


def inv_htm(htm: Any) -> np.ndarray:
    """Inverse of a rigid transform (or a stack ``(..., 4, 4)``), using R^T rather than a solve.

    A matrix that is not a rigid transform raises ``ValueError`` (R^T would not be its
    inverse; use ``np.linalg.inv`` for a general matrix).
    """
    htm = as_finite_array(htm, "htm")
    if htm.ndim < 2 or htm.shape[-2:] != (4, 4):
        raise ValueError(f"htm must have shape (4, 4) or (..., 4, 4), got shape {htm.shape}")
    if htm.size and not is_htm(htm):
        raise ValueError("htm is not a rigid transform (orthonormal rotation block with "
                         "determinant +1, last row [0, 0, 0, 1]); use np.linalg.inv for a "
                         "general matrix")
    out = np.zeros_like(htm)
    rt = np.swapaxes(htm[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -(rt @ htm[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def S(v: Any) -> np.ndarray:
    """Skew matrix of ``v``: (3,) gives (3, 3), a stack (..., 3) gives (..., 3, 3).

    ``S(a) @ b`` equals ``np.cross(a, b)`` (thesis equation 3.3).
    """
    v = as_finite_array(v, "v")
    if v.shape[-1:] != (3,):
        raise ValueError(f"v must have shape (3,) or (..., 3), got shape {v.shape}")
    out = np.zeros(v.shape + (3,))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


def axis_angle_error(htm_a: Any, htm_b: Any) -> np.ndarray:
    """Angles (3,) in radians between the x, y and z axes of two poses (4, 4).

    ``axis_angle_error(T, T_tg)[i]`` is arccos of the dot product of the i-th axes, the angle
    that the pose task's convergence test compares with 5 degrees (r_i = 1 - cos of it,
    thesis 3.1).
    """
    a = as_htm(htm_a, "htm_a")
    b = as_htm(htm_b, "htm_b")
    dots = np.einsum("ij,ij->j", a[:3, :3], b[:3, :3])
    return np.arccos(np.clip(dots, -1.0, 1.0))
