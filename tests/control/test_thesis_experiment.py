"""The thesis experiment end to end (section 3.3, docs/method.md), with and without collision rows."""

import numpy as np
import pytest

from uaibot_davinci import scenes
from uaibot_davinci.collision import distance_pairs, pack
from uaibot_davinci.control import QPController


def true_min_distance(arm, q_traj, obstacles):
    """Unpruned minimum distance (T,) from every primitive of the arm to every obstacle."""
    obs = pack(obstacles)
    m, k = arm.n_primitives, len(obs)
    ia, ib = [x.ravel() for x in np.meshgrid(np.arange(m), np.arange(k), indexing="ij")]
    out = []
    for q in q_traj:
        prims = arm.primitive_arrays(q)
        out.append(distance_pairs(prims.take(ia), obs.take(ib), max_iter=500).dist.min())
    return np.array(out)


def true_min_self_distance(arm, q_traj):
    links = arm.primitive_link
    ia, ib = np.triu_indices(arm.n_primitives, 1)
    keep = links[ib] - links[ia] >= 2
    ia, ib = ia[keep], ib[keep]
    return np.array([distance_pairs(p.take(ia), p.take(ib), max_iter=500).dist.min()
                     for p in (arm.primitive_arrays(q) for q in q_traj)])


@pytest.fixture(scope="module")
def scene():
    return scenes.thesis()


def test_scene_matches_the_reference(scene, ref):
    ts = ref["thesis_scene"]
    np.testing.assert_allclose(scene.target, ts["pose_tg"], atol=1e-12)
    for wall, r in zip(scene.walls, ts["walls"]):
        np.testing.assert_allclose(wall.htm, r["htm"], atol=1e-12)
        assert [wall.width, wall.depth, wall.height] == [r["width"], r["depth"], r["height"]]
    assert scene.arm_index == ts["controlled_arm_index"]
    np.testing.assert_allclose(np.rad2deg(scene.q_start[3:8]), [-179, -90, -120, -110, 0])


@pytest.fixture(scope="module")
def run_all(scene):
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls, chest=scene.chest)
    return ctrl.run(scene.q_start, dt=0.03, max_steps=790)


@pytest.fixture(scope="module")
def run_free(scene):
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls, chest=scene.chest,
                        external=False, chest_rows=False, self_collision=False)
    return ctrl.run(scene.q_start, dt=0.03, max_steps=790)


def test_all_rows_converge_and_keep_d_safe(scene, run_all):
    assert run_all.status == "converged" and run_all.steps <= 790
    d_true = true_min_distance(scene.arm, np.vstack([run_all.q, run_all.q_final]), scene.walls)
    assert d_true.min() >= 0.01 - 1e-3
    # upstream's C++ run: 259 steps, 0.041 m closest wall distance; ours should be close
    assert abs(d_true.min() - 0.041) < 0.01
    # the recorded (pruned) minimum is the true one wherever something is within mu
    near = d_true[:-1] < 0.5
    np.testing.assert_allclose(run_all.min_dist_external[near], d_true[:-1][near], atol=1e-6)
    assert true_min_self_distance(scene.arm, run_all.q[::5]).min() > 0
    assert np.abs(run_all.coupling_error).max() < 1e-6
    T = scene.arm.fkm(run_all.q_final)
    assert np.abs(T[:3, 3] - scene.target[:3, 3]).max() < 5e-4 + 1e-4


def test_without_collision_rows_the_arm_goes_through_a_wall(scene, run_free):
    assert run_free.status == "converged"
    d_true = true_min_distance(scene.arm, run_free.q, scene.walls)
    # through a wall, and the depth is shown (signed distances: the thesis drew it as 0)
    assert d_true.min() < -0.05
    near = d_true < 0.5
    np.testing.assert_allclose(run_free.min_dist_external[near], d_true[near], atol=1e-6)
    assert run_free.summary()["min_dist_external_m"] == pytest.approx(d_true.min(), abs=1e-6)
    assert set(run_free.rows_by_family) == {"joint_limits", "velocity_limits", "coupling"}
    # 2n joint-limit rows, 2n speed-limit rows, two coupling equalities
    assert run_free.n_rows.min() == run_free.n_rows.max() == 4 * scene.arm.n + 2


def test_rows_per_step_are_reported(scene, run_all):
    s = run_all.summary()
    n_rows = run_all.n_rows
    # the summary reports the run's own per-step counts
    assert s["rows"] == {"min": n_rows.min(), "mean": pytest.approx(n_rows.mean()),
                         "max": n_rows.max()}
    # each step's count is the sum of its families', and the floor is limits + coupling
    fam = run_all.rows_by_family
    np.testing.assert_array_equal(sum(fam.values()), n_rows)
    np.testing.assert_array_equal(fam["joint_limits"], 2 * scene.arm.n)
    np.testing.assert_array_equal(fam["coupling"], 2)
    floor = 2 * scene.arm.n + 2
    if "velocity_limits" in fam:                              # speed limits: 2n bounds more
        np.testing.assert_array_equal(fam["velocity_limits"], 2 * scene.arm.n)
        floor += 2 * scene.arm.n
    # collision rows on every step of the thesis scene (walls within mu from the start), as
    # many as the thesis's (it reports 22 / 121 / 144 with a floor of 22)
    collision = n_rows - floor
    assert collision.min() > 0 and 50 <= collision.mean() <= 125 and collision.max() <= 144
    assert len(set(n_rows.tolist())) > 5                      # the count changes along the run
    assert len(run_all.solver_status) == run_all.steps
    assert run_all.build_time.shape == run_all.solve_time.shape == (run_all.steps,)


def test_cvxopt_solves_the_same_qps(scene, run_all):
    """The thesis's solver and the default one reach the same optimum on the QPs of the run.

    (The objective is flat along the three task-free directions, where only the 0.001 I
    damping acts, so cvxopt's interior-point x may differ there by ~1e-3 rad/s while the
    optimal value agrees.)"""
    from uaibot_davinci.control import solve_qp
    ctrl = QPController(scene.arm, target=scene.target, obstacles=scene.walls, chest=scene.chest)
    ctrl.reset(scene.q_start)
    for k in range(0, run_all.steps, 25):
        qp = ctrl.build(run_all.q[k])
        x = {s: solve_qp(qp.H, qp.f, qp.G, qp.h, qp.A, qp.b, s) for s in ("cvxopt", "daqp")}
        assert all(sol.found for sol in x.values())
        obj = {s: qp.objective(sol.x) for s, sol in x.items()}
        assert abs(obj["cvxopt"] - obj["daqp"]) <= 1e-6 * max(1.0, abs(obj["daqp"]))
        for sol in x.values():
            assert np.all(qp.G @ sol.x <= qp.h + 1e-6)
            np.testing.assert_allclose(qp.A @ sol.x, qp.b, atol=1e-6)
