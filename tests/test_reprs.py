"""What a notebook cell shows when its last line is a result, a controller or an arm: a few
informative lines (status, steps, closest distances, gains, joints), never the arrays; the
HTML repr of a run stays the rich table."""

import re

import numpy as np
import pytest

import uaibot_davinci as ud


@pytest.fixture(scope="module")
def thesis():
    scene = ud.scenes.thesis()
    kw = dict(target=scene.target, obstacles=scene.walls, chest=scene.chest)
    ctrl = ud.QPController(scene.arm, **kw)
    free_ctrl = ud.QPController(scene.arm, external=False, chest_rows=False,
                                self_collision=False, **kw)
    return scene, ctrl, free_ctrl, ctrl.run(scene.q_start), free_ctrl.run(scene.q_start)


def _closest(values):
    return f"{float(np.min(values)):.4g} m"


def _final_position_error(run):
    """The summary's final position error, checked against the last task value: between the
    largest component of p_e - p_tg and its norm (whichever of the two the summary reports)."""
    err = run.summary()["final_position_error_m"]
    p = run.r[-1, :3]
    assert np.max(np.abs(p)) - 1e-12 <= err <= np.linalg.norm(p) + 1e-12
    return err


def test_run_result_repr_is_a_few_informative_lines(thesis):
    scene, _, _, res, free = thesis
    for r in (res, free):
        text = repr(r)
        lines = text.splitlines()
        assert 3 <= len(lines) <= 6 and len(text) < 600, text
        assert lines[0].startswith(f"RunResult('arm1': {r.status} after {r.steps} steps")
        assert r.steps == r.t.shape[0] > 10
        # the closest distance of each family, from the recorded arrays
        for name, d in (("external", r.min_dist_external), ("chest", r.min_dist_chest),
                        ("self", r.min_dist_self)):
            assert f"{name} {_closest(d)}" in text
        err = _final_position_error(r)
        assert f"final error: position {err:.3g} m" in text
        med = 1e3 * np.median(r.build_time)
        assert f"build {med:.3g} ms" in text
    assert float(np.min(free.min_dist_external)) < 0 and "external -0.1" in repr(free)
    assert repr(res) != repr(free)
    assert "<table" in res._repr_html_() and "converged" in res._repr_html_()


def test_controller_repr_names_the_families_and_their_gains(thesis):
    _, ctrl, free_ctrl, _, _ = thesis
    text = repr(ctrl)
    assert text.startswith(f"QPController('arm1', task PoseTask, solver {ctrl.solver!r}, K 2")
    for fam, mu in (("external", 0.5), ("chest", 0.5), ("self", 0.25)):
        assert re.search(rf"^  {fam}: eta 0\.5, d_safe 0\.01 m, mu {mu:g} m$", text, re.M), text
    assert "  joint_limits: xi 1" in text and "  coupling: sigma 0.2" in text
    assert len(text.splitlines()) == 1 + len(ctrl.constraints)
    other = repr(ud.QPController(ctrl.arm, target=np.eye(4), eta=0.25, d_safe=0.02, mu=0.3))
    assert "  external" not in other and "self: eta 0.5, d_safe 0.02 m, mu 0.25 m" in other
    free = repr(free_ctrl)
    assert "eta" not in free and free.endswith("measured, no rows: external, chest, self")


def test_distance_reprs_are_one_line_with_the_closest_pair(thesis):
    scene, ctrl, _, _, _ = thesis
    arm, q = scene.arm, scene.q_start
    rows = arm.compute_dist(scene.walls, q)
    text = repr(rows)
    k = int(np.argmin(rows.dist))
    assert "\n" not in text and len(text) < 200
    assert text.startswith(f"DistanceRows({len(rows)} pairs, min_dist={rows.dist.min():.4g} m")
    assert f"link {rows.link[k]} primitive {rows.primitive[k]} - obstacle {rows.obstacle[k]}" in text
    auto = arm.compute_dist_auto(q)
    j = int(np.argmin(auto.dist))
    assert f"- link {auto.obstacle_link[j]} primitive {auto.obstacle[j]};" in repr(auto)
    assert repr(arm.compute_dist(scene.walls, q, max_dist=1e-6)) == "DistanceRows(0 pairs)"
    step = ctrl.step(q)
    sd = repr(step.distances)
    assert len(sd) < 300 and f"self: {step.distances.counts['self']} rows" in sd
    assert repr(ctrl.distances) == ("DistanceEngine('arm1': external (mu 0.5 m), chest "
                                    "(mu 0.5 m), self (mu 0.25 m))")


def test_arm_and_cart_reprs():
    cart = ud.create_davinci()
    arm = cart.arms[1]
    text = repr(arm)
    types = "".join("P" if t == 1 else "R" for t in arm.joint_types)
    assert "\n" not in text and len(text) < 250
    assert text.startswith(f"Manipulator('arm1': {arm.n} joints {types}")
    assert f"{arm.n_primitives} primitives" in text and "setup q1 q2 q3 q4" in text
    for c in arm.couplings:                                     # 1-based, like the thesis
        assert f"q{c.follower + 1} = q{c.leader + 1}" in text
    lines = repr(cart).splitlines()
    assert len(lines) == 1 + len(cart.arms)
    assert f"chest: {len(cart.chest.local_primitives)} primitives" in lines[0]
    assert f"{sum(a.n_primitives for a in cart.arms)} arm primitives" in lines[0]
    for i, a in enumerate(cart.arms):
        assert lines[i + 1].startswith(f"  arms[{i}] {a.name}: {a.n} joints")
        assert lines[i + 1].endswith(f"{a.n_primitives} primitives")


def test_multi_run_repr():
    scene = ud.scenes.four_arms()
    cart = scene.davinci
    ctrl = ud.MultiArmController(cart.arms, scene.targets, obstacles=scene.obstacles,
                                 chest=scene.chest, arm_pairs_excluded=cart.arm_pairs_excluded)
    res = ctrl.run(scene.q_start, max_steps=8)
    text = repr(res)
    lines = text.splitlines()
    assert len(lines) == 2 + len(res.runs) and len(text) < 1500
    assert lines[0].startswith(f"MultiRunResult({res.status} after {res.steps} steps")
    pair, d = min(res.min_dist_arms.items(), key=lambda kv: float(np.min(kv[1])))
    assert lines[1] == f"  closest pair of arms: {pair[0]}-{pair[1]} at {_closest(d)}"
    for k, run in enumerate(res.runs):
        assert lines[2 + k].startswith(f"  runs[{k}] {run.arm.name}: ")
        if run.r.shape[1] == 0:
            assert "no task" in lines[2 + k]
        else:
            assert f"final position error {_final_position_error(run):.3g} m" in lines[2 + k]


def test_laparoscopy_scene_repr_is_one_line():
    """A laparoscopy scene as a cell's last line: its model, ported arms, targets, body and
    gains on one line (its dataclass repr printed every pose and function)."""
    sc = ud.scenes.laparoscopy(moving=False)
    text = repr(sc)
    assert "\n" not in text and len(text) < 250
    names = [sc.cart.arms[k].name for k in sc.port_arms]
    assert text == (f"LaparoscopyScene(model 'thesis', ports for {names}, fixed targets, "
                    f"{len(sc.obstacles)} body parts, eps 0.005 m, d_safe 0.01 m, "
                    f"lock_setup={sc.lock_setup})")
