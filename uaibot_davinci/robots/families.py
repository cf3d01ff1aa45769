"""Pair families: which primitive pairs one kind of distance constraint needs (thesis 3.4-3.5,
3.8-3.9), and the obstacles they hold.

- :class:`StaticObstacles`: the arm against fixed primitives (the walls; the chest, leaving out
  the model's ``chest_excluded``);
- :class:`SelfPairs`: the arm against itself, links j >= i + ``min_link_gap``;
- :class:`OtherArm`: the arm against another arm, which moves with its own q.

Each gives its candidate pairs (:meth:`PairFamily.candidates`) and its pruning distance mu;
a :class:`~.distance_rows.DistanceEngine` measures them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Iterable, Sequence

import numpy as np

from ..collision._checks import check_arrays
from ..collision.moving import MovingObstacle
from ..collision.primitives import Primitive, PrimitiveArrays, pack
from ..validation import as_mu
from .body import RigidBody
from .chain import DHChain
from .exclusions import (arm_pair_entries, check_static_ranges, pair_exclusions,
                         self_pair_entries, self_pair_exclusions, static_exclusions)

__all__ = ["PairFamily", "StaticObstacles", "SelfPairs", "OtherArm", "as_obstacle_arrays",
           "moving_obstacles", "other_arm_families", "other_configurations", "check_arm",
           "check_name"]


def as_obstacle_arrays(obstacles: Any, name: str = "obstacles") -> PrimitiveArrays:
    """Pack obstacles (primitives, a RigidBody such as the chest, or packed arrays) into one set.

    ``None`` or an empty sequence gives an empty set. Our own types only: UAIBot's objects
    are converted at the public API's edge (``uaibot_davinci.interop.accept_uaibot``, which
    the controllers call), never in this layer.
    """
    if obstacles is None:
        return pack([])
    if isinstance(obstacles, PrimitiveArrays):
        return check_arrays(obstacles, name)
    if isinstance(obstacles, RigidBody):
        return obstacles.primitive_arrays()
    if isinstance(obstacles, Primitive):
        return pack([obstacles])
    if isinstance(obstacles, (str, bytes)) or not isinstance(obstacles, Iterable):
        raise TypeError(f"{name} must be a Box, Cylinder, Ball, RigidBody, PrimitiveArrays or a "
                        f"sequence of them, got {_foreign(obstacles)}")
    if isinstance(obstacles, MovingObstacle):
        return pack([obstacles.primitive_at(0.0, 1.0)])
    prims = []
    for i, o in enumerate(obstacles):
        if isinstance(o, RigidBody):
            prims.extend(o.primitives)
        elif isinstance(o, Primitive):
            prims.append(o)
        elif isinstance(o, MovingObstacle):
            prims.append(o.primitive_at(0.0, 1.0))       # placed each step (set_motion)
        else:
            raise TypeError(f"{name}[{i}] must be a Box, Cylinder, Ball, MovingObstacle or "
                            f"RigidBody, got {_foreign(o)}")
    return pack(prims)


def _foreign(obj: Any) -> str:
    """The type of ``obj`` for an error message: module-qualified when it is not ours (a
    uaibot Box and ours share a name), with where another library's objects are converted."""
    cls = type(obj)
    mod = getattr(cls, "__module__", "") or ""
    if mod.split(".")[0] in ("uaibot_davinci", "builtins", "numpy"):
        return cls.__name__
    return (f"{mod}.{cls.__qualname__} (objects of other libraries are converted where they "
            "enter: uaibot_davinci.interop.accept_uaibot)")


def moving_obstacles(obstacles: Any) -> list[tuple[int, MovingObstacle]]:
    """(index among the packed primitives, obstacle) of every MovingObstacle in
    ``obstacles`` (as :func:`as_obstacle_arrays` packs them)."""
    if isinstance(obstacles, MovingObstacle):
        return [(0, obstacles)]
    if obstacles is None or isinstance(obstacles, (PrimitiveArrays, RigidBody, Primitive, str,
                                                   bytes)) \
            or not isinstance(obstacles, Iterable):
        return []
    out, k = [], 0
    for o in obstacles:
        if isinstance(o, MovingObstacle):
            out.append((k, o))
        k += len(o.primitives) if isinstance(o, RigidBody) else 1
    return out


def check_arm(arm: Any, name: str = "arm") -> Any:
    if not (isinstance(arm, DHChain) and hasattr(arm, "primitive_link")):
        raise TypeError(f"{name} must be a Manipulator, got {type(arm).__name__}")
    return arm


def check_name(name: Any) -> str:
    """A family's label: a non-empty string (it keys the rows, results and CollisionRows)."""
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}: {name!r}")
    if not name:
        raise ValueError("name must be a non-empty string")
    return name


class PairFamily:
    """Which primitive pairs one constraint family needs, pruned at ``mu`` (m).

    A subclass gives its candidate pairs (:meth:`candidates`) and, for pairs whose other side
    is fixed or another arm, that side's primitives. ``name`` labels its rows.
    """

    name: str
    mu: float

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        """(ia, ib): the arm's primitive (packed index) and the other side's index of every
        candidate pair (the other side's primitives: this family's own set, or the arm's
        for self pairs)."""
        raise NotImplementedError  # pragma: no cover

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, mu={self.mu})"


def _grid(m: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = np.meshgrid(np.arange(m), np.arange(k), indexing="ij")
    return ia.ravel(), ib.ravel()


class StaticObstacles(PairFamily):
    """The arm against fixed primitives (walls, the chest).

    Args:
        obstacles: Box / Cylinder / Ball objects, a RigidBody, packed arrays, or a sequence.
        mu: AABB pruning distance, m (the thesis's 0.5).
        exclude: (link, primitive index within the link or None for the whole link,
            obstacle index or None for every obstacle) entries that get no row (the chest's
            ``arm.chest_excluded``: pairs whose distance cannot change; see
            ``robots.exclusions``; a pair (link, primitive) means every obstacle).
        name: the family's label (``"external"``; ``"chest"``).
    """

    def __init__(self, obstacles: Any, mu: float = 0.5,
                 exclude: Iterable[tuple[int, int | None]] = (), name: str = "external") -> None:
        self.primitives = as_obstacle_arrays(obstacles)
        #: (index, MovingObstacle) of the obstacles that move (placed each step)
        self.moving = moving_obstacles(obstacles)
        self.mu = as_mu(mu)
        self.exclude = static_exclusions(exclude, "exclude")
        self.name = check_name(name)

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        ia, ib = _grid(arm.n_primitives, len(self.primitives))
        keep = np.ones(ia.shape, dtype=bool)
        check_static_ranges(self.exclude, arm, len(self.primitives), "exclude")
        for link, prim, obst in self.exclude:
            hit = arm.primitive_link[ia] == link
            if prim is not None:
                hit &= arm.primitive_index_in_link[ia] == prim
            if obst is not None:
                hit &= ib == obst
            keep &= ~hit
        return ia[keep], ib[keep]


class SelfPairs(PairFamily):
    """The arm against itself: links i and j >= i + ``min_link_gap`` (adjacent links are kept
    apart by the joint limits), leaving out the model's ``self_excluded_pairs`` (link pairs),
    its ``self_excluded_primitives`` ((link, primitive, link, primitive): one primitive pair
    of two links, the pair a pivot pins together; an arm without the attribute has none) and
    ``excluded`` (entries of either form, see ``robots.exclusions``). ``mu``: the thesis's
    mu_auto, 0.25 m."""

    def __init__(self, mu: float = 0.25, min_link_gap: int = 2,
                 excluded: Iterable[tuple] = (), name: str = "self") -> None:
        self.mu = as_mu(mu)
        if isinstance(min_link_gap, bool) or not isinstance(min_link_gap, (int, np.integer)) \
                or min_link_gap < 1:
            raise ValueError(f"min_link_gap must be an integer >= 1, got {min_link_gap!r}")
        self.min_link_gap = int(min_link_gap)
        self.excluded = self_pair_entries(excluded, "excluded")
        self.name = check_name(name)

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        links, index = arm.primitive_link, arm.primitive_index_in_link
        entries = (list(arm.self_excluded_pairs)
                   + list(getattr(arm, "self_excluded_primitives", ())) + list(self.excluded))
        ia, ib = np.triu_indices(arm.n_primitives, 1)
        keep = (links[ib] - links[ia]) >= self.min_link_gap
        whole, single = set(), []
        for a, pa, b, pb in self_pair_exclusions(entries, arm, "excluded"):
            if pa is None and pb is None:
                whole.add(a * arm.n + b)
            else:
                single.append((a, pa, b, pb))
        if whole:
            keep &= ~np.isin(links[ia] * arm.n + links[ib], sorted(whole))
        for a, pa, b, pb in single:
            for (la, ka), (lb, kb) in (((a, pa), (b, pb)), ((b, pb), (a, pa))):
                hit = (links[ia] == la) & (links[ib] == lb)
                if ka is not None:
                    hit &= index[ia] == ka
                if kb is not None:
                    hit &= index[ib] == kb
                keep &= ~hit
        return ia[keep], ib[keep]


class OtherArm(PairFamily):
    """The arm against another arm (``other``), which moves with its own configuration.
    ``mu``: mu_auto, 0.25 m; ``name`` defaults to ``"arm:<other.name>"``; ``exclude``:
    (link, primitive or None, other_link, other_primitive or None) pairs that get no row, or
    (arm, link, primitive, other arm, other link, other primitive) entries with cart indices
    that apply only to that pair of arms of one cart (``DaVinci.arm_pairs_excluded``: the
    columns of neighbouring arms, which touch by design); see ``robots.exclusions``."""

    def __init__(self, other: Any, mu: float = 0.25, name: str | None = None,
                 exclude: Iterable[tuple] = ()) -> None:
        self.other = check_arm(other, "other")
        self.mu = as_mu(mu)
        self.name = f"arm:{other.name}" if name is None else check_name(name)
        self.exclude = arm_pair_entries(exclude, "exclude")

    def candidates(self, arm: Any) -> tuple[np.ndarray, np.ndarray]:
        if self.other is arm:
            raise ValueError(f"OtherArm {self.name!r}: the other arm is the arm itself "
                             "(use SelfPairs)")
        ia, ib = _grid(arm.n_primitives, self.other.n_primitives)
        keep = np.ones(ia.shape, dtype=bool)
        o = self.other
        for la, pa, lb, pb in pair_exclusions(self.exclude, arm, o, "exclude"):
            hit = (arm.primitive_link[ia] == la) & (o.primitive_link[ib] == lb)
            if pa is not None:
                hit &= arm.primitive_index_in_link[ia] == pa
            if pb is not None:
                hit &= o.primitive_index_in_link[ib] == pb
            keep &= ~hit
        return ia[keep], ib[keep]


def other_arm_families(arm: Any, other_arms: Sequence[Any], mu: float,
                       exclude: Sequence[tuple] | None = None,
                       name: str = "arm_pairs_excluded") -> list[OtherArm]:
    """One :class:`OtherArm` family per arm, named ``"arm:<name>"`` (``"arm:<name>#k"`` where
    two arms share a name, so that no family loses its rows), each without the pairs
    ``exclude`` (entries of ``robots.exclusions.arm_pair_entries``; None: the cart's
    ``arm.cart.arm_pairs_excluded`` when the arm belongs to one, else none), checked here
    (errors name ``name``)."""
    if exclude is None:
        exclude = () if getattr(arm, "cart", None) is None else arm.cart.arm_pairs_excluded
    exclude = arm_pair_entries(exclude, name)
    out: list[OtherArm] = []
    names = [getattr(o, "name", "") for o in other_arms]
    for k, o in enumerate(other_arms):
        check_arm(o, f"other_arms[{k}]")
        if o is arm:
            raise ValueError(f"other_arms[{k}] is the controlled arm itself")
        pair_exclusions(exclude, arm, o, name)        # links and primitives exist
        label = f"arm:{o.name}" if names.count(o.name) == 1 else f"arm:{o.name}#{k}"
        out.append(OtherArm(o, mu, name=label, exclude=exclude))
    return out


def other_configurations(families: Sequence[OtherArm], q_others: Any) -> list[np.ndarray]:
    """One checked configuration (n_i,) per :class:`OtherArm` family, from ``q_others``: a
    sequence in the families' order, a mapping by family name or arm name, or None (each
    arm's ``q0``); errors name the entry."""
    if q_others is None:
        return [f.other.q0 for f in families]
    if isinstance(q_others, Mapping):
        return [_one_q(f.other, q_others.get(f.name, q_others.get(f.other.name, f.other.q0)),
                       f"q_others[{f.name!r}]") for f in families]
    seq = list(q_others)
    if len(seq) != len(families):
        raise ValueError(f"q_others must hold {len(families)} configurations (one per other "
                         f"arm), got {len(seq)}")
    return [_one_q(f.other, v, f"q_others[{i}]") for i, (f, v) in enumerate(zip(families, seq))]


def _one_q(arm: Any, q: Any, name: str) -> np.ndarray:
    q = arm.check_q(q, name)
    if q.ndim != 1:
        raise ValueError(f"{name} must have shape ({arm.n},), got shape {q.shape}")
    return q
