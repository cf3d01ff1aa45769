"""The four-arm step's compiled shortcuts against the general paths they stand for.

- ``StackedQP.solve_cart`` (a cart's lazy solve, one compiled call a round) against
  ``StackedQP.solve`` (one call per source and stage) on the same sources: the same x to the
  last bit, the same rows gathered, with and without a check's dense rows, and its refusal
  of sources that are not a cart's (they take the general path);
- ``CartRows.compute(step=)`` (the path back, -dt x, written by the row kernel) against the
  same measurement with the path back given as an array;
- a measurement's per-arm objects, cut when first read, against the kernel's own outputs.
"""

from __future__ import annotations

import numpy as np
import pytest

import uaibot_davinci as ud


@pytest.fixture(scope="module")
def four():
    return ud.scenes.four_arms()


def _controller(four):
    return ud.MultiArmController(four.davinci.arms, four.targets, obstacles=four.obstacles,
                                 chest=four.chest)


def _rows(cart):
    M, n_max = cart.n_candidates, cart.max_joints
    return (np.zeros((M, n_max)), np.zeros((M, n_max)), np.zeros(M, dtype=np.int64),
            np.full(M, -1, dtype=np.int64), np.zeros(M, dtype=np.int64), np.zeros(M),
            np.zeros(M), np.zeros(M, dtype=np.int32))


def _solve_both(ctrl, sources, x_pred):
    """(solve_cart's solution and rows, solve's), from the same warm start."""
    st = ctrl.qp
    side, last, n_last = st._side.copy(), st._last.copy(), st._n_last
    a = st.solve_cart(sources, x_pred)
    rows_a = (st.rows, st.bound_rows, st.solves)
    st._side[...], st._last[...], st._n_last = side, last, n_last
    b = st.solve(sources, x_pred)
    rows_b = (st.rows, st.bound_rows, st.solves)
    return a, rows_a, b, rows_b


def test_solve_cart_equals_the_general_solve_bit_for_bit(four):
    ctrl = _controller(four)
    qs = [q.copy() for q in four.q_start]
    rng = np.random.default_rng(3)
    compared = 0
    for k in range(40):
        if k % 8 == 7:
            sources, _ = ctrl._assemble(qs)
            x_pred = ctrl._x_prev
            for extra in (None, 2, 5):               # with a check's dense rows too
                srcs = sources
                if extra is not None:
                    G = rng.normal(size=(extra, ctrl.n))
                    h = np.abs(rng.normal(size=extra))
                    srcs = sources + [ctrl.qp.rows_source(G, h)]
                a, rows_a, b, rows_b = _solve_both(ctrl, srcs, x_pred)
                assert a.found == b.found and a.status == b.status
                np.testing.assert_array_equal(a.x, b.x)
                assert rows_a == rows_b
                compared += 1
        out = ctrl.step(qs, 0.03, 0.03 * k)
        qs = [q + 0.03 * v for q, v in zip(qs, out.qdot)]
    assert compared == 15


def test_solve_cart_leaves_other_sources_to_the_general_solve(four):
    ctrl = _controller(four)
    qs = [q.copy() for q in four.q_start]
    sources, _ = ctrl._assemble(qs)
    st = ctrl.qp
    # the collision rows alone, or in the other order: not a cart's pair
    for srcs in ([sources[1]], [sources[1], sources[0]]):
        a = st.solve_cart(srcs, np.zeros(ctrl.n))
        b = st.solve(srcs, np.zeros(ctrl.n))
        np.testing.assert_array_equal(a.x, b.x)


def test_the_kernels_path_back_equals_the_given_one(four):
    ctrl = _controller(four)
    cart = ctrl.cart
    rng = np.random.default_rng(11)
    q0 = np.concatenate(four.q_start)
    d_ref = cart.compute(list(four.q_start), _rows(cart)).d_cand.copy()
    cols = np.cumsum([0] + [a.n for a in four.davinci.arms])
    for trial in range(4):
        x = rng.normal(scale=0.3, size=q0.shape)
        dt = 0.03
        q_end = q0 + dt * x
        qs = [q_end[a:b] for a, b in zip(cols[:-1], cols[1:])]
        dqs = np.zeros((len(qs), cart.max_joints))
        for k, (a, b) in enumerate(zip(cols[:-1], cols[1:])):
            dqs[k, :b - a] = -dt * x[a:b]             # the path back, by hand
        cart.reset_warm_start()                       # (both measured from the same start)
        given = cart.compute(qs, _rows(cart), (d_ref, 1e-5), (dqs, 5e-5, -1.0))
        cart.reset_warm_start()
        own = cart.compute(qs, _rows(cart), (d_ref, 1e-5), (None, 5e-5, -1.0), q_end,
                           (x, dt))
        np.testing.assert_array_equal(own.sweep_short, given.sweep_short)
        np.testing.assert_array_equal(own.sweep_worst, given.sweep_worst)
        np.testing.assert_array_equal(own.d_cand, given.d_cand)
        assert own.n_sweep_short == given.n_sweep_short and own.short == given.short
    with pytest.raises(ValueError, match="step"):
        cart.compute(qs, _rows(cart), (d_ref, 1e-5), (None, 5e-5, -1.0))


def test_a_measurements_per_arm_objects_are_the_kernels_outputs(four):
    ctrl = _controller(four)
    cart = ctrl.cart
    m = cart.compute(list(four.q_start), _rows(cart))
    starts = [0]
    for k, eng in enumerate(cart.engines):
        d = m.distances[k]
        assert m.distances[k] is d                          # made once, on first read
        n_meas = int(m.measured[k])
        fout, iout = d.kernel_outputs
        assert fout.shape[0] == n_meas == iout.shape[0]
        assert sum(d.counts.values()) == m.rows[k] == sum(m.family_counts[k])
        for name in eng.names:
            rows = d[name]
            expect = float(rows.dist.min()) if len(rows) else np.inf
            assert d.min_dist[name] == expect
        starts.append(starts[-1] + m.rows[k])
    assert m.n_rows == starts[-1]
    assert [q.shape[0] for q in m.qs] == [a.n for a in four.davinci.arms]
