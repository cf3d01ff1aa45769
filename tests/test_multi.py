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
                         cart.arm_pairs_excluded)
    assert d.min() >= 0.01 - 1e-4
    assert np.abs(res.runs[1].qdot).max() > 1e-3          # arm 2 moved out of the way
    free = ud.MultiArmController([a1, a2], [goal, None], arm_rows=False, **kw).run(
        [a1.q0, a2.q0], dt=dt, max_steps=200)
    d_free = _closest_between(a1, a2, free.runs[0].q, free.runs[1].q, cart.arm_pairs_excluded)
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
    worst = min(_closest_between(arms[i], arms[j], Q[i], Q[j], ex).min()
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
