"""Visual meshes for the page: read OBJ / COLLADA / STL files from a local folder, optionally simplify.

A :class:`~uaibot_davinci.robots.manipulator.MeshRef` names its file by a public URL; a local
folder holds the same files under the URL's basename (``.../58.obj`` -> ``folder/58.obj``).
OBJ files are read with ``trimesh`` (duplicate vertices merged). COLLADA (``.dae``, the dVRK's
meshes) is read here with ``xml.etree`` (trimesh needs pycollada for it, which is not a
dependency), by the same rules as the viewer's ``parseCOLLADA`` reading the same file by URL:
the positions and triangles of every ``<triangles>`` / ``<polylist>`` of each geometry the
visual scene instances, the node transforms applied, then the unit and the up axis (turned
to z up). STL (``.stl``, the dVRK ECM's meshes) is read by :func:`read_stl`, binary or ASCII,
by the same rules as the viewer's ``stlArrays``. Meshes can be simplified by vertex clustering (all vertices in one grid cell become
their mean; collapsed faces are dropped).
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import xml.etree.ElementTree as ET

import numpy as np

from ._encoding import b64

__all__ = ["mesh_file_name", "load_mesh", "read_collada", "read_stl", "cluster_vertices",
           "encode_mesh"]

#: the up axes COLLADA allows, as the rotation that turns each to the library's z up
_UP = {"Z_UP": np.eye(4), "Y_UP": np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]),
       "X_UP": np.array([[0.0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])}

#: one triangle of a binary STL: facet normal, three vertices (float32, little-endian), and a
#: 16-bit attribute word
_STL_RECORD = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (9,)), ("attr", "<u2")])
_STL_LOOP = re.compile(rb"outer\s+loop(.*?)endloop", re.S)
_STL_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)")
_CONTROL = re.compile(rb"[\x00-\x08\x0e-\x1f]")     # bytes no ASCII STL holds


def mesh_file_name(url: str) -> str:
    """The basename of a mesh URL (``https://.../58.obj`` -> ``58.obj``)."""
    name = Path(urlparse(url).path).name
    if not name:
        raise ValueError(f"mesh url has no file name: {url!r}")
    return name


def _local(el: ET.Element) -> str:
    return el.tag.rsplit("}", 1)[-1]


def _kids(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c) == name]


def _nums(el: ET.Element | None) -> np.ndarray:
    return np.array((el.text or "").split() if el is not None else [], dtype=np.float64)


def _node_transform(node: ET.Element, T: np.ndarray) -> np.ndarray:
    """T composed with a node's transform elements, in document order (rotate: axis, degrees)."""
    for c in node:
        tag, v = _local(c), None
        if tag in ("translate", "scale", "matrix", "rotate"):
            v = _nums(c)
        if tag == "translate":
            M = np.eye(4)
            M[:3, 3] = v[:3]
        elif tag == "scale":
            M = np.diag([*v[:3], 1.0])
        elif tag == "matrix":
            M = v[:16].reshape(4, 4)
        elif tag == "rotate" and np.linalg.norm(v[:3]) > 0:
            k, a = v[:3] / np.linalg.norm(v[:3]), np.deg2rad(v[3])
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            M = np.eye(4)
            M[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)
        else:
            continue
        T = T @ M
    return T


def read_collada(data: bytes | str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (v, 3) float64 (metres, z up) and triangles (f, 3) int64 of a COLLADA document.

    Every ``<triangles>`` and ``<polylist>`` (polygons fanned into triangles) of each geometry
    that the scene's visual scene instances (through ``<node>`` / ``<instance_node>``), the
    node transforms applied, then the asset's unit and up axis; without a visual scene,
    every geometry untransformed. Each instance gets its own copy of the vertices. Raises
    ValueError when the document is not XML or holds no triangles."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise ValueError(f"COLLADA is not well-formed XML: {exc}") from None
    by_id = {el.get("id"): el for el in root.iter() if el.get("id")}

    def ref(url: str | None) -> ET.Element | None:
        return by_id.get(url[1:]) if url and url.startswith("#") else None

    asset = next(iter(_kids(root, "asset")), None)
    unit = next(iter(_kids(asset, "unit")), None) if asset is not None else None
    up = next(iter(_kids(asset, "up_axis")), None) if asset is not None else None
    s = float(unit.get("meter", 1.0)) if unit is not None else 1.0
    axis = up.text.strip() if up is not None and up.text else "Y_UP"
    if axis not in _UP:
        raise ValueError(f"COLLADA up_axis must be X_UP, Y_UP or Z_UP, got {axis!r}")
    top = _UP[axis] @ np.diag([s, s, s, 1.0])
    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    count = [0]

    def add(geom: ET.Element | None, T: np.ndarray) -> None:
        mesh = next(iter(_kids(geom, "mesh")), None) if geom is not None else None
        if mesh is None:
            return
        src = None
        for inp in _kids(_kids(mesh, "vertices")[0], "input"):
            if inp.get("semantic") == "POSITION":
                src = ref(inp.get("source"))
        acc = next((e for e in src.iter() if _local(e) == "accessor"), None) if src is not None else None
        stride = int(acc.get("stride", 3)) if acc is not None else 3
        raw = _nums(next(iter(_kids(src, "float_array")), None) if src is not None else None)
        P = raw[:len(raw) // stride * stride].reshape(-1, stride)[:, :3]
        verts.append(P @ T[:3, :3].T + T[:3, 3])
        for prim in _kids(mesh, "triangles") + _kids(mesh, "polylist"):
            offs = [(int(i.get("offset", 0)), i.get("semantic")) for i in _kids(prim, "input")]
            step = max(o for o, _ in offs) + 1
            off = next(o for o, sem in offs if sem == "VERTEX")
            p = _nums(next(iter(_kids(prim, "p")), None)).astype(np.int64)
            vid = p[off::step]
            nv = (_nums(_kids(prim, "vcount")[0]).astype(np.int64) if _local(prim) == "polylist"
                  else np.full(len(vid) // 3, 3))
            starts = np.concatenate([[0], np.cumsum(nv)[:-1]])
            tris = [[vid[a], vid[a + t], vid[a + t + 1]] for a, n in zip(starts, nv)
                    for t in range(1, n - 1)]
            if tris:
                faces.append(np.asarray(tris, dtype=np.int64) + count[0])
        count[0] += len(P)

    def walk(node: ET.Element, T: np.ndarray) -> None:
        T = _node_transform(node, T)
        for g in _kids(node, "instance_geometry"):
            add(ref(g.get("url")), T)
        for n in _kids(node, "instance_node"):
            if ref(n.get("url")) is not None:
                walk(ref(n.get("url")), T)
        for n in _kids(node, "node"):
            walk(n, T)

    scene = next(iter(_kids(root, "scene")), None)
    inst = next(iter(_kids(scene, "instance_visual_scene")), None) if scene is not None else None
    visual = ref(inst.get("url")) if inst is not None else None
    if visual is None:
        visual = next((el for el in root.iter() if _local(el) == "visual_scene"), None)
    if visual is not None:
        for n in _kids(visual, "node"):
            walk(n, top)
    else:
        for g in (el for el in root.iter() if _local(el) == "geometry"):
            add(g, top)
    if not faces:
        raise ValueError("no vertices or triangles in COLLADA")
    return np.vstack(verts), np.vstack(faces)


def _stl_corners(data: bytes) -> np.ndarray:
    """(t, 3, 3) float64: the three corners of each triangle of an STL file, in file order.

    Binary when the length is exactly 84 + 50 * (the uint32 at byte 80): the dVRK's binary
    files begin with ``solid`` too, so the header's text does not tell. Else ASCII: every
    ``outer loop ... endloop`` block's ``vertex x y z`` lines (a loop of more than three
    vertices fanned into triangles); a file with control bytes (a truncated binary) is
    neither."""
    if len(data) >= 84:
        n = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, dtype=_STL_RECORD, count=n, offset=84)
            return rec["v"].astype(np.float64).reshape(n, 3, 3)
    if data.lstrip()[:5].lower() != b"solid" or _CONTROL.search(data):
        raise ValueError("STL is neither binary (84 + 50 bytes per triangle) nor ASCII ('solid')")
    tris = []
    for loop in _STL_LOOP.findall(data):
        try:
            pts = [[float(x) for x in m] for m in _STL_VERTEX.findall(loop)]
        except ValueError:
            raise ValueError("ASCII STL has a vertex that is not three numbers") from None
        tris += [[pts[0], pts[k], pts[k + 1]] for k in range(1, len(pts) - 1)]
    return np.asarray(tris, dtype=np.float64).reshape(-1, 3, 3)


def read_stl(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (v, 3) float64 and triangles (f, 3) int64 of an STL file (binary or ASCII).

    STL stores each triangle's three corners (and a facet normal, not read: the page computes
    its own from the corners, whose order STL makes counter-clockwise seen from outside).
    Corners with exactly equal coordinates become one vertex, numbered in order of first
    appearance, so that the page's index buffer stays small and the mesh can be simplified;
    triangles keep the file's order and winding. STL has no unit: the numbers are taken as
    metres (the dVRK's are), any other unit is the :class:`MeshRef`'s ``scale``. Raises
    TypeError for anything but bytes, ValueError for a file that is not STL or holds no
    triangle."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"STL data must be bytes, got {type(data).__name__}")
    corners = _stl_corners(bytes(data))
    if corners.shape[0] == 0:
        raise ValueError("no triangles in STL")
    flat = corners.reshape(-1, 3)
    uniq, first, inverse = np.unique(flat, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return uniq[order], rank[inverse.reshape(-1)].reshape(-1, 3)


@lru_cache(maxsize=256)
def _load_cached(path: str, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    if path.lower().endswith(".dae"):
        v, f = read_collada(Path(path).read_bytes())
    elif path.lower().endswith(".stl"):
        v, f = read_stl(Path(path).read_bytes())
    else:
        import trimesh  # imported lazily: only the mesh options need it

        mesh = trimesh.load(path, force="mesh")
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (v, 3) float64 and triangle indices (f, 3) of a mesh file (read once, cached):
    ``.dae`` by :func:`read_collada`, ``.stl`` by :func:`read_stl`, anything else (OBJ) by
    trimesh."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"mesh file not found: {p}")
    return _load_cached(str(p.resolve()), p.stat().st_mtime_ns)


def cluster_vertices(v: np.ndarray, f: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Simplify a triangle mesh by vertex clustering on a grid of ``cell`` (m, > 0).

    Returns new vertices (v', 3) and faces (f', 3); faces that collapse to an edge or a point
    and duplicate faces are removed.
    """
    if not cell > 0:
        raise ValueError(f"mesh_decimate must be a positive cell size in metres, got {cell!r}")
    if len(v) == 0 or len(f) == 0:
        return v, f
    key = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((counts.shape[0], 3))
    np.add.at(sums, inverse, v)
    nv = sums / counts[:, None]
    nf = inverse[f]
    ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
    nf = nf[ok]
    if len(nf):
        _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
        nf = nf[np.sort(first)]
    used = np.unique(nf)
    remap = np.full(nv.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.shape[0])
    return nv[used], remap[nf]


def encode_mesh(v: np.ndarray, f: np.ndarray, quantize: bool = False) -> dict[str, Any]:
    """The page's form of one mesh: ``v`` (float32, or uint16 on a bounding-box grid when
    ``quantize``; then ``q`` = [min xyz, step xyz]), ``f`` (uint16 or uint32) and ``ft``."""
    out: dict[str, Any] = {}
    if quantize and len(v):
        lo = v.min(axis=0)
        step = np.maximum(v.max(axis=0) - lo, 1e-12) / 65535.0
        out["v"] = b64(np.round((v - lo) / step), "u2")
        out["q"] = [float(x) for x in lo] + [float(x) for x in step]
    else:
        out["v"] = b64(v, "f4")
    ft = "u2" if len(v) < 65536 else "u4"
    out["f"] = b64(f, ft)
    out["ft"] = ft
    out["nv"], out["nf"] = int(len(v)), int(len(f))
    return out
