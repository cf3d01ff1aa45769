"""Ready-made scenes. :func:`thesis` is the experiment of the thesis (section 3.3).

Five walls (boxes rotated by roty(-pi/2)) that leave holes, the target below one of them, the
chest's five boxes, and the start configuration of arm index 1. Values: the thesis (docs/method.md).

:func:`random_thesis` draws thesis-like scenes (the walls moved, tilted and rescaled; random
reachable targets) for safety tests and benchmarks; :func:`start_is_clear` says whether a
scene's start keeps every controlled pair at d_safe.

:func:`four_arms` is the whole cart at work (three arms sent towards one point);
:func:`random_four_arms` draws held-out four-arm scenes like it (random starts and targets in
a shared workspace, every start clear); :func:`four_arm_clearance` measures a four-arm start.

:func:`laparoscopy` (``scene_laparoscopy``) is a laparoscopy: a patient body with a port per
arm, each arm's remote centre at its port, targets inside the body moving as a surgeon's hands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .collision.primitives import Box
from .robots.davinci import DaVinci, create_davinci
from .robots.manipulator import Manipulator, RigidBody
from .scene_laparoscopy import LaparoscopyScene, laparoscopy
from .spatial import rotx, roty, rotz, trn

__all__ = ["Scene", "FourArmScene", "four_arms", "random_four_arms", "thesis", "random_thesis",
           "start_is_clear", "four_arm_clearance", "THESIS_WALLS", "LaparoscopyScene",
           "laparoscopy"]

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
        target = arm.fkm(_near(arm, base.q_start, rng, TARGET_SPREAD_REVOLUTE,
                               TARGET_SPREAD_PRISMATIC, np.arange(arm.n)))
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
    after the turn every arm-to-arm pair is >= 3.2 cm apart (the column boxes of
    neighbouring arms, which touch by design, excepted: ``DaVinci.arm_pairs_excluded``),
    every self pair >= 2.3 cm and the chest >= 1.08 cm (arm 1's column cylinder by the
    tower; arm 0's link 1 box is 1.49 cm from it) (measured).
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


def four_arm_clearance(davinci: DaVinci, q: list, obstacles: Any = (),
                       chest: RigidBody | None = None) -> dict[str, float]:
    """The closest certified distance (m, ``dist - gap`` at a tight tolerance: a lower bound
    of the true distance; minus the depth for an overlap) of every family of pairs a
    :class:`~.control.multi.MultiArmController` keeps apart, for the four arms at ``q`` (one
    configuration per arm): ``"arms"`` (every pair of arms, without
    ``davinci.arm_pairs_excluded``), ``"obstacles"``, ``"chest"`` (without each arm's
    ``chest_excluded``) and ``"self"``. A family without pairs gives inf."""
    arms = list(davinci.arms)
    if not isinstance(q, (list, tuple)) or len(q) != len(arms):
        raise ValueError(f"q must hold one configuration per arm ({len(arms)})")

    def low(rows: Any, keep: np.ndarray | None = None) -> float:
        if not len(rows):
            return float("inf")
        v = np.where(rows.intersecting, rows.dist, rows.dist - rows.gap)
        if keep is not None:
            v = v[keep]
        return float(v.min()) if v.size else float("inf")

    out = {"arms": np.inf, "obstacles": np.inf, "chest": np.inf, "self": np.inf}
    tol = 1e-10
    for i, a in enumerate(arms):
        if obstacles is not None and len(obstacles):
            out["obstacles"] = min(out["obstacles"], low(a.compute_dist(obstacles, q[i],
                                                                        tol=tol)))
        if chest is not None:
            out["chest"] = min(out["chest"], low(a.compute_dist_chest(chest, q[i], tol=tol)))
        out["self"] = min(out["self"], low(a.compute_dist_auto(q[i], tol=tol)))
        for j in range(i + 1, len(arms)):
            r = a.compute_dist_arm(arms[j], q[i], q[j], tol=tol,
                                   exclude=davinci.arm_pairs_excluded)
            out["arms"] = min(out["arms"], low(r))
    return {k: float(v) for k, v in out.items()}


#: Half-width of the random start around :func:`four_arms`'s start (:func:`random_four_arms`):
#: active revolute joints, rad; active prismatic joints, fraction of their range.
START_SPREAD_REVOLUTE = 0.15
START_SPREAD_PRISMATIC = 0.05


def _near(arm: Manipulator, q0: np.ndarray, rng: np.random.Generator, rev_spread: float,
          pri_spread: float, joints: np.ndarray) -> np.ndarray:
    """q0 with ``joints`` moved by uniform amounts (revolute: up to ``rev_spread`` rad,
    prismatic: ``pri_spread`` of the range), the coupled joints following their leaders
    (their offsets at q0 kept), clipped to the joint limits."""
    lim = arm.joint_limits
    rev = np.asarray(arm.kernel_arrays.revolute, dtype=bool)
    span = np.where(rev, rev_spread, pri_spread * (lim[:, 1] - lim[:, 0]))
    move = np.zeros(arm.n)
    move[joints] = 1.0
    q = q0 + rng.uniform(-1.0, 1.0, arm.n) * span * move
    for cp in arm.couplings:
        q[cp.follower] = (q0[cp.follower] - cp.ratio * q0[cp.leader]) + cp.ratio * q[cp.leader]
    return np.clip(q, lim[:, 0], lim[:, 1])


def random_four_arms(seed: int, converge: tuple[float, float] = (0.5, 0.85),
                     meet_shift: float = 0.05, none_prob: float = 0.25,
                     sharing: Sequence[int] = (0, 1, 3), d_safe: float = 0.01,
                     max_tries: int = 200) -> FourArmScene:
    """A held-out four-arm scene like :func:`four_arms`, the same for the same ``seed``: for
    checking that :class:`~.control.multi.MultiArmController` keeps every pair apart on scenes
    nobody tuned it on (issue 12, "How it will be checked").

    Drawn with ``numpy.random.default_rng(seed)``:

    - the start: :func:`four_arms`'s start with every arm's active joints moved by up to
      ``START_SPREAD_REVOLUTE`` rad (``START_SPREAD_PRISMATIC`` of a prismatic joint's
      range; the coupled joints follow their leaders; setup joints as they are, since staff
      place them), redrawn until every pair the controller keeps apart is at >= ``d_safe``
      (:func:`four_arm_clearance`: arm-to-arm without ``arm_pairs_excluded``, the table, the
      chest without ``chest_excluded``, self);
    - a target per arm: the tool's pose at a random configuration near the start (as
      :func:`random_thesis`: active joints moved by up to ``TARGET_SPREAD_REVOLUTE`` rad or
      ``TARGET_SPREAD_PRISMATIC`` of the range), so its orientation is one the arm can take;
      the ``sharing`` arms (by default 0, 1 and 3, on the same side of the cart; arm 2 faces
      them from the other side, 3.5 m away) then have their tips pulled a uniform fraction in
      ``converge`` of the way to one common point (the centroid of their tips plus a uniform
      offset of up to ``meet_shift`` per axis), so they have to share a small space; each
      target is then None (that arm only avoids) with probability ``none_prob``, but at least
      two sharing arms keep theirs;
    - a patient table (1.2 x 0.8 x 0.1 m) under the common point, its top 20 cm below the
      lowest tool tip of the start and of the targets.

    Args:
        seed: a non-negative integer.
        converge: (lo, hi), 0 <= lo <= hi <= 1: how far each sharing tip is pulled.
        meet_shift: largest offset of the common point per axis, m (>= 0).
        none_prob: probability that an arm has no task, in [0, 1].
        sharing: indices (at least two, distinct, in 0..3) of the arms sent towards it.
        d_safe: the clearance the start keeps, m (>= 0).
        max_tries: starts drawn before giving up (RuntimeError), integer >= 1.

    Raises:
        TypeError / ValueError naming the argument; RuntimeError when no clear start is found.
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    try:
        lo, hi = converge
    except (TypeError, ValueError) as exc:
        raise TypeError(f"converge must be a pair (lo, hi) of fractions, got {converge!r}") \
            from exc
    lo, hi = _real(lo, "converge[0]"), _real(hi, "converge[1]")
    if not 0.0 <= lo <= hi <= 1.0:
        raise ValueError(f"converge must have 0 <= lo <= hi <= 1, got {converge!r}")
    meet_shift = _real(meet_shift, "meet_shift")
    if meet_shift < 0:
        raise ValueError(f"meet_shift must be >= 0 m, got {meet_shift!r}")
    none_prob = _real(none_prob, "none_prob")
    if not 0.0 <= none_prob <= 1.0:
        raise ValueError(f"none_prob must be in [0, 1], got {none_prob!r}")
    if isinstance(sharing, (str, bytes)) or not isinstance(sharing, (list, tuple, np.ndarray)):
        raise TypeError(f"sharing must be a sequence of arm indices, got "
                        f"{type(sharing).__name__}")
    for k in sharing:
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"sharing must hold arm indices (integers), got {k!r}")
    share = [int(k) for k in sharing]
    if len(share) < 2 or len(set(share)) != len(share) or not all(0 <= k <= 3 for k in share):
        raise ValueError(f"sharing must hold at least two distinct arm indices in 0..3, got "
                         f"{sharing!r}")
    d_safe = _real(d_safe, "d_safe")
    if d_safe < 0:
        raise ValueError(f"d_safe must be >= 0 m, got {d_safe!r}")
    if isinstance(max_tries, (bool, np.bool_)) or not isinstance(max_tries, (int, np.integer)) \
            or max_tries < 1:
        raise ValueError(f"max_tries must be an integer >= 1, got {max_tries!r}")

    rng = np.random.default_rng(int(seed))
    base = four_arms()
    davinci, arms = base.davinci, list(base.davinci.arms)
    active = [a.active_joints for a in arms]
    # targets first (they fix the table), from configurations near the base start
    tips = [a.fkm(q)[:3, 3] for a, q in zip(arms, base.q_start)]
    targets: list = []
    for a, q, act in zip(arms, base.q_start, active):
        targets.append(a.fkm(_near(a, q, rng, TARGET_SPREAD_REVOLUTE, TARGET_SPREAD_PRISMATIC,
                                   act)))
    meet = np.mean([tips[k] for k in share], axis=0) + rng.uniform(-meet_shift, meet_shift, 3)
    for k in share:
        targets[k][:3, 3] += rng.uniform(lo, hi) * (meet - targets[k][:3, 3])
    keep = rng.uniform(size=4) >= none_prob
    if keep[share].sum() < 2:                       # at least two sharing arms meet
        for k in rng.permutation(share)[:2]:
            keep[k] = True
    targets = [T if kp else None for T, kp in zip(targets, keep)]
    for tries in range(int(max_tries)):
        q = [_near(a, q0, rng, START_SPREAD_REVOLUTE, START_SPREAD_PRISMATIC, act)
             for a, q0, act in zip(arms, base.q_start, active)]
        low = min([a.fkm(qk)[2, 3] for k, (a, qk) in enumerate(zip(arms, q)) if k in share]
                  + [T[2, 3] for k, T in enumerate(targets) if T is not None and k in share])
        table = Box(trn([meet[0], meet[1], low - 0.25]), 1.2, 0.8, 0.1, name="table")
        clear = four_arm_clearance(davinci, q, [table], davinci.chest)
        if min(clear.values()) >= d_safe:
            return FourArmScene(davinci, [table], davinci.chest, targets, q)
    raise RuntimeError(f"random_four_arms(seed={seed}): no start with every pair at >= "
                       f"d_safe = {d_safe} m in {max_tries} tries")
