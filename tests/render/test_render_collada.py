"""COLLADA meshes: the viewer's parser (headless chromium), the Python reader used for
embedding, and the dVRK cart's mesh data.

The truth is a cube written here as a COLLADA document: 8 corners at +-1 in a cm-like unit
(``meter="0.5"``), ``Y_UP``, instanced under two nested nodes (translate, then rotate and
matrix) with its faces split between a ``<triangles>`` (a NORMAL input at offset 1, so the
vertex index is every second number) and a ``<polylist>`` of quads; a light node and a
geometry no node instances must be ignored. The expected vertices are the corners mapped by
the product of those transforms (computed here with numpy, not with the library).
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.render import Simulation
from uaibot_davinci.render._meshes import load_mesh, read_collada
from uaibot_davinci.robots.body import RigidBody
from uaibot_davinci.robots.dvrk import load_dvrk_data
from uaibot_davinci.robots.mesh import MeshRef
from test_render_browser import assert_clean, html_attrs, run_browser, url

CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
# faces of the cube as corner indices (index = 4 * (x > 0) + 2 * (y > 0) + (z > 0))
QUADS = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
MATRIX = np.array([[1, 0, 0, 0.25], [0, 0, -1, 0], [0, 1, 0, 0.5], [0, 0, 0, 1.0]])


def rot(axis, deg):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.deg2rad(deg)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    return T


def cube_dae() -> str:
    tri = [q[i] for q in QUADS[:4] for i in (0, 1, 2, 0, 2, 3)]
    p_tri = " ".join(f"{v} 0" for v in tri)                     # VERTEX, NORMAL
    p_poly = " ".join(str(v) for q in QUADS[4:] for v in q)
    pos = " ".join(f"{c:g}" for c in CORNERS.ravel())
    mat = " ".join(f"{c:g}" for c in MATRIX.ravel())
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
 <asset><unit meter="0.5" name="half"/><up_axis>Y_UP</up_axis></asset>
 <library_geometries>
  <geometry id="cube"><mesh>
   <source id="cube-pos"><float_array id="cube-pos-a" count="24">{pos}</float_array>
    <technique_common><accessor source="#cube-pos-a" count="8" stride="3">
     <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
    </accessor></technique_common></source>
   <source id="cube-n"><float_array id="cube-n-a" count="3">0 0 1</float_array></source>
   <vertices id="cube-v"><input semantic="POSITION" source="#cube-pos"/></vertices>
   <triangles count="8"><input semantic="VERTEX" source="#cube-v" offset="0"/>
    <input semantic="NORMAL" source="#cube-n" offset="1"/><p>{p_tri}</p></triangles>
   <polylist count="2"><input semantic="VERTEX" source="#cube-v" offset="0"/>
    <vcount>4 4</vcount><p>{p_poly}</p></polylist>
  </mesh></geometry>
  <geometry id="unused"><mesh>
   <source id="u-pos"><float_array id="u-pos-a" count="9">9 9 9 8 8 8 7 7 7</float_array></source>
   <vertices id="u-v"><input semantic="POSITION" source="#u-pos"/></vertices>
   <triangles count="1"><input semantic="VERTEX" source="#u-v" offset="0"/><p>0 1 2</p></triangles>
  </mesh></geometry>
 </library_geometries>
 <library_visual_scenes><visual_scene id="scene">
  <node id="outer"><translate>1 2 3</translate>
   <node id="inner"><rotate>0 0 1 90</rotate><matrix>{mat}</matrix>
    <instance_geometry url="#cube"/></node></node>
  <node id="light"><translate>5 5 5</translate></node>
 </visual_scene></library_visual_scenes>
 <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


def expected_vertices() -> np.ndarray:
    up = rot([1, 0, 0], 90)                                  # Y_UP -> z up
    T = up @ np.diag([0.5, 0.5, 0.5, 1]) @ ud.trn([1, 2, 3]) @ rot([0, 0, 1], 90) @ MATRIX
    return CORNERS @ T[:3, :3].T + T[:3, 3]


def expected_faces() -> set:
    return {tuple(sorted(q[i] for i in t)) for q in QUADS for t in ((0, 1, 2), (0, 2, 3))}


def check_cube(v: np.ndarray, f: np.ndarray) -> None:
    assert v.shape == (8, 3) and f.shape == (12, 3)
    np.testing.assert_allclose(v, expected_vertices(), atol=1e-6)   # float32 on the page
    assert {tuple(sorted(t)) for t in f.tolist()} == expected_faces()


def test_expected_cube_is_the_unit_cube_moved():
    """The truth itself: a 1 m cube (side 2 x 0.5), its centre where the transforms put it."""
    v = expected_vertices()
    d = np.linalg.norm(v[:, None] - v[None], axis=2)
    assert np.isclose(d.max(), np.sqrt(3)) and np.isclose(np.sort(d[0])[1], 1.0)
    # centre by hand: matrix (0.25, 0, 0.5) -> Rz 90 (0, 0.25, 0.5) -> + (1, 2, 3) -> x 0.5
    # (0.5, 1.125, 1.75) -> Y_UP to z up, (x, y, z) -> (x, -z, y)
    assert np.allclose(v.mean(axis=0), [0.5, -1.75, 1.125])


def test_read_collada_python(tmp_path):
    v, f = read_collada(cube_dae().encode())
    check_cube(v, f)
    (tmp_path / "cube.dae").write_text(cube_dae())
    v2, f2 = load_mesh(tmp_path / "cube.dae")                  # the embedding path: no trimesh
    check_cube(v2, f2)


def test_read_collada_refuses_bad_documents():
    with pytest.raises(ValueError, match="well-formed"):
        read_collada(b"<COLLADA><asset>")
    with pytest.raises(ValueError, match="up_axis"):
        read_collada(cube_dae().replace("Y_UP", "W_UP").encode())
    with pytest.raises(ValueError, match="no vertices or triangles"):
        read_collada(re.sub(r"<library_geometries>.*</library_geometries>", "", cube_dae(),
                            flags=re.S).encode())


HARNESS = """
<script type="text/plain" id="t-dae">{dae}</script>
<script>
(function () {{
  var root = document.documentElement;
  var a = udViewer.meshArrays(document.getElementById("t-dae").textContent, "https://x/cube.dae");
  root.setAttribute("data-t-parsed", JSON.stringify(a));
  function poll() {{
    var m = (root.getAttribute("data-ud-meshes") || "").split("/");
    if (m.length === 3 && +m[0] + +m[1] === +m[2]) {{
      var got = udViewer.bodies.filter(function (e) {{ return e.b.r === "mesh"; }}).map(function (e) {{
        var p = e.obj.geometry.getAttribute("position"); return p ? Array.from(p.array) : null; }});
      root.setAttribute("data-t-fetched", JSON.stringify(got));
    }} else setTimeout(poll, 20);
  }}
  poll();
}})();
</script>
"""


def cube_page(tmp_path: Path, mesh_url: str, meshes) -> Path:
    body = RigidBody("cube", np.eye(4), primitives=[ud.Box(np.eye(4), 0.5, 0.5, 0.5)],
                     meshes=[MeshRef(url=mesh_url, htm=np.eye(4))])
    page = Simulation([body], meshes=meshes).save(tmp_path / f"page-{len(list(tmp_path.glob('*.html')))}.html")
    html = page.read_text()
    dae = cube_dae().replace("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n", "")
    html = html.replace("</body>", HARNESS.format(dae=dae) + "</body>")
    page.write_text(html)
    return page


def test_viewer_parses_collada_and_fetches_it_by_data_url(tmp_path):
    """The page's parser on the cube (the same numbers as the Python reader), and a mesh
    whose URL is a data: URL (offline-safe: no network) fetched, parsed and drawn."""
    data_url = "data:model/vnd.collada+xml;base64," + base64.b64encode(cube_dae().encode()).decode()
    page = cube_page(tmp_path, data_url, "url")
    run = run_browser(url(page, "#frame=0"), tmp_path / "work")
    attrs = assert_clean(run)
    parsed = json.loads(attrs["data-t-parsed"])
    check_cube(np.reshape(parsed["pos"], (-1, 3)), np.reshape(parsed["idx"], (-1, 3)))
    assert attrs["data-ud-meshes"] == "1/0/1"
    fetched = json.loads(attrs["data-t-fetched"])
    assert len(fetched) == 1
    np.testing.assert_allclose(np.reshape(fetched[0], (-1, 3)), expected_vertices(), atol=1e-6)


def test_viewer_counts_a_broken_collada_as_failed(tmp_path):
    bad = "data:model/vnd.collada+xml;base64," + base64.b64encode(b"<COLLADA><asset>").decode()
    run = run_browser(url(cube_page(tmp_path, bad, "url"), "#frame=0"), tmp_path / "work")
    attrs = assert_clean(run)
    assert attrs["data-ud-meshes"] == "0/1/1"
    assert "1 of 1 meshes could not be loaded" in attrs["data-ud-note"]


def test_embedded_collada_page(tmp_path):
    (tmp_path / "cube.dae").write_text(cube_dae())
    page = cube_page(tmp_path, "https://example.org/meshes/cube.dae", tmp_path)
    run = run_browser(url(page, "#frame=0"), tmp_path / "work")
    attrs = assert_clean(run)
    assert attrs["data-ud-meshes"] == "1/0/1"
    fetched = json.loads(attrs["data-t-fetched"])
    np.testing.assert_allclose(np.reshape(fetched[0], (-1, 3)), expected_vertices(), atol=1e-6)


# ------------------------------------------------------------------ the dVRK data
RAW = re.compile(r"^https://raw\.githubusercontent\.com/jhu-dvrk/dvrk-ros/([0-9a-f]{40})/"
                 r"dvrk_model/meshes/psm/[a-z_]+\.dae$")


def test_dvrk_links_fitted_to_a_mesh_have_its_url():
    """Every PSM link whose boxes were fitted to a published mesh (primitive names
    ``<urdf link>_<k>``) has that mesh by a raw URL pinned to one dvrk-ros commit (the one
    the provenance names); the ECM's meshes are STL (test_render_stl.py checks them)."""
    data = load_dvrk_data()
    commits = set()
    n = 0
    for arm in data["arms"]:
        for i, link in enumerate(arm["links"]):
            fitted = {re.sub(r"_\d+$", "", p["name"]) for p in link["primitives"]
                      if re.search(r"_\d+$", p["name"])}
            if arm["name"] == "ECM":
                continue
            assert len(link["meshes"]) == len(fitted), (arm["name"], i, fitted)
            for m in link["meshes"]:
                match = RAW.match(m["url"])
                assert match, m["url"]
                commits.add(match.group(1))
                assert m["scale"] == 1.0
                n += 1
    assert n == 24 and len(commits) == 1
    assert commits.pop() in data["meshes"]


def test_dvrk_mesh_poses_are_rigid_and_agree_with_the_fitted_boxes():
    """Each mesh pose is a proper rigid transform, and since the files say Y_UP (turned to z
    up by the reader) while the boxes were fitted to the raw positions, the pose composed
    with Rx(+90 deg) has the orientation of every box fitted to that mesh (the COLLADA
    meshes; the ECM's STL ones: test_render_stl.py)."""
    up = rot([1, 0, 0], 90)
    for arm in load_dvrk_data()["arms"]:
        for link in arm["links"]:
            for m in (m for m in link["meshes"] if m["url"].endswith(".dae")):
                T = np.asarray(m["htm"])
                assert T.shape == (4, 4) and np.allclose(T[3], [0, 0, 0, 1], atol=0)
                R = T[:3, :3]
                assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
                assert np.isclose(np.linalg.det(R), 1.0, atol=1e-12)
                raw = (T @ up)[:3, :3]
                boxes = [np.asarray(p["htm"])[:3, :3] for p in link["primitives"]
                         if re.search(r"_\d+$", p["name"])]
                assert boxes
                for B in boxes:
                    np.testing.assert_allclose(raw, B, atol=1e-12)
