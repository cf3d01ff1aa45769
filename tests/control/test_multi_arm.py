"""Several arms in one QP (MultiArmController): the same steps as one arm alone, arm-to-arm
rows that keep arms apart, and what happens without them."""

import numpy as np
import pytest

import uaibot_davinci as ud


@pytest.fixture(scope="module")
def cart():
    return ud.create_davinci()


def test_one_arm_in_the_multi_controller_takes_the_single_controllers_steps():
    scene = ud.scenes.thesis()
    single = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                             chest=scene.chest, guarantee=False)
    multi = ud.MultiArmController([scene.arm], [scene.target], obstacles=scene.walls,
                                  chest=scene.chest, guarantee=False)
    a = single.run(scene.q_start, dt=0.03, max_steps=120)
    b = multi.run([scene.q_start], dt=0.03, max_steps=120)
    assert b.steps == a.steps
    np.testing.assert_allclose(b.runs[0].q, a.q, atol=1e-9)
    np.testing.assert_allclose(b.runs[0].qdot, a.qdot, atol=1e-7)
    np.testing.assert_allclose(b.runs[0].min_dist_external, a.min_dist_external, atol=1e-9)


def _closest_between(a1, a2, Q1, Q2, excluded):
    """Closest certified distance between two arms over a run, every pair but the excluded
    ones (an independent engine: compute_dist_arm at a tight tolerance)."""
    out = []
    for q1, q2 in zip(Q1, Q2):
        r = a1.compute_dist_arm(a2, q1, q2, tol=1e-10)
        keep = np.ones(len(r), dtype=bool)
        for la, pa, lb, pb in excluded:
            hit = (r.link == la) & (r.obstacle_link == lb)
            if pa is not None:
                hit &= r.primitive == pa
            if pb is not None:
                hit &= r.obstacle == pb
            keep &= ~hit
        out.append((r.dist - r.gap)[keep].min())
    return np.array(out)


@pytest.mark.parametrize("dt", [0.03, 0.1])
def test_arm_to_arm_rows_keep_two_moving_arms_apart(cart, dt):
    """Arm 1 reaches for arm 2's tool tip while arm 2 (no task) only avoids: with the rows no
    pair between them comes closer than d_safe; without them they run into each other."""
    a1, a2 = cart.arms[1], cart.arms[2]
    goal = a2.fkm(a2.q0)
    kw = dict(chest=cart.chest, arm_pairs_excluded=cart.arm_pairs_excluded)
    res = ud.MultiArmController([a1, a2], [goal, None], **kw).run([a1.q0, a2.q0], dt=dt,
                                                                   max_steps=200)
    d = _closest_between(a1, a2, np.vstack([res.runs[0].q, res.runs[0].q_final]),
                         np.vstack([res.runs[1].q, res.runs[1].q_final]),
                         cart.arm_pair_exclusions(a1, a2))
    assert d.min() >= 0.01 - 1e-4
    assert np.abs(res.runs[1].qdot).max() > 1e-3          # arm 2 moved out of the way
    free = ud.MultiArmController([a1, a2], [goal, None], arm_rows=False, **kw).run(
        [a1.q0, a2.q0], dt=dt, max_steps=200)
    d_free = _closest_between(a1, a2, free.runs[0].q, free.runs[1].q,
                              cart.arm_pair_exclusions(a1, a2))
    assert d_free.min() < 0.0                             # through each other
    assert free.summary()["min_dist_arms_m"]["0-1"] < 0.0


def test_bad_arguments(cart):
    a = cart.arms[1]
    with pytest.raises(ValueError, match="targets"):
        ud.MultiArmController([a, cart.arms[2]], [None])
    with pytest.raises(ValueError, match="twice"):
        ud.MultiArmController([a, a], [None, None])
    with pytest.raises(TypeError, match="arms"):
        ud.MultiArmController(["arm"], [None])


def test_the_four_arm_scene_keeps_every_pair_of_arms_apart(tmp_path):
    """scenes.four_arms(): three arms sent towards one point. With arm-to-arm rows no pair of
    arms comes closer than d_safe (certified, every step); without them they collide."""
    scene = ud.scenes.four_arms()
    cart = scene.davinci
    arms, ex = cart.arms, cart.arm_pairs_excluded
    kw = dict(obstacles=scene.obstacles, chest=scene.chest, arm_pairs_excluded=ex)
    res = ud.MultiArmController(arms, scene.targets, **kw).run(scene.q_start, dt=0.03,
                                                               max_steps=300)
    Q = [np.vstack([r.q, r.q_final]) for r in res.runs]
    worst = min(_closest_between(arms[i], arms[j], Q[i], Q[j],
                                 cart.arm_pair_exclusions(i, j)).min()
                for i in range(4) for j in range(i + 1, 4))
    assert worst >= 0.01 - 1e-4
    assert min(v for v in res.summary()["min_dist_arms_m"].values()) < 0.02   # they do meet
    free = ud.MultiArmController(arms, scene.targets, arm_rows=False, **kw).run(
        scene.q_start, dt=0.03, max_steps=300)
    assert min(v for v in free.summary()["min_dist_arms_m"].values()) < 0.0
    # the run renders like one arm's
    sim = ud.Simulation([cart, *scene.obstacles])
    sim.record(res)
    assert sim.save(tmp_path / "four.html").stat().st_size > 1e5


def test_the_four_arms_command_writes_both_runs(tmp_path, capsys):
    import json
    from uaibot_davinci.cli import main
    assert main(["four-arms", "--out", str(tmp_path), "--max-steps", "60"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("[arm_rows]") and out[1].startswith("[no_arm_rows]")
    for run in ("arm_rows", "no_arm_rows"):
        s = json.loads((tmp_path / run / "summary.json").read_text())
        assert s["steps"] == 60 and len(s["arms"]) == 4
        assert (tmp_path / run / "animation.html").exists() and (tmp_path / run / "plots.html").exists()


# ====================================================================== issue 12's checks
# References, independent of the library's distance engine (tests/_references.py): support
# functions written from the shapes' definitions prove a lower bound of a pair's signed
# distance with any direction v (min over A of v.x - max over B of v.x <= sd(A, B)); a pair
# the search cannot prove clear is decided by the second-order-cone program (cvxopt) for
# separated pairs, or the direction search for the depth of overlapping ones. From the
# library the checks only read the arms' frames and the primitives' sizes and local poses.
from _constraints import Hold  # noqa: E402
from _references import (Shapes, certified_lower_bounds, exact_distance,  # noqa: E402
                         signed_distance)
from uaibot_davinci.scenes import four_arm_clearance, random_four_arms  # noqa: E402

D_SAFE = 0.01
PROMISE = D_SAFE - 1e-3          # issue 12: no pair below d_safe - 1 mm


class CartReference:
    """Every pair of primitives a MultiArmController keeps apart, for arms ``arms``:
    arm-to-arm (all pairs of arms, without ``excluded``: (link, primitive or None, link,
    primitive or None) for every pair of arms, or (arm, link, primitive, other arm, link,
    primitive) for that pair only, as ``DaVinci.arm_pairs_excluded``), arm-to-``obstacles``,
    arm-to-chest (without each arm's ``chest_excluded``: (link, primitive or None, chest
    primitive or None)) and self (links j >= i + 2, without the model's
    ``self_excluded_pairs``)."""

    def __init__(self, arms, excluded, obstacles=(), chest=None):
        self.arms = list(arms)
        self.shapes, self.local, self.link, self.index = [], [], [], []
        for a in self.arms:
            prims = [(i, j, p) for i, geo in enumerate(a.links)
                     for j, p in enumerate(geo.primitives)]
            self.shapes.append(Shapes([p for _, _, p in prims]))
            self.local.append(np.array([p.htm for _, _, p in prims]))
            self.link.append(np.array([i for i, _, _ in prims]))
            self.index.append(np.array([j for _, j, _ in prims]))
        self.fixed = {}
        if len(obstacles):
            self.fixed["obstacles"] = (list(obstacles), [()] * len(self.arms))
        if chest is not None:
            self.fixed["chest"] = (chest.primitives, [a.chest_excluded for a in self.arms])
        self.families = {}           # name -> (arm i, arm j or fixed name, ia, ib)
        for i in range(len(self.arms)):
            for j in range(i + 1, len(self.arms)):
                ia, ib = self._grid(len(self.link[i]), len(self.link[j]))
                keep = np.ones(ia.size, dtype=bool)
                pair = [e for e in excluded if len(e) == 4]
                pair += [e[1:3] + e[4:] for e in excluded if len(e) == 6 and e[::3] == (i, j)]
                pair += [e[4:] + e[1:3] for e in excluded if len(e) == 6 and e[::3] == (j, i)]
                for la, pa, lb, pb in pair:
                    hit = (self.link[i][ia] == la) & (self.link[j][ib] == lb)
                    if pa is not None:
                        hit &= self.index[i][ia] == pa
                    if pb is not None:
                        hit &= self.index[j][ib] == pb
                    keep &= ~hit
                self.families["arms", i, j] = (i, j, ia[keep], ib[keep])
        for name, (objs, excl) in self.fixed.items():
            for k in range(len(self.arms)):
                ia, ib = self._grid(len(self.link[k]), len(objs))
                keep = np.ones(ia.size, dtype=bool)
                for e in excl[k]:
                    link, p, o = tuple(e) + (None,) * (3 - len(e))
                    hit = self.link[k][ia] == link
                    if p is not None:
                        hit &= self.index[k][ia] == p
                    if o is not None:
                        hit &= ib == o
                    keep &= ~hit
                self.families[name, k] = (k, name, ia[keep], ib[keep])
        for k, a in enumerate(self.arms):
            ia, ib = np.triu_indices(len(self.link[k]), 1)
            la, lb = self.link[k][ia], self.link[k][ib]
            keep = (lb - la) >= 2
            for x, y in a.self_excluded_pairs:
                keep &= ~(((la == x) & (lb == y)) | ((la == y) & (lb == x)))
            self.families["self", k] = (k, k, ia[keep], ib[keep])

    @staticmethod
    def _grid(m, k):
        ia, ib = np.meshgrid(np.arange(m), np.arange(k), indexing="ij")
        return ia.ravel(), ib.ravel()

    def describe(self, k, a):
        """(link, primitive within the link) of packed primitive a of arm k."""
        return int(self.link[k][a]), int(self.index[k][a])

    def check(self, qs, target, skip=()):
        """Family -> (closest value, pair) for one configuration per arm: the value is a proved
        lower bound of the pair's signed distance when it is >= ``target``, else the pair's
        exact signed distance. ``skip``: (family, a, b) primitive pairs left out."""
        S = [self.shapes[k].placed(self.arms[k].frames(q)[self.link[k] + 1] @ self.local[k])
             for k, q in enumerate(qs)]
        fixed = {name: Shapes(objs) for name, (objs, _) in self.fixed.items()}
        out = {}
        for fam, (i, j, ia, ib) in self.families.items():
            if skip:
                keep = np.array([(fam, a, b) not in skip for a, b in zip(ia, ib)], dtype=bool)
                ia, ib = ia[keep], ib[keep]
            if not ia.size:
                continue
            B = fixed[j] if isinstance(j, str) else S[j]
            low = certified_lower_bounds(S[i], ia, B, ib, target)
            w = int(np.argmin(low))
            v = float(low[w])
            if v < target:                          # not proved clear: the exact value
                pa = self.arms[i].primitives(qs[i])[self.link[i][ia[w]]][self.index[i][ia[w]]]
                if isinstance(j, str):
                    pb = self.fixed[j][0][ib[w]]
                else:
                    pb = self.arms[j].primitives(qs[j])[self.link[j][ib[w]]][self.index[j][ib[w]]]
                d = exact_distance(pa, pb)[0]
                v = d if d > 1e-6 else signed_distance(pa, pb, n_dir=1000)
            out[fam] = (v, (int(ia[w]), int(ib[w])))
        return out


def configurations(res):
    """Every configuration of a multi-arm run, per step: [q_arm0, q_arm1, ...] (the final one
    included)."""
    Q = [np.vstack([r.q, r.q_final[None]]) for r in res.runs]
    return [[Q[k][s] for k in range(len(Q))] for s in range(len(Q[0]))]


def assert_clear(ref, res, target=PROMISE, skip=(), label=""):
    """Every configuration of the run keeps every checked pair at >= target."""
    worst = {}
    for s, qs in enumerate(configurations(res)):
        for fam, (v, pair) in ref.check(qs, target, skip).items():
            assert v >= target, (f"{label} step {s}: {fam} pair {pair} at {1e3 * v:.3f} mm "
                                 f"(status {res.status})")
            worst[fam[0]] = min(worst.get(fam[0], np.inf), v)
    return worst


# ------------------------------------------------------------------ the scene generator
def test_random_four_arms_is_deterministic_clear_and_checks_its_arguments():
    a, b, c = random_four_arms(3), random_four_arms(3), random_four_arms(4)
    for x, y in zip(a.q_start, b.q_start):
        np.testing.assert_array_equal(x, y)
    assert all((x is None and y is None) or np.array_equal(x, y)
               for x, y in zip(a.targets, b.targets))
    np.testing.assert_array_equal(a.obstacles[0].htm, b.obstacles[0].htm)
    assert not all(np.array_equal(x, y) for x, y in zip(a.q_start, c.q_start))
    cart = a.davinci
    assert len(a.q_start) == len(a.targets) == 4 and a.chest is cart.chest
    # the setup joints stay where staff put them (four_arms()); active joints move
    base = ud.scenes.four_arms()
    for arm, q, q0 in zip(cart.arms, a.q_start, base.q_start):
        np.testing.assert_array_equal(q[arm.setup_joints], q0[arm.setup_joints])
        lim = arm.joint_limits
        assert ((q >= lim[:, 0]) & (q <= lim[:, 1])).all()
    # the start is clear by the independent reference, not just by the library's own check
    for sc in (a, c, random_four_arms(5)):
        ref = CartReference(sc.davinci.arms, sc.davinci.arm_pairs_excluded, sc.obstacles,
                            sc.chest)
        for fam, (v, pair) in ref.check(sc.q_start, D_SAFE).items():
            assert v >= D_SAFE - 1e-9, (fam, pair, v)
        assert min(four_arm_clearance(sc.davinci, sc.q_start, sc.obstacles, sc.chest)
                   .values()) >= D_SAFE
    # the sharing arms' targets lie in a small common space; arms without a task exist
    scenes = [random_four_arms(s) for s in range(6)]
    assert any(t is None for sc in scenes for t in sc.targets)
    for sc in scenes:
        tips = [T[:3, 3] for k, T in enumerate(sc.targets) if T is not None and k in (0, 1, 3)]
        assert len(tips) >= 2
        assert max(np.linalg.norm(p - q) for p in tips for q in tips) < 0.6
        assert sc.obstacles[0].htm[2, 3] + 0.05 < min(p[2] for p in tips) - 0.19
    full = random_four_arms(1, converge=(1.0, 1.0), meet_shift=0.0, none_prob=0.0)
    tips = [T[:3, 3] for T in full.targets[:2] + full.targets[3:]]
    assert max(np.linalg.norm(p - tips[0]) for p in tips) < 1e-12   # pulled all the way
    assert all(T is not None for T in full.targets)
    with pytest.raises(RuntimeError, match="d_safe"):
        random_four_arms(0, d_safe=0.5, max_tries=3)
    for kw, name in (({"seed": -1}, "seed"), ({"converge": (0.9, 0.1)}, "converge"),
                     ({"converge": (-0.1, 0.5)}, "converge"), ({"meet_shift": -1.0}, "meet_shift"),
                     ({"meet_shift": np.inf}, "meet_shift"), ({"none_prob": 1.5}, "none_prob"),
                     ({"sharing": (0,)}, "sharing"), ({"sharing": (0, 0)}, "sharing"),
                     ({"sharing": (0, 4)}, "sharing"), ({"d_safe": -0.01}, "d_safe"),
                     ({"max_tries": 0}, "max_tries")):
        with pytest.raises(ValueError, match=name):
            random_four_arms(**{"seed": 0, **kw})
    for kw, name in (({"seed": 1.5}, "seed"), ({"seed": True}, "seed"),
                     ({"converge": 0.5}, "converge"), ({"none_prob": "a"}, "none_prob"),
                     ({"sharing": "013"}, "sharing"), ({"sharing": (0, 1.0)}, "sharing")):
        with pytest.raises(TypeError, match=name):
            random_four_arms(**{"seed": 0, **kw})


# ------------------------------------------------------------------ held-out random scenes
#: Seeds of random_four_arms, picked among 20-31 (no gain was tuned on any of them) so that
#: together they bring every family to d_safe: 21, arm 0 to arm 1 and the table; 24, arms
#: 0-1, the table and the chest, arm 2 without a task; 26, arms 1-3 and the chest (measured
#: with the library's records). Without arm-to-arm rows every one of them collides.
HELD_OUT = (21, 24, 26)


@pytest.mark.parametrize("seed", HELD_OUT)
def test_held_out_four_arm_scenes_keep_every_pair_at_d_safe(seed):
    """Four arms, default options, 400 steps of 0.03 s: every configuration of every arm
    keeps every arm-to-arm pair of primitives (the design overlaps excluded), every table,
    chest and self pair at >= d_safe - 1 mm by the independent reference; the arms do meet
    (some pair of arms comes within 2 cm); without arm-to-arm rows the same scene collides,
    and the reference finds that overlap (the check is not vacuous)."""
    sc = random_four_arms(seed)
    cart = sc.davinci
    kw = dict(obstacles=sc.obstacles, chest=sc.chest, arm_pairs_excluded=cart.arm_pairs_excluded)
    res = ud.MultiArmController(cart.arms, sc.targets, **kw).run(sc.q_start, max_steps=400)
    assert res.status != "solver_failed" and not res.softened.any()
    ref = CartReference(cart.arms, cart.arm_pairs_excluded, sc.obstacles, sc.chest)
    worst = assert_clear(ref, res, label=f"seed {seed}")
    assert set(worst) == {"arms", "obstacles", "chest", "self"}
    assert min(v.min() for v in res.min_dist_arms.values()) < 0.02          # they meet
    free = ud.MultiArmController(cart.arms, sc.targets, arm_rows=False, **kw).run(
        sc.q_start, max_steps=400)
    k = int(np.argmin(np.min(list(free.min_dist_arms.values()), axis=0)))
    found = ref.check(configurations(free)[k], PROMISE)
    assert min(v for (fam, *_), (v, _) in found.items() if fam == "arms") < 0.0


# ------------------------------------------------------------------ rows = finite differences
@pytest.fixture(scope="module")
def close_pair():
    """Arms 0 and 1 of the four-arm scene with arm 0's first setup rotation back at q0 (its
    link 7 then comes within 6 mm of arm 1's tool) and every active joint of both arms moved
    by a fixed random amount (up to 0.05 rad), so that no pair is in a special alignment."""
    sc = ud.scenes.four_arms()
    a0, a1 = sc.davinci.arms[0], sc.davinci.arms[1]
    rng = np.random.default_rng(5)
    q0, q1 = sc.q_start[0].copy(), sc.q_start[1].copy()
    q0[1] = 0.0
    q0[a0.active_joints] += rng.uniform(-0.05, 0.05, len(a0.active_joints))
    q1[a1.active_joints] += rng.uniform(-0.05, 0.05, len(a1.active_joints))
    return sc, a0, a1, q0, q1


def test_arm_to_arm_rows_equal_finite_differences_in_both_arms_joints(close_pair):
    """The rows' coefficients (``compute_dist_arm``: ``jac`` d(dist)/dq_i, ``jac_other``
    d(dist)/dq_j) of the four closest separated pairs within the controller's pruning
    distance (mu_auto = 0.25 m) equal central differences (h = 1e-5) of the exact distance of
    the same two primitives (SOCP, cvxopt, tolerance 1e-10) in every joint of both arms, to
    1e-4 (coefficients are 0.6-1.2 m/rad; a row that left out one arm's block would be off
    by its size). Joints after a primitive's link do not move it: exactly zero there."""
    sc, a0, a1, q0, q1 = close_pair
    rows = a0.compute_dist_arm(a1, q0, q1, max_dist=0.25, tol=1e-12)
    design = (rows.link == 0) & (rows.obstacle_link == 0)       # arm_pairs_excluded
    pick = np.flatnonzero(~design & ~rows.intersecting & (rows.dist > 1e-3))
    pick = pick[np.argsort(rows.dist[pick])][:4]
    assert len(pick) == 4 and rows.dist[pick].max() < 0.05      # close pairs, several links
    h = 1e-5

    def dist(k, qa, qb):
        la, lb = int(rows.link[k]), int(rows.obstacle_link[k])
        pa = a0.links[la].primitives[int(rows.primitive[k])].moved(a0.frames(qa)[la + 1])
        pb = a1.links[lb].primitives[int(rows.obstacle[k])].moved(a1.frames(qb)[lb + 1])
        return exact_distance(pa, pb)[0]

    for k in pick:
        la, lb = int(rows.link[k]), int(rows.obstacle_link[k])
        assert dist(k, q0, q1) == pytest.approx(rows.dist[k], abs=1e-7)
        np.testing.assert_array_equal(rows.jac[k, la + 1:], 0.0)
        np.testing.assert_array_equal(rows.jac_other[k, lb + 1:], 0.0)
        for arm, q, J, last, which in ((a0, q0, rows.jac[k], la, 0),
                                       (a1, q1, rows.jac_other[k], lb, 1)):
            fd = np.zeros(arm.n)
            for j in range(last + 1):
                e = np.zeros(arm.n)
                e[j] = h
                plus = dist(k, q + e, q1) if which == 0 else dist(k, q0, q + e)
                minus = dist(k, q - e, q1) if which == 0 else dist(k, q0, q - e)
                fd[j] = (plus - minus) / (2 * h)
            np.testing.assert_allclose(J, fd, atol=1e-4, err_msg=f"row {k}, arm {which}")
            assert np.abs(fd).max() > 0.3                        # both arms' joints matter


def test_the_multi_arm_step_keeps_the_two_block_rows(close_pair):
    """Through the controller (there is no public ``MultiArmController.build``): arms 0 and 1
    sent to one point from the four-arm start (pairs 32 mm apart), one step without the
    guarantee. Its qdot meets every arm-to-arm row computed independently of the controller
    with both arms' blocks, -(J_0 qdot_0 + J_1 qdot_1) <= eta_auto (d - d_safe); some row is
    active with both blocks moving the pair; with one arm's block only, the same qdot would
    break an active row (the issue's bug: ``jac_other`` unused)."""
    sc, a0, a1, _, _ = close_pair
    meet = ud.scenes.four_arms(converge=1.0).targets
    q0, q1 = sc.q_start[0], sc.q_start[1]
    ctrl = ud.MultiArmController([a0, a1], [meet[0], meet[1]], chest=sc.chest,
                                 arm_pairs_excluded=sc.davinci.arm_pairs_excluded,
                                 guarantee=False)
    out = ctrl.step([q0, q1], dt=0.03)
    assert out["found"] and not out["softened"]
    v0, v1 = out["qdot"]
    rows = a0.compute_dist_arm(a1, q0, q1, max_dist=0.25, tol=1e-12)
    keep = ~((rows.link == 0) & (rows.obstacle_link == 0))
    assert rows.dist[keep].min() >= D_SAFE
    lhs = -(rows.jac[keep] @ v0 + rows.jac_other[keep] @ v1)
    rhs = 0.5 * (rows.dist[keep] - D_SAFE)
    assert (lhs <= rhs + 1e-5).all(), (lhs - rhs).max()
    active = np.flatnonzero(np.abs(lhs - rhs) < 1e-5)
    assert active.size, "no arm-to-arm row is active: the step does not test the rows"
    b0, b1 = -(rows.jac[keep] @ v0)[active], -(rows.jac_other[keep] @ v1)[active]
    assert (np.abs(b0) > 1e-3).any() and (np.abs(b1) > 1e-3).any()
    assert ((b0 > rhs[active] + 1e-4) | (b1 > rhs[active] + 1e-4)).any()


# ------------------------------------------------------------------ moving targets
#: The circle: radius 2 cm, tangential speed 1 cm/s (0.5 rad/s, one turn in 12.6 s, about a
#: surgeon's slow hand), the tool's orientation held; the tip starts on it.
RADIUS, SPEED = 0.02, 0.01
#: K = 2 (the thesis's gain), dt = 0.03 s. Without feedforward the error obeys
#: r_{k+1} = (1 - K dt) r_k + v dt: a lag of v / K = 5 mm. With it, r_{k+1} = (1 - K dt) r_k
#: + (second-order terms): the chord-versus-arc and linearisation error of a step is about
#: a dt^2 / 2 with a = v^2 / R = 5 mm/s^2, 2.3e-6 m, so r stays near 2.3e-6 / (K dt) = 38 um;
#: the bound allows 2.5 times that for the damping (0.001 I) and the arm's curvature.
LAG_BOUND = 1e-4
SETTLE = 2.0                     # s, after which the bound must hold (the start is on the circle)


def circle(T0, plane=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))):
    """t -> (4, 4): T0's tip moved on the circle through it (centre T0's tip - R e1)."""
    e1, e2 = (np.asarray(e, dtype=float) for e in plane)
    w = SPEED / RADIUS
    centre = T0[:3, 3] - RADIUS * e1

    def pose(t):
        T = T0.copy()
        T[:3, 3] = centre + RADIUS * (np.cos(w * t) * e1 + np.sin(w * t) * e2)
        return T
    return pose


class WithoutFeedforward(ud.PoseTask):
    """The same moving target tracked without its velocity (what the feedforward removes)."""

    def feedforward(self):
        return np.zeros(6)


def position_lag(res, dt=0.03):
    err = np.linalg.norm(res.r[:, :3], axis=1)
    return err[np.arange(len(err)) * dt >= SETTLE - 1e-9]


def test_qp_controller_tracks_a_moving_circle_with_bounded_lag(cart):
    """Arm 1 from q0, its target a callable t -> (4, 4) on the circle (RADIUS, SPEED), 9 s:
    after SETTLE the position error stays below LAG_BOUND (derived above) and the axes stay
    aligned; the same target given as a (T, 4, 4) array (one pose per step) gives the same
    steps; without the feedforward the error is the predicted lag v / K (5 mm, +-10%)."""
    arm = cart.arms[1]
    path = circle(arm.fkm(arm.q0))
    ctrl = ud.QPController(arm, target=path, chest=cart.chest)
    res = ctrl.run(arm.q0, dt=0.03, max_steps=300)
    assert res.status == "max_steps" and res.steps == 300     # a moving target never ends
    lag = position_lag(res)
    assert lag.max() < LAG_BOUND, lag.max()
    assert res.r[res.t >= SETTLE, 3:].max() < 1e-3            # 1 - cos: < 2.6 deg
    # the tip really went round: after 9 s (4.5 rad) the target is 3.1 cm from the start
    tip = [arm.fkm(q)[:3, 3] for q in res.q]
    assert np.linalg.norm(tip[-1] - path(res.t[-1])[:3, 3]) < LAG_BOUND
    assert np.linalg.norm(tip[-1] - tip[0]) > 0.025
    poses = np.stack([path(k * 0.03) for k in range(301)])
    arr = ud.QPController(arm, target=poses, chest=cart.chest).run(arm.q0, dt=0.03,
                                                                   max_steps=300)
    np.testing.assert_allclose(arr.q, res.q, atol=1e-10)
    slow = ud.QPController(arm, task=WithoutFeedforward(path), chest=cart.chest).run(
        arm.q0, dt=0.03, max_steps=300)
    assert position_lag(slow).min() == pytest.approx(SPEED / 2.0, rel=0.1)


def test_multi_arm_controller_tracks_moving_circles_with_bounded_lag():
    """The four-arm scene (table, chest, arm-to-arm rows): arms 1 and 3 follow circles
    (arm 1's horizontal, arm 3's vertical), arms 0 and 2 have no task; 9 s. After SETTLE
    both position errors stay below LAG_BOUND, and the arms not tracking stay still."""
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    arms = cart.arms
    paths = [None, circle(arms[1].fkm(sc.q_start[1])), None,
             circle(arms[3].fkm(sc.q_start[3]), ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))]
    res = ud.MultiArmController(arms, paths, obstacles=sc.obstacles, chest=sc.chest,
                                arm_pairs_excluded=cart.arm_pairs_excluded).run(
        sc.q_start, dt=0.03, max_steps=300)
    assert res.status == "max_steps" and res.steps == 300
    for k in (1, 3):
        lag = position_lag(res.runs[k])
        assert lag.max() < LAG_BOUND, (k, lag.max())
    for k in (0, 2):
        assert np.abs(res.runs[k].q - sc.q_start[k]).max() < 1e-9


# ------------------------------------------------------------------ a start in collision
@pytest.fixture(scope="module")
def arms_inside():
    """The four-arm scene with arm 0's first setup rotation at -0.03 rad: arm 0's link 7
    (primitives 5, a cylinder, and 2, a box) is 7.4 and 6.3 mm deep in arm 1's tool (link 8,
    primitive 0), and six more arm 0 / arm 1 pairs (links 5, 7 and 8) are 2.5-8.8 mm apart,
    below d_safe; every other pair is clear (all by the reference). Returns the scene, the
    start, the reference, those eight pairs (packed indices) and them as CartReference's
    skip."""
    sc = ud.scenes.four_arms()
    cart = sc.davinci
    q = [x.copy() for x in sc.q_start]
    q[0][1] = -0.03
    ref = CartReference(cart.arms, cart.arm_pairs_excluded, sc.obstacles, sc.chest)
    fam = ("arms", 0, 1)
    _, _, ia, ib = ref.families[fam]
    S0 = ref.shapes[0].placed(cart.arms[0].frames(q[0])[ref.link[0] + 1] @ ref.local[0])
    S1 = ref.shapes[1].placed(cart.arms[1].frames(q[1])[ref.link[1] + 1] @ ref.local[1])
    low = certified_lower_bounds(S0, ia, S1, ib, D_SAFE)
    P0 = [p for link in cart.arms[0].primitives(q[0]) for p in link]
    P1 = [p for link in cart.arms[1].primitives(q[1]) for p in link]
    pick = [(int(a), int(b)) for a, b in zip(ia[low < D_SAFE], ib[low < D_SAFE])
            if signed_distance(P0[a], P1[b], n_dir=1000) < D_SAFE]
    assert len(pick) == 8
    assert sorted({ref.describe(0, a)[0] for a, _ in pick}) == [5, 7, 8]
    inside = [(ref.describe(0, a), ref.describe(1, b)) for a, b in pick
              if signed_distance(P0[a], P1[b], n_dir=1000) < 0]
    assert sorted(inside) == [((7, 2), (8, 0)), ((7, 5), (8, 0))]
    skip = {(fam, a, b) for a, b in pick}
    for f, (v, pair) in ref.check(q, D_SAFE, skip).items():
        assert v >= D_SAFE, (f, pair, v)
    return sc, q, ref, pick, skip


def _pair_depths(ref, qs, pick):
    """Signed distance (a lower bound converged to about 1e-6 m by the direction search) of
    the arm 0 / arm 1 pairs ``pick`` at qs."""
    S0 = ref.shapes[0].placed(ref.arms[0].frames(qs[0])[ref.link[0] + 1] @ ref.local[0])
    S1 = ref.shapes[1].placed(ref.arms[1].frames(qs[1])[ref.link[1] + 1] @ ref.local[1])
    ia, ib = np.array([a for a, _ in pick]), np.array([b for _, b in pick])
    return certified_lower_bounds(S0, ia, S1, ib, np.inf, min_step=1e-9)


@pytest.mark.parametrize("dt", [0.03, 0.1])
def test_a_start_with_two_arms_inside_each_other_gets_out(arms_inside, dt):
    """Issue 12 (with issue 11's rules): the run does not fail; its record shows the depth at
    the start (the closest arm-0/arm-1 distance = the reference's -7.4 mm, not 0); the
    recovery rows push the pairs apart (the closest of the eight pairs below d_safe at the
    start never gets closer while below d_safe - 1 mm, and all eight are above it from 1 s
    on); every other pair stays at >= d_safe - 1 mm at every configuration."""
    sc, q, ref, pick, skip = arms_inside
    cart = sc.davinci
    depth0 = _pair_depths(ref, q, pick)
    assert depth0.min() == pytest.approx(-0.00742, abs=1e-5)
    pa = cart.arms[0].primitives(q[0])[7][5]
    pb = cart.arms[1].primitives(q[1])[8][0]
    assert signed_distance(pa, pb) == pytest.approx(depth0.min(), abs=1e-6)
    res = ud.MultiArmController(cart.arms, sc.targets, obstacles=sc.obstacles, chest=sc.chest,
                                arm_pairs_excluded=cart.arm_pairs_excluded).run(
        q, dt=dt, max_steps=int(round(3.0 / dt)))
    assert res.status in ("converged", "local_minimum", "max_steps"), res.end_reason
    assert res.min_dist_arms[(0, 1)][0] == pytest.approx(depth0.min(), abs=1e-5)
    assert res.summary()["min_dist_arms_m"]["0-1"] == pytest.approx(depth0.min(), abs=1e-5)
    Q = configurations(res)
    d = np.array([_pair_depths(ref, qs, pick).min() for qs in Q])
    t = np.arange(len(d)) * dt
    below = d[:-1] < PROMISE
    assert (d[1:][below] >= d[:-1][below] - 1e-6).all(), np.round(1e3 * d, 3)
    assert d[-1] > d[0] and (d[t >= 1.0 - 1e-9] >= PROMISE).all(), np.round(1e3 * d, 3)
    assert_clear(ref, res, skip=skip, label=f"dt {dt}")


def test_an_infeasible_multi_arm_step_is_softened_named_and_names_its_pairs(arms_inside):
    """Issue 12, scope 5 (issue 11's rules): arms inside each other and held still (qdot = 0
    as equalities on every arm), so the recovery rows cannot be met. Every step is solved
    softened (not ``solver_failed``), its status says so, and the result names the pairs that
    caused it, as one arm's RunResult.violations does: arm 0's link 7 against arm 1's link 8
    (primitive 0), with the depth (-7.4 mm) and the excess."""
    sc, q, ref, pick, skip = arms_inside
    cart = sc.davinci
    res = ud.MultiArmController(cart.arms, sc.targets, obstacles=sc.obstacles, chest=sc.chest,
                                arm_pairs_excluded=cart.arm_pairs_excluded,
                                extra_constraints=[Hold()]).run(q, dt=0.03, max_steps=5)
    assert res.status != "solver_failed" and res.steps == 5
    assert res.softened.all() and res.summary()["softened_steps"] == 5
    assert all(s.startswith("softened") for s in res.runs[0].solver_status)
    for k in range(4):                                          # held: nobody moved
        assert np.abs(res.runs[k].qdot).max() < 1e-6
    # the pairs behind it, per step, in either arm's record (arm 0's rows or arm 1's)
    named = [(step, v) for k in (0, 1) for step, v in res.runs[k].violations]
    assert named, "a softened multi-arm step does not say which pairs caused it"
    at0 = [v for step, v in named if step == 0]
    assert any({v.get("link"), v.get("obstacle_link")} == {7, 8} and "arm" in v["family"]
               and v["distance"] == pytest.approx(-0.00742, abs=1e-4) and v["excess"] > 0
               for v in at0), at0
