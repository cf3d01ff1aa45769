"""The escape from local minima in the run loop (issue 21): through the public API.

Independent truth: every recorded configuration of a run measured with the library's narrow
phase on primitives placed at the arm's frames (``test_planning.TruePairs``:
``ud.distance_pairs`` on ``arm.primitive_arrays(q)``, no distance engine, no broad phase),
and forward kinematics (``arm.fkm``) for the goal. Hard scenes as ``benchmarks/bench_escape``
makes them: thesis-like walls moved and turned, a target configuration clear of them whose
straight joint path from the start passes through a wall.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import uaibot_davinci as ud
from test_planning import TruePairs

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_escape import hard_scene  # noqa: E402

D_SAFE = 0.01
#: hard scenes (bench_escape's seeds) where the bare controller stalls
STUCK_SEEDS = (2, 9)


def _ctrl(scene, target, **kw):
    return ud.QPController(scene.arm, target=target, obstacles=scene.walls, chest=scene.chest,
                           **kw)


@pytest.mark.parametrize("seed", STUCK_SEEDS)
def test_hard_scene_escapes_and_stays_clear(seed):
    """The bare controller ends local_minimum; the default run converges to the pose (forward
    kinematics), every recorded configuration keeps every pair at >= d_safe - 0.1 mm (the
    exact reference), and its escapes say what happened."""
    scene, q_goal = hard_scene(seed)
    target = scene.arm.fkm(q_goal)
    bare = _ctrl(scene, target, escape=False).run(scene.q_start)
    assert bare.status == "local_minimum"
    assert bare.escapes == []
    res = _ctrl(scene, target).run(scene.q_start)
    assert res.status == "converged", repr(res)
    p = scene.arm.fkm(res.q[-1])[:3, 3]
    assert np.max(np.abs(p - target[:3, 3])) < 5e-4
    truth = TruePairs(scene.arm, scene.walls, scene.chest)
    worst = min(truth.minimum(q) for q in res.q)
    assert worst >= D_SAFE - 1e-4
    assert res.escapes
    first, last = res.escapes[0], res.escapes[-1]
    assert first.success and first.nodes >= 2 and first.plan_time > 0.0
    assert first.why in ("still", "no progress", "slow progress")
    assert 0 <= first.step < res.steps and first.t == pytest.approx((first.step + 1) * res.dt)
    assert np.allclose(first.path[0], res.q[first.step + 1])    # planned from where it stood
    assert last.reached and not any(e.reached for e in res.escapes[:-1])
    s = res.summary()
    assert len(s["escapes"]) == len(res.escapes)
    assert s["escapes"][0]["nodes"] == first.nodes
    assert s["escapes"][0]["path_length"] == pytest.approx(first.length)
    assert "escape at step" in repr(res)
    # the path's waypoints honour the coupling and the limits, and are clear (exact)
    for q in first.path:
        assert scene.arm.within_limits(q)
        assert truth.minimum(q) >= D_SAFE - 1e-4


def test_blocked_target_ends_local_minimum_with_the_reason():
    """A box around the thesis target's tool tip: the run stalls in front of it, plans, and
    ends local_minimum saying the target pose is blocked (and how close the best came)."""
    th = ud.scenes.thesis()
    block = ud.Box(ud.trn(th.target[:3, 3]), 0.1, 0.1, 0.1)
    res = ud.QPController(th.arm, target=th.target, obstacles=list(th.walls) + [block],
                          chest=th.chest).run(th.q_start)
    assert res.status == "local_minimum"
    assert "the target pose is blocked" in res.end_reason
    assert res.escapes and not res.escapes[0].success
    assert res.escapes[0].reason == "target pose is blocked"
    assert res.escapes[0].best_clearance is not None and res.escapes[0].best_clearance < 0.0
    assert "blocked" in repr(res)


def test_thesis_run_never_escapes_and_is_unchanged():
    """The thesis run converges without a stall: no escape, and the same trajectory as with
    escape=False (bit for bit)."""
    th = ud.scenes.thesis()
    a = ud.QPController(th.arm, target=th.target, obstacles=th.walls, chest=th.chest)
    b = ud.QPController(th.arm, target=th.target, obstacles=th.walls, chest=th.chest,
                        escape=False)
    ra, rb = a.run(th.q_start), b.run(th.q_start)
    assert ra.status == rb.status == "converged"
    assert ra.escapes == [] and ra.summary()["escapes"] == []
    assert np.array_equal(ra.q, rb.q)
    assert a.tasks == b.tasks or len(a.tasks) == 1


def test_escape_is_validated():
    th = ud.scenes.thesis()
    with pytest.raises(TypeError, match="escape"):
        ud.QPController(th.arm, target=th.target, escape="yes")
    with pytest.raises(TypeError, match="escape"):
        ud.QPController(th.arm, target=th.target, escape=1)


def test_tracking_task_follows_the_reference():
    """TrackingTask: r = q - q_ref(t), J = I, feedforward -qdot_ref(t) (finite difference of
    the reference)."""
    from uaibot_davinci.control.escape import TrackingTask
    from uaibot_davinci.planning import PathReference

    th = ud.scenes.thesis()
    arm = th.arm
    qa = th.q_start
    qb = qa.copy()
    qb[4] += 0.5
    ref = PathReference(np.array([qa, qb]), arm.velocity_limits, speed=0.5, t0=1.0)
    tk = TrackingTask(ref, arm.n)
    t, h = 1.3, 1e-6
    tk.at(t, 0.03)
    q = qa + 0.01
    r, J = tk.evaluate_state(ud.control.StepState(arm, q, arm.frames(q), q))
    assert np.allclose(r, q - ref.at(t)[0]) and np.array_equal(J, np.eye(arm.n))
    fd = (ref.at(t + h)[0] - ref.at(t - h)[0]) / (2 * h)
    assert np.allclose(-tk.feedforward(), fd, atol=1e-6)
    assert not tk.converged(r)


def test_four_arms_a_stuck_arm_plans_with_the_others_where_they_are():
    """Four arms, a plate across arm 0's way to its target: the cart stalls, arm 0 (the
    farthest from its target) plans among the walls, the chest and the other three arms
    where they stand; its goal configurations all collide (the target lies among the other
    arms), so the run ends local_minimum saying the target pose is blocked, on the same
    trajectory as escape=False (a failed plan moves nothing), arm 0's escape in its run."""
    sc = ud.scenes.four_arms()
    arms = sc.davinci.arms
    pa, pt = arms[0].fkm(sc.q_start[0])[:3, 3], sc.targets[0][:3, 3]
    z = (pt - pa) / np.linalg.norm(pt - pa)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    H = np.eye(4)
    H[:3, 0], H[:3, 1], H[:3, 2], H[:3, 3] = x, np.cross(z, x), z, 0.5 * (pa + pt)
    walls = list(sc.obstacles) + [ud.Box(H, 0.15, 0.15, 0.01)]
    runs = [ud.MultiArmController(arms, sc.targets, obstacles=walls, chest=sc.chest,
                                  arm_pairs_excluded=sc.davinci.arm_pairs_excluded,
                                  escape=esc).run(sc.q_start) for esc in (False, True)]
    bare, res = runs
    assert bare.status == res.status == "local_minimum"
    assert "the target pose is blocked" in res.end_reason
    assert np.array_equal(bare.runs[0].q, res.runs[0].q)
    e = res.runs[0].escapes
    assert len(e) == 1 and not e[0].success and e[0].step == res.steps - 1
    assert all(r.escapes == [] for r in res.runs[1:]) and all(r.escapes == [] for r in bare.runs)
    assert res.summary()["arms"][0]["escapes"][0]["reason"] == "target pose is blocked"
    assert "escape at step" in repr(res) and "escape at step" not in repr(bare)


def _arm_to_arm_min(arms, qs, k, excluded):
    """Smallest distance between arm k and every other arm at qs (one configuration per arm),
    over every primitive pair but the cart's by-design exclusions (``ud.distance_pairs``)."""
    worst = np.inf
    Pk = arms[k].primitive_arrays(qs[k])
    for j in range(len(arms)):
        if j == k:
            continue
        skip = {(e[1], e[2], e[4], e[5]) if e[0] == k else (e[4], e[5], e[1], e[2])
                for e in excluded if {e[0], e[3]} == {k, j}}
        Pj = arms[j].primitive_arrays(qs[j])
        ia, ib = [], []
        for a in range(arms[k].n_primitives):
            for b in range(arms[j].n_primitives):
                la, pa = int(arms[k].primitive_link[a]), int(arms[k].primitive_index_in_link[a])
                lb, pb = int(arms[j].primitive_link[b]), int(arms[j].primitive_index_in_link[b])
                if any(s[0] == la and s[1] in (None, pa) and s[2] == lb and s[3] in (None, pb)
                       for s in skip):
                    continue
                ia.append(a)
                ib.append(b)
        d = ud.distance_pairs(Pk.take(np.array(ia)), Pj.take(np.array(ib)), tol=1e-9).dist
        worst = min(worst, float(d.min()))
    return worst


def test_four_arms_a_stuck_arm_escapes_and_the_cart_stays_clear():
    """Four arms, arm 2 sent to a clear configuration behind a thin plate (4 mm) across its
    tip's way, the other arms without a task: escape=False stalls in front of the plate;
    the default run plans arm 2 around it (the other arms where they stand) and converges.
    Every recorded configuration of arm 2 keeps the walls, the chest and itself at >= d_safe
    - 0.1 mm and every other arm at >= d_safe - 0.1 mm (exact distances)."""
    sc = ud.scenes.four_arms()
    arms = sc.davinci.arms
    k = 2
    q_goal = sc.q_start[k].copy()
    q_goal[arms[k].active_joints] = [1.347, -1.758, 0.018]
    for c in arms[k].couplings:
        q_goal[c.follower] = c.ratio * q_goal[c.leader]
    target = arms[k].fkm(q_goal)
    pa, pt = arms[k].fkm(sc.q_start[k])[:3, 3], target[:3, 3]
    z = (pt - pa) / np.linalg.norm(pt - pa)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    H = np.eye(4)
    H[:3, 0], H[:3, 1], H[:3, 2], H[:3, 3] = x, np.cross(z, x), z, 0.5 * (pa + pt)
    walls = list(sc.obstacles) + [ud.Box(H, 0.12, 0.12, 0.004, name="plate")]
    targets = [None] * 4
    targets[k] = target
    bare, res = [ud.MultiArmController(arms, targets, obstacles=walls, chest=sc.chest,
                                       escape=esc).run(sc.q_start) for esc in (False, True)]
    assert bare.status == "local_minimum" and bare.runs[k].escapes == []
    assert res.status == "converged", repr(res)
    tip = arms[k].fkm(res.runs[k].q[-1])[:3, 3]
    assert np.max(np.abs(tip - pt)) < 5e-4
    e = res.runs[k].escapes
    assert e and e[0].success and e[-1].reached
    assert all(res.runs[j].escapes == [] for j in range(4) if j != k)
    truth = TruePairs(arms[k], walls, sc.chest)
    assert min(truth.minimum(q) for q in res.runs[k].q) >= D_SAFE - 1e-4
    excluded = sc.davinci.arm_pairs_excluded
    for i in range(0, res.steps + 1, 3):
        qs = [r.q[min(i, len(r.q) - 1)] for r in res.runs]
        assert _arm_to_arm_min(arms, qs, k, excluded) >= D_SAFE - 1e-4
    assert "escape at step" in repr(res)


def test_four_arms_without_arm_rows_escape_with_the_others_placed_where_they_are():
    """Without arm-to-arm rows an arm's controller has no other-arm families, and the
    escape's checker checks only the arms before it (``more_arms``): the stuck arm's plan
    holds exactly those, where they are (this run raised "q_others must hold 1
    configurations ... got 3" when the escape placed all three). The run ends; each escape's
    checker holds the arms it names at the cart's configuration of that step."""
    scene = ud.scenes.random_four_arms(4)
    cart = scene.davinci
    ctrl = ud.MultiArmController(cart.arms, scene.targets, obstacles=scene.obstacles,
                                 chest=scene.chest, arm_rows=False,
                                 arm_pairs_excluded=cart.arm_pairs_excluded)
    res = ctrl.run(scene.q_start, dt=0.03, max_steps=300)
    assert res.status in ("converged", "local_minimum", "max_steps")
    escaped = [i for i, r in enumerate(res.runs) if r.escapes]
    assert escaped, "the scene no longer stalls an arm: pick another seed"
    for i in escaped:
        checker = ud.PathChecker.from_controller(ctrl.controllers[i], more_arms=cart.arms[:i])
        assert checker.other_arms == tuple(cart.arms[:i])
