"""Ready-made scenes. :func:`thesis` is the experiment of the thesis (section 3.3).

Five walls (boxes rotated by roty(-pi/2)) that leave holes, the target below one of them, the
chest's five boxes, and the start configuration of arm index 1. Values: the thesis (docs/method.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collision.primitives import Box
from .robots.davinci import DaVinci, create_davinci
from .robots.manipulator import Manipulator, RigidBody
from .spatial import rotx, roty, rotz, trn

__all__ = ["Scene", "thesis", "THESIS_WALLS"]

#: (name, centre (m), width, depth, height) of the thesis's walls, before roty(-pi/2).
THESIS_WALLS = (
    ("wall1", (-0.3, 0.5, 0.8), 0.05, 0.2, 1.4),
    ("wall2", (-0.3, 1.1, 0.8), 0.05, 0.2, 1.4),
    ("wall3", (-0.9, 0.75, 0.8), 0.05, 0.6, 0.2),
    ("wall4", (-0.2, 0.75, 0.8), 0.05, 0.6, 0.5),
    ("wall5", (0.5, 0.8, 0.8), 0.05, 0.8, 0.2),
)


@dataclass
class Scene:
    """An experiment: the cart, the arm to drive, obstacles, chest, target and start q."""

    davinci: DaVinci
    arm: Manipulator
    arm_index: int
    walls: list[Box]
    chest: RigidBody
    target: np.ndarray
    q_start: np.ndarray


def thesis() -> Scene:
    """The thesis experiment: arm index 1 from its start pose to the target among five walls.

    Start: q0 with (1-based) q4 = -179 deg, q5 = -90 deg, q6 = -120 deg, q7 = -110 deg, q8 = 0.
    Target: trn(-0.5, 0.7, 0.7) rotx(130 deg) rotz(-100 deg) rotz(-12 deg).
    """
    davinci = create_davinci()
    arm = davinci.arms[1]
    walls = [Box(trn(c) @ roty(-np.pi / 2), w, d, h, name=n) for n, c, w, d, h in THESIS_WALLS]
    target = trn([-0.5, 0.7, 0.7]) @ rotx(np.deg2rad(130)) @ rotz(np.deg2rad(-100)) \
        @ rotz(np.deg2rad(-12))
    q = arm.q0.copy()
    q[3], q[4], q[5], q[6], q[7] = np.deg2rad([-179.0, -90.0, -120.0, -110.0, 0.0])
    return Scene(davinci, arm, 1, walls, davinci.chest, target, q)
