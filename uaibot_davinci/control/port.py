"""The port constraint: an instrument's shaft kept at the incision it enters the body by.

A laparoscopic instrument enters the body through a port (a trocar in the abdominal wall);
the shaft must pivot about it, or it tears the wall. An arm whose mechanism has a remote
centre of motion placed at the port does that by construction (the dVRK model); the thesis
model has none (``docs/method.md``), and this family is what makes it behave as if it had
one: it keeps the distance d from the port point to the shaft line within ``eps``.

With the shaft line ``p + s u`` (``Manipulator.shaft_line``), its point closest to the port
``o`` is ``c = p + ((o - p) . u) u`` and d = |o - c|. The point c is a material point of the
shaft's link (the line slides along itself there: sliding changes nothing), so with
n = (o - c) / d,

    dd/dq = -n^T J_c,   J_c = d c / dq (``jac_points_from_frames`` of the shaft link at c),

and a moving port adds dd/dt = n . do/dt. The family is a :class:`DistanceConstraint` whose
"distance" is the clearance ``eps - d`` (kept >= ``margin``, the family's d_safe): its row is
``-n^T J_c qdot <= eta (eps - d - margin) - n . do/dt``, and because it declares its
distances the controller checks every step's end against the true d
(``guarantee.enforce_measured``): a step starting within the bound ends with
d <= eps - margin + 1e-5 m, whatever its length (the linearised row alone would promise it
only to first order).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..robots.manipulator import Manipulator
from ..validation import as_finite_array, as_gain, as_htm
from .constraints import DistanceConstraint, Rows, StepState
from .tasks import PositionTask

__all__ = ["PortConstraint", "PortTipTask", "line_point_distance", "point_jacobian"]

#: Below this distance (m) the shaft passes through the port: d's direction n is undefined
#: there, and the row (far from binding: the clearance is eps) gets a zero gradient.
CENTRED = 1e-12
#: The time step (s) of the moving port's velocity when the step's length is not known.
VELOCITY_DT = 1e-3


def line_point_distance(point: Any, direction: Any, port: Any) -> tuple[float, np.ndarray]:
    """The distance (m) from ``port`` (3,) to the line through ``point`` (3,) along
    ``direction`` (3,), and the line's point (3,) closest to it."""
    p = as_finite_array(point, "point").reshape(3)
    u = as_finite_array(direction, "direction").reshape(3)
    o = as_finite_array(port, "port").reshape(3)
    u = u / np.linalg.norm(u)
    c = p + float((o - p) @ u) * u
    return float(np.linalg.norm(o - c)), c


def point_jacobian(F: np.ndarray, revolute: np.ndarray, link: int, point: np.ndarray
                   ) -> np.ndarray:
    """(3, n) the Jacobian of the world point (3,) rigidly attached to ``link`` at the
    configuration whose frames are F (n+1, 4, 4): column j is z_j x (point - o_j) for a
    revolute joint, z_j for a prismatic one, zero past the link. The same numbers as
    ``DHChain.jac_points_from_frames`` for one point (tested), written for one point: it
    runs five times a step, where the batched form's generic cross product costs ~0.1 ms."""
    Z = F[:-1, :3, 2]
    r = point - F[:-1, :3, 3]
    J = np.empty((3, Z.shape[0]))
    J[0] = Z[:, 1] * r[:, 2] - Z[:, 2] * r[:, 1]
    J[1] = Z[:, 2] * r[:, 0] - Z[:, 0] * r[:, 2]
    J[2] = Z[:, 0] * r[:, 1] - Z[:, 1] * r[:, 0]
    prismatic = ~revolute
    J[:, prismatic] = Z[prismatic].T
    J[:, link + 1:] = 0.0
    return J


def _as_port_point(value: Any, name: str) -> np.ndarray:
    """A port given as a point (3,) or a pose (4, 4) (its origin), as a float (3,) array."""
    a = as_finite_array(value, name)
    if a.shape == (4, 4):
        return a[:3, 3].copy()
    if a.shape == (3,):
        return a.copy()
    raise ValueError(f"{name} must be a point (3,) or a pose (4, 4), got shape {a.shape}")


class PortConstraint(DistanceConstraint):
    """Keep an arm's instrument shaft line within ``eps`` of a port point.

    One row per step: ``-n^T J_c qdot <= eta (eps - d - margin) - n . do/dt`` (see the
    module), and every step's end checked against the true distance (it is a
    :class:`DistanceConstraint`): with the shaft within ``eps - margin`` at the start, every
    step ends with it within ``eps - margin + 1e-5`` m of the port. An arm whose shaft starts
    farther out gets the recovery row of the collision families (it returns at a bounded
    speed, ``recovery``) and never gets farther, as measured.

    Args:
        port: the port point in the world: (3,), a pose (4, 4) (its origin), or a callable
            t -> (3,) or (4, 4) (a moving patient: breathing), t in s.
        eps: the largest distance (m) from the port to the shaft line, > 0.
        eta: the row's gain (1/s), > 0.
        arm: the arm whose shaft this is (a Manipulator with an ``instrument``), or None for
            the arm of whichever controller stacks the family. Given, the family writes no
            row for any other arm: the same list of families can go to every arm of a
            :class:`~.multi.MultiArmController` (``extra_constraints=[...]``).
        margin: the clearance kept inside eps, m, 0 <= margin < eps (the family's d_safe:
            with no step-end check, as in a multi-arm step, a margin absorbs the row's
            second-order error).
        recovery: (v_min, v_max), m/s, of a shaft already outside eps.
        name: the family's name in row counts (distinct per controller).

    Raises:
        TypeError / ValueError naming the argument.
    """

    def __init__(self, port: Any, eps: float = 0.005, eta: float = 0.5, *,
                 arm: Manipulator | None = None, margin: float = 0.0,
                 recovery: tuple[float, float] = (0.01, 0.05), name: str = "port") -> None:
        self.eps = as_gain(eps, "eps")
        margin = as_gain(margin, "margin", allow_zero=True)
        if not margin < self.eps:
            raise ValueError(f"margin must be smaller than eps ({self.eps:g} m), got {margin!r}")
        super().__init__(eta=eta, d_safe=margin, recovery=recovery, name=name)
        if arm is not None:
            if not isinstance(arm, Manipulator):
                raise TypeError(f"arm must be a Manipulator or None, got {type(arm).__name__}")
            if arm.instrument is None:
                raise ValueError(f"arm {arm.name!r} has no instrument (no shaft line to keep "
                                 "at a port)")
        self.arm = arm
        self._last: tuple | None = None          # (state key, geometry): see geometry()
        if callable(port):
            self._port_fn: Callable[[float], Any] | None = port
            self.port_at(0.0)                       # checks what it returns now
        else:
            self._port_fn = None
            self._port = _as_port_point(port, "port")
            self._port.setflags(write=False)

    @property
    def margin(self) -> float:
        """The clearance kept inside eps, m (the family's d_safe)."""
        return self.d_safe

    @property
    def moving(self) -> bool:
        """Whether the port moves (given as a callable of time)."""
        return self._port_fn is not None

    def port_at(self, t: float) -> np.ndarray:
        """The port point (3,) in the world at time t (s)."""
        if self._port_fn is None:
            return self._port
        return _as_port_point(self._port_fn(float(t)), "port(t)")

    def applies_to(self, arm: Manipulator) -> bool:
        """Whether this family writes rows for ``arm`` (its own arm, or any when None)."""
        return self.arm is None or self.arm is arm

    def geometry(self, state: StepState) -> tuple[float, np.ndarray, np.ndarray]:
        """(d, m; n (3,), the unit vector from the shaft line's closest point c to the port,
        zero when the line passes through it; J_c (3, n), the Jacobian of c as a point of
        the shaft link) at the state's q and time. A step asks for the same state three
        times (its row, the start of each of its two end checks): the last answer is kept,
        keyed by the arm, its frames and the time (read-only arrays)."""
        arm = state.arm
        key = (id(arm), state.F.tobytes(), float(state.t))
        last = self._last
        if last is not None and last[0] == key:
            return last[1]
        out = self._geometry(state)
        self._last = (key, out)
        return out

    def _geometry(self, state: StepState) -> tuple[float, np.ndarray, np.ndarray]:
        arm = state.arm
        ins = arm.instrument
        if ins is None:
            raise ValueError(f"arm {arm.name!r} has no instrument (no shaft line to keep at "
                             "a port)")
        T = state.F[ins.shaft_link + 1]
        p = T[:3, :3] @ ins.shaft_point + T[:3, 3]
        u = T[:3, :3] @ ins.shaft_axis
        o = self.port_at(state.t)
        c = p + float((o - p) @ u) * u
        v = o - c
        d = float(np.sqrt(v @ v))
        n = v / d if d > CENTRED else np.zeros(3)
        J = point_jacobian(state.F, arm.revolute, ins.shaft_link, c)
        n.setflags(write=False)
        J.setflags(write=False)
        return d, n, J

    def distance(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """The clearance eps - d (1,), m, and its gradient n^T J_c (1, n); nothing (0,) for
        an arm that is not this family's."""
        if not self.applies_to(state.arm):
            return np.zeros(0), np.zeros((0, state.arm.n))
        d, n, J = self.geometry(state)
        return np.array([self.eps - d]), (n @ J)[None, :]

    def port_speed(self, state: StepState) -> float:
        """n . do/dt (m/s) at the state: how fast a moving port leaves the shaft line (0 for
        a fixed port). The velocity is the port's motion over the step (or over
        ``VELOCITY_DT`` when the step's length is not known)."""
        if self._port_fn is None or not self.applies_to(state.arm):
            return 0.0
        dt = state.dt if state.dt else VELOCITY_DT
        _, n, _ = self.geometry(state)
        return float(n @ (self.port_at(state.t + dt) - self.port_at(state.t))) / dt

    def rows(self, state: StepState) -> Rows:
        """The collision-like row of the clearance (``DistanceConstraint.rows``), its bound
        lowered by a moving port's speed away from the line."""
        out = super().rows(state)
        if self._port_fn is None or not len(out):
            return out
        return Rows(out.G, out.h - self.port_speed(state), out.equality)

    def __repr__(self) -> str:
        where = "moving" if self._port_fn is not None else \
            "[" + ", ".join(f"{v:.4g}" for v in self._port) + "] m"
        arm = "" if self.arm is None else f", arm {self.arm.name!r}"
        return (f"PortConstraint({self.name!r}, port {where}, eps {self.eps:g} m, margin "
                f"{self.margin:g} m, eta {self.eta:g}{arm})")


def _as_tip_point(value: Any, name: str) -> np.ndarray:
    """A tip target given as a point (3,) or a pose (4, 4) (its origin)."""
    return _as_port_point(value, name)


class PortTipTask(PositionTask):
    """The tool tip to a target point given in a port's frame, fixed or moving: r = p_e -
    port_T p(t) (3,), J_r the tip's linear Jacobian.

    What a surgeon commands at the console, for an arm without a wrist (3 active joints: the
    tip position only): the target is where the master hand puts the tip, relative to the
    port the instrument enters by. A moving target is tracked with its velocity as
    feedforward (r_t = -(p(t + dt) - p(t)) / dt), as :class:`~.tasks.PoseTask` does. The
    error, Jacobian, reported errors and convergence are :class:`~.tasks.PositionTask`'s.

    Args:
        target: in the port's frame: (3,), a pose (4, 4) (its origin), or a callable
            t -> (3,) or (4, 4), t in s.
        port_htm: (4, 4) the port's frame in the world (default: the world itself).
        pos_tol: converged when every |position error| is below this, m.
        gain, weight, name: as every task's.
    """

    dim = 3
    name = "tip"

    def __init__(self, target: Any, port_htm: Any = None, pos_tol: float = 5e-4,
                 gain: float | None = None, weight: float = 1.0, name: str = "tip") -> None:
        self.weighted(gain, weight, name)
        self.port_htm = np.eye(4) if port_htm is None else as_htm(port_htm, "port_htm")
        self.pos_tol = as_gain(pos_tol, "pos_tol")
        self._fn = target if callable(target) else None
        self.moving = self._fn is not None
        local = self._local(0.0) if self.moving else _as_tip_point(target, "target")
        self.target = self._world(local)
        self._next = self.target
        self._dt = 1.0

    def _local(self, t: float) -> np.ndarray:
        return _as_tip_point(self._fn(float(t)), "target(t)")

    def _world(self, p: np.ndarray) -> np.ndarray:
        return self.port_htm[:3, :3] @ p + self.port_htm[:3, 3]

    def target_at(self, t: float) -> np.ndarray:
        """The target (3,) in the world at time t (s)."""
        return self._world(self._local(t)) if self.moving else self.target

    def at(self, t: float, dt: float) -> None:
        if self.moving:
            self._dt = float(dt)
            self.target = self.target_at(t)
            self._next = self.target_at(t + dt)

    def target_done(self) -> bool:
        return not self.moving

    def feedforward(self) -> np.ndarray:
        """-(target at t + dt - target at t) / dt (zeros for a fixed target)."""
        if not self.moving:
            return np.zeros(3)
        return -(self._next - self.target) / self._dt

