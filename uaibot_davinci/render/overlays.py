"""What a page draws over the bodies: static polylines (:class:`PathOverlay`), static markers
(:class:`PointsOverlay`), a run's escapes from local minima (their planned tool-tip paths and
their marks on the time slider), and each arm's remote centre and instrument shaft.

- :meth:`~.scene.Simulation.add_path` / :meth:`~.scene.Simulation.add_points` are the public
  way to draw a polyline (k, 3) or markers (k, 3) in world coordinates, m; they are checked
  here (:func:`as_points`, :func:`as_length`).
- A recorded run that escaped a local minimum (``res.escapes``, see :mod:`.results`) gets, per
  escape that found a path, the tool tip along the planned joint path (:func:`tool_path`: the
  path followed waypoint to waypoint in straight joint-space lines, as the controller's
  reference follows it, sampled so that the tip moves at most ``spacing`` between two points;
  the tip from the public ``arm.fkm``) as a path and its waypoints' tips as markers, and an
  :class:`EscapeMark` (when it started and ended, whether it reached the goal), which the page
  shows over its time slider, in its readout and its legend.
- ``Simulation(show_rcm=True)``: :func:`rcm_poses` and :func:`shaft_poses` give, per drawn
  frame, the pose of a small ball at each arm's remote centre (``arm.rcm(q)``) and of a thin
  cylinder along its instrument shaft (``arm.shaft_line(q)``), bodies that move with the arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..collision.primitives import check_color
from ..robots.manipulator import Manipulator
from ._encoding import b64
from .style import ESCAPE_COLOR

__all__ = ["PathOverlay", "PointsOverlay", "EscapeMark", "Overlays", "as_points", "as_length",
           "tool_path", "rcm_poses", "shaft_poses", "TIP_SPACING", "SHAFT_BACK"]

#: the largest tip displacement between two points of a planned tool-tip path, m
TIP_SPACING = 0.004
#: how far the drawn shaft reaches back past the remote centre, m
SHAFT_BACK = 0.12
#: a joint-space segment is first cut every this much (rad or m), then refined
_JOINT_STEP = 0.02
#: at most this many points per segment of a planned path
_MAX_PER_SEGMENT = 4096


def as_points(points: Any, name: str, min_points: int = 1) -> np.ndarray:
    """(k, 3) finite float64 world points (m) from ``points``; one point (3,) is (1, 3).
    Raises TypeError / ValueError naming ``name``."""
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of points (k, 3) in metres, got "
                        f"{type(points).__name__}") from None
    if P.ndim == 1 and P.shape == (3,):
        P = P[None]
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"{name} must have shape (k, 3) (world points, m), got {P.shape}")
    if P.shape[0] < min_points:
        raise ValueError(f"{name} must hold at least {min_points} point"
                         f"{'s' if min_points > 1 else ''}, got {P.shape[0]}")
    if not np.all(np.isfinite(P)):
        raise ValueError(f"{name} must be finite (m)")
    return P


def as_length(value: Any, name: str) -> float:
    """A positive finite length in metres as a float; errors name the parameter."""
    if isinstance(value, (bool, str)) or not isinstance(value, (int, float, np.integer,
                                                                np.floating)):
        raise TypeError(f"{name} must be a length in metres (a number), got "
                        f"{type(value).__name__}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive length in metres, got {value!r}")
    return value


def _as_name(name: Any) -> str:
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    return name


@dataclass
class PathOverlay:
    """A static polyline: ``points`` (k, 3) m, ``color``, tube ``width`` m (0: a hairline),
    ``name`` (the legend's), ``kind`` ("path", or "escape" for a planned tool-tip path)."""

    points: np.ndarray
    color: str
    width: float
    name: str
    kind: str = "path"


@dataclass
class PointsOverlay:
    """Static markers: balls of diameter ``size`` m at ``points`` (k, 3), ``color``, ``name``;
    ``kind`` ("points", or "waypoints" for a planned path's waypoints)."""

    points: np.ndarray
    color: str
    size: float
    name: str
    kind: str = "points"


@dataclass
class EscapeMark:
    """One escape of a recorded arm, as the page marks it: ``arm`` (the arm's label),
    ``index`` (1-based in its run), ``t0`` / ``t1`` when it started and handed back (s, page
    time; t1 = t0 when no path was found), ``success`` (a path was found), ``reached`` (the
    run converged after it), ``followed`` (the arm reached the path's end), ``path`` (index
    of its planned tool-tip path among the page's paths, or -1), ``text`` (one line)."""

    arm: str
    index: int
    t0: float
    t1: float
    success: bool
    reached: bool
    followed: bool
    path: int
    text: str


def tool_path(arm: Manipulator, path: Any, spacing: float = TIP_SPACING) -> tuple[np.ndarray,
                                                                                  np.ndarray]:
    """The tool tip along a joint path, dense enough to draw as a smooth polyline.

    The path (m, n) is followed waypoint to waypoint in straight joint-space lines (as the
    controller's reference, ``planning.PathReference``, follows it); each segment is sampled
    at equal steps, as many as it takes for the tip (``arm.fkm``) to move at most ``spacing``
    between two samples (at most 4096 per segment).

    Args:
        arm: the arm that follows the path.
        path: (m, n) configurations, m >= 1 (an escape's planned ``path``).
        spacing: the largest tip displacement between two points, m (> 0).

    Returns:
        (points (k, 3) m, configurations (k, n)): every waypoint is among the configurations,
        in order (the first and last are the path's).
    """
    if not isinstance(arm, Manipulator):
        raise TypeError(f"arm must be a Manipulator, got {type(arm).__name__}")
    P = arm.check_q(path, "path")
    if P.ndim != 2 or P.shape[0] < 1:
        raise ValueError(f"path must have shape (m, {arm.n}) with m >= 1, got {P.shape}")
    spacing = as_length(spacing, "spacing")
    pieces = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        m = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / _JOINT_STEP)))
        while True:
            s = np.arange(1, m + 1) / m
            Q = a + s[:, None] * (b - a)
            tips = arm.fkm(np.vstack([a[None], Q]))[:, :3, 3]
            gap = float(np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1)))
            if gap <= spacing or m >= _MAX_PER_SEGMENT:
                break
            m = min(_MAX_PER_SEGMENT, max(m + 1, int(math.ceil(1.25 * m * gap / spacing))))
        pieces.append(Q)
    Q = np.concatenate(pieces)
    return arm.fkm(Q)[:, :3, 3], Q


def rcm_poses(arm: Manipulator, Q: np.ndarray) -> np.ndarray:
    """(F, 4, 4) the arm's remote centre ``arm.rcm(q)`` at each configuration of Q (F, n)."""
    return np.stack([arm.rcm(q) for q in Q])


def shaft_poses(arm: Manipulator, Q: np.ndarray) -> tuple[np.ndarray, float]:
    """The instrument shaft drawn as one rigid segment of the shaft line, per configuration
    of Q (F, n): (poses (F, 4, 4) of its middle, z along the shaft toward the tip; its length
    L, m). It ends at the tip's point of the line and reaches back past the remote centre by
    :data:`SHAFT_BACK` at the deepest insertion (the instrument slides through the port: its
    length does not change)."""
    lines = [arm.shaft_line(q) for q in Q]
    tips = arm.fkm(Q)[:, :3, 3]
    rcms = rcm_poses(arm, Q)[:, :3, 3]
    s_tip = np.array([(t - p) @ d for (p, d), t in zip(lines, tips)])
    s_rcm = np.array([(r - p) @ d for (p, d), r in zip(lines, rcms)])
    length = float(max(np.max(s_tip - s_rcm), 0.0) + SHAFT_BACK)
    out = np.tile(np.eye(4), (len(Q), 1, 1))
    for k, ((p, d), st) in enumerate(zip(lines, s_tip)):
        z = d / np.linalg.norm(d)
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        out[k, :3, 0], out[k, :3, 1], out[k, :3, 2] = x, np.cross(z, x), z
        out[k, :3, 3] = p + (st - 0.5 * length) * z
    return out, length


def _escape_text(rec: Any, index: int, label: str, t0: float, t1: float) -> str:
    """One line about an escape record (see :mod:`.results` for its fields)."""
    why = getattr(rec, "why", "")
    head = f"escape {index} of {label} at {t0:.2f} s ({why})"
    ms = 1e3 * float(getattr(rec, "plan_time", 0.0))
    nodes = int(getattr(rec, "nodes", 0))
    if not getattr(rec, "success", False):
        return f"{head}: no path ({getattr(rec, 'reason', '')}; {nodes} nodes, {ms:.1f} ms)"
    end = ("goal reached" if getattr(rec, "reached", False) else
           "path followed, goal not reached" if getattr(rec, "followed", False) else
           "goal not reached")
    return (f"escape {index} of {label}, {t0:.2f}-{t1:.2f} s ({why}): planned in {ms:.1f} ms, "
            f"{nodes} nodes, {len(rec.path)} waypoints; {end}")


class Overlays:
    """The overlays of one :class:`~.scene.Simulation`: user paths and markers, and the
    escapes of the recorded runs (their paths, waypoints and marks)."""

    def __init__(self) -> None:
        self.paths: list[PathOverlay] = []
        self.points: list[PointsOverlay] = []
        self.escapes: list[EscapeMark] = []

    def add_path(self, points: Any, color: Any, width: Any, name: Any,
                 kind: str = "path") -> PathOverlay:
        """Check and keep a polyline (see :meth:`~.scene.Simulation.add_path`)."""
        zero = isinstance(width, (int, float, np.integer, np.floating)) and \
            not isinstance(width, bool) and width == 0
        item = PathOverlay(as_points(points, "points", 2), check_color(color, "color") or
                           ESCAPE_COLOR, 0.0 if zero else as_length(width, "width"),
                           _as_name(name), kind)
        self.paths.append(item)
        return item

    def add_points(self, points: Any, color: Any, size: Any, name: Any,
                   kind: str = "points") -> PointsOverlay:
        """Check and keep markers (see :meth:`~.scene.Simulation.add_points`)."""
        item = PointsOverlay(as_points(points, "points"), check_color(color, "color") or
                             ESCAPE_COLOR, as_length(size, "size"), _as_name(name), kind)
        self.points.append(item)
        return item

    def add_escapes(self, label: str, arm: Manipulator, res: Any, t: np.ndarray,
                    t_offset: float) -> None:
        """The escapes of one recorded run ``res`` (``res.escapes``; ``t`` (T,) its page
        times): per escape with a path, its tool-tip path and waypoints; per escape, a mark."""
        escapes = list(getattr(res, "escapes", None) or ())
        if not escapes or not t.size:
            return
        dt = getattr(res, "dt", None)
        dt = float(dt) if isinstance(dt, (int, float, np.floating)) and dt > 0 else \
            (float(np.median(np.diff(t))) if t.size > 1 else 0.0)
        for i, rec in enumerate(escapes, start=1):
            t0 = float(getattr(rec, "t", 0.0)) + float(t_offset)
            end = int(getattr(rec, "end_step", -1))
            success = bool(getattr(rec, "success", False))
            if not success:
                t1 = t0
            elif 0 <= end < t.size:
                t1 = float(t[end]) + dt
            else:                      # still escaping when the run ended
                t1 = float(t[-1])
            t0, t1 = min(t0, float(t[-1])), min(max(t1, t0), float(t[-1]))
            index = -1
            path = np.asarray(getattr(rec, "path", np.zeros((0, 0))), dtype=np.float64)
            if success and path.ndim == 2 and path.shape[0] >= 1 and path.shape[1] == arm.n:
                tips, _ = tool_path(arm, path)
                if len(tips) >= 2:
                    index = len(self.paths)
                    self.add_path(tips, ESCAPE_COLOR, 0.008,
                                  f"{label} escape {i}: planned tool-tip path", "escape")
                self.add_points(arm.fkm(path)[:, :3, 3], ESCAPE_COLOR, 0.02,
                                f"{label} escape {i}: waypoints", "waypoints")
            self.escapes.append(EscapeMark(
                label, i, t0, t1, success, bool(getattr(rec, "reached", False)),
                bool(getattr(rec, "followed", False)), index,
                _escape_text(rec, i, label, t0, t1)))

    def focus(self) -> list[np.ndarray]:
        """Points (k, 3) the first view frames: up to 60 of each path and marker group."""
        return [o.points[:: max(1, len(o.points) // 60)] for o in self.paths + self.points]

    def page_data(self, times: np.ndarray) -> dict[str, Any] | None:
        """The page's ``overlays`` entry (arrays base64, escape frames from the page's frame
        times ``times`` (F,)), or None when there is nothing to draw."""
        if not (self.paths or self.points or self.escapes):
            return None
        nf = len(times)

        def frame(tv: float) -> int:
            return int(min(nf - 1, max(0, np.searchsorted(times, tv - 1e-9))))
        return {
            "paths": [{"pts": b64(p.points, "f4"), "n": int(len(p.points)), "color": p.color,
                       "width": p.width, "name": p.name, "kind": p.kind} for p in self.paths],
            "points": [{"pts": b64(p.points, "f4"), "n": int(len(p.points)), "color": p.color,
                        "size": p.size, "name": p.name, "kind": p.kind} for p in self.points],
            "escapes": [{"arm": e.arm, "index": e.index, "t0": e.t0, "t1": e.t1,
                         "f0": frame(e.t0), "f1": frame(e.t1), "success": e.success,
                         "reached": e.reached, "followed": e.followed, "path": e.path,
                         "text": e.text} for e in self.escapes],
            "escapeColor": ESCAPE_COLOR,
        }
