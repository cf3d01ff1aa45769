"""Animations as one self-contained HTML page: the da Vinci, obstacles and frames over time.

Python computes the world pose of every drawn body for every frame from our kinematics
(:meth:`~uaibot_davinci.robots.manipulator.Manipulator.frames`, then
``primitive_htm_from_frames`` for the collision primitives and ``F[link + 1] @ mesh.htm`` for
the meshes); the page only places bodies (3x4 float32 pose per body per frame, base64) and
never rebuilds the DH chain. Bodies that do not move over the whole animation are stored
once. three.js comes from the installed ``trimesh`` package (see :mod:`._threejs`); the
viewer's own JavaScript lives in ``uaibot_davinci/assets/``.

What the page explains (``highlight=True``, the default): for every arm that has keyframes
the pairs of primitives closer than ``d_safe`` are drawn amber and the pairs in penetration
(signed distance < 0) red, frame by frame; the closest pair's witness segment is drawn; a
readout gives t, the closest distance of each pair family (obstacles, chest, self, arms) and
the task error; a legend names the colours. The distances are computed here, once per page,
with the arms' own distance calls (``compute_dist``, ``compute_dist_chest``,
``compute_dist_auto``, ``compute_dist_arm``) at the drawn configurations: a control result
records only each family's minimum (which they match), not the pairs or witness points.

Typical use::

    sim = Simulation([davinci, *walls, Frame(target_htm)])
    sim.record(res)          # res.arm, res.t (T,), res.q (T, n); a MultiRunResult too
    sim.save("reach.html")   # opens paused at step 0, camera on the moving arm and target

The real robot look, offline, in one line (a folder holding the da Vinci's OBJ files, e.g.
``RobotModels/DaVinci`` of a clone of UAIbot's ``uaibot_data`` repository)::

    Simulation([davinci, *walls], meshes="path/to/DaVinci").record(res)
"""

from __future__ import annotations

import html as _html
import json
import warnings
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..collision.primitives import Primitive, check_color, check_opacity
from ..collision.moving import MovingObstacle
from ..interop import from_uaibot, is_uaibot_object
from ..robots.manipulator import Manipulator, MeshRef, RigidBody
from ..validation import as_flag, as_htm
from ._encoding import b64
from .results import task_error
from ._meshes import cluster_vertices, encode_mesh, load_mesh, mesh_file_name
from .shapes import shape_entry, shapes_js
from ._threejs import THREEJS_LICENSE, threejs_source

__all__ = ["Frame", "Simulation"]

# arms that were recorded (controlled), one hue each (dark, light for alternate links); none
# is red or amber, which mean "penetration" and "closer than d_safe"
_ARM_COLORS = (("#1f5fc4", "#5b8fe0"), ("#0b8a7e", "#45b8ad"), ("#6a47bd", "#9f86e0"),
               ("#8a5a2b", "#b9875a"))
_IDLE_COLORS = ("#a9b0ba", "#c8cdd4")   # arms that only stand there
_CHEST_COLOR = "#858b95"
_OBSTACLE_COLOR = "#9c8f80"
_MESH_COLOR = "#d9dde3"
AMBER = "#ffb000"   #: pairs closer than d_safe
RED = "#e0101a"     #: pairs in penetration (signed distance < 0)
_CONST_TOL = 1e-9  # a body whose pose moves less than this (m, and rotation entries) is static
_VIEWS = ("front", "top", "side")
#: pairs farther apart than this (m) are not measured for the page (the readout says "> 0.3 m");
#: the controller prunes at its mu (0.1 to 0.25 m by default) in the same way
MEASURE_DIST = 0.3
_FAMILY_LABEL = {"external": "obstacles", "chest": "chest", "self": "self", "arms": "arms"}


class Frame:
    """A pose drawn as thick axes (x magenta, y green, z blue; red is kept for penetration)
    of length ``size`` m with a ball at its origin, e.g. a target.

    Args:
        htm: (4, 4) world pose.
        size: axis length, m (> 0); the default 0.15 m reads well at the cart's scale.
        name: a label (the legend and the page data show it).
        color: colour of the origin ball (``"#rrggbb"``, ``"#rgb"`` or a CSS name); None:
            dark grey.
    """

    def __init__(self, htm: Any, size: float = 0.15, name: str = "",
                 color: str | None = None) -> None:
        self.htm = as_htm(htm, "htm")
        if isinstance(size, (bool, str)) or not isinstance(size, (int, float, np.integer,
                                                                 np.floating)):
            raise TypeError(f"size must be a length in metres (a number), got {type(size).__name__}")
        size = float(size)
        if not np.isfinite(size) or size <= 0:
            raise ValueError(f"size must be a positive length in metres, got {size!r}")
        self.size = size
        self.name = str(name)
        self.color = check_color(color, "color")

    def __repr__(self) -> str:
        return f"Frame(origin={np.round(self.htm[:3, 3], 4).tolist()}, size={self.size})"


class _Track:
    """The keyframes of one arm: chunks of times (k,), configurations (k, n), witness pairs."""

    def __init__(self, arm: Manipulator, label: str) -> None:
        self.arm = arm
        self.label = label
        self.t: list[np.ndarray] = []
        self.q: list[np.ndarray] = []
        self.witness: list[list[Any] | None] = []
        self.err: list[np.ndarray] = []   # per chunk (k, 2): position error m, axis error deg
        self.last = -np.inf  # time of the latest keyframe, s
        self.d_safe: float | None = None  # from the recorded result, when it has one
        self.err_pose = False              # the recorded task error is a pose task's (m, deg)

    def events(self) -> tuple[np.ndarray, np.ndarray, list[Any]]:
        """All keyframes sorted by time (stable: a later call wins at equal times)."""
        if not self.t:
            return np.zeros(0), np.zeros((0, self.arm.n)), []
        t = np.concatenate(self.t)
        q = np.concatenate(self.q)
        w: list[Any] = []
        for chunk_t, chunk_w in zip(self.t, self.witness):
            w.extend(chunk_w if chunk_w is not None else [None] * len(chunk_t))
        order = np.argsort(t, kind="stable")
        return t[order], q[order], [w[i] for i in order]

    def errors(self) -> np.ndarray:
        """(K, 2) task error per keyframe, sorted like :meth:`events` (NaN where unknown)."""
        if not self.t:
            return np.zeros((0, 2))
        t = np.concatenate(self.t)
        e = np.concatenate(self.err)
        return e[np.argsort(t, kind="stable")]


class _Bodies:
    """Collects drawn bodies: metadata for the page and a pose per frame (static or moving)."""

    def __init__(self, n_frames: int) -> None:
        self.n_frames = n_frames
        self.meta: list[dict[str, Any]] = []
        self.static: list[np.ndarray] = []
        self.moving: list[np.ndarray] = []

    def add(self, pose: np.ndarray, **meta: Any) -> None:
        """``pose`` (4, 4) or (F, 4, 4); a (F, 4, 4) pose that does not change is stored once."""
        if pose.ndim == 3 and pose.shape[0] > 1 and \
                np.max(np.abs(pose[:, :3, :] - pose[0, :3, :])) > _CONST_TOL:
            meta["p"] = [1, len(self.moving)]
            self.moving.append(pose[:, :3, :])
        else:
            meta["p"] = [0, len(self.static)]
            self.static.append((pose[0] if pose.ndim == 3 else pose)[:3, :])
        self.meta.append(meta)


def _as_witness(w: Any, name: str) -> np.ndarray | None:
    """(k, 2, 3) float64 from a pair (pa (k, 3), pb (k, 3)); None stays None."""
    if w is None:
        return None
    if not isinstance(w, (tuple, list)) or len(w) != 2:
        raise ValueError(f"{name} must be a pair (pa (k, 3), pb (k, 3)), got {type(w).__name__}")
    pa = np.asarray(w[0], dtype=np.float64).reshape(-1, 3) if np.size(w[0]) else np.zeros((0, 3))
    pb = np.asarray(w[1], dtype=np.float64).reshape(-1, 3) if np.size(w[1]) else np.zeros((0, 3))
    if pa.shape != pb.shape or not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        raise ValueError(f"{name}: pa and pb must be finite arrays of the same shape (k, 3), "
                         f"got {pa.shape} and {pb.shape}")
    return np.stack([pa, pb], axis=1)


def _blend(a: str, b: str, w: float) -> str:
    """``#rrggbb`` between colours ``a`` and ``b`` (both ``#rrggbb``), ``w`` of the way to b."""
    ca = np.array([int(a[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)
    cb = np.array([int(b[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)
    c = np.round((1 - w) * ca + w * cb).astype(int)
    return "#" + "".join(f"{v:02x}" for v in c)


def _as_camera(camera: Any) -> str | tuple[np.ndarray, np.ndarray] | None:
    """None, a preset name or (eye (3,), target (3,)) finite and apart; errors name camera."""
    if camera is None or (isinstance(camera, str) and camera == "auto"):
        return None
    if isinstance(camera, str):
        if camera not in _VIEWS:
            raise ValueError(f"camera must be None, 'auto', one of {', '.join(_VIEWS)} or "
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


def _fill(template: str, parts: dict[str, str]) -> str:
    """``template`` with each placeholder key replaced (once, in order) by its text."""
    for key, value in parts.items():
        head, sep, tail = template.partition(key)
        if not sep:
            raise RuntimeError(f"viewer template lacks {key}")
        template = head + value + tail
    return template


@lru_cache(maxsize=None)
def _asset(name: str) -> str:
    return resources.files("uaibot_davinci").joinpath("assets").joinpath(name).read_text(encoding="utf-8")


class Simulation:
    """An animation of robots, obstacles and frames, saved as one self-contained HTML file.

    Args:
        objects: what to draw: a cart such as :class:`~uaibot_davinci.robots.davinci.DaVinci`
            (any object with ``arms``, Manipulators, and ``chest``, a RigidBody: see
            :func:`is_cart`), :class:`Manipulator`, :class:`RigidBody`, ``Box`` / ``Cylinder`` /
            ``Ball`` obstacles and :class:`Frame` poses.
        meshes: ``None`` (draw the collision primitives), ``"url"`` (the page fetches each
            mesh's public URL; where that fails the link keeps its primitives and the page
            says so) or a folder holding the OBJ files under their URL basenames (embedded:
            the page needs no network), e.g. ``RobotModels/DaVinci`` of UAIbot's
            ``uaibot_data`` repository.
        overlay: with meshes, also draw the primitives as translucent overlays.
        mesh_decimate: with embedded meshes, simplify by vertex clustering on this cell size (m).
        mesh_quantize: with embedded meshes, store vertices as uint16 on each mesh's bounding box.
        eef_axes: draw the end-effector axes, a tool-tip ball and the tip's path of every arm
            that has keyframes.
        title: the page title.
        autoplay: start playing when the page opens (default: paused at step 0);
            loop: start over at the end. A ``#frame=N`` URL hash pauses at N.
        camera: the first view: None or ``"auto"`` (framed on the moving arms' workspace and
            the frames, e.g. the target, from the side away from the cart), one of
            ``"front"``, ``"top"``, ``"side"`` (the page's preset views, same framing), or
            ``(eye (3,), target (3,))`` in world coordinates, m. The page's reset button
            returns to it.
        highlight: compute the distances of the recorded arms and show them (amber pairs,
            red penetrations, closest pair, readout); False draws the motion only.
        d_safe: the distance below which a pair is amber, m (>= 0); None: the recorded
            result's ``d_safe`` (0.01 m when it has none).
        height: height of the Jupyter view, px.
    """

    def __init__(self, objects: Iterable[Any] = (), *, meshes: str | Path | None = None,
                 overlay: bool = False, mesh_decimate: float | None = None,
                 mesh_quantize: bool = False, eef_axes: bool = True,
                 title: str = "uaibot_davinci", autoplay: bool = False, loop: bool = False,
                 camera: str | tuple[Any, Any] | None = None, highlight: bool = True,
                 d_safe: float | None = None, height: int = 560) -> None:
        if meshes is not None and str(meshes) != "url":
            if not isinstance(meshes, (str, Path)):
                raise TypeError(f"meshes must be None, 'url' or a folder path, got "
                                f"{type(meshes).__name__}")
            folder = Path(meshes).expanduser()
            if not folder.is_dir():
                raise ValueError(f"meshes must be None, 'url' or an existing folder of OBJ files, "
                                 f"got {str(meshes)!r}")
            meshes = folder
        self.meshes = meshes
        self.overlay = as_flag(overlay, "overlay")
        self.mesh_decimate = None if mesh_decimate is None else float(mesh_decimate)
        if self.mesh_decimate is not None and not self.mesh_decimate > 0:
            raise ValueError(f"mesh_decimate must be a positive cell size in metres, got {mesh_decimate!r}")
        self.mesh_quantize = as_flag(mesh_quantize, "mesh_quantize")
        self.eef_axes = as_flag(eef_axes, "eef_axes")
        if not isinstance(title, str):
            raise TypeError(f"title must be a string, got {type(title).__name__}")
        self.title = title
        self.autoplay, self.loop = as_flag(autoplay, "autoplay"), as_flag(loop, "loop")
        self.camera = _as_camera(camera)
        self.highlight = as_flag(highlight, "highlight")
        if d_safe is not None:
            if isinstance(d_safe, (bool, str)) or not isinstance(d_safe, (int, float, np.integer,
                                                                         np.floating)):
                raise TypeError(f"d_safe must be a distance in metres, got {type(d_safe).__name__}")
            d_safe = float(d_safe)
            if not np.isfinite(d_safe) or d_safe < 0:
                raise ValueError(f"d_safe must be a finite distance >= 0 m, got {d_safe!r}")
        self.d_safe = d_safe
        if isinstance(height, bool) or not isinstance(height, (int, np.integer)) or height < 100:
            raise ValueError(f"height must be a whole number of pixels >= 100, got {height!r}")
        self.height = int(height)
        self._items: list[tuple[str, Any, dict[str, Any]]] = []
        self._tracks: dict[int, _Track] = {}
        self._chests: set[int] = set()            # ids of the carts' chests (their own family)
        self._arm_excluded: dict[int, tuple] = {}  # arm id -> its cart's arm_pairs_excluded
        self._arm_pairs: list[tuple[int, int]] = []  # (arm id, arm id) pairs to measure
        for obj in objects:
            self.add(obj)

    # ----------------------------------------------------------------- scene
    def add(self, obj: Any, *, color: str | None = None, opacity: float | None = None,
            name: str | None = None) -> "Simulation":
        """Add a cart (e.g. a DaVinci), Manipulator, RigidBody, primitive, MovingObstacle or Frame;
        returns self.

        UAIBot's own ``Box``, ``Cylinder``, ``Ball`` and ``Frame`` are accepted too (converted,
        see :mod:`uaibot_davinci.interop`). An obstacle's own ``color`` / ``opacity``
        attributes (kept from UAIBot's objects) are used unless ``color`` / ``opacity`` are given.
        """
        if is_uaibot_object(obj):
            if type(obj).__name__ == "Frame" and hasattr(obj, "htm"):
                obj = Frame(np.asarray(obj.htm, dtype=np.float64),
                            size=float(getattr(obj, "size", 0.1)), name=str(obj.name or ""))
            else:
                obj = from_uaibot(obj, "obj")
        color, opacity = check_color(color, "color"), check_opacity(opacity, "opacity")
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a string, got {type(name).__name__}")
        if isinstance(obj, Primitive):
            color = getattr(obj, "color", None) if color is None else color
            opacity = getattr(obj, "opacity", None) if opacity is None else opacity
        style = {"color": color, "opacity": opacity, "name": name}
        if is_cart(obj):
            excluded = tuple(getattr(obj, "arm_pairs_excluded", ()) or ())
            for arm in obj.arms:
                self._add_arm(arm, style)
                self._arm_excluded[id(arm)] = excluded
            self._items.append(("rigid", obj.chest, style))
            self._chests.add(id(obj.chest))
        elif isinstance(obj, Manipulator):
            self._add_arm(obj, style)
        elif isinstance(obj, RigidBody):
            self._items.append(("rigid", obj, style))
        elif isinstance(obj, Primitive):
            self._items.append(("obstacle", obj, style))
        elif isinstance(obj, MovingObstacle):
            self._items.append(("moving", obj, style))
        elif isinstance(obj, Frame):
            self._items.append(("frame", obj, style))
        else:
            raise TypeError("Simulation objects must be a cart (an object with .arms, a "
                            "sequence of Manipulator, and .chest, a RigidBody, e.g. DaVinci), "
                            "Manipulator, RigidBody, a primitive (Box, Cylinder, Ball, ...), "
                            f"MovingObstacle or Frame, got {type(obj).__name__}")
        return self

    def _add_arm(self, arm: Manipulator, style: dict[str, Any]) -> None:
        if id(arm) in self._tracks:
            return
        label = arm.name if arm.name not in {t.label for t in self._tracks.values()} \
            else f"{arm.name}#{len(self._tracks)}"
        self._tracks[id(arm)] = _Track(arm, label)
        self._items.append(("arm", arm, style))

    def _track(self, arm: Any) -> _Track:
        track = self._tracks.get(id(arm))
        if track is None:
            name = getattr(arm, "name", type(arm).__name__)
            raise ValueError(f"arm {name!r} is not part of this Simulation; add it (or the DaVinci "
                             "that holds it) first")
        return track

    # -------------------------------------------------------------- keyframes
    def add_frame(self, t: float, arm: Manipulator, q: Any,
                  witness: tuple[Any, Any] | None = None) -> None:
        """Keyframe: ``arm`` at configuration ``q`` (n,) at time ``t`` (s).

        Other arms keep their last keyframe's configuration (their ``q0`` before the first).
        ``witness`` = (pa (k, 3), pb (k, 3)) draws k segments (closest-point pairs) in this frame.
        Times of one arm must not go backwards (an equal time replaces that keyframe).
        """
        track = self._track(arm)
        if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer,
                                                                  np.floating)):
            raise TypeError(f"t must be a time in seconds (a number), got {type(t).__name__}")
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f"t must be a finite time in seconds, got {t!r}")
        self._check_after_last(track, t, "t")
        q = track.arm.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({track.arm.n},), got {q.shape}")
        track.last = t
        track.t.append(np.array([t]))
        track.q.append(q[None, :].copy())
        track.witness.append([_as_witness(witness, "witness")])
        track.err.append(np.full((1, 2), np.nan))

    def record(self, res: Any, *, arm: Manipulator | None = None, witness: Sequence[Any] | None = None,
               t_offset: float = 0.0) -> None:
        """All frames of a trajectory at once: ``res.arm``, ``res.t`` (T,), ``res.q`` (T, n).

        A :class:`~uaibot_davinci.control.multi.MultiRunResult` (``res.runs``) records every
        arm's run, and the pairs of its ``min_dist_arms`` are measured and highlighted too.
        ``res.r`` (T, dim) gives the readout's task error, ``res.d_safe`` the amber distance.

        Args:
            res: a control result (any object with those fields).
            arm: overrides ``res.arm``.
            witness: optional T pairs (pa (k, 3), pb (k, 3)) or None, one per step; defaults to
                ``res.witness`` when present.
            t_offset: added to every time, s.
        """
        if arm is None and hasattr(res, "runs"):      # several arms (MultiRunResult)
            runs = list(res.runs)
            for run in runs:
                self._track(getattr(run, "arm", None))   # every arm known before recording
            for run in runs:
                self.record(run, t_offset=t_offset)
            for i, j in getattr(res, "min_dist_arms", {}) or {}:
                pair = (id(runs[int(i)].arm), id(runs[int(j)].arm))
                if pair not in self._arm_pairs:
                    self._arm_pairs.append(pair)
            return
        arm = getattr(res, "arm", None) if arm is None else arm
        if arm is None:
            raise ValueError("record needs res.arm (a Manipulator) or arm=...")
        track = self._track(arm)
        t = np.asarray(getattr(res, "t", None), dtype=np.float64) + float(t_offset)
        q = track.arm.check_q(getattr(res, "q", None), "res.q")
        if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
            raise ValueError(f"res.t must have shape (T,) and res.q shape (T, {track.arm.n}), got "
                             f"{t.shape} and {q.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("res.t must be finite")
        if np.any(np.diff(t) < 0):
            k = int(np.flatnonzero(np.diff(t) < 0)[0])
            raise ValueError(f"res.t must not go backwards: res.t[{k + 1}] = {t[k + 1]:g} s comes "
                             f"after res.t[{k}] = {t[k]:g} s")
        if t.size:
            self._check_after_last(track, float(t[0]), "res.t[0] + t_offset")
        if witness is None:
            witness = getattr(res, "witness", None)
        if witness is not None:
            if len(witness) != t.shape[0]:
                raise ValueError(f"witness must have one entry per step ({t.shape[0]}), got {len(witness)}")
            wl: list[Any] | None = [_as_witness(w, f"witness[{i}]") for i, w in enumerate(witness)]
        else:
            wl = None
        if not t.size:  # a run of 0 steps: nothing to animate (the arm stays at q0)
            return
        track.last = float(t[-1])
        track.t.append(t.copy())
        track.q.append(q.copy())
        track.witness.append(wl)
        err, pose = task_error(res, t.shape[0])
        track.err.append(err)
        track.err_pose = track.err_pose or pose
        d = getattr(res, "d_safe", None)
        if isinstance(d, (int, float, np.integer, np.floating)) and np.isfinite(d) and d >= 0:
            track.d_safe = float(d)

    @staticmethod
    def _check_after_last(track: _Track, t: float, name: str) -> None:
        """ValueError when time ``t`` comes before the last keyframe of ``track``."""
        if t < track.last:
            raise ValueError(f"{name} = {t:g} s goes back in time: arm {track.label!r} already "
                             f"has a keyframe at {track.last:g} s (add keyframes in time order, or "
                             "use record(..., t_offset=...) for a later run)")

    @property
    def times(self) -> np.ndarray:
        """(F,) the frame times, s: every keyframe time once, sorted ([0] with no keyframes)."""
        ts = [c for tr in self._tracks.values() for c in tr.t]
        return np.unique(np.concatenate(ts)) if ts else np.zeros(1)

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    def configurations(self) -> dict[str, np.ndarray]:
        """Per arm label, the configuration (F, n) drawn in each frame."""
        times = self.times
        out = {}
        for tr in self._tracks.values():
            et, eq, _ = tr.events()
            Q = np.tile(tr.arm.q0, (times.shape[0], 1))
            if et.shape[0]:
                idx = np.searchsorted(et, times, side="right") - 1
                has = idx >= 0
                Q[has] = eq[idx[has]]
            out[tr.label] = Q
        return out

    # ------------------------------------------------------------ page data
    def _d_safe(self) -> float:
        """The amber distance: the option, else the first recorded result's, else 0.01 m."""
        if self.d_safe is not None:
            return self.d_safe
        for tr in self._tracks.values():
            if tr.d_safe is not None:
                return tr.d_safe
        return 0.01

    def scene_data(self) -> dict[str, Any]:
        """The page's JSON (arrays already base64); see :func:`~._encoding.load_scene_data`."""
        times = self.times
        nf = times.shape[0]
        bodies = _Bodies(nf)
        meshes: list[dict[str, Any]] = []
        mesh_index: dict[str, int] = {}
        configs = self.configurations()
        moving_tracks = [tr for tr in self._tracks.values() if tr.t]
        palette = {id(tr.arm): _ARM_COLORS[i % len(_ARM_COLORS)] for i, tr in enumerate(moving_tracks)}

        def mesh_id(ref: MeshRef) -> int:
            key = ref.url
            if key not in mesh_index:
                mesh_index[key] = len(meshes)
                meshes.append(self._mesh_entry(ref))
            return mesh_index[key]

        witness: list[list[np.ndarray]] = [[] for _ in range(nf)]
        prim_body: dict[tuple[int, int, int], int] = {}   # (arm id, link, j) -> body
        chest_body: dict[tuple[int, int], int] = {}       # (chest id, j) -> body
        obstacle_body: list[int] = []                      # the "external" family's order
        obstacles: list[Any] = []
        chests: list[RigidBody] = []
        focus: list[np.ndarray] = []                       # (k, 3) points to frame
        arms_meta: list[dict[str, Any]] = []
        frames_meta: list[dict[str, Any]] = []
        paths: list[np.ndarray] = []
        n_rigid = n_obst = n_frame = 0
        for kind, obj, style in self._items:
            if kind == "arm":
                tr = self._tracks[id(obj)]
                arm: Manipulator = obj
                moving = bool(tr.t)
                colors = palette.get(id(arm), _IDLE_COLORS)
                Q = configs[tr.label] if moving else arm.q0[None, :]
                F = arm.frames(Q)  # (F, n+1, 4, 4) from our kinematics
                H = arm.primitive_htm_from_frames(F)  # (F, m, 4, 4)
                for j in range(arm.n_primitives):
                    link = int(arm.primitive_link[j])
                    local = arm.links[link].primitives[int(arm.primitive_index_in_link[j])]
                    prim_body[(id(arm), link, int(arm.primitive_index_in_link[j]))] = len(bodies.meta)
                    bodies.add(H[:, j], **shape_entry(local),
                               c=style["color"] or colors[link % 2],
                               o=1.0 if style["opacity"] is None else style["opacity"],
                               r="prim", own=tr.label, l=link, j=int(arm.primitive_index_in_link[j]),
                               g=f"{tr.label}/{link}")
                    if moving:
                        c = H[:, j, :3, 3]
                        if np.ptp(c, axis=0).max() > 0.005:   # a part that moves: the workspace
                            focus.append(c[:: max(1, nf // 60)])
                if self.meshes is not None:
                    tint = _blend(colors[1], "#ffffff", 0.45) if moving else _MESH_COLOR
                    for link, geo in enumerate(arm.links):
                        for j, ref in enumerate(geo.meshes):
                            bodies.add(F[:, link + 1] @ ref.htm, k="mesh", m=mesh_id(ref),
                                       s=[ref.scale] * 3, c=tint, o=1.0, r="mesh",
                                       own=tr.label, l=link, j=j, g=f"{tr.label}/{link}")
                arms_meta.append({"label": tr.label, "color": colors[0], "controlled": moving})
                if moving:
                    eef = F[:, arm.n] @ arm.htm_n_eef
                    if self.eef_axes:
                        bodies.add(eef, k="axes", s=[0.06] * 3, r="eef",
                                   own=tr.label, n=f"{tr.label} end effector", o=1.0, c="")
                        bodies.add(eef, k="ball", s=[0.014] * 3, r="tip", own=tr.label,
                                   c=colors[0], o=1.0)
                        paths.append(eef[:, :3, 3])
                    focus.append(eef[:: max(1, nf // 60), :3, 3])
                    et, _, ew = tr.events()
                    frame_of = np.searchsorted(times, et)
                    for k, w in zip(frame_of, ew):
                        if w is not None and len(w):
                            witness[int(k)].append(w)
            elif kind == "rigid":
                body: RigidBody = obj
                label = style["name"] or body.name or f"rigid{n_rigid}"
                n_rigid += 1
                is_chest = id(body) in self._chests
                if is_chest:
                    chests.append(body)
                for j, p in enumerate(body.primitives):
                    if is_chest:
                        chest_body[(id(body), j)] = len(bodies.meta)
                    else:                       # another rigid body: one more obstacle
                        obstacle_body.append(len(bodies.meta))
                        obstacles.append(p)
                    bodies.add(p.htm, **shape_entry(p),
                               c=style["color"] or _CHEST_COLOR,
                               o=1.0 if style["opacity"] is None else style["opacity"],
                               r="prim", own=label, l=-1, j=j, g=label)
                if self.meshes is not None:
                    for j, (ref, pose) in enumerate(zip(body.meshes, body.mesh_poses())):
                        bodies.add(pose, k="mesh", m=mesh_id(ref), s=[ref.scale] * 3, c=_MESH_COLOR,
                                   o=1.0, r="mesh", own=label, l=-1, j=j, g=label)
            elif kind == "obstacle":
                label = style["name"] or getattr(obj, "name", "") or f"obstacle{n_obst}"
                n_obst += 1
                obstacle_body.append(len(bodies.meta))
                obstacles.append(obj)
                bodies.add(obj.htm, **shape_entry(obj),
                           c=style["color"] or _OBSTACLE_COLOR,
                           o=0.55 if style["opacity"] is None else float(style["opacity"]),
                           r="obst", own=label, g=f"obstacle:{label}")
            elif kind == "moving":
                # drawn where it is at every frame (the frames' times: k dt of the run); the
                # near-miss readout measures the still obstacles only
                label = style["name"] or obj.name or f"obstacle{n_obst}"
                n_obst += 1
                dt = float(np.median(np.diff(times))) if nf > 1 else 1.0
                prim = obj.primitive
                bodies.add(np.stack([obj.htm_at(float(t), dt) for t in times]),
                           **shape_entry(prim),
                           c=style["color"] or _OBSTACLE_COLOR,
                           o=0.55 if style["opacity"] is None else float(style["opacity"]),
                           r="obst", own=label, g=f"obstacle:{label}")
            else:  # frame
                label = style["name"] or obj.name or f"frame{n_frame}"
                n_frame += 1
                bodies.add(obj.htm, k="axes", s=[obj.size] * 3, r="frame", own=label, n=label,
                           o=1.0, c=style["color"] or obj.color or "")
                frames_meta.append({"label": label})
                focus.append(obj.htm[None, :3, 3] + obj.size * np.array([[0, 0, 0], [1, 1, 1],
                                                                         [-1, -1, -1]]))

        missing = [m["missing"] for m in meshes if "missing" in m]
        if missing:
            warnings.warn(f"{len(missing)} of {len(meshes)} mesh files not found in {self.meshes} "
                          f"(e.g. {', '.join(missing[:3])}); their links keep the primitives and "
                          "the page says so", stacklevel=3)
        analysis = self._analyse(moving_tracks, configs, obstacles, obstacle_body, chests,
                                 chest_body, prim_body) if self.highlight else None
        static = np.stack(bodies.static) if bodies.static else np.zeros((0, 3, 4))
        moving = np.stack(bodies.moving, axis=1) if bodies.moving else np.zeros((nf, 0, 3, 4))
        view = None
        if focus:
            pts = np.concatenate(focus)
            if analysis is not None and analysis["near"].size:
                pts = np.concatenate([pts, analysis["near"]])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            center = (lo + hi) / 2
            cart = np.mean([p.htm[:3, 3] for c in chests for p in c.primitives], axis=0) \
                if chests else None
            away = None if cart is None else center[:2] - cart[:2]
            azimuth = float(np.arctan2(away[1], away[0])) if away is not None and \
                np.linalg.norm(away) > 0.05 else -0.9
            view = {"center": [float(x) for x in center],
                    "radius": float(max(0.5 * np.linalg.norm(hi - lo), 0.15)),
                    "azimuth": azimuth}
        camera: Any = None
        if isinstance(self.camera, tuple):
            camera = {"eye": self.camera[0].tolist(), "target": self.camera[1].tolist()}
        elif isinstance(self.camera, str):
            camera = {"view": self.camera}
        data: dict[str, Any] = {
            "version": 2,
            "title": self.title,
            "nFrames": int(nf),
            "t": b64(times, "f8"),
            "bodies": bodies.meta,
            "nMoving": int(moving.shape[1]),
            "static": b64(static, "f4"),
            "moving": b64(moving, "f4"),
            "meshes": meshes,
            "witness": None,
            "arms": arms_meta,
            "frames": frames_meta,
            "paths": [b64(pth, "f4") for pth in paths],
            "analysis": None,
            "colors": {"amber": AMBER, "red": RED},
            "options": {
                "autoplay": self.autoplay, "loop": self.loop, "overlay": self.overlay,
                "meshMode": "none" if self.meshes is None else ("url" if self.meshes == "url" else "embedded"),
                "camera": camera, "view": view,
            },
            "license": THREEJS_LICENSE,
        }
        if analysis is not None:
            data["analysis"] = {k: v for k, v in analysis.items() if k != "near"}
        if any(witness):
            per = [np.concatenate(w) if w else np.zeros((0, 2, 3)) for w in witness]
            off = np.concatenate([[0], np.cumsum([len(p) for p in per])])
            data["witness"] = {"seg": b64(np.concatenate(per), "f4"), "off": b64(off, "u4"),
                               "max": int(max(len(p) for p in per))}
        return data

    def _analyse(self, tracks: list[_Track], configs: dict[str, np.ndarray],
                 obstacles: list[Any], obstacle_body: list[int],
                 chests: list[RigidBody], chest_body: dict[tuple[int, int], int],
                 prim_body: dict[tuple[int, int, int], int]) -> dict[str, Any] | None:
        """Distances of the recorded arms at every frame: the page's highlights, closest pairs
        and readout (base64), and ``near``: witness points of pairs within 0.1 m (for framing).
        The closest pair's segment joins its two closest points; for an overlapping pair
        (d < 0) it runs from the arm's deepest point along the normal by the depth -d (the
        motion that would separate them), so that its length is |d| either way.

        Per frame k: ``hl`` codes ``4 * body + level`` (level 1: 0 <= d < d_safe, amber;
        2: d < 0, red) for both bodies of every such pair; per recorded arm the closest pair
        (``closest``: (F, A, 2, 3) witness points, ``closest_d`` (F, A) m); per family the
        scene has (``families``) the closest distance (``dist`` (F, nfam) m, inf: no pair
        within :data:`MEASURE_DIST`) and per arm the task error (``err`` (F, A, 2): m, deg;
        NaN: none).
        """
        if not tracks:
            return None
        times = self.times
        nf = times.shape[0]
        d_safe = self._d_safe()
        families = (["external"] if obstacles else []) + (["chest"] if chests else []) + \
            ["self"] + (["arms"] if self._arm_pairs else [])
        fam_index = {f: i for i, f in enumerate(families)}
        A = len(tracks)
        arm_slot = {id(tr.arm): a for a, tr in enumerate(tracks)}
        dist = np.full((nf, len(families)), np.inf)
        closest = np.full((nf, A, 2, 3), np.nan)
        closest_d = np.full((nf, A), np.inf)
        levels: list[dict[int, int]] = [{} for _ in range(nf)]
        near: list[np.ndarray] = []

        def take(k: int, fam: str, rows: Any, slots: tuple[int, ...],
                 body_a: Any, body_b: Any) -> None:
            if not len(rows):
                return
            d = rows.dist
            i = int(np.argmin(d))
            fi = fam_index[fam]
            dist[k, fi] = min(dist[k, fi], float(d[i]))
            for a in slots:
                if d[i] < closest_d[k, a]:
                    closest_d[k, a] = float(d[i])
                    closest[k, a, 0] = rows.point_robot[i]
                    # apart: the two closest points; overlapping: the arm's deepest point and
                    # where the separating translation (depth along the normal) takes it
                    closest[k, a, 1] = rows.point_obstacle[i] if d[i] >= 0 else \
                        rows.point_robot[i] - d[i] * rows.normal[i]
            close = np.flatnonzero(d < 0.1)
            if close.size and k % 4 == 0:
                near.append(rows.point_robot[close])
            for r in np.flatnonzero(d < d_safe):
                level = 2 if d[r] < 0 else 1
                for body in (body_a(r), body_b(r)):
                    if body is not None and levels[k].get(body, 0) < level:
                        levels[k][body] = level

        for tr in tracks:
            arm = tr.arm
            aid = id(arm)
            Q = configs[tr.label]
            slot = (arm_slot[aid],)

            def own(r: int, rows: Any, _aid: int = aid) -> int | None:
                return prim_body.get((_aid, int(rows.link[r]), int(rows.primitive[r])))

            if obstacles:
                batch = arm.compute_dist(obstacles, Q, max_dist=MEASURE_DIST)
                for k, rows in enumerate(batch):
                    take(k, "external", rows, slot, lambda r, rw=rows: own(r, rw),
                         lambda r, rw=rows: obstacle_body[int(rw.obstacle[r])])
            for chest in chests:
                batch = arm.compute_dist_chest(chest, Q, max_dist=MEASURE_DIST)
                for k, rows in enumerate(batch):
                    take(k, "chest", rows, slot, lambda r, rw=rows: own(r, rw),
                         lambda r, rw=rows, c=id(chest): chest_body.get((c, int(rw.obstacle[r]))))
            batch = arm.compute_dist_auto(Q, max_dist=MEASURE_DIST)
            for k, rows in enumerate(batch):
                take(k, "self", rows, slot, lambda r, rw=rows: own(r, rw),
                     lambda r, rw=rows: prim_body.get((aid, int(rw.obstacle_link[r]),
                                                       int(rw.obstacle[r]))))
        by_id = {id(tr.arm): tr for tr in tracks}
        for ida, idb in self._arm_pairs:
            if ida not in by_id or idb not in by_id:
                continue
            ta, tb = by_id[ida], by_id[idb]
            Qa, Qb = configs[ta.label], configs[tb.label]
            excluded = self._arm_excluded.get(ida, ())
            for k in range(nf):
                rows = ta.arm.compute_dist_arm(tb.arm, Qa[k], Qb[k], max_dist=MEASURE_DIST,
                                               exclude=excluded)
                take(k, "arms", rows, (arm_slot[ida], arm_slot[idb]),
                     lambda r, rw=rows: prim_body.get((ida, int(rw.link[r]), int(rw.primitive[r]))),
                     lambda r, rw=rows: prim_body.get((idb, int(rw.obstacle_link[r]),
                                                       int(rw.obstacle[r]))))
        err = np.full((nf, A, 2), np.nan)
        for a, tr in enumerate(tracks):
            et, _, _ = tr.events()
            idx = np.searchsorted(et, times, side="right") - 1
            has = idx >= 0
            err[has, a] = tr.errors()[idx[has]]
        codes = [np.array([4 * b + lv for b, lv in sorted(lv_k.items())], dtype=np.int64)
                 for lv_k in levels]
        off = np.concatenate([[0], np.cumsum([len(c) for c in codes])])
        allc = np.concatenate(codes) if off[-1] else np.zeros(0, dtype=np.int64)
        return {
            "dSafe": d_safe,
            "measure": MEASURE_DIST,
            "families": families,
            "labels": [_FAMILY_LABEL.get(f, f) for f in families],
            "arms": [tr.label for tr in tracks],
            "errPose": [bool(tr.err_pose) for tr in tracks],
            "dist": b64(dist, "f4"),
            "closest": b64(closest, "f4"),
            "closest_d": b64(closest_d, "f4"),
            "err": b64(err, "f4"),
            "hl": {"off": b64(off, "u4"), "code": b64(allc, "u4")},
            "near": np.concatenate(near) if near else np.zeros((0, 3)),
        }

    def _mesh_entry(self, ref: MeshRef) -> dict[str, Any]:
        if self.meshes == "url":
            return {"url": ref.url}
        name = mesh_file_name(ref.url)
        path = Path(self.meshes) / name  # type: ignore[arg-type]
        if not path.is_file():     # said once per page, in scene_data
            return {"missing": name}
        v, f = load_mesh(path)
        if self.mesh_decimate is not None:
            v, f = cluster_vertices(v, f, self.mesh_decimate)
        entry = encode_mesh(v, f, self.mesh_quantize)
        entry["name"] = name
        return entry

    # ------------------------------------------------------------------ output
    def to_html(self) -> str:
        """The whole page as a string (three.js, viewer and data inlined)."""
        data = json.dumps(self.scene_data(), separators=(",", ":")).replace("</", "<\\/")
        page = _asset("viewer.html")
        parts = {
            "/*@UD_TITLE@*/": _html.escape(self.title),
            "/*@UD_THREE@*/": threejs_source(),
            "/*@UD_VIEWER@*/": _fill(_asset("viewer.js"), {"/*@UD_SHAPES@*/": shapes_js()}),
            "/*@UD_DATA@*/": data,
        }
        return _fill(page, parts)

    def save(self, path: str | Path) -> Path:
        """Write the page to ``path`` (one self-contained file, opens with no network).

        Missing parent folders are created. Returns the path.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_html(), encoding="utf-8")
        return path

    def _repr_html_(self) -> str:
        """Jupyter: the animation inline, in an iframe whose ``srcdoc`` holds the whole page."""
        return (f'<iframe srcdoc="{_html.escape(self.to_html(), quote=True)}" '
                f'style="width:100%;height:{self.height}px;border:0" allowfullscreen></iframe>')

    def __repr__(self) -> str:
        arms = ", ".join(tr.label for tr in self._tracks.values())
        return f"Simulation(arms=[{arms}], items={len(self._items)}, frames={self.n_frames})"
