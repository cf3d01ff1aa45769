"""Animations as one self-contained HTML page: the da Vinci, obstacles and frames over time.

Python computes the world pose of every drawn body for every frame from our kinematics
(:meth:`~uaibot_davinci.robots.manipulator.Manipulator.frames`, then
``primitive_htm_from_frames`` for the collision primitives and ``F[link + 1] @ mesh.htm`` for
the meshes); the page only places bodies (3x4 float32 pose per body per frame, base64) and
never rebuilds the DH chain. Bodies that do not move over the whole animation are stored
once. three.js comes from the installed ``trimesh`` package (see :mod:`._threejs`); the
viewer's own JavaScript lives in ``uaibot_davinci/assets/``.

Typical use::

    sim = Simulation([davinci, *walls, Frame(target_htm)])
    sim.record(res)          # res.arm, res.t (T,), res.q (T, n)
    sim.save("reach.html")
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

from ..collision.primitives import BALL, BOX, CYLINDER, Ball, Box, Cylinder
from ..interop import from_uaibot, is_uaibot_object
from ..robots.davinci import DaVinci
from ..robots.manipulator import Manipulator, MeshRef, RigidBody
from ..validation import as_htm
from ._encoding import b64
from ._meshes import cluster_vertices, encode_mesh, load_mesh, mesh_file_name
from ._threejs import THREEJS_LICENSE, threejs_source

__all__ = ["Frame", "Simulation"]

_KIND = {BOX: "box", CYLINDER: "cylinder", BALL: "ball"}
_LINK_COLORS = ("#5f84b3", "#8fb0d6")
_CHEST_COLOR = "#7b818c"
_OBSTACLE_COLOR = "#e07a5f"
_MESH_COLOR = "#d9dde3"
_CONST_TOL = 1e-9  # a body whose pose moves less than this (m, and rotation entries) is static


class Frame:
    """A pose drawn as axes (x red, y green, z blue) of length ``size`` m, e.g. a target.

    Args:
        htm: (4, 4) world pose.
        size: axis length, m (> 0).
        name: a label shown when hovering is not available; kept in the page data.
    """

    def __init__(self, htm: Any, size: float = 0.1, name: str = "") -> None:
        self.htm = as_htm(htm, "htm")
        size = float(size)
        if not np.isfinite(size) or size <= 0:
            raise ValueError(f"size must be a positive length in metres, got {size!r}")
        self.size = size
        self.name = str(name)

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
        self.last = -np.inf  # time of the latest keyframe, s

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


def _shape_size(kind: int, half: np.ndarray) -> list[float]:
    """Scale of the page's unit shape: unit cube, cylinder of radius 1 and length 1, unit ball."""
    if kind == BOX:
        s = 2.0 * half
    elif kind == CYLINDER:
        s = np.array([half[0], half[1], 2.0 * half[2]])
    else:
        s = np.full(3, half[0])
    return [float(x) for x in s]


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


@lru_cache(maxsize=None)
def _asset(name: str) -> str:
    return resources.files("uaibot_davinci").joinpath("assets").joinpath(name).read_text(encoding="utf-8")


class Simulation:
    """An animation of robots, obstacles and frames, saved as one self-contained HTML file.

    Args:
        objects: what to draw: :class:`~uaibot_davinci.robots.davinci.DaVinci` (its four arms
            and the chest), :class:`Manipulator`, :class:`RigidBody`, ``Box`` / ``Cylinder`` /
            ``Ball`` obstacles and :class:`Frame` poses.
        meshes: ``None`` (draw the collision primitives), ``"url"`` (the page fetches each
            mesh's public URL and keeps the primitives where that fails) or a folder holding
            the OBJ files under their URL basenames (embedded: the page needs no network).
        overlay: with meshes, also draw the primitives as translucent overlays.
        mesh_decimate: with embedded meshes, simplify by vertex clustering on this cell size (m).
        mesh_quantize: with embedded meshes, store vertices as uint16 on each mesh's bounding box.
        eef_axes: draw the end-effector axes of every arm that has keyframes.
        title: the page title.
        autoplay, loop: playback when the page opens (a ``#frame=N`` URL hash pauses at N).
        camera: optional ``(eye (3,), target (3,))`` in world coordinates, m.
        height: height of the Jupyter view, px.
    """

    def __init__(self, objects: Iterable[Any] = (), *, meshes: str | Path | None = None,
                 overlay: bool = False, mesh_decimate: float | None = None,
                 mesh_quantize: bool = False, eef_axes: bool = True,
                 title: str = "uaibot_davinci", autoplay: bool = True, loop: bool = False,
                 camera: tuple[Any, Any] | None = None, height: int = 560) -> None:
        if meshes is not None and str(meshes) != "url":
            folder = Path(meshes)
            if not folder.is_dir():
                raise ValueError(f"meshes must be None, 'url' or an existing folder of OBJ files, "
                                 f"got {str(meshes)!r}")
            meshes = folder
        self.meshes = meshes
        self.overlay = bool(overlay)
        self.mesh_decimate = None if mesh_decimate is None else float(mesh_decimate)
        if self.mesh_decimate is not None and not self.mesh_decimate > 0:
            raise ValueError(f"mesh_decimate must be a positive cell size in metres, got {mesh_decimate!r}")
        self.mesh_quantize = bool(mesh_quantize)
        self.eef_axes = bool(eef_axes)
        self.title = str(title)
        self.autoplay, self.loop = bool(autoplay), bool(loop)
        if camera is not None:
            eye, target = (np.asarray(c, dtype=np.float64).reshape(3) for c in camera)
            camera = (eye, target)
        self.camera = camera
        self.height = int(height)
        self._items: list[tuple[str, Any, dict[str, Any]]] = []
        self._tracks: dict[int, _Track] = {}
        for obj in objects:
            self.add(obj)

    # ----------------------------------------------------------------- scene
    def add(self, obj: Any, *, color: str | None = None, opacity: float | None = None,
            name: str | None = None) -> "Simulation":
        """Add a DaVinci, Manipulator, RigidBody, Box / Cylinder / Ball or Frame; returns self.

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
        if isinstance(obj, (Box, Cylinder, Ball)):
            color = getattr(obj, "color", None) if color is None else color
            opacity = getattr(obj, "opacity", None) if opacity is None else opacity
        style = {"color": color, "opacity": opacity, "name": name}
        if isinstance(obj, DaVinci):
            for arm in obj.arms:
                self._add_arm(arm, style)
            self._items.append(("rigid", obj.chest, style))
        elif isinstance(obj, Manipulator):
            self._add_arm(obj, style)
        elif isinstance(obj, RigidBody):
            self._items.append(("rigid", obj, style))
        elif isinstance(obj, (Box, Cylinder, Ball)):
            self._items.append(("obstacle", obj, style))
        elif isinstance(obj, Frame):
            self._items.append(("frame", obj, style))
        else:
            raise TypeError("Simulation objects must be DaVinci, Manipulator, RigidBody, Box, "
                            f"Cylinder, Ball or Frame, got {type(obj).__name__}")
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

    def record(self, res: Any, *, arm: Manipulator | None = None, witness: Sequence[Any] | None = None,
               t_offset: float = 0.0) -> None:
        """All frames of a trajectory at once: ``res.arm``, ``res.t`` (T,), ``res.q`` (T, n).

        Args:
            res: a control result (any object with those fields).
            arm: overrides ``res.arm``.
            witness: optional T pairs (pa (k, 3), pb (k, 3)) or None, one per step; defaults to
                ``res.witness`` when present.
            t_offset: added to every time, s.
        """
        if arm is None and hasattr(res, "runs"):      # several arms (MultiRunResult)
            for run in res.runs:
                self.record(run, t_offset=t_offset)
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
    def scene_data(self) -> dict[str, Any]:
        """The page's JSON (arrays already base64); see :func:`~._encoding.load_scene_data`."""
        times = self.times
        nf = times.shape[0]
        bodies = _Bodies(nf)
        meshes: list[dict[str, Any]] = []
        mesh_index: dict[str, int] = {}
        configs = self.configurations()

        def mesh_id(ref: MeshRef) -> int:
            key = ref.url
            if key not in mesh_index:
                mesh_index[key] = len(meshes)
                meshes.append(self._mesh_entry(ref))
            return mesh_index[key]

        witness: list[list[np.ndarray]] = [[] for _ in range(nf)]
        n_rigid = n_obst = n_frame = 0
        for kind, obj, style in self._items:
            if kind == "arm":
                tr = self._tracks[id(obj)]
                arm: Manipulator = obj
                moving = bool(tr.t)
                Q = configs[tr.label] if moving else arm.q0[None, :]
                F = arm.frames(Q)  # (F, n+1, 4, 4) from our kinematics
                H = arm.primitive_htm_from_frames(F)  # (F, m, 4, 4)
                packed = arm.primitive_arrays_from_frames(F[0])  # kinds and half sizes per row
                kinds, halves = packed.kind, packed.half
                for j in range(arm.n_primitives):
                    link = int(arm.primitive_link[j])
                    bodies.add(H[:, j], k=_KIND[int(kinds[j])], s=_shape_size(int(kinds[j]), halves[j]),
                               c=style["color"] or _LINK_COLORS[link % 2], o=style["opacity"] or 1.0,
                               r="prim", own=tr.label, l=link, j=int(arm.primitive_index_in_link[j]),
                               g=f"{tr.label}/{link}")
                if self.meshes is not None:
                    for link, geo in enumerate(arm.links):
                        for j, ref in enumerate(geo.meshes):
                            bodies.add(F[:, link + 1] @ ref.htm, k="mesh", m=mesh_id(ref),
                                       s=[ref.scale] * 3, c=_MESH_COLOR, o=1.0, r="mesh",
                                       own=tr.label, l=link, j=j, g=f"{tr.label}/{link}")
                if moving:
                    if self.eef_axes:
                        bodies.add(F[:, arm.n] @ arm.htm_n_eef, k="axes", s=[0.08] * 3, r="eef",
                                   own=tr.label, n=f"{tr.label} end effector", o=1.0, c="")
                    et, _, ew = tr.events()
                    frame_of = np.searchsorted(times, et)
                    for k, w in zip(frame_of, ew):
                        if w is not None and len(w):
                            witness[int(k)].append(w)
            elif kind == "rigid":
                body: RigidBody = obj
                label = style["name"] or body.name or f"rigid{n_rigid}"
                n_rigid += 1
                for j, p in enumerate(body.primitives):
                    bodies.add(p.htm, k=_KIND[p.kind], s=_shape_size(p.kind, p.half),
                               c=style["color"] or _CHEST_COLOR, o=style["opacity"] or 1.0,
                               r="prim", own=label, l=-1, j=j, g=label)
                if self.meshes is not None:
                    for j, (ref, pose) in enumerate(zip(body.meshes, body.mesh_poses())):
                        bodies.add(pose, k="mesh", m=mesh_id(ref), s=[ref.scale] * 3, c=_MESH_COLOR,
                                   o=1.0, r="mesh", own=label, l=-1, j=j, g=label)
            elif kind == "obstacle":
                label = style["name"] or getattr(obj, "name", "") or f"obstacle{n_obst}"
                n_obst += 1
                bodies.add(obj.htm, k=_KIND[obj.kind], s=_shape_size(obj.kind, obj.half),
                           c=style["color"] or _OBSTACLE_COLOR,
                           o=0.6 if style["opacity"] is None else float(style["opacity"]),
                           r="obst", own=label, g=f"obstacle:{label}")
            else:  # frame
                label = style["name"] or obj.name or f"frame{n_frame}"
                n_frame += 1
                bodies.add(obj.htm, k="axes", s=[obj.size] * 3, r="frame", own=label, n=label,
                           o=1.0, c="")

        static = np.stack(bodies.static) if bodies.static else np.zeros((0, 3, 4))
        moving = np.stack(bodies.moving, axis=1) if bodies.moving else np.zeros((nf, 0, 3, 4))
        data: dict[str, Any] = {
            "version": 1,
            "title": self.title,
            "nFrames": int(nf),
            "t": b64(times, "f8"),
            "bodies": bodies.meta,
            "nMoving": int(moving.shape[1]),
            "static": b64(static, "f4"),
            "moving": b64(moving, "f4"),
            "meshes": meshes,
            "witness": None,
            "options": {
                "autoplay": self.autoplay, "loop": self.loop, "overlay": self.overlay,
                "meshMode": "none" if self.meshes is None else ("url" if self.meshes == "url" else "embedded"),
                "camera": None if self.camera is None else [self.camera[0].tolist(), self.camera[1].tolist()],
            },
            "license": THREEJS_LICENSE,
        }
        if any(witness):
            per = [np.concatenate(w) if w else np.zeros((0, 2, 3)) for w in witness]
            off = np.concatenate([[0], np.cumsum([len(p) for p in per])])
            data["witness"] = {"seg": b64(np.concatenate(per), "f4"), "off": b64(off, "u4"),
                               "max": int(max(len(p) for p in per))}
        return data

    def _mesh_entry(self, ref: MeshRef) -> dict[str, Any]:
        if self.meshes == "url":
            return {"url": ref.url}
        name = mesh_file_name(ref.url)
        path = Path(self.meshes) / name  # type: ignore[arg-type]
        if not path.is_file():
            warnings.warn(f"mesh {name} not found in {self.meshes}; its link keeps the primitives",
                          stacklevel=3)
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
            "/*@UD_VIEWER@*/": _asset("viewer.js"),
            "/*@UD_DATA@*/": data,
        }
        for key, value in parts.items():
            head, sep, tail = page.partition(key)
            if not sep:
                raise RuntimeError(f"viewer template lacks {key}")
            page = head + value + tail
        return page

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
