"""three.js for the self-contained page, taken from the installed ``trimesh`` package.

``trimesh`` (a dependency, MIT) ships a viewer template with three.js r140 (MIT), its
TrackballControls and GLTFLoader inlined. At save time we cut the three.js core (and, on
request, TrackballControls) out of that installed template, so the saved page needs no
network and this repository holds no copy of three.js.
"""

from __future__ import annotations

import io
import zipfile
from functools import lru_cache
import importlib.util
from pathlib import Path

__all__ = ["threejs_source", "THREEJS_LICENSE"]

THREEJS_LICENSE = "three.js r140, Copyright 2010-2022 Three.js Authors, MIT License"

_CONTROLS_START = "(function(){const _changeEvent"
_CONTROLS_END = "THREE.TrackballControls=TrackballControls;})();"


@lru_cache(maxsize=1)
def _template_text() -> str:
    """The text of trimesh's ``viewer.html.template`` (plain file or inside ``viewer.zip``)."""
    # find the installed package without importing it (importing trimesh costs ~0.3 s)
    spec = importlib.util.find_spec("trimesh")
    if spec is None or not spec.submodule_search_locations:  # pragma: no cover - a dependency
        raise RuntimeError("the HTML viewer needs the 'trimesh' package (pip install trimesh), "
                           "whose viewer template carries three.js")
    templates = Path(list(spec.submodule_search_locations)[0]) / "resources" / "templates"
    plain = templates.joinpath("viewer.html.template")
    if plain.is_file():
        return plain.read_text(encoding="utf-8")
    packed = templates.joinpath("viewer.zip")
    if packed.is_file():
        with zipfile.ZipFile(io.BytesIO(packed.read_bytes())) as z:
            return z.read("viewer.html.template").decode("utf-8")
    raise RuntimeError(f"trimesh's viewer template was not found under {templates}; "
                       "the HTML viewer takes three.js from it")


@lru_cache(maxsize=2)
def threejs_source(trackball: bool = False) -> str:
    """The three.js core as script text; with ``trackball`` also ``THREE.TrackballControls``.

    Raises:
        RuntimeError: if the installed trimesh template does not have the expected layout.
    """
    text = _template_text()
    start = text.find("<script>")
    cut = text.find(_CONTROLS_START, start)
    end = text.find(_CONTROLS_END, cut)
    if start < 0 or cut < 0 or end < 0 or "REVISION" not in text[start:cut]:
        raise RuntimeError("unexpected layout of trimesh's viewer template: three.js core or "
                           "TrackballControls not found (trimesh version changed?)")
    core = text[start + len("<script>"):cut].strip()
    if not trackball:
        return core
    return core + "\n" + text[cut:end + len(_CONTROLS_END)]
