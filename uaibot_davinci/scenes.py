"""Ready-made scenes. :func:`thesis` is the experiment of the thesis (section 3.3).

Five walls (boxes rotated by roty(-pi/2)) that leave holes, the target below one of them, the
chest's five boxes, and the start configuration of arm index 1. Values: the thesis (docs/method.md).

:func:`random_thesis` draws thesis-like scenes (the walls moved, tilted and rescaled; random
reachable targets) for safety tests and benchmarks; :func:`start_is_clear` says whether a
scene's start keeps every controlled pair at d_safe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .collision.primitives import Box
from .robots.davinci import DaVinci, create_davinci
from .robots.manipulator import Manipulator, RigidBody
from .spatial import rotx, roty, rotz, trn

__all__ = ["Scene", "FourArmScene", "four_arms", "thesis", "random_thesis", "start_is_clear",
           "THESIS_WALLS"]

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


#: Half-width of the random target configurations around the start (:func:`random_thesis`):
#: revolute joints in rad; prismatic joints as a fraction of their range.
TARGET_SPREAD_REVOLUTE = 0.6
TARGET_SPREAD_PRISMATIC = 0.25


def _real(value: object, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def random_thesis(seed: int, shift: float = 0.065, turn_deg: float = 15.0,
                  scale: tuple[float, float] = (0.2, 2.0),
                  thesis_target_prob: float = 0.3) -> Scene:
    """A random thesis-like scene, the same for the same ``seed``.

    Starts from :func:`thesis` (same cart, arm index 1, chest and start configuration) and
    draws, with ``numpy.random.default_rng(seed)``:

    - every wall moved by a uniform offset in [-shift, shift] per world axis (up to
      sqrt(3) shift, about 11 cm by default), turned about its centre by two uniform angles
      in [-turn_deg, turn_deg] about the world x and y axes (the thesis walls are horizontal
      plates: this tilts them), and rescaled (all three sides) by one uniform factor in
      ``scale`` per wall;
    - the target: the thesis's with probability ``thesis_target_prob``, else the end
      effector's pose at a random configuration near the start (each independent joint moved
      by up to ``TARGET_SPREAD_REVOLUTE`` rad, or ``TARGET_SPREAD_PRISMATIC`` of a prismatic
      joint's range; the coupled joints follow their leaders as at the start; then clipped to
      the joint limits), so it is reachable by the arm (not necessarily without collision).

    The start may touch or overlap a wall (a large wall moved onto the arm): check it with
    :func:`start_is_clear`.

    Args:
        seed: a non-negative integer.
        shift: maximum offset per axis, m (>= 0).
        turn_deg: maximum tilt about each of the two axes, degrees, in [0, 180].
        scale: (lo, hi) range of the size factor, 0 < lo <= hi.
        thesis_target_prob: probability of the thesis target, in [0, 1].

    Raises:
        TypeError / ValueError naming the argument.
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    shift = _real(shift, "shift")
    if shift < 0:
        raise ValueError(f"shift must be >= 0 m, got {shift!r}")
    turn_deg = _real(turn_deg, "turn_deg")
    if not 0 <= turn_deg <= 180:
        raise ValueError(f"turn_deg must be in [0, 180] degrees, got {turn_deg!r}")
    try:
        lo, hi = scale
    except (TypeError, ValueError) as exc:
        raise TypeError(f"scale must be a pair (lo, hi) of factors, got {scale!r}") from exc
    lo, hi = _real(lo, "scale[0]"), _real(hi, "scale[1]")
    if not 0 < lo <= hi:
        raise ValueError(f"scale must have 0 < lo <= hi, got {scale!r}")
    p = _real(thesis_target_prob, "thesis_target_prob")
    if not 0 <= p <= 1:
        raise ValueError(f"thesis_target_prob must be in [0, 1], got {thesis_target_prob!r}")

    rng = np.random.default_rng(int(seed))
    base = thesis()
    turn = np.deg2rad(turn_deg)
    walls = []
    for name, c, w, d, h in THESIS_WALLS:
        offset = rng.uniform(-shift, shift, 3)
        ax, ay = rng.uniform(-turn, turn, 2)
        k = rng.uniform(lo, hi)
        pose = trn(np.asarray(c) + offset) @ rotx(ax) @ roty(ay) @ roty(-np.pi / 2)
        walls.append(Box(pose, k * w, k * d, k * h, name=name))
    arm = base.arm
    if rng.uniform() < p:
        target = base.target
    else:
        q0 = base.q_start
        lim = arm.joint_limits
        rev = np.asarray(arm.kernel_arrays.revolute, dtype=bool)
        span = np.where(rev, TARGET_SPREAD_REVOLUTE,
                        TARGET_SPREAD_PRISMATIC * (lim[:, 1] - lim[:, 0]))
        q = q0 + rng.uniform(-1.0, 1.0, arm.n) * span
        for cp in arm.couplings:                 # followers keep their offset at the start
            q[cp.follower] = (q0[cp.follower] - cp.ratio * q0[cp.leader]) + cp.ratio * q[cp.leader]
        q = np.clip(q, lim[:, 0], lim[:, 1])
        target = arm.fkm(q)
    return Scene(base.davinci, arm, base.arm_index, walls, base.chest, target, base.q_start)


def start_is_clear(scene: Scene, d_safe: float = 0.01) -> bool:
    """Whether every pair the controller keeps apart is at >= ``d_safe`` (m) at the start
    ``scene.q_start``: the arm against every wall and the chest (without the model's
    ``arm.chest_excluded`` parts), and against itself (``arm.compute_dist_auto``)."""
    from .analysis import min_distance

    d_safe = _real(d_safe, "d_safe")
    if d_safe < 0:
        raise ValueError(f"d_safe must be >= 0 m, got {d_safe!r}")
    arm, q = scene.arm, scene.q_start
    if min_distance(arm, scene.walls, q, chest=scene.chest) < d_safe:
        return False
    return bool(arm.compute_dist_auto(q).min_dist >= d_safe)


@dataclass
class FourArmScene:
    """The whole cart at work: ``davinci`` (use ``davinci.arms``), ``obstacles`` (the patient
    table), ``chest``, one target per arm (None: that arm only avoids) and one start
    configuration per arm (``q_start``)."""

    davinci: DaVinci
    obstacles: list
    chest: RigidBody
    targets: list
    q_start: list


def four_arms(converge: float = 0.7) -> FourArmScene:
    """Three arms (0, 1 and 3, on the same side of the cart) sent towards one point, as their
    instruments meet at a surgical site, arm 2 without a task; a patient table below them.

    The targets keep each tool's start orientation and move its tip ``converge`` of the way
    to the centroid of the three tips (0.7: the tips end about 10-25 cm apart, so the arms
    have to share a small space). The start is every arm's ``q0`` with arm 0's first setup
    rotation (joint 1) turned by 0.05 rad: at q0 arm 0's link 7 is 6 mm from arm 1's link 8,
    after the turn every arm-to-arm pair is >= 3.2 cm apart (the first links, which share
    the column, excepted: ``DaVinci.arm_pairs_excluded``), every self pair >= 2.3 cm and the
    chest >= 2.7 cm (measured).
    """
    if isinstance(converge, bool) or not isinstance(converge, (int, float)) \
            or not 0.0 <= converge <= 1.0:
        raise ValueError(f"converge must be a number in [0, 1], got {converge!r}")
    davinci = create_davinci()
    arms = davinci.arms
    q = [a.q0.copy() for a in arms]
    q[0][1] += 0.05
    tips = [arms[k].fkm(q[k]) for k in range(4)]
    meet = np.mean([tips[k][:3, 3] for k in (0, 1, 3)], axis=0)
    targets: list = [None] * 4
    for k in (0, 1, 3):
        T = tips[k].copy()
        T[:3, 3] += converge * (meet - T[:3, 3])
        targets[k] = T
    low = min(tips[k][2, 3] for k in (0, 1, 3))
    table = Box(trn([meet[0], meet[1], low - 0.25]), 1.2, 0.8, 0.1, name="table")
    return FourArmScene(davinci, [table], davinci.chest, targets, q)
