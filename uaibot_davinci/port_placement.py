"""Where a laparoscopy's patient lies and how each arm is placed at its port.

- :func:`patient_body`: the patient as boxes (:class:`PatientBody`): the abdominal wall with
  a square hole at each port, the cavity's sides and back, the table;
- :func:`port_ik`: an arm's remote centre (``arm.rcm(q)``) put at a port and its shaft aimed,
  Levenberg-Marquardt on the public forward kinematics; :func:`set_depth`: the tip slid
  along the shaft to a depth past the port;
- :func:`place_arms`: every arm of a cart placed at its port, clear of the body, the chest,
  itself and the other arms (several starts per arm, the best combination).

``scene_laparoscopy.laparoscopy`` builds the scene from these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .collision.primitives import Box
from .robots.davinci import DaVinci
from .robots.manipulator import Manipulator
from .spatial import trn
from .validation import as_count, as_gain, as_htm, as_vector

__all__ = ["PlacementError", "PatientBody", "patient_body", "port_ik", "set_depth",
           "insertion_joint",
           "place_arms", "CAVITY_HALF", "WALL", "HOLE_HALF", "TABLE", "START_DEPTH",
           "NOMINAL_STANDOFF"]

#: Body dimensions, m: the cavity's interior half sizes (x, y, z), the wall thickness, the
#: half side of a port's hole, the table's size and thickness.
CAVITY_HALF = (0.2, 0.17, 0.11)
WALL = 0.015
HOLE_HALF = 0.04
TABLE = (1.0, 0.6, 0.05)
#: Where each tip starts: this far along its shaft past the port, m.
START_DEPTH = 0.04
#: An arm without an exact remote centre has its nominal one placed this far outside the
#: port along the shaft (m): the thesis model's is the retracted tip, at the holder's end.
NOMINAL_STANDOFF = 0.07
#: How far below its remote centre (m) a placement's start may have a link (see _starts).
STANDOFF_BELOW = 0.03
#: The distinct placements per arm the combination search compares: an arm without an
#: exact remote centre (the thesis model's), one with (the dVRK's: its large parallelograms
#: fill the space over the patient, and the placement that leaves room for the others is
#: often not among the ones with the most clearance of their own).
KEEP = 6
KEEP_EXACT = 40
#: The parked configurations of an arm without a port that the search compares (drawn
#: clear of the body; see _park).
PARK_KEEP = 150
#: When no combination of the placements found is clear, the search is made once more
#: with this many times the starts (more distinct placements per arm to combine).
RETRY_STARTS = 3


class PlacementError(ValueError, RuntimeError):
    """No placement of the arms at their ports is clear (an arm or the body in the way): a
    ValueError, since the scene's arguments (the body, the ports) are what must change; also
    a RuntimeError, what it was before."""


# ---------------------------------------------------------------------------- the body
@dataclass(frozen=True)
class PatientBody:
    """The patient: ``htm`` (4, 4) the body frame (origin at the centre of the abdominal
    wall's outer surface, z out of the body), the cavity's interior half sizes (3,), the
    wall's thickness, the holes' half side, the ports' (x, y) in the body frame (k, 2) and
    the parts (Boxes: the wall's pieces, the sides, the back, the table)."""

    htm: np.ndarray
    cavity_half: np.ndarray
    wall: float
    hole_half: float
    ports_xy: np.ndarray
    parts: list

    @property
    def cavity_htm(self) -> np.ndarray:
        """(4, 4) the cavity's centre in the world (axes of the body frame)."""
        T = self.htm.copy()
        T[:3, 3] = self.htm[:3, :3] @ [0.0, 0.0, -self.wall - self.cavity_half[2]] \
            + self.htm[:3, 3]
        return T

    @property
    def cavity(self) -> Box:
        """The cavity (the body's inside, open only through the ports) as a Box: no link but
        an instrument's shaft may meet it."""
        h = self.cavity_half
        return Box(self.cavity_htm, 2 * h[0], 2 * h[1], 2 * h[2], name="cavity")

    def port_point(self, k: int) -> np.ndarray:
        """(3,) port k in the world: at the wall's mid-thickness."""
        x, y = self.ports_xy[k]
        return self.htm[:3, :3] @ [x, y, -0.5 * self.wall] + self.htm[:3, 3]

    def inside(self, points: Any, margin: float = 0.0) -> np.ndarray:
        """(k,) whether each world point (k, 3) lies inside the body's outer box (cavity
        and shell; shrunk by ``margin``, m)."""
        P = np.asarray(points, dtype=float).reshape(-1, 3)
        T = self.htm
        local = (P - T[:3, 3]) @ T[:3, :3]
        half = self.cavity_half + self.wall
        lo = np.array([-half[0], -half[1], -2.0 * half[2]]) + margin
        hi = np.array([half[0], half[1], 0.0]) - margin
        return np.all((local > lo) & (local < hi), axis=1)


def _wall_pieces(hx: float, hy: float, holes: np.ndarray, hh: float) -> list[tuple]:
    """The rectangle [-hx, hx] x [-hy, hy] less a square hole (half side hh) at each of
    ``holes`` (k, 2), as (cx, cy, sx, sy) rectangles: bands between the holes' y edges,
    each cut at the holes that cross it."""
    ys = sorted({-hy, hy, *np.clip(holes[:, 1] - hh, -hy, hy), *np.clip(holes[:, 1] + hh, -hy, hy)})
    out = []
    for y0, y1 in zip(ys[:-1], ys[1:]):
        if y1 - y0 < 1e-9:
            continue
        ym = 0.5 * (y0 + y1)
        cuts = sorted((x - hh, x + hh) for x, y in holes if abs(ym - y) < hh)
        x = -hx
        for a, b in cuts + [(hx, hx)]:
            if a - x > 1e-9:
                out.append((0.5 * (x + a), ym, a - x, y1 - y0))
            x = max(x, b)
    return out


def patient_body(htm: Any, ports_xy: Any, cavity_half: Any = CAVITY_HALF, wall: float = WALL,
                 hole_half: float = HOLE_HALF, table: Any = TABLE) -> PatientBody:
    """The patient's body as boxes (see :class:`PatientBody`): the wall on top with a hole at
    each port (``ports_xy`` (k, 2) in the body frame, m), the cavity's sides and back below
    it, and the table under the back.

    Raises:
        ValueError: naming a size that is not positive or a hole that leaves the wall or
        meets another.
    """
    T = as_htm(htm, "htm")
    half = np.array(cavity_half, dtype=float).reshape(3)
    if not np.all(np.isfinite(half) & (half > 0)):
        raise ValueError(f"cavity_half must be three positive half sizes, m, got {cavity_half!r}")
    wall, hh = as_gain(wall, "wall"), as_gain(hole_half, "hole_half")
    xy = np.array(ports_xy, dtype=float).reshape(-1, 2)
    if np.any(np.abs(xy) + hh >= half[:2]):
        raise ValueError(f"every port's hole (half side {hh} m) must lie inside the wall "
                         f"(half sizes {half[:2]} m), got ports {xy.tolist()}")
    for i in range(len(xy)):
        for j in range(i):
            if np.max(np.abs(xy[i] - xy[j])) < 2 * hh:
                raise ValueError(f"the holes of ports {j} and {i} overlap: ports must be "
                                 f"more than {2 * hh} m apart")
    tab = np.array(table, dtype=float).reshape(3)
    if not np.all(np.isfinite(tab) & (tab > 0)):
        raise ValueError(f"table must be (length, width, thickness) > 0, m, got {table!r}")
    hx, hy = half[0] + wall, half[1] + wall
    depth = 2 * half[2]
    zc = -wall - half[2]                                # the cavity's centre height

    def box(name: str, c: Sequence[float], sx: float, sy: float, sz: float) -> Box:
        return Box(T @ trn(c), sx, sy, sz, name=name)

    parts = [box(f"abdominal_wall_{i}", (cx, cy, -0.5 * wall), sx, sy, wall)
             for i, (cx, cy, sx, sy) in enumerate(_wall_pieces(hx, hy, xy, hh))]
    parts += [box("side_head", (hx - 0.5 * wall, 0.0, zc), wall, 2 * hy, depth),
              box("side_feet", (-hx + 0.5 * wall, 0.0, zc), wall, 2 * hy, depth),
              box("side_left", (0.0, hy - 0.5 * wall, zc), 2 * hx - 2 * wall, wall, depth),
              box("side_right", (0.0, -hy + 0.5 * wall, zc), 2 * hx - 2 * wall, wall, depth),
              box("back", (0.0, 0.0, -wall - depth - 0.5 * wall), 2 * hx, 2 * hy, wall),
              box("table", (0.0, 0.0, -2 * wall - depth - 0.5 * tab[2]), *tab)]
    return PatientBody(T, half, wall, hh, xy, parts)


# ---------------------------------------------------------------------------- the setup IK
def _coupled(arm: Manipulator, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """q with every coupled joint following its leader, its offset kept as at ``ref``."""
    for cp in arm.couplings:
        q[cp.follower] = (ref[cp.follower] - cp.ratio * ref[cp.leader]) + cp.ratio * q[cp.leader]
    return q


def insertion_joint(arm: Manipulator) -> int:
    """The insertion joint: the last prismatic active joint (the instrument's slide)."""
    act = [int(j) for j in arm.active_joints if int(arm.joint_types[j]) == 1]
    if not act:
        raise ValueError(f"arm {arm.name!r} has no prismatic active joint (no insertion)")
    return act[-1]


def port_ik(arm: Manipulator, q: Any, port: Any, direction: Any = None,
            joints: Any = None, weight: float = 0.3, iters: int = 100,
            tol: float = 1e-20) -> tuple[np.ndarray, float, float]:
    """Place ``arm``'s remote centre ``arm.rcm(q)`` at ``port`` (3,), and its shaft along
    ``direction`` (3,) if given: Levenberg-Marquardt from q (n,) on the residual
    [rcm - port; weight (u - direction)] (u: the shaft's unit direction, ``shaft_line``),
    Jacobians by forward differences of the public forward kinematics, every step clipped to
    the joint limits, the coupled joints following their leaders.

    Args:
        joints: the joints moved (indices): default the setup joints when no direction is
            given, else also the active joints but the insertion (which slides the tip along
            the shaft, not the shaft).
        weight: the direction residual's weight against the position's (m per unit).
        iters: the largest number of iterations; tol: stop when the squared residual is
            below it.

    Returns:
        (q (n,), |rcm - port| m, |u - direction| (0 without a direction)).
    """
    if not isinstance(arm, Manipulator):
        raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
    q = arm.check_q(q, "q").astype(float).copy()
    if q.shape != (arm.n,):
        raise ValueError(f"q must have shape ({arm.n},), got {q.shape}")
    o = as_vector(port, "port", 3)
    u_des = None if direction is None else as_vector(direction, "direction", 3)
    if u_des is not None:
        if not np.linalg.norm(u_des) > 1e-12:
            raise ValueError("direction must be a nonzero vector")
        u_des = u_des / np.linalg.norm(u_des)
    weight, tol = as_gain(weight, "weight"), as_gain(tol, "tol", allow_zero=True)
    iters = as_count(iters, "iters", 1)
    if joints is None:
        joints = list(arm.setup_joints)
        if u_des is not None:
            ins = insertion_joint(arm)
            joints += [int(j) for j in arm.active_joints if int(j) != ins]
    joints = list(joints)
    if not joints or any(isinstance(j, bool) or not isinstance(j, (int, np.integer))
                         or not 0 <= j < arm.n for j in joints) or len(set(joints)) != len(joints):
        raise ValueError(f"joints must be distinct joint indices in 0..{arm.n - 1}, got {joints!r}")
    idx = np.array(sorted(int(j) for j in joints), dtype=np.int64)
    lim = arm.joint_limits[idx]
    ref = q.copy()

    def residual(x: np.ndarray) -> np.ndarray:
        qq = q.copy()
        qq[idx] = x
        _coupled(arm, qq, ref)
        r = arm.rcm(qq)[:3, 3] - o
        if u_des is None:
            return r
        return np.concatenate([r, weight * (arm.shaft_line(qq)[1] - u_des)])

    x = q[idx].copy()
    r = residual(x)
    cost, lam, h = float(r @ r), 1e-3, 1e-7
    for _ in range(iters):
        if cost < tol:
            break
        J = np.empty((len(r), len(idx)))
        for k in range(len(idx)):
            e = np.zeros(len(idx))
            e[k] = h
            J[:, k] = (residual(x + e) - r) / h
        g, A = J.T @ r, J.T @ J
        while lam < 1e9:
            xn = np.clip(x - np.linalg.solve(A + lam * np.eye(len(idx)), g), lim[:, 0], lim[:, 1])
            rn = residual(xn)
            if float(rn @ rn) < cost:
                x, r, cost, lam = xn, rn, float(rn @ rn), max(lam / 3.0, 1e-12)
                break
            lam *= 4.0
        else:
            break
    q[idx] = x
    _coupled(arm, q, ref)
    return q, float(np.linalg.norm(r[:3])), (float(np.linalg.norm(r[3:])) / weight
                                             if u_des is not None else 0.0)


def set_depth(arm: Manipulator, q: np.ndarray, port: np.ndarray, depth: float) -> np.ndarray:
    """q with the insertion joint set so that the tool tip lies ``depth`` (m) along the shaft
    past ``port`` (the tip slides along the shaft linearly with it), within its limits."""
    port, depth = as_vector(port, "port", 3), float(depth)
    k = insertion_joint(arm)
    u = arm.shaft_line(q)[1]

    def along(v: float) -> float:
        qq = q.copy()
        qq[k] = v
        return float((arm.fkm(qq)[:3, 3] - port) @ u)

    lo, hi = arm.joint_limits[k]
    a, b = along(lo), along(hi)
    out = q.copy()
    out[k] = lo if abs(b - a) < 1e-12 else float(np.clip(lo + (depth - a) * (hi - lo) / (b - a),
                                                         lo, hi))
    return out


# ---------------------------------------------------------------------------- placement
def _clearance(arm: Manipulator, Q: np.ndarray, obstacles: list, chest: Any) -> np.ndarray:
    """(B,) the smallest distance of the arm at each configuration of Q (B, n) to the
    obstacles, the chest (its exclusions left out) and itself (as the controller's rows)."""
    d = np.asarray(arm.compute_dist(obstacles, Q).min_dist, dtype=float)
    if chest is not None:
        d = np.minimum(d, arm.compute_dist_chest(chest, Q).min_dist)
    return np.minimum(d, arm.compute_dist_auto(Q).min_dist)


def _first_checked_link(arm: Manipulator) -> int:
    """The first link :func:`_starts` requires to stand above the remote centre: the arm
    proper (from its first active joint) for an arm with an exact centre, whose setup
    links may run below it (the dVRK's setup carriage slides on the column at the height of
    the patient's wall, far from the body); every link for one without (the thesis model,
    whose setup joints hang from above: its placements as they were)."""
    return int(min(int(j) for j in arm.active_joints)) if arm.has_rcm else 0


def _starts(arm: Manipulator, u_des: np.ndarray, rng: np.random.Generator,
            samples: int) -> np.ndarray:
    """(k, n) random configurations (``samples`` drawn over the setup joints and the active
    joints but the insertion) whose shaft points within 50 degrees of ``u_des``, whose other
    links (from :func:`_first_checked_link`) stand above the remote centre (their
    primitives' centres no more than :data:`STANDOFF_BELOW` below it: the arm over the
    patient, not under the table) and
    that keep 15 mm from themselves: where the placement's searches start."""
    ins = insertion_joint(arm)
    free = sorted({int(j) for j in arm.setup_joints}
                  | {int(j) for j in arm.active_joints if int(j) != ins})
    lim = np.clip(arm.joint_limits[free], -np.pi, np.pi)
    Q = np.repeat(arm.q0[None, :], samples, axis=0)
    Q[:, free] = rng.uniform(lim[:, 0], lim[:, 1], (samples, len(free)))
    for q in Q:
        _coupled(arm, q, arm.q0)
    Q = Q[arm.within_limits(Q)]
    ins_ = arm.instrument
    F = arm.frames(Q)
    U = np.einsum("bij,j->bi", F[:, ins_.shaft_link + 1, :3, :3], ins_.shaft_axis)
    keep = U @ u_des > math.cos(math.radians(50.0))
    Q, F = Q[keep], F[keep]
    if not len(Q):
        return Q
    P = arm.primitive_htm_from_frames(F)[:, :, 2, 3]              # (k, m) centres' heights
    first = _first_checked_link(arm)
    mine = (arm.primitive_link >= first) & (arm.primitive_link < ins_.shaft_link)
    low = np.where(mine[None, :], P, np.inf).min(axis=1)
    rz = np.array([arm.rcm(q)[2, 3] for q in Q])
    Q = Q[low > rz - STANDOFF_BELOW]
    if not len(Q):
        return Q
    return Q[arm.compute_dist_auto(Q).min_dist > 0.015]


def _unreachable(arm: Manipulator, label: str, centre: np.ndarray, u_des: np.ndarray,
                 tried: list) -> ValueError:
    """The ValueError of a port no start reached: out of reach of the arm (its remote
    centre alone, moved by the setup joints and the joints that aim the shaft, from the
    starts that came nearest, misses it by the distance named), or within reach but not
    with the shaft aimed into the body (the nearest aim's miss named, degrees)."""
    tried = sorted(tried, key=lambda c: c[1] + 0.3 * c[2])[:5]
    ins = insertion_joint(arm)
    joints = sorted({int(j) for j in arm.setup_joints}
                    | {int(j) for j in arm.active_joints if int(j) != ins})
    rp = min(port_ik(arm, q, centre, joints=joints)[1] for q, _, _ in tried)
    where = np.round(centre, 4).tolist()
    what = "remote centre" if arm.has_rcm else "nominal remote centre (its retracted tip)"
    if rp > 1e-6:
        return ValueError(f"laparoscopy: {label} is out of reach of arm {arm.name!r}: its "
                          f"{what} comes no closer than {rp * 1e3:.1f} mm to {where} m, "
                          "where it must sit (move the port or the body toward the arm)")
    q, rp, ru = tried[0]
    ang = math.degrees(2.0 * math.asin(min(1.0, 0.5 * ru)))
    return ValueError(f"laparoscopy: {label} is out of reach of arm {arm.name!r} with its "
                      f"shaft aimed into the body: the nearest placement leaves its {what} "
                      f"{rp * 1e3:.1f} mm from {where} m, where it must sit, and the shaft "
                      f"{ang:.1f} deg off its aim (the point alone is within reach, not with "
                      "that aim: move the port or the body toward the arm)")


def _candidates(arm: Manipulator, port: np.ndarray, u_des: np.ndarray, obstacles: list,
                chest: Any, rng: np.random.Generator, samples: int, starts: int,
                label: str = "the port") -> list[tuple[float, np.ndarray, float, float]]:
    """Placements of one arm at its port, most clearance first: (clearance m, q, position
    residual m, direction residual), from :func:`port_ik` started at the arm's q0 and at
    the ``starts`` configurations of :func:`_starts` nearest to the goal. An arm without an
    exact remote centre (the thesis model's is the retracted tip, at the instrument
    holder's end) has it placed :data:`NOMINAL_STANDOFF` outside the port along the shaft,
    the holder clear of the wall, the shaft line through the port all the same. Raises the
    ValueError of :func:`_unreachable` (naming ``label``) when no start reaches the port."""
    centre = port if arm.has_rcm else port - NOMINAL_STANDOFF * u_des
    Q = _starts(arm, u_des, rng, samples)
    cost = np.array([np.linalg.norm(arm.rcm(q)[:3, 3] - centre)
                     + 0.3 * np.linalg.norm(arm.shaft_line(q)[1] - u_des) for q in Q])
    out, tried = [], []
    for q in [arm.q0.copy()] + [Q[i] for i in np.argsort(cost)[:starts]]:
        q, rp, ru = port_ik(arm, q, centre, u_des)
        if rp > 1e-6 or ru > 1e-5:
            tried.append((q, rp, ru))
            continue
        q = set_depth(arm, q, port, START_DEPTH)
        if not arm.within_limits(q):
            continue
        out.append((q, rp, ru))
    if not out:
        if tried:
            raise _unreachable(arm, label, centre, u_des, tried)
        return []
    clear = _clearance(arm, np.array([c[0] for c in out]), obstacles, chest)
    return sorted(((float(c), q, rp, ru) for c, (q, rp, ru) in zip(clear, out)),
                  key=lambda c: -c[0])


def _apart(cart: DaVinci, i: int, qi: np.ndarray, j: int, qj: np.ndarray) -> np.ndarray:
    """The smallest distance (m) between arms i at qi ((n,) or (B, n)) and j at qj (n,), the
    cart's by-design exclusions left out: a float array () or (B,)."""
    a, b = cart.arms[i], cart.arms[j]
    return np.asarray(a.compute_dist_arm(b, qi, qj, exclude=cart.arm_pair_exclusions(a, b)
                                         ).min_dist, dtype=float)


def _park(cart: DaVinci, idle: list, raw: dict, obstacles: list, d_safe: float,
          rng: np.random.Generator, samples: int) -> dict:
    """Where to hold the arms without a port when their q0 is in the way (of the body or
    of the ported arms' placements), as staff park an unused arm: arm index -> a
    configuration with the instrument retracted (insertion at its lower limit), clear of the
    body, the chest and itself by d_safe + 2 cm (of the first :data:`PARK_KEEP` such
    draws), the one that leaves the most room to the ported arms' best placements (the
    smallest, over ported arms, of the largest distance to any of its 10 best candidates)
    and to the other arms without a port (those parked before it, the rest at q0)."""
    out: dict = {}
    for i in idle:
        arm = cart.arms[i]
        ins = insertion_joint(arm)
        free = sorted({int(j) for j in arm.setup_joints}
                      | {int(j) for j in arm.active_joints if int(j) != ins})
        lim = np.clip(arm.joint_limits[free], -np.pi, np.pi)
        Q = np.repeat(arm.q0[None, :], max(samples // 10, 200), axis=0)
        Q[:, free] = rng.uniform(lim[:, 0], lim[:, 1], (len(Q), len(free)))
        Q[:, ins] = arm.joint_limits[ins, 0]
        for q in Q:
            _coupled(arm, q, arm.q0)
        Q = Q[arm.within_limits(Q)]
        Q = Q[_clearance(arm, Q, obstacles, cart.chest) >= d_safe + 0.02][:PARK_KEEP] \
            if len(Q) else Q
        if not len(Q):
            continue                                   # held at q0: the search says why
        room = np.full(len(Q), np.inf)
        for k, cands in raw.items():
            best = np.full(len(Q), -np.inf)
            for c in cands[:10]:
                best = np.maximum(best, _apart(cart, i, Q, k, c[1]))
            room = np.minimum(room, best)
        for j in idle:                       # the arms parked before it, the others held
            if j != i:
                room = np.minimum(room, _apart(cart, i, Q, j, out.get(j, cart.arms[j].q0)))
        out[i] = Q[int(np.argmax(room))].copy()
    return out


def place_arms(cart: DaVinci, ported: Sequence[int], ports: list, dirs: list,
                obstacles: list, d_safe: float, seed: int, samples: int, starts: int
                ) -> tuple[list[np.ndarray], dict]:
    """Every arm's start: the ported arms at their ports, the others at their q0, or, when
    that is in the way (an arm without a port within d_safe of the body, or no placement of
    the ported arms clear of it), parked (:func:`_park`). Each ported arm's distinct
    placements clear of the body, the chest, itself and the idle arms by d_safe
    (:func:`_candidates`, the best :data:`KEEP` of them, :data:`KEEP_EXACT` for an arm with
    an exact remote centre); of every combination, the one whose smallest clearance (those
    and every pair of ported arms) is largest. Returns (q per cart arm, arm index ->
    (position residual m, direction residual, clearance m)). When no combination is clear,
    the search is made once more with :data:`RETRY_STARTS` times the starts. Raises
    ValueError for a port out of reach of its arm (:func:`_unreachable`),
    :class:`PlacementError` (a ValueError) when no placement is clear."""
    arms = list(cart.arms)
    rng = np.random.default_rng(seed)
    idle = [i for i in range(len(arms)) if i not in ported]
    near = [i for i in idle
            if float(arms[i].compute_dist(obstacles, arms[i].q0[None]).min_dist[0]) < d_safe]
    for attempt in range(2):                 # the second: RETRY_STARTS times the starts
        q0 = [a.q0.copy() for a in arms]
        n = starts if attempt == 0 else RETRY_STARTS * starts
        raw = {k: _candidates(arms[k], port, u, obstacles, cart.chest, rng, samples, n,
                              label=f"the port of arm {k} at {np.round(port, 4).tolist()} m")
               for k, port, u in zip(ported, ports, dirs)}
        if not near:
            try:
                return _combine(cart, ported, raw, q0, idle, d_safe, ports)
            except PlacementError:
                if not idle and attempt:
                    raise
        if idle:
            for i, q in _park(cart, idle, raw, obstacles, d_safe, rng, samples).items():
                q0[i] = q
            try:
                return _combine(cart, ported, raw, q0, idle, d_safe, ports, parked=True)
            except PlacementError:
                if attempt:
                    raise
    raise AssertionError("unreachable")                    # pragma: no cover


def _combine(cart: DaVinci, ported: Sequence[int], raw: dict, q0: list, idle: list,
             d_safe: float, ports: list, parked: bool = False
             ) -> tuple[list[np.ndarray], dict]:
    """:func:`place_arms`'s search over the candidates ``raw`` (arm index -> the list of
    :func:`_candidates`) with the idle arms held at their ``q0`` (``ports``: the ported
    arms' port points, for the messages)."""
    arms = list(cart.arms)
    q0 = [q.copy() for q in q0]

    def apart(i: int, qi: np.ndarray, j: int, qj: np.ndarray) -> float:
        return float(_apart(cart, i, qi, j, qj))
    held = (f" and the arms without a port {idle} " + ("parked out of the way" if parked
                                                        else "held at their q0")) if idle else ""
    for n, i in enumerate(idle):
        for j in idle[n + 1:]:
            if apart(i, q0[i], j, q0[j]) < d_safe:
                raise PlacementError(f"laparoscopy: the arms without a port {i} and {j} "
                                   f"cannot be {'parked' if parked else 'held'} d_safe = "
                                   f"{d_safe} m apart: give them ports")
    cands = {}
    for k, port in zip(ported, ports):
        kept: list = []
        for clear, q, rp, ru in raw[k]:
            clear = min([clear] + [apart(k, q, j, q0[j]) for j in idle])
            if clear >= d_safe and all(np.abs(q - c[1]).max() > 1e-3 for c in kept):
                kept.append((clear, q, rp, ru))
        if not kept:
            raise PlacementError(f"laparoscopy: arm {k} ({arms[k].name}) has no placement at "
                               f"its port {np.round(port, 3).tolist()} m clear of the body, the chest, "
                               f"itself{held} by "
                               f"d_safe = {d_safe} m (an arm or the body in the way: move "
                               "the body or give the arms)")
        cands[k] = sorted(kept, key=lambda c: -c[0])[:KEEP_EXACT if arms[k].has_rcm else KEEP]
    pairs = [(i, j) for n, i in enumerate(ported) for j in ported[n + 1:]]
    gap = {}                                  # (i, j) -> (len(cands[i]), len(cands[j])) m
    for i, j in pairs:
        Qi = np.array([c[1] for c in cands[i]])
        gap[(i, j)] = np.array([[apart(i, qi, j, cj[1]) for cj in cands[j]] for qi in Qi])
    v, sel = _best_combination(ported, cands, gap)
    if v < d_safe:
        raise PlacementError(f"laparoscopy: no placement of the arms at their ports keeps them "
                           f"d_safe = {d_safe} m apart (best {v:.4f} m): move the body "
                           "(body_centre) or the ports (order)")
    report = {}
    for k in ported:
        clear, q, rp, ru = cands[k][sel[k]]
        q0[k] = q
        report[k] = (rp, ru, min([clear] + [float(gap[(i, j)][sel[i], sel[j]])
                                            for i, j in pairs if k in (i, j)]))
    return q0, report


def _best_combination(ported: Sequence[int], cands: dict, gap: dict) -> tuple[float, dict]:
    """The combination of one candidate per ported arm whose smallest clearance (each
    candidate's own, ``cands[k][a][0]``, and each pair's ``gap[(i, j)][a, b]``) is largest,
    the first in index order among equals: (that clearance m, arm index -> candidate
    index). Evaluated over the whole grid of combinations at once."""
    shape = tuple(len(cands[k]) for k in ported)
    axis = {k: n for n, k in enumerate(ported)}

    def along(values: np.ndarray, axes: tuple) -> np.ndarray:
        s = [1] * len(shape)
        for a in axes:
            s[a] = shape[a]
        return np.asarray(values, dtype=float).reshape(s)
    V = np.full(shape, np.inf)
    for k in ported:
        V = np.minimum(V, along([c[0] for c in cands[k]], (axis[k],)))
    for (i, j), g in gap.items():
        V = np.minimum(V, along(g, (axis[i], axis[j])))
    flat = int(np.argmax(V))
    idx = np.unravel_index(flat, shape)
    return float(V.reshape(-1)[flat]), {k: int(idx[axis[k]]) for k in ported}
