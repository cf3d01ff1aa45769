"""The da Vinci Si cart after the dVRK's published kinematics: arms that pivot at their RCM.

All numbers live in ``data/dvrk_si.json``, built by ``tools/build_dvrk_data.py`` from the
public dVRK files (see its ``provenance`` field): three PSMs with the large needle driver
(yaw, pitch, insertion; the instrument's roll, wrist pitch, wrist yaw; the jaw as its own
value) and the ECM (yaw, pitch, insertion, roll), each on its Si setup joints, each ONE serial
chain in the library's standard DH. The parallelogram is walked through as coupled pivots
(ratios +1 / -1, the URDF's mimic joints) whose offsets close the loop exactly, so every
link of it carries its own primitives and the shaft pivots about the arm's remote centre
(``Manipulator.rcm``, fixed in the last setup link) by construction.

Self pairs without rows (``Manipulator.self_excluded_pairs``, whole link pairs, and
``self_excluded_primitives``, single primitive pairs, which ``SelfPairs`` reads) have a
reason in the data (each arm's ``self_exclusions``, proved in
``tests/robots/test_dvrk_exclusions.py``): "pinned" (a point fixed in both links, on a pivot
of the closed loop, lies >= 1 mm inside a primitive of each: they touch at every
configuration), "contact" (the parallelogram's top and bottom bars, overlapping over the
whole pitch range, certified), "clear" (the shaft in the insertion link, never within
d_safe over the slide, certified) or "constant" (the ECM's rod and endoscope, cylinders on
the roll axis, in the front link's guide: single primitive pairs); the "open" ones are named
with why (the Classic meshes, which intersect or come within d_safe over the Si's wider
pitch range): not by construction. See docs/method.md section 8.

The PSM links carry the dVRK's COLLADA meshes and the ECM links their STL meshes, by public
URL (pinned to a dvrk-ros commit; the viewer reads .dae and .stl as it reads OBJ); the ECM's
come from ``data/dvrk_ecm_meshes.json`` (``tools/ecm_meshes.py``). Use it through
``create_davinci(model="dvrk")``.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

import numpy as np

from .exclusions import self_pair_entries, self_pair_exclusions
from .instrument import Instrument
from .manipulator import Coupling, LinkGeometry, Manipulator, RigidBody, primitive_from_dict
from .mesh import MeshRef

__all__ = ["load_dvrk_data", "dvrk_parts", "arm_from_data", "DVRK_ARM_NAMES"]

#: the arms in cart order (``DaVinci.arms[i]``)
DVRK_ARM_NAMES = ("PSM1", "PSM2", "PSM3", "ECM")


@lru_cache(maxsize=2)
def _text(name: str = "dvrk_si.json") -> str:
    return resources.files("uaibot_davinci.robots").joinpath(f"data/{name}").read_text()


def load_dvrk_data() -> dict:
    """The raw dVRK model data (a fresh copy of the package's JSON) as a dictionary, the ECM
    links' STL meshes (``data/dvrk_ecm_meshes.json``, by joint name) filled into links whose
    mesh lists are empty."""
    data = json.loads(_text())
    extra = json.loads(_text("dvrk_ecm_meshes.json"))["arms"]
    for arm in data["arms"]:
        for name, link in zip(arm["joint_names"], arm["links"]):
            if not link.get("meshes"):
                link["meshes"] = extra.get(arm["name"], {}).get(name, [])
    return data


def arm_from_data(d: dict, cart: np.ndarray) -> Manipulator:
    """One arm from its data entry (an element of ``load_dvrk_data()["arms"]``), its mount
    placed at ``cart`` (4, 4) @ its ``htm``. The data are the package's own (checked when
    built); ``cart`` is a pose the caller has checked."""
    links = [LinkGeometry(primitives=[primitive_from_dict(p, f"{d['name']} link {i} primitive {j}")
                                      for j, p in enumerate(link["primitives"])],
                          meshes=[MeshRef(url=str(m["url"]),
                                          htm=np.asarray(m["htm"], dtype=np.float64),
                                          scale=float(m.get("scale", 1.0)))
                                  for m in link.get("meshes", [])])
             for i, link in enumerate(d["links"])]
    dh = d["dh"]
    arm = Manipulator(
        dh["theta"], dh["d"], dh["alpha"], dh["a"], d["joint_types"],
        htm=cart @ np.asarray(d["htm"], dtype=np.float64), htm_base_0=d["htm_base_0"],
        htm_n_eef=d["htm_n_eef"], joint_limits=d["joint_limits"], q0=d["q0"], name=d["name"],
        links=links, joint_roles=d["joint_roles"],
        couplings=[Coupling(int(c["follower"]), int(c["leader"]), float(c["ratio"]))
                   for c in d["couplings"]],
        chest_excluded=d["chest_excluded"],
        self_excluded_pairs=[tuple(x) for x in d["self_excluded_pairs"]],
        velocity_limits=d["velocity_limits"], instrument=Instrument.from_dict(d["instrument"]))
    #: (link, primitive, link, primitive): single primitive pairs without rows (the rest of
    #: their links' pairs keep theirs; read by ``SelfPairs``)
    arm.self_excluded_primitives = self_pair_exclusions(
        self_pair_entries([tuple(x) for x in d.get("self_excluded_primitives", [])],
                          f"{d['name']} self_excluded_primitives"), arm,
        f"{d['name']} self_excluded_primitives")
    return arm


def dvrk_parts(cart: np.ndarray) -> tuple[list[Manipulator], RigidBody, list]:
    """The dVRK cart's parts placed at ``cart`` (4, 4, a checked pose): the four arms
    (PSM1, PSM2, PSM3, ECM: 14, 14, 15 and 10 joints), the chest (column and base) and the
    arm-to-arm exclusions of the data (``DaVinci.arm_pairs_excluded``)."""
    data = load_dvrk_data()
    arms = [arm_from_data(a, cart) for a in data["arms"]]
    c = data["chest"]
    chest = RigidBody(c["name"], cart @ np.asarray(c["htm"], dtype=np.float64),
                      primitives=[primitive_from_dict(p, f"chest primitive {j}")
                                  for j, p in enumerate(c["primitives"])])
    return arms, chest, data.get("arm_pairs_excluded", [])
