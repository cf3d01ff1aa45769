"""The compiled per-step path against independent truths: pair families, the QP it writes,
cached engines in a user's loop, batches of configurations."""

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import CollisionRows, CouplingRows, JointLimitRows, StepState
from uaibot_davinci.robots.distance_rows import (DistanceEngine, OtherArm, SelfPairs,
                                                 StaticObstacles)


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def test_duplicate_family_names_are_refused(scene):
    walls = StaticObstacles(scene.walls, name="walls")
    with pytest.raises(ValueError, match="two families are named 'walls'"):
        DistanceEngine(scene.arm, [walls, StaticObstacles(scene.walls[:2], name="walls")])
    with pytest.raises(TypeError, match=r"families\[0\]"):
        DistanceEngine(scene.arm, ["walls"])


def test_two_other_arms_with_one_name_keep_their_rows(scene):
    # two carts' arm 2 (same name) placed apart: each must keep its own family and rows
    a, b = scene.davinci.arms[2], ud.create_davinci(htm=ud.trn([0.0, 0.6, 0.0])).arms[2]
    assert a.name == b.name
    ctrl = ud.QPController(scene.arm, target=scene.target, other_arms=[a, b], mu_auto=np.inf)
    names = ctrl.distances.family_names
    assert len(set(names)) == len(names) and sum(n.startswith("arm:") for n in names) == 2
    res = ctrl.step(scene.q_start)
    m = scene.arm.n_primitives
    for name in names[-2:]:
        assert res.rows[name] == m * a.n_primitives        # mu_auto = inf: every pair
    # each family's rows against its own arm (compute_dist_arm: an independent engine)
    for name, other in zip(names[-2:], (a, b)):
        ref = scene.arm.compute_dist_arm(other, scene.q_start, other.q0)
        np.testing.assert_allclose(np.sort(res.distances[name].dist), np.sort(ref.dist),
                                   atol=2e-7)


def test_row_count_equals_the_rows_of_the_qp(scene):
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest, lock_setup=True)
    for q in (scene.q_start, scene.q_start + 0.05):
        res = ctrl.step(q)
        qp = ctrl.build(q)
        assert res.n_rows == len(qp.h) + len(qp.b) == sum(res.rows.values())


def _reference_qp(ctrl, q):
    """The step's QP stacked from every family's own rows() in numpy (the readable path)."""
    arm = ctrl.arm
    dist = ctrl.distances.compute_frames(arm.frames(q))
    state = StepState(arm, q, arm.frames(q), ctrl.q_ref, {k: dist[k] for k in dist})
    G, h, A, b = [], [], [], []
    for c in ctrl.constraints:
        rw = c.rows(state)
        (A if rw.equality else G).append(rw.G)
        (b if rw.equality else h).append(rw.h)
    r, Jr = ctrl.task.evaluate(arm, arm.frames(q))
    H = 2 * Jr.T @ Jr + ctrl.damping * np.eye(arm.n)
    return H, 2 * ctrl.K * Jr.T @ r, np.vstack(G), np.concatenate(h), np.vstack(A), \
        np.concatenate(b)


def _rowset(G, h):
    rows = np.column_stack([G, h])
    return rows[np.lexsort(rows.T[::-1])]


def test_compiled_qp_equals_the_families_own_rows(scene, rng):
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    ctrl.reset(scene.q_start)
    for _ in range(4):
        q = scene.q_start + rng.normal(scale=0.05, size=scene.arm.n)
        # both from cold starts: the same witness points where they are not unique
        ctrl.distances.reset_warm_start()
        qp = ctrl.build(q)
        ctrl.distances.reset_warm_start()
        H, f, G, h, A, b = _reference_qp(ctrl, q)
        np.testing.assert_allclose(qp.H, H, atol=1e-12)
        np.testing.assert_allclose(qp.f, f, atol=1e-12)
        # the same rows, in any order (the kernel writes them pair by pair)
        np.testing.assert_allclose(_rowset(qp.G, qp.h), _rowset(G, h), atol=1e-12)
        np.testing.assert_allclose(_rowset(qp.A, qp.b), _rowset(A, b), atol=1e-12)


def test_daqp_direct_and_qpsolvers_backends_agree(scene):
    from uaibot_davinci.control import solve_qp
    ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                           chest=scene.chest)
    assert ctrl.solver == "daqp"
    res = ctrl.run(scene.q_start, max_steps=60)
    for q in res.q[::15]:
        ctrl.distances.reset_warm_start()
        direct = ctrl.step(q).qdot                       # daqp on the controller's arrays
        ctrl.distances.reset_warm_start()
        qp = ctrl.build(q)                               # the same QP, in qpsolvers' form
        ref = solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, "cvxopt")
        assert ref.found
        # daqp's answer is feasible and at least as good as the interior-point one
        assert np.all(qp.G @ direct <= qp.h + 1e-9)
        np.testing.assert_allclose(qp.A @ direct, qp.b, atol=1e-9)
        assert qp.objective(direct) <= qp.objective(ref.x) + 1e-8
        np.testing.assert_allclose(direct, ref.x, atol=1e-3)


def test_subclass_that_redefines_rows_is_stacked_from_its_rows(scene):
    # a user's family derived from a compiled one must get its own rows, not the parent's
    class Tighter(JointLimitRows):
        name = "tighter_limits"

        def rows(self, st):
            rw = super().rows(st)
            return type(rw)(rw.G, 0.5 * rw.h)

    ctrl = ud.QPController(scene.arm, target=scene.target, joint_limits=False,
                           velocity_limits=False, coupling=False, self_collision=False,
                           extra_constraints=[Tighter()])
    qp = ctrl.build(scene.q_start)
    assert qp.lb is None
    ref = Tighter().rows(StepState(scene.arm, scene.q_start, scene.arm.frames(scene.q_start),
                                   scene.q_start, {}))
    np.testing.assert_allclose(_rowset(qp.G, qp.h), _rowset(ref.G, ref.h))


def test_compute_dist_in_a_loop_follows_moved_obstacles(scene):
    arm, q = scene.arm, scene.q_start
    walls = list(scene.walls)
    first = arm.compute_dist(walls, q, max_dist=0.5)
    k = int(first.obstacle[np.argmin(first.dist)])                # the closest wall moves
    walls[k] = walls[k].moved(ud.trn([0.0, 0.05, 0.0]))
    moved = arm.compute_dist(walls, q, max_dist=0.5)
    fresh = DistanceEngine(arm, [StaticObstacles(walls, 0.5)]).compute(q)["external"]
    np.testing.assert_allclose(np.sort(moved.dist), np.sort(fresh.dist), atol=2e-7)
    assert abs(moved.dist[moved.obstacle == k].min() - first.dist[first.obstacle == k].min()) \
        > 1e-3
    walls[k].htm = ud.trn([5.0, 0, 0])                            # moved by assignment
    far = arm.compute_dist(walls, q, max_dist=0.5)
    assert k not in far.obstacle.tolist()
    assert len(arm.compute_dist([], q)) == 0 and len(arm.compute_dist(None, q)) == 0


def test_compute_dist_takes_a_batch_of_configurations(scene, rng):
    arm = scene.arm
    Q = scene.q_start + rng.normal(scale=0.1, size=(5, arm.n))
    for fun in (lambda x: arm.compute_dist(scene.walls, x, max_dist=0.5),
                lambda x: arm.compute_dist_chest(scene.chest, x, max_dist=0.5),
                lambda x: arm.compute_dist_auto(x, max_dist=0.25)):
        batch = fun(Q)
        assert len(batch) == len(Q)
        for b, q in zip(batch, Q):
            one = fun(q)
            np.testing.assert_array_equal(b.link, one.link)
            np.testing.assert_allclose(b.dist, one.dist, atol=2e-7)
            np.testing.assert_allclose(b.jac, one.jac, atol=1e-5)


def test_families_as_objects(scene):
    arm = scene.arm
    fams = [StaticObstacles(scene.walls, 0.5), StaticObstacles(scene.chest, 0.5,
                                                               exclude=arm.chest_excluded,
                                                               name="chest"),
            SelfPairs(0.25), OtherArm(scene.davinci.arms[2], 0.25)]
    eng = DistanceEngine(arm, fams)
    rows = eng.compute(scene.q_start)
    assert list(rows) == ["external", "chest", "self", "arm:arm2"]
    assert rows[fams[2]] is rows["self"]                  # by object or by name
    np.testing.assert_allclose(
        rows["chest"].dist, arm.compute_dist_chest(scene.chest, scene.q_start, 0.5).dist,
        atol=2e-7)
    with pytest.raises(ValueError, match="itself"):
        DistanceEngine(arm, [OtherArm(arm)])


def test_build_and_step_check_the_shape_of_q(scene):
    ctrl = ud.QPController(scene.arm, target=scene.target)
    for call in (ctrl.build, ctrl.step):
        with pytest.raises(ValueError, match="q must have shape"):
            call(np.vstack([scene.q_start, scene.q_start]))


def test_import_loads_neither_numba_nor_qpsolvers():
    import subprocess
    import sys
    code = ("import sys, uaibot_davinci; "
            "print(','.join(m for m in ('numba', 'qpsolvers', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_a_batch_is_one_call_whose_rows_equal_single_calls_bit_for_bit(scene, rng):
    """compute_dist* of Q (B, n) runs every configuration in one compiled call; each
    configuration's rows are those of a single call at it, exactly (no warm start carried
    from one configuration to the next), and the flat view agrees with the items."""
    arm, other = scene.arm, scene.davinci.arms[2]
    Q = scene.q_start + rng.normal(scale=0.1, size=(6, arm.n))
    Q[3] = Q[2]                                           # a repeat: still measured cold
    fields = ("dist", "jac", "point_robot", "point_obstacle", "normal", "link", "primitive",
              "obstacle", "obstacle_link", "intersecting", "converged", "iterations", "gap",
              "jac_other")
    for fun in (lambda x: arm.compute_dist(scene.walls, x),
                lambda x: arm.compute_dist(scene.walls, x, max_dist=0.3),
                lambda x: arm.compute_dist_chest(scene.chest, x),
                lambda x: arm.compute_dist_auto(x, max_dist=0.25),
                lambda x: arm.compute_dist_arm(other, x, other.q0)):
        batch = fun(Q)
        assert len(batch) == len(Q) and batch.offsets.shape == (len(Q) + 1,)
        singles = [fun(q) for q in Q]
        for b, one in enumerate(singles):
            for f in fields:
                x, y = getattr(one, f), getattr(batch[b], f)
                assert (x is None and y is None) or np.array_equal(x, y), (f, b)
        assert batch[-1].dist.tolist() == singles[-1].dist.tolist()
        np.testing.assert_array_equal(batch.min_dist, [one.min_dist for one in singles])
        np.testing.assert_array_equal(batch.rows.dist, np.concatenate([o.dist for o in singles]))
        np.testing.assert_array_equal(np.bincount(batch.config, minlength=len(Q)),
                                      [len(o) for o in singles])
    empty = arm.compute_dist([], Q)
    assert len(empty) == len(Q) and len(empty.rows) == 0 and np.all(empty.min_dist == np.inf)
    with pytest.raises(IndexError):
        empty[len(Q)]
