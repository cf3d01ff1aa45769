"""Where an arm's instrument shaft is, and the point it pivots about (its remote centre).

A laparoscopic arm holds its instrument so that the shaft passes through the incision (the
port). Two facts describe that, as data of the model:

- the **shaft line**: a point and a unit direction (toward the tip), fixed in the frame of one
  link, so that ``Manipulator.shaft_line(q)`` gives it in the world at any configuration;
- the **remote centre of motion** (RCM): a pose fixed in the frame of a link that only setup
  joints move. An arm whose mechanism pivots the shaft about that point (the dVRK model) has
  ``exact_rcm = True``: every shaft line passes through it while the setup joints are still.

The thesis model has no such point (its parallelogram does not pivot the shaft; see
``docs/method.md``). For it ``rcm_link`` is None and ``Manipulator.rcm(q)`` returns a
*nominal* centre, the point the shaft lines pass closest to as the pitch leader moves about q;
the shaft misses it by millimetres to centimetres, and a port constraint is what keeps such an
arm's shaft at a port.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..validation import as_finite_array, as_htm

__all__ = ["Instrument", "closest_point_to_lines"]


@dataclass(frozen=True)
class Instrument:
    """The shaft and remote centre of an arm, in its link frames (``world_T_dh[link]``).

    Args:
        shaft_link: the link (joint index, 0-based) the shaft is rigid with.
        shaft_point: (3,) a point of the shaft line in that link's frame, m.
        shaft_axis: (3,) the shaft's direction (toward the tip) in that frame; normalised.
        rcm_link: the link the remote centre is fixed in (-1: the arm's base frame,
            ``htm @ htm_base_0``), or None for a model without one (a nominal centre is
            computed instead, see :func:`closest_point_to_lines`).
        rcm_htm: (4, 4) the remote centre's pose in that frame (z along the shaft at the
            model's home configuration); required with ``rcm_link``.
        jaw_limits: (2,) [min, max] opening of the instrument's jaw, rad, or None (no jaw).
            The jaw is its own value, not a joint of the chain: it moves no link frame.
    """

    shaft_link: int
    shaft_point: np.ndarray
    shaft_axis: np.ndarray
    rcm_link: int | None = None
    rcm_htm: np.ndarray | None = None
    jaw_limits: np.ndarray | None = None

    def __post_init__(self) -> None:
        if isinstance(self.shaft_link, bool) or not isinstance(self.shaft_link, (int, np.integer)):
            raise TypeError(f"shaft_link must be an int, got {self.shaft_link!r}")
        p = as_finite_array(self.shaft_point, "shaft_point").reshape(-1)
        u = as_finite_array(self.shaft_axis, "shaft_axis").reshape(-1)
        if p.shape != (3,) or u.shape != (3,):
            raise ValueError(f"shaft_point and shaft_axis must have 3 entries, got {p.shape}, {u.shape}")
        nu = float(np.linalg.norm(u))
        if not nu > 1e-12:
            raise ValueError("shaft_axis must be a nonzero vector")
        object.__setattr__(self, "shaft_link", int(self.shaft_link))
        object.__setattr__(self, "shaft_point", p.copy())
        object.__setattr__(self, "shaft_axis", u / nu)
        if (self.rcm_link is None) != (self.rcm_htm is None):
            raise ValueError("rcm_link and rcm_htm go together: give both or neither")
        if self.rcm_link is not None:
            if isinstance(self.rcm_link, bool) or not isinstance(self.rcm_link, (int, np.integer)) \
                    or self.rcm_link < -1:
                raise ValueError(f"rcm_link must be an int >= -1 or None, got {self.rcm_link!r}")
            object.__setattr__(self, "rcm_link", int(self.rcm_link))
            object.__setattr__(self, "rcm_htm", as_htm(self.rcm_htm, "rcm_htm").copy())
        if self.jaw_limits is not None:
            jaw = as_finite_array(self.jaw_limits, "jaw_limits").reshape(-1)
            if jaw.shape != (2,) or jaw[0] > jaw[1]:
                raise ValueError(f"jaw_limits must be [min, max] with min <= max, got {jaw}")
            object.__setattr__(self, "jaw_limits", jaw.copy())
        for a in (self.shaft_point, self.shaft_axis, self.rcm_htm, self.jaw_limits):
            if a is not None:
                a.setflags(write=False)

    @classmethod
    def from_dict(cls, d: dict) -> "Instrument":
        """From model data: keys ``shaft_link``, ``shaft_point``, ``shaft_axis`` and
        optionally ``rcm_link``, ``rcm_htm`` and ``jaw_limits``."""
        return cls(int(d["shaft_link"]), np.asarray(d["shaft_point"], dtype=np.float64),
                   np.asarray(d["shaft_axis"], dtype=np.float64), d.get("rcm_link"),
                   None if d.get("rcm_htm") is None else np.asarray(d["rcm_htm"], dtype=np.float64),
                   None if d.get("jaw_limits") is None else np.asarray(d["jaw_limits"],
                                                                      dtype=np.float64))


def closest_point_to_lines(points: Any, directions: Any) -> tuple[np.ndarray, float]:
    """The point nearest to a bundle of lines in the least-squares sense, and the largest
    distance from it to any of them.

    Args:
        points: (k, 3) a point of each line; directions: (k, 3) each line's direction.

    Returns:
        (c (3,), worst distance, m). Minimises sum_i |(I - u_i u_i^T)(c - p_i)|^2.
    """
    P = as_finite_array(points, "points").reshape(-1, 3)
    U = as_finite_array(directions, "directions").reshape(-1, 3)
    U = U / np.linalg.norm(U, axis=1, keepdims=True)
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for p, u in zip(P, U):
        M = np.eye(3) - np.outer(u, u)
        A += M
        b += M @ p
    c = np.linalg.lstsq(A, b, rcond=None)[0]
    worst = max(float(np.linalg.norm((np.eye(3) - np.outer(u, u)) @ (c - p))) for p, u in zip(P, U))
    return c, worst
