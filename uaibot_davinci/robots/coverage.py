"""Model quality: how well each link's collision primitives cover that link's mesh.

The thesis sized the primitives by eye, slightly larger than the links (a built-in safety
margin). This module measures it: the share of mesh vertices inside the link's primitives and
the largest protrusion (the distance from a vertex to the union of the link's primitives).
Meshes are read from a local folder of OBJ files named as in the model's URLs (e.g. ``58.obj``);
the package ships none.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..collision.primitives import PrimitiveArrays
from ..collision.projections import project
from .manipulator import Manipulator

__all__ = ["LinkCoverage", "link_coverage", "load_obj_vertices"]


@dataclass(frozen=True)
class LinkCoverage:
    """Coverage of one link: ``inside`` share of vertices in [0, 1], ``max_protrusion`` (m)
    of the worst vertex, ``n_vertices`` measured, ``worst_vertex`` (3,) world."""

    link: int
    n_vertices: int
    inside: float
    max_protrusion: float
    worst_vertex: np.ndarray


def load_obj_vertices(path: str | Path) -> np.ndarray:
    """Vertices (V, 3) of a Wavefront OBJ file (its ``v`` lines), in the file's units."""
    rows = [line.split()[1:4] for line in Path(path).read_text().splitlines() if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def link_coverage(arm: Manipulator, mesh_dir: str | Path, q: Any = None,
                  tol: float = 1e-9) -> list[LinkCoverage]:
    """Coverage of every link of ``arm`` at configuration q (default q0) by its primitives.

    Args:
        mesh_dir: folder with the OBJ files named as the basenames of the mesh URLs.
        tol: a vertex closer than this (m) to a primitive counts as inside.
    """
    mesh_dir = Path(mesh_dir)
    q = arm.q0 if q is None else arm.check_q(q)
    F = arm.frames(q)
    prims = arm.primitive_arrays_from_frames(F)
    out = []
    for link, geo in enumerate(arm.links):
        verts = []
        for mesh in geo.meshes:
            v = load_obj_vertices(mesh_dir / Path(mesh.url).name) * mesh.scale
            H = F[link + 1] @ mesh.htm
            verts.append(v @ H[:3, :3].T + H[:3, 3])
        sel = np.flatnonzero(arm.primitive_link == link)
        if not verts or not len(sel):
            continue
        V = np.vstack(verts)
        P = prims.take(sel)
        rows = PrimitiveArrays(np.repeat(P.kind, len(V)), np.repeat(P.rot, len(V), 0),
                               np.repeat(P.pos, len(V), 0), np.repeat(P.half, len(V), 0))
        pts = np.tile(V, (len(sel), 1))
        d = np.linalg.norm(project(rows, pts) - pts, axis=1).reshape(len(sel), len(V)).min(0)
        worst = int(np.argmax(d))
        out.append(LinkCoverage(link, len(V), float(np.mean(d <= tol)), float(d[worst]), V[worst]))
    return out
