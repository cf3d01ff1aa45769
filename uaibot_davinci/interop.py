"""UAIBot interop: UAIBot's own objects in, and a run handed back to a UAIBot page.

For users who already work with the upstream ``uaibot`` package (1.2.7):

- :func:`from_uaibot` turns a ``uaibot`` ``Box``, ``Cylinder`` or ``Ball`` into ours (its
  ``np.matrix`` pose becomes a float64 array; its colour and opacity are kept as the
  primitive's ``color`` and ``opacity`` attributes, which :class:`~uaibot_davinci.Simulation`
  draws). :func:`accept_uaibot` does that for any uaibot primitive in a value or a sequence
  and leaves everything else as it is: it is the hook that lets the functions taking
  obstacles accept UAIBot's objects too.
- :func:`to_uaibot` goes the other way, for one primitive.
- :func:`to_uaibot_simulation` builds a ``uaibot.Simulation`` with UAIBot's own da Vinci
  (``uaibot.Robot.create_davinci()``) and objects, animated with our trajectory: a user can
  keep their UAIBot pages and still run our controller.

**The public API's edge.** The library's core (``robots``, ``collision``) takes our own types
only; UAIBot's objects are converted where they enter, by the public entries (the
controllers, the viewer), with the three functions below, whose names are stable:

- :func:`is_uaibot_object` (obj) -> bool: an instance of a ``uaibot`` class;
- :func:`from_uaibot` (obj, name) -> our primitive: one uaibot Box / Cylinder / Ball
  (``TypeError`` naming ``name`` for anything else);
- :func:`accept_uaibot` (value, name) -> value: an obstacle, or a list or tuple of them, with
  every uaibot primitive in it converted and everything else left as it is (for the
  caller's own checks): the obstacle-list converter the entries call first.

The three live in :mod:`uaibot_davinci.collision.uaibot_objects` (they need nothing but our
primitives, so every layer's public entry can call them without an import cycle) and are
re-exported here. This module imports the core (``robots.davinci``, ``collision``), never the
other way round.

UAIBot objects are recognised by the module of their class (``uaibot.simobjects.box``, or
``simobjects.box`` for the copies uaibot itself imports through its own folder), so the
``uaibot`` package is never imported unless :func:`to_uaibot` or :func:`to_uaibot_simulation`
is called. Our arm ``davinci.arms[i]`` is UAIBot's ``list_of_objects[i]`` of
``create_davinci()`` (same joints, same DH: their forward kinematics agree to float32
rounding, about 1e-6 m).
"""

from __future__ import annotations

import contextlib
import re
import warnings
from typing import Any, Iterable, Sequence

import numpy as np

from .collision.primitives import Box, Cylinder, Primitive
from .collision.uaibot_objects import (UAIBOT_DEFAULT_COLOR, UAIBOT_PRIMITIVES, accept_uaibot,
                                        from_uaibot, is_uaibot_object)
from .robots.davinci import create_davinci
from .validation import as_htm

__all__ = ["is_uaibot_object", "from_uaibot", "accept_uaibot", "to_uaibot",
           "to_uaibot_simulation", "UAIBOT_PRIMITIVES", "UAIBOT_DEFAULT_COLOR"]

_NAME_BAD = re.compile(r"[^A-Za-z0-9_]")


@contextlib.contextmanager
def _quiet_matrix() -> Any:
    """uaibot works in ``np.matrix``; numpy warns on every one (PendingDeprecationWarning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        yield


def _uaibot_name(text: str, fallback: str) -> str:
    """A name uaibot accepts: letters, digits and '_', not starting with a digit."""
    out = _NAME_BAD.sub("_", str(text or ""))
    if not out:
        return fallback
    return "_" + out if out[0].isdigit() else out


def to_uaibot(prim: Any, name: str | None = None, color: str | None = None,
              opacity: float | None = None) -> Any:
    """A uaibot ``Box`` / ``Cylinder`` / ``Ball`` (``np.matrix`` pose) from one of ours.

    ``color`` and ``opacity`` default to the primitive's own attributes when it has them
    (see :func:`from_uaibot`), else red and 1 (uaibot's defaults). Imports ``uaibot``.
    """
    import uaibot as ub

    if not isinstance(prim, Primitive):
        raise TypeError(f"prim must be a Box, Cylinder or Ball, got {type(prim).__name__}")
    color = color or getattr(prim, "color", None) or "red"
    opacity = getattr(prim, "opacity", None) if opacity is None else opacity
    opacity = 1.0 if opacity is None else float(opacity)
    with _quiet_matrix():
        kw = dict(htm=np.array(prim.htm), name=_uaibot_name(name or prim.name, ""),
                  color=color, opacity=opacity)
        if isinstance(prim, Box):
            return ub.Box(width=prim.width, depth=prim.depth, height=prim.height, **kw)
        if isinstance(prim, Cylinder):
            return ub.Cylinder(radius=prim.radius, height=prim.height, **kw)
        return ub.Ball(radius=prim.radius, **kw)


def _arm_index(arm: Any, davinci: Any) -> int:
    if davinci is not None:
        for i, a in enumerate(davinci.arms):
            if a is arm:
                return i
        raise ValueError(f"result.arm ({arm.name!r}) is not one of davinci.arms")
    for i, a in enumerate(create_davinci().arms):
        if a.name == arm.name and a.n == arm.n:
            return i
    raise ValueError(f"result.arm ({getattr(arm, 'name', arm)!r}) is not a da Vinci arm; pass "
                     "davinci=... (the DaVinci that holds it)")


def to_uaibot_simulation(result: Any, davinci: Any = None, obstacles: Iterable[Any] = (),
                         target: Any = None, *, q_others: Sequence[Any] | None = None,
                         name: str = "davinci", color: str = "#3e3f42", opacity: float = 1.0,
                         obstacle_color: str = "#e07a5f", obstacle_opacity: float = 0.6,
                         include_final: bool = True, **simulation_options: Any) -> Any:
    """A ``uaibot.Simulation`` of a run: UAIBot's da Vinci animated with our trajectory.

    Args:
        result: a run (:class:`~uaibot_davinci.control.RunResult`, or any object with ``arm``,
            ``t`` (T,) and ``q`` (T, n); ``q_final`` and ``dt`` add the pose after the last
            step at ``t[-1] + dt``).
        davinci: our :class:`~uaibot_davinci.DaVinci` that holds ``result.arm`` (finds the
            arm's index and the other arms' q0); by default the arm is found by name.
        obstacles: ours (converted with :func:`to_uaibot`) or uaibot objects (added as they
            are).
        target: an optional (4, 4) pose drawn as a uaibot ``Frame``.
        q_others: per arm index, the configuration of the other arms (default: their q0).
        name, color, opacity: of uaibot's da Vinci (``create_davinci``).
        obstacle_color, obstacle_opacity: for our obstacles that carry no colour.
        include_final: also add ``q_final`` after the last step.
        simulation_options: passed to ``uaibot.Simulation`` (e.g. ``width``, ``height``).

    Returns:
        The simulation; ``sim.save(folder, "name")`` or ``sim.run()`` as in UAIBot. The cart
        pose is ``result.arm.htm`` (uaibot's ``create_davinci`` ignores its ``htm``; here
        every arm and the chest are placed with it).
    """
    import uaibot as ub

    arm = getattr(result, "arm", None)
    if arm is None or not hasattr(arm, "check_q"):
        raise TypeError(f"result must be a run with .arm, .t and .q (a RunResult), got "
                        f"{type(result).__name__}")
    t = np.asarray(getattr(result, "t", None), dtype=np.float64)
    q = arm.check_q(getattr(result, "q", None), "result.q")
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise ValueError(f"result.t must have shape (T,) and result.q (T, {arm.n}), got "
                         f"{t.shape} and {q.shape}")
    if t.size and (not np.all(np.isfinite(t)) or t[0] < 0 or np.any(np.diff(t) < 0)):
        raise ValueError("result.t must be finite, >= 0 and non-decreasing (uaibot's frame times)")
    index = _arm_index(arm, davinci)
    if davinci is None:
        arms = list(create_davinci().arms)
    else:
        arms = list(davinci.arms)
    if q_others is not None and len(q_others) != len(arms):
        raise ValueError(f"q_others must give one configuration (or None) per arm "
                         f"({len(arms)}), got {len(q_others)}")
    q_rest = [a.q0 if q_others is None or q_others[i] is None else
              a.check_q(q_others[i], f"q_others[{i}]").reshape(a.n) for i, a in enumerate(arms)]
    if include_final and getattr(result, "q_final", None) is not None and t.size:
        dt = float(getattr(result, "dt", 0.0) or 0.0)
        t = np.append(t, t[-1] + dt)
        q = np.vstack([q, arm.check_q(result.q_final, "result.q_final")])
    with _quiet_matrix():
        cart = as_htm(arm.htm, "result.arm.htm")
        group = ub.Robot.create_davinci(name=_uaibot_name(name, "davinci"), color=color,
                                        opacity=opacity)
        robots, chest = group.list_of_objects[:4], group.list_of_objects[4]
        for i, robot in enumerate(robots):
            if i != index:
                robot.add_ani_frame(0.0, q=np.reshape(q_rest[i], (-1, 1)), htm=cart)
        robot = robots[index]
        for tk, qk in zip(t, q):
            robot.add_ani_frame(float(tk), q=np.reshape(qk, (-1, 1)), htm=cart)
        chest.add_ani_frame(0.0, htm=cart @ np.asarray(chest.htm))
        objects: list[Any] = [group]
        for i, obj in enumerate(obstacles):
            if is_uaibot_object(obj):
                objects.append(obj)
            elif isinstance(obj, Primitive):
                own = getattr(obj, "opacity", None)
                objects.append(to_uaibot(obj, name=obj.name or f"obstacle{i}",
                                         color=getattr(obj, "color", None) or obstacle_color,
                                         opacity=obstacle_opacity if own is None else own))
            else:
                raise TypeError(f"obstacles[{i}] must be a Box, Cylinder, Ball or a uaibot object, "
                                f"got {type(obj).__name__}")
        if target is not None:
            objects.append(ub.Frame(htm=as_htm(target, "target"), name="target",
                                    size=0.1))
        return ub.Simulation(objects, **simulation_options)
