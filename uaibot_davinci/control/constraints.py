"""Constraint families: each turns the state of one step into QP rows.

A family returns :class:`Rows`: inequalities ``G qdot <= h`` or equalities ``A qdot = b``.
The controller only stacks them (the split of mink's ``Limit``). Thesis equations:

- :class:`CollisionRows` (3.8)-(3.9): -J_Psi qdot <= eta (Psi - d_safe), one row per pair that
  survived AABB pruning, for the external obstacles, the chest, the arm itself or another arm.
- :class:`JointLimitRows` (3.11): xi (q_min - q) <= qdot <= xi (q_max - q): simple bounds
  on qdot, which the controller's compiled path hands to the solver as such
  (``control.kernels.joint_limit_bounds``); :meth:`JointLimitRows.rows` gives them as rows.
- :class:`CouplingRows` (3.12)-(3.16): the parallelogram as true equalities
  qdot_f - r qdot_l = -sigma ((q_f - r q_l) - delta), delta measured at the reference (initial)
  configuration. (The thesis writes them as two inequalities each and drops one row.)
- :class:`SetupLockRows`: qdot = 0 on the setup joints (the real robot's mode).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..robots.distance_rows import DistanceRows, PairFamily
from ..robots.manipulator import Manipulator
from .._lazy import LazyModule
from ..validation import as_gain

#: the compiled row kernels, imported on first use
robot_kernels = LazyModule("uaibot_davinci.robots.kernels")

__all__ = ["Rows", "StepState", "Constraint", "CollisionRows", "DistanceConstraint",
           "JointLimitRows", "VelocityLimits", "CouplingRows", "SetupLockRows",
           "check_collision_families", "check_mu_band", "BAND_SPEED"]


@dataclass(frozen=True, slots=True)
class Rows:
    """QP rows of one family: ``G qdot <= h`` (``equality=False``) or ``G qdot = h``.

    G: (m, n); h: (m,).
    """

    G: np.ndarray
    h: np.ndarray
    equality: bool = False

    def __len__(self) -> int:
        return self.h.shape[0]


@dataclass(slots=True)
class StepState:
    """What a family or a task may read in one step: the arm, q (n,), its frames (n+1, 4, 4),
    the reference configuration q_ref (n,), the distance rows of every pair family, the
    step's length dt (s; None when the QP is built outside a run, e.g.
    ``QPController.build``), so that a row may speak of where the step ends, q + dt qdot (a
    position limit, say), and the time t (s) the step starts at."""

    arm: Manipulator
    q: np.ndarray
    F: np.ndarray
    q_ref: np.ndarray
    distances: Mapping[str, DistanceRows] = field(default_factory=dict)
    dt: float | None = None
    t: float = 0.0


class Constraint(ABC):
    """A family of rows. ``name`` identifies it in the per-step row counts.

    A built-in family also names the compiled path that writes the same rows without
    calling :meth:`rows` (``compiled``: ``"collision"``, ``"joint_limits"``,
    ``"velocity_limits"``, ``"coupling"``, ``"setup_lock"``); the controller dispatches by
    :meth:`compiled_family`, so a subclass keeps the fast path unless it redefines
    :meth:`rows` (its rows are then stacked from :meth:`rows`, as a user's family's).
    """

    name: str = "constraint"
    #: the compiled path that writes this class's rows (None: :meth:`rows`, in Python)
    compiled: str | None = None
    #: the family measures distances (``distance(state)``, ``d_safe``) that the controller
    #: checks at every step's end, as the built-in collision families' (a
    #: :class:`DistanceConstraint`)
    checks_distance: bool = False

    @abstractmethod
    def rows(self, state: StepState) -> Rows:
        """The family's rows at this step."""

    def compiled_family(self) -> str | None:
        """The compiled path the controller may write this family's rows with: ``compiled``,
        when this object's :meth:`rows` is the one of the class that declared it (the
        compiled path writes exactly those rows); None otherwise."""
        name = self.compiled
        if name is None:
            return None
        owner = next(k for k in type(self).__mro__ if "compiled" in vars(k))
        return name if type(self).rows is owner.rows else None


def _empty(n: int, equality: bool = False) -> Rows:
    return Rows(np.zeros((0, n)), np.zeros(0), equality)


def distance_gains(eta: Any, d_safe: Any, recovery: Any) -> tuple[float, float, tuple]:
    """A distance family's gains, checked: eta > 0, d_safe >= 0 (m), and ``recovery`` =
    (v_min, v_max) in m/s with 0 <= v_min <= v_max (errors name each)."""
    eta, d_safe = as_gain(eta, "eta"), as_gain(d_safe, "d_safe", allow_zero=True)
    try:
        v_min, v_max = recovery
    except (TypeError, ValueError) as exc:
        raise TypeError(f"recovery must be (v_min, v_max) in m/s, got {recovery!r}") from exc
    v_min, v_max = as_gain(v_min, "recovery[0]", allow_zero=True), as_gain(v_max, "recovery[1]")
    if v_min > v_max:
        raise ValueError(f"recovery must have v_min <= v_max, got {recovery!r}")
    return eta, d_safe, (v_min, v_max)


class CollisionRows(Constraint):
    """-J_Psi qdot <= eta (Psi - d_safe) for the pairs of one distance family (3.8)-(3.9).

    A pair that is already violated (closer than d_safe - 0.1 mm, or inside: Psi is signed)
    gets a recovery row instead: Psi' >= eta (d_safe - Psi) clipped to [v_min, v_max]
    (``recovery``, m/s), so it leaves in finite time at a bounded speed
    (``robots.kernels.collision_bound``).

    Args:
        family: which pairs: a :class:`~uaibot_davinci.robots.distance_rows.PairFamily` of the
            controller's engine, or its name (``"external"``, ``"chest"``, ``"self"``,
            ``"arm:<name>"``).
        eta: the gain (1/s); d_safe: the distance kept, m.
        recovery: (v_min, v_max), m/s, of a violated pair's recovery.
    """

    def __init__(self, family: "PairFamily | str", eta: float = 0.5, d_safe: float = 0.01,
                 recovery: tuple[float, float] = (0.01, 0.05)) -> None:
        self.eta, self.d_safe, self.recovery = distance_gains(eta, d_safe, recovery)
        if isinstance(family, PairFamily):
            self.family: PairFamily | str = family
            self.name = family.name
        elif isinstance(family, str):
            self.family = self.name = family
        else:
            raise TypeError(f"family must be a PairFamily or its name, got {type(family).__name__}")

    compiled = "collision"

    def compiled_family(self) -> str | None:
        """``"collision"`` for rows of one of the engine's :class:`PairFamily` objects (the
        distance kernel writes them); a family given by name is stacked from :meth:`rows`."""
        return super().compiled_family() if isinstance(self.family, PairFamily) else None

    def rows(self, state: StepState) -> Rows:
        dist = state.distances
        if hasattr(dist, "slice"):                      # the engine's StepDistances
            try:
                d, jac = dist.slice(self.family)
            except KeyError:
                return _empty(state.arm.n)
        else:
            rows = dist.get(self.name)
            if rows is None:
                return _empty(state.arm.n)
            d, jac = rows.dist, rows.jac
        h = np.empty(len(d))
        robot_kernels.collision_bounds(self.eta, self.d_safe, np.ascontiguousarray(d),
                                       *self.recovery, h)
        return Rows(-jac, h)


class DistanceConstraint(Constraint):
    """A family of collision-like rows from distances it measures itself (a port's, a
    plane's, ...): -grad d qdot <= eta (d - d_safe), one row per distance, with the recovery
    rows of :class:`CollisionRows` for a distance already below d_safe.

    A subclass gives :meth:`distance`: the distances (m,) and their gradients (m, n) at the
    step's state. Because the family declares them (``checks_distance``), the controller
    checks every step's end against them as it checks the built-in families (the true
    distances at q + dt qdot: rows added and the QP solved again, then the step shortened;
    ``guarantee.enforce_measured``), so the bound holds beyond first order.

    Args:
        eta: the gain (1/s); d_safe: the distance kept, m; recovery: (v_min, v_max), m/s.
        name: the family's name in row counts.
    """

    checks_distance = True

    def __init__(self, eta: float = 0.5, d_safe: float = 0.01,
                 recovery: tuple[float, float] = (0.01, 0.05), name: str = "distance") -> None:
        self.eta, self.d_safe, self.recovery = distance_gains(eta, d_safe, recovery)
        if not isinstance(name, str) or not name:
            raise TypeError(f"name must be a non-empty str, got {name!r}")
        self.name = name

    @abstractmethod
    def distance(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """The distances d (m,), m, and their gradients dd/dq (m, n) at the state's q (the
        same m at every q)."""

    def rows(self, state: StepState) -> Rows:
        d, grad = self.distance(state)
        d = np.ascontiguousarray(d, dtype=np.float64).reshape(-1)
        grad = np.asarray(grad, dtype=np.float64).reshape(len(d), state.arm.n)
        h = np.empty(len(d))
        robot_kernels.collision_bounds(self.eta, self.d_safe, d, *self.recovery, h)
        return Rows(-grad, h)


def check_collision_families(constraints: Sequence[Constraint], families: Sequence[PairFamily],
                             mu_names: Mapping[int, str] | None = None) -> None:
    """Refuse collision rows that would silently leave pairs unguarded.

    Each :class:`CollisionRows` among ``constraints`` must refer to a family of
    ``families`` (the controller's distance engine): the very object, or the name of one. A
    name that matches none (``CollisionRows("externl")``) would write no rows and raise
    nothing, the arm driving through the walls. And the family's pruning distance mu must
    exceed the rows' d_safe: a pair whose AABBs are farther apart than mu gets no row and no
    check, so pairs between mu and d_safe could close in unseen.

    Args:
        constraints: the controller's constraint families (others are skipped).
        families: the distance engine's pair families.
        mu_names: ``id(family) -> the argument that set its mu`` (``"mu"``, ``"mu_auto"``),
            so that the error names what the user passed; otherwise it names the family.

    Raises:
        ValueError: naming the unknown family and the known names, or the mu that is too
            small.
    """
    names = [f.name for f in families]
    for c in constraints:
        if not isinstance(c, CollisionRows):
            continue
        found = _family_of(c, families, names)
        if not found.mu > c.d_safe:
            what = (mu_names or {}).get(id(found), f"mu of family {found.name!r}")
            raise ValueError(f"{what} ({found.mu:g} m) must be larger than d_safe "
                             f"({c.d_safe:g} m) of the {found.name!r} rows: pairs between "
                             "mu and d_safe would get no row and no check")


def _family_of(c: "CollisionRows", families: Sequence[PairFamily], names: list) -> PairFamily:
    """The family of ``families`` the rows ``c`` refer to (the object, or its name)."""
    fam = c.family
    if isinstance(fam, PairFamily):
        found = next((f for f in families if f is fam), None)
        if found is None:
            raise ValueError(f"CollisionRows family {fam.name!r} is not one of this "
                             f"controller's distance families {names}: give it in "
                             "constraints=[...], whose families the controller measures")
    else:
        found = next((f for f in families if f.name == fam), None)
        if found is None:
            raise ValueError(f"CollisionRows family {fam!r} matches no family of this "
                             f"controller; the known names are {names}")
    return found


#: The speed (m/s) at which a point of the arm must be able to move relative to a pair its
#: broad phase pruned (:func:`check_mu_band`): below it steps are cut to a crawl (held out,
#: d_safe 0.01 m: bands of 0.1 and 2 mm at dt 0.1 s froze the arm, 10 mm at dt 0.1 and 0.2 s
#: ran normally).
BAND_SPEED = 0.04


def check_mu_band(constraints: Sequence[Constraint], families: Sequence[PairFamily],
                  dt: float, mu_names: Mapping[int, str] | None = None) -> None:
    """Refuse a pruning distance mu that leaves no room for a step of ``dt`` s.

    A pair beyond mu is seen only through the band mu - d_safe: the step's path check
    bounds its distance by mu less how far the two move, so a band thinner than what one
    step travels cuts every step short and the arm stands frozen, silently (held out: mu
    0.0101 and 0.012 m at dt 0.1 s with d_safe 0.01 m). mu must be at least d_safe plus
    what a point of the arm moving at :data:`BAND_SPEED` travels in one step.

    Raises:
        ValueError: naming ``mu`` / ``mu_auto`` (or the family), the band and what dt needs.
    """
    names = [f.name for f in families]
    for c in constraints:
        if not isinstance(c, CollisionRows):
            continue
        found = _family_of(c, families, names)
        need = c.d_safe + BAND_SPEED * dt
        if found.mu < need:
            what = (mu_names or {}).get(id(found), f"mu of family {found.name!r}")
            raise ValueError(
                f"{what} ({found.mu:g} m) leaves {1e3 * (found.mu - c.d_safe):.3g} mm above "
                f"d_safe ({c.d_safe:g} m) of the {found.name!r} rows: a pair beyond mu is seen "
                f"only through that band, too thin for a step of dt = {dt:g} s (the steps "
                f"would be cut to nothing); give {what} >= {need:.4g} m (d_safe + "
                f"{BAND_SPEED:g} m/s x dt) or a shorter dt")


class JointLimitRows(Constraint):
    """xi (q_min - q) <= qdot <= xi (q_max - q) (3.11); infinite limits give no row."""

    name = "joint_limits"
    compiled = "joint_limits"

    def __init__(self, xi: float = 1.0) -> None:
        self.xi = as_gain(xi, "xi")
        # (arm, its limits when cached, G, finite upper limits, mask, lower, mask): rebuilt
        # when the arm or its limits change
        self._cache: tuple | None = None

    def rows(self, state: StepState) -> Rows:
        arm, q = state.arm, state.q
        cache = self._cache
        if cache is None or cache[0] is not arm or not np.array_equal(cache[1], arm.joint_limits):
            lim = np.array(arm.joint_limits, dtype=np.float64)
            lo, hi = lim[:, 0], lim[:, 1]
            up, dn = np.isfinite(hi), np.isfinite(lo)
            eye = np.eye(arm.n)
            cache = self._cache = (arm, lim, np.vstack([eye[up], -eye[dn]]), hi[up], up, lo[dn], dn)
        _, _, G, hi, up, lo, dn = cache
        h = np.concatenate([self.xi * (hi - q[up]), self.xi * (q[dn] - lo)])
        return Rows(G, h)


class VelocityLimits(Constraint):
    """|qdot_i| <= v_i: the joints' speed limits, as bounds on qdot.

    ``limits``: (n,) speeds (rad/s or m/s; inf: none), or None for the arm's model data
    (``arm.velocity_limits``). Bounding the speed bounds the motion of one step, hence the
    error of the linearised collision rows. With the joint limits the controller clips both
    to [-v, v], so a joint outside its limits returns at most at v.
    """

    name = "velocity_limits"
    compiled = "velocity_limits"
    _checked: np.ndarray | None = None     # the speeds array last checked (speeds)

    def __init__(self, limits: Any = None) -> None:
        self.limits = None if limits is None else np.array(limits, dtype=np.float64).reshape(-1)
        if self.limits is not None and (np.isnan(self.limits).any() or (self.limits <= 0).any()):
            raise ValueError(f"velocity_limits (VelocityLimits' limits) must be positive "
                             f"speeds (inf: none), got {limits!r}")

    def speeds(self, arm: Manipulator) -> np.ndarray:
        """(n,) the limits this family applies to ``arm``."""
        v = arm.velocity_limits if self.limits is None else self.limits
        if v is self._checked:            # (checked once per array: a step reads them)
            return v
        if v.shape != (arm.n,):
            raise ValueError(f"velocity_limits (VelocityLimits' limits) must have shape "
                             f"({arm.n},), got {v.shape}")
        self._checked = v
        return v

    def rows(self, state: StepState) -> Rows:
        v = self.speeds(state.arm)
        fin = np.isfinite(v)
        eye = np.eye(state.arm.n)
        return Rows(np.vstack([eye[fin], -eye[fin]]), np.concatenate([v[fin], v[fin]]))


class CouplingRows(Constraint):
    """Parallelogram equalities (3.12)-(3.16): qdot_f - r qdot_l = -sigma (e_f - delta_f).

    e_f = q_f - r q_l; delta_f is e_f at the reference configuration (the run's start).
    """

    name = "coupling"
    compiled = "coupling"

    def __init__(self, sigma: float = 0.2) -> None:
        self.sigma = as_gain(sigma, "sigma", allow_zero=True)

    def rows(self, state: StepState) -> Rows:
        arm, q, q0 = state.arm, state.q, state.q_ref
        if not arm.couplings:
            return _empty(arm.n, equality=True)
        G = np.zeros((len(arm.couplings), arm.n))
        h = np.zeros(len(arm.couplings))
        for i, c in enumerate(arm.couplings):
            G[i, c.follower] = 1.0
            G[i, c.leader] = -c.ratio
            err = (q[c.follower] - c.ratio * q[c.leader]) - (q0[c.follower] - c.ratio * q0[c.leader])
            h[i] = -self.sigma * err
        return Rows(G, h, equality=True)


class SetupLockRows(Constraint):
    """qdot = 0 on the setup joints: staff position them, the controller leaves them alone."""

    name = "setup_lock"
    compiled = "setup_lock"

    def rows(self, state: StepState) -> Rows:
        idx = state.arm.setup_joints
        return Rows(np.eye(state.arm.n)[idx], np.zeros(len(idx)), equality=True)
