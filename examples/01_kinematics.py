"""Kinematics of the four da Vinci arms: FK, DH frames, Jacobians, batched FK, an animation.

Run:  python examples/01_kinematics.py [--out DIR]      (default DIR: out/examples/01_kinematics/)
Writes: DIR/kinematics.html (each arm in turn sweeps one joint; the DH frames of arm index 1
at its start pose are drawn as axes) and DIR/kinematics.json (the numbers printed below).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import uaibot_davinci as ud

NAME = "01_kinematics"


def parse_out() -> Path:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=f"out/examples/{NAME}", help="output folder")
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def main() -> None:
    out = parse_out()
    davinci = ud.create_davinci()                 # the cart at the world origin
    print(davinci)

    # --- one arm: forward kinematics and the DH frames ------------------------------------
    arm = davinci.arms[1]                         # the arm the thesis controls
    q = arm.q0.copy()                             # (n,) rad for revolute, m for prismatic joints
    T = arm.fkm(q)                                # (4, 4) end-effector pose, world frame
    frames = arm.fkm(q, axis="dh")                # (n, 4, 4): the frame after each joint
    print(f"\n{arm!r}: joint types {''.join('R' if r else 'P' for r in arm.revolute)}, "
          f"roles {arm.joint_roles}")
    print("end effector position (m):", np.round(T[:3, 3], 4))
    for i, F in enumerate(frames):
        print(f"  DH frame {i}: origin {np.round(F[:3, 3], 3)}  z axis {np.round(F[:3, 2], 3)}")

    # --- the geometric Jacobian, checked against finite differences ------------------------
    J = arm.jac_geo(q)                            # (6, n): [linear (m/rad); angular] world frame
    eps = 1e-6
    J_fd = np.zeros((3, arm.n))
    for k in range(arm.n):                        # central differences of the eef position
        dq = np.zeros(arm.n)
        dq[k] = eps
        J_fd[:, k] = (arm.fkm(q + dq)[:3, 3] - arm.fkm(q - dq)[:3, 3]) / (2 * eps)
    err = np.abs(J[:3] - J_fd).max()
    print(f"\nJacobian (6, {arm.n}); linear part vs finite differences: max error {err:.2e}")

    # --- batched FK: many configurations in one call, no Python loop ----------------------
    rng = np.random.default_rng(0)
    lo, hi = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    Qs = rng.uniform(lo, hi, (2000, arm.n))       # (B, n)
    Ts = arm.fkm(Qs)                              # (B, 4, 4)
    reach = np.linalg.norm(Ts[:, :3, 3] - arm.htm_base[:3, 3], axis=1)
    print(f"batched FK of {len(Qs)} configurations: distance base -> eef "
          f"{reach.min():.3f} .. {reach.max():.3f} m")

    # --- animation: each arm in turn sweeps one of its active joints ---------------------
    sim = ud.Simulation([davinci], title="da Vinci Si: each arm sweeps an active joint")
    for F in frames:                              # DH frames of arm 1 at q0 (static axes)
        sim.add(ud.Frame(F, size=0.06))
    t, swept = 0.0, {}
    for a in davinci.arms:
        j = int(a.active_joints[0])              # the first driven joint of this arm
        # +-60 degrees around q0 and back (a sine), kept inside the joint's limits
        values = a.q0[j] + np.deg2rad(60) * np.sin(np.linspace(0, 2 * np.pi, 60))
        values = np.clip(values, *a.joint_limits[j])
        for v in values:
            qa = a.q0.copy()
            qa[j] = v
            sim.add_frame(t, a, qa)
            t += 0.05
        swept[a.name] = j
    sim.save(out / "kinematics.html")
    (out / "kinematics.json").write_text(json.dumps({
        "eef_position_m": T[:3, 3].tolist(), "jacobian_fd_error": float(err),
        "reach_m": [float(reach.min()), float(reach.max())], "swept_joint": swept}, indent=2))
    print(f"\nwrote {out / 'kinematics.html'} ({sim.n_frames} frames) and kinematics.json")


if __name__ == "__main__":
    main()
