"""Build ``uaibot_davinci/robots/data/dvrk_ecm_meshes.json``: the dVRK ECM links' viewer meshes.

Development tool, not used at run time. ``tools/build_dvrk_data.py`` names the PSM links'
COLLADA meshes as viewer meshes and leaves the ECM's (STL) out; this tool names the ECM's,
by the same rules and with that tool's own functions (the same chain, the same frames): each
ECM link whose boxes the build fits to a dvrk-ros mesh (the URDF visuals of
``dvrk_model/model/ecm.urdf.xacro`` but ``_setup_link``, the Classic ECM's mount that the Si
setup joints replace) gets that mesh by public raw URL pinned to the mirror's commit, its pose
the URDF visual origin (xyz, rpy) moved from the URDF link frame to the link's DH frame, scale
1 (the files are in metres). STL has no up axis or node transform, so unlike a COLLADA file's
pose nothing is composed with it: the boxes fitted to the raw vertices in the visual frame
have the mesh pose's orientation.

The output maps each ECM link by its joint name (``joint_names[i]`` of the data's ECM entry)
to its mesh list, in the layout of ``links[i]["meshes"]``; ``robots/dvrk.py`` fills it into
the ECM links whose lists are empty. Usage (inputs as for build_dvrk_data.py)::

    python tools/ecm_meshes.py --saw SAW.git --ros DVRK_ROS.git --suj REFERENCE_DIR [--print]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import build_dvrk_data as b  # noqa: E402  (the build tool beside this file)

DST = b.ROOT / "uaibot_davinci/robots/data/dvrk_ecm_meshes.json"
SKIP = {"_setup_link"}


def ecm_mesh_entries(saw: str, ros: str, suj: str) -> dict[str, list[dict]]:
    """ECM joint name -> the link's viewer meshes ``[{"url", "htm" (4x4 in the link's DH
    frame), "scale"}]``, for each link with a published STL visual."""
    ecm = b.jsonc(b.git_show(saw, "share/kinematic/ECM_Si.json").decode())["DH"]["links"]
    sujs = {a["name"]: a for a in b.jsonc(Path(suj, "suj-si-jhu.json").read_text())["arms"]}
    text = b.git_show(ros, "dvrk_model/model/ecm.urdf.xacro").decode()
    arm, _ = b.ecm_arm(sujs["ECM"], np.eye(4), ecm, b.xacro_joints(text))
    dh = b.standard_dh(arm)
    head = b.git_head(ros)
    out: dict[str, list[dict]] = {}
    for link, (fname, xyz, rpy_) in b.xacro_visuals(text).items():
        name = link.replace("${prefix}", "")
        if name in SKIP or name not in arm.marks or not fname.lower().endswith(".stl"):
            continue
        li, local = arm.marks[name]
        M = np.linalg.inv(dh["dh0"][li]) @ dh["links0"][li] @ local @ b.tr(xyz) @ b.rpy(rpy_)
        out.setdefault(arm.names[li], []).append(
            {"url": f"{b.RAW}/{head}/dvrk_model/meshes/ecm/{fname}", "htm": M.tolist(), "scale": 1.0})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--saw", default=os.environ.get("DVRK_SAW_GIT"),
                    help="git dir of jhu-dvrk/sawIntuitiveResearchKit (or DVRK_SAW_GIT)")
    ap.add_argument("--ros", default=os.environ.get("DVRK_ROS_GIT"),
                    help="git dir of jhu-dvrk/dvrk-ros (or DVRK_ROS_GIT)")
    ap.add_argument("--suj", default=os.environ.get("DVRK_SUJ_DIR"),
                    help="folder with suj-si-jhu.json (or DVRK_SUJ_DIR)")
    ap.add_argument("--out", default=str(DST))
    ap.add_argument("--print", action="store_true", help="print the entries, write nothing")
    args = ap.parse_args()
    if not (args.saw and args.ros and args.suj):
        ap.error("give --saw, --ros and --suj (or the DVRK_* environment variables)")
    meshes = ecm_mesh_entries(args.saw, args.ros, args.suj)
    data = {
        "provenance": "the ECM links' STL meshes of jhu-dvrk/dvrk-ros dvrk_model/meshes/ecm by "
                      f"public URL pinned to commit {b.git_head(args.ros)} (not shipped; poses: "
                      "the URDF visual frames of dvrk_model/model/ecm.urdf.xacro in each "
                      "link's DH frame; metres, scale 1), written by tools/ecm_meshes.py",
        "arms": {"ECM": meshes},
    }
    if args.print:
        print(json.dumps(data, indent=1))
        return
    Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out} ({Path(args.out).stat().st_size} bytes): "
          + ", ".join(f"{k}: {len(v)}" for k, v in meshes.items()))


if __name__ == "__main__":
    main()
