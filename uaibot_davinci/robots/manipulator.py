"""A DH chain that carries collision primitives and visual meshes on its links.

This is the robot-side half of the distance pipeline: it turns a configuration into world
primitives (packed arrays, one row per primitive) and knows which link each primitive rides
on, so that pair distances can later become Jacobian rows (thesis 3.4-3.5). It also records
which joints are setup joints, active joints or coupled joints (the parallelogram, 3.12-3.17).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ..collision.primitives import Box, Ball, Cylinder, Primitive, PrimitiveArrays, pack
from ..validation import as_htm
from .chain import DHChain

if TYPE_CHECKING:  # pragma: no cover
    from .distance_rows import DistanceRows

__all__ = ["MeshRef", "Coupling", "LinkGeometry", "Manipulator", "RigidBody", "JOINT_ROLES"]

#: Allowed joint roles: positioned by staff (setup), driven (active), copying another (coupled).
JOINT_ROLES = ("setup", "active", "coupled")


@dataclass(frozen=True)
class MeshRef:
    """A visual mesh: a public ``url`` (OBJ), its ``htm`` (4, 4) relative to its parent frame and
    a uniform ``scale``. No mesh file ships with the package."""

    url: str
    htm: np.ndarray
    scale: float = 1.0


@dataclass(frozen=True)
class Coupling:
    """Joint ``follower`` copies joint ``leader``: q_f - ratio * q_l stays constant (3.12-3.13)."""

    follower: int
    leader: int
    ratio: float = 1.0


@dataclass
class LinkGeometry:
    """What rides on one link: collision primitives (poses relative to the link frame) and meshes."""

    primitives: list[Primitive]
    meshes: list[MeshRef]


class _PackedLocal:
    """The primitives of all links packed once: link index, local pose and half sizes per row."""

    def __init__(self, links: Sequence[LinkGeometry]) -> None:
        prims = [p for geo in links for p in geo.primitives]
        self.link = np.array([i for i, geo in enumerate(links) for _ in geo.primitives], dtype=np.int64)
        self.index_in_link = np.array(
            [j for geo in links for j in range(len(geo.primitives))], dtype=np.int64)
        packed = pack(prims)
        self.kind = packed.kind
        self.half = packed.half
        self.local = packed.htm  # (m, 4, 4) relative to the link frame


class Manipulator(DHChain):
    """A serial arm: DH kinematics plus link primitives, meshes, joint roles and couplings.

    Args (beyond :class:`DHChain`):
        links: one :class:`LinkGeometry` per joint; the geometry of link i moves with
            ``world_T_dh[i]``.
        joint_roles: (n,) of ``"setup"``, ``"active"`` or ``"coupled"``.
        couplings: the parallelogram's :class:`Coupling` list.
        chest_excluded: (link, primitive index or None) pairs left out of the chest rows.
        self_excluded_pairs: extra (link_i, link_j) pairs left out of self-collision rows.
    """

    def __init__(self, *args: Any, links: Sequence[LinkGeometry] | None = None,
                 joint_roles: Sequence[str] | None = None,
                 couplings: Iterable[Coupling] = (),
                 chest_excluded: Iterable[tuple[int, int | None]] = (),
                 self_excluded_pairs: Iterable[tuple[int, int]] = (),
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        links = list(links) if links is not None else [LinkGeometry([], []) for _ in range(self.n)]
        if len(links) != self.n:
            raise ValueError(f"links must have {self.n} entries (one per joint), got {len(links)}")
        self.links = links
        roles = list(joint_roles) if joint_roles is not None else ["active"] * self.n
        if len(roles) != self.n or any(r not in JOINT_ROLES for r in roles):
            raise ValueError(f"joint_roles must be {self.n} entries from {JOINT_ROLES}, got {roles}")
        self.joint_roles = tuple(roles)
        self.couplings = tuple(couplings)
        for c in self.couplings:
            if not (0 <= c.follower < self.n and 0 <= c.leader < self.n) or c.follower == c.leader:
                raise ValueError(f"coupling {c} must name two different joints in 0..{self.n - 1}")
            if roles[c.follower] != "coupled":
                raise ValueError(f"coupling follower {c.follower} must have joint role 'coupled'")
        self.chest_excluded = tuple((int(l), None if p is None else int(p)) for l, p in chest_excluded)
        self.self_excluded_pairs = tuple((int(i), int(j)) for i, j in self_excluded_pairs)
        self._packed = _PackedLocal(self.links)

    # ------------------------------------------------------------- joint sets
    def joints_with_role(self, role: str) -> np.ndarray:
        """Indices (k,) of the joints with ``role`` (``"setup"``, ``"active"``, ``"coupled"``)."""
        if role not in JOINT_ROLES:
            raise ValueError(f"role must be one of {JOINT_ROLES}, got {role!r}")
        return np.array([i for i, r in enumerate(self.joint_roles) if r == role], dtype=np.int64)

    @property
    def setup_joints(self) -> np.ndarray:
        """Joints positioned by staff on the real robot (passive, not coupled)."""
        return self.joints_with_role("setup")

    @property
    def active_joints(self) -> np.ndarray:
        """Joints driven by motors on the real robot."""
        return self.joints_with_role("active")

    @property
    def coupled_joints(self) -> np.ndarray:
        """Joints that copy another joint through the parallelogram's cables."""
        return self.joints_with_role("coupled")

    def coupling_error(self, q: Any, q_ref: Any) -> np.ndarray:
        """(c,) drift of each coupling from its offset at ``q_ref``:
        (q_f - r q_l) - (q_ref_f - r q_ref_l), rad."""
        q, q_ref = self.check_q(q), self.check_q(q_ref, "q_ref")
        return np.array([(q[..., c.follower] - c.ratio * q[..., c.leader])
                         - (q_ref[c.follower] - c.ratio * q_ref[c.leader]) for c in self.couplings]).T

    # ------------------------------------------------------------ primitives
    @property
    def n_primitives(self) -> int:
        """Total number of collision primitives over all links."""
        return int(self._packed.link.shape[0])

    @property
    def primitive_link(self) -> np.ndarray:
        """(m,) the link each packed primitive rides on."""
        return self._packed.link

    @property
    def primitive_index_in_link(self) -> np.ndarray:
        """(m,) each packed primitive's index within its link's list."""
        return self._packed.index_in_link

    def primitive_htm_from_frames(self, F: np.ndarray) -> np.ndarray:
        """World poses (..., m, 4, 4) of every primitive from frames (..., n+1, 4, 4)."""
        return F[..., self._packed.link + 1, :, :] @ self._packed.local

    def primitive_arrays_from_frames(self, F: np.ndarray) -> PrimitiveArrays:
        """All primitives in world coordinates, packed (hot path; F from :meth:`frames`)."""
        H = self.primitive_htm_from_frames(F)
        return PrimitiveArrays(self._packed.kind, H[:, :3, :3], H[:, :3, 3], self._packed.half)

    def primitive_arrays(self, q: Any) -> PrimitiveArrays:
        """All m primitives of the arm at configuration q (n,), in world coordinates, packed."""
        q = self.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        return self.primitive_arrays_from_frames(self.frames(q))

    def primitives(self, q: Any) -> list[list[Primitive]]:
        """World primitives per link at q (n,): ``out[link][j]`` is a Box / Cylinder object."""
        q = self.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        F = self.frames(q)
        return [[p.moved(F[i + 1]) for p in geo.primitives] for i, geo in enumerate(self.links)]

    def mesh_poses(self, q: Any) -> list[list[np.ndarray]]:
        """World pose (4, 4) of every visual mesh at q (n,): ``out[link][j]``."""
        q = self.check_q(q)
        F = self.frames(q)
        return [[F[i + 1] @ m.htm for m in geo.meshes] for i, geo in enumerate(self.links)]


    # ---------------------------------------------------------- distances
    def compute_dist(self, obstacles: Any, q: Any, max_dist: float = np.inf,
                     tol: float = 1e-7, max_iter: int = 500) -> "DistanceRows":
        """Distance rows between the arm at q (n,) and static ``obstacles`` (primitives or a
        RigidBody): only pairs whose AABB distance is below ``max_dist`` (m) get a row.
        Returns a :class:`~.distance_rows.DistanceRows` (fields dist, jac, point_robot, ...)."""
        from .distance_rows import ArmDistances
        eng = ArmDistances(self, obstacles=obstacles, max_dist=max_dist, tol=tol, max_iter=max_iter)
        return eng.compute(q)["external"]

    def compute_dist_chest(self, chest: RigidBody, q: Any, max_dist: float = np.inf,
                           tol: float = 1e-7, max_iter: int = 500) -> "DistanceRows":
        """Distance rows against the chest, leaving out the model's ``chest_excluded`` pairs."""
        from .distance_rows import ArmDistances
        eng = ArmDistances(self, chest=chest, max_dist=max_dist, tol=tol, max_iter=max_iter)
        return eng.compute(q)["chest"]

    def compute_dist_auto(self, q: Any, max_dist: float = np.inf,
                          min_link_gap: int = 2, exclude_pairs: Iterable[tuple[int, int]] = (),
                          tol: float = 1e-7, max_iter: int = 500) -> "DistanceRows":
        """Self-collision rows: links i and j >= i + ``min_link_gap``, minus the model's
        ``self_excluded_pairs`` and ``exclude_pairs``; rows carry both links' Jacobians."""
        from .distance_rows import ArmDistances
        eng = ArmDistances(self, self_collision=True, max_dist_self=max_dist,
                           min_link_gap=min_link_gap, exclude_self_pairs=exclude_pairs,
                           tol=tol, max_iter=max_iter)
        return eng.compute(q)["self"]

    def compute_dist_arm(self, other: Manipulator, q: Any, q_other: Any,
                         max_dist: float = np.inf, tol: float = 1e-7, max_iter: int = 500) -> "DistanceRows":
        """Rows between this arm at q and ``other`` at q_other; ``jac_other`` holds the other
        arm's block d(dist)/dq_other."""
        from .distance_rows import ArmDistances
        eng = ArmDistances(self, other_arms=[other], max_dist_self=max_dist, tol=tol, max_iter=max_iter)
        return eng.compute(q, q_others=[q_other])[f"arm:{other.name}"]


class RigidBody:
    """A rigid object (the chest): world pose ``htm``, primitives and meshes relative to it."""

    def __init__(self, name: str, htm: Any, primitives: Sequence[Primitive] = (),
                 meshes: Sequence[MeshRef] = ()) -> None:
        self.name = str(name)
        self.htm = as_htm(htm, "htm")
        self.local_primitives = list(primitives)
        self.meshes = list(meshes)

    @property
    def primitives(self) -> list[Primitive]:
        """World primitives (Box / Cylinder / Ball objects)."""
        return [p.moved(self.htm) for p in self.local_primitives]

    def primitive_arrays(self) -> PrimitiveArrays:
        """World primitives, packed."""
        return pack(self.primitives)

    def mesh_poses(self) -> list[np.ndarray]:
        """World pose (4, 4) of each mesh."""
        return [self.htm @ m.htm for m in self.meshes]

    def __repr__(self) -> str:
        return f"RigidBody(name={self.name!r}, primitives={len(self.local_primitives)})"


def primitive_from_dict(d: dict, name: str) -> Primitive:
    """Build a Box / Cylinder / Ball from the model data's dictionary form."""
    kind = d.get("type")
    htm = np.asarray(d["htm"], dtype=np.float64)
    if kind == "box":
        return Box(htm, d["width"], d["depth"], d["height"], name=d.get("name", ""))
    if kind == "cylinder":
        return Cylinder(htm, d["radius"], d["height"], name=d.get("name", ""))
    if kind == "ball":
        return Ball(htm, d["radius"], name=d.get("name", ""))
    raise ValueError(f"{name}: unknown primitive type {kind!r} (expected box, cylinder or ball)")

