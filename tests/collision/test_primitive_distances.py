"""Distances between primitives against independent truths (``_references``: cvxopt's
second-order-cone program for distances, separating axes and a direction search for
penetration depths), plus properties."""

import numpy as np
import pytest
from _geometry import rand_rot
from _references import brute_depth, exact_distance, sat_depth, translation_to_separate

from uaibot_davinci.collision import (
    BOX, CYLINDER, Ball, Box, Cylinder, DistanceResult, PairDistances, distance_pairs, pack,
    project)
from uaibot_davinci.collision.distance import distance

N_RANDOM = 240        # 9 type combinations, random poses (some intersecting)
N_TOUCH = 150         # random poses moved to gaps 1e-4 .. 1e-2 m
N_PARALLEL = 150      # near-parallel faces / generatrices, tilt 1e-4 .. 1e-1 rad, same gaps


# --- independent truth ------------------------------------------------------------------------

# --- random scenes ----------------------------------------------------------------------------

def axis_rot(axis, th):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def htm(rot, pos):
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


def make(kind, t, rng):
    if kind == BOX:
        return Box(t, *rng.uniform(0.02, 0.4, 3))
    if kind == CYLINDER:
        return Cylinder(t, rng.uniform(0.01, 0.15), rng.uniform(0.02, 0.5))
    return Ball(t, rng.uniform(0.01, 0.2))


def random_pair(rng, ka, kb):
    a = make(ka, htm(rand_rot(rng), rng.uniform(-1, 1, 3)), rng)
    d = rng.standard_normal(3)
    d *= rng.uniform(0.05, 0.8) / np.linalg.norm(d)
    return a, make(kb, htm(rand_rot(rng), a.center + d), rng)


def with_gap(a, b, gap):
    """b translated along the witness direction so that the distance becomes ``gap``
    (a translation along the separating normal changes the distance by exactly its length)."""
    d0, xa, xb = exact_distance(a, b)
    if d0 < 1e-3:
        return None
    m = (xb - xa) / d0
    t = np.eye(4)
    t[:3, 3] = m * (gap - d0)
    return b.moved(t)


def parallel_pair(rng, case):
    """Faces or generatrices nearly parallel (tilt 1e-4 .. 1e-1 rad), in contact-like poses."""
    ra, ca = rand_rot(rng), rng.uniform(-1, 1, 3)
    th = 10 ** rng.uniform(-4, -1) * rng.choice([-1, 1])
    tilt = axis_rot(np.r_[rng.standard_normal(2), 0], th)
    spin = axis_rot([0, 0, 1], rng.uniform(-np.pi, np.pi))
    if case == 3:                                  # two cylinders side by side
        a = Cylinder(htm(ra, ca), rng.uniform(0.02, 0.15), rng.uniform(0.05, 0.5))
        b = Cylinder(np.eye(4), rng.uniform(0.02, 0.15), rng.uniform(0.05, 0.5))
        rb = ra @ axis_rot(np.r_[rng.standard_normal(1), 0, rng.standard_normal(1)], th)
        off = np.r_[a.radius + b.radius + 0.01, 0, rng.uniform(-1, 1) * a.height / 2]
        return a, b.moved(htm(rb, ca + ra @ off))
    a = Box(htm(ra, ca), *rng.uniform(0.05, 0.4, 3))
    off = np.r_[rng.uniform(-1.2, 1.2, 2) * a.half[:2], 0]
    if case == 0:                                  # box face on box face
        b = Box(np.eye(4), *rng.uniform(0.05, 0.4, 3))
        rb, up = ra @ tilt @ spin, b.half[2]
    elif case == 1:                                # cylinder lying on a box face
        b = Cylinder(np.eye(4), rng.uniform(0.02, 0.15), rng.uniform(0.05, 0.5))
        rb, up = ra @ tilt @ spin @ axis_rot([0, 1, 0], np.pi / 2), b.radius
    else:                                          # cylinder cap on a box face
        b = Cylinder(np.eye(4), rng.uniform(0.02, 0.15), rng.uniform(0.05, 0.5))
        rb, up = ra @ tilt, b.height / 2
    return a, b.moved(htm(rb, ca + ra @ (off + np.r_[0, 0, a.half[2] + up + 0.01])))


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(2024)
    pa, pb, tags = [], [], []
    for i in range(N_RANDOM):
        a, b = random_pair(rng, i % 3, (i // 3) % 3)
        pa.append(a), pb.append(b), tags.append("random")
    while tags.count("touch") < N_TOUCH:
        a, b = random_pair(rng, rng.integers(3), rng.integers(3))
        b = with_gap(a, b, 10 ** rng.uniform(-4, -2))
        if b is not None:
            pa.append(a), pb.append(b), tags.append("touch")
    while sum(t.startswith("parallel") for t in tags) < N_PARALLEL:
        c = int(rng.integers(4))
        a, b = parallel_pair(rng, c)
        b = with_gap(a, b, 10 ** rng.uniform(-4, -2))
        if b is not None:
            if rng.random() < 0.5:
                a, b = b, a
            pa.append(a), pb.append(b), tags.append(f"parallel{c}")
    ref = np.array([exact_distance(a, b)[0] for a, b in zip(pa, pb)])
    return pa, pb, np.array(tags), ref, distance_pairs(pack(pa), pack(pb))


# --- accuracy against the convex program --------------------------------------------------------

def test_distances_match_socp(scene):
    pa, pb, tags, ref, res = scene
    assert len(ref) >= 500
    assert isinstance(res, PairDistances)
    sep = ref > 1e-6
    assert sep.sum() >= 450
    err = np.abs(res.dist - ref)
    assert res.converged.all()
    assert err[sep].max() <= 1e-5, (tags[sep][np.argmax(err[sep])], err[sep].max())
    # the hard cases are covered and are as accurate
    for t in ("touch", "parallel0", "parallel1", "parallel2", "parallel3"):
        m = (tags == t) & sep
        assert m.sum() >= 20 and err[m].max() <= 1e-5
    # converged pairs are certified: the reported gap bounds the error
    assert np.all(err[sep] <= res.gap[sep] + 1e-8)
    assert not res.intersecting[sep].any()
    # all nine type combinations are present among the separated pairs
    kinds = {(type(a).__name__, type(b).__name__) for a, b, s in zip(pa, pb, sep) if s}
    assert len(kinds) == 9


def test_witness_points_lie_on_the_surfaces(scene):
    pa, pb, tags, ref, res = scene
    sep = ~res.intersecting
    a, b = pack(pa), pack(pb)
    # in the primitive: projection onto it is the identity
    assert np.allclose(project(a, res.point_a)[sep], res.point_a[sep], atol=1e-12)
    assert np.allclose(project(b, res.point_b)[sep], res.point_b[sep], atol=1e-12)
    # on the boundary (independent signed distance in the local frame)
    for prims, pts in ((pa, res.point_a), (pb, res.point_b)):
        for prim, p, s in zip(prims, pts, sep):
            if not s:
                continue
            y = prim.htm[:3, :3].T @ (p - prim.center)
            h = prim.half
            if isinstance(prim, Box):
                sd = np.max(np.abs(y) - h)
            elif isinstance(prim, Cylinder):
                sd = max(np.hypot(y[0], y[1]) - h[0], abs(y[2]) - h[2])
            else:
                sd = np.linalg.norm(y) - h[0]
            assert abs(sd) <= 1e-12
    # the distance is the witness distance, the normal points from b's witness to a's
    d = np.linalg.norm(res.point_a - res.point_b, axis=1)
    assert np.allclose(res.dist[sep], d[sep], atol=1e-15)
    n = (res.point_a - res.point_b)[sep] / d[sep, None]
    assert np.allclose(res.normal[sep], n, atol=1e-12)


def test_never_nan_signed_and_unit_normals(scene):
    *_, res = scene
    for x in (res.dist, res.point_a, res.point_b, res.normal):
        assert np.all(np.isfinite(x))
    sep = ~res.intersecting
    assert np.all(np.isfinite(res.gap[sep]))
    assert np.all(res.dist[sep] >= 0.0) and np.all(res.dist[~sep] <= 0.0)
    assert np.allclose(np.linalg.norm(res.normal, axis=1), 1.0)


# --- penetration: an independent reference -------------------------------------------------------

def test_intersecting_pairs_report_minus_the_penetration_depth(scene):
    pa, pb, tags, ref, res = scene
    rng = np.random.default_rng(3)
    inter = np.flatnonzero(res.intersecting)
    assert inter.size >= 20
    assert np.all(ref[inter] <= 1e-6)                  # cvxopt agrees they overlap
    boxes = 0
    for i in inter:
        a, b = pa[i], pb[i]
        depth = -res.dist[i]
        n = res.normal[i]
        # sound: the reported depth is a translation along n that separates them
        assert translation_to_separate(a, b, n[None])[0] == pytest.approx(depth, abs=1e-12)
        moved = distance(a.moved(trn_np((depth + 1e-6) * n)), b)
        assert moved.distance >= -1e-7                       # out (touching, at worst)
        # and as small as an independent search finds (exact for two boxes)
        if isinstance(a, Box) and isinstance(b, Box):
            assert depth == pytest.approx(sat_depth(a, b), abs=1e-12)
            assert res.gap[i] == 0.0
            boxes += 1
        else:
            # an estimate for curved primitives: sound (above), and within 5 % of the best
            # way out an independent search finds (3 % at worst on 300 random pairs; the
            # separating axes alone were up to thousands of times worse)
            assert depth <= 1.05 * brute_depth(a, b, rng) + 1e-7
        # witness points: A's deepest point and B's, depth apart along n
        assert np.allclose(project(pack([a]), res.point_a[i]), res.point_a[i], atol=1e-12)
        assert np.allclose(project(pack([b]), res.point_b[i]), res.point_b[i], atol=1e-12)
        assert n @ (res.point_b[i] - res.point_a[i]) == pytest.approx(depth, abs=1e-12)
    assert boxes >= 3


def trn_np(p):
    out = np.eye(4)
    out[:3, 3] = p
    return out


def test_overlap_depth_and_direction_on_known_cases():
    box = Box(np.eye(4), 0.2, 0.2, 0.2)
    right = Box(htm(np.eye(3), [0.15, 0.0, 0.01]), 0.2, 0.2, 0.2)     # overlap 5 cm along x
    r = distance(box, right)
    assert r.intersecting and r.distance == pytest.approx(-0.05, abs=1e-15)
    assert np.allclose(r.normal, [-1.0, 0.0, 0.0])                  # push a towards -x
    # same centre: a 0.15 m move along a face normal clears each of these
    for other in (Ball(np.eye(4), 0.05), Cylinder(np.eye(4), 0.05, 0.1), Box(np.eye(4), 0.1, 0.2, 0.3)):
        r = distance(box, other)
        assert r.intersecting and r.distance == pytest.approx(-0.15, abs=1e-9)
        assert np.all(np.isfinite(r.normal)) and np.linalg.norm(r.normal) == pytest.approx(1.0)
    b1, b2 = Ball(np.eye(4), 0.1), Ball(htm(np.eye(3), [0.0, 0.05, 0.0]), 0.1)
    r = distance(b1, b2)
    assert np.allclose(r.normal, [0.0, -1.0, 0.0], atol=1e-6)
    assert r.distance == pytest.approx(-0.15, abs=1e-9)
    # a ball in a box's corner leaves through the nearest face, not along the diagonal
    corner = Ball(htm(np.eye(3), [0.09, 0.09, 0.09]), 0.05)
    assert distance(box, corner).distance == pytest.approx(-0.06, abs=1e-9)
    # two parallel cylinders side by side: out sideways, along the line of their axes
    c1 = Cylinder(np.eye(4), 0.05, 0.4)
    c2 = Cylinder(htm(np.eye(3), [0.08, 0.0, 0.0]), 0.05, 0.4)
    r = distance(c1, c2)
    assert r.distance == pytest.approx(-0.02, abs=1e-7) and abs(r.normal[0] + 1) < 1e-6


# --- properties -------------------------------------------------------------------------------

def test_symmetry(scene):
    pa, pb, tags, ref, res = scene
    rev = distance_pairs(pack(pb), pack(pa))
    sep0 = ~res.intersecting
    assert np.all(np.abs(rev.dist[sep0] - res.dist[sep0]) <= 2e-7)
    assert np.array_equal(rev.intersecting, res.intersecting)
    # normals agree as far as the certificate bounds them: z* = a* - b* is the unique
    # minimum-norm point of the convex set A - B, so any feasible z = a - b with
    # |z| <= |z*| + gap has |z - z*|^2 <= gap (2 |z*| + gap), and z / |z| is within
    # 2 |z - z*| / |z*| of the exact normal
    inter = res.intersecting
    # overlaps: the same depth both ways for two boxes (exact), within 5 % otherwise (the
    # estimate's search starts from each side's own candidates)
    boxes = np.array([isinstance(a, Box) and isinstance(b, Box) for a, b in zip(pa, pb)])
    diff = np.abs(rev.dist - res.dist)
    assert np.all(diff[inter & boxes] <= 1e-12)
    assert np.all(diff[inter] <= 0.05 * np.abs(res.dist[inter]) + 1e-7)
    sep = ~res.intersecting
    err = np.linalg.norm(rev.normal[sep] + res.normal[sep], axis=1)
    assert np.all(err <= _normal_bound(res, sep) + _normal_bound(rev, sep) + 1e-9)
    far = res.dist > 1e-3
    assert np.median(np.linalg.norm(rev.normal[far] + res.normal[far], axis=1)) <= 1e-6


def _normal_bound(res, sel):
    """Certified bound of the error of res.normal[sel] (see test_symmetry); the bounds
    themselves are computed in floating point, to about 1e-15 m."""
    d, gap = res.dist[sel], res.gap[sel] + 1e-15
    return 2.0 * np.sqrt(gap * (2.0 * d + gap)) / np.maximum(d - gap, 1e-300)


def test_rigid_motion_invariance(scene):
    pa, pb, tags, ref, res = scene
    rng = np.random.default_rng(9)
    motion = htm(rand_rot(rng), rng.uniform(-2, 2, 3))
    moved = distance_pairs(pack([p.moved(motion) for p in pa]), pack([p.moved(motion) for p in pb]))
    diff, inter = np.abs(moved.dist - res.dist), res.intersecting
    assert np.all(diff[~inter] <= 2e-7)
    assert np.all(diff[inter] <= 0.05 * np.abs(res.dist[inter]) + 1e-7)   # the estimate
    sep = ~res.intersecting
    pts = res.point_a[sep] @ motion[:3, :3].T + motion[:3, 3]
    assert np.all(np.linalg.norm(moved.point_a[sep] - pts, axis=1)[ref[sep] > 1e-3] <= 1e-3)


def test_warm_start(scene):
    pa, pb, tags, ref, res = scene
    a, b = pack(pa), pack(pb)
    warm = distance_pairs(a, b, warm_a=res.point_a)
    assert warm.converged.all()
    # (an overlapping pair's point_a is A's deepest point, not a common point: its warm
    # start may take a sweep more)
    sep = ~res.intersecting
    assert np.all(warm.iterations[sep] <= 2) and np.mean(warm.iterations[sep] == 1) > 0.95
    assert np.all(np.abs(warm.dist - res.dist) <= 2e-7)
    # after a small motion (1e-4 m, 1e-4 rad) the warm start still needs only a few sweeps
    rng = np.random.default_rng(4)
    motion = [htm(axis_rot(rng.standard_normal(3), 1e-4), rng.uniform(-1e-4, 1e-4, 3))
              for _ in pa]
    pa2 = [p.moved(m) for p, m in zip(pa, motion)]
    cold2 = distance_pairs(pack(pa2), b)
    warm2 = distance_pairs(pack(pa2), b, warm_a=res.point_a)
    assert warm2.converged.all()
    assert np.abs(warm2.dist - cold2.dist).max() <= 2e-7
    assert np.median(warm2.iterations) <= 2 and warm2.iterations.mean() < cold2.iterations.mean()
    # warm_b alone is accepted too
    wb = distance_pairs(a, b, warm_b=res.point_b)
    assert np.all(np.abs(wb.dist - res.dist) <= 2e-7)


def test_distance_user_function():
    a = Box(htm(np.eye(3), [0.0, 0.0, 0.0]), 0.2, 0.2, 0.2)
    b = Ball(htm(np.eye(3), [0.5, 0.0, 0.0]), 0.1)
    r = distance(a, b)
    assert isinstance(r, DistanceResult)
    assert r.distance == pytest.approx(0.3, abs=1e-12)
    assert np.allclose(r.point_a, [0.1, 0, 0]) and np.allclose(r.point_b, [0.4, 0, 0])
    assert np.allclose(r.normal, [-1, 0, 0]) and r.converged and not r.intersecting
    again = distance(a, b, warm_start=r)
    assert again.iterations == 1 and again.distance == pytest.approx(r.distance, abs=1e-12)
    assert distance(a, b, warm_start=[0.1, 0.0, 0.0]).distance == pytest.approx(0.3)
    # exact on an analytic case: two balls
    c = Ball(htm(np.eye(3), [0.3, 0.4, 0.0]), 0.1)
    assert distance(Ball(np.eye(4), 0.2), c).distance == pytest.approx(0.2, abs=1e-12)


def test_upper_bound_when_stopped_early(scene):
    pa, pb, tags, ref, res = scene
    m = np.flatnonzero(res.iterations > 3)
    assert len(m) > 0
    a, b = pack(pa).take(m), pack(pb).take(m)
    early = distance_pairs(a, b, max_iter=1)
    assert np.all(early.iterations == 1)
    assert not early.converged.all()
    assert np.all(early.dist >= ref[m] - 1e-7)               # feasible pair: upper bound
    assert np.all(np.isfinite(early.normal))


def test_empty_and_validation():
    empty = distance_pairs(pack([]), pack([]))
    assert empty.dist.shape == (0,) and empty.point_a.shape == (0, 3)
    a = pack([Box(width=1.0, depth=1.0, height=1.0), Ball(radius=1.0)])
    b = pack([Ball(radius=1.0), Cylinder(radius=1.0, height=1.0)])
    with pytest.raises(ValueError, match="b must have 2 rows"):
        distance_pairs(a, pack([Ball(radius=1.0)]))
    with pytest.raises(TypeError, match="PrimitiveArrays"):
        distance_pairs([Box(width=1.0, depth=1.0, height=1.0)], b)
    with pytest.raises(ValueError, match=r"warm_a must have shape \(2, 3\)"):
        distance_pairs(a, b, warm_a=np.zeros(3))
    with pytest.raises(ValueError, match="warm_b"):
        distance_pairs(a, b, warm_b=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="tol"):
        distance_pairs(a, b, tol=0.0)
    with pytest.raises(ValueError, match="max_iter"):
        distance_pairs(a, b, max_iter=0)
    with pytest.raises(TypeError, match="prim_a"):
        distance("box", Ball(radius=1.0))
    with pytest.raises(TypeError, match="prim_b"):
        distance(Ball(radius=1.0), np.eye(4))
    with pytest.raises(ValueError, match="warm_start"):
        distance(Ball(radius=1.0), Ball(radius=1.0), warm_start=np.zeros(2))


def test_projection_jacobians_equal_finite_differences():
    # the Newton steps of the narrow phase use the closed-form Jacobian dy/dx of each
    # projection (kernels.project_local_jac); check it against central differences of the
    # projection itself (kernels.project_local), away from the kinks (points whose clipping
    # pattern changes within the step)
    from uaibot_davinci.collision import kernels
    rng = np.random.default_rng(11)
    n = 300
    kind = rng.integers(0, 3, n)
    half = rng.uniform(0.02, 0.3, (n, 3))
    half[kind == 1, 1] = half[kind == 1, 0]
    half[kind == 2, 1:] = half[kind == 2, :1]
    x = rng.normal(scale=0.4, size=(n, 3))

    def proj(i, p):
        out = np.empty(3)
        kernels.project_local(int(kind[i]), half[i], np.ascontiguousarray(p), out)
        return out

    h = 1e-7
    y = np.empty((n, 3))
    jac, fd, fwd = (np.empty((n, 3, 3)) for _ in range(3))
    for i in range(n):
        kernels.project_local_jac(int(kind[i]), half[i], x[i].copy(), y[i], jac[i])
        np.testing.assert_allclose(y[i], proj(i, x[i]), atol=1e-15)
        for j, e in enumerate(np.eye(3)):             # [i, :, j] = dy / dx_j
            fd[i, :, j] = (proj(i, x[i] + h * e) - proj(i, x[i] - h * e)) / (2 * h)
            fwd[i, :, j] = (proj(i, x[i] + h * e) - y[i]) / h
    # a kink within the step: the one-sided differences disagree
    smooth = np.all(np.abs(fwd - fd) < 1e-4, axis=(1, 2))
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(jac[smooth], fd[smooth], atol=1e-6)


def test_support_functions_are_the_extreme_points():
    # the dual lower bounds use each type's support function h(n) = max_{x in P} n . x:
    # it must equal n . P(s n) for s large (the projection of a far point is the extreme
    # point in that direction), exactly for the ball and up to the sampling for the others
    from uaibot_davinci.collision import kernels
    rng = np.random.default_rng(5)
    for kind, half in ((0, np.array([0.1, 0.2, 0.3])), (1, np.array([0.1, 0.1, 0.3])),
                       (2, np.array([0.2, 0.2, 0.2]))):
        for _ in range(50):
            nrm = rng.standard_normal(3)
            nrm /= np.linalg.norm(nrm)
            far = np.empty(3)
            kernels.project_local(kind, half, 1e6 * nrm, far)
            assert kernels.support_local(kind, half, nrm) == pytest.approx(nrm @ far, abs=1e-6)
            # every point of the primitive is below it
            pts = rng.uniform(-1, 1, (200, 3)) * half
            inside = np.array([np.allclose(kernels_project(kernels, kind, half, p), p)
                               for p in pts])
            assert np.all(pts[inside] @ nrm <= kernels.support_local(kind, half, nrm) + 1e-15)


def kernels_project(kernels, kind, half, p):
    out = np.empty(3)
    kernels.project_local(kind, half, np.ascontiguousarray(p), out)
    return out


# --- per-pair kernel: batch independence, validation, module layout ----------------------------

def _random_arrays(rng, k):
    """k random primitives as packed arrays (mixed types, random poses)."""
    from uaibot_davinci.collision import PrimitiveArrays
    q = rng.standard_normal((k, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    rows = ([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)])
    rot = np.stack([np.stack(r, -1) for r in rows], axis=1)
    kind = rng.integers(0, 3, k)
    half = rng.uniform(0.01, 0.3, (k, 3))
    half[kind == CYLINDER, 1] = half[kind == CYLINDER, 0]
    half[kind == 2, 1:] = half[kind == 2, :1]
    return PrimitiveArrays(kind.astype(np.int64), rot, rng.uniform(-0.6, 0.6, (k, 3)), half)


def _concat(*sets):
    from uaibot_davinci.collision import PrimitiveArrays
    return PrimitiveArrays(*(np.concatenate([getattr(s, f) for s in sets])
                             for f in ("kind", "rot", "pos", "half")))


def test_batch_results_equal_single_pair_results():
    # each pair stops when it is itself certified: its answer does not depend on the other
    # pairs of its batch (random pairs, near-parallel faces, a hard pair, warm starts)
    rng = np.random.default_rng(77)
    a, b = _random_arrays(rng, 19_700), _random_arrays(rng, 19_700)
    par_a, par_b = [], []
    for i in range(300):
        pa, pb = parallel_pair(rng, i % 4)
        par_a.append(pa), par_b.append(pb)
    # the hard pair: face on face, tilt 1e-4 rad (creeps for ~16,000 plain sweeps)
    box = Box(np.eye(4), 0.3, 0.2, 0.1)
    tilt = axis_rot([1.0, 0.3, 0.0], 1e-4) @ axis_rot([0, 0, 1], 0.4)
    hard = Box(htm(tilt, [0.05, 0.02, 0.1 + 1e-3]), 0.25, 0.3, 0.1)
    a = _concat(a, pack(par_a), pack([box]))
    b = _concat(b, pack(par_b), pack([hard]))
    k = len(a)
    assert k == 20_001
    warm = a.pos + rng.uniform(-0.1, 0.1, (k, 3))
    batch = distance_pairs(a, b)
    assert batch.iterations[-1] > 3 and batch.converged.all()
    # shuffled batches and single pairs give the same bits
    perm = rng.permutation(k)
    shuffled = distance_pairs(a.take(perm), b.take(perm))
    fields = ("dist", "point_a", "point_b", "normal", "iterations", "converged", "intersecting",
              "gap")
    for f in fields:
        assert np.array_equal(getattr(shuffled, f), getattr(batch, f)[perm]), f
    singles = [distance_pairs(a.take([i]), b.take([i])) for i in range(0, k, 7)] + \
        [distance_pairs(a.take([k - 1]), b.take([k - 1]))]
    idx = list(range(0, k, 7)) + [k - 1]
    for f in fields:
        got = np.concatenate([getattr(s, f) for s in singles])
        assert np.array_equal(got, getattr(batch, f)[idx]), f
    # with warm starts, and through the user function on objects
    wb = distance_pairs(a, b, warm_a=warm)
    objs_a, objs_b = a.take(idx[:500]).to_objects(), b.take(idx[:500]).to_objects()
    for j, (i, oa, ob) in enumerate(zip(idx, objs_a, objs_b)):
        r = distance(oa, ob, warm_start=warm[i])
        s = distance_pairs(a.take([i]), b.take([i]), warm_a=warm[i:i + 1])
        assert r.distance == wb.dist[i] == s.dist[0]
        assert np.array_equal(r.point_a, wb.point_a[i]) and np.array_equal(r.normal, wb.normal[i])
        assert r.iterations == wb.iterations[i] and r.gap == wb.gap[i]
        cold = distance(oa, ob)
        assert cold.distance == batch.dist[i] and np.array_equal(cold.point_b, batch.point_b[i])


def test_rotations_must_be_rigid():
    from uaibot_davinci.collision import PrimitiveArrays, aabb
    # a box 3 m from a ball with rot = 2 I would read 1.5 m: refused
    box = PrimitiveArrays(np.array([0]), 2.0 * np.eye(3)[None], np.zeros((1, 3)),
                          np.full((1, 3), 0.1))
    ball = pack([Ball(htm(np.eye(3), [3.0, 0, 0]), 0.1)])
    with pytest.raises(ValueError, match=r"a\.rot must hold rotation matrices"):
        distance_pairs(box, ball)
    with pytest.raises(ValueError, match=r"b\.rot"):
        distance_pairs(ball, box)
    mirror = PrimitiveArrays(np.array([0]), np.diag([1.0, 1.0, -1.0])[None], np.zeros((1, 3)),
                             np.full((1, 3), 0.1))                       # det -1
    with pytest.raises(ValueError, match=r"arrays\.rot"):
        project(mirror, np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"arrays\.rot"):
        aabb(mirror)
    good = PrimitiveArrays(np.array([0]), np.eye(3)[None], np.zeros((1, 3)), np.full((1, 3), 0.1))
    assert distance_pairs(good, ball).dist[0] == pytest.approx(2.8, abs=1e-9)


def test_tol_and_max_iter_validation():
    from uaibot_davinci.collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL, TOL_FLOOR
    a, b = pack([Box(width=1.0, depth=1.0, height=1.0)]), pack([Ball(htm(np.eye(3), [2.0, 0, 0]), 0.1)])
    for bad in (1e-13, 0.0, -1e-3, np.inf, np.nan, "x", True):
        with pytest.raises(ValueError, match="tol"):
            distance_pairs(a, b, tol=bad)
        with pytest.raises(ValueError, match="tol"):
            distance(Box(width=1.0, depth=1.0, height=1.0), Ball(radius=1.0), tol=bad)
    for bad in (0, -3, 1.5, True, "10"):
        with pytest.raises(ValueError, match="max_iter"):
            distance_pairs(a, b, max_iter=bad)
    assert distance_pairs(a, b, tol=TOL_FLOOR, max_iter=np.int32(5)).dist[0] == pytest.approx(1.4)
    assert DEFAULT_TOL == 1e-7 and DEFAULT_MAX_ITER >= 100
    import inspect
    for fn in (distance, distance_pairs):
        sig = inspect.signature(fn)
        assert sig.parameters["tol"].default == DEFAULT_TOL
        assert sig.parameters["max_iter"].default == DEFAULT_MAX_ITER


def test_distance_submodule_is_the_module():
    import types
    import uaibot_davinci as ud
    import uaibot_davinci.collision.distance as m
    assert isinstance(m, types.ModuleType) and m.__name__ == "uaibot_davinci.collision.distance"
    assert ud.collision.distance is m
    assert ud.distance is m.distance is distance and callable(ud.distance)


def test_import_does_not_load_numba():
    import subprocess
    import sys
    code = "import sys, uaibot_davinci; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
