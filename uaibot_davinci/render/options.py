"""The :class:`~.scene.Simulation`'s option checks and page template helpers: the first view
(``camera``), distances (``d_safe``, ``near_band``), what is drawn as a cart, and the viewer's
asset files filled in."""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np

from ..robots.manipulator import Manipulator, RigidBody

__all__ = ["as_camera", "as_distance", "is_cart", "fill", "asset", "VIEWS"]

VIEWS = ("front", "top", "side")


def as_camera(camera: Any) -> str | tuple[np.ndarray, np.ndarray] | None:
    """None, a preset name or (eye (3,), target (3,)) finite and apart; errors name camera."""
    if camera is None or (isinstance(camera, str) and camera == "auto"):
        return None
    if isinstance(camera, str):
        if camera not in VIEWS:
            raise ValueError(f"camera must be None, 'auto', one of {', '.join(VIEWS)} or "
                             f"(eye, target), got {camera!r}")
        return camera
    if not isinstance(camera, (tuple, list)) or len(camera) != 2:
        raise TypeError("camera must be None, a view name or a pair (eye (3,), target (3,)), "
                        f"got {type(camera).__name__}")
    try:
        eye, target = (np.asarray(c, dtype=np.float64) for c in camera)
    except (TypeError, ValueError):
        raise TypeError("camera must be a pair (eye (3,), target (3,)) of numbers") from None
    if eye.shape != (3,) or target.shape != (3,):
        raise ValueError(f"camera must be (eye (3,), target (3,)), got shapes {eye.shape} and "
                         f"{target.shape}")
    if not (np.all(np.isfinite(eye)) and np.all(np.isfinite(target))):
        raise ValueError("camera eye and target must be finite (m)")
    if np.linalg.norm(eye - target) < 1e-6:
        raise ValueError("camera eye and target must be apart (they are the same point)")
    return eye, target


def as_distance(value: Any, name: str) -> float | None:
    """None or a finite distance >= 0 m as a float; errors name the parameter."""
    if value is None:
        return None
    if isinstance(value, (bool, str)) or not isinstance(value, (int, float, np.integer,
                                                                np.floating)):
        raise TypeError(f"{name} must be a distance in metres, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite distance >= 0 m, got {value!r}")
    return value


def is_cart(obj: Any) -> bool:
    """Whether ``obj`` is drawn as a cart: it has ``arms`` (a non-empty sequence of
    :class:`Manipulator`) and ``chest`` (a :class:`RigidBody`), as
    :class:`~uaibot_davinci.robots.davinci.DaVinci` has; an optional ``arm_pairs_excluded``
    (the pairs of arm links never measured against each other) is kept."""
    if isinstance(obj, (Manipulator, RigidBody)):
        return False
    arms, chest = getattr(obj, "arms", None), getattr(obj, "chest", None)
    if not isinstance(chest, RigidBody) or isinstance(arms, (str, bytes)):
        return False
    try:
        arms = list(arms)
    except TypeError:
        return False
    return bool(arms) and all(isinstance(a, Manipulator) for a in arms)


def fill(template: str, parts: dict[str, str]) -> str:
    """``template`` with each placeholder key replaced (once, in order) by its text."""
    for key, value in parts.items():
        head, sep, tail = template.partition(key)
        if not sep:
            raise RuntimeError(f"viewer template lacks {key}")
        template = head + value + tail
    return template


@lru_cache(maxsize=None)
def asset(name: str) -> str:
    return resources.files("uaibot_davinci").joinpath("assets").joinpath(name).read_text(encoding="utf-8")
