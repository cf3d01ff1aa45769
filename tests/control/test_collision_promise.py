"""Safety (issue 11): the collision promise on random thesis-like scenes, recovery from a start
inside a wall, one test per run status, and a fault table of bad parameters.

References, independent of the controller:

- our certified distances at a tight tolerance (``arm.compute_dist(..., tol=1e-10)`` and the
  chest / self versions): ``dist - gap`` is a certified lower bound of each pair's distance;
- from ``_references`` (shared with the distance tests): a second-order-cone program solved
  by cvxopt for the exact distance of separated pairs (``exact_distance``); support
  functions for signed distances and penetration depths (``signed_distance``: for convex A,
  B, sd(A, B) = max over unit v of (min_{a in A} v.a - max_{b in B} v.b), the distance when
  they are apart and minus the penetration depth when they overlap; every v gives a lower
  bound, a search over the sphere gives the value); the separating-axis test for two boxes
  (``sat_depth``, exact penetration depth).

The benchmark ``benchmarks/bench_safety.py`` runs the same checks on >= 100 scenes against
coal (GJK/EPA).
"""

import json
import math

import numpy as np
import pytest
from _constraints import Hold
from _references import exact_distance, sat_depth, signed_distance

import uaibot_davinci as ud
from uaibot_davinci.cli import json_ready
from uaibot_davinci.scenes import random_thesis, start_is_clear

D_SAFE = 0.01
PROMISE = D_SAFE - 1e-4          # what every configuration must keep, m
DTS = (0.03, 0.1)
#: Scenes of the random generator with a clear start. Without the guarantee (measured with
#: benchmarks/bench_safety.py against coal) 30, 45, 107, 110 and 127 end 0.1-2.4 mm below
#: d_safe and 1070, 1131, 1260 and 1271 go 28-58 mm inside a wall; 10, 22 and 27 end at
#: d_safe from a wall.
SEEDS = (10, 22, 27, 30, 45, 107, 110, 127, 1070, 1131, 1260, 1271)


# ------------------------------------------------------------------ independent references
def test_the_references_agree():
    """SOCP, support functions, SAT and our distance on a few known pairs."""
    box = ud.Box(ud.trn([0.1, 0.2, 0.3]) @ ud.rotx(0.3), 0.2, 0.3, 0.4)
    cyl = ud.Cylinder(ud.trn([0.5, 0.1, 0.2]) @ ud.roty(0.7), 0.05, 0.3)
    ball = ud.Ball(ud.trn([0.1, -0.3, 0.4]), 0.1)
    for a, b in ((box, cyl), (cyl, ball), (box, ball)):
        d = exact_distance(a, b)[0]
        assert d > 0.01
        assert signed_distance(a, b) == pytest.approx(d, abs=1e-7)
        assert ud.distance(a, b, tol=1e-10).distance == pytest.approx(d, abs=1e-7)
    inside = ud.Box(ud.trn([0.25, 0.2, 0.3]) @ ud.rotz(0.4), 0.1, 0.1, 0.1)
    depth = sat_depth(box, inside)
    assert depth > 0.01
    assert signed_distance(box, inside) == pytest.approx(-depth, abs=1e-7)


# ------------------------------------------------------------------ certified distances
def certified(arm, walls, chest, Q):
    """Per configuration of Q (B, n): the smallest certified lower bound of each controlled
    family (dist - gap; dist for an overlapping pair), and the closest pair overall (its
    bound, family, configuration index, (rows, row))."""
    fams = {"walls": arm.compute_dist(walls, Q, max_dist=np.inf, tol=1e-10),
            "chest": arm.compute_dist_chest(chest, Q, max_dist=np.inf, tol=1e-10),
            "self": arm.compute_dist_auto(Q, max_dist=np.inf, tol=1e-10)}
    low = {}
    closest = (np.inf, None, None, None)
    for name, rows in fams.items():
        lb = np.full(len(Q), np.inf)
        for k, r in enumerate(rows):
            apart = ~r.intersecting
            assert r.converged.all() and (r.gap[apart] <= 1e-9).all()
            if len(r):
                # apart: dist - gap is certified; overlapping: dist is minus a depth that is
                # exact (boxes) or an upper bound of the depth, so a lower bound too
                low_k = np.where(apart, r.dist - r.gap, r.dist)
                j = int(np.argmin(low_k))
                lb[k] = low_k[j]
                if lb[k] < closest[0]:
                    closest = (lb[k], name, k, (r, j))
        low[name] = lb
    return low, closest


def pair_objects(arm, walls, chest, q, name, r, j):
    """The two primitives of row j of DistanceRows r (family ``name``) at q."""
    prims = arm.primitives(q)
    a = prims[int(r.link[j])][int(r.primitive[j])]
    if name == "walls":
        return a, walls[int(r.obstacle[j])]
    if name == "chest":
        return a, chest.primitives[int(r.obstacle[j])]
    return a, prims[int(r.obstacle_link[j])][int(r.obstacle[j])]


def run(scene, dt, walls=None, **kw):
    walls = scene.walls if walls is None else walls
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=walls, chest=scene.chest,
                           **kw)
    return ctrl.run(scene.q_start, dt=dt)


def configurations(res):
    return np.vstack([res.q, res.q_final[None]])


# ------------------------------------------------------------------ the generator
def test_random_thesis_is_deterministic_and_checks_its_arguments():
    a, b, c = random_thesis(7), random_thesis(7), random_thesis(8)
    assert all(np.array_equal(x.htm, y.htm) and x.half.tolist() == y.half.tolist()
               for x, y in zip(a.walls, b.walls))
    np.testing.assert_array_equal(a.target, b.target)
    assert not all(np.array_equal(x.htm, y.htm) for x, y in zip(a.walls, c.walls))
    th = ud.scenes.thesis()
    np.testing.assert_array_equal(a.q_start, th.q_start)
    for w, w0 in zip(random_thesis(3, shift=0.0, turn_deg=0.0, scale=(1, 1)).walls, th.walls):
        np.testing.assert_allclose(w.htm, w0.htm, atol=1e-15)
        assert w.half.tolist() == w0.half.tolist()
    for w, w0 in zip(random_thesis(11).walls, th.walls):
        assert np.abs(w.center - w0.center).max() <= 0.065
        k = w.width / w0.width
        assert 0.2 <= k <= 2.0 and w.depth / w0.depth == pytest.approx(k)
    assert any(np.array_equal(random_thesis(s, thesis_target_prob=1.0).target, th.target)
               for s in range(3))
    assert not any(np.array_equal(random_thesis(s, thesis_target_prob=0.0).target, th.target)
                   for s in range(3))
    assert start_is_clear(th) and not start_is_clear(th, d_safe=0.5)
    for kw, name in (({"seed": -1}, "seed"), ({"shift": -0.1}, "shift"),
                     ({"shift": np.nan}, "shift"), ({"turn_deg": 200}, "turn_deg"),
                     ({"scale": (0.0, 1.0)}, "scale"), ({"scale": (2.0, 1.0)}, "scale"),
                     ({"thesis_target_prob": 1.5}, "thesis_target_prob")):
        kw = {"seed": 0, **kw}
        with pytest.raises(ValueError, match=name):
            random_thesis(**kw)
    with pytest.raises(TypeError, match="seed"):
        random_thesis(1.5)
    with pytest.raises(TypeError, match="scale"):
        random_thesis(0, scale=0.5)


# ------------------------------------------------------------------ the promise
@pytest.fixture(scope="module")
def random_runs():
    out = {}
    for seed in SEEDS:
        scene = random_thesis(seed)
        assert start_is_clear(scene), seed
        for dt in DTS:
            out[seed, dt] = (scene, run(scene, dt))
    return out


@pytest.mark.parametrize("dt", DTS)
def test_random_scenes_keep_d_safe_at_every_configuration(random_runs, dt):
    """Every configuration of every run (q and q_final) keeps every wall, chest and self pair
    at >= d_safe - 1e-4 m, by certified lower bounds; the closest pair of each run is
    checked again by cvxopt."""
    for seed in SEEDS:
        scene, res = random_runs[seed, dt]
        Q = configurations(res)
        low, (lb, name, k, (r, j)) = certified(scene.arm, scene.walls, scene.chest, Q)
        for fam, d in low.items():
            bad = np.flatnonzero(d < PROMISE)
            assert bad.size == 0, (f"seed {seed} dt {dt}: {fam} at {1e3 * d[bad[0]]:.3f} mm "
                                   f"at step {bad[0]} ({res.status})")
        a, b = pair_objects(scene.arm, scene.walls, scene.chest, Q[k], name, r, j)
        exact = exact_distance(a, b)[0]
        assert exact >= PROMISE, (seed, dt, name, k)
        assert r.dist[j] == pytest.approx(exact, abs=1e-7)
        assert not res.softened.any() and res.status != "solver_failed"
        assert res.summary()["shortened_steps"] == int(np.sum(res.step_fraction < 1))


@pytest.fixture(scope="module")
def moved_walls():
    """The issue's reproducer: every thesis wall moved by trn(-0.04, 0.08, -0.08)."""
    scene = ud.scenes.thesis()
    return scene, [w.moved(ud.trn([-0.04, 0.08, -0.08])) for w in scene.walls]


@pytest.mark.parametrize("dt", DTS)
def test_the_reproducer_keeps_d_safe_and_needs_the_guarantee(moved_walls, dt):
    scene, walls = moved_walls
    res = run(scene, dt, walls)
    low, (lb, name, k, (r, j)) = certified(scene.arm, walls, scene.chest, configurations(res))
    assert min(d.min() for d in low.values()) >= PROMISE
    a, b = pair_objects(scene.arm, walls, scene.chest, configurations(res)[k], name, r, j)
    assert exact_distance(a, b)[0] >= PROMISE
    # without the check the linearised rows let the tool come closer (measured: 9.36 mm at
    # dt 0.03, 8.18 mm at dt 0.1)
    off = run(scene, dt, walls, guarantee=False)
    rows = scene.arm.compute_dist(walls, configurations(off), max_dist=np.inf, tol=1e-10)
    closest = min(x.min_dist for x in rows)           # an upper bound of the true distance
    assert closest < PROMISE


# ------------------------------------------------------------------ a start inside a wall
@pytest.fixture(scope="module")
def shaft_in_a_box():
    """The thesis start with an extra box whose face contains the tool shaft's axis (link 8,
    primitive 1, radius 10 mm): the shaft is 10 mm deep in it, and every other way out is
    longer (5 cm thick behind, 20 cm wide, covers the shaft's lower 20 cm and 8 cm more)."""
    scene = ud.scenes.thesis()
    shaft = scene.arm.primitives(scene.q_start)[8][1]
    R, c = shaft.htm[:3, :3], shaft.htm[:3, 3]
    u = R[:, 2]
    e = np.array([0.0, 1.0, 0.0]) - u[1] * u              # world y, off the shaft axis
    e /= np.linalg.norm(e)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([e, np.cross(u, e), u])
    T[:3, 3] = c + 0.025 * e + 0.14 * u
    box = ud.Box(T, 0.05, 0.2, 0.28, name="intruder")
    return scene, shaft, box


def test_the_start_is_10_mm_inside(shaft_in_a_box):
    scene, shaft, box = shaft_in_a_box
    assert signed_distance(shaft, box) == pytest.approx(-0.01, abs=1e-7)   # independent
    assert ud.distance(shaft, box, tol=1e-10).distance == pytest.approx(-0.01, abs=1e-6)
    assert ud.distance(box, shaft, tol=1e-10).distance == pytest.approx(-0.01, abs=1e-6)
    # the other arm primitives are clear of the box at the start
    others = [p for i, link in enumerate(scene.arm.primitives(scene.q_start))
              for j, p in enumerate(link) if (i, j) != (8, 1)]
    assert min(ud.distance(p, box).distance for p in others) > 0.0


@pytest.mark.parametrize("dt", DTS)
def test_a_start_10_mm_inside_a_wall_gets_out(shaft_in_a_box, dt):
    """From 1 s on the arm is out of the wall, from 3 s on it keeps d_safe (every
    configuration, every controlled pair; the shaft's own pair also by support functions)."""
    scene, shaft, box = shaft_in_a_box
    walls = scene.walls + [box]
    res = run(scene, dt, walls)
    assert res.status in ("converged", "local_minimum", "max_steps")
    Q = configurations(res)
    t = np.arange(len(Q)) * dt
    low, _ = certified(scene.arm, walls, scene.chest, Q)
    walls_lb = low["walls"]
    late = t >= 3.0 - 1e-9
    assert late.any()
    assert (walls_lb[t >= 1.0 - 1e-9] > 0.0).all(), "still inside after 1 s"
    for fam, d in low.items():
        assert (d[late] >= PROMISE).all(), f"{fam} below d_safe after 3 s"
    sd = np.array([signed_distance(scene.arm.primitives(q)[8][1], box, n_dir=2000)
                   for q in Q[::3]])
    ts = t[::3]
    assert sd[0] == pytest.approx(-0.01, abs=1e-6)
    assert (sd[ts >= 1.0 - 1e-9] > 0.0).all() and (sd[ts >= 3.0 - 1e-9] >= PROMISE).all()
    assert not res.softened.any()


def test_a_start_inside_reports_its_depth(shaft_in_a_box):
    """Signed distance at the arm level: the rows, the run's record and the analysis show
    the depth (-10 mm), not 0 (issue 11 point 2; the primitive-level distance has it)."""
    scene, shaft, box = shaft_in_a_box
    rows = scene.arm.compute_dist([box], scene.q_start)
    assert rows.min_dist == pytest.approx(-0.01, abs=1e-6)
    assert ud.analysis.min_distance(scene.arm, [box], scene.q_start) == \
        pytest.approx(-0.01, abs=1e-6)
    res = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls + [box],
                          chest=scene.chest).run(scene.q_start, dt=0.03, max_steps=3)
    assert res.min_dist_external[0] == pytest.approx(-0.01, abs=1e-6)
    assert res.summary()["min_dist_external_m"] == pytest.approx(-0.01, abs=1e-6)


# ------------------------------------------------------------------ one test per status
@pytest.fixture(scope="module")
def thesis():
    return ud.scenes.thesis()


def test_status_converged(thesis):
    res = run(thesis, 0.03)
    assert res.status == "converged" and res.end_reason == ""
    assert 200 < res.steps < 400
    r = res.r[-1]
    assert np.abs(r[:3]).max() < 5e-4 and ud.PoseTask(thesis.target).converged(r)
    assert res.summary()["status"] == "converged"
    low, _ = certified(thesis.arm, thesis.walls, thesis.chest, configurations(res))
    assert min(d.min() for d in low.values()) >= PROMISE
    assert res.min_dist_external.min() == pytest.approx(0.041, abs=2e-3)


def test_status_local_minimum_still(thesis):
    ctrl = ud.QPController(thesis.arm, target=thesis.target, obstacles=thesis.walls,
                           chest=thesis.chest, coupling=False, extra_constraints=[Hold()])
    res = ctrl.run(thesis.q_start, dt=0.03, stall_steps=15)
    assert (res.status, res.end_reason) == ("local_minimum", "still")
    assert res.steps == 15
    assert np.linalg.norm(res.qdot, axis=1).max() < 1e-4
    np.testing.assert_allclose(res.q_final, thesis.q_start, atol=1e-9)
    assert res.summary()["end_reason"] == "still"


def test_status_local_minimum_no_progress(thesis):
    """A position 3 m away, out of reach: the arm keeps moving (1 rad/s and more) but the
    best task error stops improving."""
    ctrl = ud.QPController(thesis.arm, task=ud.PositionTask(np.array([3.0, 0.0, 1.0])),
                           obstacles=thesis.walls, chest=thesis.chest)
    dt, window, tol = 0.03, 2.0, 1e-3
    res = ctrl.run(thesis.q_start, dt=dt, progress_window=window, progress_tol=tol)
    assert (res.status, res.end_reason) == ("local_minimum", "no progress")
    w = int(round(window / dt))
    err = np.linalg.norm(res.r, axis=1)
    best = np.minimum.accumulate(err)
    assert best[-1 - w] - best[-1] < tol * best[-1 - w]          # the rule, as documented
    assert np.linalg.norm(res.qdot[-w:], axis=1).max() > 0.1      # not still: it moves
    assert best[-1] > 1.0                                         # nowhere near the target


def test_status_max_steps(thesis):
    ctrl = ud.QPController(thesis.arm, target=thesis.target, obstacles=thesis.walls,
                           chest=thesis.chest)
    res = ctrl.run(thesis.q_start, dt=0.03, max_steps=10)
    assert (res.status, res.end_reason, res.steps) == ("max_steps", "", 10)
    np.testing.assert_allclose(res.q_final, res.q[-1] + 0.03 * res.qdot[-1])
    assert res.t[-1] == pytest.approx(0.27) and res.summary()["steps"] == 10


class Contradiction(ud.Constraint):
    """qdot_0 = 1 and qdot_0 = -1."""

    name = "contradiction"

    def rows(self, state):
        G = np.zeros((2, state.arm.n))
        G[:, 0] = 1.0
        return ud.Rows(G, np.array([1.0, -1.0]), equality=True)


@pytest.mark.parametrize("collision_rows", [False, True])
def test_status_solver_failed(thesis, collision_rows):
    """An infeasible user family: nothing to soften (collision rows off), or softening the
    collision rows does not help either; the step commands zero velocity."""
    ctrl = ud.QPController(thesis.arm, target=thesis.target, obstacles=thesis.walls,
                           chest=thesis.chest, external=collision_rows,
                           chest_rows=collision_rows, self_collision=collision_rows,
                           extra_constraints=[Contradiction()])
    res = ctrl.run(thesis.q_start, dt=0.03)
    assert res.status == "solver_failed" and res.steps == 1
    assert res.end_reason and res.end_reason == res.solver_status[-1]
    assert res.end_reason.startswith("softened") == collision_rows
    assert res.end_reason.endswith("conflicting rows: contradiction")   # which family
    np.testing.assert_array_equal(res.qdot[-1], np.zeros(thesis.arm.n))
    np.testing.assert_array_equal(res.q_final, thesis.q_start)
    assert res.rows_by_family["contradiction"].tolist() == [2]
    assert not res.softened.any() and res.violations == []
    step = ctrl.step(thesis.q_start)
    assert not step.found and step.guarantee is None


def test_a_softened_step_names_the_violated_pair(thesis):
    """A thin plate through the middle of link 0's box (which only joint 0, vertical, moves):
    the pair's way out is horizontal, no joint can take it, so the QP is infeasible; the step
    is solved with the collision rows softened and says which pair it violates."""
    arm = thesis.arm
    b0 = arm.primitives(thesis.q_start)[0][0]
    plate = ud.Box(ud.trn(b0.center + np.array([0.0, 0.0, -0.12])), 0.004, 0.6, 0.5,
                   name="plate")
    assert sat_depth(b0, plate) == pytest.approx(0.102, abs=1e-12)
    assert ud.distance(b0, plate).distance == pytest.approx(-0.102, abs=1e-9)
    walls = thesis.walls + [plate]
    ctrl = ud.QPController(arm, target=thesis.target, obstacles=walls, chest=thesis.chest)
    step = ctrl.step(thesis.q_start, 0.03)
    assert step.found and step.softened and step.solver_status.startswith("softened")
    names = {(v["family"], v["link"], v["primitive"], v["obstacle"]) for v in step.violations}
    # one slack per row: only the pair in conflict gives way
    assert names == {("external", 0, 0, len(walls) - 1)}
    for v in step.violations:
        assert v["excess"] > 0 and set(v) >= {"family", "link", "primitive", "obstacle",
                                              "obstacle_link", "distance", "excess"}
    res = ctrl.run(thesis.q_start, dt=0.03, max_steps=60)
    assert res.status != "solver_failed"
    assert res.softened[0] and res.summary()["softened_steps"] == int(res.softened.sum())
    first = [v for k, v in res.violations if k == 0]
    assert any((v["family"], v["link"], v["primitive"], v["obstacle"])
               == ("external", 0, 0, len(walls) - 1) for v in first)
    assert {k for k, _ in res.violations} <= set(np.flatnonzero(res.softened).tolist())


# ------------------------------------------------------------------ fault table
def _ctrl(scene, **kw):
    return ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, **kw)


def _run(scene, **kw):
    return _ctrl(scene).run(scene.q_start, **kw)


def _rot2(scene):
    a = ud.Box(np.eye(4), 1.0, 1.0, 1.0).to_arrays()
    b = ud.Ball(ud.trn([3.0, 0.0, 0.0]), 0.5).to_arrays()
    return ud.distance_pairs(ud.PrimitiveArrays(a.kind, 2.0 * a.rot, a.pos, a.half), b)


N = 9
FAULTS = [
    ("d_safe=nan", lambda s: _ctrl(s, d_safe=np.nan), "d_safe"),
    ("eta=nan", lambda s: _ctrl(s, eta=np.nan), "eta"),
    ("eta_auto=0", lambda s: _ctrl(s, eta_auto=0), "eta_auto"),
    ("xi=nan", lambda s: _ctrl(s, xi=np.nan), "xi"),
    ("K='2'", lambda s: _ctrl(s, K="2"), "K"),
    ("tol=0", lambda s: _ctrl(s, tol=0), "tol"),
    ("tol=nan", lambda s: _ctrl(s, tol=np.nan), "tol"),
    ("tol=1e-15", lambda s: _ctrl(s, tol=1e-15), "tol"),
    ("max_iter=0", lambda s: _ctrl(s, max_iter=0), "max_iter"),
    ("max_iter=2.5", lambda s: _ctrl(s, max_iter=2.5), "max_iter"),
    ("dt=inf", lambda s: _run(s, dt=np.inf, max_steps=3), "dt"),
    ("dt=0", lambda s: _run(s, dt=0, max_steps=3), "dt"),
    ("dt='0.03'", lambda s: _run(s, dt="0.03", max_steps=3), "dt"),
    ("step dt=nan", lambda s: _ctrl(s).step(s.q_start, dt=np.nan), "dt"),
    ("max_steps=-5", lambda s: _run(s, max_steps=-5), "max_steps"),
    ("max_steps=2.7", lambda s: _run(s, max_steps=2.7), "max_steps"),
    ("max_steps=inf", lambda s: _run(s, max_steps=float("inf")), "max_steps"),
    ("stall_steps=0", lambda s: _run(s, stall_steps=0), "stall_steps"),
    ("stall_speed=nan", lambda s: _run(s, stall_speed=np.nan), "stall_speed"),
    ("progress_window=0", lambda s: _run(s, progress_window=0), "progress_window"),
    ("progress_tol=nan", lambda s: _run(s, progress_tol=np.nan), "progress_tol"),
    ("mu=-1", lambda s: _ctrl(s, mu=-1), "mu"),
    ("mu_auto=nan", lambda s: _ctrl(s, mu_auto=np.nan), "mu_auto"),
    ("velocity_limits=[-1]*n", lambda s: _ctrl(s, velocity_limits=[-1.0] * N),
     "velocity[ _]limits"),
    ("velocity_limits wrong shape", lambda s: _ctrl(s, velocity_limits=[1.0] * 3),
     "velocity[ _]limits"),
    ("guarantee_passes=-1", lambda s: _ctrl(s, guarantee_passes=-1), "guarantee_passes"),
    ("soft_weight=0", lambda s: _ctrl(s, soft_weight=0), "soft_weight"),
    ("PoseTask(pos_tol=nan)", lambda s: ud.PoseTask(s.target, pos_tol=np.nan), "pos_tol"),
    ("PrimitiveArrays rot=2I", _rot2, "rot"),
]


@pytest.mark.parametrize("label, make, name", FAULTS, ids=[f[0] for f in FAULTS])
def test_a_bad_parameter_is_refused_by_name(thesis, label, make, name):
    with pytest.raises((ValueError, TypeError), match=name):
        make(thesis)


EXTREME = [
    ("Cylinder(radius=1e-170)", lambda: ud.Cylinder(np.eye(4), radius=1e-170, height=0.1),
     "radius"),
    ("Ball(radius=1e160)", lambda: ud.Ball(np.eye(4), radius=1e160), "radius"),
    ("Box(width=1e200)", lambda: ud.Box(np.eye(4), width=1e200), "width"),
    ("Box(width=1e-170)", lambda: ud.Box(np.eye(4), width=1e-170), "width"),
    ("PrimitiveArrays half=1e160", lambda: ud.distance_pairs(
        ud.Ball(np.eye(4), 1.0).to_arrays(),
        ud.PrimitiveArrays(np.array([ud.collision.BALL]), np.eye(3)[None],
                           np.array([[3e160, 0.0, 0.0]]), np.full((1, 3), 1e160))), "half"),
]


@pytest.mark.parametrize("label, make, name", EXTREME, ids=[e[0] for e in EXTREME])
def test_extreme_sizes_are_refused_by_name(label, make, name):
    with pytest.raises(ValueError, match=name):
        make()


# ------------------------------------------------------------------ a 0-step run
def _no_nan(value):
    if isinstance(value, dict):
        return all(_no_nan(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_no_nan(v) for v in value)
    if isinstance(value, float):
        return not math.isnan(value)
    return True


def test_a_run_of_zero_steps(thesis, tmp_path):
    res = _run(thesis, max_steps=0)
    assert (res.status, res.steps) == ("max_steps", 0)
    np.testing.assert_array_equal(res.q_final, thesis.q_start)
    s = res.summary()
    assert _no_nan(s) and s["steps"] == 0 and s["shortened_steps"] == 0
    json.dumps(json_ready(s), allow_nan=False)
    assert "<table>" in res._repr_html_()
    figs = res.figures()
    assert isinstance(figs, dict)
    ud.save_figures(figs, tmp_path / "plots.html")
    sim = ud.Simulation([thesis.davinci, *thesis.walls])
    sim.record(res)
    assert sim.n_frames == 1
    json.dumps(sim.scene_data(), allow_nan=False)            # what the page embeds
    assert sim.save(tmp_path / "zero.html").stat().st_size > 10_000
