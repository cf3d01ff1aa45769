"""The controller composed first (``QPController(arm, tasks=[...], constraints=[...])``),
the thesis's keywords as a factory of that list (``control.thesis.thesis_setup``), and one
run loop for one arm and a cart (``control.loop``)."""

import inspect

import numpy as np
import pytest

import uaibot_davinci as ud
from uaibot_davinci.control import (MultiArmController, PostureTask, QPController,
                                    THESIS_KEYWORDS, thesis_setup)


@pytest.fixture(scope="module")
def scene():
    return ud.scenes.thesis()


def test_the_constructor_takes_a_dozen_parameters_and_names_an_unknown_keyword(scene):
    assert len(inspect.signature(QPController.__init__).parameters) <= 12
    with pytest.raises(TypeError, match="'d_saf'"):
        QPController(scene.arm, target=scene.target, d_saf=0.02)
    with pytest.raises(TypeError, match="'d_saf'"):
        thesis_setup(scene.arm, target=scene.target, d_saf=0.02)
    with pytest.raises(TypeError, match="target="):
        QPController(scene.arm, scene.target)            # a pose where the tasks go
    with pytest.raises(ValueError, match="eta"):
        QPController(scene.arm, target=scene.target, eta=-1.0)


def test_the_factory_builds_what_the_keyword_controller_holds(scene):
    kw = dict(target=scene.target, obstacles=scene.walls, chest=scene.chest, lock_setup=True,
              d_safe=0.02, eta=0.4)
    setup = thesis_setup(scene.arm, **kw)
    ctrl = QPController(scene.arm, **kw)
    assert [c.name for c in setup.constraints] == [c.name for c in ctrl.constraints]
    assert [f.name for f in setup.families] == [f.name for f in ctrl.distances.families]
    assert setup.d_safe == ctrl.d_safe == 0.02
    assert {c.name: c.eta for c in setup.constraints if hasattr(c, "eta")} == \
        {"external": 0.4, "chest": 0.4, "self": 0.5}
    assert set(THESIS_KEYWORDS) >= set(kw)
    # and the composed form from that list takes the same steps
    composed = QPController(scene.arm, tasks=setup.tasks, constraints=setup.constraints,
                            obstacles=scene.walls, chest=scene.chest, d_safe=0.02)
    a = ctrl.run(scene.q_start, max_steps=40)
    b = composed.run(scene.q_start, max_steps=40)
    np.testing.assert_array_equal(a.q, b.q)


def test_one_loop_serves_one_arm_and_a_cart_alike(scene):
    """One arm run alone and as a cart of one, with a posture out of reach (a joint held
    beyond its limit): the same loop ends both the same way, at the same step (the cart's
    loop now has the still test)."""
    arm = scene.arm
    q_ref = scene.q_start.copy()
    j = next(i for i in range(arm.n) if np.isfinite(arm.joint_limits[i, 1]))
    q_ref[j] = arm.joint_limits[j, 1] + 0.3
    kw = dict(obstacles=scene.walls, chest=scene.chest)
    stop = dict(max_steps=400, stall_speed=1e-2, stall_steps=5, progress_window=50.0)
    one = QPController(arm, tasks=[PostureTask(q_ref)], **kw).run(scene.q_start, **stop)
    cart = MultiArmController([arm], [[PostureTask(q_ref)]], **kw).run([scene.q_start], **stop)
    assert (one.status, one.end_reason) == ("local_minimum", "still")
    assert one.steps < 400
    assert (cart.status, cart.end_reason) == (one.status, one.end_reason)
    assert cart.steps == one.steps
    np.testing.assert_allclose(cart.runs[0].q, one.q, atol=1e-9)


def test_a_carts_run_counts_its_rows_per_family():
    sc = ud.scenes.four_arms()
    res = MultiArmController(sc.davinci.arms, sc.targets, obstacles=sc.obstacles,
                             chest=sc.chest).run(sc.q_start, max_steps=15)
    total = np.zeros(res.steps, dtype=int)
    for run in res.runs:
        assert {"external", "chest", "self", "joint_limits", "coupling"} <= set(run.rows_by_family)
        for v in run.rows_by_family.values():
            assert v.shape == (res.steps,)
            total += v
    np.testing.assert_array_equal(total, res.n_rows)      # every row counted once


def test_a_posture_task_holds_the_joints_it_is_given(scene):
    """A posture task on two joints with a large weight, beside the pose task: those joints
    move less than without it."""
    arm = scene.arm
    base = dict(obstacles=scene.walls, chest=scene.chest)
    free = QPController(arm, target=scene.target, **base).run(scene.q_start, max_steps=60)
    tasks = [ud.PoseTask(scene.target), PostureTask(scene.q_start, weight=50.0, joints=[1, 2])]
    held = QPController(arm, tasks=tasks, **base).run(scene.q_start, max_steps=60)
    moved = lambda r: np.abs(r.q[-1, [1, 2]] - scene.q_start[[1, 2]]).max()
    assert moved(held) < 0.5 * moved(free)
    assert "posture:max_abs" in held.task_errors


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")     # (uaibot's np.matrix)
def test_the_controllers_convert_uaibot_obstacles_at_their_entry(scene, monkeypatch):
    """UAIBot's Box given as obstacles (and a chest primitive) to either controller: converted
    where the controller takes them, not by the robots layer (whose conversion is switched
    off here), and the steps equal those with our own boxes."""
    ub = pytest.importorskip("uaibot")
    from uaibot_davinci.robots import distance_rows
    monkeypatch.setattr(distance_rows, "accept_uaibot", lambda value, name="obstacles": value,
                        raising=False)
    ub_walls = [ub.Box(htm=np.matrix(w.htm), name=w.name, width=w.width, depth=w.depth,
                       height=w.height) for w in scene.walls]
    ours = QPController(scene.arm, target=scene.target, obstacles=scene.walls).step(scene.q_start)
    theirs = QPController(scene.arm, target=scene.target, obstacles=ub_walls).step(scene.q_start)
    np.testing.assert_allclose(theirs.qdot, ours.qdot, atol=1e-12)
    arm = scene.arm
    a = MultiArmController([arm], [scene.target], obstacles=ub_walls).step([scene.q_start])
    b = MultiArmController([arm], [scene.target], obstacles=scene.walls).step([scene.q_start])
    np.testing.assert_allclose(a.qdot[0], b.qdot[0], atol=1e-12)
    assert a.n_rows == b.n_rows > 0
