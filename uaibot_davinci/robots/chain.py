"""A general serial chain described by standard Denavit-Hartenberg parameters.

Nothing here knows about the da Vinci: the model in :mod:`.davinci` is data loaded into this
class. Per joint i (0-based) the link transform is

    T_i = Rz(theta_i) Tz(d_i) Rx(alpha_i) Tx(a_i),

where a revolute joint adds q_i to theta_i and a prismatic joint adds q_i to d_i. World frames
(UAIBot's convention):

    world_T_dh[i] = htm @ htm_base_0 @ T_0 @ ... @ T_i,   world_T_eef = world_T_dh[n-1] @ htm_n_eef.

Joint i moves about (or along) the z axis of the frame *before* it: ``htm @ htm_base_0`` for
i = 0, ``world_T_dh[i-1]`` otherwise. A point rigidly attached to link l (the body whose frame is
``world_T_dh[l]``) is moved by joints 0..l; its linear-velocity Jacobian is the thesis's
equation (3.5), written column-wise as z_j x (x - o_j) (revolute) or z_j (prismatic).

Every function accepts one configuration ``(n,)`` or a batch ``(B, n)`` and loops over joints
only, never over configurations.
"""

from __future__ import annotations

from typing import Any, Literal, Sequence

import numpy as np

from .._lazy import LazyModule

from ..validation import as_finite_array, as_htm, as_points, as_vector

#: the compiled kernels, imported on first use (numba loads then)
kernels = LazyModule("uaibot_davinci.robots.kernels")

__all__ = ["DHChain", "REVOLUTE", "PRISMATIC"]

REVOLUTE, PRISMATIC = 0, 1


class DHChain:
    """Serial chain of revolute and prismatic joints (standard DH).

    Args:
        theta, d, alpha, a: DH parameters, each (n,). For a revolute joint ``theta`` is an
            offset added to q; for a prismatic joint ``d`` is.
        joint_types: (n,) of 0 / ``"R"`` (revolute) or 1 / ``"P"`` (prismatic), or a string
            such as ``"PRRRP"``.
        htm: (4, 4) world pose of the chain's mount (UAIBot's ``robot.htm``).
        htm_base_0: (4, 4) pose of the frame of joint 0 relative to ``htm``.
        htm_n_eef: (4, 4) end-effector pose relative to the last DH frame.
        joint_limits: (n, 2) [min, max] per joint, rad or m.
        q0: (n,) default configuration.
        name: a label.
    """

    def __init__(
        self,
        theta: Any,
        d: Any,
        alpha: Any,
        a: Any,
        joint_types: Any,
        htm: Any = None,
        htm_base_0: Any = None,
        htm_n_eef: Any = None,
        joint_limits: Any = None,
        q0: Any = None,
        name: str = "chain",
    ) -> None:
        theta = as_vector(theta, "theta")
        n = theta.shape[0]
        if n == 0:
            raise ValueError("a chain needs at least one joint (theta has shape (0,))")
        # the DH data are read-only arrays: the per-step kinematics caches tables built from
        # them, so a change goes through set_dh, which rebuilds those tables
        self._dh = {"theta": theta, "d": as_vector(d, "d", n), "alpha": as_vector(alpha, "alpha", n),
                    "a": as_vector(a, "a", n), "joint_types": _parse_joint_types(joint_types, n)}
        for key, v in self._dh.items():
            self._dh[key] = v = v.copy()     # never freeze the caller's own array
            v.setflags(write=False)
        self._htm_base_0 = np.eye(4) if htm_base_0 is None else as_htm(htm_base_0, "htm_base_0")
        self.htm = np.eye(4) if htm is None else htm
        self.htm_n_eef = np.eye(4) if htm_n_eef is None else as_htm(htm_n_eef, "htm_n_eef")
        if joint_limits is None:
            joint_limits = np.tile([-np.inf, np.inf], (n, 1))
        lim = np.asarray(joint_limits, dtype=np.float64)
        if lim.shape != (n, 2) or np.any(np.isnan(lim)) or np.any(lim[:, 0] > lim[:, 1]):
            raise ValueError(
                f"joint_limits must have shape ({n}, 2) with min <= max per row, got {lim.shape}"
            )
        self.joint_limits = lim
        self.q0 = np.zeros(n) if q0 is None else as_vector(q0, "q0", n)
        self.name = str(name)
        self._refresh_fk_tables()

    theta = property(lambda self: self._dh["theta"], doc="(n,) DH theta offsets, rad (read-only).")
    d = property(lambda self: self._dh["d"], doc="(n,) DH d offsets, m (read-only).")
    alpha = property(lambda self: self._dh["alpha"], doc="(n,) DH alpha, rad (read-only).")
    a = property(lambda self: self._dh["a"], doc="(n,) DH a, m (read-only).")
    joint_types = property(lambda self: self._dh["joint_types"],
                           doc="(n,) REVOLUTE (0) or PRISMATIC (1) per joint (read-only).")

    def set_dh(self, **values: Any) -> None:
        """Change DH data (``theta``, ``d``, ``alpha``, ``a``: (n,) arrays; ``joint_types``)."""
        n = self.n
        for key, value in values.items():
            if key not in self._dh:
                raise ValueError(f"set_dh takes theta, d, alpha, a, joint_types; got {key!r}")
            arr = (_parse_joint_types(value, n) if key == "joint_types"
                   else as_vector(value, key, n).copy())
            arr.setflags(write=False)
            self._dh[key] = arr
        self._refresh_fk_tables()

    def _refresh_fk_tables(self) -> None:
        """Constant inputs of the compiled kinematics, from the DH data."""
        self._cos_alpha = np.cos(self.alpha)
        self._sin_alpha = np.sin(self.alpha)
        # writable contiguous copies for the kernels (numba's fast argument path skips
        # read-only arrays); ``revolute`` gives users a read-only view
        self._fk = tuple(np.ascontiguousarray(x).copy() for x in (
            self.theta, self.d, self._cos_alpha, self._sin_alpha, self.a,
            self.joint_types == REVOLUTE))
        self._revolute = self._fk[5].view()
        self._revolute.setflags(write=False)
        self._kernel_dh = self._fk + (self._htm_base,)

    @property
    def kernel_dh(self) -> tuple:
        """The arrays the compiled kinematics read: ``(theta, d, cos_alpha, sin_alpha, a,
        revolute)`` (n,) and ``base`` (4, 4) = ``htm @ htm_base_0``.

        One tuple, the same object until :meth:`set_dh` or a new ``htm`` replaces it (a
        caller that copies the tables into its own may compare it by identity to know when
        to copy again). Writable (numba's fast argument path skips read-only arrays) but
        never to be modified: the read-only properties are for users.
        """
        return self._kernel_dh

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.theta.shape[0])

    @property
    def revolute(self) -> np.ndarray:
        """(n,) bool: True for revolute joints, False for prismatic ones."""
        return self._revolute

    @property
    def htm(self) -> np.ndarray:
        """(4, 4) world pose of the chain's mount; assigning it moves the chain."""
        return self._htm

    @htm.setter
    def htm(self, value: Any) -> None:
        self._htm = as_htm(value, "htm")
        self._htm_base = self._htm @ self._htm_base_0
        if hasattr(self, "_fk"):
            self._kernel_dh = self._fk + (self._htm_base,)

    @property
    def htm_base_0(self) -> np.ndarray:
        """(4, 4) pose of the frame of joint 0 relative to ``htm``."""
        return self._htm_base_0

    @property
    def htm_base(self) -> np.ndarray:
        """(4, 4) world pose of the frame before joint 0 (``htm @ htm_base_0``)."""
        return self._htm_base.copy()

    def check_q(self, q: Any, name: str = "q") -> np.ndarray:
        """Validate a configuration (n,) or batch (B, n); return it as float64."""
        arr = as_finite_array(q, name)
        if arr.ndim == 2 and arr.shape[1] == 1 and arr.shape[0] == self.n:
            arr = arr.reshape(self.n)  # UAIBot-style column vector
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n:
            raise ValueError(
                f"{name} must have shape ({self.n},) or (B, {self.n}) for {self.name!r}, "
                f"got shape {arr.shape}"
            )
        return arr

    def within_limits(self, q: Any) -> np.ndarray | bool:
        """True where q (n,) or each row of (B, n) lies inside the joint limits (inclusive)."""
        q = self.check_q(q)
        ok = np.all((q >= self.joint_limits[:, 0]) & (q <= self.joint_limits[:, 1]), axis=-1)
        return bool(ok) if q.ndim == 1 else ok

    def limit_violation(self, q: Any) -> np.ndarray:
        """How far each joint lies outside its limits (0 inside), same shape as q."""
        q = self.check_q(q)
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        return np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0)

    # ------------------------------------------------------------ kinematics
    def frames(self, q: np.ndarray) -> np.ndarray:
        """All frames of an already validated q (n,) or (..., n): (..., n+1, 4, 4).

        Index 0 is the frame before joint 0 (``htm_base``), index i+1 is ``world_T_dh[i]``.
        This is the hot-path entry (no input check; compiled, see ``robots.kernels``); the
        public methods call it.
        """
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.n:       # the kernel would write out of bounds
            raise ValueError(f"q must have shape ({self.n},) or (..., {self.n}) for "
                             f"{self.name!r}, got shape {q.shape}")
        theta, d, ca, sa, a, rev = self._fk
        if q.ndim == 1:
            out = np.empty((self.n + 1, 4, 4))
            kernels.dh_frames(theta, d, ca, sa, a, rev, self._htm_base, q, out)
            return out
        batch = q.shape[:-1]
        Q = np.ascontiguousarray(q.reshape(-1, self.n))
        out = np.empty((Q.shape[0], self.n + 1, 4, 4))
        kernels.dh_frames_batch(theta, d, ca, sa, a, rev, self._htm_base, Q, out)
        return out.reshape(batch + (self.n + 1, 4, 4))

    def frames_into(self, q: np.ndarray, out: np.ndarray) -> None:
        """:meth:`frames` of one validated q (n,) written into ``out`` (n+1, 4, 4)."""
        if q.shape != (self.n,) or out.shape != (self.n + 1, 4, 4):
            raise ValueError(f"frames_into needs q ({self.n},) and out ({self.n + 1}, 4, 4), "
                             f"got {q.shape} and {out.shape}")
        theta, d, ca, sa, a, rev = self._fk
        kernels.dh_frames(theta, d, ca, sa, a, rev, self._htm_base, q, out)

    def fkm(self, q: Any, axis: Literal["eef", "dh"] = "eef") -> np.ndarray:
        """Forward kinematics in world coordinates.

        Args:
            q: (n,) or (B, n) joint configuration.
            axis: ``"eef"`` for the end effector, ``"dh"`` for the frame after each joint.

        Returns:
            ``"eef"``: (4, 4) or (B, 4, 4). ``"dh"``: (n, 4, 4) or (B, n, 4, 4).
        """
        q = self.check_q(q)
        F = self.frames(q)
        if axis == "eef":
            return F[..., self.n, :, :] @ self.htm_n_eef
        if axis == "dh":
            return F[..., 1:, :, :]
        raise ValueError(f"axis must be 'eef' or 'dh', got {axis!r}")

    def jac_points_from_frames(self, F: np.ndarray, links: np.ndarray,
                               points: np.ndarray) -> np.ndarray:
        """Linear-velocity Jacobians of world points rigidly attached to links.

        Args:
            F: (..., n+1, 4, 4) from :meth:`frames`.
            links: (k,) int, the link (0..n-1) each point is attached to.
            points: (..., k, 3) world positions of the points, m.

        Returns:
            (..., k, 3, n): d(point)/dq; columns of joints beyond the point's link are zero.
        """
        Z = F[..., :-1, :3, 2]  # (..., n, 3) joint axes
        O = F[..., :-1, :3, 3]  # (..., n, 3) joint origins
        diff = points[..., :, None, :] - O[..., None, :, :]  # (..., k, n, 3)
        lin = np.where(self._revolute[:, None], np.cross(Z[..., None, :, :], diff),
                       Z[..., None, :, :])
        mask = np.arange(self.n)[None, :] <= np.asarray(links)[:, None]  # (k, n)
        lin = lin * mask[..., None]
        return np.swapaxes(lin, -1, -2)

    def eef_jacobian_from_frames(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector pose (4, 4) and geometric Jacobian (6, n) from the frames (n+1, 4, 4)
        of one configuration (the controller's per-step path; :meth:`jac_geo` is the checked,
        batched entry)."""
        T = np.empty((4, 4))
        J = np.empty((6, self.n))
        kernels.eef_jacobian(F, self._fk[5], self.htm_n_eef, T, J)
        return T, J

    def jac_point(self, q: Any, link: int, point: Any) -> np.ndarray:
        """Jacobian (3, n) of a world point (3,) rigidly attached to ``link`` at configuration q.

        For a batch q (B, n) pass points (B, 3) or one point (3,); returns (B, 3, n).
        """
        q = self.check_q(q)
        link = self._check_link(link)
        F = self.frames(q)
        if q.ndim == 1:
            p = as_vector(point, "point", 3)
            return self.jac_points_from_frames(F, np.array([link]), p[None, :])[0]
        p = as_finite_array(point, "point")
        if p.shape == (3,):
            p = np.broadcast_to(p, (q.shape[0], 3))
        if p.shape != (q.shape[0], 3):
            raise ValueError(f"point must have shape (3,) or ({q.shape[0]}, 3), got {p.shape}")
        return self.jac_points_from_frames(F, np.array([link]), p[:, None, :])[:, 0]

    def jac_points(self, q: Any, links: Sequence[int] | np.ndarray, points: Any) -> np.ndarray:
        """Jacobians (k, 3, n) of k world points (k, 3), point i attached to ``links[i]``."""
        q = self.check_q(q)
        if q.ndim != 1:
            raise ValueError(f"q must have shape ({self.n},) for jac_points, got {q.shape}")
        pts = as_points(points, "points")
        links = np.asarray(links, dtype=np.int64).reshape(-1)
        if links.shape[0] != pts.shape[0]:
            raise ValueError(f"links must have shape ({pts.shape[0]},), got {links.shape}")
        for link in links:
            self._check_link(int(link))
        return self.jac_points_from_frames(self.frames(q), links, pts)

    def jac_geo(self, q: Any, axis: Literal["eef", "dh"] = "eef") -> np.ndarray:
        """Geometric Jacobian [linear; angular] in world coordinates.

        Args:
            q: (n,) or (B, n).
            axis: ``"eef"``: Jacobian of the end-effector frame, (6, n) or (B, 6, n).
                ``"dh"``: of every DH frame origin, (n, 6, n) or (B, n, 6, n).
        """
        q = self.check_q(q)
        F = self.frames(q)
        if axis == "eef":
            links = np.array([self.n - 1])
            pts = (F[..., self.n, :, :] @ self.htm_n_eef)[..., None, :3, 3]
        elif axis == "dh":
            links = np.arange(self.n)
            pts = F[..., 1:, :3, 3]
        else:
            raise ValueError(f"axis must be 'eef' or 'dh', got {axis!r}")
        lin = self.jac_points_from_frames(F, links, pts)  # (..., k, 3, n)
        Z = F[..., :-1, :3, 2]
        ang_cols = Z * self._revolute[:, None]  # (..., n, 3)
        mask = np.arange(self.n)[None, :] <= links[:, None]  # (k, n)
        ang = np.swapaxes(ang_cols[..., None, :, :] * mask[..., None], -1, -2)
        J = np.concatenate([lin, ang], axis=-2)
        return J[..., 0, :, :] if axis == "eef" else J

    # ------------------------------------------------------------- helpers
    def _check_link(self, link: Any) -> int:
        if isinstance(link, bool) or not isinstance(link, (int, np.integer)):
            raise ValueError(f"link must be an integer in 0..{self.n - 1}, got {link!r}")
        if not 0 <= int(link) < self.n:
            raise ValueError(f"link must be in 0..{self.n - 1} for {self.name!r}, got {link}")
        return int(link)

    def __repr__(self) -> str:
        types = "".join("R" if t == REVOLUTE else "P" for t in self.joint_types)
        return f"{type(self).__name__}(name={self.name!r}, n={self.n}, joints={types!r})"


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (k, 3) arrays (cheaper than np.cross for small k)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _parse_joint_types(joint_types: Any, n: int) -> np.ndarray:
    if isinstance(joint_types, str):
        joint_types = list(joint_types)
    out = []
    for i, t in enumerate(joint_types):
        if t in (0, "R", "r"):
            out.append(REVOLUTE)
        elif t in (1, "P", "p"):
            out.append(PRISMATIC)
        else:
            raise ValueError(f"joint_types[{i}] must be 'R'/0 or 'P'/1, got {t!r}")
    if len(out) != n:
        raise ValueError(f"joint_types must have {n} entries, got {len(out)}")
    return np.array(out, dtype=np.int64)
