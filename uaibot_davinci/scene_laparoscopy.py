"""A laparoscopy on the patient-side cart: a patient body, a port per arm, targets inside.

:func:`laparoscopy` builds it for either model of the cart (``create_davinci(model=...)``):

- the **patient body** on a table, made of boxes: the abdominal cavity's floor (the back), its
  four sides and the abdominal wall on top, the wall built of several boxes around a square
  hole at each port (as the thesis's walls leave holes), so that the body's only openings are
  the ports. Every part is an obstacle of every link (the instrument shaft included: it
  passes through its hole, kept d_safe from the hole's edges by the collision rows);
- a **port** per arm on the wall (a frame: origin at the wall's mid-thickness, z along the
  shaft into the body), and the arm placed so that its remote centre ``arm.rcm(q)`` sits at
  the port with the shaft pointing at its work site (:func:`port_ik`: Levenberg-Marquardt on
  the public forward kinematics over the setup joints, and the active ones that aim the
  shaft; several starts per arm, the combination with the most clearance kept; the
  residuals reported). An arm without an exact centre (the thesis model's is nominal: the
  retracted tip, at the instrument holder's end) has it placed
  ``port_placement.NOMINAL_STANDOFF`` outside the port along the shaft, so that the holder
  stays clear of the wall; its shaft line passes through the port all the same;
- **per model**: the thesis model's patient lies at :data:`THESIS_BODY_CENTRE`, its arms 0,
  1 and 3 through ports in a row along the world y (arm 2, across the cart, stays at its q0
  and only avoids). The dVRK cart's patient lies under the arms' remote centres at q0 (the
  wall's outer surface at their mean x and y, at the lowest one's height), all four arms
  through ports in a row across the cart's front (the world x: :data:`BODY_YAW`), PSM1, the
  ECM, PSM2 and PSM3 side by side as their setup joints hold them, 0.13 m apart
  (:data:`PORT_SPACING`); the setup joints are solved so that each exact remote centre sits
  on its port (residual below 1e-9 m) and then locked. The endoscope (ECM) enters by its own
  port too (its scope must, to see inside) and is held: its tip's target stays at its work
  site (:data:`HELD`) while the PSMs move as the surgeon's hands;
- the **tasks**, in the port's frame, as a surgeon's hands move the tips at the console: a
  slow smooth closed path around the work site (or a fixed point), the tool-tip position
  (:class:`~.control.port.PortTipTask`) for an arm without a wrist (the thesis model's three
  active joints), the tip's pose for an arm with one (the orientation the arm starts with,
  moving with the port frame), as a rotation vector
  (:class:`~.control.tasks.AxisAnglePoseTask`: the thesis's axis rows, 1 - cos of each
  axis's angle, are flat at zero error, and the dVRK's orientation lagged 1.5-2 degrees
  while the shaft pivots; with the rotation vector it stays within 0.01 degree);
- a :class:`~.control.port.PortConstraint` per arm (the shaft within ``eps`` of its port).
  With the thesis model, which has no remote centre of motion, the setup joints stay free
  (the port constraint takes the centre's place); with an exact one they are locked, as in
  surgery.

The result (:class:`LaparoscopyScene`) gives what a controller takes:
``QPController(sc.cart.arms[k], **sc.controller_kwargs(k))`` or
``MultiArmController(list(sc.cart.arms), **sc.multi_kwargs())`` (or
:meth:`LaparoscopyScene.controller` and :meth:`LaparoscopyScene.multi_controller`). Both
controllers check the port constraints' true distances at every step's end (one arm:
``guarantee.enforce_measured``; a cart: ``control.cart_check``), so each shaft stays within
eps - :data:`PORT_MARGIN` + 1e-5 m of its port.
"""

from __future__ import annotations

import copy
import inspect
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .control.controller import QPController
from .control.multi import MultiArmController
from .control.port import PortConstraint, PortTipTask, line_point_distance
from .control.tasks import AxisAnglePoseTask
from .robots.davinci import DaVinci, create_davinci
from .port_placement import (CAVITY_HALF, HOLE_HALF, WALL, PatientBody, patient_body,
                             place_arms, port_ik)
from .spatial import rotz, trn
from .validation import as_count, as_gain, as_vector

__all__ = ["LaparoscopyScene", "PatientBody", "laparoscopy", "port_ik", "patient_body",
           "surgeon_path", "make_cart", "MODELS"]

#: The cart models the scene knows (``create_davinci(model=...)``).
MODELS = ("thesis", "dvrk")
#: The thesis model's arms with a port: arm 2 stands 3.5 m across the cart, out of reach of
#: a patient the other three can share; it stays at its q0 and only avoids.
THESIS_PORT_ARMS = (0, 1, 3)
#: Where the thesis model's patient lies: the centre of the abdominal wall's outer surface
#: (world, m), in front of the cart, where the three arms can all aim down at it.
THESIS_BODY_CENTRE = (1.0, -0.4, 0.5)
#: The body's yaw about the world z (rad) per model: its y axis, along which the ports lie,
#: runs across the cart's front. The thesis model's arms stand along the world y; the dVRK's
#: setup joints hold PSM1, the ECM, PSM2 and PSM3 side by side along the world x (their
#: remote centres at q0 at x = -0.07, -0.03, 0.04 and 0.36 m), reaching out along y.
BODY_YAW = {"thesis": 0.0, "dvrk": -0.5 * math.pi}
#: The arms, by model, whose target stays at their work site while the others move: the
#: endoscope, held (the surgeon moves the instruments; the camera is moved between them).
HELD = {"dvrk": ("ECM",)}
#: The clearance the port constraints keep inside eps, m (a little room, so that the step-end
#: checks seldom have to shorten a step; the promise eps + 1e-5 m holds without it).
PORT_MARGIN = 2e-4
#: The ports' spacing across the body per model, m (the dVRK's parallelograms are wider).
PORT_SPACING = {"thesis": 0.11, "dvrk": 0.13}
#: The work site of a port: this deep below the wall (m), pulled toward the body's centre
#: line by this fraction of the port's offset (the shafts converge, their tips stay apart).
SITE_DEPTH = 0.09
SITE_PULL = 0.3


def make_cart(model: str = "thesis") -> DaVinci:
    """The cart of ``model`` (one of :data:`MODELS`): ``create_davinci()`` for the thesis
    model, ``create_davinci(model=...)`` otherwise; a model this build cannot make is a
    ValueError that says so."""
    if not isinstance(model, str):
        raise TypeError(f"model must be a str, one of {MODELS}, got {type(model).__name__}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if model == "thesis":
        return create_davinci()
    if "model" not in inspect.signature(create_davinci).parameters:
        raise ValueError(f"model {model!r} is not available in this build: create_davinci() "
                         "makes only the thesis model (use model='thesis')")
    try:
        return create_davinci(model=model)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"model {model!r} is not available: {exc}") from exc


# ---------------------------------------------------------------------------- the scene
def surgeon_path(base: np.ndarray, amplitude: float, period: float,
                 phase: float) -> Callable[[float], np.ndarray]:
    """A surgeon's hand at the console, as the tip's target in the port's frame: a slow
    smooth closed figure (a Lissajous 1:2 across the shaft, a gentle push along it) about
    ``base`` (3,), ``amplitude`` m, ``period`` s, starting ``phase`` rad into it. It starts
    at rest: the motion fades in over the first quarter period."""
    base = as_vector(base, "base", 3)
    amplitude = as_gain(amplitude, "amplitude", allow_zero=True)
    period = as_gain(period, "period")
    phase = float(as_vector([phase], "phase", 1)[0])
    w = 2 * math.pi / period

    def at(t: float) -> np.ndarray:
        s = min(1.0, t / (0.25 * period))
        ramp = s * s * (3.0 - 2.0 * s)                 # smoothstep: no jump in velocity
        a = w * t + phase
        return base + ramp * amplitude * np.array([math.sin(a), 0.5 * math.sin(2 * a),
                                                   0.5 * (1.0 - math.cos(a))])
    return at


@dataclass
class LaparoscopyScene:
    """A laparoscopy (see the module).

    Attributes:
        cart: the cart; model: its model's name. port_arms: the indices of the arms with a
            port. q0: the start, one configuration per cart arm. body: the
            :class:`PatientBody`; obstacles: its parts (every arm avoids them).
        ports: arm index -> (4, 4) the port's frame (z into the body along the start's
            shaft). targets: arm index -> callable t -> the tip's target in the world (3,)
            or (4, 4). tasks: arm index -> the arm's tasks. port_constraints: arm index ->
            its :class:`PortConstraint`. setup: arm index -> (the remote centre's distance to
            its goal, m: the port, or the standoff point for a nominal centre; the shaft
            direction's error |u - u_site|; the start's smallest clearance, m, over the
            body, the chest, the arm itself and the other arms), the placement's residuals.
            lock_setup: whether the setup joints are locked (exact remote centres). eps,
            d_safe: m. period: the surgeon's motion's period, s (0: fixed targets).
    """

    cart: DaVinci
    model: str
    port_arms: tuple
    q0: list
    body: PatientBody
    obstacles: list
    ports: dict
    targets: dict
    tasks: dict
    port_constraints: dict
    setup: dict
    lock_setup: bool
    eps: float
    d_safe: float
    period: float = 0.0

    def __repr__(self) -> str:
        names = [self.cart.arms[k].name for k in self.port_arms]
        moving = f"moving (period {self.period:g} s)" if self.period else "fixed"
        return (f"LaparoscopyScene(model {self.model!r}, ports for {names}, {moving} targets, "
                f"{len(self.obstacles)} body parts, eps {self.eps:g} m, d_safe {self.d_safe:g} m, "
                f"lock_setup={self.lock_setup})")

    def _index(self, k: Any) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k not in self.ports:
            raise ValueError(f"arm index must be one of the ported arms {list(self.port_arms)}, "
                             f"got {k!r}")
        return int(k)

    def controller_kwargs(self, k: int) -> dict:
        """What ``QPController(cart.arms[k], **...)`` takes for arm k alone: its tasks, the
        body, the chest, the other arms held at their starts, its port constraint
        (``extra_constraints``), the setup lock and d_safe. The tasks are copies (a task
        keeps its moving target's state), so that controllers made from one scene do not
        share them."""
        k = self._index(k)
        others = [i for i in range(len(self.cart.arms)) if i != k]
        return dict(tasks=copy.deepcopy(list(self.tasks[k])), obstacles=self.obstacles, chest=self.cart.chest,
                    other_arms=[self.cart.arms[i] for i in others],
                    q_others=[self.q0[i] for i in others],
                    extra_constraints=[self.port_constraints[k]],
                    lock_setup=self.lock_setup, d_safe=self.d_safe)

    def multi_kwargs(self) -> dict:
        """What ``MultiArmController(cart.arms, **...)`` takes for the whole cart: every
        ported arm's tasks (None for the others), the body, the chest, every port constraint
        (each writes rows for its own arm only), the setup lock and d_safe (tasks copied,
        as :meth:`controller_kwargs`)."""
        targets = [copy.deepcopy(list(self.tasks[i])) if i in self.tasks else None
                   for i in range(len(self.cart.arms))]
        return dict(targets=targets, obstacles=self.obstacles, chest=self.cart.chest,
                    extra_constraints=[self.port_constraints[i] for i in self.port_arms],
                    lock_setup=self.lock_setup, d_safe=self.d_safe)

    def controller(self, k: int, **kw: Any) -> QPController:
        """A :class:`~.control.controller.QPController` for arm k (``kw``: more of its
        keywords)."""
        return QPController(self.cart.arms[self._index(k)], **{**self.controller_kwargs(k), **kw})

    def multi_controller(self, **kw: Any) -> MultiArmController:
        """A :class:`~.control.multi.MultiArmController` for every arm of the cart."""
        return MultiArmController(list(self.cart.arms), **{**self.multi_kwargs(), **kw})

    def shaft_distance(self, k: int, q: Any) -> float:
        """The distance (m) from arm k's port to its shaft line at q (n,)."""
        p, u = self.cart.arms[self._index(k)].shaft_line(q)
        return line_point_distance(p, u, self.ports[k][:3, 3])[0]


#: Placements already solved, by the arguments that fix them (the search takes ~1 s per arm).
_PLACED: dict = {}


def _port_frame(port: np.ndarray, z: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """(4, 4) at ``port`` with z along ``z`` and x the part of ``x_hint`` across it."""
    z = z / np.linalg.norm(z)
    x = x_hint - (x_hint @ z) * z
    x = x / np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, port
    return T


def _ported(cart: DaVinci, model: str, arms: Any) -> tuple[int, ...]:
    if arms is None:
        return THESIS_PORT_ARMS if model == "thesis" else tuple(range(len(cart.arms)))
    if isinstance(arms, (str, bytes)) or not isinstance(arms, (list, tuple, np.ndarray)):
        raise TypeError(f"arms must be a sequence of arm indices, got {type(arms).__name__}")
    out = []
    for k in arms:
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"arms must hold arm indices (integers), got {k!r}")
        if not 0 <= int(k) < len(cart.arms) or int(k) in out:
            raise ValueError(f"arms must hold distinct arm indices in 0..{len(cart.arms) - 1}, "
                             f"got {list(arms)!r}")
        out.append(int(k))
    if not out:
        raise ValueError("arms must hold at least one arm index")
    return tuple(out)


def _port_layout(cart: DaVinci, model: str, ported: tuple, T_body: np.ndarray, order: Any,
                 ports_xy: Any) -> tuple[list[int], dict]:
    """(the ported arms in the order their ports lie along the body's y, arm index -> its
    port's (x, y) in the body frame, m): ``ports_xy`` as given (one row per ported arm), or
    a row along the body's y, :data:`PORT_SPACING` apart, in ``order`` (default: as the
    arms' remote centres at q0 lie along it; a subset of the thesis model's
    :data:`THESIS_PORT_ARMS` keeps its arms' slots in their full row)."""
    if ports_xy is not None:
        if order is not None:
            raise ValueError("give order or ports_xy, not both (ports_xy places every port)")
        P = np.asarray(ports_xy, dtype=float)
        if P.shape != (len(ported), 2) or not np.isfinite(P).all():
            raise ValueError(f"ports_xy must be ({len(ported)}, 2): one finite (x, y) in the "
                             f"body frame, m, per ported arm {list(ported)}, got {ports_xy!r}")
        xy = {k: P[i].copy() for i, k in enumerate(ported)}
        return sorted(ported, key=lambda k: float(xy[k][1])), xy
    def along(k: int) -> float:
        return float(T_body[:3, 1] @ cart.arms[k].rcm(cart.arms[k].q0)[:3, 3])
    if order is None and model == "thesis" and set(ported) <= set(THESIS_PORT_ARMS):
        # the thesis model's arms reach a port only near their own slot in the full row:
        # a subset keeps its arms' slots (its row squeezed, an arm's port is out of reach)
        full = sorted(THESIS_PORT_ARMS, key=along)
        ys = (np.arange(len(full)) - 0.5 * (len(full) - 1)) * PORT_SPACING[model]
        return [k for k in full if k in ported], \
            {k: np.array([0.0, y]) for k, y in zip(full, ys) if k in ported}
    if order is None:
        order = sorted(ported, key=along)
    elif isinstance(order, (str, bytes)) or not isinstance(order, (list, tuple)) \
            or any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in order) \
            or sorted(int(k) for k in order) != sorted(ported):
        raise ValueError(f"order must be a permutation of the ported arms {list(ported)}, "
                         f"got {order!r}")
    order = [int(k) for k in order]
    ys = (np.arange(len(order)) - 0.5 * (len(order) - 1)) * PORT_SPACING[model]
    return order, {k: np.array([0.0, y]) for k, y in zip(order, ys)}


def laparoscopy(model: str = "thesis", arms: Any = None, moving: bool = True,
                eps: float = 0.005, d_safe: float = 0.01, amplitude: float = 0.012,
                period: float = 20.0, body_centre: Any = None, seed: int = 0,
                samples: int = 20000, starts: int = 40, order: Any = None,
                cavity_half: Any = None, ports_xy: Any = None) -> LaparoscopyScene:
    """A laparoscopy on the cart of ``model`` (see the module).

    Args:
        model: ``"thesis"`` (the default) or ``"dvrk"`` (when this build has it).
        arms: the indices of the arms with a port (default: the thesis model's 0, 1 and 3,
            :data:`THESIS_PORT_ARMS`; every arm of another model).
        moving: the targets move as a surgeon's hands (:func:`surgeon_path`; a
            :data:`HELD` arm's stays at its work site); False: fixed at each work site.
        eps: how far (m) each shaft line may pass from its port; d_safe: the clearance, m,
            the collision rows keep.
        amplitude, period: the surgeon's motion, m and s.
        body_centre: (3,) the centre of the abdominal wall's outer surface in the world, m
            (default: :data:`THESIS_BODY_CENTRE` for the thesis model, else under the arms'
            remote centres at q0: their mean x and y, the lowest one's z; the dVRK cart's
            placements found also with the body 5 cm off that in x, y or z, and for other
            seeds). It must lie where every ported arm can aim its shaft down
            into it: the thesis model's arm 0 reaches that only with its centre below about
            0.55 m (else a ValueError names the port and by how much it is out of reach).
            An arm without a port is held at its q0, or, when that is in the way (within
            d_safe of the body, or of every placement of the ported arms: the dVRK's ECM
            at its q0 stands between the PSMs' ports), parked out of the way (its
            instrument retracted, clear of the body; ``port_placement.place_arms``).
        seed, samples, starts: the placement search's random draws (the same scene for the
            same arguments).
        order: the ported arms in the order their ports lie across the body (along its y
            axis: the world y for the thesis model, the world x for the dVRK's), a
            permutation of ``arms``; default: as the arms' remote centres at q0 lie along it.
        cavity_half: (3,) the cavity's interior half sizes, m (default
            ``port_placement.CAVITY_HALF``, its y grown to hold the ports' row): a larger or
            smaller patient.
        ports_xy: (k, 2) each ported arm's port on the abdominal wall, in the order of
            ``arms``, as (x, y) in the body frame, m (default: a row along its y,
            :data:`PORT_SPACING` apart, in ``order``; not with ``order``): ports placed
            elsewhere. Each hole must lie inside the wall and clear of the others.

    Returns:
        A :class:`LaparoscopyScene`. Raises TypeError / ValueError naming an argument,
        ValueError for a model this build lacks or a port out of reach of its arm's setup
        joints (naming the port and by how much), ``PlacementError`` (a ValueError, and a
        RuntimeError as before) when an arm cannot be placed clear of the body and the
        other arms.
    """
    cart = make_cart(model)
    ported = _ported(cart, model, arms)
    if not isinstance(moving, (bool, np.bool_)):
        raise TypeError(f"moving must be True or False, got {moving!r}")
    eps, d_safe = as_gain(eps, "eps"), as_gain(d_safe, "d_safe", allow_zero=True)
    amplitude, period = as_gain(amplitude, "amplitude", allow_zero=True), as_gain(period, "period")
    seed, samples = as_count(seed, "seed"), as_count(samples, "samples", 1)
    starts = as_count(starts, "starts")
    if body_centre is None:
        if model == "thesis":
            centre = np.array(THESIS_BODY_CENTRE)
        else:
            R = np.array([cart.arms[k].rcm(cart.arms[k].q0)[:3, 3] for k in ported])
            centre = np.array([R[:, 0].mean(), R[:, 1].mean(), R[:, 2].min()])
    else:
        centre = np.asarray(body_centre, dtype=float).reshape(-1)
        if centre.shape != (3,) or not np.isfinite(centre).all():
            raise ValueError(f"body_centre must be a finite point (3,), m, got {body_centre!r}")
    T_body = trn(centre) @ rotz(BODY_YAW[model])
    order, xy = _port_layout(cart, model, ported, T_body, order, ports_xy)
    half = np.array(CAVITY_HALF if cavity_half is None else cavity_half, dtype=float).reshape(-1)
    if half.shape != (3,) or not np.all(np.isfinite(half) & (half > 0)):
        raise ValueError(f"cavity_half must be three positive half sizes (3,), m, got "
                         f"{cavity_half!r}")
    if cavity_half is None:
        span = max(float(np.max(np.abs([v[1] for v in xy.values()]))), 0.0)
        half[1] = max(half[1], span + HOLE_HALF + 0.03)
    body = patient_body(T_body, [xy[k] for k in ported], half)
    obstacles = list(body.parts)
    ports, sites, dirs = [], [], []
    for i, k in enumerate(ported):
        port = body.port_point(i)
        x, y = (1.0 - SITE_PULL) * xy[k]
        site = T_body[:3, :3] @ [x, y, -0.5 * WALL - SITE_DEPTH] + T_body[:3, 3]
        ports.append(port)
        sites.append(site)
        dirs.append((site - port) / np.linalg.norm(site - port))
    key = (model, ported, tuple(order), tuple(centre.tolist()), float(d_safe), int(seed),
           int(samples), int(starts), tuple(half.tolist()),
           tuple(float(v) for k in ported for v in xy[k]))
    if key not in _PLACED:
        _PLACED[key] = place_arms(cart, ported, ports, dirs, obstacles, d_safe, int(seed),
                                   int(samples), int(starts))
    q0, setup = _PLACED[key]
    q0 = [q.copy() for q in q0]
    frames, targets, tasks, cons = {}, {}, {}, {}
    for i, (k, port, site, u) in enumerate(zip(ported, ports, sites, dirs)):
        arm = cart.arms[k]
        P = frames[k] = _port_frame(port, u, T_body[:3, 0])
        wrist = len(arm.active_joints) >= 6
        base = np.array([0.0, 0.0, float(np.linalg.norm(site - port))])    # the work site
        moves = moving and arm.name not in HELD.get(model, ())
        local = surgeon_path(base, amplitude, period, 2 * math.pi * i / len(ported)) \
            if moves else (lambda t, b=base: b)
        cons[k] = PortConstraint(port, eps, arm=arm, margin=min(PORT_MARGIN, 0.5 * eps),
                                 name=f"port:{arm.name}")
        if wrist:                                           # the tip's pose
            R0 = P[:3, :3].T @ arm.fkm(q0[k])[:3, :3]

            def pose(t: float, P=P, R0=R0, local=local) -> np.ndarray:
                L = np.eye(4)
                L[:3, :3], L[:3, 3] = R0, local(t)
                return P @ L
            targets[k] = pose
            tasks[k] = [AxisAnglePoseTask(pose if moves else pose(0.0), name="tip_pose")]
        else:
            targets[k] = (lambda t, P=P, local=local: P[:3, :3] @ local(t) + P[:3, 3])
            tasks[k] = [PortTipTask(local if moves else base, port_htm=P, name="tip")]
    lock = all(cart.arms[k].has_rcm for k in ported)
    return LaparoscopyScene(cart, model, ported, q0, body, obstacles, frames, targets, tasks,
                            cons, dict(setup), lock, eps, d_safe,
                            period=period if moving else 0.0)
