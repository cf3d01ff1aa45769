"""The four-arm step's parts against independent ways of getting the same numbers.

- the path check done inside the row kernel's call (``CartRows.compute(..., sweep=)``)
  against the separate check of the same measurement (``CartRows.sweep``), and a sweep
  asked without a check refused;
- a measurement's frames against each arm's own forward kinematics, its counts and
  configurations against what it reports per arm;
- the padded scatter against an explicit loop;
- the fused build's rows per family (``CartObjective.row_counts``) against each arm's own
  controller counting them (the unfused build), step by step.
"""

from __future__ import annotations

import numpy as np
import pytest

import uaibot_davinci as ud


@pytest.fixture(scope="module")
def four():
    return ud.scenes.four_arms()


def _controller(four, **kw):
    return ud.MultiArmController(four.davinci.arms, four.targets, obstacles=four.obstacles,
                                 chest=four.chest, **kw)


def _rows(cart):
    M, n_max = cart.n_candidates, cart.max_joints
    return (np.zeros((M, n_max)), np.zeros((M, n_max)), np.zeros(M, dtype=np.int64),
            np.full(M, -1, dtype=np.int64), np.zeros(M, dtype=np.int64), np.zeros(M),
            np.zeros(M), np.zeros(M, dtype=np.int32))


def test_sweep_in_the_row_call_equals_the_separate_sweep(four):
    ctrl = _controller(four)
    cart = ctrl.cart
    rng = np.random.default_rng(5)
    qs = [q.copy() for q in four.q_start]
    start = cart.compute(qs, _rows(cart))
    d_ref = start.d_cand.copy()
    compared = 0
    for trial in range(6):
        q_end = [q + rng.normal(scale=0.01, size=q.shape) for q in qs]
        dqs = np.zeros((len(qs), cart.max_joints))
        for k, (a, b) in enumerate(zip(qs, q_end)):
            dqs[k, :a.shape[0]] = a - b               # walked back from the end
        slack, path_slack = 1e-5, 5e-5
        fused = cart.compute(q_end, _rows(cart), (d_ref, slack), (dqs, path_slack, -1.0))
        assert fused.sweep_short is not None
        assert fused.n_sweep_short == int(fused.sweep_short.sum())
        # the same measurement checked through the separate entry (tables one by one)
        worst, short = cart.sweep(fused, dqs, d_ref, slack, path_slack, -1.0)
        np.testing.assert_array_equal(short, fused.sweep_short)
        np.testing.assert_array_equal(worst, fused.sweep_worst)
        again = cart.compute(q_end, _rows(cart), (d_ref, slack))
        assert again.sweep_short is None and again.n_sweep_short == -1
        compared += 1
    assert compared == 6


def test_sweep_without_a_check_is_refused(four):
    cart = _controller(four).cart
    dqs = np.zeros((4, cart.max_joints))
    with pytest.raises(ValueError, match="check"):
        cart.compute(list(four.q_start), _rows(cart), None, (dqs, 5e-5, -1.0))


def test_measurement_frames_counts_and_configurations(four):
    ctrl = _controller(four)
    cart = ctrl.cart
    rng = np.random.default_rng(2)
    qs = [q + rng.normal(scale=0.02, size=q.shape) for q in four.q_start]
    m = cart.compute(qs, _rows(cart))
    for k, arm in enumerate(four.davinci.arms):
        np.testing.assert_allclose(m.frames[k], arm.frames(qs[k]), atol=1e-12, rtol=0)
        assert m.frames[k].shape == (arm.n + 1, 4, 4)
        d = m.distances[k]
        assert m.family_counts[k] == [d.counts[name] for name in d]
    np.testing.assert_array_equal(m.q_all, np.concatenate(qs))
    assert m.n_rows == sum(m.rows)


def test_scatter_places_each_arm_in_its_row(four):
    cart = _controller(four).cart
    rng = np.random.default_rng(0)
    x = rng.normal(size=cart.N)
    out = np.full((4, cart.max_joints), 7.0)
    cart.scatter(x, out)
    want = np.full_like(out, 7.0)
    for k, arm in enumerate(four.davinci.arms):
        c = int(cart.columns[k])
        want[k, :arm.n] = x[c:c + arm.n]
    np.testing.assert_array_equal(out, want)
    with pytest.raises(ValueError, match="out"):
        cart.scatter(x, np.zeros((4, cart.max_joints + 1)))
    with pytest.raises(ValueError, match="out"):
        cart.scatter(x, np.zeros((cart.max_joints, 4)).T)


def test_fused_row_counts_equal_each_arms_own(four):
    fused, own = _controller(four), _controller(four)
    own.fused = None                         # each arm's controller builds and counts its own
    assert fused.fused is not None
    qs = [q.copy() for q in four.q_start]
    a = fused.step(qs, 0.03, 0.0)
    b = own.step(qs, 0.03, 0.0)
    for k in range(25):
        assert a.rows == b.rows
        assert [list(r) for r in a.rows] == [list(r) for r in b.rows]     # the same order
        assert a.n_rows == b.n_rows
        qs = [q + 0.03 * v for q, v in zip(qs, a.qdot)]
        a = fused.step(qs, 0.03, 0.03 * (k + 1))
        b = own.step(qs, 0.03, 0.03 * (k + 1))
