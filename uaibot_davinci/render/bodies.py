"""The drawn bodies of one page: what each object of a :class:`~.scene.Simulation` puts on
it (primitives, meshes, axes, tool paths), where to find them again for the highlights, and
the first view's framing.

:class:`SceneBodies` is filled once per page, object by object, in the order they were added
(the page data lists bodies in that order); its ``prim_body``, ``chest_body``,
``obstacle_body``, ``obstacles`` and ``chests`` tell :mod:`.highlights` which body each
measured pair lights up.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..robots.manipulator import Manipulator, MeshRef, RigidBody
from ._meshes import cluster_vertices, encode_mesh, load_mesh, mesh_file_name
from .overlays import rcm_poses, shaft_poses
from .shapes import shape_entry
from .style import (CHEST_COLOR, MESH_COLOR, OBSTACLE_COLOR, OBSTACLE_OPACITY, RCM_COLOR,
                    SHAFT_COLOR, blend)
from .tracks import Track

__all__ = ["Bodies", "SceneBodies", "mesh_entry", "CONST_TOL"]

CONST_TOL = 1e-9  #: a body whose pose moves less than this (m, and rotation entries) is static


class Bodies:
    """Collects drawn bodies: metadata for the page and a pose per frame (static or moving)."""

    def __init__(self, n_frames: int) -> None:
        self.n_frames = n_frames
        self.meta: list[dict[str, Any]] = []
        self.static: list[np.ndarray] = []
        self.moving: list[np.ndarray] = []

    def add(self, pose: np.ndarray, **meta: Any) -> None:
        """``pose`` (4, 4) or (F, 4, 4); a (F, 4, 4) pose that does not change is stored once."""
        if pose.ndim == 3 and pose.shape[0] > 1 and \
                np.max(np.abs(pose[:, :3, :] - pose[0, :3, :])) > CONST_TOL:
            meta["p"] = [1, len(self.moving)]
            self.moving.append(pose[:, :3, :])
        else:
            meta["p"] = [0, len(self.static)]
            self.static.append((pose[0] if pose.ndim == 3 else pose)[:3, :])
        self.meta.append(meta)


def mesh_entry(ref: MeshRef, meshes: str | Path, decimate: float | None,
               quantize: bool) -> dict[str, Any]:
    """The page's entry for one mesh: its URL (``meshes == "url"``), or its vertices and faces
    read from the folder ``meshes`` (simplified on the cell size ``decimate``, m, and
    quantized to uint16 on request), or ``{"missing": file name}``."""
    if meshes == "url":
        return {"url": ref.url}
    name = mesh_file_name(ref.url)
    path = Path(meshes) / name
    if not path.is_file():     # said once per page, in scene_data
        return {"missing": name}
    v, f = load_mesh(path)
    if decimate is not None:
        v, f = cluster_vertices(v, f, decimate)
    entry = encode_mesh(v, f, quantize)
    entry["name"] = name
    return entry


def _opacity(style: dict[str, Any], default: float) -> float:
    return default if style["opacity"] is None else float(style["opacity"])


class SceneBodies:
    """The bodies of one page as they are laid out, and the indices the highlights use.

    Args:
        times: (F,) the frame times, s.
        mesh_entry: ref -> the page's entry for a mesh (see :func:`mesh_entry`), or None when
            the page draws no meshes.
    """

    def __init__(self, times: np.ndarray, mesh_entry: Callable[[MeshRef], dict] | None) -> None:
        self.times = times
        self.n_frames = nf = int(times.shape[0])
        self.bodies = Bodies(nf)
        self.mesh_entry = mesh_entry
        self.meshes: list[dict[str, Any]] = []
        self.mesh_index: dict[str, int] = {}
        self.witness: list[list[np.ndarray]] = [[] for _ in range(nf)]
        self.prim_body: dict[tuple[int, int, int], int] = {}   # (arm id, link, j) -> body
        self.chest_body: dict[tuple[int, int], int] = {}       # (chest id, j) -> body
        self.obstacle_body: list[int] = []                      # the "external" family's order
        self.obstacles: list[Any] = []
        self.chests: list[RigidBody] = []
        self.focus: list[np.ndarray] = []                       # (k, 3) points to frame
        self.arms_meta: list[dict[str, Any]] = []
        self.frames_meta: list[dict[str, Any]] = []
        self.paths: list[np.ndarray] = []
        self.n_rigid = self.n_obstacles = self.n_frame_items = 0

    def mesh_id(self, ref: MeshRef) -> int:
        """Index of ``ref``'s entry among the page's meshes (each file stored once)."""
        key = ref.url
        if key not in self.mesh_index:
            self.mesh_index[key] = len(self.meshes)
            self.meshes.append(self.mesh_entry(ref))  # type: ignore[misc]
        return self.mesh_index[key]

    def add_arm(self, tr: Track, Q: np.ndarray, colors: tuple[str, str], style: dict[str, Any],
                eef_axes: bool) -> None:
        """One arm at the configurations ``Q`` (F, n) (recorded) or (1, n) (standing at q0):
        its primitives (and meshes) from our kinematics, its tool's axes, tip and path."""
        arm: Manipulator = tr.arm
        bodies, nf = self.bodies, self.n_frames
        moving = bool(tr.t)
        F = arm.frames(Q)  # (F, n+1, 4, 4) from our kinematics
        H = arm.primitive_htm_from_frames(F)  # (F, m, 4, 4)
        for j in range(arm.n_primitives):
            link = int(arm.primitive_link[j])
            local = arm.links[link].primitives[int(arm.primitive_index_in_link[j])]
            self.prim_body[(id(arm), link, int(arm.primitive_index_in_link[j]))] = len(bodies.meta)
            bodies.add(H[:, j], **shape_entry(local),
                       c=style["color"] or colors[link % 2],
                       o=1.0 if style["opacity"] is None else style["opacity"],
                       r="prim", own=tr.label, l=link, j=int(arm.primitive_index_in_link[j]),
                       g=f"{tr.label}/{link}")
            if moving:
                c = H[:, j, :3, 3]
                if np.ptp(c, axis=0).max() > 0.005:   # a part that moves: the workspace
                    self.focus.append(c[:: max(1, nf // 60)])
        if self.mesh_entry is not None:
            tint = blend(colors[1], "#ffffff", 0.45) if moving else MESH_COLOR
            for link, geo in enumerate(arm.links):
                for j, ref in enumerate(geo.meshes):
                    bodies.add(F[:, link + 1] @ ref.htm, k="mesh", m=self.mesh_id(ref),
                               s=[ref.scale] * 3, c=tint, o=1.0, r="mesh",
                               own=tr.label, l=link, j=j, g=f"{tr.label}/{link}")
        self.arms_meta.append({"label": tr.label, "color": colors[0], "controlled": moving})
        if moving:
            self._add_tool(tr, F[:, arm.n] @ arm.htm_n_eef, colors, eef_axes)

    def _add_tool(self, tr: Track, eef: np.ndarray, colors: tuple[str, str],
                  eef_axes: bool) -> None:
        """A recorded arm's tool: axes, tip ball and path ``eef`` (F, 4, 4); its witness
        segments, frame by frame."""
        nf = self.n_frames
        if eef_axes:
            self.bodies.add(eef, k="axes", s=[0.06] * 3, r="eef",
                            own=tr.label, n=f"{tr.label} end effector", o=1.0, c="")
            self.bodies.add(eef, k="ball", s=[0.014] * 3, r="tip", own=tr.label,
                            c=colors[0], o=1.0)
            self.paths.append(eef[:, :3, 3])
        self.focus.append(eef[:: max(1, nf // 60), :3, 3])
        et, _, ew = tr.events()
        frame_of = np.searchsorted(self.times, et)
        for k, w in zip(frame_of, ew):
            if w is not None and len(w):
                self.witness[int(k)].append(w)

    def add_instrument(self, tr: Track, Q: np.ndarray) -> None:
        """An arm's remote centre (a small ball at ``arm.rcm(q)``) and instrument shaft (a
        thin cylinder along ``arm.shaft_line(q)``, ending at the tip) at the configurations
        ``Q`` (F, n) or (1, n); nothing for an arm without an instrument."""
        arm: Manipulator = tr.arm
        if getattr(arm, "instrument", None) is None:
            return
        shaft, length = shaft_poses(arm, Q)
        self.bodies.add(shaft, k="cylinder", s=[0.005, 0.005, length], c=SHAFT_COLOR, o=0.9,
                        r="shaft", own=tr.label, n=f"{tr.label} instrument shaft")
        self.bodies.add(rcm_poses(arm, Q), k="ball", s=[0.0125] * 3, c=RCM_COLOR, o=0.95,
                        r="rcm", own=tr.label,
                        n=f"{tr.label} remote centre" + ("" if arm.has_rcm else " (nominal)"))

    def add_rigid(self, body: RigidBody, style: dict[str, Any], is_chest: bool) -> None:
        """A rigid body's primitives (and meshes): a cart's chest, or else obstacles."""
        bodies = self.bodies
        label = style["name"] or body.name or f"rigid{self.n_rigid}"
        self.n_rigid += 1
        if is_chest:
            self.chests.append(body)
        for j, p in enumerate(body.primitives):
            if is_chest:
                self.chest_body[(id(body), j)] = len(bodies.meta)
            else:                       # another rigid body: one more obstacle
                self.obstacle_body.append(len(bodies.meta))
                self.obstacles.append(p)
            bodies.add(p.htm, **shape_entry(p),
                       c=style["color"] or CHEST_COLOR,
                       o=1.0 if style["opacity"] is None else style["opacity"],
                       r="prim", own=label, l=-1, j=j, g=label)
        if self.mesh_entry is not None:
            for j, (ref, pose) in enumerate(zip(body.meshes, body.mesh_poses())):
                bodies.add(pose, k="mesh", m=self.mesh_id(ref), s=[ref.scale] * 3, c=MESH_COLOR,
                           o=1.0, r="mesh", own=label, l=-1, j=j, g=label)

    def add_obstacle(self, obj: Any, style: dict[str, Any]) -> None:
        """A still primitive obstacle (measured by the highlights' "external" family)."""
        label = style["name"] or getattr(obj, "name", "") or f"obstacle{self.n_obstacles}"
        self.n_obstacles += 1
        self.obstacle_body.append(len(self.bodies.meta))
        self.obstacles.append(obj)
        self.bodies.add(obj.htm, **shape_entry(obj),
                        c=style["color"] or OBSTACLE_COLOR, o=_opacity(style, OBSTACLE_OPACITY),
                        r="obst", own=label, g=f"obstacle:{label}")

    def add_moving(self, obj: Any, style: dict[str, Any]) -> None:
        """A moving obstacle, drawn where it is at every frame (the frames' times: k dt of the
        run); the near-miss readout measures the still obstacles only."""
        label = style["name"] or obj.name or f"obstacle{self.n_obstacles}"
        self.n_obstacles += 1
        times, nf = self.times, self.n_frames
        dt = float(np.median(np.diff(times))) if nf > 1 else 1.0
        prim = obj.primitive
        self.bodies.add(np.stack([obj.htm_at(float(t), dt) for t in times]),
                        **shape_entry(prim),
                        c=style["color"] or OBSTACLE_COLOR, o=_opacity(style, OBSTACLE_OPACITY),
                        r="obst", own=label, g=f"obstacle:{label}")

    def add_frame(self, obj: Any, style: dict[str, Any], pose: np.ndarray | None = None) -> None:
        """A pose drawn as axes (a :class:`~.scene.Frame`), e.g. the target; ``pose``
        (F, 4, 4) or (1, 4, 4): where it is in every frame (a frame riding on an arm), None:
        ``obj.htm``. A frame that rides on an arm is not framed by the first view (the arm is)."""
        label = style["name"] or obj.name or f"frame{self.n_frame_items}"
        self.n_frame_items += 1
        self.bodies.add(obj.htm if pose is None else pose, k="axes", s=[obj.size] * 3,
                        r="frame", own=label, n=label, o=1.0, c=style["color"] or obj.color or "")
        self.frames_meta.append({"label": label})
        if pose is None:
            self.focus.append(obj.htm[None, :3, 3] + obj.size * np.array([[0, 0, 0], [1, 1, 1],
                                                                          [-1, -1, -1]]))

    def view(self, near: np.ndarray | None) -> dict[str, Any] | None:
        """The first view's framing: centre and radius around the moving parts, the frames and
        the ``near`` points (k, 3) of close pairs, seen from the side away from the cart
        (azimuth, rad), and with a chest ``top``: the framing of the top view, chests
        included; None when nothing asks to be framed."""
        if not self.focus:
            return None
        pts = np.concatenate(self.focus)
        if near is not None and near.size:
            pts = np.concatenate([pts, near])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        center = (lo + hi) / 2
        chests = self.chests
        cart = np.mean([p.htm[:3, 3] for c in chests for p in c.primitives], axis=0) \
            if chests else None
        away = None if cart is None else center[:2] - cart[:2]
        azimuth = float(np.arctan2(away[1], away[0])) if away is not None and \
            np.linalg.norm(away) > 0.05 else -0.9
        out = {"center": [float(x) for x in center],
               "radius": float(max(0.5 * np.linalg.norm(hi - lo), 0.15)),
               "azimuth": azimuth}
        if chests:   # the top view: the work and the cart's chest (its tower) seen whole
            pts = np.concatenate([pts, *(_corners(p) for c in chests for p in c.primitives)])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            out["top"] = {"center": [float(x) for x in (lo + hi) / 2],
                          "radius": float(max(0.5 * np.linalg.norm((hi - lo)[:2]), 0.15))}
        return out


def _corners(p: Any) -> np.ndarray:
    """(8, 3) corners of primitive ``p``'s world bounding box (its centre when it has no
    ``aabb``)."""
    box = getattr(p, "aabb", None)
    if callable(box):
        box = box()
    if box is None:
        return p.htm[None, :3, 3]
    lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in box)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])
