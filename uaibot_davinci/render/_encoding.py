"""Compact array encoding for the page, and its inverse for tests and tools.

Arrays travel as little-endian binary in base64 strings inside one JSON block
(``<script type="application/json" id="ud-data">``). Poses are 3x4 row-major float32
``[R | p]`` (48 bytes per body per frame); the page multiplies them by each body's constant
shape scale and nothing else (no kinematics in JavaScript).
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["b64", "unb64", "load_scene_data", "body_poses"]

_DTYPES = {"f4": "<f4", "f8": "<f8", "u4": "<u4", "u2": "<u2", "i4": "<i4"}


def b64(arr: np.ndarray, dtype: str) -> str:
    """Base64 of ``arr`` cast to ``dtype`` (one of ``f4, f8, u4, u2, i4``), little endian."""
    return base64.b64encode(np.ascontiguousarray(arr, dtype=_DTYPES[dtype]).tobytes()).decode("ascii")


def unb64(text: str, dtype: str) -> np.ndarray:
    """Inverse of :func:`b64`: a flat array of ``dtype``."""
    return np.frombuffer(base64.b64decode(text), dtype=_DTYPES[dtype])


_DATA_RE = re.compile(r'<script type="application/json" id="ud-data">(.*?)</script>', re.S)


def load_scene_data(html: str | Path) -> dict[str, Any]:
    """Read the scene back from a saved page (a path or the HTML text).

    Returns the page's JSON with the arrays decoded: ``t`` (F,), ``static`` (S, 3, 4),
    ``moving`` (F, M, 3, 4), per mesh ``vertices`` (v, 3) and ``faces`` (f, 3), and
    ``witness`` as a list of F arrays (k, 2, 3) (empty when the page has none), and each
    overlay path's and marker group's ``points`` (k, 3) (``overlays``, None when the page has
    none: see :mod:`.overlays`).
    """
    is_path = isinstance(html, Path) or "<" not in str(html)[:2000]
    text = Path(html).read_text(encoding="utf-8") if is_path else str(html)
    m = _DATA_RE.search(text)
    if m is None:
        raise ValueError("html holds no uaibot_davinci scene (no ud-data script block)")
    data = json.loads(m.group(1).replace("<\\/", "</"))
    nf, nm = int(data["nFrames"]), int(data["nMoving"])
    data["t"] = unb64(data["t"], "f8")
    data["static"] = unb64(data["static"], "f4").reshape(-1, 3, 4)
    data["moving"] = unb64(data["moving"], "f4").reshape(nf, nm, 3, 4)
    for mesh in data["meshes"]:
        if "v" in mesh:
            if mesh.get("q"):
                lo, step = np.array(mesh["q"][:3]), np.array(mesh["q"][3:])
                v = unb64(mesh["v"], "u2").reshape(-1, 3) * step + lo
            else:
                v = unb64(mesh["v"], "f4").reshape(-1, 3)
            mesh["vertices"] = v
            mesh["faces"] = unb64(mesh["f"], mesh["ft"]).reshape(-1, 3)
    ov = data.get("overlays")
    for item in (ov or {}).get("paths", []) + (ov or {}).get("points", []):
        item["points"] = unb64(item["pts"], "f4").reshape(-1, 3)
    w = data.get("witness")
    if w:
        seg = unb64(w["seg"], "f4").reshape(-1, 2, 3)
        off = unb64(w["off"], "u4")
        data["witness"] = [seg[off[k]:off[k + 1]] for k in range(nf)]
    else:
        data["witness"] = [np.zeros((0, 2, 3), dtype=np.float32) for _ in range(nf)]
    return data


def body_poses(data: dict[str, Any], body: int) -> np.ndarray:
    """World poses (F, 4, 4) of body ``body`` in a scene from :func:`load_scene_data`."""
    where, index = data["bodies"][body]["p"]
    nf = int(data["nFrames"])
    out = np.zeros((nf, 4, 4))
    out[:, :3, :] = data["moving"][:, index] if where == 1 else data["static"][index]
    out[:, 3, 3] = 1.0
    return out
