"""Build ``uaibot_davinci/robots/data/dvrk_si.json``: the da Vinci Si cart after the dVRK's data.

Development tool, not used at run time. It reads the public dVRK files (numbers only; no code
or mesh is copied into the package):

- ``sawIntuitiveResearchKit`` (a git mirror): ``share/kinematic/PSM_Si.json``, ``ECM_Si.json``
  and ``share/tool/LARGE_NEEDLE_DRIVER_420006.json`` (modified DH, Craig:
  T = Rx(alpha) Tx(A) Rz(theta) Tz(D) per row, the joint value plus ``offset`` added to theta
  or D);
- the Si setup joints: ``suj-si-jhu.json`` (DH, world_origin_to_SUJ, SUJ_tip_to_tool_origin)
  and ``suj-si-simulated.json`` (simulated_position, the setup configuration used as q0);
- ``dvrk-ros`` (a git mirror): ``dvrk_model/model/psm.base.urdf.xacro`` and
  ``ecm.urdf.xacro`` for the layout of the parallelogram (pivot positions, mimic ratios), and
  the link meshes (COLLADA / STL vertex arrays) to size collision boxes; the PSM's COLLADA
  meshes are also named, by public raw URL pinned to the mirror's commit, as the links'
  viewer meshes (``links[i]["meshes"]``: url, htm in the link's DH frame, scale 1).

Each arm becomes ONE serial chain (setup joints, then the arm), written in the library's
standard DH. The parallelogram is walked through as a serial path of coupled joints
(yaw link -> front pitch link -> bottom bar -> back pitch link -> top bar -> insertion link
for a PSM; yaw link -> back link -> bar -> front link for the ECM), each pivot rotating by
+q or -q (the URDF's mimic ratios), with the bar offsets composed so that the loop closes
exactly: the insertion link's frame equals the DH frame after the pitch joint for every
pitch, so the shaft pivots about the RCM (the PSM base origin) by construction.

Usage::

    python tools/build_dvrk_data.py --saw PATH/TO/sawIntuitiveResearchKit.git \
        --ros PATH/TO/dvrk-ros.git --suj PATH/TO/reference_dir

or set DVRK_SAW_GIT, DVRK_ROS_GIT, DVRK_SUJ_DIR.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import struct
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DST = ROOT / "uaibot_davinci/robots/data/dvrk_si.json"
COLLADA = "{http://www.collada.org/2005/11/COLLADASchema}"
RAW = "https://raw.githubusercontent.com/jhu-dvrk/dvrk-ros"


# ----------------------------------------------------------------------------- inputs
def jsonc(text: str) -> dict:
    """JSON with // and /* */ comments (the dVRK's files)."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    return json.loads(text)


def git_show(repo: str, path: str) -> bytes:
    return subprocess.run(["git", "-C", repo, "show", f"HEAD:{path}"], check=True,
                          capture_output=True).stdout


def git_head(repo: str) -> str:
    return subprocess.run(["git", "-C", repo, "rev-parse", "HEAD"], check=True,
                          capture_output=True, text=True).stdout.strip()


def xacro_joints(text: str) -> dict:
    """name -> (parent, child, xyz (3,), rpy (3,), mimic multiplier or None) of a xacro."""
    def num(s: str) -> float:
        s = s.strip()
        m = re.fullmatch(r"(-?)\$\{(.*)\}", s)
        if m:
            try:
                v = float(eval(m.group(2), {"__builtins__": {}}, {"PI": np.pi}))  # noqa: S307
            except NameError:                      # a macro parameter (the mount): unused
                return float("nan")
            return -v if m.group(1) else v
        return float(s)

    text = re.sub(r'xmlns:xacro="[^"]*"', "", text).replace("xacro:", "")
    root = ET.fromstring(text)
    out = {}
    for j in root.iter("joint"):
        o = j.find("origin")
        m = j.find("mimic")
        out[j.get("name")] = (j.find("parent").get("link"), j.find("child").get("link"),
                              np.array([num(x) for x in o.get("xyz").split()]),
                              np.array([num(x) for x in o.get("rpy").split()]),
                              None if m is None else float(m.get("multiplier")))
    return out


def xacro_visuals(text: str) -> dict:
    """link name -> (mesh file, xyz, rpy) of its first visual."""
    text = re.sub(r'xmlns:xacro="[^"]*"', "", text).replace("xacro:", "")
    root = ET.fromstring(text)
    out = {}
    for link in root.iter("link"):
        v = link.find("visual")
        if v is None:
            continue
        o = v.find("origin")
        vals = []
        for key in ("xyz", "rpy"):
            vals.append(np.array([float(eval(x.replace("${", "(").replace("}", ")"),  # noqa: S307
                                             {"__builtins__": {}}, {"PI": np.pi}))
                                  for x in o.get(key).split()]))
        out[link.get("name")] = (v.find("geometry/mesh").get("filename").split("/")[-1], *vals)
    return out


def mesh_vertices(data: bytes, name: str) -> np.ndarray:
    """(k, 3) vertex positions of a COLLADA (.dae) or binary STL mesh, in its own units (m)."""
    if name.lower().endswith(".stl"):
        k = struct.unpack("<I", data[80:84])[0]
        rec = np.frombuffer(data[84:84 + 50 * k], dtype=np.dtype(
            [("n", "<3f4"), ("v", "<9f4"), ("a", "<u2")]))
        return rec["v"].reshape(-1, 3).astype(np.float64)
    root = ET.fromstring(data)
    out = []
    for mesh in root.iter(COLLADA + "mesh"):
        src = mesh.find(COLLADA + "vertices").find(COLLADA + "input").get("source")[1:]
        for s in mesh.findall(COLLADA + "source"):
            if s.get("id") == src:
                out.append(np.array(s.find(COLLADA + "float_array").text.split(),
                                    dtype=np.float64).reshape(-1, 3))
    return np.vstack(out)


def collada_frame(data: bytes) -> np.ndarray:
    """The (4, 4) map a COLLADA reader that follows the format applies to the raw positions
    (the viewer's parseCOLLADA: the up axis turned to z, the unit, the node transforms of the
    scene's ``<instance_geometry>``). The dVRK's files say ``Y_UP`` while their raw positions
    are already in the URDF visual frame (the boxes are fitted to them and cover the links):
    the mesh's pose is composed with the inverse of this map. Requires one common node
    transform for all instanced geometries and a rigid result (unit 1)."""
    root = ET.fromstring(data)
    asset = root.find(COLLADA + "asset")
    unit = asset.find(COLLADA + "unit") if asset is not None else None
    up = asset.findtext(COLLADA + "up_axis", "Y_UP").strip() if asset is not None else "Y_UP"
    meter = float(unit.get("meter", "1")) if unit is not None else 1.0
    U = {"Z_UP": np.eye(4), "Y_UP": rx(np.pi / 2), "X_UP": ry(-np.pi / 2)}[up]
    found = []

    def walk(node, T):
        for child in node:
            tag, vals = child.tag[len(COLLADA):], (child.text or "").split()
            if tag == "translate":
                T = T @ tr([float(v) for v in vals])
            elif tag == "rotate":
                ax = np.array([float(v) for v in vals[:3]])
                n = np.linalg.norm(ax)
                a = np.deg2rad(float(vals[3]))
                if n > 0 and a != 0:
                    k = ax / n
                    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
                    R = np.eye(4)
                    R[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
                    T = T @ R
            elif tag == "matrix":
                T = T @ np.array([float(v) for v in vals]).reshape(4, 4)
            elif tag == "scale":
                T = T @ np.diag([float(v) for v in vals] + [1.0])
        for child in node:
            if child.tag == COLLADA + "instance_geometry":
                found.append(T)
            elif child.tag == COLLADA + "node":
                walk(child, T)

    for scene in root.iter(COLLADA + "visual_scene"):
        walk(scene, np.eye(4))
    assert found and all(np.abs(T - found[0]).max() < 1e-9 for T in found), "node transforms"
    M = U @ np.diag([meter] * 3 + [1.0]) @ found[0]
    assert np.abs(M[:3, :3] @ M[:3, :3].T - np.eye(3)).max() < 1e-9, "not rigid"
    return M


# ------------------------------------------------------------------------ transforms
def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def tr(v):
    T = np.eye(4)
    T[:3, 3] = v
    return T


def rpy(v):
    """URDF roll-pitch-yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    return rz(v[2]) @ ry(v[1]) @ rx(v[0])


def frame(d: dict) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(d["Rotation"], dtype=np.float64)
    T[:3, 3] = d["Translation"]
    return T


# ---------------------------------------------------------------- a serial product
class Product:
    """A serial chain as a product C0 J0(q0) C1 J1(q1) ... J_{n-1} C_n: each J is Rz(q) or
    Tz(q) about the z axis of the frame it starts from. Link i's frame is the one right after
    J_i. ``pending`` collects the constant being built before the next joint."""

    def __init__(self, start: np.ndarray) -> None:
        self.consts: list[np.ndarray] = []
        self.types: list[str] = []
        self.names: list[str] = []
        self.pending = start.copy()

    def const(self, T: np.ndarray) -> None:
        self.pending = self.pending @ T

    def joint(self, kind: str, name: str) -> int:
        self.consts.append(self.pending)
        self.types.append(kind)
        self.names.append(name)
        self.pending = np.eye(4)
        return len(self.types) - 1

    def fixed_row(self, row: dict) -> None:
        """A passive modified-DH row at joint value 0 (as the dVRK evaluates the SUJ's last
        two rows): Rx(alpha) Tx(A) Rz(theta) Tz(D), plus the row's offset."""
        off = float(row.get("offset", 0.0))
        revolute = row["type"] == "revolute"
        self.const(rx(row["alpha"]) @ tr([row["A"], 0, 0])
                   @ rz(row["theta"] + (off if revolute else 0.0))
                   @ tr([0, 0, row["D"] + (0.0 if revolute else off)]))

    def frames(self, q: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        """(link frames (n,), end frame) at q (n,)."""
        T = np.eye(4)
        out = []
        for C, kind, qi in zip(self.consts, self.types, q):
            T = T @ C @ (rz(qi) if kind == "R" else tr([0, 0, qi]))
            out.append(T)
        return out, T @ self.pending

    def axes(self) -> list[np.ndarray]:
        """The frame each joint moves about (its z axis) at q = 0."""
        T = np.eye(4)
        out = []
        for C, kind in zip(self.consts, self.types):
            out.append(T @ C)
            T = T @ C
        return out


# ------------------------------------------------------------ standard DH rewrite
def _next_frame(prev: np.ndarray, p: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The standard-DH frame on the line (p, z) that follows ``prev`` (its z is the previous
    joint's axis): x along the common normal from prev's z to the line (through prev's origin
    when the two are parallel; z_prev x z when they meet)."""
    o, z1, x_prev = prev[:3, 3], prev[:3, 2], prev[:3, 0]
    c = np.cross(z1, z)
    if np.linalg.norm(c) < 1e-9:                         # parallel: keep d = 0
        w = p - o
        x = w - (w @ z1) * z1
        origin = o + x
        x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-12 else x_prev
    else:
        w = o - p
        b, dd, e = z1 @ z, z1 @ w, z @ w
        den = 1.0 - b * b
        s, t = (b * e - dd) / den, (e - b * dd) / den
        n = (p + t * z) - (o + s * z1)
        x = c / np.linalg.norm(c)                  # the common normal's direction, exactly
        if n @ x < 0:
            x = -x
        origin = o + s * z1 + (n @ x) * x          # on the line, to rounding
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, origin
    return T


def standard_dh(prod: Product) -> dict:
    """Rewrite a :class:`Product` as standard DH rows (the library's DHChain), with the
    frames the rows give at q = 0 (to move link data from the product's link frames)."""
    axes = prod.axes()
    links0, end0 = prod.frames(np.zeros(len(prod.types)))
    prev = axes[0]
    rows, dh0 = [], []
    for i in range(len(prod.types)):
        nxt = axes[i + 1] if i + 1 < len(axes) else end0
        D = _next_frame(prev, nxt[:3, 3], nxt[:3, 2])
        rel = np.linalg.inv(prev) @ D
        z1, x = np.array([0, 0, 1.0]), rel[:3, 0]
        theta = np.arctan2(x[1], x[0])
        d = rel[2, 3]
        a = rel[:3, 3] @ x
        alpha = np.arctan2(np.cross(z1, rel[:3, 2]) @ x, rel[2, 2])
        rebuilt = rz(theta) @ tr([0, 0, d]) @ rx(alpha) @ tr([a, 0, 0])
        assert np.abs(rebuilt - rel).max() < 1e-12, (i, rebuilt - rel)
        rows.append((theta, d, alpha, a))
        dh0.append(D)
        prev = D
    return {"rows": np.array(rows), "htm_base_0": axes[0],
            "htm_n_eef": np.linalg.inv(dh0[-1]) @ end0, "dh0": dh0, "links0": links0}


def dh_frames(rows: np.ndarray, types: list[str], base: np.ndarray, q: np.ndarray) -> list:
    T = base.copy()
    out = []
    for (theta, d, alpha, a), kind, qi in zip(rows, types, q):
        th, dd = (theta + qi, d) if kind == "R" else (theta, d + qi)
        T = T @ rz(th) @ tr([0, 0, dd]) @ rx(alpha) @ tr([a, 0, 0])
        out.append(T)
    return out


# ---------------------------------------------------------------- the arms as products
class Arm(Product):
    """A :class:`Product` that also records named bodies (URDF link frames, setup links):
    ``marks[name] = (link, local)``, local relative to that link's product frame."""

    def __init__(self, start: np.ndarray) -> None:
        super().__init__(start)
        self.marks: dict[str, tuple[int, np.ndarray]] = {}
        self.roles: list[str] = []
        self.couplings: list[tuple[int, int, float]] = []

    def mark(self, name: str, extra: np.ndarray | None = None) -> None:
        link = len(self.types) - 1
        self.marks[name] = (link, self.pending @ (np.eye(4) if extra is None else extra))

    def add(self, kind: str, name: str, role: str, leader: int | None = None,
            ratio: float = 1.0) -> int:
        i = self.joint(kind, name)
        self.roles.append(role)
        if leader is not None:
            self.couplings.append((i, leader, ratio))
        return i


def setup_part(suj: dict, cart_to_suj: np.ndarray) -> Arm:
    """The setup joints (SUJ) from the cart to the arm's base (its RCM frame): the dVRK's
    world_origin_to_SUJ, the SUJ modified DH (passive rows fixed at 0, as the dVRK evaluates
    them) and SUJ_tip_to_tool_origin."""
    arm = Arm(cart_to_suj @ frame(suj["world_origin_to_SUJ"]))
    rows = suj["DH"]["links"]
    for k, row in enumerate(rows):
        if row["mode"] == "active":
            arm.const(rx(row["alpha"]) @ tr([row["A"], 0, 0]))
            if row["type"] == "revolute":
                arm.const(rz(row["theta"] + row["offset"]))
                arm.add("R", f"suj{k + 1}", "setup")
                arm.mark(f"suj{k + 1}")
                arm.const(tr([0, 0, row["D"]]))
            else:
                arm.const(rz(row["theta"]) @ tr([0, 0, row["D"] + row["offset"]]))
                arm.add("P", f"suj{k + 1}", "setup")
                arm.mark(f"suj{k + 1}")
        else:
            arm.fixed_row(row)
    arm.mark("suj_tip")
    arm.const(frame(suj["SUJ_tip_to_tool_origin"]))
    arm.mark("rcm")
    return arm


def pitch_mechanism(arm: Arm, urdf: dict, psm: bool, yaw_name: str) -> dict:
    """The parallelogram as a serial path of coupled pivots, closed exactly. Starts at P0,
    the frame about whose z the published pitch turns (its origin is the RCM); ends at
    P0 Rz(q_pitch), the DH frame after the pitch joint. Returns the closure data."""
    J = {k.replace("${prefix}", ""): v for k, v in urdf.items()}
    pitch = J["outer_pitch"]
    Rpp = rpy(pitch[3])
    inv = np.linalg.inv(Rpp)[:3, :3]
    arm.mark(yaw_name, np.linalg.inv(Rpp))
    if psm:
        b, f = inv @ J["outer_pitch_1"][2], inv @ J["outer_pitch_2"][2]
        v1, vt, u = J["outer_pitch_3"][2], J["outer_pitch_4"][2], J["outer_pitch_5"][2]
        arm.const(tr(f))
        lead = arm.add("R", "pitch_front", "active")
        arm.mark("outer_pitch_front_link")
        arm.const(tr(v1))
        arm.add("R", "pitch_bottom", "coupled", lead, -1.0)
        arm.mark("outer_pitch_bottom_link", tr(b - f))
        arm.const(tr(b - f))
        arm.add("R", "pitch_back", "coupled", lead, 1.0)
        arm.mark("outer_pitch_back_link", tr(-v1))
        arm.const(tr(vt - v1))
        arm.add("R", "pitch_top", "coupled", lead, -1.0)
        arm.mark("outer_pitch_top_link")
        arm.const(tr(-b))                       # closure: the bar's offset is exactly -b
        arm.add("R", "pitch_insertion_link", "coupled", lead, 1.0)
        arm.mark("outer_insertion_link", tr(-vt + v1 + [0, 0, b[2] + u[2]]))
        arm.const(tr(-vt))
        names = {"outer_pitch_1": b, "outer_pitch_2": f}
    else:
        b, v1, u = inv @ J["outer_pitch_0"][2], J["outer_pitch_1"][2], J["outer_pitch_2"][2]
        arm.const(tr(b))
        lead = arm.add("R", "pitch_back", "active")
        arm.mark("_pitch_link_1")
        arm.const(tr(v1))
        arm.add("R", "pitch_bar", "coupled", lead, -1.0)
        arm.mark("_pitch_link_2")
        arm.const(tr(-b))                       # closure: the bar's offset is exactly -b
        arm.add("R", "pitch_front", "coupled", lead, 1.0)
        arm.mark("_pitch_link_3", tr([0, 0, b[2] + u[2]]))
        arm.const(tr(-v1))
        names = {"outer_pitch_0": b}
    # what the URDF's own (rounded) numbers would have given: the loop's gap in the plane
    gap = float(np.linalg.norm((u + b)[:2]))
    return {"pivots_in_pitch_frame": {k: v.tolist() for k, v in names.items()},
            "urdf_bar_offset": u.tolist(), "exact_bar_offset": (-b).tolist(),
            "urdf_loop_gap_m": gap}


def psm_arm(suj: dict, cart_to_suj: np.ndarray, psm_dh: list, tool: dict,
            urdf: dict) -> tuple[Arm, dict]:
    """A PSM on its setup joints: yaw, the parallelogram (pitch), insertion, and the
    instrument's roll, wrist pitch and wrist yaw, then the tooltip offset."""
    arm = setup_part(suj, cart_to_suj)
    yaw, pitch, ins = psm_dh
    arm.const(rx(yaw["alpha"]) @ tr([yaw["A"], 0, 0]) @ rz(yaw["theta"] + yaw["offset"]))
    arm.add("R", "yaw", "active")
    arm.const(tr([0, 0, yaw["D"]]) @ rx(pitch["alpha"]) @ tr([pitch["A"], 0, 0])
              @ rz(pitch["theta"] + pitch["offset"]))
    closure = pitch_mechanism(arm, urdf, True, "outer_yaw_link")
    arm.mark("outer_pitch_link")
    arm.const(tr([0, 0, pitch["D"]]))
    arm.const(rx(ins["alpha"]) @ tr([ins["A"], 0, 0]) @ rz(ins["theta"])
              @ tr([0, 0, ins["D"] + ins["offset"]]))
    arm.add("P", "insertion", "active")
    arm.mark("tool_main_link")
    rows = tool["DH"]["joints"]
    for k, row in enumerate(rows):
        arm.const(rx(row["alpha"]) @ tr([row["A"], 0, 0]) @ rz(row["theta"] + row["offset"]))
        arm.add("R", row["name"], "active")
        arm.mark(f"tool_{row['name']}")
        arm.const(tr([0, 0, row["D"]]))
        if k == 0:
            arm.mark("tool_wrist_link")
    arm.const(np.asarray(tool["tooltip_offset"], dtype=np.float64))
    return arm, closure


def ecm_arm(suj: dict, cart_to_suj: np.ndarray, ecm_dh: list, urdf: dict) -> tuple[Arm, dict]:
    """The ECM on its setup joints: yaw, the parallelogram (pitch), insertion, roll; the end
    frame is the endoscope's tip (the roll row's D)."""
    arm = setup_part(suj, cart_to_suj)
    yaw, pitch, ins, roll = ecm_dh
    arm.const(rx(yaw["alpha"]) @ tr([yaw["A"], 0, 0]) @ rz(yaw["theta"] + yaw["offset"]))
    arm.add("R", "yaw", "active")
    arm.const(tr([0, 0, yaw["D"]]) @ rx(pitch["alpha"]) @ tr([pitch["A"], 0, 0])
              @ rz(pitch["theta"] + pitch["offset"]))
    closure = pitch_mechanism(arm, urdf, False, "_yaw_link")
    arm.mark("_pitch_link")
    arm.const(tr([0, 0, pitch["D"]]))
    arm.const(rx(ins["alpha"]) @ tr([ins["A"], 0, 0]) @ rz(ins["theta"])
              @ tr([0, 0, ins["D"] + ins["offset"]]))
    arm.add("P", "insertion", "active")
    arm.mark("_insertion_link")
    arm.const(rx(roll["alpha"]) @ tr([roll["A"], 0, 0]) @ rz(roll["theta"] + roll["offset"]))
    arm.add("R", "roll", "active")
    arm.mark("_roll_link")
    arm.const(tr([0, 0, roll["D"]]))
    return arm, closure


# ------------------------------------------------------------------------ primitives
def fit_boxes(V: np.ndarray, max_boxes: int, bins: int = 24, margin: float = 0.002,
              coaxial: bool = False) -> list:
    """Axis-aligned boxes (in V's frame) covering every vertex of V (k, 3): V is cut into
    ``bins`` slabs along its longest extent and the slabs grouped into <= ``max_boxes``
    consecutive runs that minimise the total volume (dynamic programming), each run's
    bounding box grown by ``margin``. Returns [(centre (3,), size (3,))]. With ``coaxial``
    the slabs are cut along z and each run is a cylinder on the z axis instead (radius: the
    run's largest distance from the axis plus ``margin``): for a body that turns about its
    own z (a roll link), whose distances then do not see the turn; returns
    [(centre (3,), (radius, length))]."""
    lo, hi = V.min(0), V.max(0)
    ax = 2 if coaxial else int(np.argmax(hi - lo))
    edges = np.linspace(lo[ax], hi[ax], bins + 1)
    which = np.clip(np.searchsorted(edges, V[:, ax], side="right") - 1, 0, bins - 1)
    groups = [V[which == k] for k in range(bins)]

    def box(i, j):                      # bounding box of slabs i..j-1
        pts = [g for g in groups[i:j] if len(g)]
        if not pts:
            return None
        P = np.vstack(pts)
        b0, b1 = P.min(0), P.max(0)
        b0[ax], b1[ax] = min(b0[ax], edges[i]), max(b1[ax], edges[j])   # no gap between runs
        if coaxial:                     # the cylinder's bounding box, about the axis
            r = float(np.hypot(P[:, 0], P[:, 1]).max())
            b0[:2], b1[:2] = -r, r
        return b0 - margin, b1 + margin

    def vol(b):
        if b is None:
            return 0.0
        if coaxial:
            return float(np.pi * ((b[1][0] - b[0][0]) / 2) ** 2 * (b[1][2] - b[0][2]))
        return float(np.prod(b[1] - b[0]))

    best = {(0, 0): (0.0, [])}
    for k in range(1, max_boxes + 1):
        for j in range(1, bins + 1):
            cands = [(best[(k - 1, i)][0] + vol(box(i, j)), best[(k - 1, i)][1] + [(i, j)])
                     for i in range(j) if (k - 1, i) in best]
            if cands:
                best[(k, j)] = min(cands, key=lambda c: c[0])
    runs = min((best[(k, bins)] for k in range(1, max_boxes + 1)), key=lambda c: c[0])[1]
    out = []
    for i, j in runs:
        b = box(i, j)
        if b is not None:
            c, size = (b[0] + b[1]) / 2, b[1] - b[0]
            out.append((c, (float(size[0]) / 2, float(size[2]))) if coaxial else (c, size))
    return out


def box_along(p0, p1, w: float, h: float, up=(0.0, 0.0, 1.0), extend: float = 0.0):
    """(pose (4, 4), size (3,)) of a box from p0 to p1 (its x), cross-section w (y) x h (z);
    ``up`` fixes the roll; ``extend`` lengthens both ends."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    x = p1 - p0
    L = float(np.linalg.norm(x))
    x = x / L
    z = np.asarray(up, float) - (np.asarray(up, float) @ x) * x
    if np.linalg.norm(z) < 1e-9:
        z = np.cross(x, [1.0, 0, 0]) if abs(x[0]) < 0.9 else np.cross(x, [0, 1.0, 0])
    z = z / np.linalg.norm(z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, (p0 + p1) / 2
    return T, np.array([L + 2 * extend, w, h])


def cylinder_along(p0, p1, r: float):
    """(pose (4, 4), (radius, length)) of a cylinder with axis p0 -> p1 (its z)."""
    T, size = box_along(p0, p1, 1.0, 1.0)
    T = T @ np.array([[0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1.0]])  # x -> z
    return T, (r, float(size[0]))


def mesh_primitives(arm: Arm, visuals: dict, ros: str, folder: str, skip: set,
                    max_boxes: dict, keep: dict | None = None,
                    coaxial: frozenset = frozenset()) -> tuple[list, dict, list]:
    """Boxes fitted to each URDF link mesh, as (mark, pose in the mark's frame, size, name),
    per body the vertices (in the mark's frame) for the coverage report, and the viewer's
    meshes (mark, pose in the mark's frame, public URL pinned to the mirror's commit) of the
    COLLADA ones (the ECM's STL meshes are named by tools/ecm_meshes.py, in their own file).
    The bodies named in ``coaxial`` (a link that turns about its own joint axis, the mark
    frame's z, with a mesh round about it) get cylinders on that axis instead (fitted in the
    mark's frame, so that the turn changes none of their distances; posed with the mesh
    pose's orientation, a turn about that axis, as the boxes are)."""
    prims, clouds, meshes = [], {}, []
    head = git_head(ros)
    for link, (fname, xyz, rpy_) in visuals.items():
        name = link.replace("${prefix}", "")
        name = {"psm_base_link": "rcm"}.get(name, name)
        if name in skip or name not in arm.marks:
            continue
        V = mesh_vertices(git_show(ros, f"dvrk_model/meshes/{folder}/{fname}"), fname)
        if keep and name in keep:                  # a part of the mesh (the rest: our own)
            V = V[keep[name](V)]
        vis = tr(xyz) @ rpy(rpy_)
        clouds[name] = V @ vis[:3, :3].T + vis[:3, 3]
        if fname.lower().endswith(".dae"):
            data = git_show(ros, f"dvrk_model/meshes/{folder}/{fname}")
            meshes.append((name, vis @ np.linalg.inv(collada_frame(data)),
                           f"{RAW}/{head}/dvrk_model/meshes/{folder}/{fname}"))
        if name in coaxial:             # the mesh pose's orientation: a turn about z
            assert abs(abs(vis[2, 2]) - 1.0) < 1e-12, name
            R = np.eye(4)
            R[:3, :3] = vis[:3, :3]
            for k, (c, (r, L)) in enumerate(fit_boxes(clouds[name], max_boxes.get(name, 3),
                                                      coaxial=True)):
                prims.append((name, tr(c) @ R, ("cylinder", r, L), f"{name}_{k}"))
            continue
        for k, (c, size) in enumerate(fit_boxes(V, max_boxes.get(name, 3))):
            prims.append((name, vis @ tr(c), ("box", *size), f"{name}_{k}"))
    return prims, clouds, meshes


def suj_primitives(arm: Arm, suj: dict) -> list:
    """Setup links sized from the SUJ's DH lengths (no published meshes): the carriage on the
    column, a vertical cylinder on each revolute axis (coaxial, so turning the joint turns it
    about itself) and a box along each horizontal link."""
    rows = [r for r in suj["DH"]["links"]]
    active = [k for k, r in enumerate(rows) if r["mode"] == "active"]
    out = [("suj1", tr([0, 0, -0.06]), ("box", 0.10, 0.10, 0.16), "carriage")]
    for n, k in enumerate(active[1:], start=2):
        D = rows[k]["D"]
        if abs(D) > 1e-6:
            T, (r, L) = cylinder_along([0, 0, min(0.0, D) - 0.04], [0, 0, max(0.0, D) + 0.04], 0.05)
            out.append((f"suj{n}", T, ("cylinder", r, L), f"suj{n}_post"))
        if k + 1 < len(rows) and rows[k + 1]["mode"] == "active":
            T, size = box_along([0, 0, D], [rows[k + 1]["A"], 0, D], 0.09, 0.08, extend=0.05)
            out.append((f"suj{n}", T, ("box", *size), f"suj{n}_arm"))
    return out


def as_prim(kind: tuple, T: np.ndarray, name: str) -> dict:
    if kind[0] == "box":
        return {"type": "box", "htm": T.tolist(), "width": float(kind[1]),
                "depth": float(kind[2]), "height": float(kind[3]), "name": name}
    return {"type": "cylinder", "htm": T.tolist(), "radius": float(kind[1]),
            "height": float(kind[2]), "name": name}


def instrument_primitives(psm: bool) -> list:
    """The instrument, from its published dimensions: an 8 mm EndoWrist shaft (radius 4.2 mm)
    from the housing to the wrist (the roll row's D, 0.467 m; on the roll link: it turns about
    its own axis), the wrist's 9.1 mm link and the jaws; for the ECM the endoscope (radius
    6 mm, the roll row's D, 0.3829 m)."""
    if not psm:
        T, (r, L) = cylinder_along([0, 0, 0.02], [0, 0, 0.3829], 0.006)
        return [("_roll_link", T, ("cylinder", r, L), "endoscope")]
    T, (r, L) = cylinder_along([0, 0, 0.06], [0, 0, 0.467 - 0.016], 0.0042)
    Tw, (rw, Lw) = cylinder_along([-0.016, 0, 0], [0.0091 + 0.002, 0, 0], 0.0042)
    Tj, sj = box_along([0, -0.002, 0], [0, 0.016, 0], 0.006, 0.004, up=(0, 0, 1.0))
    return [("tool_roll", T, ("cylinder", r, L), "shaft"),
            ("tool_wrist_pitch", Tw, ("cylinder", rw, Lw), "wrist"),
            ("tool_wrist_yaw", Tj, ("box", *sj), "jaws")]


def arm_data(name: str, arm: Arm, prims: list, limits: dict, q0_setup: list,
             q0_arm: dict, speeds: dict, jaw: list | None, meshes: list = ()) -> dict:
    """One arm's entry of the data file, in the loader's layout (standard DH); ``meshes``
    (mark, pose in the mark's frame, url) become the links' viewer meshes."""
    dh = standard_dh(arm)
    n = len(arm.types)
    # check the rewrite against the product at random configurations (couplings exact)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(-2, 2, n)
        for f, lead, r in arm.couplings:
            q[f] = r * q[lead]
        L, E = arm.frames(q)
        F = dh_frames(dh["rows"], arm.types, dh["htm_base_0"], q)
        for i in range(n):
            M = np.linalg.inv(dh["dh0"][i]) @ dh["links0"][i]
            assert np.abs(F[i] @ M - L[i]).max() < 1e-12
        assert np.abs(F[-1] @ dh["htm_n_eef"] - E).max() < 1e-12
    links = [{"primitives": [], "meshes": []} for _ in range(n)]
    for mark, T, kind, pname in prims:
        li, local = arm.marks[mark]
        M = np.linalg.inv(dh["dh0"][li]) @ dh["links0"][li] @ local @ T
        links[li]["primitives"].append(as_prim(kind, M, pname))
    for mark, T, url in meshes:
        li, local = arm.marks[mark]
        M = np.linalg.inv(dh["dh0"][li]) @ dh["links0"][li] @ local @ T
        links[li]["meshes"].append({"url": url, "htm": M.tolist(), "scale": 1.0})
    lim, vel, q0 = [], [], []
    lead_of = {f: (lead, r) for f, lead, r in arm.couplings}
    setup = iter(q0_setup)
    for i, (jn, role) in enumerate(zip(arm.names, arm.roles)):
        if role == "coupled":
            lead, r = lead_of[i]
            lo, hi = sorted(r * np.array(limits[arm.names[lead]]))
            lim.append([float(lo), float(hi)])
            vel.append(speeds[arm.names[lead]])
            q0.append(r * q0_arm[arm.names[lead]])
        else:
            key = jn if role == "active" else ("setup_P" if arm.types[i] == "P" else "setup_R")
            lim.append([float(v) for v in limits[key]])
            vel.append(speeds[key])
            q0.append(float(next(setup)) if role == "setup" else q0_arm[jn])
    s = max(i for i, r in enumerate(arm.roles) if r == "setup")
    shaft = arm.names.index("roll")
    Ms = np.linalg.inv(dh["dh0"][shaft]) @ dh["links0"][shaft]
    # the RCM: the arm's base origin, fixed in the last setup link; z along the shaft at q0
    Lq, _ = arm.frames(np.array(q0))
    li, loc = arm.marks["rcm"]
    B = Lq[li] @ loc
    zs = Lq[shaft][:3, 2]
    x = B[:3, 0] - (B[:3, 0] @ zs) * zs
    x /= np.linalg.norm(x)
    R = np.eye(4)
    R[:3, 0], R[:3, 1], R[:3, 2], R[:3, 3] = x, np.cross(zs, x), zs, B[:3, 3]
    Fq = dh_frames(dh["rows"], arm.types, dh["htm_base_0"], np.array(q0))
    instrument = {"shaft_link": shaft, "shaft_point": Ms[:3, 3].tolist(),
                  "shaft_axis": Ms[:3, 2].tolist(), "rcm_link": s,
                  "rcm_htm": (np.linalg.inv(Fq[s]) @ R).tolist()}
    if jaw is not None:
        instrument["jaw_limits"] = [float(jaw[0]), float(jaw[1])]
    return {
        "name": name, "joint_names": arm.names, "joint_types": "".join(arm.types),
        "dh": {k: dh["rows"][:, j].tolist() for j, k in enumerate(("theta", "d", "alpha", "a"))},
        "htm": np.eye(4).tolist(), "htm_base_0": dh["htm_base_0"].tolist(),
        "htm_n_eef": dh["htm_n_eef"].tolist(), "q0": [float(v) for v in q0],
        "joint_limits": lim, "velocity_limits": [float(v) for v in vel],
        "joint_roles": arm.roles,
        "couplings": [{"follower": f, "leader": lead, "ratio": r} for f, lead, r in arm.couplings],
        "chest_excluded": [], "self_excluded_pairs": [], "self_excluded_primitives": [],
        "links": links,
        "instrument": instrument,
    }


#: the chest: the column the four setup arms ride (between their axes, 56-67 mm clear of each;
#: its top below the lowest setup-arm hub over the column's range) and the base on the floor.
#: Not in the dVRK data (they publish no cart geometry): sized here.
CHEST = [("column", [0.0, -0.075, 0.0], [0.28, 0.28, 1.1]),
         ("base", [0.0, -0.15, -0.62], [0.70, 0.90, 0.16])]
SETUP_LIMITS = {"setup_P": [0.0, 0.4], "setup_R": [-np.pi, np.pi]}
SETUP_SPEEDS = {"setup_P": 0.2, "setup_R": 1.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--saw", default=os.environ.get("DVRK_SAW_GIT"),
                    help="git dir of jhu-dvrk/sawIntuitiveResearchKit (or DVRK_SAW_GIT)")
    ap.add_argument("--ros", default=os.environ.get("DVRK_ROS_GIT"),
                    help="git dir of jhu-dvrk/dvrk-ros (or DVRK_ROS_GIT)")
    ap.add_argument("--suj", default=os.environ.get("DVRK_SUJ_DIR"),
                    help="folder with suj-si-jhu.json and suj-si-simulated.json (or DVRK_SUJ_DIR)")
    ap.add_argument("--out", default=str(DST))
    args = ap.parse_args()
    if not (args.saw and args.ros and args.suj):
        ap.error("give --saw, --ros and --suj (or the DVRK_* environment variables)")
    saw, ros = args.saw, args.ros
    psm = jsonc(git_show(saw, "share/kinematic/PSM_Si.json").decode())["DH"]["joints"]
    ecm = jsonc(git_show(saw, "share/kinematic/ECM_Si.json").decode())["DH"]["links"]
    tool = jsonc(git_show(saw, "share/tool/LARGE_NEEDLE_DRIVER_420006.json").decode())
    sujs = {a["name"]: a for a in jsonc(Path(args.suj, "suj-si-jhu.json").read_text())["arms"]}
    sim = {a["name"]: a["simulated_position"]
           for a in jsonc(Path(args.suj, "suj-si-simulated.json").read_text())["arms"]}
    psm_x = git_show(ros, "dvrk_model/model/psm.base.urdf.xacro").decode()
    ecm_x = git_show(ros, "dvrk_model/model/ecm.urdf.xacro").decode()
    up, vp = xacro_joints(psm_x), xacro_visuals(psm_x)
    ue, ve = xacro_joints(ecm_x), xacro_visuals(ecm_x)

    psm_lim = {r["name"]: [r["qmin"], r["qmax"]] for r in psm + tool["DH"]["joints"]}
    psm_lim["pitch_front"] = psm_lim.pop("pitch")
    ecm_lim = {r["name"]: [r["qmin"], r["qmax"]] for r in ecm}
    ecm_lim["pitch_back"] = ecm_lim.pop("pitch")
    # joint speeds: the dVRK's joint-trajectory maxima (mtsIntuitiveResearchKitPSM/ECM):
    # PSM yaw, pitch 90 deg/s, insertion 0.2 m/s, the instrument's joints 3 x 360 deg/s;
    # ECM 30 deg/s and 60 mm/s
    d2r = np.pi / 180
    psm_v = {"yaw": 90 * d2r, "pitch_front": 90 * d2r, "insertion": 0.2,
             "roll": 1080 * d2r, "wrist_pitch": 1080 * d2r, "wrist_yaw": 1080 * d2r}
    ecm_v = {"yaw": 30 * d2r, "pitch_back": 30 * d2r, "insertion": 0.06, "roll": 30 * d2r}
    arms, closures, clouds_all = [], {}, {}
    for name in ("PSM1", "PSM2", "PSM3", "ECM"):
        is_psm = name != "ECM"
        if is_psm:
            arm, closures[name] = psm_arm(sujs[name], np.eye(4), psm, tool, up)
            prims, clouds, meshes = mesh_primitives(
                arm, vp, ros, "psm", {"tool_wrist_link", "tool_wrist_shaft_link"},
                {"outer_yaw_link": 3, "rcm": 5, "outer_insertion_link": 3},
                keep={"tool_main_link": lambda V: V[:, 2] < 0.02})
            q0_arm = {"yaw": 0.0, "pitch_front": 0.0, "insertion": 0.12, "roll": 0.0,
                      "wrist_pitch": 0.0, "wrist_yaw": 0.0}
            lim, spd, jaw = psm_lim, psm_v, (tool["jaw"]["qmin"], tool["jaw"]["qmax"])
        else:
            arm, closures[name] = ecm_arm(sujs[name], np.eye(4), ecm, ue)
            prims, clouds, meshes = mesh_primitives(arm, ve, ros, "ecm", {"_setup_link"}, {},
                                                    coaxial=frozenset({"_roll_link"}))
            q0_arm = {"yaw": 0.0, "pitch_back": 0.0, "insertion": 0.1, "roll": 0.0}
            lim, spd, jaw = ecm_lim, ecm_v, None
        prims = suj_primitives(arm, sujs[name]) + prims + instrument_primitives(is_psm)
        arms.append(arm_data(name, arm, prims, {**lim, **SETUP_LIMITS}, sim[name], q0_arm,
                             {**spd, **SETUP_SPEEDS}, jaw, meshes))
        clouds_all[name] = clouds
        report_coverage(name, prims, clouds)
    for entry in arms:
        mechanism_exclusions(entry)
    clear_start(arms)
    write(args.out, arms, closures, saw, ros)


def clear_start(entries: list, clearance: float = 0.04, self_clearance: float = 0.01,
                rounds: int = 4) -> None:
    """Pick each arm's yaw and pitch in q0 so that the cart at q0 has no arm-to-arm pair
    closer than ``clearance`` and no self pair that has rows closer than ``self_clearance``
    (d_safe): at the simulated setup the three RCMs are about 0.1-0.4 m apart and
    with yaw = pitch = 0 the PSMs' parallelograms overlap. Greedy over a grid, round the arms;
    among the (yaw, pitch) whose self pairs are clear, the smallest change that
    clears the other arms wins (``rounds`` times round the arms, the ECM first)."""
    from uaibot_davinci.robots.dvrk import arm_from_data
    arms = [arm_from_data(e, np.eye(4)) for e in entries]
    q0 = [a.q0.copy() for a in arms]

    def with_pitch(k, yaw, pitch):
        a, q = arms[k], q0[k].copy()
        q[a.active_joints[0]], q[a.active_joints[1]] = yaw, pitch
        for c in a.couplings:
            q[c.follower] = c.ratio * q[c.leader]
        return q

    def worst(k, q):
        return min(float(np.min(arms[k].compute_dist_arm(arms[j], q, q0[j]).dist, initial=1.0))
                   for j in range(len(arms)) if j != k)

    def self_clear(k, q):
        return float(np.min(arms[k].compute_dist_auto(q).dist, initial=1.0)) >= self_clearance

    grid = [(y, p) for y in np.linspace(-1.0, 1.0, 21) for p in np.linspace(-0.6, 0.6, 13)]
    grid.sort(key=lambda yp: np.hypot(*yp))
    ok = [[yp for yp in grid if self_clear(k, with_pitch(k, *yp))] for k in range(len(arms))]
    for k, a in enumerate(arms):
        if not ok[k]:
            r = a.compute_dist_auto(with_pitch(k, 0.0, 0.0))
            m = int(np.argmin(r.dist))
            raise RuntimeError(f"{a.name}: no (yaw, pitch) on the grid keeps the self pairs "
                               f">= {self_clearance} m; at 0, 0 "
                               f"link {r.link[m]} primitive {r.primitive[m]} - link "
                               f"{r.obstacle_link[m]} primitive {r.obstacle[m]}: "
                               f"{r.dist[m]:.4f} m")
    ok_first = [k == len(arms) - 1 for k in range(len(arms))]     # the ECM first
    for _ in range(rounds):
        for k in sorted(range(len(entries)), key=lambda k: -ok_first[k]):
            best = max(ok[k], key=lambda yp: (min(worst(k, with_pitch(k, *yp)), clearance),
                                              -np.hypot(*yp)))
            q0[k] = with_pitch(k, *best)
    for e, q in zip(entries, q0):
        e["q0"] = [float(v) for v in q]


def report_coverage(name: str, prims: list, clouds: dict) -> None:
    """Print, per fitted mesh, the share of its vertices inside its own boxes (in the URDF
    link frame) and the largest distance of a vertex outside them."""
    for body, V in clouds.items():
        inside = np.zeros(len(V), dtype=bool)
        out = np.full(len(V), np.inf)
        for mark, T, kind, pname in prims:
            if mark != body or not re.search(r"_\d+$", pname):
                continue                                 # only the primitives fitted to it
            L = (V - T[:3, 3]) @ T[:3, :3]
            if kind[0] == "box":
                excess = np.maximum(np.abs(L) - np.asarray(kind[1:]) / 2, 0.0)
            else:
                excess = np.maximum(np.stack([np.hypot(L[:, 0], L[:, 1]) - kind[1],
                                              np.abs(L[:, 2]) - kind[2] / 2], 1), 0.0)
            e = np.linalg.norm(excess, axis=1)
            inside |= e == 0
            out = np.minimum(out, e)
        print(f"  {name} {body}: {len(V)} vertices, {100 * inside.mean():.1f} % inside, "
              f"largest protrusion {1e3 * out.max():.1f} mm")


def point_depth(prim: dict, p: np.ndarray) -> float:
    """How deep the point ``p`` (3,), in the link frame, lies inside a box or cylinder of the
    data (``prim``, its ``htm`` in that frame): minus the point's signed distance, m."""
    T = np.asarray(prim["htm"], dtype=np.float64)
    loc = T[:3, :3].T @ (np.asarray(p, dtype=np.float64) - T[:3, 3])
    if prim["type"] == "box":
        e = np.abs(loc) - np.array([prim["width"], prim["depth"], prim["height"]]) / 2
    else:
        e = np.array([np.hypot(loc[0], loc[1]) - prim["radius"], abs(loc[2]) - prim["height"] / 2])
    return float(-(np.linalg.norm(np.maximum(e, 0.0)) + min(e.max(), 0.0)))


def pinned_points(entry: dict, F: np.ndarray, i: int, j: int, margin: float) -> dict:
    """The primitive pairs pinned together: a point fixed in both link i's and link j's
    frames (the axis of a joint of the closed loop the serial walk does not take) that lies
    at least ``margin`` inside a primitive of each: those two primitives touch at every
    configuration (a row could never be met). From the link frames F (B, n+1, 4, 4) at B
    sampled configurations: the points a (link i), b (link j) with F_i a = F_j b at every
    sample (least squares; a line when the two turn about one axis, every point of which is
    fixed in both). Returns {(primitive of i, primitive of j): entry} for every primitive
    pair of the two links that holds a point of that line (0.5 mm steps) >= ``margin`` deep
    in both, with its deepest such point (empty when there is none)."""
    Fi, Fj = F[:, i + 1], F[:, j + 1]
    A = np.concatenate([np.hstack([Fi[k, :3, :3], -Fj[k, :3, :3]]) for k in range(len(F))])
    y = np.concatenate([Fj[k, :3, 3] - Fi[k, :3, 3] for k in range(len(F))])
    x = np.linalg.lstsq(A, y, rcond=None)[0]
    if np.linalg.norm(A @ x - y) / np.sqrt(len(F)) > 1e-9:
        return {}                                       # no point is fixed in both
    _, sv, Vt = np.linalg.svd(A)
    line = Vt[-1] if sv[-1] < 1e-9 * sv[0] else np.zeros(6)
    prims = [entry["links"][i]["primitives"], entry["links"][j]["primitives"]]
    ts = np.linspace(-1.0, 1.0, 4001)                   # 0.5 mm steps along the axis
    A_, B_ = x[:3] + ts[:, None] * line[:3], x[3:] + ts[:, None] * line[3:]
    di = np.array([[point_depth(p, a) for p in prims[0]] for a in A_])     # (T, ki)
    dj = np.array([[point_depth(p, b) for p in prims[1]] for b in B_])     # (T, kj)
    out = {}
    for ki in range(di.shape[1]):
        for kj in range(dj.shape[1]):
            both = np.minimum(di[:, ki], dj[:, kj])
            t = int(np.argmax(both))
            if both[t] >= margin:
                out[(ki, kj)] = {"links": [i, j], "primitives": [ki, kj], "kind": "pinned",
                                 "point": A_[t].tolist(), "point_other": B_[t].tolist(),
                                 "depth_m": float(both[t])}
    return out


def contact_sweep(arm, i: int, j: int, ia: list, ib: list, step: float = 1e-3) -> dict | None:
    """Links i and j in contact at every configuration, certified, when their relative pose
    is a pure translation driven by one joint (the joints between them all followers of one
    leader, the relative rotation constant: the parallelogram's bars): over the leader's
    range on a grid of ``step``, the deepest of their primitive pairs' overlaps is at least
    ``depth`` everywhere; the signed distance of two convex bodies changes by at most their
    relative translation, which moves at most ``speed`` x step between grid points, so
    ``depth > speed x step / 2`` proves the overlap in between too. None when not so."""
    from uaibot_davinci.collision import distance_pairs
    lead = {c.follower: c.leader for c in arm.couplings}
    leaders = {lead.get(k) for k in range(i + 1, j + 1)}
    if len(leaders) != 1 or None in leaders:
        return None
    k = leaders.pop()
    lo, hi = arm.joint_limits[k]
    grid = np.linspace(lo, hi, int(np.ceil((hi - lo) / step)) + 1)
    Q = np.tile(arm.q0, (len(grid), 1))
    Q[:, k] = grid
    for c in arm.couplings:
        Q[:, c.follower] = c.ratio * Q[:, c.leader]
    F = arm.frames(Q)
    rel = np.linalg.inv(F[:, i + 1]) @ F[:, j + 1]
    if np.abs(rel[:, :3, :3] - rel[0, :3, :3]).max() > 1e-12:
        return None
    h = float(grid[1] - grid[0])
    speed = 1.01 * float(np.linalg.norm(np.diff(rel[:, :3, 3], axis=0), axis=1).max()) / h
    depth = -max(float(distance_pairs(p.take(ia), p.take(ib), tol=1e-10).dist.min())
                 for p in (arm.primitive_arrays(q) for q in Q))
    if depth <= speed * h / 2:
        return None
    return {"links": [i, j], "kind": "contact", "leader": int(k), "depth_m": depth,
            "speed_m_per_rad": speed, "step_rad": h}


def clear_sweep(arm, types: str, i: int, j: int, ia: list, ib: list, d_safe: float,
                step: float = 2.5e-4) -> dict | None:
    """Links i and j never closer than ``d_safe``, certified, when the joints between them
    are one prismatic joint and revolute joints about the line it slides along, and link
    j's primitives are cylinders on that line (the instrument's shaft in the insertion
    link): the turns do not change any distance, so the distance is a function of the
    slide alone; on a grid of ``step`` over its whole range the closest pair is at least
    ``d_safe + step / 2`` (a slide by s moves every point by s, and a signed distance
    changes by at most that). None when not so."""
    from uaibot_davinci.collision import CYLINDER, distance_pairs
    between = list(range(i + 1, j + 1))                 # joint r turns about frames[r]'s z
    prism = [k for k in between if types[k] == "P"]
    if len(prism) != 1 or len(between) < 2:
        return None
    k = prism[0]
    q = arm.q0.copy()
    F = arm.frames(q)
    line_p, line_u = F[k][:3, 3], F[k][:3, 2]                      # the slide's line
    P = arm.primitive_arrays(q)

    def on_line(p, u):
        w = p - line_p
        return abs(abs(u @ line_u) - 1) < 1e-12 and np.linalg.norm(w - (w @ line_u) * line_u) < 1e-9

    if not all(on_line(F[r][:3, 3], F[r][:3, 2]) for r in between if r != k):
        return None
    if not all(P.kind[b] == CYLINDER and on_line(P.pos[b], P.rot[b][:, 2]) for b in set(ib)):
        return None
    lo, hi = arm.joint_limits[k]
    grid = np.linspace(lo, hi, int(np.ceil((hi - lo) / step)) + 1)
    Q = np.tile(arm.q0, (len(grid), 1))
    Q[:, k] = grid
    low = min(float(distance_pairs(p.take(ia), p.take(ib), tol=1e-10).dist.min())
              for p in (arm.primitive_arrays(x) for x in Q))
    h = float(grid[1] - grid[0])
    if low < d_safe + h / 2:
        return None
    return {"links": [i, j], "kind": "clear", "joint": int(k), "min_m": low, "step_m": h}


#: The self pairs left without rows that are NOT by construction ("open"), by joint name
#: (the link after that joint; "setup" is the last setup link), with why. The boxes are
#: fitted to the Classic PSM / ECM meshes (no Si meshes are published), whose links sweep
#: into each other over the Si's wider pitch range (-1.265 to 1.301 rad against the Classic
#: URDF's +-0.785) at the steep pitches a port placement uses (PSM -0.9 to -1.25 rad, ECM
#: about -1.1). Measured on the published triangles (coal), not the boxes: there the meshes
#: themselves intersect or come closer than d_safe, so a row would forbid the placement
#: (the default laparoscopy scene places PSM1 at pitch -1.213, where its base intersects the
#: back link and both bars). A faithful Si self-collision model needs Si link geometry.
OPEN_PAIRS = {
    "PSM": {("setup", "pitch_bottom"): "the base against the bottom bar at steep negative "
                                       "pitch: the Classic meshes 2.6 mm apart at pitch "
                                       "-1.0, intersecting at -1.2",
            ("setup", "pitch_back"): "the base against the back pitch link at steep negative "
                                     "pitch: the Classic meshes intersect from pitch -1.0 "
                                     "(yaw -1, 0 or 0.78)",
            ("setup", "pitch_top"): "the base against the top bar at steep negative pitch: "
                                    "the Classic meshes intersect from pitch -1.0 (yaw -1, "
                                    "0 or 0.78), 3.8 mm apart at -0.8 (yaw -1)",
            ("yaw", "pitch_bottom"): "the yaw link against the bottom bar at steep negative "
                                     "pitch: the Classic meshes intersect below pitch -1.22 "
                                     "and are >= 10 mm apart only above -1.07",
            ("yaw", "pitch_top"): "the yaw link against the top bar at steep negative pitch: "
                                  "the Classic meshes intersect at pitch -1.265 and are >= "
                                  "10 mm apart only above -1.17",
            ("pitch_front", "pitch_back"): "the front and back pitch links (parallel, 90 mm "
                                           "apart) crossing at steep negative pitch: the "
                                           "Classic meshes intersect below pitch -1.12 and "
                                           "are >= 10 mm apart only above -0.97"},
    "ECM": {("yaw", "pitch_bar"): "the yaw link against the bar at steep negative pitch (the "
                                  "fitted boxes overlap, 2.9 mm inside at the default "
                                  "laparoscopy scene's placement, pitch -1.073; the meshes "
                                  "stay 28 mm apart there, so a finer fit would let it have "
                                  "rows)",
            ("pitch_bar", "insertion"): "the bar against the insertion stage at steep "
                                        "negative pitch: the meshes 7.0 mm apart at the "
                                        "default laparoscopy scene's placement (pitch "
                                        "-1.073, insertion 0.039 m)"},
}


def mechanism_exclusions(entry: dict, samples: int = 400, margin: float = 0.001,
                         d_safe: float = 0.01) -> None:
    """Fill an arm entry's exclusions. Chest: the carriage (link 0, primitive 0) slides
    along the column's face and the first post (link 1, primitive 0) is coaxial with joint
    1 (both keep their distance to the column, chest primitive 0, over the whole range).
    Self (``entry["self_exclusions"]`` says why each is left out), over random
    configurations of every joint over its whole range, for the link pairs two or more
    apart from the last setup link on: a whole link pair is excluded when every one of its
    primitive pairs keeps its distance ("constant"), when the two links are pinned together
    by a joint of the closed loop (:func:`pinned_points`, "pinned": the primitives that hold
    a pivot touch at every configuration), when a pure translation driven by one joint keeps
    them overlapping over its whole range (:func:`contact_sweep`, "contact"), or when they
    are never closer than ``d_safe`` (:func:`clear_sweep`, "clear"); the pairs of
    :data:`OPEN_PAIRS` are excluded without such a proof ("open", with the reason and their
    distance range). Else single primitive pairs that keep their distance are
    ("primitives" in the entry, "constant": the ECM's rod and endoscope in the front link's
    guide; written ``self_excluded_primitives``, the whole pairs ``self_excluded_pairs``);
    every other primitive pair gets its rows, and none of them is below ``d_safe`` at every
    sample (checked: a row could be met)."""
    from uaibot_davinci.collision import distance_pairs      # the library's own distances
    from uaibot_davinci.robots.dvrk import arm_from_data
    entry["chest_excluded"] = [[0, 0, 0], [1, 0, 0]]
    entry["self_excluded_pairs"], entry["self_exclusions"] = [], []
    entry["self_excluded_primitives"] = []
    arm = arm_from_data(entry, np.eye(4))
    s = int(arm.setup_joints.max())
    names = ["setup" if k == s else n for k, n in enumerate(entry["joint_names"])]
    open_pairs = OPEN_PAIRS["ECM" if entry["name"] == "ECM" else "PSM"]
    rng = np.random.default_rng(22)
    lim = arm.joint_limits
    Q = rng.uniform(lim[:, 0], lim[:, 1], (samples, arm.n))
    Q[0] = arm.q0
    for c in arm.couplings:
        Q[:, c.follower] = c.ratio * Q[:, c.leader]
    F = arm.frames(Q)
    L = np.asarray(arm.primitive_link)
    K = np.asarray(arm.primitive_index_in_link)
    P = [arm.primitive_arrays(q) for q in Q]
    out = []
    for i in range(s, arm.n):
        for j in range(i + 2, arm.n):
            ia = [a for a in range(len(L)) for b in range(len(L)) if L[a] == i and L[b] == j]
            ib = [b for a in range(len(L)) for b in range(len(L)) if L[a] == i and L[b] == j]
            if not ia:
                continue
            D = np.array([distance_pairs(p.take(ia), p.take(ib), tol=1e-10).dist for p in P])
            still = np.ptp(D, axis=0) < 1e-9
            if still.all():
                out.append({"links": [i, j], "kind": "constant"})
                continue
            pins = pinned_points(entry, F, i, j, margin)
            if pins:                                      # the deepest pinned pair
                pin = dict(max(pins.values(), key=lambda e: e["depth_m"]))
                pin["pinned"] = pin.pop("primitives")
                out.append(pin)
            elif (D.min(axis=1) < 0).all() and (swept := contact_sweep(arm, i, j, ia, ib)):
                out.append(swept)
            elif (swept := clear_sweep(arm, entry["joint_types"], i, j, ia, ib, d_safe)):
                out.append(swept)
            elif (names[i], names[j]) in open_pairs:
                out.append({"links": [i, j], "kind": "open",
                            "reason": open_pairs[(names[i], names[j])],
                            "min_m": float(D.min()), "max_m": float(D.min(axis=1).max())})
            else:
                for c, (a, b) in enumerate(zip(ia, ib)):
                    if still[c]:
                        out.append({"links": [i, j], "primitives": [int(K[a]), int(K[b])],
                                    "kind": "constant", "distance_m": float(D[0, c])})
                    else:
                        assert not (D[:, c] < d_safe).all(), (entry["name"], i, j, K[a], K[b])
    assert sum(e["kind"] == "open" for e in out) == len(open_pairs), entry["name"]
    entry["self_exclusions"] = out
    entry["self_excluded_pairs"] = [e["links"] for e in out if "primitives" not in e]
    entry["self_excluded_primitives"] = [[e["links"][0], e["primitives"][0], e["links"][1],
                                          e["primitives"][1]] for e in out if "primitives" in e]


def write(out: str, arms: list, closures: dict, saw: str, ros: str) -> None:
    chest = {"name": "chest", "htm": np.eye(4).tolist(), "meshes": [],
             "primitives": [as_prim(("box", *size), tr(c), n) for n, c, size in CHEST]}
    data = {
        "model": "da Vinci Si patient-side cart after the dVRK (3 PSMs with the large needle "
                 "driver 420006, 1 ECM, on the Si setup joints)",
        "provenance": {
            "kinematics": "jhu-dvrk/sawIntuitiveResearchKit share/kinematic/PSM_Si.json, "
                          "ECM_Si.json, share/tool/LARGE_NEEDLE_DRIVER_420006.json (commit "
                          f"{git_head(saw)}); setup joints: suj-si-jhu.json (DH, "
                          "world_origin_to_SUJ, SUJ_tip_to_tool_origin) and "
                          "suj-si-simulated.json (simulated_position = q0 of the setup joints)",
            "parallelogram": "jhu-dvrk/dvrk-ros dvrk_model/model/psm.base.urdf.xacro and "
                             f"ecm.urdf.xacro (commit {git_head(ros)}): pivot positions and "
                             "mimic ratios; each loop's bar offset set to exactly -b (b: the "
                             "first pivot in the pitch frame) so the loop closes for every pitch",
            "closure": closures,
            "collision": "boxes fitted (tools/build_dvrk_data.py fit_boxes; the ECM's roll "
                         "link: cylinders on the roll axis, its mesh being round about it) "
                         "to the vertices of the dvrk-ros link meshes (Classic PSM / ECM; no Si meshes are "
                         "published) in each URDF visual frame; setup links, instrument "
                         "shaft, wrist, jaws, endoscope and the chest sized from published "
                         "dimensions (SUJ DH lengths, 8 mm EndoWrist); no mesh is shipped",
            "limits": "joint limits: qmin/qmax of the dVRK files (coupled joints: ratio x the "
                      "pitch's); setup joints have none in the data: chosen [0, 0.4] m "
                      "(column) and [-pi, pi] rad; speeds: the dVRK's joint-trajectory "
                      "v_max (PSM 90 deg/s, 0.2 m/s, instrument 1080 deg/s; ECM 30 deg/s, "
                      "60 mm/s), setup joints chosen 1 rad/s and 0.2 m/s",
            "q0": "setup joints: simulated_position; arm: insertion 0.12 m (PSM) / 0.10 m "
                  "(ECM), instrument joints 0, each arm's yaw and pitch "
                  "the smallest on a grid (tools/build_dvrk_data.py clear_start) that keeps "
                  "every arm-to-arm pair >= 40 mm apart (at 0 the PSMs' parallelograms "
                  "overlap) and every self pair that has rows >= d_safe (10 mm)",
            "exclusions": "by construction, with named exceptions "
                          "(tools/build_dvrk_data.py mechanism_exclusions; each arm's "
                          "self_exclusions says why, tests/robots/test_dvrk_exclusions.py "
                          "proves it): a whole self pair of links (two or more apart) is "
                          "left without rows when every primitive pair keeps its distance "
                          "(constant), when a point fixed in both links (a pivot of the "
                          "closed loop the serial walk does not take) lies >= 1 mm inside a "
                          "primitive of each (pinned: the links touch at every "
                          "configuration), when a pure translation driven by one joint keeps "
                          "them overlapping over its whole range, certified on a grid with "
                          "the bound on how far the translation moves between grid points "
                          "(contact: the parallelogram's top and bottom bars), or when they "
                          "are never within d_safe, certified the same way (clear: the shaft "
                          "in the insertion link); single primitive pairs "
                          "(self_excluded_primitives) when they keep their distance "
                          "(constant: the ECM's rod and endoscope, cylinders on the roll "
                          "axis, in the front link's guide; the other primitive pairs of "
                          "those links have rows). Excluded without such a proof (open, each "
                          "with its reason in self_exclusions): the PSM base against the back "
                          "pitch link, the bottom and the top bar, the PSM yaw link against "
                          "the bottom and the top bar, its front against its back pitch "
                          "link, the ECM's yaw link against its bar and the bar against its "
                          "insertion stage: the Classic "
                          "meshes the boxes are fitted to intersect or come closer than "
                          "d_safe over the Si's wider pitch range, at the steep pitches a "
                          "port placement uses (a row would forbid it; for the ECM's yaw "
                          "link and bar only the coarse boxes do, the meshes stay 28 mm "
                          "apart). Every other pair has "
                          "rows; chest: the carriage and first post keep a constant distance "
                          "to the column; arm to arm: none",
        },
        "units": "metres, radians",
        "dh_convention": "standard DH: T_i = Rz(theta_i [+q_i]) Tz(d_i [+q_i]) Rx(alpha_i) Tx(a_i)",
        "meshes": "the PSM links' COLLADA meshes of jhu-dvrk/dvrk-ros dvrk_model/meshes/psm by "
                  f"public URL pinned to commit {git_head(ros)} (not shipped; poses: the "
                  "URDF visual frames, composed with the inverse of each file's up-axis / "
                  "node map, tools/build_dvrk_data.py collada_frame); the ECM's STL meshes, "
                  "by the same commit, are in dvrk_ecm_meshes.json (tools/ecm_meshes.py)",
        "arm_pairs_excluded": [],
        "arms": arms,
        "chest": chest,
    }
    Path(out).write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {out} ({Path(out).stat().st_size} bytes)")


if __name__ == "__main__":
    main()
