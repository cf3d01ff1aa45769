"""Input checks shared by every layer.

Each helper turns user input into a float64 ``numpy.ndarray`` of a known shape or raises a
``ValueError`` that names the argument and the shape it expected. Checking at the public
boundary keeps the hot paths free of checks and keeps wrong input from producing silently
wrong numbers (NaN poses, matrices that are not rigid transforms).
"""

from __future__ import annotations

from typing import Any

import math

import numpy as np

#: Tolerance of the rigid-transform check on R^T R = I, det R = 1 and the last row.
HTM_TOL = 1e-6


def _reject_non_real(value: Any, name: str) -> None:
    """``TypeError`` naming ``name`` for what is not made of real numbers: None, text, bools,
    complex numbers (numpy would turn ``"0.1"`` into 0.1, ``True`` into 1.0 and drop an
    imaginary part with only a warning)."""
    if value is None:
        raise TypeError(f"{name} must be an array of real numbers, got None")
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of real numbers, got the text {value!r}")
    kind = value.dtype.kind if isinstance(value, np.ndarray) else None
    if kind is None and isinstance(value, (bool, np.bool_, complex, np.complexfloating)):
        raise TypeError(f"{name} must be an array of real numbers, got {type(value).__name__}")
    if kind is None and isinstance(value, (list, tuple)):
        try:
            kind = np.asarray(value).dtype.kind
        except (TypeError, ValueError):  # ragged: reported by the conversion below
            kind = None
    if kind in ("U", "S"):
        raise TypeError(f"{name} must be an array of real numbers, got text")
    if kind == "b":
        raise TypeError(f"{name} must be an array of real numbers, got booleans")
    if kind == "c":
        raise TypeError(f"{name} must be an array of real numbers, got complex numbers")


def as_finite_array(value: Any, name: str) -> np.ndarray:
    """Return ``value`` as a float64 array.

    ``TypeError`` for what is not real numbers (None, text, booleans, complex), ``ValueError``
    for a ragged sequence or NaN / inf; both name the argument. An ``np.matrix`` (UAIBot's
    type) becomes a plain array.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        # the per-call path (a q in a user's loop): one reduction; x - x is 0 only if finite
        total = value.sum()
        if total - total == 0.0:
            return value
    if isinstance(value, np.matrix):
        value = np.asarray(value)
    _reject_non_real(value, name)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of real numbers, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite numbers (no NaN or inf)")
    return arr


def as_vector(value: Any, name: str, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of shape ``(size,)``.

    A column or row vector (``(size, 1)`` or ``(1, size)``), as UAIBot users pass, is
    flattened.
    """
    arr = as_finite_array(value, name)
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = f"({size},)" if size is not None else "(k,)"
        raise ValueError(f"{name} must have shape {want}, got shape {arr.shape}")
    return arr


def as_points(value: Any, name: str) -> np.ndarray:
    """Return ``value`` as finite points of shape ``(k, 3)`` (a single ``(3,)`` point gives k=1)."""
    arr = as_finite_array(value, name)
    if arr.shape == (3,):
        arr = arr.reshape(1, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (k, 3), got shape {arr.shape}")
    return arr


def as_positive(value: Any, name: str) -> float:
    """Return ``value`` (a real number, or a 0-d array of one) as a finite float > 0.

    ``TypeError`` for text, bools, None or complex numbers, ``ValueError`` for NaN, inf, zero,
    negative values or arrays of more than one number; both name the argument.
    """
    if value is None or isinstance(value, (str, bytes, bool, np.bool_, complex,
                                           np.complexfloating)):
        raise TypeError(f"{name} must be a positive real number, got {type(value).__name__}")
    arr = as_finite_array(value, name)
    if arr.shape != ():
        raise ValueError(f"{name} must be a single positive number, got shape {arr.shape}")
    if not arr > 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(arr)


def as_count(value: Any, name: str, minimum: int = 0) -> int:
    """Return ``value`` as an int >= ``minimum`` (a step count, an index).

    ``TypeError`` for what is not a whole number (a float, a bool, text), ``ValueError`` below
    ``minimum``; both name the argument.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a whole number, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def is_htm(value: Any, tol: float = HTM_TOL) -> bool:
    """True when ``value`` is a 4x4 rigid homogeneous transform (or a stack of them)."""
    if isinstance(value, np.matrix):
        value = np.asarray(value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4) or not np.all(np.isfinite(arr)):
        return False
    rot = arr[..., :3, :3]
    eye = np.eye(3)
    ortho = np.abs(np.swapaxes(rot, -1, -2) @ rot - eye).max() <= tol
    det = np.abs(np.linalg.det(rot) - 1.0).max() <= tol
    last = np.abs(arr[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max() <= tol
    return bool(ortho and det and last)


def as_htm(value: Any, name: str) -> np.ndarray:
    """Return ``value`` as a (4, 4) float64 rigid transform or raise ``ValueError``.

    UAIBot's poses (``np.matrix``, e.g. ``Utils.trn(...) * Utils.rotx(...)``, or the ``htm`` of
    any of its objects) are accepted and returned as plain arrays.
    """
    arr = as_finite_array(value, name)
    if arr.shape != (4, 4):
        raise ValueError(f"{name} must be a (4, 4) homogeneous transform, got shape {arr.shape}")
    if not is_htm(arr):
        raise ValueError(
            f"{name} is not a rigid transform: its rotation block must be orthonormal with "
            f"determinant +1 and its last row [0, 0, 0, 1] (tolerance {HTM_TOL})"
        )
    return arr.copy()


def as_flag(value: Any, name: str) -> bool:
    """``value`` as a bool (numpy bools too); ``TypeError`` naming ``name`` otherwise (so that
    a string such as "no" is not taken as True)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__}")
    return bool(value)


def as_gain(value: Any, name: str, allow_zero: bool = False, allow_inf: bool = False) -> float:
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``; inf too with ``allow_inf``,
    as for a pruning distance): a gain, a distance, a step.

    ``TypeError`` for what is not a real number (a string, a bool, None), ``ValueError`` for
    NaN, inf or a value out of range; both name the argument.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)) or v < 0 \
            or (v == 0 and not allow_zero):
        want = (">= 0" if allow_zero else "> 0") + (" (inf allowed)" if allow_inf else "")
        raise ValueError(f"{name} must be a {'' if allow_inf else 'finite '}number {want}, "
                         f"got {value!r}")
    return v


def as_mu(value: Any, name: str = "mu") -> float:
    """``value`` as a pruning distance mu, m: a number > 0, inf allowed (no pruning); pairs
    whose AABBs are mu or more apart get no row. Errors name ``name``."""
    return as_gain(value, name, allow_inf=True)


#: The sizes a collision primitive may have, m: below MIN_SIZE or above MAX_SIZE the
#: distances' rounding margin (4 eps S^2 for a pair of size S) or float64 itself (squares of
#: 1e160 overflow) makes the answers meaningless, so such sizes are refused.
MIN_SIZE = 1e-9
MAX_SIZE = 1e4


def as_size(value: Any, name: str) -> float:
    """``value`` as a primitive's size in metres: a finite number in [MIN_SIZE, MAX_SIZE]
    (``TypeError`` / ``ValueError`` naming the argument otherwise). A size has no default:
    ``None`` (a size left out, as in ``Box()``) is refused rather than read as 1 m."""
    if value is None:
        raise TypeError(f"{name} must be given, in metres: primitives have no default size "
                        f"(e.g. Box(width=0.1, depth=0.1, height=0.1), Ball(radius=0.05))")
    v = as_positive(value, name)
    if not MIN_SIZE <= v <= MAX_SIZE:
        raise ValueError(f"{name} must lie in [{MIN_SIZE:g}, {MAX_SIZE:g}] m (sizes float64 "
                         f"distances cannot handle are refused), got {value!r}")
    return v


def as_start(q: np.ndarray, limits: np.ndarray, revolute: np.ndarray, name: str = "q0"
             ) -> np.ndarray:
    """``q`` (n,), a run's start, refused where a joint is farther outside its ``limits``
    (n, 2) than the width of its own range: the joint-limit rows bring a start a little
    outside back in, but that far out it is a unit mistake (degrees for radians) or a wrong
    joint order, and the run would only fail later. The ValueError names the joint, the
    value, the distance to the range and the units (``revolute`` (n,) bool)."""
    lo, hi = limits[:, 0], limits[:, 1]
    out = np.maximum(lo - q, q - hi)
    for i in np.flatnonzero(out > (hi - lo)).tolist():
        unit = "rad" if revolute[i] else "m"
        raise ValueError(
            f"{name}[{i}] = {q[i]:.4g} {unit} is {out[i]:.4g} {unit} outside joint {i}'s "
            f"limits [{lo[i]:.4g}, {hi[i]:.4g}] {unit}: angles are in radians "
            "(np.deg2rad converts degrees), lengths in metres")
    return q
