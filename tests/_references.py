"""Independent references for the distance tests: written from the shapes' definitions,
sharing no code with the library's kernels.

- :func:`exact_distance`: the distance of two primitives as the second-order-cone program
  min s s.t. ||x_a - x_b|| <= s, x_a in A, x_b in B (box: 6 linear inequalities; cylinder:
  2 linear + one 3-dimensional cone; ball: one 4-dimensional cone), by cvxopt;
- :func:`support`, :func:`translation_to_separate`, :func:`brute_depth`,
  :func:`signed_distance`: support functions and a direction search for penetration depth;
- :func:`sat_depth`: the exact penetration depth of two boxes (separating axes);
- :func:`random_pose`, :func:`random_primitive`: the random primitives the collision tests
  draw; :func:`coal_geometry`: a primitive as the optional ``coal`` package's shape.
"""

import numpy as np
from cvxopt import matrix, solvers

from uaibot_davinci.collision import Ball, Box, Capsule, Cylinder

from _geometry import rand_rot


def random_pose(rng, p):
    """(4, 4): a uniformly random rotation about the point p (3,)."""
    H = np.eye(4)
    H[:3, :3], H[:3, 3] = rand_rot(rng), p
    return H


def random_primitive(kind, rng, H):
    """A primitive of ``kind`` ("box", "cylinder" or "cyl", "ball", "capsule") at pose H,
    its sizes drawn uniformly in [0.02, 0.3] m (radii half that): three draws whatever the
    kind, so that a sequence of pairs does not depend on the kinds."""
    s = rng.uniform(0.02, 0.3, 3)
    if kind == "box":
        return Box(H, *s)
    if kind in ("cylinder", "cyl"):
        return Cylinder(H, s[0] / 2, s[1])
    if kind == "ball":
        return Ball(H, s[0] / 2)
    if kind == "capsule":
        return Capsule(H, s[0] / 2, s[1])
    raise ValueError(f"unknown primitive kind {kind!r}")


def coal_geometry(coal, p):
    """The ``coal`` module's shape of a primitive (coal's cylinder and capsule are along z
    with the full height, as ours)."""
    if isinstance(p, Box):
        return coal.Box(p.width, p.depth, p.height)
    if isinstance(p, Cylinder):
        return coal.Cylinder(p.radius, p.height)
    if isinstance(p, Capsule):
        return coal.Capsule(p.radius, p.height)
    return coal.Sphere(p.radius)


def _constraints(prim, off, nvar):
    rot, c = prim.htm[:3, :3], prim.htm[:3, 3]
    gl, hl, cones = [], [], []

    def sel(mat):
        out = np.zeros((mat.shape[0], nvar))
        out[:, off:off + 3] = mat
        return out

    if isinstance(prim, Box):
        gl += [sel(rot.T), sel(-rot.T)]
        hl += [prim.half + rot.T @ c, prim.half - rot.T @ c]
    elif isinstance(prim, Cylinder):
        hz = prim.height / 2
        gl += [sel(rot.T[2:3]), sel(-rot.T[2:3])]
        hl += [np.array([hz + rot.T[2] @ c]), np.array([hz - rot.T[2] @ c])]
        g = np.zeros((3, nvar))
        g[1:, off:off + 3] = -rot.T[:2]
        cones.append((g, np.concatenate(([prim.radius], -rot.T[:2] @ c))))
    else:
        g = np.zeros((4, nvar))
        g[1:, off:off + 3] = -np.eye(3)
        cones.append((g, np.concatenate(([prim.radius], -c))))
    return gl, hl, cones


def exact_distance(pa, pb):
    """(distance, x_a, x_b) of two primitives by cvxopt."""
    nvar = 7
    gl, hl, cones = _constraints(pa, 0, nvar)
    g2, h2, c2 = _constraints(pb, 3, nvar)
    gl, hl, cones = gl + g2, hl + h2, cones + c2
    g = np.zeros((4, nvar))
    g[0, 6] = -1.0
    g[1:, 0:3] = -np.eye(3)
    g[1:, 3:6] = np.eye(3)
    c = np.zeros(nvar)
    c[6] = 1.0
    kw = {}
    if gl:
        kw = {"Gl": matrix(np.vstack(gl)), "hl": matrix(np.concatenate(hl))}
    gq = [matrix(x) for x, _ in cones + [(g, np.zeros(4))]]
    hq = [matrix(y) for _, y in cones + [(g, np.zeros(4))]]
    saved = dict(solvers.options)
    for tol in (1e-10, 3e-10, 1e-9, 1e-8):
        solvers.options.update(show_progress=False, abstol=tol, reltol=tol, feastol=tol,
                               maxiters=100)
        try:
            sol = solvers.socp(matrix(c), Gq=gq, hq=hq, **kw)
        except (ValueError, ArithmeticError):
            continue
        finally:
            solvers.options.clear()
            solvers.options.update(saved)
        if sol["status"] == "optimal":
            z = np.array(sol["x"]).ravel()
            return float(np.linalg.norm(z[:3] - z[3:6])), z[:3], z[3:6]
    return 0.0, None, None          # the cone apex (overlap) defeats the solver: intersecting


def support(prim, n):
    """max over the primitive of n . x, for world directions n (k, 3): written here from the
    shapes' definitions, independently of the kernels."""
    c, rot = prim.htm[:3, 3], prim.htm[:3, :3]
    m = n @ rot                                              # local directions
    if isinstance(prim, Box):
        h = np.abs(m) @ (np.array([prim.width, prim.depth, prim.height]) / 2)
    elif isinstance(prim, Cylinder):
        h = prim.radius * np.hypot(m[:, 0], m[:, 1]) + prim.height / 2 * np.abs(m[:, 2])
    else:
        h = prim.radius * np.linalg.norm(m, axis=1)
    return h + n @ c


def translation_to_separate(pa, pb, n):
    """(k,) how far A must move along unit directions n (k, 3) to stop overlapping B: the
    highest point of B minus the lowest point of A along n (any n: >= the depth)."""
    return support(pb, n) + support(pa, -n)


def brute_depth(pa, pb, rng=None, n_dir=4000):
    """Penetration depth by search: the smallest translation over ``n_dir`` directions spread
    on the sphere, refined around the 6 best by shrinking random trials, 64 a round (an
    upper bound that converges to the depth). For separated primitives the result is minus their distance
    (weak duality: every direction gives a lower bound of it, the best one the distance)."""
    rng = np.random.default_rng(0) if rng is None else rng
    k = np.arange(n_dir) + 0.5
    phi, z = np.pi * (1 + 5 ** 0.5) * k, 1 - 2 * k / n_dir
    n = np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    t = translation_to_separate(pa, pb, n)
    best = np.inf
    for i in np.argsort(t)[:6]:
        d, ti, step = n[i], t[i], 0.05
        while step > 1e-9:
            trial = d + step * rng.standard_normal((64, 3))
            trial /= np.linalg.norm(trial, axis=1, keepdims=True)
            tt = translation_to_separate(pa, pb, trial)
            j = np.argmin(tt)
            if tt[j] < ti:
                d, ti = trial[j], tt[j]
            else:
                step *= 0.6
        best = min(best, ti)
    return best


def signed_distance(pa, pb, rng=None, n_dir=4000):
    """Signed distance of two primitives from their support functions alone (minus
    :func:`brute_depth`): the distance when separated, minus the penetration depth when not."""
    return -brute_depth(pa, pb, rng, n_dir)


def sat_depth(pa, pb):
    """Exact penetration depth of two boxes: the smallest translation over the 15 separating
    axes (face normals of both, cross products of their edges)."""
    ra, rb = pa.htm[:3, :3].T, pb.htm[:3, :3].T
    axes = list(ra) + list(rb) + [np.cross(a, b) for a in ra for b in rb]
    axes = np.array([a / np.linalg.norm(a) for a in axes if np.linalg.norm(a) > 1e-9])
    axes = np.vstack([axes, -axes])
    return translation_to_separate(pa, pb, axes).min()


# ------------------------------------------------------------------ many pairs at once
#: type codes of :class:`Shapes` (this module's own, not the library's)
_BOX, _CYL, _BALL = 0, 1, 2


class Shapes:
    """Primitives for vectorised support functions: each one's type, size (box: half
    widths; cylinder: radius, half height; ball: radius), world rotation and centre.
    Built from the primitive objects' own sizes (``width``, ``radius``, ...)."""

    def __init__(self, prims, poses=None):
        prims = list(prims)
        self.kind = np.array([_BOX if isinstance(p, Box) else _CYL if isinstance(p, Cylinder)
                              else _BALL for p in prims], dtype=np.int64)
        self.size = np.array([[p.width / 2, p.depth / 2, p.height / 2] if isinstance(p, Box)
                              else [p.radius, p.height / 2, 0.0] if isinstance(p, Cylinder)
                              else [p.radius, 0.0, 0.0] for p in prims]).reshape(-1, 3)
        H = np.array([p.htm for p in prims]).reshape(-1, 4, 4) if poses is None else poses
        self.rot, self.pos = H[:, :3, :3], H[:, :3, 3]

    def placed(self, poses):
        """The same shapes at world poses (k, 4, 4) (their local poses already applied)."""
        out = object.__new__(Shapes)
        out.kind, out.size = self.kind, self.size
        out.rot, out.pos = poses[:, :3, :3], poses[:, :3, 3]
        return out

    def __len__(self):
        return len(self.kind)

    def support(self, idx, n):
        """max over shape idx[k] of n[k] . x, for (..., 3) directions n and (...) indices."""
        m = np.einsum("...ji,...j->...i", self.rot[idx], n)           # R^T n: local
        s, kind = self.size[idx], self.kind[idx]
        box = np.einsum("...i,...i->...", np.abs(m), s)
        cyl = s[..., 0] * np.hypot(m[..., 0], m[..., 1]) + s[..., 1] * np.abs(m[..., 2])
        ball = s[..., 0] * np.linalg.norm(m, axis=-1)
        h = np.where(kind == _BOX, box, np.where(kind == _CYL, cyl, ball))
        return h + np.einsum("...i,...i->...", n, self.pos[idx])


def separation(A, ia, B, ib, v):
    """min over A[ia] of v . x  -  max over B[ib] of v . x for unit directions v (..., 3): a
    lower bound of the signed distance of every pair, for every v (weak duality; the best v
    gives the signed distance, as :func:`signed_distance`)."""
    return -A.support(ia, -v) - B.support(ib, v)


def certified_lower_bounds(A, ia, B, ib, target, rng=None, trials=32, min_step=1e-7):
    """A lower bound (p,) of the signed distance of each pair (A[ia[k]], B[ib[k]]), proved by
    a direction v (:func:`separation`): first the line between the centres, then, for the
    pairs still below ``target``, a search that moves each pair's direction by shrinking
    random trials until its bound reaches ``target`` or the step is below ``min_step``."""
    rng = np.random.default_rng(0) if rng is None else rng
    v = A.pos[ia] - B.pos[ib]
    nv = np.linalg.norm(v, axis=1, keepdims=True)
    v = np.where(nv > 1e-12, v / np.where(nv > 1e-12, nv, 1.0), np.array([0.0, 0.0, 1.0]))
    low = separation(A, ia, B, ib, v)
    todo = np.flatnonzero(low < target)
    step = np.full(todo.size, 0.3)
    while todo.size:
        d = v[todo][:, None, :] + step[:, None, None] * rng.standard_normal((todo.size, trials, 3))
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        val = separation(A, ia[todo][:, None], B, ib[todo][:, None], d)
        j = np.argmax(val, axis=1)
        best = val[np.arange(todo.size), j]
        up = best > low[todo]
        low[todo[up]] = best[up]
        v[todo[up]] = d[np.flatnonzero(up), j[up]]
        step = np.where(up, step, step * 0.6)
        keep = (low[todo] < target) & (step > min_step)
        todo, step = todo[keep], step[keep]
    return low
