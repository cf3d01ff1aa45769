"""A DH chain that carries collision primitives and visual meshes on its links.

This is the robot-side half of the distance pipeline: it turns a configuration into world
primitives (packed arrays, one row per primitive) and knows which link each primitive rides
on, so that pair distances can later become Jacobian rows (thesis 3.4-3.5). It also records
which joints are setup joints, active joints or coupled joints (the parallelogram, 3.12-3.17).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, NamedTuple, Sequence

import numpy as np

from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL
from ..collision.primitives import (Ball, Box, Capsule, Cylinder, Primitive, PrimitiveArrays,
                                    pack)
from ..collision.uaibot_objects import accept_uaibot
from .body import RigidBody
from .chain import DHChain
from .exclusions import check_static_ranges, static_exclusions
from .instrument import Instrument
from ..validation import as_flag, as_mu
from .distance_rows import (DistanceEngine, DistanceRows, OtherArm, SelfPairs, StaticObstacles,
                            as_obstacle_arrays)
from .step_rows import DistanceRowsBatch
from .mesh import MeshRef

__all__ = ["MeshRef", "Coupling", "LinkGeometry", "Manipulator", "RigidBody", "JOINT_ROLES"]

#: Allowed joint roles: positioned by staff (setup), driven (active), copying another (coupled).
JOINT_ROLES = ("setup", "active", "coupled")


class KernelArrays(NamedTuple):
    """See :attr:`Manipulator.kernel_arrays`."""

    link: np.ndarray        # (m,) int64
    local: np.ndarray       # (m, 4, 4)
    kind: np.ndarray        # (m,) int64
    half: np.ndarray        # (m, 3)
    revolute: np.ndarray    # (n,) bool
    dh: tuple               # theta, d, cos(alpha), sin(alpha), a, revolute (n,); base (4, 4)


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
        self.half = np.ascontiguousarray(packed.half)
        self.local = np.ascontiguousarray(packed.htm)  # (m, 4, 4) relative to the link frame
        # the kernels take these writable arrays (numba's fast argument path skips read-only
        # ones); users get read-only views (:meth:`Manipulator.primitive_link` and friends)
        self.views = {name: _readonly(getattr(self, name))
                      for name in ("link", "index_in_link", "kind", "half", "local")}


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.setflags(write=False)
    return v


class Manipulator(DHChain):
    """A serial arm: DH kinematics plus link primitives, meshes, joint roles and couplings.

    Args (beyond :class:`DHChain`):
        links: one :class:`LinkGeometry` per joint; the geometry of link i moves with
            ``world_T_dh[i]``.
        joint_roles: (n,) of ``"setup"``, ``"active"`` or ``"coupled"``.
        couplings: the parallelogram's :class:`Coupling` list.
        chest_excluded: (link, primitive index or None, chest primitive index or None)
            entries left out of the chest rows, by construction only (``robots.exclusions``;
            a pair (link, primitive) means every chest primitive).
        self_excluded_pairs: extra (link_i, link_j) pairs left out of self-collision rows.
        velocity_limits: (n,) largest joint speed, rad/s or m/s (default inf: none); the
            controller's velocity-limit bounds read them.
        instrument: the :class:`~.instrument.Instrument` (shaft line, remote centre), or
            None for an arm without one.
    """

    def __init__(self, *args: Any, links: Sequence[LinkGeometry] | None = None,
                 joint_roles: Sequence[str] | None = None,
                 couplings: Iterable[Coupling] = (),
                 chest_excluded: Iterable[tuple[int, int | None]] = (),
                 self_excluded_pairs: Iterable[tuple[int, int]] = (),
                 velocity_limits: Any = None, instrument: Instrument | None = None,
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.velocity_limits = velocity_limits
        if instrument is not None:
            if not isinstance(instrument, Instrument):
                raise TypeError(f"instrument must be an Instrument or None, got {type(instrument).__name__}")
            if not 0 <= instrument.shaft_link < self.n or (
                    instrument.rcm_link is not None and not -1 <= instrument.rcm_link < self.n):
                raise ValueError(f"instrument links must be joints of this {self.n}-joint arm, "
                                 f"got shaft_link {instrument.shaft_link}, rcm_link {instrument.rcm_link}")
        #: the instrument's shaft and remote centre (:class:`~.instrument.Instrument`) or None
        self.instrument = instrument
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
        self.chest_excluded = static_exclusions(chest_excluded, "chest_excluded")
        self.self_excluded_pairs = tuple((int(i), int(j)) for i, j in self_excluded_pairs)
        self._packed = _PackedLocal(self.links)
        check_static_ranges(self.chest_excluded, self, 1 << 30, "chest_excluded")
        #: the :class:`~.davinci.DaVinci` this arm belongs to (set by the cart), or None: its
        #: ``arm_pairs_excluded`` are the default exclusions against the cart's other arms
        self.cart: Any = None
        # compute_dist* engines, reused while their inputs are the same (see _engine)
        self._engines: dict[Any, DistanceEngine] = {}
        #: per static family name, the last call's (obstacles, options, engine, key)
        self._last_static: dict[str, tuple] = {}
        #: per static engine key, what its obstacles were made of (see _identity)
        self._sources: dict[Any, tuple | None] = {}

    @property
    def velocity_limits(self) -> np.ndarray:
        """(n,) largest joint speed, rad/s or m/s (inf: no limit); assign to change."""
        return self._velocity_limits

    @velocity_limits.setter
    def velocity_limits(self, value: Any) -> None:
        if value is None:
            v = np.full(self.n, np.inf)
        else:
            v = np.array(value, dtype=np.float64).reshape(-1)
            if v.shape != (self.n,) or np.isnan(v).any() or (v <= 0).any():
                raise ValueError(f"velocity_limits must be {self.n} positive speeds (inf: no "
                                 f"limit), got {value!r}")
        self._velocity_limits = v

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

    def __repr__(self) -> str:
        """One line: name, joints (types; roles and couplings, 1-based like the thesis),
        primitives, meshes and the base position."""
        types = "".join("P" if int(t) == 1 else "R" for t in self.joint_types)
        parts = [f"{self.n} joints {types}"]
        for role in ("setup", "active", "coupled"):
            idx = self.joints_with_role(role)
            if idx.size:
                parts.append(f"{role} " + " ".join(f"q{i + 1}" for i in idx))
        if self.couplings:
            parts[-1] += " (" + ", ".join(
                f"q{c.follower + 1} = " + ("" if c.ratio == 1 else f"{c.ratio:g} ") + f"q{c.leader + 1}"
                for c in self.couplings) + ")"
        meshes = sum(len(g.meshes) for g in self.links)
        base = ", ".join(f"{v:.3g}" for v in np.asarray(self.htm)[:3, 3] + 0.0)
        return (f"Manipulator({self.name!r}: {'; '.join(parts)}; {self.n_primitives} "
                f"primitives, {meshes} meshes; base at [{base}] m)")

    # ------------------------------------------------------------ primitives
    @property
    def n_primitives(self) -> int:
        """Total number of collision primitives over all links."""
        return int(self._packed.link.shape[0])

    @property
    def primitive_link(self) -> np.ndarray:
        """(m,) the link each packed primitive rides on."""
        return self._packed.views['link']

    @property
    def primitive_index_in_link(self) -> np.ndarray:
        """(m,) each packed primitive's index within its link's list."""
        return self._packed.views['index_in_link']

    @property
    def kernel_arrays(self) -> "KernelArrays":
        """The arrays the compiled kernels read: each primitive's link, local pose, type
        code and half sizes, and the joints' revolute flags. Writable (numba's fast call path
        skips read-only arrays) but never to be modified: use the read-only properties."""
        p = self._packed
        dh = self.kernel_dh
        return KernelArrays(p.link, p.local, p.kind, p.half, dh[5], dh)

    @property
    def primitive_kind(self) -> np.ndarray:
        """(m,) type code of each packed primitive (``collision.BOX``, ``CYLINDER``, ``BALL``)."""
        return self._packed.views['kind']

    @property
    def primitive_half(self) -> np.ndarray:
        """(m, 3) packed half sizes of each primitive (see ``collision.primitives``)."""
        return self._packed.views['half']

    @property
    def primitive_local(self) -> np.ndarray:
        """(m, 4, 4) pose of each primitive relative to its link's frame."""
        return self._packed.views['local']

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


    # ---------------------------------------------------------- instrument
    def _instrument(self) -> Instrument:
        if self.instrument is None:
            raise ValueError(f"arm {self.name!r} has no instrument (shaft and remote centre)")
        return self.instrument

    @property
    def has_rcm(self) -> bool:
        """True when the model pivots the shaft about a fixed remote centre (the dVRK
        arms); False for an arm whose :meth:`rcm` is only nominal (the thesis model)."""
        return self.instrument is not None and self.instrument.rcm_link is not None

    def shaft_line(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """The instrument shaft at q (n,) in the world: (a point (3,), m; the unit
        direction toward the tip (3,))."""
        ins = self._instrument()
        q = self.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        T = self.frames(q)[ins.shaft_link + 1]
        return T[:3, :3] @ ins.shaft_point + T[:3, 3], T[:3, :3] @ ins.shaft_axis

    def rcm(self, q: Any) -> np.ndarray:
        """The remote centre of motion at q (n,): a (4, 4) world pose whose origin the
        shaft passes through.

        With :attr:`has_rcm` it is fixed in a link that only setup joints move. Otherwise
        (the thesis model) it is nominal: where the tool tip would be with the insertion
        joint (the last prismatic one) at its lower limit, the cannula's end, fixed in the link
        before that joint. The thesis model's pitch does not pivot about it: the shaft leaves
        it as the pitch moves (see ``docs/method.md``).
        """
        ins = self._instrument()
        q = self.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        if ins.rcm_link is not None:
            return self.frames(q)[ins.rcm_link + 1] @ ins.rcm_htm
        prismatic = np.flatnonzero(np.asarray(self.joint_types) == 1)
        k = int(prismatic[-1]) if prismatic.size else self.n - 1
        retracted = q.copy()
        retracted[k] = self.joint_limits[k, 0]
        T = self.frames(q)[ins.shaft_link + 1].copy()
        T[:3, 3] = self.fkm(retracted)[:3, 3]
        return T

    # ---------------------------------------------------------- distances
    def _engine(self, key: tuple, make: Any) -> DistanceEngine:
        """The engine for ``key``, built by ``make()`` the first time: a call in a user's
        loop costs one compiled step, not an engine's construction. A few are kept."""
        eng = self._engines.get(key)
        if eng is None:
            if len(self._engines) >= 8:
                self._engines.pop(next(iter(self._engines)))
            eng = self._engines[key] = make()
        return eng

    def _rows(self, make: Any, key: tuple, q: Any, q_other: Any = None,
              other: "Manipulator | None" = None, warm_start: bool = False
              ) -> DistanceRows | DistanceRowsBatch:
        """Rows of the engine's one family at q (n,), or of a batch (B, n) in one compiled
        call (a :class:`~.step_rows.DistanceRowsBatch`; ``warm_start``: see
        :meth:`compute_dist`)."""
        q = self.check_q(q)
        eng = self._engine(key, make)
        if other is not None:
            eng.set_others([q_other])
        if q.ndim == 1:
            eng.reset_warm_start()
            return eng.family_rows(self.frames(q))
        return eng.batch_rows(q, warm_start)

    def compute_dist(self, obstacles: Any, q: Any, max_dist: float = np.inf,
                     tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER, *,
                     warm_start: bool = False) -> DistanceRows | DistanceRowsBatch:
        """Distance rows between the arm at q and static ``obstacles`` (primitives, a
        RigidBody, packed arrays or a sequence; None or [] give no rows): only pairs whose
        AABB distance is below ``max_dist`` (m) get a row.

        q (n,) gives a :class:`~.step_rows.DistanceRows` (fields dist (k,), jac (k, n),
        point_robot (k, 3), ...); a batch Q (B, n) gives a
        :class:`~.step_rows.DistanceRowsBatch`, measured in one compiled call: a sequence of
        B DistanceRows (``batch[b]``: the rows a call at Q[b] gives, bit for bit), and the same
        rows flat (``batch.rows``, ``batch.offsets`` (B + 1,), ``batch.min_dist`` (B,)). Calls
        in a loop reuse one engine (obstacles that moved since the last call are re-placed,
        not rebuilt).

        ``warm_start`` (a batch only; a single call is always measured cold): start each
        pair at Q[b] from its witness point at Q[b - 1], what a trajectory or a fine C-space
        grid gains (about one alternating-projection sweep per pair instead of 1.3; Q[0] is
        measured cold; measured on a path at max_dist inf: 15 % less time); a batch of
        unrelated configurations does not (1.27 sweeps, no faster). Every distance is still
        certified to ``tol``, so it is within ``tol`` of a single call's; a pair whose warm
        result is not certified (not converged, or overlapping with a depth that is only an
        upper bound: a cylinder's) is measured again cold and equals a single call's, and a
        pair that overlapped at Q[b - 1] starts cold. Where the witness points are not
        unique (parallel faces) the batch's may be other points of the same contact, with
        their Jacobian rows. False (the default): every row equals a single call's, bit for
        bit.
        """
        max_dist = as_mu(max_dist, "max_dist")
        warm_start = as_flag(warm_start, "warm_start")
        obstacles = accept_uaibot(obstacles, "obstacles")     # UAIBot's objects, at the edge
        return self._static_rows("external", obstacles, (), q, max_dist, tol, max_iter,
                                 warm_start)

    def _static_rows(self, name: str, obstacles: Any, exclude: tuple, q: Any, max_dist: float,
                     tol: float, max_iter: int, warm_start: bool = False
                     ) -> DistanceRows | DistanceRowsBatch:
        """compute_dist / compute_dist_chest: one cached engine per obstacle layout."""
        last = self._last_static.get(name)
        if last is not None and last[0] is obstacles and last[1] == (max_dist, tol, max_iter) \
                and _unchanged(self._sources.get(last[3]), obstacles):
            eng = last[2]                              # the same objects as the last call
            return self._rows(lambda: eng, last[3], q, warm_start=warm_start)
        ident = _identity(obstacles)
        obst = None
        if ident is None:                      # packed arrays or unknown: pack every call
            obst = as_obstacle_arrays(obstacles)
            layout: tuple = (len(obst),)
        else:
            layout = ident[1]
        key = (name, layout, max_dist, tol, max_iter)
        eng = self._engines.get(key)
        if eng is None:
            obst = as_obstacle_arrays(obstacles) if obst is None else obst
            fam = StaticObstacles(obst, max_dist, exclude=exclude, name=name)
            eng = self._engine(key, lambda: DistanceEngine(self, [fam], tol, max_iter))
            self._sources[key] = ident
        elif ident is None or not _unchanged(self._sources.get(key), obstacles):
            eng.update_static(eng.families[0],
                              as_obstacle_arrays(obstacles) if obst is None else obst)
            self._sources[key] = ident
        self._last_static[name] = (obstacles, (max_dist, tol, max_iter), eng, key)
        return self._rows(lambda: eng, key, q, warm_start=warm_start)

    def compute_dist_chest(self, chest: RigidBody, q: Any, max_dist: float = np.inf,
                           tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER, *,
                           warm_start: bool = False) -> DistanceRows | DistanceRowsBatch:
        """Distance rows against the chest, leaving out the model's ``chest_excluded`` pairs
        (q (n,) or a batch (B, n), and ``warm_start``, as :meth:`compute_dist`)."""
        if not isinstance(chest, RigidBody):
            raise TypeError(f"chest must be a RigidBody (e.g. davinci.chest), got "
                            f"{type(chest).__name__}")
        max_dist = as_mu(max_dist, "max_dist")
        warm_start = as_flag(warm_start, "warm_start")
        return self._static_rows("chest", chest, self.chest_excluded, q, max_dist, tol,
                                 max_iter, warm_start)

    def compute_dist_auto(self, q: Any, max_dist: float = np.inf,
                          min_link_gap: int = 2, exclude_pairs: Iterable[tuple[int, int]] = (),
                          tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER, *,
                          warm_start: bool = False) -> DistanceRows | DistanceRowsBatch:
        """Self-collision rows: links i and j >= i + ``min_link_gap``, minus the model's
        ``self_excluded_pairs`` and ``exclude_pairs``; rows carry both links' Jacobians
        (q (n,) or a batch (B, n), and ``warm_start``, as :meth:`compute_dist`)."""
        max_dist = as_mu(max_dist, "max_dist")
        warm_start = as_flag(warm_start, "warm_start")
        excl = tuple(tuple(p) for p in exclude_pairs)
        key = ("self", float(max_dist), min_link_gap, excl, tol, max_iter)
        return self._rows(lambda: DistanceEngine(
            self, [SelfPairs(max_dist, min_link_gap, excl)], tol, max_iter), key, q,
            warm_start=warm_start)

    def compute_dist_arm(self, other: "Manipulator", q: Any, q_other: Any,
                         max_dist: float = np.inf, tol: float = DEFAULT_TOL,
                         max_iter: int = DEFAULT_MAX_ITER, exclude: Iterable[tuple] = (), *,
                         warm_start: bool = False) -> DistanceRows | DistanceRowsBatch:
        """Rows between this arm at q and ``other`` at q_other (n_other,); ``jac_other`` holds
        the other arm's block d(dist)/dq_other. ``exclude``: (link, primitive or None, other
        link, primitive or None) pairs left out (e.g. ``cart.arm_pairs_excluded``, the pairs
        that overlap by design, as the multi-arm controller leaves them out). q (n,) or a
        batch (B, n) against the one q_other, and ``warm_start``, as :meth:`compute_dist`."""
        if not isinstance(other, Manipulator) or other is self:
            raise TypeError("other must be another Manipulator")
        q_other = other.check_q(q_other, "q_other")
        if q_other.ndim != 1:
            raise ValueError(f"q_other must have shape ({other.n},), got shape {q_other.shape}")
        max_dist = as_mu(max_dist, "max_dist")
        warm_start = as_flag(warm_start, "warm_start")
        fam = OtherArm(other, max_dist, exclude=exclude)       # checks the entries
        key = ("arm", id(other), float(max_dist), tol, max_iter, fam.exclude)
        return self._rows(lambda: DistanceEngine(self, [fam], tol, max_iter), key, q, q_other,
                          other, warm_start)


def _identity(obstacles: Any) -> tuple | None:
    """``(objects, layout)`` of obstacles given as primitives or a RigidBody: what fixes the
    packed arrays (each primitive, its pose array ``htm``, which is replaced, never changed
    in place, when it moves, and its half sizes), and the layout (type codes) that fixes an
    engine's candidate pairs. None for packed arrays (no identity to trust)."""
    if isinstance(obstacles, RigidBody):
        arr = obstacles.primitive_arrays()            # cached by the body while unchanged
        return (arr,), ("body", tuple(arr.kind.tolist()))
    if isinstance(obstacles, Primitive):
        obstacles = (obstacles,)
    if obstacles is None:
        return (), ()
    if not isinstance(obstacles, (list, tuple)):
        return None
    objs, layout = [], []
    for o in obstacles:
        if not isinstance(o, Primitive):
            return None
        objs += (o, o.htm, o.half.tobytes())
        layout.append(o.kind)
    return objs, tuple(layout)


def _unchanged(source: tuple | None, obstacles: Any) -> bool:
    """Whether ``obstacles`` still consists of the objects (the same pose arrays, the same
    half sizes) that :func:`_identity` recorded as ``source``."""
    if source is None:
        return False
    objs = source[0]
    if isinstance(obstacles, RigidBody):
        return obstacles.primitive_arrays() is objs[0]
    if isinstance(obstacles, Primitive):
        obstacles = (obstacles,)
    if obstacles is None:
        return not objs
    if not isinstance(obstacles, (list, tuple)) or 3 * len(obstacles) != len(objs):
        return False
    i = 0
    for o in obstacles:
        if objs[i] is not o or objs[i + 1] is not o.htm or objs[i + 2] != o.half.tobytes():
            return False
        i += 3
    return True


def primitive_from_dict(d: dict, name: str) -> Primitive:
    """Build a Box / Cylinder / Ball / Capsule from the model data's dictionary form."""
    kind = d.get("type")
    htm = np.asarray(d["htm"], dtype=np.float64)
    if kind == "box":
        return Box(htm, d["width"], d["depth"], d["height"], name=d.get("name", ""))
    if kind == "cylinder":
        return Cylinder(htm, d["radius"], d["height"], name=d.get("name", ""))
    if kind == "ball":
        return Ball(htm, d["radius"], name=d.get("name", ""))
    if kind == "capsule":
        return Capsule(htm, d["radius"], d["height"], name=d.get("name", ""))
    raise ValueError(f"{name}: unknown primitive type {kind!r} (expected box, cylinder, ball "
                     "or capsule)")

