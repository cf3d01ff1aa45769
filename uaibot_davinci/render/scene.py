"""Animations as one self-contained HTML page: the da Vinci, obstacles and frames over time.

Python computes the world pose of every drawn body for every frame from our kinematics
(:meth:`~uaibot_davinci.robots.manipulator.Manipulator.frames`, then
``primitive_htm_from_frames`` for the collision primitives and ``F[link + 1] @ mesh.htm`` for
the meshes); the page only places bodies (3x4 float32 pose per body per frame, base64) and
never rebuilds the DH chain. Bodies that do not move over the whole animation are stored
once. three.js comes from the installed ``trimesh`` package (see :mod:`._threejs`); the
viewer's own JavaScript lives in ``uaibot_davinci/assets/``.

What the page explains (``highlight=True``, the default): for every arm that has keyframes
the pairs of primitives closer than the near band (``near_band``, by default 2 ``d_safe``:
a collision-avoiding run keeps every pair beyond d_safe, and its near misses are what it has
to show) are drawn amber and the pairs in penetration (signed distance < 0) red, frame by
frame; the closest pair of every family (obstacles, chest, self, other arms) is drawn with its
witness segment and its distance at every frame, and the run's closest approach of each family
is marked on the time slider; a readout gives t, the closest distance of each family and the
task error; a legend names the colours. The distances are computed once per page
(:mod:`.highlights`) with the arms' own distance calls at the drawn configurations.

The page is put together by job: :mod:`.results` (what is read from a control result, by duck
typing), :mod:`.tracks` (each arm's keyframes), :mod:`.bodies` (the drawn bodies and the
first view), :mod:`.shapes` (each primitive type's drawing, keyed on its ``shape_name``),
:mod:`.highlights` (the distances), :mod:`.style` (the colours); this module holds the public
:class:`Simulation` and :class:`Frame`.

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
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..collision.moving import MovingObstacle
from ..collision.primitives import Primitive, check_color, check_opacity
from ..interop import from_uaibot, is_uaibot_object
from ..robots.manipulator import Manipulator, MeshRef, RigidBody
from ..validation import as_finite_array, as_flag, as_htm, as_positive
from ._encoding import b64
from ._threejs import THREEJS_LICENSE, threejs_source
from .bodies import SceneBodies, mesh_entry
from .highlights import MEASURE_DIST, measure_highlights
from .options import as_camera, as_distance, asset, fill, is_cart
from .overlays import Overlays
from .results import task_error
from .shapes import shapes_js
from .style import AMBER, ARM_COLORS, IDLE_COLORS, RED
from .tracks import Track, as_witness

__all__ = ["Frame", "Simulation", "is_cart", "AMBER", "RED", "MEASURE_DIST"]



class Frame:
    """A pose drawn as thick axes (x magenta, y green, z blue; red is kept for penetration)
    of length ``size`` m with a ball at its origin, e.g. a target, or a frame riding on an arm.

    Args:
        htm: (4, 4) world pose; with ``arm``, the pose relative to that arm's frame ``link``.
        size: axis length, m (> 0); the default 0.15 m reads well at the cart's scale.
        name: a label (the legend and the page data show it).
        color: colour of the origin ball (``"#rrggbb"``, ``"#rgb"`` or a CSS name); None:
            dark grey.
        arm: a :class:`Manipulator` of the Simulation: the frame moves with it, drawn at
            ``F_link(q) @ htm`` in every frame (e.g. the DH frames of a sweeping arm).
        link: with ``arm``: the frame after joint ``link`` (0-based, as
            ``arm.fkm(q, axis="dh")[link]``), or -1 for the arm's base.
    """

    def __init__(self, htm: Any = None, size: float = 0.15, name: str = "",
                 color: str | None = None, *, arm: Manipulator | None = None,
                 link: int | None = None) -> None:
        if arm is not None and not isinstance(arm, Manipulator):
            raise TypeError(f"arm must be a Manipulator (or None), got {type(arm).__name__}")
        if (arm is None) != (link is None):
            raise ValueError("arm and link go together: give both (a frame riding on the arm's "
                             "frame link) or neither (a pose in the world)")
        if arm is not None:
            if isinstance(link, bool) or not isinstance(link, (int, np.integer)) or \
                    not -1 <= int(link) < arm.n:
                raise ValueError(f"link must be a joint index -1..{arm.n - 1} of {arm.name!r} "
                                 f"(-1: its base), got {link!r}")
            link = int(link)
        if htm is None and arm is None:
            raise TypeError("Frame needs htm (a (4, 4) world pose), or arm and link")
        self.htm = np.eye(4) if htm is None else as_htm(htm, "htm")
        self.arm, self.link = arm, link
        if isinstance(size, (bool, str)) or not isinstance(size, (int, float, np.integer,
                                                                 np.floating)):
            raise TypeError(f"size must be a length in metres (a number), got {type(size).__name__}")
        size = float(size)
        if not np.isfinite(size) or size <= 0:
            raise ValueError(f"size must be a positive length in metres, got {size!r}")
        self.size = size
        if not isinstance(name, str):
            raise TypeError(f"name must be a string, got {type(name).__name__}")
        self.name = name
        self.color = check_color(color, "color")

    def poses(self, Q: np.ndarray) -> np.ndarray:
        """(F, 4, 4) the world pose at the arm's configurations ``Q`` (F, n); (1, 4, 4) the
        world pose of a frame that rides on no arm."""
        if self.arm is None:
            return self.htm[None]
        return self.arm.frames(Q)[:, self.link + 1] @ self.htm

    def __repr__(self) -> str:
        if self.arm is not None:
            return f"Frame(arm={self.arm.name!r}, link={self.link}, size={self.size})"
        return f"Frame(origin={np.round(self.htm[:3, 3], 4).tolist()}, size={self.size})"



class Simulation:
    """An animation of robots, obstacles and frames, saved as one self-contained HTML file.

    Args:
        objects: what to draw: a cart such as :class:`~uaibot_davinci.robots.davinci.DaVinci`
            (any object with ``arms``, Manipulators, and ``chest``, a RigidBody: see
            :func:`is_cart`), :class:`Manipulator`, :class:`RigidBody`, ``Box`` / ``Cylinder`` /
            ``Ball`` obstacles and :class:`Frame` poses (a list; one of them alone too).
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
        d_safe: the safety distance the readout compares with, m (>= 0); None: the recorded
            result's ``d_safe`` (0.01 m when it has none).
        near_band: pairs closer than this are amber, m (>= d_safe); None: 2 d_safe.
        show_rcm: draw each arm's remote centre of motion (``arm.rcm(q)``, a small white ball;
            "nominal" in the legend for a model without one, ``arm.has_rcm`` False) and its
            instrument shaft (a thin black cylinder along ``arm.shaft_line(q)``, ending at the
            tip), both moving with the arm and drawn on top of the links that hold them.
        height: height of the Jupyter view, px.

    A recorded run that escaped a local minimum (``res.escapes``) is drawn with each
    escape's planned tool-tip path (cyan), its waypoints, and its span on the time slider
    (see :meth:`record`); :meth:`add_path` and :meth:`add_points` draw other polylines and
    markers.
    """

    def __init__(self, objects: Iterable[Any] = (), *, meshes: str | Path | None = None,
                 overlay: bool = False, mesh_decimate: float | None = None,
                 mesh_quantize: bool = False, eef_axes: bool = True,
                 title: str = "uaibot_davinci", autoplay: bool = False, loop: bool = False,
                 camera: str | tuple[Any, Any] | None = None, highlight: bool = True,
                 d_safe: float | None = None, near_band: float | None = None,
                 show_rcm: bool = False, height: int = 560) -> None:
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
        self.mesh_decimate = None if mesh_decimate is None else \
            as_positive(mesh_decimate, "mesh_decimate")      # a cell size, m
        self.mesh_quantize = as_flag(mesh_quantize, "mesh_quantize")
        self.eef_axes = as_flag(eef_axes, "eef_axes")
        if not isinstance(title, str):
            raise TypeError(f"title must be a string, got {type(title).__name__}")
        self.title = title
        self.autoplay, self.loop = as_flag(autoplay, "autoplay"), as_flag(loop, "loop")
        self.camera = as_camera(camera)
        self.highlight = as_flag(highlight, "highlight")
        d_safe = as_distance(d_safe, "d_safe")
        self.d_safe = d_safe
        self.near_band = as_distance(near_band, "near_band")
        for what, value in (("d_safe", d_safe), ("near_band", self.near_band)):
            if value is not None and value > MEASURE_DIST:   # e.g. 20 for 20 mm
                raise ValueError(f"{what} must be at most {MEASURE_DIST:g} m (the page measures "
                                 f"pairs within {MEASURE_DIST:g} m; distances are in metres), "
                                 f"got {value:g}")
        if near_band is not None and d_safe is not None and self.near_band < d_safe:
            raise ValueError(f"near_band must be >= d_safe ({d_safe:g} m), got {near_band!r}")
        if isinstance(height, bool) or not isinstance(height, (int, np.integer)) or height < 100:
            raise ValueError(f"height must be a whole number of pixels >= 100, got {height!r}")
        self.height = int(height)
        self.show_rcm = as_flag(show_rcm, "show_rcm")
        self._overlays = Overlays()
        self._items: list[tuple[str, Any, dict[str, Any]]] = []
        self._tracks: dict[int, Track] = {}
        self._chests: set[int] = set()            # ids of the carts' chests (their own family)
        self._arm_excluded: dict[int, tuple] = {}  # arm id -> its cart's arm_pairs_excluded
        self._arm_pairs: list[tuple[int, int]] = []  # (arm id, arm id) pairs to measure
        if isinstance(objects, (str, bytes)):
            raise TypeError(f"objects must be a list of things to draw, e.g. [davinci, *walls], "
                            f"got {type(objects).__name__}")
        if (is_cart(objects) or is_uaibot_object(objects)
                or isinstance(objects, (Manipulator, RigidBody, Primitive, MovingObstacle, Frame))):
            objects = [objects]                   # Simulation(davinci): one thing to draw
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
            if obj.arm is not None and id(obj.arm) not in self._tracks:
                raise ValueError(f"the frame rides on arm {obj.arm.name!r}, which is not part of "
                                 "this Simulation; add it (or the DaVinci that holds it) first")
            self._items.append(("frame", obj, style))
        elif isinstance(obj, (list, tuple)):
            raise TypeError("Simulation objects must be things to draw, got a list inside the "
                            "list: unpack it, e.g. Simulation([davinci, *walls])")
        else:
            raise TypeError("Simulation objects must be a cart (an object with .arms, a "
                            "sequence of Manipulator, and .chest, a RigidBody, e.g. DaVinci), "
                            "Manipulator, RigidBody, a primitive (Box, Cylinder, Ball, ...), "
                            f"MovingObstacle or Frame, got {type(obj).__name__}")
        return self

    def add_path(self, points: Any, color: str | None = None, *, width: float = 0.004,
                 name: str = "") -> "Simulation":
        """Draw a static polyline through ``points`` (k, 3), world m, k >= 2, e.g. a planned
        or measured tool-tip path; returns self.

        Args:
            points: (k, 3) the polyline's vertices, in order.
            color: ``"#rrggbb"``, ``"#rgb"`` or a CSS name; None: the escapes' cyan.
            width: the tube's diameter, m (> 0), or 0 for a one-pixel line.
            name: the legend's label.
        """
        self._overlays.add_path(points, color, width, name)
        return self

    def add_points(self, points: Any, color: str | None = None, size: float = 0.02, *,
                   name: str = "") -> "Simulation":
        """Draw static markers, balls of diameter ``size`` m (> 0) at ``points`` (k, 3) (or
        one (3,)), world m, e.g. the ports of a laparoscopy or remote centres; ``color`` as
        :meth:`add_path`'s, ``name`` the legend's label; returns self. Markers are drawn on
        top of the bodies (a port inside the patient's body stays in sight)."""
        self._overlays.add_points(points, color, size, name)
        return self

    def _add_arm(self, arm: Manipulator, style: dict[str, Any]) -> None:
        if id(arm) in self._tracks:
            return
        label = arm.name if arm.name not in {t.label for t in self._tracks.values()} \
            else f"{arm.name}#{len(self._tracks)}"
        self._tracks[id(arm)] = Track(arm, label)
        self._items.append(("arm", arm, style))

    def _track(self, arm: Any) -> Track:
        track = self._tracks.get(id(arm))
        if track is None and is_cart(arm):
            raise TypeError(f"arm must be one arm (a Manipulator, e.g. davinci.arms[1]), got the "
                            f"cart {type(arm).__name__}")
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
        track.check_after_last(t, "t")
        q = track.arm.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({track.arm.n},), got {q.shape}")
        track.last = t
        track.t.append(np.array([t]))
        track.q.append(q[None, :].copy())
        track.witness.append([as_witness(witness, "witness")])
        track.err.append(np.full((1, 2), np.nan))

    def record(self, res: Any, *, arm: Manipulator | None = None, witness: Sequence[Any] | None = None,
               t_offset: float = 0.0, escapes: bool = True) -> None:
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
            escapes: draw the run's escapes from local minima (``res.escapes``, see
                :mod:`.results`): each found path as the tool tip along it (the joint path
                followed waypoint to waypoint, the tip from ``arm.fkm``, at most 4 mm between
                two points: :func:`~.overlays.tool_path`) with its waypoints, and over the
                time slider each escape's span (from its start to its hand-back), whether it
                reached the goal, in the legend and the readout.
        """
        escapes = as_flag(escapes, "escapes")
        if arm is None and hasattr(res, "runs"):      # several arms (MultiRunResult)
            runs = list(res.runs)
            for run in runs:
                self._track(getattr(run, "arm", None))   # every arm known before recording
            for run in runs:
                self.record(run, t_offset=t_offset, escapes=escapes)
            for i, j in getattr(res, "min_dist_arms", {}) or {}:
                pair = (id(runs[int(i)].arm), id(runs[int(j)].arm))
                if pair not in self._arm_pairs:
                    self._arm_pairs.append(pair)
            return
        if not (hasattr(res, "t") and hasattr(res, "q")):
            raise TypeError(f"res must be a run's result (RunResult from ctrl.run, or "
                            f"MultiRunResult), with .t and .q, got {type(res).__name__}; one "
                            f"configuration is drawn with add_frame(t, arm, q)")
        arm = getattr(res, "arm", None) if arm is None else arm
        if arm is None:
            raise ValueError("record needs res.arm (a Manipulator) or arm=...")
        track = self._track(arm)
        offset = as_finite_array(t_offset, "t_offset")
        if offset.shape != ():
            raise ValueError(f"t_offset must be a single time, s, got shape {offset.shape}")
        t = np.asarray(getattr(res, "t", None), dtype=np.float64) + float(offset)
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
            track.check_after_last(float(t[0]), "res.t[0] + t_offset")
        if witness is None:
            witness = getattr(res, "witness", None)
        if witness is not None:
            if len(witness) != t.shape[0]:
                raise ValueError(f"witness must have one entry per step ({t.shape[0]}), got {len(witness)}")
            wl: list[Any] | None = [as_witness(w, f"witness[{i}]") for i, w in enumerate(witness)]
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
        if escapes:
            self._overlays.add_escapes(track.label, track.arm, res, t, t_offset)
        d = getattr(res, "d_safe", None)
        if isinstance(d, (int, float, np.integer, np.floating)) and np.isfinite(d) and d >= 0:
            track.d_safe = float(d)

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

    def _near_band(self, d_safe: float) -> float:
        """The near band: the option, else 2 d_safe; never below d_safe."""
        if self.near_band is None:
            return 2.0 * d_safe
        if self.near_band < d_safe:
            raise ValueError(f"near_band ({self.near_band:g} m) must be >= d_safe ({d_safe:g} m, "
                             "the recorded result's)")
        return self.near_band

    def scene_data(self) -> dict[str, Any]:
        """The page's JSON (arrays already base64); see :func:`~._encoding.load_scene_data`."""
        times = self.times
        configs = self.configurations()
        moving_tracks = [tr for tr in self._tracks.values() if tr.t]
        palette = {id(tr.arm): ARM_COLORS[i % len(ARM_COLORS)] for i, tr in enumerate(moving_tracks)}
        layout = SceneBodies(times, None if self.meshes is None else self._mesh_entry)
        for kind, obj, style in self._items:
            if kind == "arm":
                tr = self._tracks[id(obj)]
                Q = configs[tr.label] if tr.t else obj.q0[None, :]
                layout.add_arm(tr, Q, palette.get(id(obj), IDLE_COLORS), style, self.eef_axes)
                if self.show_rcm:
                    layout.add_instrument(tr, Q)
            elif kind == "rigid":
                layout.add_rigid(obj, style, id(obj) in self._chests)
            elif kind == "obstacle":
                layout.add_obstacle(obj, style)
            elif kind == "moving":
                layout.add_moving(obj, style)
            else:  # frame (riding on an arm: at that arm's drawn configurations)
                tr = self._tracks.get(id(obj.arm)) if obj.arm is not None else None
                Q = None if tr is None else (configs[tr.label] if tr.t else obj.arm.q0[None, :])
                layout.add_frame(obj, style, None if Q is None else obj.poses(Q))
        layout.focus += self._overlays.focus()     # the first view frames them too
        meshes = layout.meshes
        missing = [m["missing"] for m in meshes if "missing" in m]
        if missing:
            warnings.warn(f"{len(missing)} of {len(meshes)} mesh files not found in {self.meshes} "
                          f"(e.g. {', '.join(missing[:3])}); their links keep the primitives and "
                          "the page says so", stacklevel=3)
        d_safe = self._d_safe()
        analysis = measure_highlights(moving_tracks, configs, times, d_safe, layout,
                                      self._arm_pairs, self._arm_excluded,
                                      self._near_band(d_safe)) if self.highlight else None
        return self._page_data(layout, analysis)

    def _page_data(self, layout: SceneBodies, analysis: dict[str, Any] | None) -> dict[str, Any]:
        """The page's JSON from the laid-out bodies and the measured highlights."""
        bodies, nf = layout.bodies, layout.n_frames
        static = np.stack(bodies.static) if bodies.static else np.zeros((0, 3, 4))
        moving = np.stack(bodies.moving, axis=1) if bodies.moving else np.zeros((nf, 0, 3, 4))
        view = layout.view(None if analysis is None else analysis["near"])
        camera: Any = None
        if isinstance(self.camera, tuple):
            camera = {"eye": self.camera[0].tolist(), "target": self.camera[1].tolist()}
        elif isinstance(self.camera, str):
            camera = {"view": self.camera}
        data: dict[str, Any] = {
            "version": 2,
            "title": self.title,
            "nFrames": int(nf),
            "t": b64(layout.times, "f8"),
            "bodies": bodies.meta,
            "nMoving": int(moving.shape[1]),
            "static": b64(static, "f4"),
            "moving": b64(moving, "f4"),
            "meshes": layout.meshes,
            "witness": None,
            "arms": layout.arms_meta,
            "frames": layout.frames_meta,
            "paths": [b64(pth, "f4") for pth in layout.paths],
            "analysis": None,
            "colors": {"amber": AMBER, "red": RED},
            "options": {
                "autoplay": self.autoplay, "loop": self.loop, "overlay": self.overlay,
                "meshMode": "none" if self.meshes is None else ("url" if self.meshes == "url" else "embedded"),
                "camera": camera, "view": view,
            },
            "license": THREEJS_LICENSE,
        }
        data["overlays"] = self._overlays.page_data(layout.times)
        if analysis is not None:
            data["analysis"] = {k: v for k, v in analysis.items() if k != "near"}
        witness = layout.witness
        if any(witness):
            per = [np.concatenate(w) if w else np.zeros((0, 2, 3)) for w in witness]
            off = np.concatenate([[0], np.cumsum([len(p) for p in per])])
            data["witness"] = {"seg": b64(np.concatenate(per), "f4"), "off": b64(off, "u4"),
                               "max": int(max(len(p) for p in per))}
        return data

    def _mesh_entry(self, ref: MeshRef) -> dict[str, Any]:
        return mesh_entry(ref, self.meshes, self.mesh_decimate, self.mesh_quantize)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ output
    def to_html(self) -> str:
        """The whole page as a string (three.js, viewer and data inlined)."""
        data = json.dumps(self.scene_data(), separators=(",", ":")).replace("</", "<\\/")
        page = asset("viewer.html")
        parts = {
            "/*@UD_TITLE@*/": _html.escape(self.title),
            "/*@UD_THREE@*/": threejs_source(),
            "/*@UD_VIEWER@*/": fill(asset("viewer.js"), {"/*@UD_SHAPES@*/": shapes_js()}),
            "/*@UD_DATA@*/": data,
        }
        return fill(page, parts)

    def save(self, path: str | Path) -> Path:
        """Write the page to ``path`` (one self-contained file, opens with no network).

        Missing parent folders are created. Returns the path. ``path`` must end in ``.html``
        or ``.htm`` (``ValueError`` naming the suffix otherwise: this writes no picture).
        """
        if not isinstance(path, (str, Path)):
            raise TypeError(f"path must be a file name (str or Path), got {type(path).__name__}")
        path = Path(path).expanduser()      # "~/reach.html" as a shell would read it
        if path.suffix.lower() not in (".html", ".htm"):
            raise ValueError(f"Simulation.save writes one HTML page: path must end in .html (or "
                             f".htm), got the suffix {path.suffix or '(none)'!r} in {str(path)!r}")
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
