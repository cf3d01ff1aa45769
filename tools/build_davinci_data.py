"""Regenerate ``uaibot_davinci/robots/data/davinci_si.json`` from the reference model.

Development tool, not used at run time. The reference file
(``../shared/reference/davinci_uaibot.json``) holds the upstream ``uaibot`` 1.2.7 da Vinci as
numbers; this script keeps only the model (no test vectors), in the layout the loader reads:

- DH parameters as the *effective* offsets the upstream FK uses: upstream ignores the stored
  theta of revolute joints and the stored d of prismatic joints (arm index 0 joint 9 has
  d = 0.03, arm index 3 joint 8 has d = 0.069), so those offsets are written as 0.
- joint roles: upstream's passive joints split into setup joints (positioned by staff) and
  coupled joints (the parallelogram: they follow the second active joint, thesis 3.12-3.17).
- collision primitives and meshes per link, relative to the link frame world_T_dh[link].
- the chest: upstream has meshes only; its collision boxes are the thesis scene's five
  stat_parts, written relative to the cart frame (identity in the reference).

Usage: python tools/build_davinci_data.py [path/to/davinci_uaibot.json]
"""

import json
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
SRC = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared/reference/davinci_uaibot.json"
DST = ROOT / "uaibot_davinci/robots/data/davinci_si.json"


def prim(p):
    out = {"type": p["type"].lower(), "htm": p["htm_link"] if "htm_link" in p else p["htm"]}
    if out["type"] == "box":
        out.update(width=p["width"], depth=p["depth"], height=p["height"])
    elif out["type"] == "cylinder":
        out.update(radius=p["radius"], height=p["height"])
    else:
        out.update(radius=p["radius"])
    if "name" in p:
        out["name"] = p["name"]
    return out


def main():
    ref = json.loads(SRC.read_text())
    passive = ref["arms_passive_joints_from_code_comments"]
    arms = []
    for arm in ref["arms"]:
        n = arm["n_joints"]
        key = "arm1 (index 0, 10 joints)" if n == 10 else "arm2/arm3/arm4 (index 1..3, 9 joints)"
        act = passive[key]["active_0based"]
        pas = passive[key]["passive_0based"]
        leader = act[1]  # the second active joint drives the parallelogram
        coupled = [j for j in pas if j > leader]
        roles = ["active" if j in act else ("coupled" if j in coupled else "setup") for j in range(n)]
        dh = arm["dh"]
        theta = [0.0 if r["joint_type"] == 0 else r["theta"] for r in dh]
        d = [0.0 if r["joint_type"] == 1 else r["d"] for r in dh]
        # exclusions by construction only (robots/exclusions.py, tests/test_exclusions.py):
        # [link, primitive, chest primitive] pairs whose distance cannot change over the
        # whole joint range. The thesis left out of the chest rows the first link and the
        # third primitive of the second link (they touch the tower at the start pose); of
        # these only the pairs with the tower (chest primitive 4) that joint 0 slides
        # parallel to its faces keep a constant distance: every arm's column box (link 0,
        # primitive 0; 27.6-42.2 mm inside the tower by design), the column cylinder of arms
        # 0 and 3 (link 0, primitive 1: 5.0 and 12.8 mm) and arm 0's cylinder on joint 1's
        # axis (link 1, primitive 1: 5.0 mm, turned about its own axis). The others move
        # (arm 0's link 1 primitive 2 reaches 160 mm into the tower; every pair with the
        # feet and the cable rest changes by 14-79 cm) and get rows.
        # joint speed limits (rad/s, m/s): the active joints after the dVRK PSM's (outer yaw
        # and pitch 1 rad/s, insertion 0.2 m/s; the parallelogram's coupled joints move with
        # the pitch); the setup joints, passive and braked on the real robot but driven in
        # the thesis's experiment, get the same 1 rad/s and 0.2 m/s
        velocity_limits = [0.2 if t == "P" else 1.0 for t in arm["joint_types"]]
        chest_excluded = {0: [[0, 0, 4], [0, 1, 4], [1, 1, 4]], 1: [[0, 0, 4]], 2: [[0, 0, 4]],
                          3: [[0, 0, 4], [0, 1, 4]]}[arm["index"]]
        arms.append({
            "name": f"arm{arm['index']}",
            "upstream_name": arm["name"],
            "joint_types": arm["joint_types"],
            "dh": {"theta": theta, "d": d, "alpha": [r["alpha"] for r in dh], "a": [r["a"] for r in dh]},
            "htm": arm["htm"],
            "htm_base_0": arm["htm_base_0"],
            "htm_n_eef": arm["htm_n_eef"],
            "q0": arm["q0"],
            "joint_limits": arm["joint_limits"],
            "velocity_limits": velocity_limits,
            "joint_roles": roles,
            "couplings": [{"follower": j, "leader": leader, "ratio": 1.0} for j in coupled],
            "chest_excluded": chest_excluded,
            "self_excluded_pairs": [],
            "links": [
                {"primitives": [prim(p) for p in arm["collision_primitives"][i]],
                 "meshes": [{"url": m["url"], "scale": m["scale"], "htm": m["htm_link"]} for m in arm["meshes"][i]]}
                for i in range(n)
            ],
        })
    chest = ref["chest"]
    data = {
        "model": "da Vinci Si patient-side cart",
        # arm-to-arm pairs that touch by design, left out of the rows of that pair of arms:
        # [arm, link, primitive, other arm, other link, other primitive]. The column boxes
        # (link 0, primitive 0) of neighbouring arms: 3.4 mm into each other for arms 0-1,
        # 5.0 mm for 1-3, 2.4 mm and 3.4 mm apart for 0-2 and 2-3 at q0 (compute_dist_arm);
        # each rides only its arm's joint 0, all vertical, so they only slide past each other
        # and never come closer than that. Every other pair of the first links moves and is
        # farther (the column boxes of arms 1-2 and 0-3: >= 138 and 108 mm) and gets rows.
        "arm_pairs_excluded": [[0, 0, 0, 1, 0, 0], [0, 0, 0, 2, 0, 0], [1, 0, 0, 3, 0, 0],
                               [2, 0, 0, 3, 0, 0]],
        "provenance": (
            "Numbers of the upstream uaibot 1.2.7 model (Robot.create_davinci), exported to "
            "shared/reference/davinci_uaibot.json and converted by tools/build_davinci_data.py. "
            "Chest collision boxes: the thesis scene's stat_parts (upstream has none). "
            "DH offsets are the effective ones of the upstream FK (stored theta of revolute and "
            "stored d of prismatic joints are ignored upstream, so they are 0 here)."
        ),
        "units": "metres, radians",
        "dh_convention": "standard DH: T_i = Rz(theta_i [+q_i]) Tz(d_i [+q_i]) Rx(alpha_i) Tx(a_i)",
        "arms": arms,
        "chest": {
            "name": "chest",
            "htm": chest["htm"],
            "primitives": [prim(p) for p in ref["thesis_scene"]["stat_parts"]],
            "meshes": [{"url": m["url"], "scale": m["scale"], "htm": m["htm"]} for m in chest["meshes"]],
        },
    }
    DST.parent.mkdir(parents=True, exist_ok=True)
    DST.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {DST} ({DST.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
