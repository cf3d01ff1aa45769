"""Check the dVRK ECM's own STL files against the library: development tool, not a test.

The library links the ECM's meshes by URL (``robots/data/dvrk_ecm_meshes.json``); the files
themselves are not on a test machine, so the suite checks the reader and the poses with
stand-ins (``tests/render/test_render_stl.py``). This tool reads the real files from a git dir
of jhu-dvrk/dvrk-ros and checks that ``read_stl`` gives trimesh's triangles and that every
vertex, placed by the library (link frame at q, then the mesh pose) at q0 and at random active
configurations, lies inside the union of the boxes fitted to its link (the roll link's: cylinders
on its axis; they carry a 2 mm margin; 1e-9 m of rounding allowed). Exit status 0 when all hold::

    python tools/check_ecm_meshes.py --ros /path/to/dvrk-ros.git [--configs 3]
"""

from __future__ import annotations

import argparse
import io
import re
import subprocess
import sys

import numpy as np
import trimesh

import uaibot_davinci as ud
from uaibot_davinci.render._meshes import read_stl


def ros_file(repo: str, url: str) -> bytes:
    """The bytes of the file a pinned raw URL names, from the dvrk-ros git dir ``repo``."""
    path = re.sub(r"^.*/[0-9a-f]{40}/", "", url)
    return subprocess.run(["git", f"--git-dir={repo}", "show", f"HEAD:{path}"], check=True,
                          capture_output=True).stdout


def configurations(arm, n: int, seed: int = 7) -> list[np.ndarray]:
    """q0 and n random active configurations with the couplings honoured."""
    rng = np.random.default_rng(seed)
    out = [arm.q0.copy()]
    act = arm.active_joints
    for _ in range(n):
        q = arm.q0.copy()
        q[act] = rng.uniform(arm.joint_limits[act, 0], arm.joint_limits[act, 1])
        for c in arm.couplings:
            q[c.follower] = c.ratio * q[c.leader]
        out.append(q)
    return out


def inside_fraction(arm, q: np.ndarray, li: int, ref, v: np.ndarray) -> float:
    """Share of the mesh vertices v (link li's mesh ref) inside the link's fitted boxes at q."""
    F = arm.frames(q[None])[0]
    H = arm.primitive_htm_from_frames(F[None])[0]
    T = F[li + 1] @ ref.htm
    W = v @ T[:3, :3].T + T[:3, 3]
    inside = np.zeros(len(W), dtype=bool)
    geo = arm.links[li]
    for j in np.flatnonzero(np.asarray(arm.primitive_link) == li):
        p = geo.primitives[int(arm.primitive_index_in_link[j])]
        if not isinstance(p, (ud.Box, ud.Cylinder)) or not re.search(r"_\d+$", p.name or ""):
            continue                    # only the boxes (roll link: cylinders) fitted to it
        L = (W - H[j][:3, 3]) @ H[j][:3, :3]
        if isinstance(p, ud.Box):
            half = np.array([p.width, p.depth, p.height]) / 2
            inside |= np.all(np.abs(L) <= half + 1e-9, axis=1)
        else:                           # a cylinder on its z axis
            inside |= ((np.hypot(L[:, 0], L[:, 1]) <= p.radius + 1e-9)
                       & (np.abs(L[:, 2]) <= p.height / 2 + 1e-9))
    return float(inside.mean())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ros", required=True, help="git dir of jhu-dvrk/dvrk-ros")
    ap.add_argument("--configs", type=int, default=3, help="random configurations besides q0")
    a = ap.parse_args(argv)
    arm = next(x for x in ud.create_davinci(model="dvrk").arms if x.name == "ECM")
    worst, checked = 1.0, 0
    for li, geo in enumerate(arm.links):
        for ref in geo.meshes:
            data = ros_file(a.ros, ref.url)
            v, f = read_stl(data)
            tm = trimesh.load(io.BytesIO(data), file_type="stl", process=False)
            same = np.array_equal(v[f], np.asarray(tm.triangles))
            for q in configurations(arm, a.configs):
                frac = inside_fraction(arm, q, li, ref, v)
                worst = min(worst, frac)
                checked += 1
            print(f"link {li} {ref.url.rsplit('/', 1)[-1]}: {len(v)} vertices, "
                  f"trimesh triangles equal: {same}, worst share inside its boxes {frac:.6f}")
            if not same:
                worst = -1.0
    print(f"{checked} placements checked, worst share inside {worst:.6f}")
    return 0 if worst == 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
