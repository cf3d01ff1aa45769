"""Visual meshes for the page: read OBJ files from a local folder, optionally simplify them.

A :class:`~uaibot_davinci.robots.manipulator.MeshRef` names its file by a public URL; a local
folder holds the same files under the URL's basename (``.../58.obj`` -> ``folder/58.obj``).
Files are read with ``trimesh`` (duplicate vertices merged) and can be simplified by vertex
clustering (all vertices in one grid cell become their mean; collapsed faces are dropped).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np

from ._encoding import b64

__all__ = ["mesh_file_name", "load_mesh", "cluster_vertices", "encode_mesh"]


def mesh_file_name(url: str) -> str:
    """The basename of a mesh URL (``https://.../58.obj`` -> ``58.obj``)."""
    name = Path(urlparse(url).path).name
    if not name:
        raise ValueError(f"mesh url has no file name: {url!r}")
    return name


@lru_cache(maxsize=256)
def _load_cached(path: str, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    import trimesh  # imported lazily: only the mesh options need it

    mesh = trimesh.load(path, force="mesh")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (v, 3) float64 and triangle indices (f, 3) of a mesh file (read once, cached)."""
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
