"""The da Vinci Si patient-side cart: four arms and the chest, loaded from package data.

All numbers live in ``data/davinci_si.json`` (the upstream ``uaibot`` 1.2.7 model; see its
``provenance`` field and ``tools/build_davinci_data.py``). This module only reads them into
general :class:`~.manipulator.Manipulator` and :class:`~.manipulator.RigidBody` objects, and
places the whole cart with one transform (upstream ignores its ``htm`` argument; here arms,
chest, primitives and meshes all move together).
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any, Iterator

import numpy as np

from ..validation import as_htm
from .dvrk import dvrk_parts
from .exclusions import arm_pair_entries, pair_exclusions
from .instrument import Instrument
from .manipulator import (Coupling, LinkGeometry, Manipulator, MeshRef, RigidBody,
                          primitive_from_dict)

__all__ = ["DaVinci", "create_davinci", "load_model_data"]


@lru_cache(maxsize=1)
def _model_text() -> str:
    return resources.files("uaibot_davinci.robots").joinpath("data/davinci_si.json").read_text()


def load_model_data() -> dict:
    """The raw model data (a fresh copy of the package's JSON) as a dictionary."""
    return json.loads(_model_text())


class DaVinci:
    """The cart: ``arms`` (four :class:`Manipulator`, indices 0..3) and ``chest`` (:class:`RigidBody`).

    ``htm`` (4, 4) is the world pose of the cart; every arm's ``htm`` equals it.
    """

    def __init__(self, arms: list[Manipulator], chest: RigidBody, htm: np.ndarray,
                 arm_pairs_excluded: tuple = ()) -> None:
        self._arms = list(arms)
        self.chest = chest
        self.htm = htm
        for a in self._arms:
            a.cart = self                     # the arms know their cart (its exclusions)
        entries = arm_pair_entries(arm_pairs_excluded, "arm_pairs_excluded")
        for k, e in enumerate(entries):
            if len(e) == 6 and max(e[0], e[3]) >= len(self._arms):
                raise ValueError(f"arm_pairs_excluded[{k}] = {e!r}: the cart has arms 0.."
                                 f"{len(self._arms) - 1}")
        for i, a in enumerate(self._arms):        # every entry's links and primitives exist
            for b in self._arms[i + 1:]:
                pair_exclusions(entries, a, b, "arm_pairs_excluded")
        #: the arm-to-arm pairs without rows, by construction (``robots.exclusions``):
        #: (arm, link, primitive or None, other arm, other link, primitive or None), arms by
        #: index; the model's are the columns of neighbouring arms, which touch or overlap by
        #: design and only slide past each other. The controllers of this cart's arms leave
        #: them out by default; :meth:`arm_pair_exclusions` gives one pair of arms' own.
        self.arm_pairs_excluded = entries

    def arm_index(self, arm: Any) -> int | None:
        """The index of ``arm`` (the Manipulator object itself) in :attr:`arms`, or None."""
        for i, a in enumerate(self._arms):
            if a is arm:
                return i
        return None

    def arm_pair_exclusions(self, a: Any, b: Any) -> tuple[tuple, ...]:
        """The (link of ``a``, primitive or None, link of ``b``, primitive or None) pairs of
        :attr:`arm_pairs_excluded` between arms ``a`` and ``b`` (indices or the arms), in the
        form ``compute_dist_arm(exclude=...)`` and ``OtherArm`` take."""
        arms = [self.arm(x) if not isinstance(x, Manipulator) else x for x in (a, b)]
        for x, arm in zip((a, b), arms):
            if self.arm_index(arm) is None:
                raise ValueError(f"{x!r} is not an arm of this cart")
        if arms[0] is arms[1]:
            raise ValueError("a and b must be two different arms")
        return pair_exclusions(self.arm_pairs_excluded, arms[0], arms[1], "arm_pairs_excluded")

    @property
    def arms(self) -> "_ArmList":
        """The four arms; ``arms[i]`` raises a ``ValueError`` for an unknown index."""
        return _ArmList(self._arms)

    def arm(self, index: int) -> Manipulator:
        """Arm ``index`` (0..3)."""
        return self.arms[index]

    def __repr__(self) -> str:
        """A line for the cart (pose, chest) and one per arm (its joints and primitives)."""
        base = ", ".join(f"{v:.3g}" for v in np.asarray(self.htm)[:3, 3] + 0.0)
        lines = [f"DaVinci(cart at [{base}] m; chest: {len(self.chest.local_primitives)} "
                 f"primitives; {len(self._arms)} arms, "
                 f"{sum(a.n_primitives for a in self._arms)} arm primitives)"]
        for i, a in enumerate(self._arms):
            types = "".join("P" if int(t) == 1 else "R" for t in a.joint_types)
            lines.append(f"  arms[{i}] {a.name}: {a.n} joints {types} (active "
                         + " ".join(f"q{j + 1}" for j in a.active_joints)
                         + f"), {a.n_primitives} primitives")
        return "\n".join(lines)


class _ArmList:
    """A read-only list of arms with a clear error for an unknown index."""

    def __init__(self, arms: list[Manipulator]) -> None:
        self._arms = arms

    def __getitem__(self, index: Any) -> Manipulator:
        if isinstance(index, slice):
            return self._arms[index]  # type: ignore[return-value]
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or not -len(self._arms) <= int(index) < len(self._arms):
            raise ValueError(f"arm index must be an integer in 0..{len(self._arms) - 1}, got {index!r}")
        return self._arms[int(index)]

    def __len__(self) -> int:
        return len(self._arms)

    def __iter__(self) -> Iterator[Manipulator]:
        return iter(self._arms)

    def __repr__(self) -> str:
        return repr(self._arms)


def _mesh(d: dict) -> MeshRef:
    return MeshRef(url=str(d["url"]), htm=np.asarray(d["htm"], dtype=np.float64),
                   scale=float(d.get("scale", 1.0)))


def _arm_from_data(d: dict, cart: np.ndarray) -> Manipulator:
    links = [
        LinkGeometry(
            primitives=[primitive_from_dict(p, f"{d['name']} link {i} primitive {j}")
                        for j, p in enumerate(link["primitives"])],
            meshes=[_mesh(m) for m in link["meshes"]],
        )
        for i, link in enumerate(d["links"])
    ]
    dh = d["dh"]
    return Manipulator(
        dh["theta"], dh["d"], dh["alpha"], dh["a"], d["joint_types"],
        htm=cart @ np.asarray(d["htm"], dtype=np.float64),
        htm_base_0=d["htm_base_0"],
        htm_n_eef=d["htm_n_eef"],
        joint_limits=d["joint_limits"],
        q0=d["q0"],
        name=d["name"],
        links=links,
        joint_roles=d["joint_roles"],
        couplings=[Coupling(int(c["follower"]), int(c["leader"]), float(c["ratio"]))
                   for c in d["couplings"]],
        chest_excluded=d.get("chest_excluded", []),
        self_excluded_pairs=[tuple(x) for x in d.get("self_excluded_pairs", [])],
        velocity_limits=d.get("velocity_limits"),
        instrument=_instrument(d),
    )


def _instrument(d: dict) -> Instrument:
    """The arm's instrument from its data, or (the thesis model, whose data has none) the
    last link's z axis through its origin, the line the insertion joint slides along, with
    a nominal remote centre (``Manipulator.rcm``)."""
    if "instrument" in d:
        return Instrument.from_dict(d["instrument"])
    return Instrument(len(d["joint_types"]) - 1, np.zeros(3), np.array([0.0, 0.0, 1.0]))


def create_davinci(htm: Any = None, model: str = "thesis") -> DaVinci:
    """Build the da Vinci Si cart (four arms on their setup joints, plus the chest).

    Args:
        htm: (4, 4) world pose of the cart (default identity). It places everything: arm
            bases, chest, collision primitives and meshes.
        model: ``"thesis"`` (default): the model the thesis used (upstream uaibot 1.2.7; its
            arms have no remote centre of motion, see ``docs/method.md``). ``"dvrk"``: the
            dVRK's published Si kinematics (``robots.dvrk``): PSM1-3 with the large needle
            driver and the ECM, whose shafts pivot about their RCM by construction; no
            meshes (the viewer draws the primitives).

    Returns:
        A :class:`DaVinci` with ``arms[0..3]`` and ``chest``: thesis 10, 9, 9, 9 joints;
        dvrk PSM1, PSM2, PSM3, ECM with 14, 14, 15, 10 joints.
    """
    if not isinstance(model, str) or model not in ("thesis", "dvrk"):
        raise ValueError(f"model must be 'thesis' or 'dvrk', got {model!r}")
    cart = np.eye(4) if htm is None else as_htm(htm, "htm")
    if model == "dvrk":
        arms, chest, excluded = dvrk_parts(cart)
        return DaVinci(arms, chest, cart, excluded)
    data = load_model_data()
    arms = [_arm_from_data(a, cart) for a in data["arms"]]
    c = data["chest"]
    chest = RigidBody(
        c["name"], cart @ np.asarray(c["htm"], dtype=np.float64),
        primitives=[primitive_from_dict(p, f"chest primitive {j}") for j, p in enumerate(c["primitives"])],
        meshes=[_mesh(m) for m in c["meshes"]],
    )
    return DaVinci(arms, chest, cart, data.get("arm_pairs_excluded", []))
